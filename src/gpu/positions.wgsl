// The position updates of src/scheme/positions.rs, one thread per particle; this file
// is the prelude of positions_intermediate.wgsl (eq. 9) and positions_final.wgsl
// (eq. 14): the periodic wrap and which kinds move. Kinds as particles::Kind's u8
// values.
//
// prm = [dt, xmin, xmax, ymin, ymax, periodic_x, periodic_y] (the flags 0 or 1).

const WALL: u32 = 1u;
const WALL_DUMMY: u32 = 2u;
const FLUID: u32 = 0u;

// positions::moves: fluid, inlet and outlet particles move; walls and dummies are fixed.
fn moves(k: u32) -> bool {
    return k != WALL && k != WALL_DUMMY;
}

// Rust's f64 % (fmod, exact) for |t| < 2 l: t itself below l, else t - l (or t + l),
// exact by Sterbenz's lemma (l <= |t| <= 2 l). (WGSL's % is t - l trunc(t / l), not
// exact.) A move of two periods or more in one step, a run gone wrong, takes WGSL's.
fn fmod(t: f64, l: f64) -> f64 {
    let a = abs(t);
    if a < l {
        return t;
    }
    if a < 2.0lf * l {
        return t - sign(t) * l;
    }
    return t % l;
}

// Periodicity::wrap along one axis: lo + (v - lo).rem_euclid(hi - lo) when periodic.
// rem_euclid(l) = r = t % l, plus l where r < 0.
fn wrap(v: f64, lo: f64, hi: f64, periodic: f64) -> f64 {
    if periodic == 0.0lf {
        return v;
    }
    let l = hi - lo;
    var r = fmod(v - lo, l);
    if r < 0.0lf {
        r = r + l;
    }
    return lo + r;
}
