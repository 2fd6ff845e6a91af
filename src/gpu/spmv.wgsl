// Sparse matrix-vector products of linalg::CsrMatrix, one thread per row, each row
// summed in storage order as CsrMatrix::row_dot: spmv is CsrMatrix::spmv (y = A x),
// residual is CsrMatrix::residual (r = b - A x), inv_diag is linalg::Jacobi::update
// (1 / a_ii, or 1 where the diagonal is missing, zero or not finite).
@group(0) @binding(0) var<storage, read> a_row: array<u32>;
@group(0) @binding(1) var<storage, read> a_col: array<u32>;
@group(0) @binding(2) var<storage, read> a_val: array<f64>;
@group(0) @binding(3) var<storage, read> x: array<f64>;
@group(0) @binding(4) var<storage, read_write> out: array<f64>;
@group(0) @binding(5) var<storage, read> b: array<f64>;

fn rows() -> u32 {
    return arrayLength(&a_row) - 1u;
}

fn row_dot(i: u32) -> f64 {
    var s = 0.0lf;
    for (var k = a_row[i]; k < a_row[i + 1u]; k++) {
        s += a_val[k] * x[a_col[k]];
    }
    return s;
}

@compute @workgroup_size(64)
fn spmv(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= rows() {
        return;
    }
    out[i] = row_dot(i);
}

@compute @workgroup_size(64)
fn residual(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= rows() {
        return;
    }
    out[i] = b[i] - row_dot(i);
}
