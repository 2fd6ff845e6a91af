// l1_jacobi: one l1-Jacobi sweep for A x = b, out = x + d (b - A x) with
// d = 1 / sum_j |a_ij| (inv_diag.wgsl's inv_l1): the GPU AMG cycle's smoother, in place
// of the CPU cycle's Gauss-Seidel sweeps (linalg::amg's gauss_seidel), which are
// sequential within a block. Every row reads the x of before the sweep (out is
// another buffer).
@group(0) @binding(0) var<storage, read> a_row: array<u32>;
@group(0) @binding(1) var<storage, read> a_col: array<u32>;
@group(0) @binding(2) var<storage, read> a_val: array<f64>;
@group(0) @binding(3) var<storage, read> x: array<f64>;
@group(0) @binding(4) var<storage, read_write> out: array<f64>;
@group(0) @binding(5) var<storage, read> b: array<f64>;
@group(0) @binding(6) var<storage, read> d: array<f64>;

@compute @workgroup_size(64)
fn l1_jacobi(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i + 1u >= arrayLength(&a_row) {
        return;
    }
    var s = 0.0lf;
    for (var k = a_row[i]; k < a_row[i + 1u]; k++) {
        s += a_val[k] * x[a_col[k]];
    }
    out[i] = x[i] + d[i] * (b[i] - s);
}
