//! SPH operators of section 2.2 and 2.6: correction matrix (eq. 4), corrected gradient
//! and divergence (eq. 3, Chen et al. 1999), Schwaiger (2008) Laplacian (eqs. 3, 5), the
//! second-order consistent Laplacian of Fatehi & Manzari (2011) as a case option
//! (`[operators] laplacian`), and the Rhie-Chow divergence (eqs. 24-26).
//!
//! Convention (the paper's): x_ij = x_j - x_i, grad_i W_ij = F_ij x_ij (see `kernel`).
//! Every sum runs over all neighbours in the lists (fluid, wall and dummy particles).

pub use crate::config::schema::Laplacian;
use crate::neighbours::{NeighbourLists, Pair};
use crate::particles::Particles;
use rayon::prelude::*;

/// Per-particle quantities derived from positions alone, recomputed after each
/// neighbour search.
#[derive(Debug, Clone, Default)]
pub struct Geometry {
    /// M_i = sum_j x_ij (x) grad_i W_ij V_j, symmetric: [m11, m12, m22].
    pub m: Vec<[f64; 3]>,
    /// Correction matrix G_i = M_i^{-1} (eq. 4), symmetric: [g11, g12, g22].
    pub g: Vec<[f64; 3]>,
    /// b_i = G_i sum_j grad_i W_ij V_j: the Laplacian's first-order correction vector.
    pub b: Vec<[f64; 2]>,
    /// Laplacian normalisation L_i (eq. 5, corrected; see `correction_matrices`).
    pub lap_l: Vec<f64>,
    /// The Laplacian asked for; set before `correction_matrices` (default Schwaiger).
    pub laplacian: Laplacian,
    /// Whether row i uses the consistent Laplacian (Fatehi & Manzari); false: Schwaiger's.
    pub lap_consistent: Vec<bool>,
    /// Its renormalisation tensor B_i, symmetric: [b11, b12, b22].
    pub lap_t: Vec<[f64; 3]>,
    /// Its gradient-correction vector e_i = G_i sum_j (B_i : A_ij) x_ij.
    pub lap_e: Vec<[f64; 2]>,
    /// Rows of the last `correction_matrices` where the consistent Laplacian was asked
    /// for but its 3x3 system (or M_i) was singular: they use Schwaiger's.
    pub lap_singular: usize,
    /// Free-surface rows given back to Schwaiger's by `laplacian_surface_fallback`.
    pub lap_surface: usize,
}

/// Relative size of det(M) below which M is treated as singular (an isolated particle,
/// or one whose neighbours are collinear); G then falls back to M's scalar inverse.
const SINGULAR: f64 = 1e-6;

#[inline]
/// Whether a symmetric 2x2 M is singular for [`inv_sym`] (also NaN: no neighbours with
/// finite weights).
fn is_singular(m: [f64; 3]) -> bool {
    let det = m[0] * m[2] - m[1] * m[1];
    let tr = m[0] + m[2];
    det.is_nan() || det <= SINGULAR * tr * tr
}

/// G = M^-1 of a symmetric 2x2 matrix [m11, m12, m22]; where M is singular, (2/tr M) I.
pub fn inv_sym(m: [f64; 3]) -> [f64; 3] {
    let det = m[0] * m[2] - m[1] * m[1];
    let tr = m[0] + m[2];
    if is_singular(m) {
        let s = if tr > 0.0 { 2.0 / tr } else { 1.0 };
        return [s, 0.0, s];
    }
    [m[2] / det, -m[1] / det, m[0] / det]
}

/// Smallest eigenvalue of M_i below which a free-surface particle's correction matrix
/// is floored ([`floor_surface_gradients`]). G_i = M_i^-1 multiplies whatever part of
/// f_j - f_i is not linear by up to 1 / lambda_min, and a splash particle whose
/// neighbours nearly lie on a line through it has lambda_min near 0. In the dam break
/// (dx = 0.02, t = 3.25) such a particle had lambda_min about 0.005: its neighbours'
/// pressure (-0.53) gave it a corrected gradient about 200 times the plain sum's, and it
/// was shot up the far wall at 13 sqrt(g a) in one step
/// (`a_nearly_collinear_neighbourhood_gets_a_bounded_gradient`). The floor sits below
/// the supports a lattice-like fluid's shape gives: with h = 1.3 dx lambda_min is 0.49
/// on a flat surface, 0.42 on the top row of a sheet two particles thick, 0.28 at the
/// corner of a block (the dam-break column's), 0.065 to 0.071 at the tip of a lattice
/// wedge of 45 to 75 degrees, 0.0026 at 30 degrees and 0 on a single row
/// (`the_corners_and_wedges_of_a_lattice_keep_an_exact_gradient`). So the gradient stays
/// exact on linear fields at all of these but the sharpest tips, and a splash
/// particle's gradient is at most 1 / 0.05 = 20 times the plain sum.
pub const EIGEN_FLOOR: f64 = 0.05;

/// M^-1 of a symmetric 2x2 M with its eigenvalues floored at [`EIGEN_FLOOR`]: M's
/// inverse along the eigenvectors with lambda >= the floor, 1 / floor along the others
/// (so |G|_2 <= 1 / floor). M's inverse itself where lambda_min >= the floor; the
/// identity where M is zero or NaN.
pub fn floored_inverse(m: [f64; 3]) -> [f64; 3] {
    let lambda = min_eigenvalue(&m);
    if lambda >= EIGEN_FLOOR {
        let det = m[0] * m[2] - m[1] * m[1];
        return [m[2] / det, -m[1] / det, m[0] / det];
    }
    let tr = m[0] + m[2];
    if tr.is_nan() || tr <= 0.0 {
        return [1.0, 0.0, 1.0];
    }
    // lambda = mean +- rad; the projector on the first eigenvector is
    // P1 = (M - lambda_2 I) / (2 rad), and G = inv2 I + (inv1 - inv2) P1 (no
    // trigonometry: it stays a few flops, as on the GPU).
    let mean = 0.5 * tr;
    let d = 0.5 * (m[0] - m[2]);
    let rad = (d * d + m[1] * m[1]).sqrt();
    let inv1 = 1.0 / (mean + rad).max(EIGEN_FLOOR);
    let inv2 = 1.0 / (mean - rad).max(EIGEN_FLOOR);
    if rad == 0.0 {
        return [inv1, 0.0, inv1];
    }
    let k = (inv1 - inv2) / (2.0 * rad);
    [inv2 + k * (rad + d), k * m[1], inv2 + k * (rad - d)]
}

/// Free-surface particles with lambda_min(M_i) < [`EIGEN_FLOOR`] take the floored
/// inverse as G_i (eq. 4); call after the free-surface detection. Only surface rows: a
/// surface particle's pressure is given (p = 0), so its G_i enters only its own
/// gradient (predictor and correction, eqs. 8 and 12) and no unknown row of the pressure
/// equation; an interior row keeps M_i's inverse, on which the projection's stability
/// rests (a pressure spike must expand its own particle: `free_surface::add_air_pressure`,
/// `pressure_spike_in_a_rarefied_patch_expands`, which fails with the floor on interior
/// rows too). b_i and L_i keep M_i's inverse (the Laplacian is unchanged). Returns the
/// number of rows floored.
pub fn floor_surface_gradients(geo: &mut Geometry, p: &Particles) -> usize {
    let mut floored = 0;
    for i in 0..p.len() {
        if p.is_free_surface(i) && min_eigenvalue(&geo.m[i]) < EIGEN_FLOOR {
            geo.g[i] = floored_inverse(geo.m[i]);
            floored += 1;
        }
    }
    floored
}

#[inline]
pub fn apply_sym(g: &[f64; 3], x: f64, y: f64) -> (f64, f64) {
    (g[0] * x + g[1] * y, g[1] * x + g[2] * y)
}

/// Smallest eigenvalue of a symmetric 2x2 matrix.
#[inline]
pub fn min_eigenvalue(m: &[f64; 3]) -> f64 {
    let mean = 0.5 * (m[0] + m[2]);
    let d = 0.5 * (m[0] - m[2]);
    mean - (d * d + m[1] * m[1]).sqrt()
}

/// Correction matrix G_i (eq. 4) and the Laplacian data of every particle.
///
/// Laplacian (Schwaiger 2008, as used in eq. 3): with c_ij = F_ij V_j (1 - b_i . x_ij),
///   lap f_i = 2 L_i sum_j c_ij (f_j - f_i).
/// Using b_i = G_i sum_j grad W V (the *corrected* gradient, as in Schwaiger's
/// original, where the first-order term is removed with the corrected gradient of f)
/// makes the operator exact on linear fields on any particle set. The paper prints
/// b_i = sum_j grad W V (uncorrected) and L_i = Tr(G_i) (eq. 5); with that L_i the
/// Laplacian of x^2 + y^2 comes out 8, not 4, in the interior (M = I there, so
/// 2 Tr(G) = 4 = twice the dimension): the printed eq. (5) is off by the factor d = 2.
/// Schwaiger's normalisation fixes the scalar so that the quadratic |x - x_i|^2 has
/// Laplacian exactly 2d = 4:  L_i = 2 / sum_j c_ij |x_ij|^2, which equals Tr(G_i)/2
/// when M_i is isotropic. Verified by `verification/operators.rs`.
pub fn correction_matrices(vol: &[f64], lists: &NeighbourLists, geo: &mut Geometry) {
    let n = lists.len();
    geo.m.resize(n, [0.0; 3]);
    geo.g.resize(n, [0.0; 3]);
    geo.b.resize(n, [0.0; 2]);
    geo.lap_l.resize(n, 0.0);
    (
        geo.m.par_iter_mut(),
        geo.g.par_iter_mut(),
        geo.b.par_iter_mut(),
        geo.lap_l.par_iter_mut(),
    )
        .into_par_iter()
        .enumerate()
        .for_each(|(i, (m, g, b, l))| {
            let mut mm = [0.0; 3];
            let (mut ax, mut ay) = (0.0, 0.0);
            for q in lists.of(i) {
                let w = q.f * vol[q.j as usize];
                mm[0] += w * q.dx * q.dx;
                mm[1] += w * q.dx * q.dy;
                mm[2] += w * q.dy * q.dy;
                ax += w * q.dx;
                ay += w * q.dy;
            }
            *m = mm;
            *g = inv_sym(mm);
            // Where M_i is singular (one neighbour, or all on a line) G_i is the
            // fallback (2/tr M) I, and b_i . x_ij = 2 for a lone neighbour: the
            // first-order term would make its Laplacian weight w (1 - b . x) = -w,
            // anti-diffusive. No first-order correction there (b = 0), the plain
            // normalised weights. Seen in the dam break (dx = 0.02, t = 5.04): a pair
            // of splash particles 0.33 dx apart, one neighbour each, their viscous
            // term driving their velocities apart, one kicked from 1.4 to 10 in a step.
            let (bx, by) = if is_singular(mm) {
                (0.0, 0.0)
            } else {
                apply_sym(g, ax, ay)
            };
            *b = [bx, by];
            let mut s = 0.0;
            for q in lists.of(i) {
                let c = q.f * vol[q.j as usize] * (1.0 - bx * q.dx - by * q.dy);
                s += c * q.r2();
            }
            // Guard: with very few neighbours the sum can vanish; fall back to Tr(G)/2.
            *l = if s > 1e-3 * (mm[0] + mm[2]) {
                2.0 / s
            } else {
                0.5 * (g[0] + g[2])
            };
        });
    consistent_laplacian(vol, lists, geo);
}

/// Relative size (|det C| over the product of C's column norms, 1 for orthogonal
/// columns) below which the consistent Laplacian's 3x3 system is treated as singular:
/// B_i would then carry an error amplified by more than about 1e6.
const SINGULAR_LAPLACIAN: f64 = 1e-6;

/// The second-order consistent Laplacian (Fatehi & Manzari 2011, "Error estimation in
/// smoothed particle hydrodynamics and a new scheme for second derivatives", Comput.
/// Math. Appl. 61, 482-498: their new scheme). In the paper's convention x_ij = x_j - x_i,
/// grad_i W_ij = F_ij x_ij, with A_ij = F_ij V_j x_ij x_ij^T / |x_ij|^2 (F&M's
/// e_ij (x) grad W_ij V_j / r_ij) and the corrected gradient g_i of eq. (3),
///   lap f_i = B_i : sum_j A_ij (f_j - f_i - x_ij . g_i),
/// with B_i a symmetric 2x2 tensor. As in F&M, B_i comes from the second-order Taylor
/// condition with the gradient's own second-order error included, which here is the
/// exactness condition on quadratics (for a quadratic the Taylor series stops).
/// Row form: g_i = sum_k (f_k - f_i) G_i F_ik V_k x_ik sits in i's own neighbour list,
/// so the row stays compact,
///   lap f_i = sum_j w_ij (f_j - f_i),
///   w_ij = F_ij V_j [ x_ij^T B_i x_ij / |x_ij|^2 - e_i . x_ij ],
///   e_i = G_i sum_k (B_i : A_ik) x_ik.
/// The bracket f_j - f_i - x_ij . g_i vanishes for every linear f (g_i is exact there),
/// so constants and linear fields are exact for any B_i. For f = x^T H x / 2 + linear,
/// f_j - f_i = x_ij . grad f_i + x_ij^T H x_ij / 2 exactly, and the row gives
/// sum_j w_ij x_ij^T H x_ij / 2: it equals tr H for every symmetric H when
///   sum_j w_ij x_ij (x) x_ij = 2 I,
/// three equations (xx, xy, yy) linear in the three entries of B_i (w_ij is linear in
/// B_i). With phi_m(x) = (x^2, 2xy, y^2)/r^2 (the basis B = E11, E12 + E21, E22),
/// psi_r(x) = (x^2, xy, y^2) and the sums P_rm = sum F V phi_m psi_r,
/// Q_r = sum F V psi_r x, U_m = sum F V phi_m x, the system is
///   C beta = (2, 0, 2),  C_rm = P_rm - Q_r . G_i U_m,
/// and e_i = G_i sum_m beta_m U_m. On a symmetric lattice Q = 0, B_i is isotropic and
/// the row equals Schwaiger's. Where C (or M_i) is singular the row keeps Schwaiger's
/// (counted in `lap_singular`). Verified by `verification/operators.rs`.
fn consistent_laplacian(vol: &[f64], lists: &NeighbourLists, geo: &mut Geometry) {
    let n = lists.len();
    let on = geo.laplacian == Laplacian::FatehiManzari;
    geo.lap_consistent.clear();
    geo.lap_consistent.resize(n, false);
    geo.lap_singular = 0;
    geo.lap_surface = 0;
    if !on {
        geo.lap_t.clear();
        geo.lap_e.clear();
        return;
    }
    geo.lap_t.resize(n, [0.0; 3]);
    geo.lap_e.resize(n, [0.0; 2]);
    let (m, g) = (&geo.m, &geo.g);
    (
        geo.lap_consistent.par_iter_mut(),
        geo.lap_t.par_iter_mut(),
        geo.lap_e.par_iter_mut(),
    )
        .into_par_iter()
        .enumerate()
        .for_each(|(i, (ok, t, e))| {
            let mm = m[i];
            let det = mm[0] * mm[2] - mm[1] * mm[1];
            let tr = mm[0] + mm[2];
            // G_i is M_i's inverse only off the singular fallback of `inv_sym`.
            if det.is_nan() || det <= SINGULAR * tr * tr {
                return;
            }
            let mut pm = [[0.0; 3]; 3];
            let mut qv = [[0.0; 2]; 3];
            let mut uv = [[0.0; 2]; 3];
            for q in lists.of(i) {
                let w = q.f * vol[q.j as usize];
                let (x, y) = (q.dx, q.dy);
                let r2 = q.r2();
                let phi = [x * x / r2, 2.0 * x * y / r2, y * y / r2];
                let psi = [x * x, x * y, y * y];
                for r in 0..3 {
                    for (c, ph) in phi.iter().enumerate() {
                        pm[r][c] += w * ph * psi[r];
                    }
                    qv[r][0] += w * psi[r] * x;
                    qv[r][1] += w * psi[r] * y;
                    uv[r][0] += w * phi[r] * x;
                    uv[r][1] += w * phi[r] * y;
                }
            }
            let gi = &g[i];
            let gq = qv.map(|v| apply_sym(gi, v[0], v[1]));
            let c = nalgebra::Matrix3::from_fn(|r, k| {
                pm[r][k] - (gq[r].0 * uv[k][0] + gq[r].1 * uv[k][1])
            });
            let norms: f64 = (0..3).map(|k| c.column(k).norm()).product();
            let d = c.determinant();
            if d.is_nan() || d.abs() <= SINGULAR_LAPLACIAN * norms {
                return;
            }
            let Some(beta) = c.lu().solve(&nalgebra::Vector3::new(2.0, 0.0, 2.0)) else {
                return;
            };
            if !beta.iter().all(|v| v.is_finite()) {
                return;
            }
            let dx = beta[0] * uv[0][0] + beta[1] * uv[1][0] + beta[2] * uv[2][0];
            let dy = beta[0] * uv[0][1] + beta[1] * uv[1][1] + beta[2] * uv[2][1];
            let (ex, ey) = apply_sym(gi, dx, dy);
            *t = [beta[0], beta[1], beta[2]];
            *e = [ex, ey];
            *ok = true;
        });
    geo.lap_singular = (0..n)
        .filter(|&i| !geo.lap_consistent[i] && !lists.of(i).is_empty())
        .count();
}

/// Free-surface rows keep Schwaiger's Laplacian: their support is truncated, the
/// consistent row there is a one-sided stencil whose weights change sign and grow, and
/// the surface's own condition (no shear stress) is imposed by neither operator. The
/// pressure equation's surface rows are Dirichlet (dp = 0) anyway, so this touches the
/// viscous predictor only. Call after the free-surface detection.
pub fn laplacian_surface_fallback(geo: &mut Geometry, p: &Particles) {
    if geo.laplacian == Laplacian::Schwaiger {
        return;
    }
    let mut k = 0;
    for (i, c) in geo.lap_consistent.iter_mut().enumerate() {
        if *c && p.is_free_surface(i) {
            *c = false;
            k += 1;
        }
    }
    geo.lap_surface = k;
}

/// Row scale s_i of the Laplacian, lap f_i = s_i sum_j c_ij (f_j - f_i): 2 L_i for a
/// Schwaiger row, 1 for a consistent one (its weights carry the scale).
#[inline]
pub fn laplacian_scale(geo: &Geometry, i: usize) -> f64 {
    if geo.lap_consistent[i] {
        1.0
    } else {
        2.0 * geo.lap_l[i]
    }
}

/// Laplacian coefficient c_ij of pair q for particle i (without the row scale
/// `laplacian_scale`): Schwaiger's F V (1 - b_i . x_ij), or the consistent row's
/// F V (x^T B_i x / |x|^2 - e_i . x) (see `consistent_laplacian`).
#[inline]
pub fn laplacian_coeff(geo: &Geometry, i: usize, q: &Pair, vol: &[f64]) -> f64 {
    let w = q.f * vol[q.j as usize];
    if geo.lap_consistent[i] {
        let (t, e) = (geo.lap_t[i], geo.lap_e[i]);
        let (x, y) = (q.dx, q.dy);
        w * ((t[0] * x * x + 2.0 * t[1] * x * y + t[2] * y * y) / q.r2() - e[0] * x - e[1] * y)
    } else {
        let b = geo.b[i];
        w * (1.0 - b[0] * q.dx - b[1] * q.dy)
    }
}

/// Corrected gradient weight of pair q for particle i: G_i grad_i W_ij V_j.
#[inline]
pub fn gradient_weight(geo: &Geometry, i: usize, q: &Pair, vol: &[f64]) -> (f64, f64) {
    let w = q.f * vol[q.j as usize];
    apply_sym(&geo.g[i], w * q.dx, w * q.dy)
}

/// Corrected gradient (eq. 3): grad f_i = sum_j (f_j - f_i) G_i grad_i W_ij V_j.
/// Exact for linear f on any particle set with invertible M_i.
pub fn gradient(
    f: &[f64],
    vol: &[f64],
    lists: &NeighbourLists,
    geo: &Geometry,
    gx: &mut [f64],
    gy: &mut [f64],
) {
    gx.par_iter_mut()
        .zip(gy.par_iter_mut())
        .enumerate()
        .for_each(|(i, (ox, oy))| {
            let (mut sx, mut sy) = (0.0, 0.0);
            for q in lists.of(i) {
                let w = q.f * vol[q.j as usize] * (f[q.j as usize] - f[i]);
                sx += w * q.dx;
                sy += w * q.dy;
            }
            let (x, y) = apply_sym(&geo.g[i], sx, sy);
            *ox = x;
            *oy = y;
        });
}

/// Corrected divergence: div u_i = sum_j (u_j - u_i) . G_i grad_i W_ij V_j.
pub fn divergence(
    u: &[f64],
    v: &[f64],
    vol: &[f64],
    lists: &NeighbourLists,
    geo: &Geometry,
    out: &mut [f64],
) {
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        let mut d = 0.0;
        for q in lists.of(i) {
            let j = q.j as usize;
            let (wx, wy) = gradient_weight(geo, i, q, vol);
            d += (u[j] - u[i]) * wx + (v[j] - v[i]) * wy;
        }
        *o = d;
    });
}

/// The Laplacian of `geo.laplacian`: lap f_i = s_i sum_j c_ij (f_j - f_i) (Schwaiger's,
/// see `correction_matrices`, or the consistent one, see `consistent_laplacian`).
pub fn laplacian(f: &[f64], vol: &[f64], lists: &NeighbourLists, geo: &Geometry, out: &mut [f64]) {
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        let mut s = 0.0;
        for q in lists.of(i) {
            s += laplacian_coeff(geo, i, q, vol) * (f[q.j as usize] - f[i]);
        }
        *o = laplacian_scale(geo, i) * s;
    });
}

/// The fields of the Rhie-Chow divergence: velocity u, pressure p, its corrected
/// gradient (gpx, gpy), and the time step.
#[derive(Debug, Clone, Copy)]
pub struct RhieChow<'a> {
    pub u: &'a [f64],
    pub v: &'a [f64],
    pub p: &'a [f64],
    pub gpx: &'a [f64],
    pub gpy: &'a [f64],
    pub dt: f64,
}

/// Rhie-Chow divergence (eqs. 24-26): div u_i = sum_j (u~_j - u_i) . G_i grad_i W_ij V_j with
///   u~_j = u_j - dt [ 2 (p_j - p_i)/|x_ij| - (dp_i/dn_ij + dp_j/dn_ij) ] n_ij,
/// n_ij = x_ij/|x_ij|, dp/dn = grad p . n_ij from the corrected gradients (gpx, gpy).
/// The bracket vanishes for linear p, so the term only filters the checkerboard mode.
///
/// Written per pair, the filter is -dt sum_j w_ij B_ij with the pair residual
/// B_ij = (p_j - p_i) - (grad p_i + grad p_j) . x_ij / 2 (zero for quadratic p with exact
/// gradients) and, as printed, the weight w_ij = (2/|x_ij|) n_ij . G_i grad W V_j
/// = 2 V_j F_ij (n_ij . G_i n_ij): a Laplacian weight, set by G_i's Rayleigh quotient
/// along the pair. We use the pressure equation's own Laplacian weight instead,
/// w_ij = s_i c_ij (`laplacian_scale` x `laplacian_coeff`: Schwaiger's 2 L_i c_ij, or
/// the consistent row's where `[operators] laplacian` asks for it), which is the same on a full,
/// isotropic support (there G_i = I / (sum F V r^2 / 2) and L_i = 2 / sum F V r^2)
/// but not where the support is cut. There G_i = M_i^-1 has a large eigenvalue
/// (1 / lambda_min) across the cut, the printed weights outgrow the pressure matrix's
/// diagonal, and the filter of a pressure spike at i asks for an increment
/// kappa p_i with kappa up to 1.9 (rows with lambda_min 0.22 beside the dam-break toe;
/// `MU=1 TRACK=id cargo run --release --example dam_trace -- CKPT N`). The incremental
/// projection then maps p_i to about (1 - kappa) p_i each step: for kappa > 2 the
/// pressure flips sign and grows, by 2.5 per step in the dam break at dx = 0.02 near
/// t = 1.3 until the time step collapsed. With the matrix's weights kappa = 1 on every
/// row, as for an exact projection of the spike.
pub fn rhie_chow_divergence(
    rc: &RhieChow<'_>,
    vol: &[f64],
    lists: &NeighbourLists,
    geo: &Geometry,
    out: &mut [f64],
) {
    let RhieChow {
        u,
        v,
        p,
        gpx,
        gpy,
        dt,
    } = *rc;
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        let mut d = 0.0;
        let mut filter = 0.0;
        for q in lists.of(i) {
            let j = q.j as usize;
            let (wx, wy) = gradient_weight(geo, i, q, vol);
            d += (u[j] - u[i]) * wx + (v[j] - v[i]) * wy;
            let mean_grad = 0.5 * ((gpx[i] + gpx[j]) * q.dx + (gpy[i] + gpy[j]) * q.dy);
            filter += laplacian_coeff(geo, i, q, vol) * (p[j] - p[i] - mean_grad);
        }
        d -= dt * laplacian_scale(geo, i) * filter;
        *o = d;
    });
}
