//! Refinement zones end to end (issue 10, paper section 2.8): a run whose particles
//! split into a zone and merge out of it keeps what the exact solution keeps.

use isph::config::parse_case;
use isph::particles::Kind;
use isph::scheme::Simulation;

/// A fully periodic 4 x 4 box (dx 0.1) of uniform stream (1, 0) through a level-1
/// zone in its middle: the exact solution is the stream itself.
fn stream_box(steps: usize) -> String {
    format!(
        "name = \"zone-stream\"\n[domain]\nx = [0.0, 4.0]\ny = [0.0, 4.0]\n\
         left = \"periodic\"\nright = \"periodic\"\nbottom = \"periodic\"\ntop = \"periodic\"\n\
         [[fluid]]\nx = [0.0, 4.0]\ny = [0.0, 4.0]\n\
         [[zone]]\nx = [1.5, 2.5]\ny = [1.5, 2.5]\nlevel = 1\n\
         [physics]\nre = 100.0\ninitial_velocity = \"uniform\"\n\
         [resolution]\ndx = 0.1\n[time]\nt_end = 10.0\nmax_steps = {steps}\n\
         [free_surface]\nenabled = false\n"
    )
}

/// The uniform stream stays uniform through the zone boundaries while particles split
/// and merge: velocity error below 1% of U (the done-when of issue 10), fluid volume to
/// the round-off of its sum, and the pass's momentum per volume that of the stream.
/// Eq. 31 reproduces a constant and every operator of a constant field is zero, so
/// the error is round-off; the bound is the issue's.
#[test]
fn uniform_stream_through_zone_boundaries_stays_uniform() {
    let case = parse_case(&stream_box(60), "stream.toml").unwrap();
    let mut sim = Simulation::new(case);
    let v0: f64 = sim.particles.vol.iter().sum();
    let (mut splits, mut merges) = (0, 0);
    for _ in 0..60 {
        let st = sim.advance().unwrap();
        splits += st.refine.splits;
        merges += st.refine.merges;
        let r = st.refine;
        for t in [r.before, r.after_split, r.after_merge] {
            // Momentum per volume of a uniform stream: round-off of the sums, 1e-12.
            assert!((t.momentum[0] / t.volume - 1.0).abs() < 1e-12, "{r:?}");
            assert!(t.momentum[1].abs() < 1e-12 * t.volume, "{r:?}");
        }
    }
    assert!(
        splits > 20 && merges > 20,
        "{splits} splits, {merges} merges"
    );
    let p = &sim.particles;
    let err = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| (p.u[i] - 1.0).hypot(p.v[i]))
        .fold(0.0, f64::max);
    assert!(err < 0.01, "max velocity error {err:e}");
    let v: f64 = p.vol.iter().sum();
    // n ~ 1600 additions in another order: 1e-12 relative.
    assert!((v / v0 - 1.0).abs() < 1e-12, "volume {v} vs {v0}");
}

/// A still tank of water 1.2 deep (walls left, right and bottom, dx 0.05) with a
/// level-1 zone inside the water, clear of the walls by the required margin.
fn still_tank_with_zone() -> String {
    "name = \"zone-tank\"\n[domain]\nx = [0.0, 2.0]\ny = [0.0, 1.6]\nleft = \"wall\"\n\
     right = \"wall\"\nbottom = \"wall\"\ntop = \"open\"\n\
     [[fluid]]\nx = [0.0, 2.0]\ny = [0.0, 1.2]\n\
     [[zone]]\nx = [0.7, 1.3]\ny = [0.4, 0.9]\nlevel = 1\n\
     [physics]\nre = 100.0\ngravity = [0.0, -1.0]\ninitial_pressure = \"hydrostatic\"\n\
     [resolution]\ndx = 0.05\n[time]\nt_end = 10.0\n"
        .to_owned()
}

/// Across the size transition of a zone the pressure solve keeps the hydrostatic
/// field: after 100 steps every fluid particle below the surface layer, the ones within
/// a support of the zone edge included, is within 1% of rho g H of rho g (y_top - y)
/// (the bound for the pressure jump; measured: 0.02%).
#[test]
fn still_tank_keeps_hydrostatic_pressure_across_a_zone_edge() {
    let case = parse_case(&still_tank_with_zone(), "tank.toml").unwrap();
    let mut sim = Simulation::new(case);
    for _ in 0..100 {
        sim.advance().unwrap();
    }
    let (depth, top) = (1.2, 1.2 - 0.025);
    let zone = &sim.zones.rects[0];
    let p = &sim.particles;
    let (mut worst, mut worst_edge, mut near_edge) = (0.0f64, 0.0f64, 0);
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid || p.y[i] > 1.0 {
            continue;
        }
        let e = (p.p[i] - (top - p.y[i])).abs() / depth;
        worst = worst.max(e);
        let inside = zone.contains(p.x[i], p.y[i]);
        let to_edge = if inside {
            (p.x[i] - zone.x[0])
                .min(zone.x[1] - p.x[i])
                .min(p.y[i] - zone.y[0])
                .min(zone.y[1] - p.y[i])
        } else {
            zone.distance(p.x[i], p.y[i])
        };
        if to_edge < 2.0 * 0.065 {
            near_edge += 1;
            worst_edge = worst_edge.max(e);
        }
    }
    assert!(near_edge > 50, "{near_edge} particles near the zone edge");
    assert!(
        worst < 0.01 && worst_edge < 0.01,
        "{worst:e} {worst_edge:e}"
    );
}

/// A zone that reaches through the free surface of a still tank: the detection (each
/// particle scanning at its own h) marks the top layer of both sizes, and nothing more
/// than two of its own spacings below the surface, at the start and after 30 steps.
#[test]
fn free_surface_detection_across_a_zone() {
    let text = still_tank_with_zone().replace(
        "x = [0.7, 1.3]\ny = [0.4, 0.9]",
        "x = [0.7, 1.3]\ny = [0.8, 1.5]",
    );
    let case = parse_case(&text, "tank.toml").unwrap();
    let mut sim = Simulation::new(case);
    for round in 0..2 {
        let p = &sim.particles;
        let (mut top_fine, mut top_coarse) = (0, 0);
        for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid) {
            let s = p.vol[i].sqrt();
            let below = 1.2 - p.y[i];
            if p.is_free_surface(i) {
                assert!(
                    below < 2.0 * s,
                    "round {round}: surface particle {below:.4} deep"
                );
            } else {
                // The top layer lies half a spacing below the surface line (setup), and
                // moves by far less than a spacing in 30 steps at rest.
                assert!(
                    below > 0.75 * s,
                    "round {round}: top-layer particle interior"
                );
            }
            if below < 0.75 * s {
                if p.h[i] < 0.06 {
                    top_fine += 1;
                } else {
                    top_coarse += 1;
                }
            }
        }
        assert!(top_fine > 15 && top_coarse > 20, "{top_fine} {top_coarse}");
        for _ in 0..30 {
            sim.advance().unwrap();
        }
    }
}

/// A Taylor-Green vortex array in the periodic unit box (dx 1/40, Re 100) with a level-1
/// zone [0.3, 0.7]^2 in its middle: the vortices carry particles around, across the
/// zone's edges and back, so that they split and merge with fields that are not
/// constant (eq. 31 then interpolates real gradients).
fn vortices_through_a_zone(steps: usize) -> String {
    format!(
        "name = \"zone-vortices\"\n[domain]\nx = [0.0, 1.0]\ny = [0.0, 1.0]\n\
         left = \"periodic\"\nright = \"periodic\"\nbottom = \"periodic\"\ntop = \"periodic\"\n\
         [[fluid]]\nx = [0.0, 1.0]\ny = [0.0, 1.0]\n\
         [[zone]]\nx = [0.3, 0.7]\ny = [0.3, 0.7]\nlevel = 1\n\
         [physics]\nre = 100.0\ninitial_velocity = \"taylor-green\"\n\
         initial_pressure = \"taylor-green\"\n\
         [resolution]\ndx = 0.025\n[time]\nt_end = 100.0\nmax_steps = {steps}\n\
         [free_surface]\nenabled = false\n"
    )
}

/// Fluid volume through a long run across zones (the done-when of issue 10: changes by
/// less than 0.2%): the vortices of [`vortices_through_a_zone`] for 250 steps (t = 0.94;
/// particles near the vortices' rims go most of the way round, and many cross the
/// zone's edges both ways). The bound is the (the paper's section 2.8 quotes 0.2% for
/// an interpolating refinement); by construction a split gives V/3, V/3 and V - 2V/3
/// and a merge the sum, so the change is round-off (measured: 1.6e-15). The vortices
/// must stay vortices: the largest speed stays within 10% of the exact decay
/// e^{-8 pi^2 t / Re} (measured: 1.6% low; a pass that broke the fields would show).
#[test]
fn fluid_volume_through_a_long_run_across_zones() {
    let steps = 250;
    let case = parse_case(&vortices_through_a_zone(steps), "vortices.toml").unwrap();
    let mut sim = Simulation::new(case);
    let fluid = |p: &isph::particles::Particles| -> f64 {
        (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(|i| p.vol[i])
            .sum()
    };
    let v0 = fluid(&sim.particles);
    let (mut splits, mut merges) = (0, 0);
    for _ in 0..steps {
        let st = sim.advance().unwrap();
        splits += st.refine.splits;
        merges += st.refine.merges;
    }
    let p = &sim.particles;
    let change = (fluid(p) / v0 - 1.0).abs();
    assert!(change < 2e-3, "fluid volume changed by {change:e}");
    // That the run crosses the zone edges both ways, many times (measured: 124 splits
    // and 48 merges; a merge waits until its particle is (2/3) 2 h outside).
    assert!(
        splits > 50 && merges > 20,
        "{splits} splits, {merges} merges"
    );
    let t = sim.t;
    let umax = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| p.u[i].hypot(p.v[i]))
        .fold(0.0, f64::max);
    let exact = (-8.0 * std::f64::consts::PI.powi(2) * t / 100.0).exp();
    assert!(
        (umax / exact - 1.0).abs() < 0.1,
        "t {t}: max speed {umax} against {exact}; volume change {change:e}"
    );
    eprintln!("t {t}: volume change {change:e}, {splits} splits, {merges} merges, max speed {umax} (exact {exact})");
}
