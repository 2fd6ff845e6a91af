//! `correct.rs` (the correction stage on the device) against its CPU twin,
//! `scheme::pressure::correct` followed by `scheme::boundary::update_dummies`, on the
//! perturbed patch of `tests.rs` with the CPU's lists and geometry uploaded.
//!
//! The patch is all fluid; the test gives some particles the other kinds (walls with
//! dummies linked to them, inlet boundary particles with theirs, outlet particles: the
//! kinds decide only the update, not the lists) and marks the top rows as free surface.
//! So every branch of the air term runs: rows with a surface neighbour (p_a = 0), the
//! cut supports of the other three edges (the linear least-squares p_a), and interior
//! rows without an air term. The dummies' minimum image crosses a period in x.
//!
//! # The bound (Higham's gamma(n), as in `tests.rs`; two backends: twice one's error)
//! * grad dp before the air term: `gradient_matches_the_cpu`'s bound,
//!   2 gamma(K + 6) (|g11| S_x + |g12| S_y).
//! * a = sum F V x: 2 gamma(K + 2) sum |F V x| per component; b = G a: |G| da +
//!   2 gamma(2) |G||a|.
//! * the linear estimate p_a (first order): the computed coefficients solve
//!   (A + E) c = r + dr with |E| <= gamma(K + 3) A_abs (assembly, 3 roundings a
//!   term) plus gamma(9) |L||U| (LU with partial pivoting and the two triangular
//!   solves, Higham thm. 9.4) and |dr| <= gamma(K + 3) r_abs, so |dc|_inf <=
//!   |A^-1|_inf ((gamma(K + 3) |A_abs|_inf + gamma(9) ||L||U||_inf) |c|_inf +
//!   gamma(K + 3) |r_abs|_inf), twice that between the backends.
//! * the term (f_i - p_a) b: |f_i - p_a| db + |b| dp_a + 2 gamma(2) |term|; the sum
//!   grad + term: one more rounding, 2 gamma(1) |sum|.
//! * u^{n+1} = u* - dt grad: dt d(grad) + 2 gamma(2) (|u*| + |dt grad|); p^n + dp: one
//!   rounding, 2 gamma(1) |p^{n+1}|.
//! * a wall dummy's p_b + g.(x_d - x_b): its wall's bound, plus |g| times the minimum
//!   image's 2 gamma(2) (|x_d - x_b| + |l round|), plus 2 gamma(3) (|p_b| + |g_x dx| +
//!   |g_y dy|); an inlet dummy's copy: its boundary particle's bound; zeros exactly.

use super::correct::{Correction, CorrectionInputs};
use super::operators::{DeviceGeometry, DeviceLists, Operators};
use super::tests::{check, field, gamma, gpu_or_skip, patch};
use crate::operators::min_eigenvalue;
use crate::particles::{Kind, Periodicity};
use crate::scheme::free_surface::CUT_SUPPORT;
use crate::scheme::{boundary, pressure};
use nalgebra::{Matrix3, Vector3};

/// The linear estimate's value at row i and its first-order bound (module doc), or None
/// where the fit is singular (the CPU's test, with a margin of 1e-3 on either side of
/// its threshold so that no row sits where round-off could flip the branch).
fn estimate_bound(pa: &crate::verify::Patch, f: &[f64], i: usize) -> Option<(f64, f64)> {
    let (mut a, mut a_abs) = (Matrix3::<f64>::zeros(), Matrix3::<f64>::zeros());
    let (mut r, mut r_abs) = (Vector3::<f64>::zeros(), Vector3::<f64>::zeros());
    let k = pa.lists.of(i).len();
    for q in pa.lists.of(i) {
        let j = q.j as usize;
        if j == i {
            continue;
        }
        let w = q.f.abs() * pa.p.vol[j];
        let e = Vector3::new(1.0, q.dx, q.dy);
        a += w * e * e.transpose();
        a_abs += (w * e * e.transpose()).abs();
        r += w * f[j] * e;
        r_abs += (w * f[j] * e).abs();
    }
    let lu = a.lu();
    let det = lu.determinant();
    let limit = 1e-10 * a[(0, 0)] * a[(1, 1)] * a[(2, 2)];
    assert!(
        (det.abs() - limit).abs() > 1e-3 * limit,
        "row {i}: the fit's determinant sits at its threshold"
    );
    if det.abs() <= limit {
        return None;
    }
    let c = lu.solve(&r).unwrap();
    let inv = a.try_inverse().unwrap();
    let lu_abs = lu.l().abs() * lu.u().abs();
    let g = gamma(k + 3);
    let dc = inv.abs().row_sum().max()
        * ((g * a_abs.abs().row_sum().max() + gamma(9) * lu_abs.row_sum().max()) * c.amax()
            + g * r_abs.amax());
    Some((c[0], 2.0 * dc))
}

#[test]
fn correction_matches_the_cpu() {
    let Some(gpu) = gpu_or_skip("correction_matches_the_cpu") else {
        return;
    };
    let pa = patch();
    let n = pa.p.len();
    let dx = pa.dx;
    let mut p = pa.p.clone();
    let (x, y) = (pa.p.x.clone(), pa.p.y.clone());
    // Kinds: walls along the bottom row, wall dummies linked to walls (some across the
    // period in x), inlet boundary particles with their dummies, outlet particles.
    let walls: Vec<usize> = (0..n).filter(|&i| y[i] < dx && x[i] > 2.0 * dx).collect();
    for &w in &walls {
        p.kind[w] = Kind::Wall;
    }
    let mut inlet = Vec::new();
    for i in 0..n {
        if p.kind[i] != Kind::Fluid || y[i] < 3.0 * dx {
            continue;
        }
        match i % 37 {
            3 => {
                p.kind[i] = Kind::WallDummy;
                // Every other one to a wall on the far side of the period.
                let w = walls[(i / 37) % walls.len()];
                p.link[i] = w as u32;
            }
            11 => {
                p.kind[i] = Kind::InletBoundary;
                inlet.push(i);
            }
            19 if !inlet.is_empty() => {
                p.kind[i] = Kind::InletDummy;
                p.link[i] = *inlet.last().unwrap() as u32;
            }
            29 => p.kind[i] = Kind::Outlet,
            _ => {}
        }
    }
    // The top rows are free surface; every other particle is not.
    for i in 0..n {
        p.colour[i] = if y[i] > 1.0 - 1.5 * dx { 0.0 } else { 1.0 };
    }
    p.u = (0..n).map(|i| field(x[i], y[i])).collect();
    p.v = (0..n).map(|i| field(y[i], 1.0 - x[i])).collect();
    p.p = (0..n).map(|i| field(1.0 - y[i], x[i])).collect();
    let dp: Vec<f64> = (0..n)
        .map(|i| 0.1 * field(x[i] + 0.2, 0.8 * y[i]))
        .collect();
    let dt = 0.013;
    let gravity = [0.3, -1.0];
    let mut period = Periodicity::none();
    period.periodic_x = true;
    (period.xmin, period.xmax) = (0.0, 1.0);

    // The CPU stage.
    let mut cpu = p.clone();
    let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
    let near = pressure::Near {
        lists: &pa.lists,
        geo: &pa.geo,
    };
    pressure::correct(&mut cpu, near, dt, &dp, &mut gx, &mut gy);
    boundary::update_dummies(&mut cpu, &period, gravity[0], gravity[1]);

    // The device stage.
    let ops = Operators::new(gpu).unwrap();
    let corr = Correction::new(gpu).unwrap();
    let lists = DeviceLists::upload(gpu, &pa.lists);
    let geo = DeviceGeometry::upload(gpu, &pa.geo).unwrap();
    let vol = gpu.upload_f64("vol", &p.vol);
    let kind = gpu.upload_u32("kind", &Correction::kinds(&p));
    let (colour, link) = (
        gpu.upload_f64("colour", &p.colour),
        gpu.upload_u32("link", &p.link),
    );
    let (bx, by, bdp) = (
        gpu.upload_f64("x", &x),
        gpu.upload_f64("y", &y),
        gpu.upload_f64("dp", &dp),
    );
    let (bu, bv, bp) = (
        gpu.upload_f64("u", &p.u),
        gpu.upload_f64("v", &p.v),
        gpu.upload_f64("p", &p.p),
    );
    let inp = CorrectionInputs {
        kind: &kind,
        colour: &colour,
        link: &link,
        x: &bx,
        y: &by,
        dp: &bdp,
        dt,
        gravity,
        period: &period,
    };
    corr.run(gpu, &ops, (&lists, &vol, &geo), &inp, [&bu, &bv, &bp])
        .unwrap();
    let (du, dv, dpp) = (
        gpu.download_f64(&bu, n),
        gpu.download_f64(&bv, n),
        gpu.download_f64(&bp, n),
    );

    // The bounds, row by row.
    let (mut b_u, mut b_v, mut b_p) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut branches = [0usize; 3]; // surface neighbour, cut support, no air term
    for i in 0..n {
        let k = pa.lists.of(i).len();
        let g = pa.geo.g[i];
        let (mut sx, mut sy, mut ax, mut ay, mut aax, mut aay) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let mut surface_near = false;
        for q in pa.lists.of(i) {
            let j = q.j as usize;
            let w = q.f * p.vol[j];
            let t = (w * (dp[j] - dp[i])).abs();
            sx += t * q.dx.abs();
            sy += t * q.dy.abs();
            ax += w * q.dx;
            ay += w * q.dy;
            aax += w.abs() * q.dx.abs();
            aay += w.abs() * q.dy.abs();
            surface_near |= matches!(p.kind[j], Kind::Fluid | Kind::Outlet | Kind::InletBoundary)
                && p.is_free_surface(j);
        }
        let c = 2.0 * gamma(k + 6);
        let mut bgx = c * (g[0].abs() * sx + g[1].abs() * sy);
        let mut bgy = c * (g[1].abs() * sx + g[2].abs() * sy);
        if p.kind[i] == Kind::Fluid && !p.is_free_surface(i) {
            let lmin = min_eigenvalue(&pa.geo.m[i]);
            let pa_and_bound = if surface_near {
                branches[0] += 1;
                Some((0.0, 0.0))
            } else if lmin < CUT_SUPPORT {
                assert!(
                    (lmin - CUT_SUPPORT).abs() > 1e-9,
                    "row {i} at the threshold"
                );
                branches[1] += 1;
                estimate_bound(&pa, &dp, i)
            } else {
                branches[2] += 1;
                None
            };
            if let Some((pa_value, dpa)) = pa_and_bound {
                let da = 2.0 * gamma(k + 2);
                let (dax, day) = (da * aax, da * aay);
                let bvec = [g[0] * ax + g[1] * ay, g[1] * ax + g[2] * ay];
                let dbx = g[0].abs() * dax
                    + g[1].abs() * day
                    + 2.0 * gamma(2) * ((g[0] * ax).abs() + (g[1] * ay).abs());
                let dby = g[1].abs() * dax
                    + g[2].abs() * day
                    + 2.0 * gamma(2) * ((g[1] * ax).abs() + (g[2] * ay).abs());
                let fpa = (dp[i] - pa_value).abs();
                bgx += fpa * dbx + bvec[0].abs() * dpa + 2.0 * gamma(2) * (fpa * bvec[0]).abs();
                bgy += fpa * dby + bvec[1].abs() * dpa + 2.0 * gamma(2) * (fpa * bvec[1]).abs();
                bgx += 2.0 * gamma(1) * gx[i].abs();
                bgy += 2.0 * gamma(1) * gy[i].abs();
            }
        }
        match p.kind[i] {
            Kind::Fluid => {
                b_u[i] = dt * bgx + 2.0 * gamma(2) * (p.u[i].abs() + (dt * gx[i]).abs());
                b_v[i] = dt * bgy + 2.0 * gamma(2) * (p.v[i].abs() + (dt * gy[i]).abs());
                b_p[i] = 2.0 * gamma(1) * cpu.p[i].abs();
            }
            Kind::Wall | Kind::InletBoundary | Kind::Outlet => {
                b_p[i] = 2.0 * gamma(1) * cpu.p[i].abs();
            }
            Kind::WallDummy | Kind::InletDummy => {}
        }
    }
    for i in 0..n {
        let b = p.link[i] as usize;
        match p.kind[i] {
            Kind::WallDummy => {
                let (rx, ry) = (x[i] - x[b], y[i] - y[b]);
                let (ddx, ddy) = period.min_image(rx, ry);
                let wrap = (rx - ddx).abs();
                b_p[i] = b_p[b]
                    + gravity[0].abs() * 2.0 * gamma(2) * (rx.abs() + wrap)
                    + 2.0
                        * gamma(3)
                        * (cpu.p[b].abs() + (gravity[0] * ddx).abs() + (gravity[1] * ddy).abs());
            }
            Kind::InletDummy => b_p[i] = b_p[b],
            _ => {}
        }
    }
    let crossing = (0..n)
        .filter(|&i| p.kind[i] == Kind::WallDummy)
        .filter(|&i| (x[i] - x[p.link[i] as usize]).abs() > 0.5)
        .count();
    let kinds = |k: Kind| p.kind.iter().filter(|&&q| q == k).count();
    eprintln!(
        "  branches: surface neighbour {}, cut support {}, no air term {}; wall dummies {} \
         ({crossing} across the period), inlet dummies {}, outlet {}",
        branches[0],
        branches[1],
        branches[2],
        kinds(Kind::WallDummy),
        kinds(Kind::InletDummy),
        kinds(Kind::Outlet)
    );
    assert!(
        branches.iter().all(|&b| b > 0),
        "every branch runs: {branches:?}"
    );
    assert!(crossing > 0 && kinds(Kind::InletDummy) > 0 && kinds(Kind::Outlet) > 0);
    check("u", &du, &cpu.u, &b_u);
    check("v", &dv, &cpu.v, &b_v);
    check("p", &dpp, &cpu.p, &b_p);
}
