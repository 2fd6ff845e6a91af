//! Whole-solver verification cases with closed-form answers
//! (validation/reference/validation-targets.md section 3). Each runs a coarse version
//! of the case file in cases/verification/ so the suite stays fast.

use isph::config::{parse_case, Case, Laplacian};
use isph::particles::Kind;
use isph::scheme::Simulation;
use std::f64::consts::PI;

fn case(text: &str) -> Case {
    parse_case(text, "test.toml").unwrap()
}

fn load(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/cases/verification/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

/// Override `resolution.dx` (and optionally t_end) of a case file's text.
fn with_dx(text: &str, dx: f64) -> Case {
    let mut c = case(text);
    c.resolution.dx = dx;
    c
}

fn run_to(sim: &mut Simulation, t: f64) {
    while sim.t < t - 1e-12 {
        sim.advance()
            .unwrap_or_else(|e| panic!("step {} t {}: {e}", sim.step, sim.t));
    }
}

/// Series solution of Poiseuille start-up between plates y = 0 and y = L
/// (Morris, Fox & Zhu 1997; validation-targets.md section 3).
pub fn poiseuille(y: f64, t: f64, f: f64, nu: f64, l: f64) -> f64 {
    let mut u = f / (2.0 * nu) * y * (l - y);
    for n in 0..200 {
        let m = (2 * n + 1) as f64;
        u -= 4.0 * f * l * l / (nu * PI.powi(3) * m.powi(3))
            * (m * PI * y / l).sin()
            * (-m * m * PI * PI * nu * t / (l * l)).exp();
    }
    u
}

/// Relative L2 error of u against the series over fluid particles, at the current time.
fn poiseuille_error(sim: &Simulation) -> f64 {
    let p = &sim.particles;
    let f = sim.params.gx;
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] == Kind::Fluid {
            let ue = poiseuille(p.y[i], sim.t, f, sim.params.nu, 1.0);
            num += (p.u[i] - ue).powi(2) + p.v[i].powi(2);
            den += ue * ue;
        }
    }
    (num / den).sqrt()
}

/// Poiseuille start-up with `laplacian`: relative L2 error below 1% at three times
/// including steady state at dx = 0.025, and smaller than at dx = 0.05 (the no-slip
/// extrapolation and the SPH Laplacian are both consistent, so the error must fall
/// with dx).
fn poiseuille_startup(laplacian: Laplacian) {
    let text = load("poiseuille.toml");
    let times = [0.2, 0.6, 3.0];
    let mut errs = Vec::new();
    for dx in [0.05, 0.025] {
        let mut c = with_dx(&text, dx);
        c.operators.laplacian = laplacian;
        let mut sim = Simulation::new(c);
        let mut e = Vec::new();
        for &t in &times {
            run_to(&mut sim, t);
            e.push(poiseuille_error(&sim));
        }
        // Every row off the walls has the correction (the walls' dummies fill the
        // support); Schwaiger rows never count as singular.
        assert_eq!(sim.geo.lap_singular, 0);
        errs.push(e);
    }
    eprintln!(
        "poiseuille ({laplacian:?}) errors dx=0.05: {:?}, dx=0.025: {:?}",
        errs[0], errs[1]
    );
    for k in 0..times.len() {
        assert!(errs[1][k] < 0.01, "t = {}: error {}", times[k], errs[1][k]);
        assert!(errs[1][k] < errs[0][k], "t = {}: {:?}", times[k], errs);
    }
}

#[test]
fn poiseuille_startup_matches_series_and_converges() {
    poiseuille_startup(Laplacian::Schwaiger);
}

/// The consistent Laplacian (Fatehi & Manzari, `[operators] laplacian =
/// "fatehi-manzari"`) meets the same bounds through the same no-slip walls.
#[test]
fn poiseuille_startup_with_the_consistent_laplacian() {
    poiseuille_startup(Laplacian::FatehiManzari);
}

/// Hydrostatic tank with the consistent Laplacian: its free-surface rows are given
/// back to Schwaiger's (truncated support, `operators::laplacian_surface_fallback`),
/// and the tank keeps the bounds of the Schwaiger test at dx = 0.05: bottom pressure
/// within 1% of rho g H, surface flat within 0.1 dx, exactly the top layer flagged.
#[test]
fn hydrostatic_tank_with_the_consistent_laplacian() {
    let mut c = with_dx(&load("hydrostatic-tank.toml"), 0.05);
    c.operators.laplacian = Laplacian::FatehiManzari;
    let sim = Simulation::new(c);
    let p = &sim.particles;
    let surface = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid && p.is_free_surface(i))
        .count();
    assert!(sim.geo.lap_surface >= surface && surface > 0);
    assert!((0..p.len()).all(|i| !(p.is_free_surface(i) && sim.geo.lap_consistent[i])));
    let t = tank_with(0.05, 3.0, Laplacian::FatehiManzari);
    eprintln!(
        "hydrostatic (fatehi-manzari): p error {:.2e}, max speed {:.2e}",
        t.bottom_pressure_error, t.max_speed
    );
    assert!(
        t.bottom_pressure_error < 0.01,
        "{}",
        t.bottom_pressure_error
    );
    assert!(t.surface_spread < 0.1, "{}", t.surface_spread);
    assert_eq!(t.flagged_not_top, 0);
    assert_eq!(t.top_not_flagged, 0);
}

/// Largest fluid speed.
fn max_speed(sim: &Simulation) -> f64 {
    let p = &sim.particles;
    (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| p.u[i].hypot(p.v[i]))
        .fold(0.0, f64::max)
}

struct Tank {
    bottom_pressure_error: f64,
    max_speed: f64,
    surface_spread: f64,
    flagged_not_top: usize,
    top_not_flagged: usize,
}

/// Hydrostatic tank measurements: the bottom pressure error over (1, t), the rest after
/// running to t. Depth H is measured from the wall line to the top particle layer,
/// where ISPH imposes p = 0.
fn tank(dx: f64, t: f64) -> Tank {
    tank_with(dx, t, Laplacian::Schwaiger)
}

/// Relative error of the pressure at the wall line y = 0 under the middle half of the
/// tank against rho g H: each boundary particle of the bed (y = -dx/2) and each fluid
/// particle of the first layer (y < dx) gives p(0) = p_i + rho g y_i, its own pressure
/// taken hydrostatically to the wall line, and the error is that of their mean. The
/// plain mean of their pressures is p(0) only while as many fluid particles as boundary
/// particles lie in the window and the first layer sits exactly dx/2 above the wall line:
/// a first-layer particle that drifts across x = 0.25 or 0.75 moved it by about
/// rho g dx^2 / 2 (3.2e-4 and 6.6e-4 at dx 0.025 for one and two particles, `cargo run
/// --release --example tank_contact -- 0.025 10`), and the first layer rising 0.03 dx by
/// -1.9e-4 at dx 0.0125, while the pressures themselves stayed within 3e-5 of
/// hydrostatic.
fn bottom_pressure_error(sim: &Simulation, dx: f64, depth: f64) -> f64 {
    let p = &sim.particles;
    let g = -sim.params.gy;
    let (mut s, mut c) = (0.0, 0);
    for i in 0..p.len() {
        let mid = p.x[i] > 0.25 && p.x[i] < 0.75;
        let near = (p.kind[i] == Kind::Wall && p.ny[i] == 1.0)
            || (p.kind[i] == Kind::Fluid && p.y[i] < dx);
        if mid && near {
            s += p.p[i] + g * p.y[i];
            c += 1;
        }
    }
    (s / c as f64 - g * depth).abs() / (g * depth)
}

/// As [`tank`], with the Laplacian `laplacian`.
fn tank_with(dx: f64, t: f64, laplacian: Laplacian) -> Tank {
    let mut c = with_dx(&load("hydrostatic-tank.toml"), dx);
    c.operators.laplacian = laplacian;
    let mut sim = Simulation::new(c);
    let top = sim
        .particles
        .y
        .iter()
        .zip(&sim.particles.kind)
        .filter(|(_, &k)| k == Kind::Fluid)
        .map(|(y, _)| *y)
        .fold(0.0, f64::max);
    // The largest error after the first step's relaxation (t = 1 sqrt(H/g)), every step:
    // one snapshot at t could fall on a zero crossing of a slow drift.
    let mut p_error = 0.0f64;
    while sim.t < t - 1e-12 {
        sim.advance()
            .unwrap_or_else(|e| panic!("step {} t {}: {e}", sim.step, sim.t));
        if sim.t >= 1.0 {
            p_error = p_error.max(bottom_pressure_error(&sim, dx, top));
        }
    }
    let p = &sim.particles;
    let g = -sim.params.gy;
    let fs: Vec<usize> = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid && p.is_free_surface(i))
        .collect();
    let ys: Vec<f64> = fs.iter().map(|&i| p.y[i]).collect();
    let mean = ys.iter().sum::<f64>() / ys.len() as f64;
    let spread = ys.iter().map(|y| (y - mean).abs()).fold(0.0, f64::max);
    let is_top = |i: usize| p.y[i] > top - 0.5 * dx;
    Tank {
        bottom_pressure_error: p_error,
        max_speed: max_speed(&sim) / (g * top).sqrt(),
        surface_spread: spread / dx,
        flagged_not_top: fs.iter().filter(|&&i| !is_top(i)).count(),
        top_not_flagged: (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid && is_top(i) && !p.is_free_surface(i))
            .count(),
    }
}

/// Hydrostatic tank: bottom pressure within 1% of rho g H at every step of t in (1, 3)
/// (after the first step's relaxation; `bottom_pressure_error`), and falling with dx by
/// at least a factor 2 (first order: the error follows the slow drift of the level that
/// the contact-line current drives; measured 9.8e-5 at dx = 0.05, 3.3e-5 at 0.025, and
/// 8.8e-6 at 0.0125 sampled every 0.25 by `cargo run --release --example tank_contact --
/// 0.0125 3`); at t = 3 sqrt(H/g), the surface flat (every free-surface particle within
/// 0.1 dx of the mean level) and exactly the top layer flagged. The spurious current sits at the two
/// contact lines and falls with dx (measured 2.81e-3 at dx = 0.05, 1.06e-3 at 0.025 of
/// sqrt(gH) at t = 3; the case file's dx = 0.0125 meets the 1e-3 sqrt(gH) target,
/// 3.1e-4 at t = 3): asserted here as falling by at least a factor 1.6 (first order, 2,
/// less a margin for the transient) and below 2e-3 at dx = 0.025.
#[test]
fn hydrostatic_tank_stays_at_rest_with_hydrostatic_pressure() {
    let coarse = tank(0.05, 3.0);
    let fine = tank(0.025, 3.0);
    eprintln!(
        "hydrostatic: p error {:.2e}/{:.2e}, max speed {:.2e}/{:.2e}",
        coarse.bottom_pressure_error, fine.bottom_pressure_error, coarse.max_speed, fine.max_speed
    );
    for t in [&coarse, &fine] {
        assert!(
            t.bottom_pressure_error < 0.01,
            "{}",
            t.bottom_pressure_error
        );
        assert!(t.surface_spread < 0.1, "{}", t.surface_spread);
        assert_eq!(t.flagged_not_top, 0);
        assert_eq!(t.top_not_flagged, 0);
    }
    assert!(
        coarse.bottom_pressure_error / fine.bottom_pressure_error > 2.0,
        "{} {}",
        coarse.bottom_pressure_error,
        fine.bottom_pressure_error
    );
    assert!(fine.max_speed < 2e-3, "{}", fine.max_speed);
    assert!(
        coarse.max_speed / fine.max_speed > 1.6,
        "{} {}",
        coarse.max_speed,
        fine.max_speed
    );
}

/// Taylor-Green vortex at Re = 100 with shifting on: the kinetic energy decays as
/// exp(-16 pi^2 t / Re); the fitted rate over the first half-life
/// (t_half = ln 2 Re / (16 pi^2) = 0.44) is within 2% of theory.
#[test]
fn taylor_green_energy_decays_at_the_viscous_rate() {
    let mut sim = Simulation::new(case(&load("taylor-green.toml")));
    let re = sim.case.physics.re;
    let rate = 16.0 * PI * PI / re;
    let t_half = std::f64::consts::LN_2 / rate;
    let ke = |s: &Simulation| {
        let p = &s.particles;
        (0..p.len())
            .map(|i| 0.5 * p.vol[i] * (p.u[i] * p.u[i] + p.v[i] * p.v[i]))
            .sum::<f64>()
    };
    let (mut ts, mut ls) = (vec![0.0], vec![ke(&sim).ln()]);
    while sim.t < t_half {
        sim.advance().unwrap();
        ts.push(sim.t);
        ls.push(ke(&sim).ln());
    }
    let n = ts.len() as f64;
    let (mt, ml) = (ts.iter().sum::<f64>() / n, ls.iter().sum::<f64>() / n);
    let slope = ts
        .iter()
        .zip(&ls)
        .map(|(t, l)| (t - mt) * (l - ml))
        .sum::<f64>()
        / ts.iter().map(|t| (t - mt).powi(2)).sum::<f64>();
    eprintln!("taylor-green: rate {} theory {}", -slope, rate);
    assert!(
        (-slope - rate).abs() < 0.02 * rate,
        "rate {} theory {rate}",
        -slope
    );
}

/// Periodic Taylor-Green, no Dirichlet row: the pressure equation is singular and its
/// Laplacian is not symmetric, so a pinned row used to collect the whole inconsistency
/// of the source as an uncorrected divergence at one particle (`scheme::compatibility`).
/// Measured at dx = 0.02, cfl = 0.25, shifting and Rhie-Chow off: with the pin, max
/// |div u| grew from 3.2e-3 at step 1 to 8.7e-2 at step 8, on the pinned particle
/// (it followed the pin when the pin was moved); with the pinned row closed it stays at
/// 1.6e-3 to 3.4e-3 over ten steps. Bound: 1e-2, three times that (the lattice
/// disorder of ten steps), which the pinned-row growth passed at step 4 (1.4e-2).
#[test]
fn periodic_pressure_equation_leaves_no_divergence_at_a_pinned_row() {
    let mut c = case(&load("taylor-green.toml"));
    c.time.cfl = 0.25;
    c.shifting.enabled = false;
    c.rhie_chow.enabled = false;
    let mut sim = Simulation::new(c);
    for _ in 0..10 {
        let d = sim.advance().unwrap().max_div;
        assert!(d < 1e-2, "step {}: max_div {d}", sim.step);
    }
}

/// Taylor-Green at dx = 0.02 and cfl = 0.25 (dt = 0.0065) through the squeeze at the
/// hyperbolic stagnation points (the lattice there closes as exp(-2 pi t)): with the
/// shifting limit of the time step (`scheme::time_step`) the run passes t = 0.3 with
/// the max speed within 2% of exp(-8 pi^2 t / Re). Without it the shift overshot the
/// nearest spacing once particles came within 0.4 dx, and every cfl >= 0.19 blew up at
/// t = 0.17 (time step collapsed). Measured with the limit: 1.1% at t = 0.3.
#[test]
fn taylor_green_survives_the_squeeze_at_cfl_025() {
    let mut c = case(&load("taylor-green.toml"));
    c.time.cfl = 0.25;
    let mut sim = Simulation::new(c);
    let nu = sim.params.nu;
    while sim.t < 0.3 {
        let st = sim
            .advance()
            .unwrap_or_else(|e| panic!("step {} t {}: {e}", sim.step, sim.t));
        let decay = (-8.0 * PI * PI * nu * sim.t).exp();
        let err = (st.max_speed - decay).abs() / decay;
        assert!(err < 0.02, "t {}: max-speed error {err}", sim.t);
    }
}

/// Collapsing column (cases/dam-break.toml) at dx = 0.04: the bed ahead of the column
/// has no fluid and no pressure row until the front reaches it. It used to keep the
/// hydrostatic value it was set up with (rho g H = 2 under a column of height 2), and
/// the front hit a pressure step of 2 over one spacing: particles at the toe reached
/// speed 13 and one left through the bed at t = 0.63. With dry walls at p = 0
/// (`boundary::dry_walls_to_zero`) the run passes t = 1 with the front below twice
/// the shallow-water front speed 2 sqrt(g H) (measured: max speed 1.6 by t = 1).
#[test]
fn dam_break_front_meets_a_dry_bed_at_zero_pressure() {
    let mut c = case(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/cases/dam-break.toml"))
            .unwrap(),
    );
    c.resolution.dx = 0.04;
    let mut sim = Simulation::new(c);
    let bound = 2.0 * 2.0 * (2.0f64).sqrt();
    while sim.t < 1.0 {
        let st = sim
            .advance()
            .unwrap_or_else(|e| panic!("step {} t {}: {e}", sim.step, sim.t));
        assert!(
            st.max_speed < bound,
            "t {}: max speed {}",
            sim.t,
            st.max_speed
        );
    }
}

/// Contact line (src/scheme/contact.rs): walls whose fluid neighbours are all at the free
/// surface never pull. Dam break at dx = 0.04 to t = 1.5 (the front slides along the bed,
/// and a film is left on the left wall): after every step every such wall has p at or
/// above its static bound p_s = rho g . (x_b - x_s) (to round-off: the condition sets
/// p = p_s where the fluid separates). Without the condition the bed under the toe is
/// below it by t = 0.17 (p = 0.008 against p_s = 0.044); at dx = 0.02 such walls reached
/// p = -0.25, and at dx = 0.04 a particle pulled into the left wall left the domain.
#[test]
fn dam_break_contact_walls_never_pull() {
    let mut c = case(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/cases/dam-break.toml"))
            .unwrap(),
    );
    c.resolution.dx = 0.04;
    let mut sim = Simulation::new(c);
    let g = (sim.params.gx, sim.params.gy);
    let mut seen = 0;
    while sim.t < 1.5 {
        sim.advance()
            .unwrap_or_else(|e| panic!("step {} t {}: {e}", sim.step, sim.t));
        let walls = isph::scheme::contact::contact_walls(&sim.particles, &sim.lists, g);
        seen += walls.len();
        for &(i, ps) in &walls {
            let p = &sim.particles;
            // p^n + (p_s - p^n) rounds: 1e-12 of the pressure scale rho g H = 2.
            assert!(
                p.p[i] >= ps - 1e-12,
                "t {}: contact wall at ({:.3}, {:.3}) has p = {} below p_s = {ps}",
                sim.t,
                p.x[i],
                p.y[i],
                p.p[i]
            );
        }
    }
    // The check is not empty: contact walls exist along the way.
    assert!(seen > 100, "{seen}");
}

/// The toe of the dam break at dx = 0.02 (src/scheme/free_surface.rs, `add_air_pressure`):
/// with the plain corrected gradient the rows beside the surface at the toe had a
/// pressure spike compress its own particle ((D G)_ii > 0, the incremental projection's
/// feedback mu < 0 there, growing from 0 to 7 rows) and the run stopped at t = 1.15
/// ("time step collapsed", |p| ~ 10^3 at the toe). With the air term it passed t = 1.5,
/// the front past x = 2.7, and stopped at 1.65 (a shifting ghost laid into the fluid
/// across a gap of air, `shifting::ghosts_into`); with that fixed, at 1.32 (the
/// Rhie-Chow filter's printed weights at cut supports, `operators::rhie_chow_divergence`)
/// and then at 1.75 (splash rows with lambda_min <= 0.2 left interior,
/// `free_surface::SURELY_SURFACE`). With all three it runs to t = 2.67, the impact on
/// the far wall; asserted to t = 2.3. (With the droplet rule, the corner boundary
/// particles, the rarefied-patch estimate of `add_air_pressure` and the lone-pair
/// weights it reaches t = 2.88, where a splash particle leaves through the open top.)
#[test]
fn dam_break_toe_passes_t_2_3_at_dx_0_02() {
    let mut c = case(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/cases/dam-break.toml"))
            .unwrap(),
    );
    c.resolution.dx = 0.02;
    let mut sim = Simulation::new(c);
    run_to(&mut sim, 2.3);
}

/// Each corner of a walled tank has a boundary particle of its own, half a spacing behind
/// both wall lines, with the diagonal normal and its wall line through the domain's
/// corner (`setup::add_walls`). With a dummy there, fluid running into the corner moved
/// away from the last boundary particle of each wall, both rows answered with expansion,
/// and nothing pushed it back: the dam break at dx = 0.02 lost a particle through the
/// bed at x = 4.016 at t = 2.24 (3.07 at dx 0.04 with the corner rows, 2.61 without).
#[test]
fn tank_corners_are_boundary_particles_facing_the_corner() {
    let mut c = case(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/cases/dam-break.toml"))
            .unwrap(),
    );
    let dx = 0.04;
    c.resolution.dx = dx;
    let sim = Simulation::new(c);
    let p = &sim.particles;
    let h = std::f64::consts::FRAC_1_SQRT_2;
    for (x, y, nx) in [(-0.5 * dx, -0.5 * dx, h), (4.0 + 0.5 * dx, -0.5 * dx, -h)] {
        let i = (0..p.len())
            .find(|&i| (p.x[i] - x).abs() < 1e-9 && (p.y[i] - y).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no particle at ({x}, {y})"));
        assert_eq!(p.kind[i], Kind::Wall, "({x}, {y})");
        assert!((p.nx[i] - nx).abs() < 1e-12 && (p.ny[i] - h).abs() < 1e-12);
        // Its wall point x_b + d n is the domain's corner.
        let (cx, cy) = (x + p.wall_dist[i] * p.nx[i], y + p.wall_dist[i] * p.ny[i]);
        assert!(
            (cx - x.round()).abs() < 1e-12 && cy.abs() < 1e-12,
            "({cx}, {cy})"
        );
    }
}

/// The dam break at dx = 0.04 through the impact on the far wall (the front meets it at
/// t = 2.2, the run-up and the first splashes follow): to t = 2.6 with the droplet rule
/// (`free_surface`), the corner boundary particles (`setup`) and the linear estimate of
/// a rarefied patch (`add_air_pressure`). Before them it stopped at t = 2.37, a
/// particle through the right wall. It now stops at 2.64, where a splash particle
/// leaves the 3 high tank through its open top.
#[test]
fn dam_break_passes_the_far_wall_impact_at_dx_0_04() {
    let mut c = case(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/cases/dam-break.toml"))
            .unwrap(),
    );
    c.resolution.dx = 0.04;
    let mut sim = Simulation::new(c);
    run_to(&mut sim, 2.6);
}

/// Small-amplitude standing wave (a/d = 0.02) in a tank of length L = 2, depth d = 1,
/// mode k = pi/L: the period of the surface elevation at the left wall is within 2% of
/// linear theory, omega^2 = g k tanh(k d).
#[test]
fn standing_wave_period_matches_linear_theory() {
    let c = case(&load("standing-wave.toml"));
    let g = -c.physics.gravity[1];
    let k = c.fluid[0].surface_wave.unwrap().wavenumber;
    let d = c.fluid[0].y[1] - c.fluid[0].y[0];
    let period = 2.0 * PI / (g * k * (k * d).tanh()).sqrt();
    let mut sim = Simulation::new(c);
    let dx = sim.params.dx;
    let level = |s: &Simulation| {
        let p = &s.particles;
        let v: Vec<f64> = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid && p.is_free_surface(i) && p.x[i] < 2.0 * dx)
            .map(|i| p.y[i])
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (mut ts, mut ys) = (vec![0.0], vec![level(&sim)]);
    while sim.t < 1.6 * period {
        sim.advance().unwrap();
        ts.push(sim.t);
        ys.push(level(&sim));
    }
    // Mean level over the record, then downward zero crossings interpolated linearly:
    // the first is near T/4, the next near 5T/4.
    let mean = {
        let m = ys.iter().sum::<f64>() / ys.len() as f64;
        m
    };
    let mut crossings = Vec::new();
    for k in 1..ys.len() {
        let (a, b) = (ys[k - 1] - mean, ys[k] - mean);
        if a > 0.0 && b <= 0.0 {
            crossings.push(ts[k - 1] + (ts[k] - ts[k - 1]) * a / (a - b));
        }
    }
    assert!(crossings.len() >= 2, "crossings {crossings:?}");
    let measured = crossings[1] - crossings[0];
    eprintln!("standing wave: period {measured} theory {period}");
    assert!(
        (measured - period).abs() < 0.02 * period,
        "period {measured} theory {period}"
    );
}
