// prolong: x = s P xc, the AMG cycle's coarse correction without pre-smoothing
// (linalg::amg's Csr32::mul_scaled: each row of P summed in storage order, then scaled
// by s = coef[0], the coarse-correction scale).
@group(0) @binding(0) var<storage, read> a_row: array<u32>;
@group(0) @binding(1) var<storage, read> a_col: array<u32>;
@group(0) @binding(2) var<storage, read> a_val: array<f64>;
@group(0) @binding(3) var<storage, read> xc: array<f64>;
@group(0) @binding(4) var<storage, read_write> x: array<f64>;
@group(0) @binding(5) var<storage, read> coef: array<f64>;

@compute @workgroup_size(64)
fn prolong(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i + 1u >= arrayLength(&a_row) {
        return;
    }
    var s = 0.0lf;
    for (var k = a_row[i]; k < a_row[i + 1u]; k++) {
        s += a_val[k] * xc[a_col[k]];
    }
    x[i] = coef[0] * s;
}
