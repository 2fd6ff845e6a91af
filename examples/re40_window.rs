//! The Re = 40 cylinder of `isph validate cylinder-steady` measured over a fixed window, for
//! comparing two builds (issue 9's "Cd, L/D and separation change by less than 0.2%").
//!
//! `RHIE_CHOW=off` disables the Rhie-Chow filter (eqs. 24-26; `[rhie_chow] enabled =
//! false`) to test whether the filter's factor dt is what moves the steady result with
//! the step (README, "The Rhie-Chow filter's dependence on dt"); then, after the
//! window, one more step with the filter on gives the force with the filtered pressure
//! of the filter-free flow (stderr). Unset keeps the case's.
//!
//! `validate` stops each run once its drag is steady and reads the wake length and the
//! separation angle off the last state, so two builds whose steps differ by round-off stop
//! at different times and read a different instant of the particles' noise. Here every
//! run goes to the same `t_end`; Cd is the time mean over the last `window` time units, and
//! L/D and the separation angle are means of samples taken once per time unit over the
//! same window. A control run with the CFL number scaled by (1 + `cfl_eps`) gives the
//! spread that a round-off-sized change of the step alone makes.
//!
//! `cargo run --release --example re40_window -- DX HEIGHT UPSTREAM DOWNSTREAM T_END WINDOW [CFL_EPS]`
//! prints one JSON line; `INTEGRATOR=verlet` runs the velocity-Verlet step. It uses only the library calls that `validate::run_one` uses, so it
//! builds unchanged against older commits (the baseline e3c8a2d).
use isph::config::parse_case;
use isph::diagnostics::wake;
use isph::neighbours::{self, CellGrid};
use isph::scheme::Simulation;
use std::time::Instant;

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("arguments are numbers"))
        .collect();
    assert!(
        a.len() == 6 || a.len() == 7,
        "usage: re40_window DX HEIGHT UPSTREAM DOWNSTREAM T_END WINDOW [CFL_EPS]"
    );
    let (dx, h, up, down, t_end, window) = (a[0], a[1], a[2], a[3], a[4], a[5]);
    let eps = a.get(6).copied().unwrap_or(0.0);
    // INTEGRATOR=verlet: the second-order step (`[time] integrator`), by text so that this
    // still builds against commits that lack the key.
    let text = match std::env::var("INTEGRATOR").as_deref() {
        Ok(name) => isph::validate::RE40.replacen(
            "[time]\n",
            &format!("[time]\nintegrator = \"{name}\"\n"),
            1,
        ),
        Err(_) => isph::validate::RE40.to_string(),
    };
    let mut case = parse_case(&text, "cylinder-re40.toml").expect("case");
    case.resolution.dx = dx;
    case.time.t_end = t_end;
    case.time.cfl *= 1.0 + eps;
    case.domain.y = [-0.5 * h, 0.5 * h];
    case.domain.x = [-up, down];
    for f in &mut case.fluid {
        f.y = case.domain.y;
        f.x = case.domain.x;
    }
    if std::env::var("RHIE_CHOW").as_deref() == Ok("off") {
        case.rhie_chow.enabled = false;
    }
    let isph::config::Body::Circle { centre, diameter } = case.bodies[0];
    let rc_on = case.rhie_chow.enabled;
    let mut sim = Simulation::new(case);
    let start = Instant::now();
    let t0 = t_end - window;
    let (mut cd, mut cdp, mut cdv, mut cl, mut span) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut ld, mut sep) = (Vec::new(), Vec::new());
    let mut next_sample = t0;
    while sim.t < t_end {
        let t_before = sim.t;
        sim.advance().expect("step");
        let (f, surface) = sim.body_forces()[0].clone();
        // Time means by the rectangle rule on the step's own dt, over [t0, t_end].
        if sim.t > t0 {
            let w = sim.t - t_before.max(t0);
            cd += w * f.cd;
            cdp += w * f.cd_p;
            cdv += w * f.cd_v;
            cl += w * f.cl;
            span += w;
        }
        if sim.t >= next_sample {
            next_sample += 1.0;
            let p = &sim.particles;
            let grid = CellGrid::build(&p.x, &p.y, neighbours::max_support(&p.h), &sim.period);
            if let Some(l) = wake::wake_length(p, &grid, &sim.period, centre, diameter, 0.25 * dx) {
                ld.push(l);
            }
            if let Some(s) = wake::separation_angle(&surface) {
                sep.push(s);
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let sd = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len().max(2) - 1) as f64).sqrt()
    };
    // With the filter off: one more step with the filter, from the filter-free flow at
    // t_end. Its increment is then dp0 - phi with dp0 about 0 (a steady flow), so p takes
    // minus the filter's increment: the filtered pressure of the filter-free flow.
    if !sim.case.rhie_chow.enabled {
        let (before, _) = sim.body_forces()[0].clone();
        sim.case.rhie_chow.enabled = true;
        sim.advance().expect("step with the filter");
        let (after, _) = sim.body_forces()[0].clone();
        eprintln!(
            "filter off at t_end: cd {:.4} (p {:.4}, v {:.4}); one step with the filter: cd {:.4} (p {:.4}, v {:.4})",
            before.cd, before.cd_p, before.cd_v, after.cd, after.cd_p, after.cd_v
        );
    }
    println!(
        "{{\"dx\": {dx}, \"height\": {h}, \"x\": [{}, {down}], \"t_end\": {t_end}, \"window\": {window}, \"cfl_eps\": {eps}, \"rhie_chow\": {}, \"particles\": {}, \"steps\": {}, \"cd\": {}, \"cd_p\": {}, \"cd_v\": {}, \"cl\": {}, \"wake_length\": {}, \"wake_length_sd\": {}, \"separation_deg\": {}, \"separation_sd\": {}, \"samples\": {}, \"wall_s\": {:.1}}}",
        -up,
        rc_on,
        sim.particles.len(),
        sim.step,
        cd / span,
        cdp / span,
        cdv / span,
        cl / span,
        mean(&ld),
        sd(&ld),
        mean(&sep),
        sd(&sep),
        ld.len(),
        start.elapsed().as_secs_f64()
    );
}
