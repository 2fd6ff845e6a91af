//! Cross-backend tests: each GPU kernel against its CPU twin on the same particle set,
//! the perturbed lattice of `isph verify` (`verify::patch`: the unit square at
//! dx = 1/40, positions moved by up to 20% of dx, h/dx = 1.3), every row compared,
//! the boundary rows with their truncated supports too.
//!
//! # The bound
//! Both backends evaluate the same sums in the same order; the driver may fuse a*b + c
//! into one FMA (fewer roundings). With unit round-off u = 2^-53 and
//! gamma(n) = n u / (1 - n u), a sum of K terms, each a product of at most m rounded
//! operations, is within gamma(K + m) sum_k |t_k| of the exact sum in any order and with
//! or without FMA (Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed.,
//! eq. 4.4 and lemma 3.1): the two backends are within twice that of each other. Each
//! test computes sum_k |t_k| of every output on the CPU and asserts
//! |gpu - cpu| <= 2 gamma(K + m) sum_k |t_k|, with K the row's neighbour count and m
//! counted per kernel below; where an output is a function of such sums (G = M^-1,
//! b = G a, L = 2/s) the first-order propagation of those bounds is stated beside it.
//! A wrong index, sign or operand gives errors of order |t|, some 1e13 times the bound.
//!
//! # Skipping
//! Without an adapter with f64 shaders (no Vulkan driver) each test says so on stderr,
//! past the test harness's capture, and passes; with `ISPH_REQUIRE_GPU=1` (set by
//! `.ci/run`, which installs Mesa's lavapipe) it fails instead. When they run they say
//! on which adapter.

use super::binning::Binning;
use super::operators::{DeviceGeometry, DeviceLists, Operators};
use super::{Gpu, GpuError};
use crate::neighbours::{CellGrid, NeighbourLists};
use crate::operators::{self, Geometry};
use crate::particles::Periodicity;
use crate::verify::{self, Lattice};
use std::io::Write;

/// The device of the tests, opened once: the process's ([`super::shared`]).
fn device() -> Result<&'static Gpu, GpuError> {
    super::shared()
}

/// The test device, or `None` after saying plainly that `test` was skipped; panics
/// instead when `ISPH_REQUIRE_GPU` is set (CI).
pub(super) fn gpu_or_skip(test: &str) -> Option<&'static Gpu> {
    // Straight to stderr: the harness captures only print!/eprint!.
    let mut err = std::io::stderr();
    match device() {
        Ok(gpu) => {
            let _ = writeln!(err, "GPU test {test}: running on {}", gpu.adapter());
            Some(gpu)
        }
        Err(e) => {
            if std::env::var_os("ISPH_REQUIRE_GPU").is_some_and(|v| v != "0") {
                panic!("GPU test {test}: ISPH_REQUIRE_GPU is set but {e}");
            }
            let _ = writeln!(err, "GPU test {test}: SKIPPED: {e}");
            None
        }
    }
}

pub(super) const U: f64 = f64::EPSILON / 2.0;

/// gamma(n) = n u / (1 - n u) (Higham, lemma 3.1).
pub(super) fn gamma(n: usize) -> f64 {
    let nu = n as f64 * U;
    nu / (1.0 - nu)
}

/// The test particle set, with the CPU geometry (Schwaiger's Laplacian).
pub(super) fn patch() -> verify::Patch {
    verify::patch(40, Lattice::Perturbed, 7)
}

/// A random permutation of 0..n (Fisher-Yates), so that particles are not in cell order.
pub(super) fn shuffle(n: usize, rng: &mut verify::Rng) -> Vec<usize> {
    let mut perm: Vec<usize> = (0..n).collect();
    for k in (1..n).rev() {
        perm.swap(k, (rng.uniform() * (k + 1) as f64) as usize % (k + 1));
    }
    perm
}

/// Assert |gpu - cpu| <= bound elementwise; returns the largest ratio (for the log).
pub(super) fn check(what: &str, gpu: &[f64], cpu: &[f64], bound: &[f64]) -> f64 {
    assert_eq!(gpu.len(), cpu.len(), "{what}: length");
    let mut worst: f64 = 0.0;
    for i in 0..cpu.len() {
        let d = (gpu[i] - cpu[i]).abs();
        assert!(
            d <= bound[i],
            "{what}[{i}]: gpu {} cpu {} differ by {d:e} > bound {:e}",
            gpu[i],
            cpu[i],
            bound[i]
        );
        if bound[i] > 0.0 {
            worst = worst.max(d / bound[i]);
        }
    }
    let same = (0..cpu.len()).filter(|&i| gpu[i] == cpu[i]).count();
    let _ = writeln!(
        std::io::stderr(),
        "  {what}: {} values, {same} bit-identical, largest |gpu - cpu| / bound = {worst:.3}",
        cpu.len()
    );
    worst
}

fn upload(gpu: &Gpu, pa: &verify::Patch) -> (DeviceLists, wgpu::Buffer) {
    (
        DeviceLists::upload(gpu, &pa.lists),
        gpu.upload_f64("vol", &pa.p.vol),
    )
}

/// Per-row sums of |terms| of M, a = sum F V x and the other correction data.
struct Abs {
    k: usize,
    m: [f64; 3],
    a: [f64; 2],
    av: [f64; 2],
}

fn abs_sums(lists: &NeighbourLists, vol: &[f64], i: usize) -> Abs {
    let mut s = Abs {
        k: lists.of(i).len(),
        m: [0.0; 3],
        a: [0.0; 2],
        av: [0.0; 2],
    };
    for q in lists.of(i) {
        let w = (q.f * vol[q.j as usize]).abs();
        s.m[0] += w * q.dx * q.dx;
        s.m[1] += w * (q.dx * q.dy).abs();
        s.m[2] += w * q.dy * q.dy;
        s.a[0] += w * q.dx.abs();
        s.a[1] += w * q.dy.abs();
        s.av[0] += q.f * vol[q.j as usize] * q.dx;
        s.av[1] += q.f * vol[q.j as usize] * q.dy;
    }
    s
}

/// `correction.wgsl` against `operators::correction_matrices`.
///
/// Bounds, row by row (K neighbours):
/// * M entries, sums of F V x x (m = 3 roundings): 2 gamma(K + 3) sum |F V x x|.
/// * G = M^-1: to first order dG = -G dM G, so |dG|_max <= |G|_2^2 |dM|_F, with
///   |G|_2 = 1 / lambda_min(M); the inversion itself rounds det = m0 m2 - m1^2 with
///   relative error up to 2u (m0 m2 + m1^2) / |det| and divides once, on each side of
///   the comparison: 2 (2u (m0 m2 + m1^2) / |det| + gamma(4)) |G|_max more (gamma(4)
///   for the division and the last rounding of det, with room for second-order terms).
/// * b = G a, a = sum F V x (m = 2): |db| <= dG (|a_x| + |a_y|) + |G| da + 2 gamma(2) |G||a|.
/// * s = sum F V (1 - b.x) |x|^2 (m = 6): |ds| is at most sum F V |x|^2 (|db_x dx| +
///   |db_y dy|) plus 2 gamma(K + 6) sum F V |x|^2 (1 + |b_x dx| + |b_y dy|). L = 2/s:
///   |dL| <= L |ds| / s + 2 gamma(1) L. Rows with s below the guard (corners of the
///   square) take L = Tr(G)/2: |dL| <= dG + 2 gamma(2) L.
#[test]
fn correction_matrices_match_the_cpu() {
    let Some(gpu) = gpu_or_skip("correction_matrices_match_the_cpu") else {
        return;
    };
    let pa = patch();
    let (lists, vol) = upload(gpu, &pa);
    let ops = Operators::new(gpu).unwrap();
    let dev = ops.correction_matrices(gpu, &lists, &vol).unwrap();
    let got = dev.download(gpu);
    let cpu = &pa.geo;
    let n = pa.p.len();
    let (mut bm, mut bg, mut bb, mut bl) = (
        vec![[0.0; 3]; n],
        vec![[0.0; 3]; n],
        vec![[0.0; 2]; n],
        vec![0.0; n],
    );
    for i in 0..n {
        let s = abs_sums(&pa.lists, &pa.p.vol, i);
        let gm = 2.0 * gamma(s.k + 3);
        bm[i] = s.m.map(|v| gm * v);
        let m = cpu.m[i];
        let g = cpu.g[i];
        let gmax = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let det = m[0] * m[2] - m[1] * m[1];
        let lmin = operators::min_eigenvalue(&m);
        let dm_f = (bm[i][0].powi(2) + 2.0 * bm[i][1].powi(2) + bm[i][2].powi(2)).sqrt();
        let inversion = 2.0 * (2.0 * U * (m[0] * m[2] + m[1] * m[1]) / det.abs() + gamma(4)) * gmax;
        let dg = dm_f / (lmin * lmin) + inversion;
        bg[i] = [dg; 3];
        let ga = 2.0 * gamma(s.k + 2);
        let da = [ga * s.a[0], ga * s.a[1]];
        let a = s.av;
        let ab = 2.0 * gamma(2);
        bb[i] = [
            dg * (a[0].abs() + a[1].abs())
                + g[0].abs() * da[0]
                + g[1].abs() * da[1]
                + ab * ((g[0] * a[0]).abs() + (g[1] * a[1]).abs()),
            dg * (a[0].abs() + a[1].abs())
                + g[1].abs() * da[0]
                + g[2].abs() * da[1]
                + ab * ((g[1] * a[0]).abs() + (g[2] * a[1]).abs()),
        ];
        let b = cpu.b[i];
        let (mut ds_b, mut s_abs, mut s_val) = (0.0, 0.0, 0.0);
        for q in pa.lists.of(i) {
            let w = (q.f * pa.p.vol[q.j as usize]).abs() * q.r2();
            ds_b += w * (bb[i][0] * q.dx.abs() + bb[i][1] * q.dy.abs());
            s_abs += w * (1.0 + (b[0] * q.dx).abs() + (b[1] * q.dy).abs());
            s_val += q.f * pa.p.vol[q.j as usize] * (1.0 - b[0] * q.dx - b[1] * q.dy) * q.r2();
        }
        let ds = ds_b + 2.0 * gamma(s.k + 6) * s_abs;
        let l = cpu.lap_l[i];
        // Both backends must take the same branch of the guard s > 1e-3 tr M: s lies
        // farther from the threshold than either side's error (asserted, or the bound
        // below would not apply).
        let threshold = 1e-3 * (m[0] + m[2]);
        let dthreshold = 1e-3 * (bm[i][0] + bm[i][2]) + 2.0 * gamma(2) * threshold;
        assert!(
            (s_val - threshold).abs() > ds + dthreshold,
            "row {i}: s = {s_val:e} too near the guard {threshold:e}"
        );
        bl[i] = if s_val > threshold {
            l * ds / s_val.abs() + 2.0 * gamma(1) * l
        } else {
            // The fallback Tr(G)/2: dG on both entries, one add and one product.
            dg + 2.0 * gamma(2) * l.abs()
        };
    }
    check(
        "M",
        got.m.as_flattened(),
        cpu.m.as_flattened(),
        bm.as_flattened(),
    );
    check(
        "G",
        got.g.as_flattened(),
        cpu.g.as_flattened(),
        bg.as_flattened(),
    );
    check(
        "b",
        got.b.as_flattened(),
        cpu.b.as_flattened(),
        bb.as_flattened(),
    );
    check("L", &got.lap_l, &cpu.lap_l, &bl);
}

/// Two splash particles 0.33 dx apart with no other neighbour (the CPU's
/// `a_lone_pair_diffuses`, verification/free_surface.rs): M_i is singular, and
/// `correction.wgsl` keeps the CPU's b_i = 0 there, so the device Laplacian's weight on
/// u_j - u_i is positive (diffusive). With b_i from the fallback G_i = (2/tr M) I,
/// b_i . x_ij = 2 and the weight is -w: the row's sign flips. Exact zeros on both
/// sides; the Laplacian's sign only (its value is the CPU's to the bound of
/// `laplacian_matches_the_cpu`).
#[test]
fn a_lone_pair_has_no_first_order_correction() {
    let Some(gpu) = gpu_or_skip("a_lone_pair_has_no_first_order_correction") else {
        return;
    };
    let (dx, h) = (0.02, 0.026);
    let mut p = crate::particles::Particles::default();
    p.push(crate::particles::Kind::Fluid, 0.0, 0.0, dx * dx, h);
    p.push(
        crate::particles::Kind::Fluid,
        0.08 * dx,
        0.32 * dx,
        dx * dx,
        h,
    );
    let period = Periodicity::none();
    let grid = CellGrid::build(&p.x, &p.y, 2.0 * h, &period);
    let mut host = NeighbourLists::default();
    crate::neighbours::build_lists(&p, &grid, &period, &mut host);
    let mut cpu = Geometry::default();
    operators::correction_matrices(&p.vol, &host, &mut cpu);
    let lists = DeviceLists::upload(gpu, &host);
    let vol = gpu.upload_f64("vol", &p.vol);
    let ops = Operators::new(gpu).unwrap();
    let geo = ops.correction_matrices(gpu, &lists, &vol).unwrap();
    let got = geo.download(gpu);
    let u = [0.0, 1.0];
    let ub = gpu.upload_f64("u", &u);
    let lap = gpu.download_f64(&ops.laplacian(gpu, &lists, &vol, &geo, &ub).unwrap(), 2);
    for i in 0..2 {
        assert_eq!(host.of(i).len(), 1);
        assert_eq!(cpu.b[i], [0.0, 0.0], "the CPU's row {i}");
        assert_eq!(got.b[i], [0.0, 0.0], "row {i}: b on the device");
        // u_j - u_i = +-1: the Laplacian has its sign.
        assert!(lap[i] * (u[1 - i] - u[i]) > 0.0, "row {i}: {}", lap[i]);
    }
}

/// A smooth field with no symmetry the lattice could hide a wrong index behind.
pub(super) fn field(x: f64, y: f64) -> f64 {
    (3.0 * x + 0.5).sin() * (2.0 * y - 0.3).cos() + x * x - 0.7 * y
}

/// `gradient.wgsl` against `operators::gradient`, on the CPU geometry uploaded (so the
/// kernel alone is compared). Sums of F V (f_j - f_i) x (m = 4), then G applied
/// (2 more): |d grad_x| <= 2 gamma(K + 6) (|g11| S_x + |g12| S_y), S = sum |F V df x|.
#[test]
fn gradient_matches_the_cpu() {
    let Some(gpu) = gpu_or_skip("gradient_matches_the_cpu") else {
        return;
    };
    let pa = patch();
    let n = pa.p.len();
    let f: Vec<f64> = (0..n).map(|i| field(pa.p.x[i], pa.p.y[i])).collect();
    let (mut cx, mut cy) = (vec![0.0; n], vec![0.0; n]);
    operators::gradient(&f, &pa.p.vol, &pa.lists, &pa.geo, &mut cx, &mut cy);
    let (lists, vol) = upload(gpu, &pa);
    let geo = DeviceGeometry::upload(gpu, &pa.geo).unwrap();
    let ops = Operators::new(gpu).unwrap();
    let fb = gpu.upload_f64("f", &f);
    let [gx, gy] = ops.gradient(gpu, &lists, &vol, &geo, &fb).unwrap();
    let (bx, by): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|i| {
            let (mut sx, mut sy) = (0.0, 0.0);
            for q in pa.lists.of(i) {
                let w = (q.f * pa.p.vol[q.j as usize] * (f[q.j as usize] - f[i])).abs();
                sx += w * q.dx.abs();
                sy += w * q.dy.abs();
            }
            let g = pa.geo.g[i];
            let c = 2.0 * gamma(pa.lists.of(i).len() + 6);
            (
                c * (g[0].abs() * sx + g[1].abs() * sy),
                c * (g[1].abs() * sx + g[2].abs() * sy),
            )
        })
        .unzip();
    check("grad_x", &gpu.download_f64(&gx, n), &cx, &bx);
    check("grad_y", &gpu.download_f64(&gy, n), &cy, &by);
}

/// `divergence.wgsl` against `operators::divergence`, on the CPU geometry. Terms
/// (u_j - u_i) (G grad W V)_x + (v_j - v_i) (G grad W V)_y, each weight 4 roundings
/// after F V x (2): m = 8, S = sum |du| (|g11 px| + |g12 py|) + |dv| (|g12 px| + |g22 py|)
/// with p = F V x; bound 2 gamma(K + 8) S.
#[test]
fn divergence_matches_the_cpu() {
    let Some(gpu) = gpu_or_skip("divergence_matches_the_cpu") else {
        return;
    };
    let pa = patch();
    let n = pa.p.len();
    let u: Vec<f64> = (0..n).map(|i| field(pa.p.x[i], pa.p.y[i])).collect();
    let v: Vec<f64> = (0..n).map(|i| field(pa.p.y[i], 1.0 - pa.p.x[i])).collect();
    let mut cpu = vec![0.0; n];
    operators::divergence(&u, &v, &pa.p.vol, &pa.lists, &pa.geo, &mut cpu);
    let (lists, vol) = upload(gpu, &pa);
    let geo = DeviceGeometry::upload(gpu, &pa.geo).unwrap();
    let ops = Operators::new(gpu).unwrap();
    let (ub, vb) = (gpu.upload_f64("u", &u), gpu.upload_f64("v", &v));
    let out = ops.divergence(gpu, &lists, &vol, &geo, [&ub, &vb]).unwrap();
    let bound: Vec<f64> = (0..n)
        .map(|i| {
            let g = pa.geo.g[i];
            let mut s = 0.0;
            for q in pa.lists.of(i) {
                let j = q.j as usize;
                let w = q.f * pa.p.vol[j];
                let (px, py) = ((w * q.dx).abs(), (w * q.dy).abs());
                s += (u[j] - u[i]).abs() * (g[0].abs() * px + g[1].abs() * py)
                    + (v[j] - v[i]).abs() * (g[1].abs() * px + g[2].abs() * py);
            }
            2.0 * gamma(pa.lists.of(i).len() + 8) * s
        })
        .collect();
    check("div", &gpu.download_f64(&out, n), &cpu, &bound);
}

/// `laplacian.wgsl` against `operators::laplacian` (Schwaiger rows), on the CPU
/// geometry. Terms F V (1 - b.x) (f_j - f_i) (m = 6), then the row scale 2 L_i (2):
/// bound 2 gamma(K + 8) 2 L_i sum |F V| (1 + |b_x dx| + |b_y dy|) |f_j - f_i|.
#[test]
fn laplacian_matches_the_cpu() {
    let Some(gpu) = gpu_or_skip("laplacian_matches_the_cpu") else {
        return;
    };
    let pa = patch();
    let n = pa.p.len();
    let f: Vec<f64> = (0..n).map(|i| field(pa.p.x[i], pa.p.y[i])).collect();
    let mut cpu = vec![0.0; n];
    operators::laplacian(&f, &pa.p.vol, &pa.lists, &pa.geo, &mut cpu);
    let (lists, vol) = upload(gpu, &pa);
    let geo = DeviceGeometry::upload(gpu, &pa.geo).unwrap();
    let ops = Operators::new(gpu).unwrap();
    let fb = gpu.upload_f64("f", &f);
    let out = ops.laplacian(gpu, &lists, &vol, &geo, &fb).unwrap();
    let bound: Vec<f64> = (0..n)
        .map(|i| {
            let b = pa.geo.b[i];
            let mut s = 0.0;
            for q in pa.lists.of(i) {
                let w = (q.f * pa.p.vol[q.j as usize]).abs();
                s += w
                    * (1.0 + (b[0] * q.dx).abs() + (b[1] * q.dy).abs())
                    * (f[q.j as usize] - f[i]).abs();
            }
            2.0 * gamma(pa.lists.of(i).len() + 8) * 2.0 * pa.geo.lap_l[i] * s
        })
        .collect();
    check("lap", &gpu.download_f64(&out, n), &cpu, &bound);
}

/// The whole chain on the device (correction matrices, then the gradient on the GPU's
/// own G) is exact on a linear field, independently of the CPU: eq. (3) reproduces
/// grad f = (a, b) wherever M_i is invertible: the sum is M_i (a, b) in exact
/// arithmetic. Bound: the sum's round-off, 2 gamma(K + 6) |G| S with S = sum |F V df x|
/// as in the gradient test, plus how far the device's G is from M's inverse,
/// |G M - I| |(a, b)| (G and M as the device computed them; the residual evaluated here
/// to within 4u |G||M|), plus the gradient of how far the data are from linear: f_i is
/// a x + b y + 0.3 rounded (|e_i| <= gamma(3) (|a x| + |b y| + 0.3)) and the pair's
/// dx is x_j - x_i rounded (u |a dx + b dy|), so |G| sum |F V| (|e_i| + |e_j| +
/// u (|a dx| + |b dy|)) |x| more.
#[test]
fn device_gradient_of_a_linear_field_is_exact() {
    let Some(gpu) = gpu_or_skip("device_gradient_of_a_linear_field_is_exact") else {
        return;
    };
    let pa = patch();
    let n = pa.p.len();
    let (a, b) = (1.7, -0.6);
    let f: Vec<f64> = (0..n)
        .map(|i| a * pa.p.x[i] + b * pa.p.y[i] + 0.3)
        .collect();
    let (lists, vol) = upload(gpu, &pa);
    let ops = Operators::new(gpu).unwrap();
    let geo = ops.correction_matrices(gpu, &lists, &vol).unwrap();
    let fb = gpu.upload_f64("f", &f);
    let [gx, gy] = ops.gradient(gpu, &lists, &vol, &geo, &fb).unwrap();
    let (gx, gy) = (gpu.download_f64(&gx, n), gpu.download_f64(&gy, n));
    let ga: Geometry = geo.download(gpu);
    let mut bx = vec![0.0; n];
    let mut by = vec![0.0; n];
    for i in 0..n {
        let e = |k: usize| gamma(3) * ((a * pa.p.x[k]).abs() + (b * pa.p.y[k]).abs() + 0.3);
        let (mut sx, mut sy, mut px, mut py) = (0.0, 0.0, 0.0, 0.0);
        for q in pa.lists.of(i) {
            let j = q.j as usize;
            let fv = (q.f * pa.p.vol[j]).abs();
            let w = fv * (f[j] - f[i]).abs();
            sx += w * q.dx.abs();
            sy += w * q.dy.abs();
            let data = fv * (e(i) + e(j) + U * ((a * q.dx).abs() + (b * q.dy).abs()));
            px += data * q.dx.abs();
            py += data * q.dy.abs();
        }
        let (g, m) = (ga.g[i], ga.m[i]);
        let c = 2.0 * gamma(pa.lists.of(i).len() + 6);
        // G M - I, symmetric G and M: rows (g0 m0 + g1 m1 - 1, g0 m1 + g1 m2) and
        // (g1 m0 + g2 m1, g1 m1 + g2 m2 - 1).
        let r = [
            (g[0] * m[0] + g[1] * m[1] - 1.0).abs(),
            (g[0] * m[1] + g[1] * m[2]).abs(),
            (g[1] * m[0] + g[2] * m[1]).abs(),
            (g[1] * m[1] + g[2] * m[2] - 1.0).abs(),
        ];
        let gm = g.iter().fold(0.0f64, |s, v| s.max(v.abs()))
            * m.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        let slack = 4.0 * U * 2.0 * gm * (a.abs() + b.abs());
        let data = [
            g[0].abs() * px + g[1].abs() * py,
            g[1].abs() * px + g[2].abs() * py,
        ];
        bx[i] = c * (g[0].abs() * sx + g[1].abs() * sy)
            + r[0] * a.abs()
            + r[1] * b.abs()
            + slack
            + data[0];
        by[i] = c * (g[1].abs() * sx + g[2].abs() * sy)
            + r[2] * a.abs()
            + r[3] * b.abs()
            + slack
            + data[1];
    }
    check("grad_x of a x + b y", &gx, &vec![a; n], &bx);
    check("grad_y of a x + b y", &gy, &vec![b; n], &by);
}

/// `scan.wgsl` against the serial prefix sum, over three levels of blocks (100 003
/// values: 391 blocks of 256, then 2, then 1), exactly: integer sums.
#[test]
fn prefix_sum_matches_the_serial_sum() {
    let Some(gpu) = gpu_or_skip("prefix_sum_matches_the_serial_sum") else {
        return;
    };
    let mut rng = verify::Rng::new(11);
    let data: Vec<u32> = (0..100_003)
        .map(|_| (rng.uniform() * 20.0) as u32)
        .collect();
    let mut want = data.clone();
    for k in 1..want.len() {
        want[k] += want[k - 1];
    }
    let bin = Binning::new(gpu).unwrap();
    for len in [1, 2, 255, 256, 257, 65_536, data.len()] {
        let buf = gpu.upload_u32("scan", &data[..len]);
        bin.scan(gpu, &buf, len).unwrap();
        assert_eq!(gpu.download_u32(&buf, len), want[..len], "len {len}");
    }
}

/// `cells.wgsl`, `scan.wgsl`, `scatter.wgsl`, `sort_cells.wgsl` against
/// `CellGrid::build`, exactly (cell_start and order are integers): on the perturbed
/// patch with its particles shuffled (so the order is not already sorted), on a set
/// periodic in x with particles on both ends of the period, and with one particle at
/// NaN (which the CPU puts in cell 0).
#[test]
fn binning_matches_the_cpu_grid() {
    let Some(gpu) = gpu_or_skip("binning_matches_the_cpu_grid") else {
        return;
    };
    let pa = patch();
    let n = pa.p.len();
    let perm = shuffle(n, &mut verify::Rng::new(5));
    let mut x: Vec<f64> = perm.iter().map(|&k| pa.p.x[k]).collect();
    let y: Vec<f64> = perm.iter().map(|&k| pa.p.y[k]).collect();
    let cell = crate::neighbours::max_support(&pa.p.h);
    let bin = Binning::new(gpu).unwrap();
    let mut periodic = Periodicity::none();
    periodic.periodic_x = true;
    (periodic.xmin, periodic.xmax) = (0.0, 1.0);
    let mut with_nan = x.clone();
    with_nan[17] = f64::NAN;
    x[3] = 0.0;
    x[4] = 1.0 - 1e-17;
    for (what, xs, period) in [
        ("shuffled patch", &x, Periodicity::none()),
        ("periodic in x", &x, periodic),
        ("one NaN", &with_nan, Periodicity::none()),
    ] {
        let grid = CellGrid::build(xs, &y, cell, &period);
        let (bx, by) = (gpu.upload_f64("x", xs), gpu.upload_f64("y", &y));
        let dev = bin.bin(gpu, [&bx, &by], n, &grid).unwrap();
        let start = gpu.download_u32(&dev.start, dev.n_cells + 1);
        let want: Vec<u32> = grid.cell_start.iter().map(|&s| s as u32).collect();
        assert_eq!(start, want, "{what}: cell_start");
        assert_eq!(gpu.download_u32(&dev.order, n), grid.order, "{what}: order");
        let _ = writeln!(
            std::io::stderr(),
            "  binning, {what}: {n} particles in {} cells, cell_start and order identical",
            dev.n_cells
        );
    }
}

/// `sort_cells.wgsl` on its own: the atomics of `scatter.wgsl` may happen to place a
/// cell's particles in index order (lavapipe runs them so), which would leave the sort
/// untested by `binning_matches_the_cpu_grid`. Cells of 0 to 40 slots, each reversed
/// and interleaved, must come back ascending, and the cells' contents unmixed.
#[test]
fn sort_cells_sorts_every_cell() {
    let Some(gpu) = gpu_or_skip("sort_cells_sorts_every_cell") else {
        return;
    };
    let sizes: Vec<u32> = (0..300u32).map(|c| (c * 7) % 41).collect();
    let mut start = vec![0u32];
    for s in &sizes {
        start.push(start.last().unwrap() + s);
    }
    // Cell c holds the values c, c + 300, c + 600, ... in a scrambled order.
    let mut order: Vec<u32> = Vec::new();
    let mut want: Vec<u32> = Vec::new();
    for (c, &s) in sizes.iter().enumerate() {
        let vals: Vec<u32> = (0..s).map(|k| c as u32 + 300 * k).collect();
        want.extend(&vals);
        let (even, odd): (Vec<u32>, Vec<u32>) = vals.iter().rev().partition(|&&v| v % 2 == 0);
        order.extend(odd.iter().chain(&even));
    }
    let bin = Binning::new(gpu).unwrap();
    let (sb, ob) = (
        gpu.upload_u32("start", &start),
        gpu.upload_u32("order", &order),
    );
    bin.sort_cells(gpu, &sb, &ob, sizes.len()).unwrap();
    assert_ne!(order, want, "the input was scrambled");
    assert_eq!(gpu.download_u32(&ob, order.len()), want);
}
