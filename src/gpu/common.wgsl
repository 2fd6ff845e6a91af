// The explicit SPH operators of src/operators.rs in f64 (needs SHADER_F64), one thread
// per particle i. Each entry point names the CPU function it mirrors and the paper's
// equation, and does that function's arithmetic in the same order, so the two differ by
// round-off only (the Vulkan driver may fuse a*b + c into one FMA; the CPU does not).
//
// Neighbour lists in compressed-row form, as the host's NeighbourLists::of(i) gives them:
// the pairs of row i are row[i] .. row[i + 1]; pair k has neighbour nbr[k] and
// pair[3k .. 3k + 3] = (dx, dy, F): x_ij = x_j - x_i (the paper's convention) and
// grad_i W_ij = F_ij x_ij. Symmetric 2x2 matrices are stored [a11, a12, a22] per particle,
// vectors [x, y]. The particle count is arrayLength(&row) - 1 (the host never dispatches
// an empty set, so row holds n + 1 >= 2 words and its binding is exactly that long).
//
// This file is the prelude of every operator kernel (src/gpu/operators.rs puts it before
// each kernel's own file, one shader module per kernel, since kernels bind different
// arrays at the same slots): the lists at bindings 0-2 and the volumes at 3. A kernel
// uses at most gpu::STORAGE_BUFFERS storage buffers (rhie_chow.wgsl, 14).

@group(0) @binding(0) var<storage, read> row: array<u32>;
@group(0) @binding(1) var<storage, read> nbr: array<u32>;
@group(0) @binding(2) var<storage, read> pair: array<f64>;
@group(0) @binding(3) var<storage, read> vol: array<f64>;

// Relative size of det(M) below which M is treated as singular: operators::SINGULAR.
const SINGULAR: f64 = 1e-6lf;

fn particles() -> u32 {
    return arrayLength(&row) - 1u;
}

// operators::is_singular: det M <= SINGULAR tr^2, or NaN (a comparison with NaN is
// false, so !(det > ..) holds).
fn is_singular(m0: f64, m1: f64, m2: f64) -> bool {
    let det = m0 * m2 - m1 * m1;
    let tr = m0 + m2;
    return !(det > SINGULAR * tr * tr);
}

// operators::inv_sym: G = M^-1 for symmetric M, or M's scalar inverse 2/tr M where M
// is singular (is_singular).
fn inv_sym(m0: f64, m1: f64, m2: f64) -> array<f64, 3> {
    let det = m0 * m2 - m1 * m1;
    let tr = m0 + m2;
    if is_singular(m0, m1, m2) {
        var s = 1.0lf;
        if tr > 0.0lf {
            s = 2.0lf / tr;
        }
        return array<f64, 3>(s, 0.0lf, s);
    }
    return array<f64, 3>(m2 / det, -m1 / det, m0 / det);
}

