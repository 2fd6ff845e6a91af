//! The GPU backend against the CPU backend in the time step (issue 12, item 6): a
//! free-surface tank, the Re = 40 cylinder (inlet, outlet, periodic sides, a body) and
//! the periodic Taylor-Green vortex, each stepped from the same state on both backends,
//! the states compared after 1 step and after more.
//!
//! # The bound
//! The two backends differ where the GPU backend runs on the device: the neighbour
//! lists and correction matrices (the CPU's to round-off, bit-identical on lavapipe:
//! `tests.rs`), the correction stage (round-off: `tests_correct.rs`), the position
//! updates of eqs. (9) and (14) (round-off, bit-identical on lavapipe:
//! `tests_positions.rs`), and the sparse
//! solves, which the device runs with another form of the
//! preconditioner (the AMG W-cycle with l1-Jacobi smoothing, Jacobi for the viscous
//! system). Each backend's solve stops with a true relative residual below the
//! tolerance `tol`, so each answer is within cond(A) tol |x| of the exact one and the
//! two within 2 cond(A) tol |x| of each other. For the pressure matrix, a discrete
//! Laplacian, cond(A) grows as (L / dx)^2, L the domain's longer side (as in
//! `the_iterative_increment_agrees_with_the_direct_solve`); the viscous matrix
//! (I - dt nu lap) has cond(A) <= 1 + dt nu |lap| and needs less. Per step k:
//! * p: 2 cond tol max|dp_k| (the increment of eq. 11 carries the solve's error);
//! * u, v: the increment's error through eq. (12), u^{n+1} = u* - dt grad dp: the
//!   error mode left by a Krylov solve stopped on the residual is smooth, so its
//!   gradient is that of dp, and dt grad dp is the step's velocity correction:
//!   2 cond tol max|u^{n+1} - u^n| plus the viscous solve's 2 cond tol max|u|, with the
//!   same cond (an upper bound for the viscous one);
//! * x, y: eq. (14) integrates the velocity difference: dt times the u bound so far.
//!
//! Over k steps the bounds are summed: that assumes the step map does not amplify a
//! difference (the flows here are smooth and stable, and the test fails if it does).
//! Only the cylinder's p and u are compared at its fluid and boundary particles; the
//! dummies copy their boundary particle.

use super::backend::GpuBackend;
use super::tests::gpu_or_skip;
use crate::config::parse_case;
use crate::particles::Kind;
use crate::scheme::Simulation;
use std::io::Write;

/// The accumulated bound of each field (x, y, u, v, p), as the module doc says.
#[derive(Debug, Default, Clone, Copy)]
struct Bounds {
    x: f64,
    u: f64,
    p: f64,
}

/// max |a_i - b_i| over the fluid particles (the compared set).
fn max_diff(kind: &[Kind], a: &[f64], b: &[f64]) -> f64 {
    (0..a.len())
        .filter(|&i| kind[i] == Kind::Fluid)
        .map(|i| (a[i] - b[i]).abs())
        .fold(0.0, f64::max)
}

fn max_abs(kind: &[Kind], a: &[f64]) -> f64 {
    (0..a.len())
        .filter(|&i| kind[i] == Kind::Fluid)
        .map(|i| a[i].abs())
        .fold(0.0, f64::max)
}

/// Step `cpu` and a copy on the GPU backend from the same state; at each step of
/// `check_at`, assert that every field agrees to its bound (module doc). Returns the
/// worst ratio of difference to bound, for the log.
fn agree(test: &str, make: impl Fn() -> Simulation, check_at: &[usize]) -> f64 {
    let Some(gpu) = gpu_or_skip(test) else {
        return 0.0;
    };
    let mut cpu = make();
    let mut dev = make();
    let backend = GpuBackend::new(gpu, &dev.case).unwrap();
    let solves = backend.solves.clone();
    let neighbours = backend.device_neighbour_stages.clone();
    let corrections = backend.device_correction_stages.clone();
    dev.set_backend(Box::new(backend));
    let info = dev.backend_info();
    assert_eq!(info.name, "gpu");
    assert!(info
        .device_stages
        .iter()
        .any(|s| s.starts_with("pressure_increment")));
    let tol = cpu.case.solver.tolerance;
    let verlet = cpu.case.time.integrator == crate::config::Integrator::Verlet;
    let d = &cpu.case.domain;
    let l = (d.x[1] - d.x[0]).max(d.y[1] - d.y[0]);
    let cond = (l / cpu.case.resolution.dx).powi(2);
    let mut b = Bounds::default();
    let mut worst = 0.0f64;
    let last = *check_at.iter().max().unwrap();
    for step in 1..=last {
        let (p0, u0, v0) = (
            cpu.particles.p.clone(),
            cpu.particles.u.clone(),
            cpu.particles.v.clone(),
        );
        let dt = cpu.advance().unwrap().dt;
        dev.advance().unwrap();
        let c = &cpu.particles;
        let k = &c.kind;
        let dp: Vec<f64> = (0..c.len()).map(|i| c.p[i] - p0[i]).collect();
        let du = max_diff(k, &c.u, &u0).max(max_diff(k, &c.v, &v0));
        let speed = max_abs(k, &c.u).max(max_abs(k, &c.v));
        b.p += 2.0 * cond * tol * max_abs(k, &dp);
        if verlet && step > 1 {
            // The Verlet step (after its first, which is the paper's) also carries
            // dt/2 a^n, a^n = 3/2 a_m - 1/2 a_m', a_m = (u^n - u^{n-1})/dt: a
            // difference of at most 4 b_u/dt in a, so 2 b_u more in u and 2 dt b_u more
            // in x (x^{n+1} = x^n + dt u^n + dt^2/2 a^n).
            b.u *= 3.0;
        }
        b.u += 2.0 * cond * tol * (du + speed);
        b.x += if verlet { 3.0 } else { 1.0 } * dt * b.u;
        if !check_at.contains(&step) {
            continue;
        }
        dev.download();
        let g = &dev.particles;
        assert_eq!(g.len(), c.len());
        assert_eq!(g.kind, c.kind, "{test}: the kinds agree");
        let mut line = format!("{test} after {step} steps:");
        for (what, a, e, bound) in [
            ("x", &g.x, &c.x, b.x),
            ("y", &g.y, &c.y, b.x),
            ("u", &g.u, &c.u, b.u),
            ("v", &g.v, &c.v, b.u),
            ("p", &g.p, &c.p, b.p),
        ] {
            let diff = max_diff(k, a, e);
            line += &format!(" {what} {diff:.2e}/{bound:.2e}");
            assert!(
                diff <= bound,
                "{test} after {step} steps: {what} differs by {diff:e}, bound {bound:e}"
            );
            worst = worst.max(diff / bound);
        }
        let _ = writeln!(std::io::stderr(), "{line}");
    }
    let [amg, jacobi, host] = solves.get();
    let _ = writeln!(
        std::io::stderr(),
        "{test}: solves on the device {} (AMG {amg}, Jacobi {jacobi}), on the host {host}; \
         device neighbour stages {}; worst diff/bound {worst:.3}",
        amg + jacobi,
        neighbours.load(std::sync::atomic::Ordering::Relaxed)
    );
    // Every step's three solves (u, v, p) ran on the device, and the pressure with AMG.
    assert_eq!(host, 0, "{test}: no solve on the host");
    assert!(amg >= last && jacobi >= 2 * last, "{test}: {amg} {jacobi}");
    // Every step's correction ran on the device (Schwaiger's Laplacian in all three).
    assert_eq!(corrections.load(std::sync::atomic::Ordering::Relaxed), last);
    worst
}

/// A free-surface tank of `per_unit` particles per unit length (the benchmarks' tank).
fn tank(per_unit: usize) -> Simulation {
    let text = format!(
        "{}[output]\nlog_every = 0\n",
        crate::testing::benchmark_tank("gpu-tank", per_unit).toml()
    );
    Simulation::new(parse_case(&text, "gpu-tank.toml").unwrap())
}

/// The periodic Taylor-Green vortex at spacing `dx`.
fn taylor_green(dx: f64) -> Simulation {
    let text = include_str!("../../cases/verification/taylor-green.toml")
        .replace("dx = 0.02", &format!("dx = {dx:e}"));
    Simulation::new(parse_case(&text, "gpu-tg.toml").unwrap())
}

/// The Re = 40 cylinder in a short domain, x in [-8, 16], y in [-10, 10].
fn cylinder(dx: f64) -> Simulation {
    let text = crate::validate::RE40
        .replace("dx = 0.1", &format!("dx = {dx:e}"))
        .replace("x = [-20.0, 40.0]", "x = [-8.0, 16.0]")
        .replace("y = [-20.0, 20.0]", "y = [-10.0, 10.0]");
    Simulation::new(parse_case(&text, "gpu-cylinder.toml").unwrap())
}

/// 100 steps: about 20 s on lavapipe with the machine loaded (2 cores shared).
#[test]
fn gpu_backend_steps_the_tank_as_the_cpu() {
    agree("gpu_tank", || tank(20), &[1, 100]);
}

/// The velocity-Verlet step (`[time] integrator`): its positions and acceleration
/// record run on the host, the solves and the correction (over dt/2) on the device.
/// 6 steps: the bound triples each Verlet step (see `agree`).
#[test]
fn gpu_backend_steps_the_verlet_tank_as_the_cpu() {
    let make = || {
        let text = format!(
            "{}[output]\nlog_every = 0\n",
            crate::testing::benchmark_tank("gpu-tank", 20).toml()
        )
        .replacen("[time]\n", "[time]\nintegrator = \"verlet\"\n", 1);
        let case = parse_case(&text, "gpu-tank.toml").unwrap();
        assert_eq!(case.time.integrator, crate::config::Integrator::Verlet);
        Simulation::new(case)
    };
    agree("gpu_verlet_tank", make, &[1, 2, 6]);
}

/// 20 steps, not 100: lavapipe runs each device solve as hundreds of dispatches and
/// host reads (0.2 s per solve here, four solves a step with the pinned row's
/// closure), so 100 steps take 90 s; CI must stay well under its limit.
#[test]
fn gpu_backend_steps_taylor_green_as_the_cpu() {
    agree("gpu_taylor_green", || taylor_green(0.05), &[1, 20]);
}

/// 20 steps, not 100, as Taylor-Green (three times the particles of the tank).
#[test]
fn gpu_backend_steps_the_cylinder_as_the_cpu() {
    agree("gpu_cylinder", || cylinder(0.4), &[1, 20]);
}

/// `method = "direct"` (both systems factorised exactly): the exact inverse is a host
/// factorisation, so all three solves of the step stay on the host and are counted
/// there, never as device solves; the step agrees with the CPU backend's direct step
/// (the same host solves; the device lists and geometry are the CPU's to round-off)
/// within the solves' slack of the module doc, 2 cond tol max |v|.
#[test]
fn direct_solves_stay_on_the_host() {
    let Some(gpu) = gpu_or_skip("direct_solves_stay_on_the_host") else {
        return;
    };
    let direct = || {
        let mut sim = tank(20);
        sim.case.solver.method = crate::config::Method::Direct;
        sim
    };
    let (mut cpu, mut dev) = (direct(), direct());
    let backend = GpuBackend::new(gpu, &dev.case).unwrap();
    let solves = backend.solves.clone();
    dev.set_backend(Box::new(backend));
    cpu.advance().unwrap();
    dev.advance().unwrap();
    dev.download();
    let [amg, jacobi, host] = solves.get();
    assert_eq!((amg, jacobi, host), (0, 0, 3));
    let (c, g) = (&cpu.particles, &dev.particles);
    let d = &cpu.case.domain;
    let l = (d.x[1] - d.x[0]).max(d.y[1] - d.y[0]);
    let cond = (l / cpu.case.resolution.dx).powi(2);
    let bound = 2.0 * cond * cpu.case.solver.tolerance * max_abs(&c.kind, &c.v).max(1e-300);
    for (what, a, e) in [("u", &g.u, &c.u), ("v", &g.v, &c.v), ("p", &g.p, &c.p)] {
        let diff = max_diff(&c.kind, a, e);
        assert!(diff <= bound, "{what}: {diff:e} against {bound:e}");
    }
}
