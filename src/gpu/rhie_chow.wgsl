// rhie_chow_divergence: operators::rhie_chow_divergence (eqs. 24-26, with the pressure
// equation's own Laplacian weight, Schwaiger's rows):
// div u_i = sum_j (u_j - u_i) . G_i grad_i W_ij V_j
//         - dt 2 L_i sum_j F V (1 - b_i . x_ij) (p_j - p_i - (grad p_i + grad p_j) . x_ij / 2).
// gp = (gpx, gpy) is grad p^n (eq. 3); dt = dt[0].
@group(0) @binding(4) var<storage, read> g: array<f64>;
@group(0) @binding(5) var<storage, read> b: array<f64>;
@group(0) @binding(6) var<storage, read> lap_l: array<f64>;
@group(0) @binding(7) var<storage, read> u: array<f64>;
@group(0) @binding(8) var<storage, read> v: array<f64>;
@group(0) @binding(9) var<storage, read> p: array<f64>;
@group(0) @binding(10) var<storage, read> gpx: array<f64>;
@group(0) @binding(11) var<storage, read> gpy: array<f64>;
@group(0) @binding(12) var<storage, read> dt: array<f64>;
@group(0) @binding(13) var<storage, read_write> out: array<f64>;

@compute @workgroup_size(64)
fn rhie_chow_divergence(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= particles() {
        return;
    }
    let g0 = g[3u * i];
    let g1 = g[3u * i + 1u];
    let g2 = g[3u * i + 2u];
    let bx = b[2u * i];
    let by = b[2u * i + 1u];
    var d = 0.0lf;
    var rc_sum = 0.0lf;
    for (var k = row[i]; k < row[i + 1u]; k++) {
        let j = nbr[k];
        let dx = pair[3u * k];
        let dy = pair[3u * k + 1u];
        let w = pair[3u * k + 2u] * vol[j];
        // operators::gradient_weight: G_i grad_i W_ij V_j.
        let px = w * dx;
        let py = w * dy;
        let wx = g0 * px + g1 * py;
        let wy = g1 * px + g2 * py;
        d += (u[j] - u[i]) * wx + (v[j] - v[i]) * wy;
        let mean_grad = 0.5lf * ((gpx[i] + gpx[j]) * dx + (gpy[i] + gpy[j]) * dy);
        // operators::laplacian_coeff, Schwaiger's c_ij = F V (1 - b_i . x_ij).
        let c = w * (1.0lf - bx * dx - by * dy);
        rc_sum += c * (p[j] - p[i] - mean_grad);
    }
    // operators::laplacian_scale: 2 L_i.
    d -= dt[0] * (2.0lf * lap_l[i]) * rc_sum;
    out[i] = d;
}
