// The vector updates of linalg::bicgstab, one thread per entry, the coefficients in
// coef (written by the host before each dispatch):
// axpy: y += coef[0] x (bicgstab's axpy);
// update_direction: p = r + coef[0] (p - coef[1] v) (bicgstab's update_direction, beta
// and omega).
@group(0) @binding(0) var<storage, read> coef: array<f64>;
@group(0) @binding(1) var<storage, read> vx: array<f64>;
@group(0) @binding(2) var<storage, read_write> vy: array<f64>;
@group(0) @binding(3) var<storage, read> vz: array<f64>;

@compute @workgroup_size(64)
fn axpy(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&vy) {
        return;
    }
    vy[i] += coef[0] * vx[i];
}

// vx = r, vy = p, vz = v.
@compute @workgroup_size(64)
fn update_direction(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&vy) {
        return;
    }
    vy[i] = vx[i] + coef[0] * (vy[i] - coef[1] * vz[i]);
}
