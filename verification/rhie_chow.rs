//! The Rhie-Chow filter (eqs. 24-26) in the whole step: it removes a checkerboard
//! pressure (the reason it exists), and in a steady Stokes flow its work is on the wall
//! pressure that the surface force integrates (README, "The Rhie-Chow filter's
//! dependence on dt").

use isph::config::{parse_case, Case};
use isph::particles::Kind;
use isph::scheme::Simulation;
use isph::testing::Tank;

fn with_filter(mut c: Case, on: bool) -> Case {
    c.rhie_chow.enabled = on;
    c
}

/// A tank at rest (1 x 1, dx 0.05, hydrostatic) with a checkerboard of amplitude `eps`
/// added to the pressure of the fluid particles at least 3 spacings from the walls and
/// the surface: the amplitude of the checkerboard left after `steps` steps, measured on
/// the same particles against the hydrostatic start.
fn checkerboard_left(on: bool, eps: f64, steps: usize) -> f64 {
    let dx = 0.05;
    let tank = Tank {
        name: "checkerboard",
        width: 1.0,
        height: 1.2,
        depth: 1.0,
        dx,
        t_end: 1.0,
        max_steps: None,
    };
    let c = with_filter(parse_case(&tank.toml(), "tank.toml").unwrap(), on);
    let mut sim = Simulation::new(c);
    let p = &sim.particles;
    let inner = |i: usize| {
        p.kind[i] == Kind::Fluid
            && p.x[i] > 3.0 * dx
            && p.x[i] < 1.0 - 3.0 * dx
            && p.y[i] > 3.0 * dx
            && p.y[i] < 1.0 - 3.0 * dx
    };
    // (-1)^(ix + iy) on the lattice the particles start on.
    let sign = |x: f64, y: f64| {
        let k = (x / dx).floor() as i64 + (y / dx).floor() as i64;
        if k % 2 == 0 {
            1.0
        } else {
            -1.0
        }
    };
    // By stable id (`Particles::id`): the first step reorders the particles.
    let set: std::collections::HashMap<u32, (f64, f64)> = (0..p.len())
        .filter(|&i| inner(i))
        .map(|i| (p.id[i], (sign(p.x[i], p.y[i]), p.p[i])))
        .collect();
    let p = &mut sim.particles;
    for i in 0..p.len() {
        if let Some(&(s, _)) = set.get(&p.id[i]) {
            p.p[i] += eps * s;
        }
    }
    for _ in 0..steps {
        sim.advance().unwrap();
    }
    let p = &sim.particles;
    let left: f64 = (0..p.len())
        .filter_map(|i| set.get(&p.id[i]).map(|&(s, p0)| s * (p.p[i] - p0)))
        .sum();
    left / set.len() as f64
}

/// A checkerboard of 0.1 (a tenth of the bed's hydrostatic pressure) on a tank at rest:
/// the filter removes it within two steps (on a full isotropic support the filter of the
/// checkerboard is the pressure equation's own Laplacian of it, so the increment is minus
/// the checkerboard, kappa = 1, `operators::rhie_chow_divergence`), and without the
/// filter it stays (the wide gradient of eq. 3 does not see it, so nothing in the step
/// acts on it). Measured: 0.0000 left with the filter, 0.0998 without. Bounds: 5% left
/// with the filter (a filter at kappa 0.5 would leave 25%), at least 90% without.
#[test]
fn the_filter_removes_a_checkerboard_pressure_from_a_tank_at_rest() {
    let eps = 0.1;
    let with = checkerboard_left(true, eps, 2);
    let without = checkerboard_left(false, eps, 2);
    assert!(
        with.abs() < 0.05 * eps,
        "with the filter {with} of {eps} left"
    );
    assert!(
        without > 0.9 * eps,
        "without the filter {without} of {eps} left"
    );
}

/// The Stokes array of `verification/cylinder_array.rs` (square array, solid fraction
/// 0.05, body force 0.01, Re = 1, no shifting) at `n` spacings across, run to t = 12 at
/// the CFL number `cfl` with the filter off: the surface-integrated force over the
/// momentum balance f L^2 there, and after one more step with the filter on.
fn array_without_the_filter(n: usize, cfl: f64) -> (f64, f64) {
    let (text, l, force) = crate::cylinder_array::array_case(n, false, Some(cfl));
    let t_end = crate::cylinder_array::T_END;
    let c = with_filter(parse_case(&text, "array.toml").unwrap(), false);
    let mut sim = Simulation::new(c);
    while sim.t < t_end {
        sim.advance().unwrap();
    }
    let measure = |sim: &Simulation| {
        let (fc, _) = sim.body_forces()[0].clone();
        // Cd = 2 Fx / D with D = 1.
        0.5 * fc.cd / (force * l * l)
    };
    let off = measure(&sim);
    // One step with the filter from the filter-free steady state: the plain increment
    // dp0 is about 0 there, so p takes minus the filter's increment (the filtered
    // pressure of this state) and u only dt times its gradient.
    sim.case.rhie_chow.enabled = true;
    sim.advance().unwrap();
    (off, measure(&sim))
}

/// The Stokes array without the filter has its surface force off the momentum balance
/// (+4.8% and +5.5% at cfl 0.2 and 0.1, measured; the dynamics do not need the filter:
/// the resistance F/(mu U) is 14.77 and 14.75, against 14.82 and 14.78 with it), and a
/// single filtered step from that state brings it to +1.2% and +0.9% (with the filter
/// throughout -0.1% and +0.9%). So what the array needs the filter for is the wall
/// pressure the surface integral reads, not the flow. Bound: the 2% of
/// `cylinder_array.rs` (surface quadrature and interpolation error), both ways.
#[test]
fn the_arrays_surface_force_needs_only_the_filtered_pressure() {
    let (off, once) = array_without_the_filter(20, 0.2);
    assert!(
        off - 1.0 > 0.02,
        "without the filter: surface / balance {off}"
    );
    assert!(
        (once - 1.0).abs() < 0.02,
        "one filtered step: surface / balance {once}"
    );
}
