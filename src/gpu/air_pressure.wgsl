// air_pressure: scheme::free_surface::add_air_pressure with no ambient pressure (None),
// the call of scheme::pressure::correct (eq. 12): the corrected gradient of eq. (3)
// counts the part of the support that air cuts at the air's value p_a. Added to the
// gradient of gradient.wgsl in place, one thread per particle i, the CPU's arithmetic
// in its order. For fluid off the surface only:
// * a free-surface neighbour (fluid, outlet or inlet boundary): p_a = 0;
// * else a cut support (lambda_min(M_i) < CUT_SUPPORT): p_a = the linear least-squares
//   value at x_i of the neighbours' values (free_surface::linear_estimate, a 3x3 LU
//   with partial pivoting as nalgebra's), none where they fix no plane;
// * else nothing.
// Then grad f_i += (f_i - p_a) G_i a_i, a_i = sum_j F_ij V_j x_ij.
//
// Prelude: common.wgsl (lists at bindings 0-2, volumes at 3). Kinds as particles::Kind's
// u8 values (pressure_rows.wgsl).
@group(0) @binding(4) var<storage, read> kind: array<u32>;
@group(0) @binding(5) var<storage, read> colour: array<f64>;
@group(0) @binding(6) var<storage, read> m: array<f64>;
@group(0) @binding(7) var<storage, read> g: array<f64>;
@group(0) @binding(8) var<storage, read> f: array<f64>;
@group(0) @binding(9) var<storage, read_write> out_x: array<f64>;
@group(0) @binding(10) var<storage, read_write> out_y: array<f64>;

const FLUID: u32 = 0u;
const INLET_BOUNDARY: u32 = 3u;
const OUTLET: u32 = 5u;
// free_surface::CUT_SUPPORT.
const CUT_SUPPORT: f64 = 0.75lf;

// Particles::is_free_surface.
fn is_surface(i: u32) -> bool {
    return colour[i] < 0.5lf;
}

// operators::min_eigenvalue of the symmetric [m0, m1, m2].
fn min_eigenvalue(m0: f64, m1: f64, m2: f64) -> f64 {
    let mean = 0.5lf * (m0 + m2);
    let d = 0.5lf * (m0 - m2);
    return mean - sqrt(d * d + m1 * m1);
}

struct Estimate {
    ok: bool,
    value: f64,
}

// free_surface::linear_estimate: A c = r with A = sum w e e^T, r = sum w f_j e,
// e = (1, dx, dy), w = |F| V_j, i itself left out; c[0] where det(A) is above
// 1e-10 a00 a11 a22. nalgebra's LU (linalg/lu.rs: icamax pivot, the column scaled by
// 1/diag, axpy updates), determinant (the product of U's diagonal, then the
// permutation's sign) and solve (permute, unit lower, upper with a division).
fn linear_estimate(i: u32) -> Estimate {
    var a: array<f64, 9>; // row-major a[3 r + c]
    var r: array<f64, 3>;
    for (var k = row[i]; k < row[i + 1u]; k++) {
        let j = nbr[k];
        if j == i {
            continue;
        }
        let w = abs(pair[3u * k + 2u]) * vol[j];
        let e = array<f64, 3>(1.0lf, pair[3u * k], pair[3u * k + 1u]);
        for (var s = 0u; s < 3u; s++) {
            let we = w * e[s];
            for (var c = 0u; c < 3u; c++) {
                a[3u * s + c] += we * e[c];
            }
            r[s] += w * f[j] * e[s];
        }
    }
    let a00 = a[0];
    let a11 = a[4];
    let a22 = a[8];
    var sign = 1.0lf;
    for (var c = 0u; c < 3u; c++) {
        var piv = c;
        var best = abs(a[3u * c + c]);
        for (var s = c + 1u; s < 3u; s++) {
            if abs(a[3u * s + c]) > best {
                best = abs(a[3u * s + c]);
                piv = s;
            }
        }
        let diag = a[3u * piv + c];
        if diag == 0.0lf {
            continue;
        }
        if piv != c {
            for (var t = 0u; t < 3u; t++) {
                let tmp = a[3u * c + t];
                a[3u * c + t] = a[3u * piv + t];
                a[3u * piv + t] = tmp;
            }
            let tr = r[c];
            r[c] = r[piv];
            r[piv] = tr;
            sign = -sign;
        }
        let inv = 1.0lf / diag;
        for (var s = c + 1u; s < 3u; s++) {
            a[3u * s + c] *= inv;
        }
        for (var t = c + 1u; t < 3u; t++) {
            let up = -a[3u * c + t];
            for (var s = c + 1u; s < 3u; s++) {
                a[3u * s + t] = up * a[3u * s + c] + a[3u * s + t];
            }
        }
    }
    let det = a[0] * a[4] * a[8] * sign;
    // NaN fails every comparison: !(det == det) is the CPU's det.is_nan().
    if det != det || abs(det) <= 1e-10lf * a00 * a11 * a22 {
        return Estimate(false, 0.0lf);
    }
    // r was permuted with the rows. Unit lower, then upper triangular.
    for (var c = 0u; c < 2u; c++) {
        let coeff = -r[c];
        for (var s = c + 1u; s < 3u; s++) {
            r[s] = coeff * a[3u * s + c] + r[s];
        }
    }
    for (var t = 0u; t < 3u; t++) {
        let c = 2u - t;
        let diag = a[3u * c + c];
        if diag == 0.0lf {
            return Estimate(false, 0.0lf);
        }
        let coeff = r[c] / diag;
        r[c] = coeff;
        for (var s = 0u; s < c; s++) {
            r[s] = -coeff * a[3u * s + c] + r[s];
        }
    }
    return Estimate(true, r[0]);
}

@compute @workgroup_size(64)
fn air_pressure(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= particles() {
        return;
    }
    if kind[i] != FLUID || is_surface(i) {
        return;
    }
    var near = false;
    var ax = 0.0lf;
    var ay = 0.0lf;
    for (var k = row[i]; k < row[i + 1u]; k++) {
        let j = nbr[k];
        let w = pair[3u * k + 2u] * vol[j];
        ax += w * pair[3u * k];
        ay += w * pair[3u * k + 1u];
        let kj = kind[j];
        if (kj == FLUID || kj == OUTLET || kj == INLET_BOUNDARY) && is_surface(j) {
            near = true;
        }
    }
    var pa = 0.0lf;
    if !near {
        if !(min_eigenvalue(m[3u * i], m[3u * i + 1u], m[3u * i + 2u]) < CUT_SUPPORT) {
            return;
        }
        let est = linear_estimate(i);
        if !est.ok {
            return;
        }
        pa = est.value;
    }
    let bx = g[3u * i] * ax + g[3u * i + 1u] * ay;
    let by = g[3u * i + 1u] * ax + g[3u * i + 2u] * ay;
    out_x[i] += (f[i] - pa) * bx;
    out_y[i] += (f[i] - pa) * by;
}
