//! Stokes flow through a periodic square array of cylinders, driven by a body force: an
//! end-to-end check of the curved no-slip wall, the viscous and pressure coupling around
//! a body, and the force integration, against Sangani & Acrivos (1982, Int. J.
//! Multiphase Flow 8, 193, Table 1, square array): F / (mu U) = 15.56 at solid fraction
//! phi = 0.05.
//!
//! Conventions. Sangani & Acrivos drive the flow by a mean pressure gradient G and give
//! the force on a cylinder F = G L^2 (L the cell side) against the superficial velocity
//! U = (1/L^2) x the integral of u over the fluid. A body force f on the fluid is the
//! same flow with G = f (p = -f x + a periodic part). Our force integration subtracts the
//! "hydrostatic" field f . x of the body force before integrating (forces.rs), i.e. it
//! integrates the periodic part plus the buoyancy-like f pi R^2, which is exactly
//! Sangani & Acrivos' F = f L^2 = the momentum balance of the cell.

use isph::config::parse_case;
use isph::particles::Kind;
use isph::scheme::Simulation;

struct Array {
    /// F / (mu U) from the body force and the measured superficial velocity.
    resistance: f64,
    /// The surface-integrated force over the momentum balance f L^2.
    surface_over_balance: f64,
}

/// Sangani & Acrivos (1982), Table 1, square array at phi = 0.05.
const SANGANI_ACRIVOS_PHI_005: f64 = 15.56;

/// The square array's periodic cell (solid fraction 0.05, one cylinder of D = 1) at `n`
/// spacings across, Re = 1, body force 0.01 along x, to t = 12, at the CFL number `cfl`
/// (None: the default): the case file, the cell's side L and the body force f.
pub fn array_case(n: usize, shifting: bool, cfl: Option<f64>) -> (String, f64, f64) {
    let phi: f64 = 0.05;
    let r = 0.5;
    let l = (std::f64::consts::PI * r * r / phi).sqrt();
    // A whole number of spacings across the periodic cell, or the lattice leaves a seam.
    let dx = l / n as f64;
    // Re = 1 (nu = 1) and f = 0.01 give U ~ 0.01: Reynolds number 0.01, Stokes flow.
    let f = 0.01;
    let cfl = cfl.map_or(String::new(), |c| format!("cfl = {c:?}\n"));
    let text = format!(
        r#"name = "cylinder-array"
[domain]
x = [{x0:?}, {x1:?}]
y = [{x0:?}, {x1:?}]
left = "periodic"
right = "periodic"
bottom = "periodic"
top = "periodic"
[[fluid]]
x = [{x0:?}, {x1:?}]
y = [{x0:?}, {x1:?}]
[[body]]
shape = "circle"
centre = [0.0, 0.0]
diameter = 1.0
[physics]
re = 1.0
gravity = [{f:?}, 0.0]
reference_velocity = 1.0
[resolution]
dx = {dx:?}
[time]
t_end = {T_END:?}
{cfl}[free_surface]
enabled = false
[shifting]
enabled = {shifting}
"#,
        x0 = -0.5 * l,
        x1 = 0.5 * l,
    );
    (text, l, f)
}

/// The mean flow spins up with time constant (L^2 - pi R^2) / (nu F/(mu U)) ~ 0.96;
/// t = 12 is 12 of them (steady to 1e-5).
pub const T_END: f64 = 12.0;

/// Run the cell with `n` particle spacings across it to steady state.
fn array(n: usize, shifting: bool) -> Array {
    let (text, l, f) = array_case(n, shifting, None);
    let dx = l / n as f64;
    let t_end = T_END;
    let mut sim = Simulation::new(parse_case(&text, "array.toml").unwrap());
    let nu = sim.params.nu;
    while sim.t < t_end {
        sim.advance().unwrap();
    }
    let p = &sim.particles;
    let flux: f64 = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| p.u[i] * p.vol[i])
        .sum();
    let u_s = flux / (l * l);
    let (fc, _) = sim.body_forces()[0].clone();
    // Cd = 2 Fx / D with D = 1.
    let fx = 0.5 * fc.cd;
    let a = Array {
        resistance: f * l * l / (nu * u_s),
        surface_over_balance: fx / (f * l * l),
    };
    eprintln!(
        "cylinder array n = {n} (dx = {dx:.4}), shifting {shifting}: F/(mu U) {:.3} (Sangani & Acrivos {SANGANI_ACRIVOS_PHI_005}), surface force / f L^2 {:.4}",
        a.resistance, a.surface_over_balance
    );
    a
}

/// Without shifting (at Re = 0.01 the particles barely move, so the lattice stays as
/// laid out): the resistance converges to Sangani & Acrivos' at first order (measured
/// -4.0% at 20 spacings across the cell, -2.0% at 40), asserted as within 3% at 40 and
/// the error falling by at least 1.5 (first order, 2, less a margin); the
/// surface-integrated force matches the momentum balance to within the surface
/// quadrature and interpolation error (measured +0.7% and -0.4%; asserted 2%).
///
/// This test also decided the Rhie-Chow filter's reach at walls: applied only between
/// fluid particles (leaving out the pairs with wall and dummy particles, whose pressures
/// are Neumann copies), the surface force stops converging (+4.2%, +4.4% at 20, 40),
/// so the filter stays over all pairs as eq. (24) writes it.
///
/// With shifting on (measured, not asserted here): the resistance is as close (-0.9% at
/// 40, -0.3% at 80) but the surface integral converges more slowly, 0.946 and 0.966 of
/// f L^2 (the viscous part drops, the pressure part does not), with no gap forming at
/// the wall: a discretisation error of the shear fit on shifted particles.
#[test]
fn stokes_flow_through_a_square_array_of_cylinders() {
    let coarse = array(20, false);
    let fine = array(40, false);
    let err = |a: &Array| (a.resistance / SANGANI_ACRIVOS_PHI_005 - 1.0).abs();
    assert!(err(&fine) < 0.03, "resistance error {}", err(&fine));
    assert!(
        err(&coarse) / err(&fine) > 1.5,
        "resistance errors {} -> {}",
        err(&coarse),
        err(&fine)
    );
    for a in [&coarse, &fine] {
        assert!(
            (a.surface_over_balance - 1.0).abs() < 0.02,
            "surface force / f L^2 = {}",
            a.surface_over_balance
        );
    }
}
