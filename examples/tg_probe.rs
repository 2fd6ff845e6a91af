//! Taylor-Green probe: run N steps at a given CFL and print per-step max_div,
//! max |p - p_exact|, max-speed error and the per-step growth of the divergence.
//!
//!     cargo run --release --example tg_probe -- CFL DX T_END [shift 0|1] [rc 0|1]

use isph::config::parse_case;
use isph::particles::Kind;
use isph::scheme::Simulation;
use std::f64::consts::PI;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let cfl: f64 = a.first().map_or(0.25, |s| s.parse().unwrap());
    let dx: f64 = a.get(1).map_or(0.02, |s| s.parse().unwrap());
    let t_end: f64 = a.get(2).map_or(2.0, |s| s.parse().unwrap());
    let shift = a.get(3).is_none_or(|s| s == "1");
    let rc = a.get(4).is_none_or(|s| s == "1");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/cases/verification/taylor-green.toml"
    ))
    .unwrap();
    let mut case = parse_case(&text, "tg.toml").unwrap();
    case.resolution.dx = dx;
    case.time.cfl = cfl;
    case.time.t_end = t_end;
    case.shifting.enabled = shift;
    case.rhie_chow.enabled = rc;
    // INTEGRATOR=verlet: the second-order step (`[time] integrator`).
    if std::env::var("INTEGRATOR").as_deref() == Ok("verlet") {
        case.time.integrator = isph::config::Integrator::Verlet;
    }
    let mut sim = Simulation::new(case);
    let nu = sim.params.nu;
    let mut prev = 0.0;
    let mut worst: f64 = 0.0;
    let every = std::env::var("EVERY")
        .ok()
        .map_or(10, |s| s.parse().unwrap());
    while sim.t < t_end - 1e-12 {
        let st = match sim.advance() {
            Ok(s) => s,
            Err(e) => {
                println!("FAILED at t {:.4} step {}: {e}", sim.t, sim.step);
                println!("worst max-speed error {worst:.5}");
                std::process::exit(1);
            }
        };
        let p = &sim.particles;
        let decay = (-8.0 * PI * PI * nu * sim.t).exp();
        let (mut pmax, mut perr) = (0.0f64, 0.0f64);
        let mut pmean = 0.0;
        let mut nf = 0.0;
        for i in 0..p.len() {
            if p.kind[i] == Kind::Fluid {
                pmean += p.p[i];
                nf += 1.0;
            }
        }
        pmean /= nf;
        for i in 0..p.len() {
            if p.kind[i] == Kind::Fluid {
                // p = -(cos 4 pi x + cos 4 pi y)/4 e^{-16 pi^2 nu t} for u = sin 2pi x cos 2pi y
                let pe =
                    -0.25 * ((4.0 * PI * p.x[i]).cos() + (4.0 * PI * p.y[i]).cos()) * decay * decay;
                pmax = pmax.max((p.p[i] - pmean).abs());
                perr = perr.max((p.p[i] - pmean - pe).abs());
            }
        }
        let err = (st.max_speed - decay).abs() / decay;
        let loc = if std::env::var("LOC").is_ok() {
            sim.refresh_neighbours(isph::scheme::Order::Keep);
            let p = &sim.particles;
            let mut d = vec![0.0; p.len()];
            isph::operators::divergence(&p.u, &p.v, &p.vol, &sim.lists, &sim.geo, &mut d);
            let k = (0..p.len())
                .max_by(|&a, &b| d[a].abs().total_cmp(&d[b].abs()))
                .unwrap();
            let nb = sim.lists.of(k).len();
            let rmin = sim
                .lists
                .of(k)
                .iter()
                .map(|q| q.r2().sqrt())
                .fold(1.0, f64::min);
            let gmin = (0..p.len())
                .flat_map(|i| sim.lists.of(i).iter().map(|q| q.r2().sqrt()))
                .fold(1.0, f64::min);
            format!(" | global rmin/dx {:.3} | at x^n+1: div {:.3e} at ({:.3},{:.3}) nb {nb} rmin/dx {:.3}", gmin / dx, d[k], p.x[k], p.y[k], rmin / dx)
        } else {
            String::new()
        };
        worst = worst.max(err);
        if sim.step.is_multiple_of(every) || sim.step < 12 {
            println!(
                "step {:5} t {:.4} dt {:.5} max_div {:.3e} growth {:.3} |p| {:.4} |p-pe| {:.4e} speed_err {:+.5} p_it {}",
                sim.step,
                sim.t,
                st.dt,
                st.max_div,
                if prev > 0.0 { st.max_div / prev } else { 0.0 },
                pmax,
                perr,
                (st.max_speed - decay) / decay,
                st.pressure.iterations
            );
            if !loc.is_empty() {
                println!("{loc}");
            }
        }
        prev = st.max_div;
    }
    println!("DONE t {:.4} worst max-speed error {worst:.5}", sim.t);
}
