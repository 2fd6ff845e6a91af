//! Free-surface particle tracking (paper section 2.4, eqs. 6-8): colour-function
//! screening plus the neighbour scan of Marrone et al. (2010).

use crate::kernel;
use crate::neighbours::{NeighbourLists, Pair};
use crate::operators::{apply_sym, inv_sym, min_eigenvalue, Geometry};
use crate::particles::{Kind, Particles};
use rayon::prelude::*;

/// Parameters of the detection (case file `[free_surface]`).
#[derive(Debug, Clone, Copy)]
pub struct Detection {
    /// Scan radius R (Marrone's h) in units of each particle's own smoothing length
    /// (`[free_surface] scan_radius`): with refinement zones every particle scans at
    /// its own size.
    pub scan_radius: f64,
    /// Candidate threshold on the smallest eigenvalue of M_i = G_i^{-1}.
    pub eigenvalue_threshold: f64,
    /// The far end x_e of the outlet buffer, if the case has an outlet: beyond it the
    /// flow goes on, and the support that the end cuts off is not air
    /// ([`continued_beyond`]).
    pub outlet_end: Option<f64>,
}

/// The neighbours of outlet particle i with the flow continued beyond the buffer's far
/// end x_e: its neighbour pairs and, for every fluid or outlet particle j among them
/// and i itself (all at x <= x_e), the mirror image of j about x_e, at (2 x_e - x_j,
/// y_j), where it lies in i's support. None where i's support does not reach x_e.
/// (A particle already past x_e, at the intermediate positions before the step's
/// recycling, takes the images too: without them one at the bed, at (2.52, 0.04) with
/// x_e = 2.52, was free surface, p = 0 under water 0.9 deep.)
///
/// Why: the buffer is a truncation of the flow (paper section 2.3: it is there so that
/// the fluid at the outlet line has a full support). Its outer end has no particles
/// beyond it, so Marrone's scan (Marrone et al. 2010, section 3) found the umbrella of
/// every particle of the last column empty and called it free surface at every depth:
/// p = 0 down to the bed there, and still water drained out of the channel near the bed
/// (issue 11: the fluid count fell 25% in 20 time units in a channel 2 long, probe
/// `cargo run --release --example channel_probe -- 2 20 0 0.5`). Only the top of the
/// buffer borders the air. The mirror is the continuation that the outlet itself
/// assumes: its particles take the velocity of the fluid at the outlet line
/// (`open_boundary::interpolate_outlet`), a zero gradient normal to it, and an even
/// reflection is the zero-gradient extension of the particle distribution and of the
/// surface elevation. A mirror image is never nearer i than the particle itself (both
/// are at x <= x_e), so i's neighbour list holds every particle whose image is in the
/// support. The images are for the detection only (colour gradient, M_i, normal and
/// scan); the operators of the step see the particles as they are.
pub fn continued_beyond(
    p: &Particles,
    lists: &NeighbourLists,
    i: usize,
    x_end: f64,
) -> Option<Vec<Pair>> {
    let reach = kernel::SUPPORT * p.h[i];
    let gap = x_end - p.x[i];
    // Past x_e (gap < 0: the detection runs at x*, before recycling) the images are
    // those of the particles before the end; its own is skipped below (x_i > x_e).
    if p.kind[i] != Kind::Outlet || gap >= reach {
        return None;
    }
    let mut pairs = lists.of(i).to_vec();
    let own = Pair {
        j: i as u32,
        dx: 0.0,
        dy: 0.0,
        f: 0.0,
    };
    for q in lists.of(i).iter().chain(std::iter::once(&own)) {
        let j = q.j as usize;
        if !matches!(p.kind[j], Kind::Fluid | Kind::Outlet) || p.x[j] > x_end {
            continue;
        }
        // x_j = x_i + q.dx, so its image is at 2 x_e - x_i - q.dx, x_i + (2 gap - q.dx).
        let dx = 2.0 * gap - q.dx;
        let hij = kernel::pair_h(p.h[i], p.h[j]);
        let r = dx.hypot(q.dy);
        if r < kernel::SUPPORT * hij && r > 0.0 {
            pairs.push(Pair {
                j: q.j,
                dx,
                dy: q.dy,
                f: kernel::f(r, hij),
            });
        }
    }
    Some(pairs)
}

/// Tolerance on |grad c| relative to 1/h below which the colour gradient counts as zero
/// (eq. 7 is a sum of exact zeros in the interior; round-off is ~1e-15/h).
const GRAD_ZERO: f64 = 1e-9;

/// |G sum grad W V| h below which the kernel-sum normal is noise: in the interior
/// that sum is zero up to lattice disorder; a free-surface particle has it of order 1.
const NORMAL_MIN: f64 = 0.05;

/// The smallest eigenvalue of M_i at or below which a particle is on the free surface
/// without a scan (Marrone et al. 2010, section 3: lambda <= 0.2 at the surface, the
/// scan decides for 0.2 < lambda <= 0.75). Such a support is cut across most of its
/// width; run as an interior row of the pressure equation, the projection amplified a
/// pressure there by 3 to 9 per step, with alternating sign (splash rows with 6 to 9
/// neighbours and lambda 0.09 to 0.16 that the scan had left interior, beside the bed
/// in the dam break at dx = 0.02, t = 1.75, until a particle was driven through the
/// bed at speed 50: `MU=1 TRACK=4408 cargo run --release --example dam_trace`).
pub const SURELY_SURFACE: f64 = 0.2;

/// Unit eigenvector of a symmetric 2x2 matrix [m11, m12, m22] for its smallest
/// eigenvalue.
fn min_eigenvector(m: &[f64; 3]) -> (f64, f64) {
    let lambda = min_eigenvalue(m);
    // Rows of (M - lambda I) are orthogonal to the eigenvector; use the larger one.
    let (r1, r2) = ((m[0] - lambda, m[1]), (m[1], m[2] - lambda));
    let (a, b) = if r1.0.hypot(r1.1) >= r2.0.hypot(r2.1) {
        r1
    } else {
        r2
    };
    let len = a.hypot(b);
    if len == 0.0 {
        return (1.0, 0.0);
    }
    (-b / len, a / len)
}

/// Update the colour of every fluid particle (eq. 6: 0 at the free surface, 1 inside)
/// and return the outward unit normal of each free-surface particle ((0,0) elsewhere).
///
/// Step 1 (eq. 7): grad c_i = sum_j (c_j - c_i) G_i grad_i W_ij V_j with the previous
/// colours. Candidates are particles with grad c != 0, and, to start the tracking and to
/// catch surfaces that open away from tracked ones, particles whose min eigenvalue of
/// M_i is below the threshold (Marrone et al. 2010, step 1).
/// Step 2: normal n = -G sum grad W V (Marrone et al. 2010) where that sum is clearly
/// non-zero, else n = -grad c/|grad c| (eq. 8), else (a sheet one particle thick) both
/// ways along the eigenvector of M_i's smallest eigenvalue; scan: i is at the surface unless a neighbour lies in the umbrella-shaped
/// region around the axis n: for |x_ij| >= sqrt(2) R, inside the circle of radius R about
/// T = x_i + R n; for |x_ij| < sqrt(2) R, inside the square |n_perp . x_jT| + |n . x_jT| < R.
/// Non-candidates keep their colour (step 2 of section 2.4).
/// `scratch` holds the new colours and normals until all are computed (its storage is
/// reused from call to call).
pub fn detect(
    p: &mut Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    det: &Detection,
    normal: &mut Vec<[f64; 2]>,
    scratch: &mut Vec<(f64, [f64; 2])>,
) {
    let n = p.len();
    normal.resize(n, [0.0; 2]);
    let pp = &*p;
    let colour = &p.colour;
    let kind = &p.kind;
    let vol = &p.vol;
    let hs = &p.h;
    (0..n)
        .into_par_iter()
        .map(|i| {
            // Outlet and inlet boundary particles too: the paper sets p = 0 at inlet and
            // outlet particles on the surface (section 2.3). An inlet boundary particle's
            // support is full but for the air: its lane's dummies lie behind it
            // (`setup::add_open_boundaries`). Inlet dummies copy its pressure.
            if !matches!(kind[i], Kind::Fluid | Kind::Outlet | Kind::InletBoundary) {
                return (1.0, [0.0, 0.0]);
            }
            let h = hs[i];
            let r = det.scan_radius * h;
            let continued = det
                .outlet_end
                .and_then(|x_end| continued_beyond(pp, lists, i, x_end));
            let (pairs, m, g) = match &continued {
                Some(pairs) => {
                    let mut m = [0.0; 3];
                    for q in pairs {
                        let w = q.f * vol[q.j as usize];
                        m[0] += w * q.dx * q.dx;
                        m[1] += w * q.dx * q.dy;
                        m[2] += w * q.dy * q.dy;
                    }
                    (pairs.as_slice(), m, inv_sym(m))
                }
                None => (lists.of(i), geo.m[i], geo.g[i]),
            };
            let (mut cx, mut cy, mut ax, mut ay) = (0.0, 0.0, 0.0, 0.0);
            for q in pairs {
                let w = q.f * vol[q.j as usize];
                let dc = colour[q.j as usize] - colour[i];
                cx += w * dc * q.dx;
                cy += w * dc * q.dy;
                ax += w * q.dx;
                ay += w * q.dy;
            }
            let (gcx, gcy) = apply_sym(&g, cx, cy);
            let gmag = (gcx * gcx + gcy * gcy).sqrt();
            let by_colour = gmag > GRAD_ZERO / h;
            let lambda = min_eigenvalue(&m);
            let by_eigen = lambda < det.eigenvalue_threshold;
            if !by_colour && !by_eigen {
                return (colour[i], [0.0, 0.0]);
            }
            // Normal: Marrone's -G sum grad W V where the support is visibly truncated,
            // else eq. (8). At a contact line eq. (8) tilts towards the wall, whose
            // particles carry c = 1, and the ghosts of section 2.9 would follow it.
            let (bx, by) = apply_sym(&g, ax, ay);
            let bm = (bx * bx + by * by).sqrt();
            // Where neither gives a direction (the middle of a sheet one particle thick:
            // its neighbours sit symmetrically along it and both sums vanish), the
            // support is truncated across the axis of M's smallest eigenvalue: scan
            // both ways along it. Keeping the old colour there left sheets interior.
            let axis = if bm * h > NORMAL_MIN {
                [(-bx / bm, -by / bm), (0.0, 0.0)]
            } else if by_colour {
                [(-gcx / gmag, -gcy / gmag), (0.0, 0.0)]
            } else {
                let (ex, ey) = min_eigenvector(&m);
                [(ex, ey), (-ex, -ey)]
            };
            if lambda <= SURELY_SURFACE {
                return (0.0, [axis[0].0, axis[0].1]);
            }
            // Points exactly on the edge of the scan region (a lattice neighbour at 45
            // degrees to n) count as inside: the 1e-9 margin makes that decision stable.
            let edge = r * (1.0 + 1e-9);
            for (nx, ny) in axis {
                if nx == 0.0 && ny == 0.0 {
                    continue;
                }
                let (tx, ty) = (r * nx, r * ny);
                let occupied = pairs.iter().any(|q| {
                    let (jx, jy) = (q.dx - tx, q.dy - ty);
                    if q.r2() >= 2.0 * r * r {
                        jx * jx + jy * jy < edge * edge
                    } else {
                        (jx * ny - jy * nx).abs() + (jx * nx + jy * ny).abs() < edge
                    }
                });
                if !occupied {
                    return (0.0, [nx, ny]);
                }
            }
            (1.0, [0.0, 0.0])
        })
        .collect_into_vec(scratch);
    surface_without_interior_neighbour(p, lists, geo, scratch);
    for (i, &(c, nn)) in scratch.iter().enumerate() {
        p.colour[i] = c;
        normal[i] = nn;
    }
}

/// A fluid particle that the scan leaves interior but whose fluid neighbours are all on
/// the free surface is on the free surface too (a droplet or the tip of a splash held
/// against a wall, whose support the wall's particles and dummies fill).
///
/// Such a particle has no interior fluid that its pressure could act on: with the air
/// term (`add_air_pressure`) its own pressure does not move it, and its neighbours are
/// p = 0 particles or walls at rest, so its row of the pressure equation cannot be met
/// by its own unknown (mu_ii = -(D G)_ii / A_ii = 0.00 measured). Its row then asks the
/// same thing as the rows of the walls beside it: both measure the droplet's approach
/// to the wall, and both ask to be the local maximum of dp (lap dp = div u*/dt < 0),
/// which for two unknowns coupled only to each other is singular and inconsistent.
/// Only the walls' pressure acts on the droplet, and the weak coupling to the rest of
/// the fluid sets the pair's level: the wall column answered with a pressure several
/// times what stops the droplet, reversed its velocity, and the next step answered
/// the reversed velocity the same way (issue 8: dam break at dx = 0.04, t = 2.36, the
/// right wall's rows beside the particle at +-20 to +-230 flipping sign every step while
/// it went through the wall: `SCAN=1 TRACK=1208 cargo run --release --example
/// dam_trace`). Marrone's scan left it interior because a surface particle 1.9 h away
/// sat in the umbrella. As a free-surface particle it is p = 0 and the walls that see it
/// are contact walls (`contact`), the one unknown between the droplet and the wall.
/// One pass, with the colours of this detection; the normal is the kernel-sum one, or
/// along M_i's smallest eigenvector where that sum vanishes.
fn surface_without_interior_neighbour(
    p: &Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    scratch: &mut [(f64, [f64; 2])],
) {
    let interior = |j: usize| {
        matches!(p.kind[j], Kind::Fluid | Kind::Outlet | Kind::InletBoundary) && scratch[j].0 > 0.5
    };
    let lonely: Vec<usize> = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid && interior(i))
        .filter(|&i| !lists.of(i).iter().any(|q| interior(q.j as usize)))
        .collect();
    for i in lonely {
        let (mut ax, mut ay) = (0.0, 0.0);
        for q in lists.of(i) {
            let w = q.f * p.vol[q.j as usize];
            ax += w * q.dx;
            ay += w * q.dy;
        }
        let (bx, by) = apply_sym(&geo.g[i], ax, ay);
        let bm = bx.hypot(by);
        let n = if bm * p.h[i] > NORMAL_MIN {
            [-bx / bm, -by / bm]
        } else {
            let (ex, ey) = min_eigenvector(&geo.m[i]);
            [ex, ey]
        };
        scratch[i] = (0.0, n);
    }
}

/// The smallest eigenvalue of M_i below which an interior support counts as cut
/// (Marrone et al. 2010: particles with lambda > 0.75 have a full support).
pub const CUT_SUPPORT: f64 = 0.75;

/// The value at x_i of the weighted linear least-squares fit of f over the neighbours of
/// i, i itself left out (weights |grad W| V, which decrease with distance): exact for
/// linear f, and independent of f_i. None where the neighbours do not fix a plane.
fn linear_estimate(p: &Particles, lists: &NeighbourLists, f: &[f64], i: usize) -> Option<f64> {
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut r = nalgebra::Vector3::<f64>::zeros();
    for q in lists.of(i) {
        let j = q.j as usize;
        if j == i {
            continue;
        }
        let w = q.f.abs() * p.vol[j];
        let e = nalgebra::Vector3::new(1.0, q.dx, q.dy);
        a += w * e * e.transpose();
        r += w * f[j] * e;
    }
    // The determinant over the product of the diagonal (at most 1, Hadamard): below
    // 1e-10 the neighbours lie on a line to round-off and fix no plane.
    let lu = a.lu();
    let det = lu.determinant();
    if det.is_nan() || det.abs() <= 1e-10 * a[(0, 0)] * a[(1, 1)] * a[(2, 2)] {
        return None;
    }
    lu.solve(&r).map(|c| c[0])
}

/// The air in the pressure equation's row of particle i: kappa_i = a_i . b_i, with
/// a_i = sum_j F_ij V_j x_ij (the raw kernel-gradient sum, F_ij > 0) and b_i = G_i a_i
/// the Laplacian's own first-order vector (`Geometry::b`), where [`add_air_pressure`]
/// counts the air in the gradient of row i (fluid off the surface beside a surface
/// particle; 0 elsewhere).
///
/// Schwaiger's Laplacian (eq. 5, see `operators::laplacian_coeff`) is
/// lap f_i = 2 L_i sum_j F_ij V_j [f_j - f_i - x_ij . grad f_i] with the corrected
/// gradient in its first-order term. With the gradient that counts the air,
/// grad f_i + (f_i - f_a) b_i, the row gains -2 L_i kappa_i (f_i - f_a): the air at f_a
/// enters the Laplacian as it enters the gradient. For the increment dp the air's value
/// is 0 (as in the correction, `add_air_pressure` with no ambient), so the row of
/// -lap dp gains 2 L_i kappa_i on its diagonal only; a hydrostatic p, equal to its air
/// value f_a there, is unchanged.
///
/// Why (issue 8): without it the gradient of the correction (eq. 12) sees the air as a
/// Dirichlet value p_a, the pressure equation (eq. 11) sees the cut support as a
/// Neumann boundary, and the projection's response D G to a pressure mode on the rows
/// beside the surface is stronger than the Laplacian that solves for it. In the
/// validation dam break (dx = 0.02, t = 1.66) a pocket of air under the front's toe,
/// its lower rim interior rows beside one or two surface particles, carried such a mode:
/// the one-step map p^n -> p^{n+1} (positions, flags and u^n held) had the dominant
/// eigenvalue z = -1.39 to -1.61 on the rim rows and the walls under them
/// (`examples/dam_mode.rs`; p 1.3, -4.9, 17, -43, 89 on consecutive steps in the run,
/// which stopped at t = 1.73). With this term the same states give z = 0.67 to 0.77.
/// Interior rows with a cut support and no surface neighbour, whose gradient takes the
/// neighbours' linear estimate as the air, are not given the matching term (not
/// measured; it would couple the row to its neighbours through the fit's weights).
pub fn air_in_laplacian(p: &Particles, lists: &NeighbourLists, geo: &Geometry, i: usize) -> f64 {
    if p.kind[i] != Kind::Fluid || p.is_free_surface(i) {
        return 0.0;
    }
    let (mut ax, mut ay) = (0.0, 0.0);
    let mut sees = false;
    for q in lists.of(i) {
        let j = q.j as usize;
        let w = q.f * p.vol[j];
        ax += w * q.dx;
        ay += w * q.dy;
        sees |= matches!(p.kind[j], Kind::Fluid | Kind::Outlet) && p.is_free_surface(j);
    }
    if !sees {
        return 0.0;
    }
    let [bx, by] = geo.b[i];
    ax * bx + ay * by
}

/// The pressure gradient beside a free surface: the part of the support cut off by the
/// surface is air, at the ambient pressure plus the static head (section 2.4's p = 0).
///
/// The corrected gradient (eq. 3) sums differences p_j - p_i over the neighbours present,
/// so the cut-off part counts as if it held p_i: it extrapolates particle i's own value
/// into the air. For a pressure spike at i alone, grad p_i = -b_i (b_i = G_i sum_j grad W
/// V_j, pointing into the fluid), so the spike pushes particle i into its neighbours, and
/// the divergence of the corrected gradient has the self term +|b_i|^2 on its diagonal:
/// where b_i is large (the dam-break toe) (D G)_ii turns positive. The incremental
/// projection feeds a mode with mu = -(D G)/(-lap) back per step as
/// z^2 - 2(1 - mu) z + (1 - mu) (mu = 1 with an exact projection), unstable for mu < 0,
/// whatever dt (issue 8: rows with mu_ii < 0 grew from 0 to 7 at the toe before the run
/// stopped at t = 1.15 with |p| ~ 10^3 there; `examples/dam_probe` with MU=1).
///
/// With the air at its ambient value p_a the gradient is
///   grad p_i = G_i sum_j (p_j - p_i) grad_i W_ij V_j + (p_i - p_a,i) b_i,
/// which is G_i [sum_j (p_j - p_a) grad W V] (the air contributes nothing): the self term
/// cancels. p_a,i = rho g . (x_i - x_s), x_s the nearest free-surface neighbour (p = 0):
/// the static extension of the surface's pressure, so a fluid at rest is still exact
/// (a hydrostatic p has p_i = p_a,i here). For the increment dp (`ambient = None`) the
/// air's static value does not change within the step: p_a = 0. Applied to fluid
/// particles off the surface that see a free-surface particle.
///
/// Interior rows whose support is cut without a surface particle in it (lambda_min <
/// [`CUT_SUPPORT`]: a rarefied patch of fluid, with holes no scan calls air) have the
/// same self term: the missing part of the support is counted at p_i. There the missing
/// part is fluid we do not resolve, and its best estimate is the linear continuation of
/// the neighbours: p_a,i = the linear least-squares value at x_i of the neighbours'
/// values, i left out (`linear_estimate`). It is exact for linear fields, so the
/// gradient stays exact on them, and it does not depend on f_i, so the self term
/// cancels. Without it (issue 8: the dam break at dx = 0.02 after the impact on the far
/// wall, t = 2.265, interior rows at x 3.88 to 4.0, y < 0.16 with 7 to 12 neighbours,
/// lambda 0.22 to 0.45 and no surface particle among them) a row with mu_ii from -0.03
/// to -0.16 grew its pressure 1.5 times per step, with the same sign, for five steps
/// until the flow around it blew up (`MU=1 TRACK=4820 cargo run --release --example
/// dam_trace`). Elsewhere the support is full (or cut by walls, whose dummies fill it)
/// and b_i = 0 up to lattice disorder.
pub fn add_air_pressure(
    p: &Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    f: &[f64],
    ambient: Option<(f64, f64)>,
    gx: &mut [f64],
    gy: &mut [f64],
) {
    gx.par_iter_mut()
        .zip(gy.par_iter_mut())
        .enumerate()
        .for_each(|(i, (ox, oy))| {
            if p.kind[i] != Kind::Fluid || p.is_free_surface(i) {
                return;
            }
            let mut nearest: Option<&Pair> = None;
            let (mut ax, mut ay) = (0.0, 0.0);
            for q in lists.of(i) {
                let j = q.j as usize;
                let w = q.f * p.vol[j];
                ax += w * q.dx;
                ay += w * q.dy;
                if matches!(p.kind[j], Kind::Fluid | Kind::Outlet | Kind::InletBoundary)
                    && p.is_free_surface(j)
                    && nearest.is_none_or(|n| q.r2() < n.r2())
                {
                    nearest = Some(q);
                }
            }
            let pa = match nearest {
                // q.dx = x_s - x_i, so rho g . (x_i - x_s) = -(g . x_is).
                Some(q) => ambient.map_or(0.0, |(gx, gy)| -(gx * q.dx + gy * q.dy)),
                None if min_eigenvalue(&geo.m[i]) < CUT_SUPPORT => {
                    match linear_estimate(p, lists, f, i) {
                        Some(v) => v,
                        None => return,
                    }
                }
                None => return,
            };
            let (bx, by) = apply_sym(&geo.g[i], ax, ay);
            *ox += (f[i] - pa) * bx;
            *oy += (f[i] - pa) * by;
        });
}
