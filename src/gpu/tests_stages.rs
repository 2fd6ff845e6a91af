//! Cross-backend tests of the later stages: the neighbour lists built on the device,
//! the Rhie-Chow divergence, the pressure matrix in CSR and the BiCGStab solve, each
//! against its CPU twin (bounds as in `tests.rs`: Higham's gamma(n) = n u / (1 - n u)
//! per sum, the two backends within twice a sum's bound of each other; the solve to the
//! solver's tolerance). Skipping as in `tests.rs`.

use super::amg::{AmgKernels, DeviceAmg};
use super::assembly::{Assembly, PressureInputs};
use super::binning::Binning;
use super::krylov::{Bicgstab, DeviceCsr, DeviceSystem, Krylov};
use super::lists::Lists;
use super::operators::{DeviceGeometry, DeviceLists, DeviceRhieChow, Operators};
use super::tests::{check, field, gamma, gpu_or_skip, patch, shuffle, U};
use crate::config::parse_case;
use crate::linalg::{
    bicgstab, Amg, AmgOptions, BicgstabWorkspace, CsrMatrix, Jacobi, SolverOptions,
};
use crate::neighbours::{self, CellGrid, NeighbourLists};
use crate::operators::{self, RhieChow};
use crate::particles::Periodicity;
use crate::scheme::{pressure_matrix, Simulation};
use crate::verify;
use std::io::Write;

fn say(line: &str) {
    let _ = writeln!(std::io::stderr(), "  {line}");
}

/// `lists.wgsl` (count, scan, fill) on the device's own grid against
/// `neighbours::build_lists` on the CPU's grid of the same positions: the patch
/// shuffled, with h varied by up to 30% on a third of the particles (pairs of unequal
/// h_ij), plain and periodic in x with particles at both ends of the period.
///
/// Row pointers and neighbour indices must be identical (integers; the same cells and
/// slots visited in the same order). A pair is kept when r^2 < (2 h_ij)^2, r^2 =
/// dx^2 + dy^2 rounded with or without a fused multiply-add: the two backends could
/// disagree only for a pair within 2 gamma(2) r^2 of the support, which this random
/// set does not hold (a disagreement fails the comparison of the pattern, not silently).
///
/// Values: dx = x_j - x_i is one IEEE subtraction on both (bit-identical off the
/// period); across the period dx - l round(dx / l) may fuse the product: within
/// 2 gamma(2) (|x_j - x_i| + |l round|). F = 5 alpha t^3 / h^2 with t = 1 - q/2,
/// q = sqrt(r^2) / h: r^2 differs by up to 2 gamma(2) r^2, so q by a relative 2 gamma(3)
/// with the square root's and the division's roundings; t by 0.5 q 2 gamma(3) + 2 gamma(1);
/// F (to first order) by F (3 |dt| / t + 2 gamma(12)) (alpha's four roundings, t^3,
/// the products and the division).
#[test]
fn neighbour_lists_match_the_cpu() {
    let Some(gpu) = gpu_or_skip("neighbour_lists_match_the_cpu") else {
        return;
    };
    let pa = patch();
    let n = pa.p.len();
    let mut rng = verify::Rng::new(5);
    let perm = shuffle(n, &mut rng);
    let mut p = pa.p.clone();
    p.x = perm.iter().map(|&k| pa.p.x[k]).collect();
    p.y = perm.iter().map(|&k| pa.p.y[k]).collect();
    for k in 0..n {
        if k % 3 == 0 {
            p.h[k] *= 1.0 + 0.3 * rng.uniform();
        }
    }
    p.x[3] = 0.0;
    p.x[4] = 1.0 - 1e-17;
    let mut periodic = Periodicity::none();
    periodic.periodic_x = true;
    (periodic.xmin, periodic.xmax) = (0.0, 1.0);
    let bin = Binning::new(gpu).unwrap();
    let lk = Lists::new(gpu).unwrap();
    let (bx, by, bh) = (
        gpu.upload_f64("x", &p.x),
        gpu.upload_f64("y", &p.y),
        gpu.upload_f64("h", &p.h),
    );
    for (what, period) in [("plain", Periodicity::none()), ("periodic in x", periodic)] {
        let grid = CellGrid::build(&p.x, &p.y, neighbours::max_support(&p.h), &period);
        let mut cpu = NeighbourLists::default();
        neighbours::build_lists(&p, &grid, &period, &mut cpu);
        let dg = bin.bin(gpu, [&bx, &by], n, &grid).unwrap();
        let dev = lk
            .build(gpu, &bin, [&bx, &by, &bh], (&dg, &grid), &period)
            .unwrap();
        let (row, nbr, pair) = dev.download(gpu);
        let mut want_row = vec![0u32];
        let (mut want_nbr, mut want, mut bound) = (Vec::new(), Vec::new(), Vec::new());
        let l = period.xmax - period.xmin;
        for i in 0..n {
            for q in cpu.of(i) {
                want_nbr.push(q.j);
                want.extend([q.dx, q.dy, q.f]);
                let raw = p.x[q.j as usize] - p.x[i];
                let wrap = if period.periodic_x {
                    (l * (raw / l).round()).abs()
                } else {
                    0.0
                };
                let hij = 0.5 * (p.h[i] + p.h[q.j as usize]);
                let qq = q.r2().sqrt() / hij;
                let t = 1.0 - 0.5 * qq;
                let dt = 0.5 * qq * 2.0 * gamma(3) + 2.0 * gamma(1);
                bound.extend([
                    2.0 * gamma(2) * (raw.abs() + wrap),
                    0.0,
                    q.f * (3.0 * dt / t + 2.0 * gamma(12)),
                ]);
            }
            want_row.push(want_nbr.len() as u32);
        }
        assert_eq!(row, want_row, "{what}: row pointer");
        assert_eq!(nbr, want_nbr, "{what}: neighbours");
        check(&format!("lists {what}: (dx, dy, F)"), &pair, &want, &bound);
    }
}

/// `rhie_chow.wgsl` against `operators::rhie_chow_divergence` on the CPU geometry.
/// The divergence part as in `divergence_matches_the_cpu` (2 gamma(K + 8) S_div). The
/// filter: terms c (p_j - p_i - m) with c = F V (1 - b.x) (5 roundings) and
/// m = 0.5 ((gpx_i + gpx_j) dx + (gpy_i + gpy_j) dy) (5 more, then 2 subtractions):
/// 2 gamma(K + 12) S_f, S_f = sum |F V| (1 + |b_x dx| + |b_y dy|) (|p_j| + |p_i| + |m|_abs),
/// times dt 2 L_i, and the last product and subtraction: 2 gamma(3) (|d| + dt 2 L_i
/// |filter|).
#[test]
fn rhie_chow_divergence_matches_the_cpu() {
    let Some(gpu) = gpu_or_skip("rhie_chow_divergence_matches_the_cpu") else {
        return;
    };
    let pa = patch();
    let n = pa.p.len();
    let (x, y) = (&pa.p.x, &pa.p.y);
    let u: Vec<f64> = (0..n).map(|i| field(x[i], y[i])).collect();
    let v: Vec<f64> = (0..n).map(|i| field(y[i], 1.0 - x[i])).collect();
    // A pressure with a checkerboard on top of a smooth part: the filter's target.
    let pr: Vec<f64> = (0..n)
        .map(|i| field(1.0 - y[i], x[i]) + 0.01 * if i % 2 == 0 { 1.0 } else { -1.0 })
        .collect();
    let (mut gpx, mut gpy) = (vec![0.0; n], vec![0.0; n]);
    operators::gradient(&pr, &pa.p.vol, &pa.lists, &pa.geo, &mut gpx, &mut gpy);
    let dt = 0.013;
    let rc = RhieChow {
        u: &u,
        v: &v,
        p: &pr,
        gpx: &gpx,
        gpy: &gpy,
        dt,
    };
    let mut cpu = vec![0.0; n];
    operators::rhie_chow_divergence(&rc, &pa.p.vol, &pa.lists, &pa.geo, &mut cpu);
    let lists = DeviceLists::upload(gpu, &pa.lists);
    let vol = gpu.upload_f64("vol", &pa.p.vol);
    let geo = DeviceGeometry::upload(gpu, &pa.geo).unwrap();
    let ops = Operators::new(gpu).unwrap();
    let up = |name, a: &[f64]| gpu.upload_f64(name, a);
    let (bu, bv, bp, bgx, bgy) = (
        up("u", &u),
        up("v", &v),
        up("p", &pr),
        up("gpx", &gpx),
        up("gpy", &gpy),
    );
    let drc = DeviceRhieChow {
        u: &bu,
        v: &bv,
        p: &bp,
        gpx: &bgx,
        gpy: &bgy,
        dt,
    };
    let out = ops
        .rhie_chow_divergence(gpu, &lists, &vol, &geo, &drc)
        .unwrap();
    let bound: Vec<f64> = (0..n)
        .map(|i| {
            let (g, b) = (pa.geo.g[i], pa.geo.b[i]);
            let k = pa.lists.of(i).len();
            let (mut sd, mut sf, mut d, mut filter) = (0.0, 0.0, 0.0, 0.0);
            for q in pa.lists.of(i) {
                let j = q.j as usize;
                let w = q.f * pa.p.vol[j];
                let (px, py) = ((w * q.dx).abs(), (w * q.dy).abs());
                sd += (u[j] - u[i]).abs() * (g[0].abs() * px + g[1].abs() * py)
                    + (v[j] - v[i]).abs() * (g[1].abs() * px + g[2].abs() * py);
                let (wx, wy) = operators::gradient_weight(&pa.geo, i, q, &pa.p.vol);
                d += (u[j] - u[i]) * wx + (v[j] - v[i]) * wy;
                let m_abs = 0.5
                    * ((gpx[i].abs() + gpx[j].abs()) * q.dx.abs()
                        + (gpy[i].abs() + gpy[j].abs()) * q.dy.abs());
                let c_abs = w.abs() * (1.0 + (b[0] * q.dx).abs() + (b[1] * q.dy).abs());
                sf += c_abs * (pr[j].abs() + pr[i].abs() + m_abs);
                let m = 0.5 * ((gpx[i] + gpx[j]) * q.dx + (gpy[i] + gpy[j]) * q.dy);
                filter +=
                    operators::laplacian_coeff(&pa.geo, i, q, &pa.p.vol) * (pr[j] - pr[i] - m);
            }
            let s = dt * 2.0 * pa.geo.lap_l[i];
            2.0 * gamma(k + 8) * sd
                + s * 2.0 * gamma(k + 12) * sf
                + 2.0 * gamma(3) * (d.abs() + s * filter.abs())
        })
        .collect();
    check("rhie-chow div", &gpu.download_f64(&out, n), &cpu, &bound);
}

/// A free-surface tank of `per_unit` particles per unit length (walls with dummies, a
/// free surface: Dirichlet rows), as the benchmarks' tank.
fn tank(per_unit: usize) -> Simulation {
    let text = format!(
        "{}[output]\nlog_every = 0\n",
        crate::testing::benchmark_tank("gpu-tank", per_unit).toml()
    );
    Simulation::new(parse_case(&text, "gpu-tank.toml").unwrap())
}

/// The periodic Taylor-Green vortex at spacing `dx`: no wall, no free surface, so no
/// Dirichlet row and one row pinned.
fn taylor_green(dx: f64) -> Simulation {
    let text = include_str!("../../cases/verification/taylor-green.toml")
        .replace("dx = 0.02", &format!("dx = {dx:e}"));
    Simulation::new(parse_case(&text, "gpu-tg.toml").unwrap())
}

/// The Re = 40 cylinder (inlet with its dummies, outlet with its p = 0 zone, periodic
/// sides, the body's walls) at spacing `dx` in the short domain of `linalg::amg`'s
/// tests, x in [-8, 16], y in [-10, 10].
fn cylinder(dx: f64) -> Simulation {
    let text = crate::validate::RE40
        .replace("dx = 0.1", &format!("dx = {dx:e}"))
        .replace("x = [-20.0, 40.0]", "x = [-8.0, 16.0]")
        .replace("y = [-20.0, 20.0]", "y = [-10.0, 10.0]");
    Simulation::new(parse_case(&text, "gpu-cylinder.toml").unwrap())
}

/// `StepContext::outlet_zero_from` of `sim`'s case.
fn outlet_zero_from(sim: &Simulation) -> Option<f64> {
    match (sim.open.outlet, sim.case.outlet.pressure) {
        (Some((x_out, len)), crate::config::OutletPressure::Zero) => Some(x_out + 0.5 * len),
        _ => None,
    }
}

/// `pressure_*.wgsl` against `scheme::pressure_matrix` on the host's lists and
/// geometry: a tank (walls, dummies summed into their wall particle's column, a free
/// surface), the periodic Taylor-Green vortex (no Dirichlet row: the pin) and the
/// Re = 40 cylinder (inlet boundary and dummy particles, outlet particles in and out of
/// the p = 0 zone). Row
/// pointers, columns, unknowns and the pin exactly; values to round-off: each is a sum
/// of m terms 2 L_i F V (1 - b.x), 6 roundings each, in another order for a merged
/// off-diagonal: 2 gamma(m + 6) sum |2 L_i F V| (1 + |b_x dx| + |b_y dy|).
#[test]
fn pressure_matrix_matches_the_cpu() {
    let Some(gpu) = gpu_or_skip("pressure_matrix_matches_the_cpu") else {
        return;
    };
    let bin = Binning::new(gpu).unwrap();
    let asm = Assembly::new(gpu).unwrap();
    let cases = [
        ("tank", tank(20)),
        ("taylor-green", taylor_green(0.05)),
        ("cylinder", cylinder(0.4)),
    ];
    for (what, sim) in cases {
        let p = &sim.particles;
        let n = p.len();
        let zero_from = outlet_zero_from(&sim);
        if what == "cylinder" {
            // The rows this case is here for: outlet particles on both sides of the
            // zone's edge, inlet dummies.
            use crate::particles::Kind;
            let from = zero_from.expect("the cylinder's outlet holds p = 0");
            let outlet =
                |zone: bool| (0..n).any(|i| p.kind[i] == Kind::Outlet && (p.x[i] >= from) == zone);
            assert!(
                outlet(true) && outlet(false),
                "outlet particles in and out of the zone"
            );
            assert!(p.kind.contains(&Kind::InletDummy), "inlet dummies");
        }
        let cpu = pressure_matrix(p, &sim.lists, &sim.geo, zero_from);
        let lists = DeviceLists::upload(gpu, &sim.lists);
        let geo = DeviceGeometry::upload(gpu, &sim.geo).unwrap();
        let kind: Vec<u32> = p.kind.iter().map(|&k| k as u32).collect();
        let (kind, link) = (
            gpu.upload_u32("kind", &kind),
            gpu.upload_u32("link", &p.link),
        );
        let (colour, x, vol) = (
            gpu.upload_f64("colour", &p.colour),
            gpu.upload_f64("x", &p.x),
            gpu.upload_f64("vol", &p.vol),
        );
        let inp = PressureInputs {
            kind: &kind,
            link: &link,
            colour: &colour,
            x: &x,
            vol: &vol,
            outlet_zero_from: zero_from,
        };
        let dev = asm
            .pressure_matrix(gpu, &bin, (&lists, &geo), &inp)
            .unwrap();
        let active: Vec<bool> = gpu
            .download_u32(&dev.active, n)
            .iter()
            .map(|&a| a != 0)
            .collect();
        assert_eq!(active, cpu.active, "{what}: unknowns");
        assert_eq!(
            dev.has_dirichlet, cpu.has_dirichlet,
            "{what}: Dirichlet rows"
        );
        let pin = if dev.pin == u32::MAX {
            usize::MAX
        } else {
            dev.pin as usize
        };
        assert_eq!(pin, cpu.pin, "{what}: pin");
        let a = dev.a.download(gpu);
        assert_eq!(a.row_ptr, cpu.a.row_ptr, "{what}: row pointer");
        assert_eq!(a.col_idx, cpu.a.col_idx, "{what}: columns");
        let mut bound = vec![0.0; cpu.a.values.len()];
        for i in 0..n {
            let (lo, hi) = (cpu.a.row_ptr[i], cpu.a.row_ptr[i + 1]);
            if hi - lo == 1 && cpu.a.col_idx[lo] as usize == i && (!cpu.active[i] || i == cpu.pin) {
                continue; // identity row: exactly 1
            }
            let scale = 2.0 * sim.geo.lap_l[i];
            let b = sim.geo.b[i];
            let mut terms: Vec<(u32, f64)> = Vec::new();
            for q in sim.lists.of(i) {
                let c = crate::scheme::pressure::column(p, q.j as usize);
                if c == i {
                    continue;
                }
                let w = (scale * q.f * p.vol[q.j as usize]).abs()
                    * (1.0 + (b[0] * q.dx).abs() + (b[1] * q.dy).abs());
                terms.push((i as u32, w));
                terms.push((c as u32, w));
            }
            for k in lo..hi {
                let col = cpu.a.col_idx[k];
                let (m, s) = terms
                    .iter()
                    .filter(|t| t.0 == col)
                    .fold((0, 0.0), |(m, s), t| (m + 1, s + t.1));
                bound[k] = 2.0 * gamma(m + 6) * s;
            }
        }
        check(
            &format!("pressure matrix {what} ({n} rows)"),
            &a.values,
            &cpu.a.values,
            &bound,
        );
    }
}

/// The right-hand side of `sim`'s pressure matrix as `linalg::amg`'s tests make it:
/// -div u of a smooth field on the unknown rows (mean removed without Dirichlet rows).
fn rhs(sim: &Simulation, m: &crate::scheme::PressureMatrix) -> Vec<f64> {
    let p = &sim.particles;
    let n = p.len();
    let u: Vec<f64> = (0..n).map(|i| (0.5 * p.x[i]).sin() * p.y[i]).collect();
    let v: Vec<f64> = (0..n).map(|i| 0.1 * p.x[i] * p.y[i] * p.y[i]).collect();
    let mut div = vec![0.0; n];
    operators::divergence(&u, &v, &p.vol, &sim.lists, &sim.geo, &mut div);
    let unknown = |i: usize| m.active[i] && i != m.pin;
    let mut b: Vec<f64> = (0..n)
        .map(|i| if unknown(i) { -div[i] } else { 0.0 })
        .collect();
    if !m.has_dirichlet {
        let (s, c) = (0..n)
            .filter(|&i| unknown(i))
            .fold((0.0, 0usize), |(s, c), i| (s + b[i], c + 1));
        (0..n)
            .filter(|&i| unknown(i))
            .for_each(|i| b[i] -= s / c as f64);
    }
    b
}

/// `dot.wgsl` against a compensated host sum, and against itself: on 100 003 random
/// products, the tree (depth 8 per level, 3 levels, after one product) is within
/// gamma(25) sum |a_i b_i| of the exact sum (Higham eq. 4.4 for any summation order of
/// depth d: gamma(d)); the host's Neumaier sum is within 2u of it besides. Repeated,
/// the bits are the same (no atomics, a fixed tree).
#[test]
fn device_dot_is_deterministic_and_accurate() {
    let Some(gpu) = gpu_or_skip("device_dot_is_deterministic_and_accurate") else {
        return;
    };
    let k = Krylov::new(gpu).unwrap();
    let n = 100_003;
    let mut rng = verify::Rng::new(3);
    let a: Vec<f64> = (0..n).map(|_| rng.uniform() - 0.3).collect();
    let b: Vec<f64> = (0..n).map(|_| rng.uniform() - 0.6).collect();
    let (mut s, mut c, mut abs) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        let t = a[i] * b[i];
        abs += t.abs();
        let u = s + t;
        c += if s.abs() >= t.abs() {
            (s - u) + t
        } else {
            (t - u) + s
        };
        s = u;
    }
    let exact = s + c;
    let ws = Bicgstab::new(gpu, n);
    let (ba, bb) = (gpu.upload_f64("a", &a), gpu.upload_f64("b", &b));
    let d1 = ws.dot_for_tests(gpu, &k, &ba, &bb).unwrap();
    let d2 = ws.dot_for_tests(gpu, &k, &ba, &bb).unwrap();
    assert_eq!(d1.to_bits(), d2.to_bits(), "the same dot twice");
    let bound = gamma(25) * abs + 2.0 * U * exact.abs();
    check("dot of 100 003", &[d1], &[exact], &[bound]);
}

/// The GPU BiCGStab with Jacobi and with the host-built AMG (device cycle) against the
/// CPU's on the pressure system of a tank (walls, free surface) and of the periodic
/// Taylor-Green vortex (pinned), from zero, tolerance 1e-8. The device's answer must
/// meet the tolerance by the host's own residual |b - A x| / |b| (computed on the CPU
/// from the downloaded x; the device computed its own residual in another rounding,
/// which differs from the host's by at most 2 gamma(K + 1) (|b| + |A||x|) per row: that
/// much slack, no more). Every answer, the two devices' and the CPU's with Jacobi and
/// AMG, is then compared with faer's sparse LU solution of the same system (the exact
/// reference, [`Reference`]) to the bound that the stopping criterion and the
/// condition number give. Iterations are reported beside the CPU's with Jacobi and
/// with its AMG (the preconditioner of the time step).
#[test]
fn bicgstab_solves_the_pressure_system() {
    let Some(gpu) = gpu_or_skip("bicgstab_solves_the_pressure_system") else {
        return;
    };
    let k = Krylov::new(gpu).unwrap();
    for (what, sim) in [("tank", tank(30)), ("taylor-green", taylor_green(0.05))] {
        let p = &sim.particles;
        let m = pressure_matrix(p, &sim.lists, &sim.geo, None);
        let b = rhs(&sim, &m);
        let report = solve_both(gpu, &k, &m.a, &b);
        say(&format!("{what}: {report}"));
    }
}

/// faer's sparse LU solution of a x = b (`linalg::DirectLu`), the exact reference of the
/// iterative solves, with what the forward-error bound needs: |A^-1|_inf (the largest
/// row sum of |A^-1|, from its n columns solved by the same LU) and the bound on the
/// reference's own residual.
///
/// # The bound
/// For any x, x - x* = A^-1 r with r = b - A x and x* the exact solution, so
/// |x - x*|_inf <= |A^-1|_inf |r|_inf <= |A^-1|_inf |r|_2. A solve that stops by
/// |r|_2 <= tol |b|_2 (the host's residual of its answer meeting the tolerance, to the
/// slack of `device_solve`, 2 s with s_i = gamma(K + 1) (|b_i| + sum |a_ij x_j|), and the
/// exact residual within s of the computed one) is within |A^-1|_inf (tol |b|_2 +
/// 3 |s|_2) of x*; faer's
/// answer x_f within |A^-1|_inf |r_f|_inf, r_f its residual computed here plus that
/// computation's own rounding, s_i at x_f (Higham eq. 3.11).
/// The two are within the sum of the two: relative to |x_f|_inf that is kappa_inf(A)
/// (tol |b|_2 + ...) / (|A|_inf |x_f|_inf), kappa_inf = |A|_inf |A^-1|_inf. |A^-1|_inf
/// is itself computed by the LU, to a relative kappa u: a first-order statement.
pub(super) struct Reference {
    pub x: Vec<f64>,
    /// |A^-1|_inf.
    pub inv_inf: f64,
    /// kappa_inf(A) = |A|_inf |A^-1|_inf, for the log.
    pub kappa: f64,
    /// |x_f - x*|_inf <= this.
    pub error: f64,
}

/// Per row: the rounding of a computed residual b - A x against the exact one,
/// gamma(K + 1) (|b_i| + sum |a_ij x_j|) (K entries: K products, K sums).
fn residual_slack(a: &CsrMatrix, b: &[f64], x: &[f64], i: usize) -> f64 {
    let (lo, hi) = (a.row_ptr[i], a.row_ptr[i + 1]);
    let ax: f64 = (lo..hi)
        .map(|q| (a.values[q] * x[a.col_idx[q] as usize]).abs())
        .sum();
    gamma(hi - lo + 1) * (b[i].abs() + ax)
}

pub(super) fn reference(a: &CsrMatrix, b: &[f64]) -> Reference {
    let n = a.n;
    let lu = crate::linalg::DirectLu::new(a).unwrap();
    let x = lu.solve(b);
    let mut rows = vec![0.0; n];
    let mut e = vec![0.0; n];
    for j in 0..n {
        e.fill(0.0);
        e[j] = 1.0;
        lu.solve_in_place(&mut e);
        for (r, v) in rows.iter_mut().zip(&e) {
            *r += v.abs();
        }
    }
    let inv_inf = rows.iter().fold(0.0f64, |m, v| m.max(*v));
    let a_inf = (0..n)
        .map(|i| {
            (a.row_ptr[i]..a.row_ptr[i + 1])
                .map(|q| a.values[q].abs())
                .sum::<f64>()
        })
        .fold(0.0f64, f64::max);
    let mut r = vec![0.0; n];
    a.residual(b, &x, &mut r);
    let r_inf = (0..n)
        .map(|i| r[i].abs() + residual_slack(a, b, &x, i))
        .fold(0.0f64, f64::max);
    Reference {
        x,
        inv_inf,
        kappa: a_inf * inv_inf,
        error: inv_inf * r_inf,
    }
}

/// Assert that `x`, an answer whose host residual met `tol` (to the slack of
/// `device_solve`), is within the bound of [`Reference`] of faer's solution; returns
/// |x - x_f|_inf / bound.
fn against_reference(
    what: &str,
    a: &CsrMatrix,
    b: &[f64],
    x: &[f64],
    tol: f64,
    r: &Reference,
) -> f64 {
    let n = a.n;
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    let slack: Vec<f64> = (0..n).map(|i| residual_slack(a, b, x, i)).collect();
    let mut res = vec![0.0; n];
    a.residual(b, x, &mut res);
    // The solver stopped on its own residual, within 2 slack of this one (as in
    // `device_solve`); the exact residual is within 1 slack of this one: 3 in all.
    assert!(
        norm(&res) <= tol * norm(b) + 2.0 * norm(&slack),
        "{what}: host residual {:e} above the tolerance",
        norm(&res) / norm(b)
    );
    let bound = r.inv_inf * (tol * norm(b) + 3.0 * norm(&slack)) + r.error;
    let d = (0..n).map(|i| (x[i] - r.x[i]).abs()).fold(0.0f64, f64::max);
    assert!(
        d <= bound,
        "{what}: |x - x_faer|_inf = {d:e} above the bound {bound:e} (kappa_inf {:e})",
        r.kappa
    );
    d / bound
}

/// Solve `a x = b` on the device with preconditioner `pc` from zero, tolerance `opts`,
/// and assert the answer meets the tolerance by the host's residual (see
/// `bicgstab_solves_the_pressure_system`); the statistics, the time and the answer.
fn device_solve(
    gpu: &super::Gpu,
    k: &Krylov,
    sys: &DeviceSystem<'_>,
    a: &CsrMatrix,
    b: &[f64],
) -> (crate::linalg::SolveStats, f64, Vec<f64>) {
    let n = a.n;
    let ws = Bicgstab::new(gpu, n);
    let (bb, bx) = (gpu.upload_f64("b", b), gpu.storage("x", n));
    let t = std::time::Instant::now();
    let st = ws.solve(gpu, k, sys, &bb, &bx).unwrap();
    let x = gpu.download_f64(&bx, n);
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let mut r = vec![0.0; n];
    a.residual(b, &x, &mut r);
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    let b_norm = norm(b);
    let slack: Vec<f64> = (0..n)
        .map(|i| {
            let (lo, hi) = (a.row_ptr[i], a.row_ptr[i + 1]);
            let ax: f64 = (lo..hi)
                .map(|q| (a.values[q] * x[a.col_idx[q] as usize]).abs())
                .sum();
            2.0 * gamma(hi - lo + 1) * (b[i].abs() + ax)
        })
        .collect();
    let host = norm(&r) / b_norm;
    assert!(st.converged, "device solve: {st:?}");
    assert!(
        host <= sys.opts.tolerance + norm(&slack) / b_norm,
        "device answer's host residual {host:e} above the tolerance {:e}",
        sys.opts.tolerance
    );
    (st, ms, x)
}

/// Solve `a x = b` on the device (Jacobi, then the host-built AMG with the device
/// cycle) and on the host (Jacobi, AMG), each from zero to 1e-8; assert the device's
/// answers meet the tolerance (`device_solve`) and all four lie within the bound of
/// [`Reference`] of faer's LU solution; a line for the log.
fn solve_both(gpu: &super::Gpu, k: &Krylov, a: &CsrMatrix, b: &[f64]) -> String {
    let n = a.n;
    let opts = SolverOptions {
        tolerance: 1e-8,
        max_iterations: 5000,
    };
    let da = DeviceCsr::upload(gpu, a).unwrap();
    let jac = k.jacobi(gpu, &da).unwrap();
    let sys = DeviceSystem {
        a: &da,
        pc: &jac,
        opts: &opts,
    };
    let (gj, tj, xgj) = device_solve(gpu, k, &sys, a, b);
    let amg = Amg::new(a, &AmgOptions::default()).unwrap();
    let ak = std::sync::Arc::new(AmgKernels::new(gpu).unwrap());
    let damg = DeviceAmg::new(gpu, &ak, &amg).unwrap();
    let sys = DeviceSystem {
        a: &da,
        pc: &damg,
        opts: &opts,
    };
    let (ga, ta, xga) = device_solve(gpu, k, &sys, a, b);
    let mut ws = BicgstabWorkspace::new(n);
    let mut xc = vec![0.0; n];
    let t = std::time::Instant::now();
    let cj = bicgstab(a, b, &mut xc, &Jacobi::new(a), &opts, &mut ws);
    let t_cj = t.elapsed().as_secs_f64() * 1e3;
    let xcj = xc.clone();
    xc.fill(0.0);
    let t = std::time::Instant::now();
    let ca = bicgstab(a, b, &mut xc, &amg, &opts, &mut ws);
    let t_ca = t.elapsed().as_secs_f64() * 1e3;
    assert!(cj.converged && ca.converged);
    let r = reference(a, b);
    let tol = opts.tolerance;
    let ratios = [
        against_reference("GPU Jacobi", a, b, &xgj, tol, &r),
        against_reference("GPU AMG", a, b, &xga, tol, &r),
        against_reference("CPU Jacobi", a, b, &xcj, tol, &r),
        against_reference("CPU AMG", a, b, &xc, tol, &r),
    ];
    let x_inf = r.x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    format!(
        "{n} rows, kappa_inf {:.3e}, |x_faer|_inf {x_inf:.3e}, |x - x_faer|_inf / bound: GPU Jacobi {:.2e}, GPU AMG {:.2e}, CPU Jacobi {:.2e}, CPU AMG {:.2e}; AMG {} levels: iterations (ms) GPU Jacobi {} ({tj:.0}), GPU AMG-l1 {} ({ta:.0}); CPU Jacobi {} ({t_cj:.0}), CPU AMG {} ({t_ca:.0}); device residuals {:.2e}, {:.2e}",
        r.kappa,
        ratios[0],
        ratios[1],
        ratios[2],
        ratios[3],
        damg.num_levels(),
        gj.iterations,
        ga.iterations,
        cj.iterations,
        ca.iterations,
        gj.relative_residual,
        ga.relative_residual,
    )
}

/// The report of the brief (run by hand): the GPU Jacobi solve against the CPU's AMG on
/// the pressure system of the 10k tank (`tank(70)`, about 10 500 rows), with times.
/// `cargo test --release --lib gpu_solve_report -- --ignored --nocapture`.
#[test]
#[ignore]
fn gpu_solve_report() {
    let Some(gpu) = gpu_or_skip("gpu_solve_report") else {
        return;
    };
    let k = Krylov::new(gpu).unwrap();
    let sim = tank(70);
    let m = pressure_matrix(&sim.particles, &sim.lists, &sim.geo, None);
    let b = rhs(&sim, &m);
    say(&format!("tank 10k: {}", solve_both(gpu, &k, &m.a, &b)));
}

// The backend in the time step: `tests_backend.rs`.
