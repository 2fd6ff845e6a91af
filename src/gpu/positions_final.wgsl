// final_position: scheme::positions::final_position, eq. (14): fluid
// x^{n+1} = x^n + dt (u^{n+1} + u^n)/2, inlet and outlet particles x^n + dt u^{n+1},
// each wrapped into the periodic box; walls and dummies keep x (in place on (x, y),
// which hold x* on entry, as the host store does).
@group(0) @binding(0) var<storage, read> kind: array<u32>;
@group(0) @binding(1) var<storage, read> x0: array<f64>;
@group(0) @binding(2) var<storage, read> y0: array<f64>;
@group(0) @binding(3) var<storage, read> u0: array<f64>;
@group(0) @binding(4) var<storage, read> v0: array<f64>;
@group(0) @binding(5) var<storage, read> u: array<f64>;
@group(0) @binding(6) var<storage, read> v: array<f64>;
@group(0) @binding(7) var<storage, read> prm: array<f64>;
@group(0) @binding(8) var<storage, read_write> x: array<f64>;
@group(0) @binding(9) var<storage, read_write> y: array<f64>;

@compute @workgroup_size(64)
fn final_position(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&kind) {
        return;
    }
    let k = kind[i];
    let dt = prm[0];
    if k == FLUID {
        // The CPU's order: x0 + ((0.5 dt) (u + u0)).
        x[i] = wrap(x0[i] + 0.5lf * dt * (u[i] + u0[i]), prm[1], prm[2], prm[5]);
        y[i] = wrap(y0[i] + 0.5lf * dt * (v[i] + v0[i]), prm[3], prm[4], prm[6]);
    } else if moves(k) {
        x[i] = wrap(x0[i] + dt * u[i], prm[1], prm[2], prm[5]);
        y[i] = wrap(y0[i] + dt * v[i], prm[3], prm[4], prm[6]);
    }
}
