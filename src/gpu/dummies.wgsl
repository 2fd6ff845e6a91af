// dummies: scheme::boundary::update_dummies (section 2.3), one thread per particle: a
// wall dummy takes its wall particle's pressure corrected for the body force along
// their separation, p_d = p_b + g . (x_d - x_b) (the minimum image), and no-slip
// u = 0; a wall particle u = 0; an inlet dummy its inlet boundary particle's pressure.
// A dummy's link is never a dummy, so no thread reads what another writes.
// Kinds as particles::Kind's u8 values (pressure_rows.wgsl).
@group(0) @binding(0) var<storage, read> kind: array<u32>;
@group(0) @binding(1) var<storage, read> link: array<u32>;
@group(0) @binding(2) var<storage, read> x: array<f64>;
@group(0) @binding(3) var<storage, read> y: array<f64>;
// [g_x, g_y, period_x, period_y] (a period 0 where that axis is not periodic).
@group(0) @binding(4) var<storage, read> params: array<f64>;
@group(0) @binding(5) var<storage, read_write> u: array<f64>;
@group(0) @binding(6) var<storage, read_write> v: array<f64>;
@group(0) @binding(7) var<storage, read_write> p: array<f64>;

const WALL: u32 = 1u;
const WALL_DUMMY: u32 = 2u;
const INLET_DUMMY: u32 = 4u;

// Rust's f64::round (lists.wgsl).
fn round_away(t: f64) -> f64 {
    let r = trunc(t);
    if abs(t - r) >= 0.5lf {
        return r + sign(t);
    }
    return r;
}

// Periodicity::min_image along one axis of period l (periodic when l > 0).
fn min_image(d: f64, l: f64) -> f64 {
    if l > 0.0lf {
        return d - l * round_away(d / l);
    }
    return d;
}

@compute @workgroup_size(64)
fn dummies(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&kind) {
        return;
    }
    let k = kind[i];
    if k == WALL_DUMMY {
        let b = link[i];
        let ddx = min_image(x[i] - x[b], params[2]);
        let ddy = min_image(y[i] - y[b], params[3]);
        p[i] = p[b] + params[0] * ddx + params[1] * ddy;
        u[i] = 0.0lf;
        v[i] = 0.0lf;
    } else if k == WALL {
        u[i] = 0.0lf;
        v[i] = 0.0lf;
    } else if k == INLET_DUMMY {
        p[i] = p[link[i]];
    }
}
