//! Contact of two free-surface particles (issue 8): the pressure impulse that the
//! p = 0 condition of section 2.4 leaves out.
//!
//! The projection (eqs. 11-12) keeps fluid particles apart through their pressure: a
//! pair that closes compresses the fluid between them, the pressure equation raises p
//! there, and the gradient pushes them apart. A free-surface particle has p = 0 by
//! eq. (8)'s condition, whatever its neighbours do, so where two surface particles meet
//! (a drop landing on a sheet, a plunging jet meeting the water it falls on, two drops
//! thrown at each other) nothing pushes them apart; their free-surface shifts are
//! tangential, and a pair that meets along its normals passes through itself. In the
//! dam break at dx = 0.02 (t = 7.11, after the plunging wave) two surface particles
//! closed from 0.11 dx to 0.005 dx within one step at 2.2 sqrt(g a), and eq. (33)'s
//! r_avg^2 / r^2 at that distance shifted one by 5 column widths, through the bed
//! (`TRACK=3729 cargo run --release --example dam_trace` from that run's step-5400
//! checkpoint; before the fix the shifting limit of the time step met such pairs as a
//! collapsing step, `validation/dam-break.toml` at 537ba1a, t = 4.52).
//!
//! The continuum answer is the contact condition the walls already obey
//! ([`super::contact`]): a surface pair may not close its gap faster than it can within
//! the step,
//!   (u_i - u_j) . e_ij <= max(r_ij - r_c, 0) / dt,   e_ij = x_ij / r_ij,
//! with r_c half the pair's spacing (the parcels of side sqrt(V) overlap by half:
//! closer than any pair the pressure keeps apart in the bulk). Where a pair violates it
//! the impulse that makes it an equality acts on both, in proportion to the other's
//! volume (mass at uniform density), along e_ij only: momentum is conserved exactly, the
//! tangential motion is untouched, and the kinetic energy of the approach is lost, as in
//! the projection, which removes the compressive part of a velocity field. Pairs are
//! taken in storage order (deterministic, so a resumed run repeats the bits); a particle
//! in two contacts is corrected by the first, then by the second with its new velocity.
//! Pairs with an interior particle are left to the pressure equation. Smooth free
//! surfaces never meet it: with surface neighbours about dx apart, a violation needs a
//! closing speed of dx / (2 dt), several times the CFL speed.

use crate::neighbours::NeighbourLists;
use crate::particles::{Kind, Particles};

/// The contact distance r_c as a fraction of the pair's mean spacing sqrt(V).
pub const CONTACT_FRACTION: f64 = 0.5;

/// Applies the contact condition of the module doc to every pair of fluid free-surface
/// particles in `lists` (pair separations at the positions the lists were built at,
/// x*), on the velocities u^{n+1}. Returns the number of pairs corrected.
pub fn surface_contact(p: &mut Particles, lists: &NeighbourLists, dt: f64) -> usize {
    let surface = |p: &Particles, i: usize| p.kind[i] == Kind::Fluid && p.is_free_surface(i);
    let mut corrected = 0;
    for i in 0..p.len() {
        if !surface(p, i) {
            continue;
        }
        for q in lists.of(i) {
            let j = q.j as usize;
            if j <= i || !surface(p, j) {
                continue;
            }
            let r = q.r2().sqrt();
            if r == 0.0 {
                continue;
            }
            let (ex, ey) = (q.dx / r, q.dy / r);
            // Closing speed: x_ij = x_j - x_i, so d r / dt = (u_j - u_i) . e_ij.
            let closing = (p.u[i] - p.u[j]) * ex + (p.v[i] - p.v[j]) * ey;
            let r_c = CONTACT_FRACTION * 0.5 * (p.vol[i].sqrt() + p.vol[j].sqrt());
            let allowed = (r - r_c).max(0.0) / dt;
            if closing <= allowed {
                continue;
            }
            let excess = closing - allowed;
            let total = p.vol[i] + p.vol[j];
            let (wi, wj) = (p.vol[j] / total * excess, p.vol[i] / total * excess);
            p.u[i] -= wi * ex;
            p.v[i] -= wi * ey;
            p.u[j] += wj * ex;
            p.v[j] += wj * ey;
            corrected += 1;
        }
    }
    corrected
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::sorted_lists;
    use crate::particles::Periodicity;

    /// Two surface particles 0.8 dx apart, volumes dx^2 and 2 dx^2 (a zone's merged
    /// particle beside a fine one), closing at 3 along x with tangential speeds 0.5 and
    /// -0.25; a third, interior, particle closing on the first; dt = 0.1 dx.
    fn pair() -> (Particles, NeighbourLists, f64) {
        let dx = 0.1;
        let h = 1.3 * dx;
        let mut p = Particles::default();
        p.push(Kind::Fluid, 0.0, 0.0, dx * dx, h);
        p.push(Kind::Fluid, 0.8 * dx, 0.0, 2.0 * dx * dx, h);
        p.push(Kind::Fluid, 0.0, -0.6 * dx, dx * dx, h);
        (p.u[0], p.v[0]) = (2.0, 0.5);
        (p.u[1], p.v[1]) = (-1.0, -0.25);
        (p.u[2], p.v[2]) = (0.0, 3.0);
        p.colour = vec![0.0, 0.0, 1.0];
        let lists = sorted_lists(&mut p, &Periodicity::none());
        (p, lists, 0.1 * dx)
    }

    /// Where the sort put the pair's small (dx^2) and large (2 dx^2) particle.
    fn surface_pair(p: &Particles) -> (usize, usize) {
        let small = (0..3).find(|&k| p.vol[k] < 0.015 && p.colour[k] == 0.0);
        let large = (0..3).find(|&k| p.vol[k] > 0.015);
        (small.unwrap(), large.unwrap())
    }

    #[test]
    fn a_closing_surface_pair_closes_at_most_to_contact_and_keeps_its_momentum() {
        let (mut p, lists, dt) = pair();
        let (i, j) = surface_pair(&p);
        let mom = |p: &Particles| {
            (
                p.vol[i] * p.u[i] + p.vol[j] * p.u[j],
                p.vol[i] * p.v[i] + p.vol[j] * p.v[j],
            )
        };
        let before = mom(&p);
        let (vi, vj) = (p.v[i], p.v[j]);
        assert_eq!(surface_contact(&mut p, &lists, dt), 1);
        // r_c = 0.5 (dx + sqrt(2) dx) / 2; the pair may close by r - r_c within dt.
        let dx = 0.1;
        let r = (p.x[j] - p.x[i]).abs();
        let r_c = CONTACT_FRACTION * 0.5 * (1.0 + 2f64.sqrt()) * dx;
        let closing = (p.u[i] - p.u[j]) * (p.x[j] - p.x[i]).signum();
        // Round-off of O(1) velocities.
        assert!(
            (closing - (r - r_c) / dt).abs() < 1e-12,
            "closing {closing}"
        );
        let after = mom(&p);
        assert!((after.0 - before.0).abs() < 1e-15 && (after.1 - before.1).abs() < 1e-15);
        assert_eq!((p.v[i], p.v[j]), (vi, vj), "tangential motion untouched");
        // The interior particle is left to the pressure equation.
        let k = (0..3).find(|&k| p.colour[k] == 1.0).unwrap();
        assert_eq!((p.u[k], p.v[k]), (0.0, 3.0));
    }

    #[test]
    fn a_separating_or_slow_pair_is_left_alone() {
        for (ui, uj) in [(-1.0, 1.0), (0.5, -0.5)] {
            let (mut p, lists, dt) = pair();
            let (i, j) = surface_pair(&p);
            p.u[i] = ui;
            p.u[j] = uj;
            // The slow pair closes at 1.0; (0.8 dx - r_c) / dt = 1.96 is allowed.
            let u = p.u.clone();
            assert_eq!(surface_contact(&mut p, &lists, dt), 0, "u_i {ui}, u_j {uj}");
            assert_eq!(p.u, u);
        }
    }
}
