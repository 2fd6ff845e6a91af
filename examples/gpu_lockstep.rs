//! The GPU backend against the CPU backend step by step on a case file: the free-running
//! difference of the two, and the one-step difference of a GPU step taken from the CPU's
//! own state (with its kept preconditioners), which is what the GPU injects per step.
//!
//! `cargo run --release --example gpu_lockstep -- CASE.toml STEPS [FROM]`
#[cfg(feature = "gpu")]
fn main() {
    use isph::config::parse_case;
    use isph::gpu::backend::GpuBackend;
    use isph::particles::{Kind, Particles};
    use isph::scheme::Simulation;
    let a: Vec<String> = std::env::args().skip(1).collect();
    let text = std::fs::read_to_string(&a[0]).unwrap();
    let steps: usize = a[1].parse().unwrap();
    let from: usize = a.get(2).map_or(0, |s| s.parse().unwrap());
    let case = parse_case(&text, &a[0]).unwrap();
    let gpu = isph::gpu::shared().unwrap();
    let mut cpu = Simulation::new(case.clone());
    let mut dev = Simulation::new(case.clone());
    dev.set_backend(Box::new(GpuBackend::new(gpu, &case).unwrap()));
    let diff = |a: &Particles, b: &Particles| {
        let mut w = (0.0f64, 0usize);
        for i in 0..a.len() {
            if a.kind[i] == Kind::Fluid {
                let d = (a.u[i] - b.u[i]).abs().max((a.v[i] - b.v[i]).abs());
                if d > w.0 {
                    w = (d, i);
                }
            }
        }
        w
    };
    for k in 1..=steps {
        let probe = (k > from).then(|| {
            let mut s = Simulation::from_state(
                case.clone(),
                cpu.particles.clone(),
                cpu.t,
                cpu.step,
                cpu.initial_dt,
            );
            s.set_backend(Box::new(GpuBackend::new(gpu, &case).unwrap()));
            s.restore_solver_state(&cpu.solver_state()).unwrap();
            s
        });
        let sc = cpu.advance().unwrap();
        dev.advance().unwrap();
        dev.download();
        let free = diff(&cpu.particles, &dev.particles);
        if let Some(mut s) = probe {
            let sg = s.advance().unwrap();
            s.download();
            let (d, i) = diff(&cpu.particles, &s.particles);
            let p = &cpu.particles;
            println!(
                "step {k} t {:.5} free-run max|du| {:.3e} (at id {} x {:.4} y {:.4}) one-step max|du| {d:.3e} at id {} x {:.4} y {:.4} pressure iters cpu {} gpu {} max_div cpu {:.6e} gpu {:.6e}",
                cpu.t,
                free.0,
                p.id[free.1],
                p.x[free.1],
                p.y[free.1],
                p.id[i],
                p.x[i],
                p.y[i],
                sc.pressure.iterations,
                sg.pressure.iterations,
                sc.max_div,
                sg.max_div
            );
        }
    }
}

#[cfg(not(feature = "gpu"))]
fn main() {
    eprintln!("built without the `gpu` feature");
}
