//! Taylor-Green: which stage of the step changes the vortex's amplitude (issue 8).
//! Each step the amplitude A = sum V u . U(x) / sum V |U(x)|^2 of the particles'
//! velocity on the exact mode U = (-cos 2pi x sin 2pi y, sin 2pi x cos 2pi y) (`setup`) at
//! their current positions is taken after every stage, and the log ratios are summed
//! per stage over the run; the exact decay is -8 pi^2 nu t, all of it viscous.
//!
//!     cargo run --release --example tg_stages -- CFL DX T_END

use isph::config::parse_case;
use isph::particles::{Kind, Particles};
use isph::scheme::{Backend, CpuBackend, Simulation, StepContext};
use std::f64::consts::PI;

fn amplitude(p: &Particles) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid {
            continue;
        }
        let (x, y) = (2.0 * PI * p.x[i], 2.0 * PI * p.y[i]);
        let (ux, uy) = (-x.cos() * y.sin(), x.sin() * y.cos());
        num += p.vol[i] * (p.u[i] * ux + p.v[i] * uy);
        den += p.vol[i] * (ux * ux + uy * uy);
    }
    num / den
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let cfl: f64 = a.first().map_or(0.25, |s| s.parse().unwrap());
    let dx: f64 = a.get(1).map_or(0.02, |s| s.parse().unwrap());
    let t_end: f64 = a.get(2).map_or(2.0, |s| s.parse().unwrap());
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/cases/verification/taylor-green.toml"
    ))
    .unwrap();
    let mut case = parse_case(&text, "tg.toml").unwrap();
    case.resolution.dx = dx;
    case.time.cfl = cfl;
    case.time.t_end = t_end;
    // SHIFTC=k scales the shifting coefficient (eq. 34's C).
    if let Ok(k) = std::env::var("SHIFTC") {
        case.shifting.coefficient *= k.parse::<f64>().unwrap();
    }
    let mut sim = Simulation::new(case);
    let nu = sim.params.nu;
    let mut b = CpuBackend::default();
    // Summed log ratios: x* (eq. 9), predictor (eq. 10), correction (eqs. 12-13),
    // x^{n+1} (eq. 14), shifting (eqs. 32-36).
    let names = ["x*", "predictor", "correction", "x^n+1", "shifting"];
    let mut sum = [0.0f64; 5];
    while sim.t < t_end - 1e-12 {
        let dt = sim.time_step();
        let reorder = sim.step.is_multiple_of(isph::scheme::REORDER_INTERVAL);
        let (_, mut s, ctx) = sim.parts(dt);
        if reorder {
            b.reorder(&mut s, &ctx);
        }
        let mut amp = [0.0f64; 6];
        amp[0] = amplitude(s.particles);
        // XSTAR=half: eq. (9)'s x* at the half step, x^n + dt/2 u^n; XSTAR=zero: x* = x^n.
        let half = StepContext {
            dt: match std::env::var("XSTAR").as_deref() {
                Ok("half") => 0.5 * dt,
                Ok("zero") => 0.0,
                _ => dt,
            },
            ..ctx
        };
        b.intermediate_positions(&mut s, &half);
        amp[1] = amplitude(s.particles);
        b.neighbours(&mut s, &ctx);
        b.free_surface(&mut s, &ctx);
        b.open_boundary_values(&mut s, &ctx);
        b.dry_walls(&mut s, &ctx);
        b.dummies(&mut s, &ctx);
        b.predictor(&mut s, &ctx).unwrap();
        amp[2] = amplitude(s.particles);
        b.pressure_increment(&mut s, &ctx).unwrap();
        b.correction(&mut s, &ctx);
        amp[3] = amplitude(s.particles);
        b.final_positions(&mut s, &ctx);
        amp[4] = amplitude(s.particles);
        b.shifting(&mut s, &ctx);
        amp[5] = amplitude(s.particles);
        if sim.step < 2 {
            println!("step {} amplitudes {amp:?}", sim.step);
        }
        for k in 0..5 {
            sum[k] += (amp[k + 1] / amp[k]).ln();
        }
        sim.t += dt;
        sim.step += 1;
    }
    let exact = -8.0 * PI * PI * nu * sim.t;
    let total: f64 = sum.iter().sum();
    println!(
        "cfl {cfl} dx {dx} t {:.4} steps {}: ln(A/A0) {total:.5} exact {exact:.5} excess {:.5}",
        sim.t,
        sim.step,
        total - exact
    );
    for k in 0..5 {
        println!("  {:>10}: {:+.5}", names[k], sum[k]);
    }
}
