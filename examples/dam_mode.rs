//! The dominant mode of the one-step pressure map at one step of a run from a
//! checkpoint: with the positions, free-surface flags and u^n of that step fixed,
//! p^{n+1} = J p^n + c (the predictor's grad p^n, the Rhie-Chow source and the solve
//! are linear in p^n; the contact walls' active set is held by the small perturbation).
//! Power iteration on J over the rows solved for (fluid off the surface, walls that see
//! fluid) gives its largest |z|: |z| > 1 is a pressure mode that grows step after step
//! (z < 0: period 2).
//!
//!     cargo run --release --example dam_mode -- CHECKPOINT STEPS [ITERS]
//!
//! runs STEPS ordinary steps from the checkpoint, then probes the next one. SURF=id,id
//! marks those fluid particles free surface (p = 0) before the probe; NORC=1 turns the
//! Rhie-Chow filter off.

use isph::checkpoint;
use isph::config::parse_case;
use isph::particles::{Kind, Particles};
use isph::scheme::{Backend, CpuBackend, Simulation, State, StepContext};

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let rs = checkpoint::read(std::path::Path::new(&a[0])).unwrap();
    let steps: usize = a.get(1).map_or(0, |s| s.parse().unwrap());
    let iters: usize = a.get(2).map_or(60, |s| s.parse().unwrap());
    let mut case = parse_case(&rs.case_toml, "ckpt").unwrap();
    if std::env::var("NORC").is_ok() {
        case.rhie_chow.enabled = false;
    }
    let mut sim = Simulation::from_state(case, rs.particles, rs.t, rs.step as usize, rs.initial_dt);
    let mut b = CpuBackend::default();
    for k in 0..=steps {
        let dt = sim.time_step();
        let reorder = sim.step.is_multiple_of(isph::scheme::REORDER_INTERVAL);
        let (step, t) = (sim.step, sim.t);
        let (_, mut s, ctx) = sim.parts(dt);
        if reorder {
            b.reorder(&mut s, &ctx);
        }
        b.intermediate_positions(&mut s, &ctx);
        b.neighbours(&mut s, &ctx);
        b.free_surface(&mut s, &ctx);
        b.open_boundary_values(&mut s, &ctx);
        b.dry_walls(&mut s, &ctx);
        if k == steps {
            if let Ok(v) = std::env::var("SURF") {
                let ids: Vec<u64> = v.split(',').map(|t| t.parse().unwrap()).collect();
                let p = &mut *s.particles;
                for i in 0..p.len() {
                    if p.kind[i] == Kind::Fluid && ids.contains(&(p.id[i] as u64)) {
                        p.colour[i] = 0.0;
                        p.p[i] = 0.0;
                    }
                }
            }
            b.dummies(&mut s, &ctx);
            let base = s.particles.clone();
            println!("probe at step {step} t {t:.4} dt {dt:.3e}");
            probe(&mut b, &mut s, &ctx, &base, iters);
            return;
        }
        b.dummies(&mut s, &ctx);
        b.predictor(&mut s, &ctx).unwrap();
        b.pressure_increment(&mut s, &ctx).unwrap();
        b.correction(&mut s, &ctx);
        b.final_positions(&mut s, &ctx);
        b.shifting(&mut s, &ctx);
        b.check_positions(&mut s, &ctx).unwrap();
        sim.t += dt;
        sim.step += 1;
    }
}

/// p^{n+1} of one step from `base` with p^n = pn on the rows in `rows`.
fn map(
    b: &mut CpuBackend,
    s: &mut State<'_>,
    ctx: &StepContext<'_>,
    base: &Particles,
    pn: &[f64],
    rows: &[usize],
) -> Vec<f64> {
    *s.particles = base.clone();
    for &i in rows {
        s.particles.p[i] = pn[i];
    }
    b.dummies(s, ctx);
    b.predictor(s, ctx).unwrap();
    b.pressure_increment(s, ctx).unwrap();
    b.correction(s, ctx);
    s.particles.p.clone()
}

fn probe(
    b: &mut CpuBackend,
    s: &mut State<'_>,
    ctx: &StepContext<'_>,
    base: &Particles,
    iters: usize,
) {
    let n = base.len();
    let rows: Vec<usize> = (0..n)
        .filter(|&i| match base.kind[i] {
            Kind::Fluid => !base.is_free_surface(i),
            Kind::Wall => s
                .lists
                .of(i)
                .iter()
                .any(|q| base.kind[q.j as usize] == Kind::Fluid),
            _ => false,
        })
        .collect();
    let p0 = base.p.clone();
    let f0 = map(b, s, ctx, base, &p0, &rows);
    let scale = 1e-3 * rows.iter().map(|&i| p0[i].abs()).fold(1e-3, f64::max);
    // Start from a deterministic pseudo-random vector on the rows.
    let mut v = vec![0.0; n];
    let mut seed = 12345u64;
    for &i in &rows {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        v[i] = ((seed >> 33) as f64 / (1u64 << 31) as f64) - 0.5;
    }
    let norm = |v: &[f64]| rows.iter().map(|&i| v[i] * v[i]).sum::<f64>().sqrt();
    let mut prev: Vec<f64> = v.clone();
    for it in 0..iters {
        let nv = norm(&v);
        for &i in &rows {
            v[i] /= nv;
        }
        let pn: Vec<f64> = (0..n).map(|i| p0[i] + scale * v[i]).collect();
        let f = map(b, s, ctx, base, &pn, &rows);
        let mut jv = vec![0.0; n];
        for &i in &rows {
            jv[i] = (f[i] - f0[i]) / scale;
        }
        let rq: f64 = rows.iter().map(|&i| v[i] * jv[i]).sum();
        let ratio = norm(&jv);
        if it % 5 == 0 || it + 1 == iters {
            println!("  iter {it}: v.Jv {rq:.4} |Jv| {ratio:.4}");
        }
        prev.copy_from_slice(&v);
        v = jv;
    }
    // The mode: the last normalised iterate.
    let p = base;
    let mut top: Vec<usize> = rows.clone();
    top.sort_by(|&a, &c| prev[c].abs().total_cmp(&prev[a].abs()));
    for &i in top.iter().take(20) {
        let (mut nf, mut nfs, mut nw) = (0, 0, 0);
        for q in s.lists.of(i) {
            match p.kind[q.j as usize] {
                Kind::Fluid if p.is_free_surface(q.j as usize) => nfs += 1,
                Kind::Fluid => nf += 1,
                _ => nw += 1,
            }
        }
        println!(
            "  mode {:+.3} {:?} id {} ({:.3},{:.3}) lam {:.2} fluid {nf} fs {nfs} other {nw} p^n {:.2}",
            prev[i],
            p.kind[i],
            p.id[i],
            p.x[i],
            p.y[i],
            isph::operators::min_eigenvalue(&s.geo.m[i]),
            p.p[i]
        );
    }
}
