// scale: z = d r entrywise, linalg::Jacobi::apply with d = 1 / diag (inv_diag.wgsl).
@group(0) @binding(0) var<storage, read> d: array<f64>;
@group(0) @binding(1) var<storage, read> r: array<f64>;
@group(0) @binding(2) var<storage, read_write> z: array<f64>;

@compute @workgroup_size(64)
fn scale(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&z) {
        return;
    }
    z[i] = r[i] * d[i];
}
