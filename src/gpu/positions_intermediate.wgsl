// intermediate_position: scheme::positions::intermediate_position, eq. (9):
// x* = x^n + dt u^n for every particle that moves (fluid, inlet, outlet), wrapped into
// the periodic box; walls and dummies stay. In place on (x, y).
@group(0) @binding(0) var<storage, read> kind: array<u32>;
@group(0) @binding(1) var<storage, read> u: array<f64>;
@group(0) @binding(2) var<storage, read> v: array<f64>;
@group(0) @binding(3) var<storage, read> prm: array<f64>;
@group(0) @binding(4) var<storage, read_write> x: array<f64>;
@group(0) @binding(5) var<storage, read_write> y: array<f64>;

@compute @workgroup_size(64)
fn intermediate_position(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&kind) || !moves(kind[i]) {
        return;
    }
    let dt = prm[0];
    x[i] = wrap(x[i] + dt * u[i], prm[1], prm[2], prm[5]);
    y[i] = wrap(y[i] + dt * v[i], prm[3], prm[4], prm[6]);
}
