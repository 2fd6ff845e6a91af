// inv_diag: linalg::Jacobi::update, 1 / a_ii for each row of a CSR matrix, 1 where the
// diagonal is missing, zero or not finite.
@group(0) @binding(0) var<storage, read> a_row: array<u32>;
@group(0) @binding(1) var<storage, read> a_col: array<u32>;
@group(0) @binding(2) var<storage, read> a_val: array<f64>;
@group(0) @binding(3) var<storage, read_write> out: array<f64>;

@compute @workgroup_size(64)
fn inv_diag(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i + 1u >= arrayLength(&a_row) {
        return;
    }
    var d = 1.0lf;
    for (var k = a_row[i]; k < a_row[i + 1u]; k++) {
        let v = a_val[k];
        // Finite and non-zero: v - v is 0 only for finite v (NaN and inf give NaN).
        if a_col[k] == i && v != 0.0lf && v - v == 0.0lf {
            d = 1.0lf / v;
        }
    }
    out[i] = d;
}
