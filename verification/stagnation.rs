//! The front stagnation point of a cylinder in a uniform stream at Re = 180 (issue 11:
//! the Table 1 case at dx 0.2 lost a fluid particle through the cylinder at t = 0.65).

use isph::config::parse_case;
use isph::particles::Kind;
use isph::scheme::Simulation;
use isph::testing::Channel;

/// A uniform stream (U = 1, inlet left, outlet right at p = 0, periodic sides 4.2 D
/// apart) onto a cylinder (D = 1) at the origin, Re = 180, dx = 0.2, no gravity, no free
/// surface. `x0` is the inlet's x: at x0 = -4 the lattice has a point at (-0.5, 0), a
/// fluid particle on the wall line at the front stagnation point (as in the Table 1
/// case at dx 0.2); at x0 = -4.1 the first particle on the axis is the regular first
/// layer, half a spacing in front of the wall line.
fn stream_onto_a_cylinder(x0: f64) -> Simulation {
    let channel = Channel::stagnation_stream(x0, 2.0);
    Simulation::new(parse_case(&channel.toml(), "stagnation.toml").unwrap())
}

/// The smallest distance of a fluid particle from the cylinder's centre.
fn nearest_fluid(sim: &Simulation) -> f64 {
    let p = &sim.particles;
    (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| p.x[i].hypot(p.y[i]))
        .fold(f64::MAX, f64::min)
}

/// No fluid particle reaches the ring of the body's boundary particles (r = R - dx/2 =
/// 0.4) up to t = 2, from either lattice. Bound: the wall line is at r = 0.5 and the
/// boundary particles half a spacing behind it; a fluid particle at the ring sits on
/// the wall's own pressure unknowns and has passed every push the wall can give it.
///
/// Fails today (issue 11, README "The stagnation point at Re = 180"): the fluid particle
/// on the axis goes through the cylinder at t = 0.45 (x0 = -4) and t = 1.0 (x0 = -4.1).
/// Measured (probe runs of this case, not in this test): with the Rhie-Chow filter off
/// the nearest approach is r = 0.444 and 0.451 and both runs pass t = 3.
#[test]
#[ignore = "issue 11: fails until the wall rows stop the stagnation-point particle (README)"]
fn no_fluid_particle_enters_the_cylinder_at_the_front_stagnation_point() {
    for x0 in [-4.0, -4.1] {
        let mut sim = stream_onto_a_cylinder(x0);
        let mut closest = f64::MAX;
        while sim.t < 2.0 {
            if let Err(e) = sim.advance() {
                panic!("x0 {x0}: t = {:.3}: {e}", sim.t);
            }
            closest = closest.min(nearest_fluid(&sim));
        }
        assert!(
            closest > 0.4,
            "x0 {x0}: a fluid particle reached r = {closest:.4}"
        );
    }
}
