//! Modified particle shifting (paper section 2.9, eqs. 32-36) with free-surface ghosts.

use crate::neighbours::{CellGrid, NeighbourLists};
use crate::operators::{self, Geometry};
use crate::particles::{Kind, Particles, Periodicity};
use rayon::prelude::*;

#[derive(Debug, Clone, Copy)]
pub struct ShiftParams {
    /// C of eq. (34).
    pub c: f64,
    /// C_fs of eq. (34) (absolute, = factor * C).
    pub c_fs: f64,
    /// U_inf of eq. (34).
    pub u_ref: f64,
    pub dt: f64,
    /// Ghost spacing of level 0 (the initial particle spacing) with its smoothing length,
    /// and the number of ghost layers (= number of wall dummy layers, section 2.9). A
    /// surface particle's ghosts are laid at its own initial spacing,
    /// ghost_dx h_i / ghost_h (refinement zones, `setup::Params::spacing`).
    pub ghost_dx: f64,
    pub ghost_h: f64,
    pub ghost_layers: usize,
}

/// Ghost particles along the outward normal of each free-surface particle: positions
/// and volumes (section 2.9). They are neighbours during shifting only. A fresh cell
/// search over `p` finds the real particles that block a ghost ([`ghosts_into`]).
pub fn ghosts(
    p: &Particles,
    normal: &[[f64; 2]],
    sp: &ShiftParams,
    period: &Periodicity,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let grid = CellGrid::build(&p.x, &p.y, crate::neighbours::max_support(&p.h), period);
    let mut g = GhostSet::default();
    let real = RealParticles {
        grid: &grid,
        period,
    };
    ghosts_into(p, normal, sp, real, &mut g);
    (g.x, g.y, g.vol)
}

/// Ghost positions and volumes, kept between steps so that their storage is reused.
#[derive(Debug, Clone, Default)]
pub struct GhostSet {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub vol: Vec<f64>,
}

/// The real particles a ghost may land on: a cell grid over them (cells at least the
/// support wide; built at this step's x*, the particles have since moved a fraction of
/// h, far less than a cell) and the periodicity of separations.
#[derive(Clone, Copy)]
pub struct RealParticles<'a> {
    pub grid: &'a CellGrid,
    pub period: &'a Periodicity,
}

impl RealParticles<'_> {
    /// Whether a real particle other than `owner` lies within `radius` of (x, y).
    fn occupied(&self, p: &Particles, owner: usize, x: f64, y: f64, radius: f64) -> bool {
        let mut hit = false;
        let r2 = radius * radius;
        self.grid.for_each_near(x, y, |j| {
            let j = j as usize;
            if !hit && j != owner {
                let (dx, dy) = self.period.min_image(p.x[j] - x, p.y[j] - y);
                hit = dx * dx + dy * dy < r2;
            }
        });
        hit
    }
}

/// As [`ghosts`], into reused storage.
///
/// A ghost stands for the air beyond the surface, so it is only placed where there is
/// air: the column of ghosts of a free-surface particle stops at the first one whose
/// place is taken by a real particle (fluid, wall or dummy), one whose centre lies
/// inside the ghost's own volume (the disc of area V, radius sqrt(V / pi) = 0.56 dx);
/// the layers beyond it lie behind that matter. Without this, where a thin gap of air
/// separates two parts of the fluid (under the overturning toe of a dam break), the
/// ghosts of the surface particles on one side were laid across the gap into the fluid
/// on the other, one of them 0.09 dx from a fluid particle, whose shift (eq. 33 weighs
/// a neighbour by r_avg^2 / r^2) was then 2 dx, through the bed (cases/dam-break.toml,
/// dx = 0.02, t = 1.65; `TRACK=4811 cargo run --release --example dam_trace`).
///
/// The air over the open boundaries has its ghosts too: over the outlet buffer's
/// surface particles and over the top inlet lane (its boundary particle, detected, and
/// its dummies, with that particle's normal). With ghosts over the fluid only, the
/// surface fluid beside the inlet saw air on its downstream side and none over the
/// inlet, and its shift pushed it toward the inlet: in still water the surface row
/// crept upstream (its first particle 0.05 -> 0.02 by t = 3) until it opened a gap at
/// x = 0.9, t = 14.5, with a surface particle 5% of the depth low (`cargo run
/// --release --example channel_probe -- 2 40 0 0.5`).
pub fn ghosts_into(
    p: &Particles,
    normal: &[[f64; 2]],
    sp: &ShiftParams,
    real: RealParticles<'_>,
    g: &mut GhostSet,
) {
    let GhostSet {
        x: gx,
        y: gy,
        vol: gv,
    } = g;
    gx.clear();
    gy.clear();
    gv.clear();
    for i in 0..p.len() {
        // The surface particle whose air this is: i itself, or for an inlet dummy its
        // lane's boundary particle.
        let s = match p.kind[i] {
            Kind::Fluid | Kind::Outlet | Kind::InletBoundary => i,
            Kind::InletDummy => p.link[i] as usize,
            Kind::Wall | Kind::WallDummy => continue,
        };
        if p.is_free_surface(s) {
            let [nx, ny] = normal[s];
            if nx == 0.0 && ny == 0.0 {
                continue;
            }
            let radius = (p.vol[i] / std::f64::consts::PI).sqrt();
            let spacing = sp.ghost_dx * (p.h[i] / sp.ghost_h);
            for k in 1..=sp.ghost_layers {
                let d = k as f64 * spacing;
                let (x, y) = (p.x[i] + d * nx, p.y[i] + d * ny);
                if real.occupied(p, i, x, y, radius) {
                    break;
                }
                gx.push(x);
                gy.push(y);
                gv.push(p.vol[i]);
            }
        }
    }
}

/// The ghosts of a shift: positions, volumes, their cell grid and the pair support.
#[derive(Clone, Copy)]
pub struct Ghosts<'a> {
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub vol: &'a [f64],
    pub grid: &'a CellGrid,
    pub support: f64,
}

/// Shift vectors delta r_i of every fluid particle (eqs. 32-34). Pair separations are
/// taken from the current positions (minimum image), over the neighbour lists (built
/// at the intermediate positions of this step; pairs beyond the support are skipped)
/// plus the ghosts. With x_ij = x_j - x_i, R_i of eq. (33) points towards the crowded
/// side, so the shift that pushes a particle away from crowded neighbours is -R_i
/// (Xu et al. 2009 write the same sum with x_i - x_j).
/// Free-surface particles: only the component tangential to the surface, with C_fs.
/// The paper (section 2.9) drops the normal component only where the shift points out
/// of the fluid and keeps an inward one; measured with that rule, the hydrostatic tank's
/// pressure error grows from 1e-4 to 1.5e-2 and the standing wave loses a particle
/// through its left wall (README, "Free-surface shifting is tangential").
pub fn shift_vectors(
    p: &Particles,
    lists: &NeighbourLists,
    period: &Periodicity,
    normal: &[[f64; 2]],
    ghost: &Ghosts<'_>,
    sp: &ShiftParams,
    out: &mut [[f64; 2]],
) {
    let (gxs, gys, gvs) = (ghost.x, ghost.y, ghost.vol);
    let (ghost_grid, support) = (ghost.grid, ghost.support);
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        *o = [0.0, 0.0];
        if p.kind[i] != Kind::Fluid {
            return;
        }
        let s2 = support * support;
        // One pass over the real and ghost neighbours. Eq. (33) is
        // R_i = (r_avg^2 / V_i) sum_j V_j x_ij / r_ij^3, with r_avg of eq. (32) the same
        // for every j, so its sum and eq. (32)'s are taken together. r_avg is over the
        // real neighbours only: ghosts stand for air, which does not crowd a particle;
        // they give R_i its direction at a surface, and the scale r_avg is the fluid's
        // own, the one the time step's shifting limit (`time_step::shifting_limit`) is
        // derived with. With the ghosts in r_avg, a free-surface particle whose only real
        // neighbour came within 0.001 dx got (dx / r)^2 times the shift the limit allows:
        // two drops passing each other in the dam break at dx = 0.02 shifted one by 4.7
        // column widths, through the bed (`two_drops_passing_each_other_are_not_thrown_apart`,
        // README "Two drops that meet"). The paper counts ghosts as neighbours during
        // shifting without saying whether in eq. (32) too.
        let (mut sum_rv, mut sum_v, mut sx, mut sy) = (0.0, 0.0, 0.0, 0.0);
        let mut add = |dx: f64, dy: f64, v: f64, real: bool| {
            let r2 = dx * dx + dy * dy;
            if r2 < s2 && r2 > 0.0 {
                let r = r2.sqrt();
                if real {
                    sum_rv += r * v;
                    sum_v += v;
                }
                let w = v / (r2 * r);
                sx += w * dx;
                sy += w * dy;
            }
        };
        for q in lists.of(i) {
            let j = q.j as usize;
            let (dx, dy) = period.min_image(p.x[j] - p.x[i], p.y[j] - p.y[i]);
            add(dx, dy, p.vol[j], true);
        }
        if !gxs.is_empty() {
            ghost_grid.for_each_near(p.x[i], p.y[i], |k| {
                let k = k as usize;
                let (dx, dy) = period.min_image(gxs[k] - p.x[i], gys[k] - p.y[i]);
                add(dx, dy, gvs[k], false);
            });
        }
        if sum_v == 0.0 {
            return;
        }
        let r_avg = sum_rv / sum_v; // eq. (32)
        let k = r_avg * r_avg / p.vol[i];
        let (rx, ry) = (k * sx, k * sy);
        // Eq. (34) with the sign that moves away from crowding.
        let a = sp.u_ref * sp.dt;
        if p.is_free_surface(i) {
            let [nx, ny] = normal[i];
            let rn = rx * nx + ry * ny;
            let (tx, ty) = (rx - rn * nx, ry - rn * ny);
            *o = [-sp.c_fs * a * tx, -sp.c_fs * a * ty];
        } else {
            *o = [-sp.c * a * rx, -sp.c * a * ry];
        }
    });
}

/// Eq. (36): the first-order Taylor corrections (grad u . dr, grad v . dr, grad p . dr)
/// of each fluid particle shifted by dr, with the corrected gradient (eq. 3) of each
/// field at its value before the shift. One pass over the neighbours gives all three
/// (the same sums in the same order as three `operators::gradient` calls); other kinds
/// get zeros.
pub fn taylor_corrections(
    p: &Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    shift: &[[f64; 2]],
    out: &mut Vec<[f64; 3]>,
) {
    out.resize(p.len(), [0.0; 3]);
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        if p.kind[i] != Kind::Fluid {
            *o = [0.0; 3];
            return;
        }
        let mut s = [[0.0; 2]; 3];
        for q in lists.of(i) {
            let j = q.j as usize;
            let w = q.f * p.vol[j];
            for (sk, f) in s.iter_mut().zip([&p.u, &p.v, &p.p]) {
                let wf = w * (f[j] - f[i]);
                sk[0] += wf * q.dx;
                sk[1] += wf * q.dy;
            }
        }
        let [sx, sy] = shift[i];
        *o = s.map(|[gx, gy]| {
            let (gx, gy) = operators::apply_sym(&geo.g[i], gx, gy);
            gx * sx + gy * sy
        });
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours;

    /// Eqs. (32)-(34) for a bulk particle as printed: two sums, r_avg first.
    fn literal(p: &Particles, i: usize, support: f64, sp: &ShiftParams) -> [f64; 2] {
        let near: Vec<(f64, f64, f64)> = (0..p.len())
            .filter(|&j| j != i)
            .map(|j| (p.x[j] - p.x[i], p.y[j] - p.y[i], p.vol[j]))
            .filter(|&(dx, dy, _)| dx.hypot(dy) < support)
            .collect();
        let r_avg = near
            .iter()
            .map(|&(dx, dy, v)| dx.hypot(dy) * v)
            .sum::<f64>()
            / near.iter().map(|&(_, _, v)| v).sum::<f64>();
        let (mut rx, mut ry) = (0.0, 0.0);
        for &(dx, dy, v) in &near {
            let r = dx.hypot(dy);
            let w = r_avg * r_avg / (r * r) * v / p.vol[i];
            rx += w * dx / r;
            ry += w * dy / r;
        }
        let a = sp.c * sp.u_ref * sp.dt;
        [-a * rx, -a * ry]
    }

    /// Checks: the one-pass shift vectors equal eqs. (32)-(34) as printed (two sums)
    /// to round-off on a perturbed patch, for every bulk particle (no ghosts: no free
    /// surface), and a particle moved towards a neighbour is shifted away from it.
    #[test]
    fn shift_vectors_follow_eqs_32_to_34() {
        let (n, dx) = (12, 0.1);
        let mut p = Particles::default();
        for a in 0..n {
            for b in 0..n {
                let k = (a * n + b) as f64;
                let (jx, jy) = (0.15 * (k * 1.3).sin(), 0.15 * (k * 0.7).cos());
                p.push(
                    Kind::Fluid,
                    (a as f64 + jx) * dx,
                    (b as f64 + jy) * dx,
                    dx * dx,
                    1.3 * dx,
                );
            }
        }
        let period = Periodicity::none();
        let lists = neighbours::sorted_lists(&mut p, &period);
        let support = neighbours::max_support(&p.h);
        let sp = ShiftParams {
            c: 0.1,
            c_fs: 0.02,
            u_ref: 1.0,
            dt: 0.01,
            ghost_dx: dx,
            ghost_h: 1.3 * dx,
            ghost_layers: 0,
        };
        let empty = CellGrid::default();
        let ghosts = Ghosts {
            x: &[],
            y: &[],
            vol: &[],
            grid: &empty,
            support,
        };
        let normal = vec![[0.0; 2]; p.len()];
        let mut out = vec![[0.0; 2]; p.len()];
        shift_vectors(&p, &lists, &period, &normal, &ghosts, &sp, &mut out);
        for i in 0..p.len() {
            let want = literal(&p, i, support, &sp);
            let scale = want[0].hypot(want[1]).max(1e-12);
            // Round-off of ~20-term sums in another order.
            assert!(
                (out[i][0] - want[0]).abs() < 1e-10 * scale,
                "{i}: {:?} {want:?}",
                out[i]
            );
            assert!(
                (out[i][1] - want[1]).abs() < 1e-10 * scale,
                "{i}: {:?} {want:?}",
                out[i]
            );
        }
        // Two particles alone: each is pushed away from the other (-R_i points away).
        let mut two = Particles::default();
        two.push(Kind::Fluid, 0.0, 0.0, dx * dx, 1.3 * dx);
        two.push(Kind::Fluid, 0.05, 0.0, dx * dx, 1.3 * dx);
        let lists = neighbours::sorted_lists(&mut two, &period);
        let mut o2 = vec![[0.0; 2]; 2];
        shift_vectors(&two, &lists, &period, &normal[..2], &ghosts, &sp, &mut o2);
        let left = if two.x[0] < two.x[1] { 0 } else { 1 };
        assert!(o2[left][0] < 0.0 && o2[1 - left][0] > 0.0, "{o2:?}");
    }

    /// Checks: on a perturbed patch (the corrected gradient is exact for linear fields
    /// wherever M_i is invertible), the corrections of u = 1 + 2x - y, v = -3 + 0.5y and
    /// p = 4x + 5y are grad f . dr to round-off for every fluid particle, and zero for
    /// the wall particle; they equal three `operators::gradient` calls bit for bit.
    #[test]
    fn taylor_corrections_are_exact_for_linear_fields() {
        let (n, dx) = (14, 0.1);
        let mut p = Particles::default();
        let mut k = 0.0f64;
        for a in 0..n {
            for b in 0..n {
                k += 1.0;
                let (jx, jy) = (0.2 * (k * 1.7).sin(), 0.2 * (k * 2.3).cos());
                let (x, y) = ((a as f64 + jx) * dx, (b as f64 + jy) * dx);
                p.push(Kind::Fluid, x, y, dx * dx, 1.3 * dx);
            }
        }
        p.kind[0] = Kind::Wall;
        for i in 0..p.len() {
            p.u[i] = 1.0 + 2.0 * p.x[i] - p.y[i];
            p.v[i] = -3.0 + 0.5 * p.y[i];
            p.p[i] = 4.0 * p.x[i] + 5.0 * p.y[i];
        }
        let period = Periodicity::none();
        let lists = neighbours::sorted_lists(&mut p, &period);
        let mut geo = Geometry::default();
        operators::correction_matrices(&p.vol, &lists, &mut geo);
        let shift: Vec<[f64; 2]> = (0..p.len())
            .map(|i| [0.01 * (i as f64).sin(), -0.02 * (i as f64).cos()])
            .collect();
        let mut out = Vec::new();
        taylor_corrections(&p, &lists, &geo, &shift, &mut out);
        let (mut gx, mut gy) = (vec![0.0; p.len()], vec![0.0; p.len()]);
        let exact = [[2.0, -1.0], [0.0, 0.5], [4.0, 5.0]];
        for (c, f) in [&p.u, &p.v, &p.p].into_iter().enumerate() {
            operators::gradient(f, &p.vol, &lists, &geo, &mut gx, &mut gy);
            for i in 0..p.len() {
                let [sx, sy] = shift[i];
                if p.kind[i] != Kind::Fluid {
                    assert_eq!(out[i], [0.0; 3]);
                    continue;
                }
                assert_eq!(out[i][c].to_bits(), (gx[i] * sx + gy[i] * sy).to_bits());
                let want = exact[c][0] * sx + exact[c][1] * sy;
                // Round-off: sums of ~20 terms of size |grad f| |dr| ~ 0.1.
                assert!((out[i][c] - want).abs() < 1e-12, "i {i} field {c}");
            }
        }
    }
}
