// correction_matrices: operators::correction_matrices (eq. 4; Schwaiger's L_i of
// eq. 5 as corrected there): M_i = sum_j x_ij (x) grad_i W_ij V_j, G_i = M_i^-1,
// b_i = G_i sum_j grad_i W_ij V_j (0 where M_i is singular),
// L_i = 2 / sum_j F V (1 - b_i . x_ij) |x_ij|^2.
@group(0) @binding(4) var<storage, read_write> out_m: array<f64>;
@group(0) @binding(5) var<storage, read_write> out_g: array<f64>;
@group(0) @binding(6) var<storage, read_write> out_b: array<f64>;
@group(0) @binding(7) var<storage, read_write> out_l: array<f64>;

@compute @workgroup_size(64)
fn correction_matrices(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= particles() {
        return;
    }
    var m0 = 0.0lf;
    var m1 = 0.0lf;
    var m2 = 0.0lf;
    var ax = 0.0lf;
    var ay = 0.0lf;
    for (var k = row[i]; k < row[i + 1u]; k++) {
        let dx = pair[3u * k];
        let dy = pair[3u * k + 1u];
        let w = pair[3u * k + 2u] * vol[nbr[k]];
        m0 += w * dx * dx;
        m1 += w * dx * dy;
        m2 += w * dy * dy;
        ax += w * dx;
        ay += w * dy;
    }
    let g = inv_sym(m0, m1, m2);
    // The CPU's: no first-order correction where M_i is singular (b = 0): from the
    // fallback G a lone neighbour would get b . x_ij = 2 and the anti-diffusive
    // Laplacian weight -w (verification/free_surface.rs, a_lone_pair_diffuses).
    var bx = 0.0lf;
    var by = 0.0lf;
    if !is_singular(m0, m1, m2) {
        bx = g[0] * ax + g[1] * ay;
        by = g[1] * ax + g[2] * ay;
    }
    var s = 0.0lf;
    for (var k = row[i]; k < row[i + 1u]; k++) {
        let dx = pair[3u * k];
        let dy = pair[3u * k + 1u];
        let c = pair[3u * k + 2u] * vol[nbr[k]] * (1.0lf - bx * dx - by * dy);
        s += c * (dx * dx + dy * dy);
    }
    // The CPU's guard: with very few neighbours the sum can vanish; Tr(G)/2 then.
    var l = 0.5lf * (g[0] + g[2]);
    if s > 1e-3lf * (m0 + m2) {
        l = 2.0lf / s;
    }
    out_m[3u * i] = m0;
    out_m[3u * i + 1u] = m1;
    out_m[3u * i + 2u] = m2;
    out_g[3u * i] = g[0];
    out_g[3u * i + 1u] = g[1];
    out_g[3u * i + 2u] = g[2];
    out_b[2u * i] = bx;
    out_b[2u * i + 1u] = by;
    out_l[i] = l;
}
