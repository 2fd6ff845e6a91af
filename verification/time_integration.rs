//! The time integration of the step (`[time] integrator`): the order in dt of the paper's
//! step (eqs. 9, 14) and of the velocity-Verlet step, and the Taylor-Green figure of
//! issue 8 (max-speed error at cfl 0.25, 0.1 and 0.05).
//!
//! Mechanism (README, method notes): the paper's step carries each particle's velocity
//! along the chord x^n + dt u^n and projects once at x*. For a steady Euler flow the
//! carried field differs from the flow at x* by dt grad p, which the projection removes,
//! plus O(dt^2) terms that are not gradients, which it does not: per step the vortex
//! loses c dt^2 of its amplitude (for Taylor-Green, <(u u : grad grad) u, u>/2 / <u, u>
//! = -pi^2 U^2 per unit time squared at wavenumber 2 pi), so the error over a fixed
//! time is first order in dt. Velocity Verlet applies half the impulse from the
//! particle's own start-of-step acceleration (carried along the path, as the exact
//! Lagrangian acceleration is) and half from the projection at the end-of-step
//! position, which is then a gradient to O(dt^3): the error is second order.

use isph::config::{parse_case, Case, Integrator};
use isph::particles::Kind;
use isph::scheme::Simulation;
use std::f64::consts::PI;

fn taylor_green() -> Case {
    let text = std::fs::read_to_string(format!(
        "{}/cases/verification/taylor-green.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    parse_case(&text, "taylor-green.toml").unwrap()
}

/// The vortex's amplitude: the particles' velocity projected on the exact mode
/// (-cos 2 pi x sin 2 pi y, sin 2 pi x cos 2 pi y) of `setup` at their current positions.
fn amplitude(sim: &Simulation) -> f64 {
    let p = &sim.particles;
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] == Kind::Fluid {
            let (sx, cx) = (2.0 * PI * p.x[i]).sin_cos();
            let (sy, cy) = (2.0 * PI * p.y[i]).sin_cos();
            let (mx, my) = (-cx * sy, sx * cy);
            num += p.vol[i] * (p.u[i] * mx + p.v[i] * my);
            den += p.vol[i] * (mx * mx + my * my);
        }
    }
    num / den
}

/// End of the order runs: before the squeeze at the hyperbolic stagnation points
/// (t = 0.17), through which a fixed step of 0.005 or more loses the pressure solve as
/// the shifting limit of the time step is overridden (measured: the paper's step at dt
/// 0.01 at t = 0.14).
const T_END: f64 = 0.1;

/// Taylor-Green at dx = 0.02 to t = T_END with the fixed step `dt`: the amplitude at the
/// end.
fn amplitude_at_end(integrator: Integrator, dt: f64, rhie_chow: bool) -> f64 {
    let mut c = taylor_green();
    c.time.integrator = integrator;
    c.time.dt = Some(dt);
    c.rhie_chow.enabled = rhie_chow;
    let mut sim = Simulation::new(c);
    let steps = (T_END / dt).round() as usize;
    for _ in 0..steps {
        sim.advance()
            .unwrap_or_else(|e| panic!("{integrator:?} dt {dt}: step {}: {e}", sim.step));
    }
    amplitude(&sim)
}

/// The amplitude's changes between consecutive halvings of dt = 0.01, 0.005, 0.0025,
/// 0.00125 (cfl 0.38 to 0.05): the particles and operators are the same in every run,
/// so the spatial error cancels, and the ratio of consecutive changes is 2^order.
fn halving_differences(integrator: Integrator, rhie_chow: bool) -> [f64; 3] {
    let a = [0.01, 0.005, 0.0025, 0.00125].map(|dt| amplitude_at_end(integrator, dt, rhie_chow));
    let d = [a[1] - a[0], a[2] - a[1], a[3] - a[2]];
    eprintln!(
        "{integrator:?}, rhie-chow {rhie_chow}: amplitude {a:?}, changes {d:?}, orders {:.2} {:.2}",
        (d[0] / d[1]).log2(),
        (d[1] / d[2]).log2()
    );
    d
}

/// The order in dt of each integrator, Rhie-Chow off (its stabilising term is
/// proportional to dt, a first-order term of its own; see the next test).
/// Measured: paper 0.99, 0.99; verlet 2.10, 2.62.
/// Bounds: the paper's within 0.2 of 1 and Verlet's above 1.8 (0.2 below its nominal
/// order; the estimates of the paper's step sit within 0.01 of 1, so 0.2 is room for a
/// different machine's round-off in the pressure solves, not for a different order).
/// The paper's first-order coefficient agrees with the mechanism above: its change
/// 3.99e-3 from dt 0.01 to 0.005, over the amplitude 0.924 and the integral of U^2 over
/// [0, 0.1] (0.0921), is a loss of 9.4 dt per unit time, against pi^2 = 9.87 predicted.
#[test]
fn the_verlet_step_is_second_order_in_dt_and_the_papers_first() {
    let d = halving_differences(Integrator::Paper, false);
    for q in [(d[0] / d[1]).log2(), (d[1] / d[2]).log2()] {
        assert!((q - 1.0).abs() < 0.2, "paper: order {q}");
    }
    let d = halving_differences(Integrator::Verlet, false);
    for q in [(d[0] / d[1]).log2(), (d[1] / d[2]).log2()] {
        assert!(q > 1.8, "verlet: order {q}");
    }
}

/// With Rhie-Chow on (the default) the Verlet step keeps a first-order part, from the
/// stabilising term's factor dt, about 30 times smaller than the paper's step's error:
/// measured changes 4.4e-4, 1.4e-4, 5.0e-5 against 4.2e-3, 2.1e-3, 1.1e-3, ratios 0.11,
/// 0.067, 0.047. Bound: below 0.2 at every halving (the ratio falls as dt does, so the
/// largest dt is the tightest case; 0.2 is twice the measured 0.11 there).
#[test]
fn with_rhie_chow_the_verlet_steps_time_error_stays_a_fraction_of_the_papers() {
    let paper = halving_differences(Integrator::Paper, true);
    let verlet = halving_differences(Integrator::Verlet, true);
    for k in 0..3 {
        let r = (verlet[k] / paper[k]).abs();
        assert!(r < 0.2, "halving {k}: verlet/paper {r}");
    }
}

/// Issue 8's Taylor-Green figure: Re = 100, dx = 0.02, to t = 2, shifting on, the
/// largest max-speed error |max speed - e^{-8 pi^2 t/Re}| / e^{-8 pi^2 t/Re} (PySPH's
/// measure) at cfl 0.25 (dt 0.0065). Measured: paper 0.0277, verlet 0.0052; at cfl 0.1
/// 0.0111 / 0.0060, at 0.05 0.0078 / 0.0062 (`INTEGRATOR=paper|verlet cargo run
/// --release --example tg_probe -- CFL 0.02 2`). Bound: the 0.02.
#[test]
fn taylor_green_at_cfl_025_keeps_its_max_speed_within_2_percent_with_verlet() {
    let mut c = taylor_green();
    c.time.integrator = Integrator::Verlet;
    c.time.cfl = 0.25;
    c.time.t_end = 2.0;
    let mut sim = Simulation::new(c);
    let nu = sim.params.nu;
    let mut worst: f64 = 0.0;
    while sim.t < 2.0 - 1e-12 {
        let st = sim
            .advance()
            .unwrap_or_else(|e| panic!("step {} t {}: {e}", sim.step, sim.t));
        let decay = (-8.0 * PI * PI * nu * sim.t).exp();
        worst = worst.max((st.max_speed - decay).abs() / decay);
    }
    eprintln!("taylor-green, verlet, cfl 0.25: worst max-speed error {worst:.4}");
    assert!(worst <= 0.02, "worst max-speed error {worst}");
}
