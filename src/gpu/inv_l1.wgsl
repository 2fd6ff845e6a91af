// inv_l1: the l1-Jacobi smoother's inverse diagonal, 1 / sum_j |a_ij| (Baker, Falgout,
// Kolev & Yang 2011: convergent without a damping factor where A is symmetric
// positive definite, and exact on a row that is the identity), 1 for an empty or zero
// row. The GPU AMG cycle's smoother (amg.rs). Columns are not needed: not bound.
@group(0) @binding(0) var<storage, read> a_row: array<u32>;
@group(0) @binding(1) var<storage, read> a_val: array<f64>;
@group(0) @binding(2) var<storage, read_write> out: array<f64>;
@compute @workgroup_size(64)
fn inv_l1(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i + 1u >= arrayLength(&a_row) {
        return;
    }
    var s = 0.0lf;
    for (var k = a_row[i]; k < a_row[i + 1u]; k++) {
        s += abs(a_val[k]);
    }
    var d = 1.0lf;
    if s != 0.0lf && s - s == 0.0lf {
        d = 1.0lf / s;
    }
    out[i] = d;
}
