//! The position stages on the device (`positions.rs`) against their CPU twins,
//! `scheme::positions::intermediate_position` (eq. 9) and `final_position` (eq. 14), on
//! the same particles: every kind, random positions and velocities in a box periodic in
//! x and y, moves of up to 0.15 of a unit box so that many particles cross a periodic
//! edge, and the same set in a box without periods.
//!
//! # The bound
//! x^n, u^n and (for eq. 14) u^{n+1} are the same bits on both sides; 0.5 dt is exact and
//! u^{n+1} + u^n one IEEE sum of the same bits. x + d with d = dt u (or 0.5 dt (u + u^n))
//! rounds once with a fused multiply-add and twice without: the two within 2 gamma(2)
//! (|x| + |d|). The wrap lo + rem_euclid(v - lo, l) subtracts lo (one rounding each
//! side), shifts by l exactly (Sterbenz) or adds l, and adds lo back: 2 gamma(3) (|v| +
//! 2 |lo| + 4 l) more on a periodic axis. A position within that of a periodic edge may
//! wrap on one side and not on the other: the same point, so positions are compared by
//! their minimum image. Walls and dummies must not move at all (compared exactly).

use super::positions::Positions;
use super::tests::{gamma, gpu_or_skip};
use crate::particles::{Kind, Particles, Periodicity};
use crate::scheme::positions::{final_position, intermediate_position, StartOfStep};
use crate::verify::Rng;
use std::io::Write;

const KINDS: [Kind; 6] = [
    Kind::Fluid,
    Kind::Wall,
    Kind::WallDummy,
    Kind::InletBoundary,
    Kind::InletDummy,
    Kind::Outlet,
];

/// 600 particles in [0, 1] x [-0.5, 1.5], each kind in turn, velocities up to 3 in each
/// component (dt = 0.05: moves up to 0.15).
fn particles(rng: &mut Rng) -> Particles {
    let mut p = Particles::default();
    for i in 0..600 {
        let (x, y) = (rng.uniform(), 2.0 * rng.uniform() - 0.5);
        p.push(KINDS[i % KINDS.len()], x, y, 1e-4, 0.013);
    }
    for i in 0..p.len() {
        p.u[i] = 6.0 * rng.uniform() - 3.0;
        p.v[i] = 6.0 * rng.uniform() - 3.0;
    }
    p
}

/// Assert gpu and cpu positions agree to the bound (see the module doc) for the moves
/// `d` from `x0`; returns (bit-identical values, largest |gpu - cpu| / bound).
fn compare(
    what: &str,
    (gpu, cpu): (&Particles, &Particles),
    x0: [&[f64]; 2],
    d: [&[f64]; 2],
    period: &Periodicity,
) -> (usize, f64) {
    let (mut same, mut worst) = (0, 0.0f64);
    for i in 0..cpu.len() {
        let axes = [
            (
                gpu.x[i],
                cpu.x[i],
                period.periodic_x,
                period.xmin,
                period.xmax,
            ),
            (
                gpu.y[i],
                cpu.y[i],
                period.periodic_y,
                period.ymin,
                period.ymax,
            ),
        ];
        for (a, (g, c, periodic, lo, hi)) in axes.into_iter().enumerate() {
            if cpu.kind[i].is_wall() {
                assert_eq!(g.to_bits(), c.to_bits(), "{what}: wall {i} moved");
                same += 1;
                continue;
            }
            let (v, dv) = (x0[a][i], d[a][i]);
            let mut bound = 2.0 * gamma(2) * (v.abs() + dv.abs());
            let mut diff = g - c;
            if periodic {
                let l = hi - lo;
                bound += 2.0 * gamma(3) * (v.abs() + dv.abs() + 2.0 * lo.abs() + 4.0 * l);
                diff -= l * (diff / l).round();
                assert!((lo..hi).contains(&g), "{what}: {i} outside the box: {g}");
            }
            assert!(
                diff.abs() <= bound,
                "{what}[{i}] axis {a}: gpu {g} cpu {c} differ by {diff:e} > {bound:e}"
            );
            same += usize::from(g == c);
            worst = worst.max(diff.abs() / bound);
        }
    }
    (same, worst)
}

#[test]
fn position_stages_match_the_cpu() {
    let Some(gpu) = gpu_or_skip("position_stages_match_the_cpu") else {
        return;
    };
    let kernels = Positions::new(gpu).unwrap();
    let dt = 0.05;
    let periodic = Periodicity {
        xmin: 0.0,
        xmax: 1.0,
        ymin: -0.5,
        ymax: 1.5,
        periodic_x: true,
        periodic_y: true,
    };
    let mut rng = Rng::new(19);
    for (name, period) in [("periodic", periodic), ("open", Periodicity::none())] {
        let p0 = particles(&mut rng);
        let n = p0.len();
        // Eq. (9).
        let (mut cpu, mut dev) = (p0.clone(), p0.clone());
        let mut start = StartOfStep::default();
        start.save(&cpu);
        intermediate_position(&mut cpu, &period, dt, false);
        let dstart = kernels
            .intermediate_position(gpu, &mut dev, &period, dt)
            .unwrap();
        let du: Vec<f64> = p0.u.iter().map(|u| dt * u).collect();
        let dv: Vec<f64> = p0.v.iter().map(|v| dt * v).collect();
        let what = format!("eq. (9), {name}");
        let (s9, w9) = compare(&what, (&dev, &cpu), [&p0.x, &p0.y], [&du, &dv], &period);
        let crossed = (0..n)
            .filter(|&i| !cpu.kind[i].is_wall())
            .filter(|&i| (cpu.x[i] - (p0.x[i] + du[i])).abs() > 0.5)
            .count();
        // Eq. (14) from the CPU's x* on both sides and new velocities u^{n+1}.
        for i in 0..n {
            cpu.u[i] = 6.0 * rng.uniform() - 3.0;
            cpu.v[i] = 6.0 * rng.uniform() - 3.0;
        }
        let mut dev = cpu.clone();
        final_position(&mut cpu, &period, dt, &start, false);
        kernels
            .final_position(gpu, &mut dev, &period, dt, &dstart)
            .unwrap();
        let (mut dx, mut dy) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            let fluid = cpu.kind[i] == Kind::Fluid;
            dx[i] = if fluid {
                0.5 * dt * (dev.u[i] + p0.u[i])
            } else {
                dt * dev.u[i]
            };
            dy[i] = if fluid {
                0.5 * dt * (dev.v[i] + p0.v[i])
            } else {
                dt * dev.v[i]
            };
        }
        let what = format!("eq. (14), {name}");
        let (s14, w14) = compare(&what, (&dev, &cpu), [&p0.x, &p0.y], [&dx, &dy], &period);
        let _ = writeln!(
            std::io::stderr(),
            "  {name}: {n} particles ({crossed} wrapped in x by eq. 9): eq. (9) {s9} of {} \
             coordinates bit-identical, largest |gpu - cpu| / bound {w9:.3}; eq. (14) {s14}, {w14:.3}",
            2 * n
        );
        if period.periodic_x {
            assert!(crossed > 10, "the set must cross the period: {crossed}");
        }
    }
}
