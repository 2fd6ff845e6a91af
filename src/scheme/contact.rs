//! Wall rows at a contact line (section 2.3 with the free-surface condition of 2.4):
//! the wall stops the fluid that arrives, lets go of the fluid that leaves, and never
//! pulls.
//!
//! A wall boundary particle solves the pressure equation (section 2.3). Where all the
//! fluid it sees is free-surface fluid (p = 0: the toe of a front sliding along the bed,
//! a film or a stranded particle on a wall, a splash droplet thrown at a wall), its
//! pressure is the only force that keeps that fluid out of the wall. In the continuum
//! such a wall point is on the free surface itself: there is no fluid interior that
//! could carry a tension to it, and the fluid there obeys the unilateral (Signorini)
//! contact condition: where it separates the wall is at the static pressure
//!   p_s = rho g . (x_b - x_j),  x_j the nearest free-surface neighbour (p_j = 0),
//! the value the Neumann condition dp/dn = rho g . n of section 2.3 gives a fluid at
//! rest (above the surface level p_s < 0: a tank at rest keeps its hydrostatic wall
//! values); where it is pressed, the wall pressure is whatever stops its motion into
//! the wall. The pressed part is the Neumann condition of the projection at a wall,
//! u^{n+1} . n = 0 (or, before contact, no closer than contact within the step).
//!
//! Issue 8 (README, "a droplet thrown at a wall"): these rows were the Laplacian row of
//! eq. (11) with the source of eq. (24), bounded below by p_s. That row is the wrong
//! equation here twice over. (1) Its divergence lumps every fluid neighbour into one
//! number, so a droplet leaving the wall cancels one arriving at it: two splash
//! droplets one spacing apart at 2.5 reached the right wall, the walls threw the first
//! back, and with the second still arriving at 0.82 the rows fell to their bound and it
//! coasted through. (2) Its coupling to the neighbouring walls, dry walls at p = 0
//! included, is many times its coupling to the one droplet (a single pair), so the
//! walls answered with a fraction of the pressure that stops it (mu_ww small; in
//! `a_droplet_arriving_at_contact_is_stopped_in_one_step` a sixth of U came off in the
//! step): in the dam break a lone droplet took about ten steps to stop and went about
//! 2 dx into the wall layers. Now each contact wall takes, as a Dirichlet row,
//!   p_b^{n+1} = p_s + q_b,   q_b = max_j q_jb >= 0,
//! q_jb the least uniform increment over the walls in fluid neighbour j's support that
//! keeps j from closing its gap to the wall faster than it can within the step:
//!   (v_j - dt q grad_j 1_W) . n_b >= -max(gap_jb, 0) / dt,
//! where v_j is the velocity the correction (eq. 12) leaves j with when the contact
//! walls are at p_s (its predicted u*_j with their p^n - p_s taken back out), grad_j 1_W
//! the corrected gradient (eq. 3) at j of a unit pressure on the walls and dummies in
//! its support, n_b the wall normal into the fluid, and gap_jb j's distance from the wall
//! line less half its spacing (where the first fluid layer sits). Each neighbour that
//! arrives asks for its own push, a neighbour that leaves asks for none, and a wall
//! takes the largest: what one droplet gets does not depend on what another near the
//! same wall does. For a lone droplet the walls in its support are all contact walls and
//! all take its q, and its
//! normal velocity after the correction is exactly the one allowed (test:
//! `a_droplet_arriving_at_contact_is_stopped_in_one_step`). Walls that see interior
//! fluid keep their pressure equation whatever its sign (suction below a body is
//! physical there).

use crate::linalg::CsrMatrix;
use crate::neighbours::{NeighbourLists, Pair};
use crate::operators::{gradient_weight, Geometry};
use crate::particles::{Kind, Particles};

/// Wall boundary particles whose fluid neighbours are all free-surface particles (and
/// that have at least one): the walls at a contact line, each with its static bound
/// p_s = rho g . (x_b - x_j) (rho = 1) from its nearest free-surface neighbour j.
pub fn contact_walls(p: &Particles, lists: &NeighbourLists, g: (f64, f64)) -> Vec<(usize, f64)> {
    let mut walls = Vec::new();
    contact_walls_into(p, lists, g, &mut walls);
    walls
}

/// As [`contact_walls`], into reused storage (no allocation once warm).
pub fn contact_walls_into(
    p: &Particles,
    lists: &NeighbourLists,
    g: (f64, f64),
    walls: &mut Vec<(usize, f64)>,
) {
    walls.clear();
    walls.extend(
        (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Wall)
            .filter_map(|i| {
                let mut nearest: Option<&Pair> = None;
                for q in lists.of(i) {
                    let j = q.j as usize;
                    // Inlet and outlet particles are the flow continued (`Kind::is_flow`).
                    if !p.kind[j].is_flow() {
                        continue;
                    }
                    if !p.is_free_surface(j) {
                        return None;
                    }
                    if nearest.is_none_or(|n| q.r2() < n.r2()) {
                        nearest = Some(q);
                    }
                }
                // q.dx = x_j - x_b.
                nearest.map(|q| (i, -(g.0 * q.dx + g.1 * q.dy)))
            }),
    );
}

/// Replace row i of `a` by the identity row.
pub fn make_identity_row(a: &mut CsrMatrix, i: usize) {
    for k in a.row_ptr[i]..a.row_ptr[i + 1] {
        a.values[k] = if a.col_idx[k] as usize == i { 1.0 } else { 0.0 };
    }
}

/// What [`contact_pressures`] reads: the particles at x* with u* (after eq. 10), their
/// neighbour lists and correction matrices, and the step.
#[derive(Clone, Copy)]
pub struct ContactState<'a> {
    pub p: &'a Particles,
    pub lists: &'a NeighbourLists,
    pub geo: &'a Geometry,
    pub dt: f64,
    /// The particle spacing that goes with a smoothing length (`setup::Params::spacing`).
    pub spacing: &'a (dyn Fn(f64) -> f64 + Sync),
}

/// The pressure p^{n+1} = p_s + q of each contact wall in `walls` (same order, into
/// `out`), as the module doc defines it. `slot` is scratch: for each particle its
/// index in `walls`, or `u32::MAX`.
pub fn contact_pressures(
    s: ContactState<'_>,
    walls: &[(usize, f64)],
    slot: &mut Vec<u32>,
    out: &mut Vec<f64>,
) {
    let ContactState {
        p,
        lists,
        geo,
        dt,
        spacing,
    } = s;
    slot.clear();
    slot.resize(p.len(), u32::MAX);
    for (k, &(i, _)) in walls.iter().enumerate() {
        slot[i] = k as u32;
    }
    // The contact wall a neighbour stands for: itself, or a dummy's boundary particle
    // (a dummy's pressure is its boundary particle's plus the static head between them,
    // so its p^n - p_s is its boundary particle's).
    let contact_of = |k: usize| {
        let b = if p.kind[k].is_dummy() {
            p.link[k] as usize
        } else {
            k
        };
        (p.kind[b] == Kind::Wall && slot[b] != u32::MAX).then_some(b)
    };
    out.clear();
    out.extend(walls.iter().map(|&(b, ps)| {
        let (nx, ny) = (p.nx[b], p.ny[b]);
        let mut q_b = 0.0f64;
        for pair in lists.of(b) {
            let j = pair.j as usize;
            if p.kind[j] != Kind::Fluid {
                continue;
            }
            // grad_j 1_W over every wall and dummy in j's support, and the velocity j
            // keeps with the contact walls at p_s.
            let (mut cx, mut cy) = (0.0, 0.0);
            let (mut vx, mut vy) = (p.u[j], p.v[j]);
            for r in lists.of(j) {
                let k = r.j as usize;
                if !matches!(p.kind[k], Kind::Wall | Kind::WallDummy) {
                    continue;
                }
                let (wx, wy) = gradient_weight(geo, j, r, &p.vol);
                cx += wx;
                cy += wy;
                if let Some(c) = contact_of(k) {
                    let dev = p.p[c] - walls[slot[c] as usize].1;
                    vx += dt * dev * wx;
                    vy += dt * dev * wy;
                }
            }
            // The push along n_b (eq. 12) that a unit increment on all those walls gives
            // j: -dt grad_j 1_W . n_b. All of them, not the contact walls alone: where
            // j also sees walls with interior fluid (the toe of a front), those answer
            // its approach through their own rows, and a few contact walls at the edge
            // of j's support would otherwise be asked for the whole push (a small push,
            // a large q). With the contact walls alone the validation dam break at
            // dx 0.02 stopped at t = 0.77 with a particle through the right wall at
            // (6.57, 2.66), while the front was near x 1.6 (not traced further).
            let push = -dt * (cx * nx + cy * ny);
            if push <= 0.0 {
                continue; // these walls cannot push j off this wall
            }
            // pair.dx = x_j - x_b: j's distance from b's wall line, less half a spacing.
            let gap = pair.dx * nx + pair.dy * ny - p.wall_dist[b] - 0.5 * spacing(p.h[j]);
            let need = -(vx * nx + vy * ny) - gap.max(0.0) / dt;
            if need > 0.0 {
                q_b = q_b.max(need / push);
            }
        }
        ps + q_b
    }));
}
