// correct: the update of scheme::pressure::correct, eqs. (12) and (13), one thread per
// particle: fluid u^{n+1} = u* - dt grad dp, p^{n+1} = p^n + dp; wall, inlet boundary
// and outlet particles p^{n+1} = p^n + dp; dummies unchanged (dummies.wgsl refreshes
// them after). grad dp is gradient.wgsl's with air_pressure.wgsl's term added.
// Kinds as particles::Kind's u8 values (pressure_rows.wgsl).
@group(0) @binding(0) var<storage, read> kind: array<u32>;
@group(0) @binding(1) var<storage, read> gx: array<f64>;
@group(0) @binding(2) var<storage, read> gy: array<f64>;
@group(0) @binding(3) var<storage, read> dp: array<f64>;
// [dt].
@group(0) @binding(4) var<storage, read> dt: array<f64>;
@group(0) @binding(5) var<storage, read_write> u: array<f64>;
@group(0) @binding(6) var<storage, read_write> v: array<f64>;
@group(0) @binding(7) var<storage, read_write> p: array<f64>;

const FLUID: u32 = 0u;
const WALL: u32 = 1u;
const INLET_BOUNDARY: u32 = 3u;
const OUTLET: u32 = 5u;

@compute @workgroup_size(64)
fn correct(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&kind) {
        return;
    }
    let k = kind[i];
    if k == FLUID {
        u[i] -= dt[0] * gx[i];
        v[i] -= dt[0] * gy[i];
        p[i] += dp[i];
    } else if k == WALL || k == INLET_BOUNDARY || k == OUTLET {
        p[i] += dp[i];
    }
}
