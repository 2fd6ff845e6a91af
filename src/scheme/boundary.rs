//! Wall boundary conditions (paper section 2.3): boundary particles and their dummies.

use crate::neighbours::{NeighbourLists, Pair};
use crate::particles::{Kind, Particles, Periodicity, NO_LINK};

/// Dummy pressure (section 2.3): a dummy takes its boundary particle's pressure,
/// corrected for the body force: p_d = p_b + rho g . (x_d - x_b)
/// (exact for the hydrostatic field; rho = 1). Walls are at rest: u = 0.
pub fn update_dummies(p: &mut Particles, period: &Periodicity, gx: f64, gy: f64) {
    for i in 0..p.len() {
        match p.kind[i] {
            Kind::WallDummy => {
                let b = p.link[i];
                debug_assert!(b != NO_LINK);
                let b = b as usize;
                let (ddx, ddy) = period.min_image(p.x[i] - p.x[b], p.y[i] - p.y[b]);
                p.p[i] = p.p[b] + gx * ddx + gy * ddy;
                p.u[i] = 0.0;
                p.v[i] = 0.0;
            }
            Kind::Wall => {
                p.u[i] = 0.0;
                p.v[i] = 0.0;
            }
            // Inlet dummies copy their boundary particle's pressure (section 2.3); their
            // velocity is the prescribed inlet velocity, set by `open_boundary`.
            Kind::InletDummy => {
                let b = p.link[i] as usize;
                p.p[i] = p.p[b];
            }
            Kind::Fluid | Kind::InletBoundary | Kind::Outlet => {}
        }
    }
}

/// Dry walls (section 2.3 with eq. 13): a wall boundary particle with no fluid in its
/// support has no row in the pressure equation, so its pressure is never updated, yet
/// it re-enters the explicit grad p^n of the predictor (eq. 10) the moment fluid
/// arrives. The fluid that arrives at a dry wall is a free-surface front (p = 0), so
/// the consistent value is p = 0. Left as it was, a dry wall kept the hydrostatic
/// value of the column it was set up under or last saw (in the dam break the bed ahead
/// of the column starts at rho g H = 2), and the front hit a pressure step of 2 over
/// one spacing (test in `verification/solver.rs`). Returns how many walls were dry.
///
/// Inlet and outlet particles count as fluid here ([`Kind::is_flow`]): counted dry, the
/// bed under the outlet buffer, which sees only outlet particles, was set to p = 0
/// under water 0.9 deep, the Rhie-Chow source of the buffer's rows beside it reached
/// |div| = 3 in the first step of still water, the buffer's bed pressure fell by 0.73
/// in two steps and the water drained out of the channel along the bed (issue 11,
/// the outlet rows traced in `cargo run --release --example channel_probe -- 2 0.03 0 0`).
pub fn dry_walls_to_zero(p: &mut Particles, lists: &NeighbourLists) -> usize {
    let mut dry = 0;
    for i in 0..p.len() {
        if p.kind[i] == Kind::Wall && !lists.of(i).iter().any(|q| p.kind[q.j as usize].is_flow()) {
            p.p[i] = 0.0;
            dry += 1;
        }
    }
    dry
}

/// The tangent line of Morris, Fox & Zhu (1997, section 3) for fluid particle i: the
/// wall at the boundary point nearest to i, as that point relative to i (`sx`, `sy`) and
/// the wall normal into the fluid (`nx`, `ny`). The nearest boundary particle stands for
/// the nearest boundary point; its surface point lies `wall_dist` along its normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallFrame {
    pub sx: f64,
    pub sy: f64,
    pub nx: f64,
    pub ny: f64,
}

impl WallFrame {
    /// The frame from i's neighbour list, or None when no wall boundary particle is in it.
    pub fn nearest(p: &Particles, pairs: &[Pair]) -> Option<WallFrame> {
        let q = pairs
            .iter()
            .filter(|q| p.kind[q.j as usize] == Kind::Wall)
            .min_by(|a, b| a.r2().total_cmp(&b.r2()))?;
        let k = q.j as usize;
        let (nx, ny, d) = (p.nx[k], p.ny[k], p.wall_dist[k]);
        Some(WallFrame {
            sx: q.dx + d * nx,
            sy: q.dy + d * ny,
            nx,
            ny,
        })
    }

    /// Distance of i in front of the tangent line.
    #[inline]
    pub fn d_fluid(&self) -> f64 {
        -(self.sx * self.nx + self.sy * self.ny)
    }

    /// Distance behind the tangent line of a particle at x_ij = (dx, dy) from i.
    #[inline]
    pub fn d_behind(&self, dx: f64, dy: f64) -> f64 {
        -((dx - self.sx) * self.nx + (dy - self.sy) * self.ny)
    }
}

/// No-slip factor beta for the pair (fluid i, wall-side j) after Morris, Fox & Zhu (1997):
/// the wall-side velocity is extrapolated antisymmetrically about the wall line,
/// u_j = u_w - (d_j/d_i)(u_i - u_w), so u_i - u_j = beta (u_i - u_w), beta = 1 + d_j/d_i.
/// d_i, d_j: distances of i in front of and j behind the tangent line at the wall point
/// nearest to i (`frame`), as Morris et al. prescribe for curved walls. Measuring them
/// along j's own normal instead underestimates d_i on a convex body (the wall curves
/// away from j's tangent), which over-enforces no-slip there by an error of order
/// dx/R. Where j lies in front of i's tangent line (the other wall of a corner), or i
/// has no frame, j's own normal and wall distance are used. Morris et al. cap beta at
/// 1.5 for fluid laid one spacing from the wall; here the first fluid layer is half a
/// spacing from it, where the dummies reach beta = 2 ... 2(layers) + 2, and a cap of 1.5
/// lets the wall slip (measured: 2% slip in Poiseuille flow). Instead d_i is floored at
/// `d_min` (a quarter of the fluid particle's own spacing, `setup::Params::spacing`:
/// in a refinement zone the first layer is half of that spacing from the wall), which
/// bounds beta for a particle that nears the wall.
#[inline]
pub fn no_slip_beta(
    p: &Particles,
    frame: Option<&WallFrame>,
    j: usize,
    dx: f64,
    dy: f64,
    d_min: f64,
) -> f64 {
    if let Some(f) = frame {
        let dj = f.d_behind(dx, dy);
        if dj > 0.0 {
            return 1.0 + dj / f.d_fluid().max(d_min);
        }
    }
    let dj = p.wall_dist[j];
    let di = -(dx * p.nx[j] + dy * p.ny[j]) - dj;
    1.0 + dj / di.max(d_min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::parse_case;
    use crate::scheme::Simulation;

    /// A cylinder (D = 1) in fluid at rest, dx = 0.1: the fluid laid around it is at its
    /// initial lattice positions, scattered in angle relative to the boundary particles.
    fn cylinder() -> Simulation {
        let text = r#"name = "frame"
[domain]
x = [-2.0, 2.0]
y = [-2.0, 2.0]
left = "periodic"
right = "periodic"
bottom = "periodic"
top = "periodic"
[[fluid]]
x = [-2.0, 2.0]
y = [-2.0, 2.0]
[[body]]
shape = "circle"
centre = [0.0, 0.0]
diameter = 1.0
[physics]
re = 40.0
[resolution]
dx = 0.1
[time]
t_end = 1.0
[free_surface]
enabled = false
"#;
        Simulation::new(parse_case(text, "frame.toml").unwrap())
    }

    /// Morris's tangent line: the distance of every fluid particle near the cylinder in
    /// front of it is its true distance from the circle, up to the angle a between the
    /// particle and its nearest boundary particle: r (1 - cos a) <= r delta^2 / 8, as
    /// a is at most half the angular spacing delta. Every wall-side particle lies behind
    /// the line.
    /// Measured along the wall-side particle's own normal instead (the old rule), the
    /// distance of a fluid particle from a wall line at angle phi away is short by
    /// r (1 - cos phi), which over the support makes it vanish or turn negative.
    #[test]
    fn tangent_line_distance_is_the_distance_from_the_circle() {
        let sim = cylinder();
        let p = &sim.particles;
        let n_wall = (0..p.len()).filter(|&i| p.kind[i] == Kind::Wall).count();
        let delta = 2.0 * std::f64::consts::PI / n_wall as f64;
        let (mut checked, mut worst_old) = (0, 0.0f64);
        for i in 0..p.len() {
            if p.kind[i] != Kind::Fluid {
                continue;
            }
            let pairs = sim.lists.of(i);
            let Some(f) = WallFrame::nearest(p, pairs) else {
                continue;
            };
            let r = p.x[i].hypot(p.y[i]);
            let d_true = r - 0.5;
            let tol = r * delta * delta / 8.0 + 1e-12;
            assert!(
                (f.d_fluid() - d_true).abs() <= tol,
                "particle at r = {r}: tangent-line distance {} against {d_true} (tol {tol})",
                f.d_fluid()
            );
            for q in pairs {
                let j = q.j as usize;
                if matches!(p.kind[j], Kind::Wall | Kind::WallDummy) {
                    let dj_true = 0.5 - p.x[j].hypot(p.y[j]);
                    let dj = f.d_behind(q.dx, q.dy);
                    assert!(dj >= dj_true - 1e-12, "wall-side particle in front: {dj}");
                    let di_old = -(q.dx * p.nx[j] + q.dy * p.ny[j]) - p.wall_dist[j];
                    worst_old = worst_old.max(d_true - di_old);
                }
            }
            checked += 1;
        }
        assert!(checked > 50, "only {checked} fluid particles near the wall");
        // The old rule's shortfall reaches the first layer's whole distance (half a
        // spacing): beta without bound, held only by the d_min floor.
        assert!(worst_old > 0.05, "old rule's worst shortfall {worst_old}");
    }

    /// On a plane wall the tangent line is the wall line: beta is the same as along the
    /// wall-side particle's own normal, 1 + d_j/d_i.
    #[test]
    fn beta_on_a_plane_wall() {
        let mut p = Particles::default();
        // Boundary particle half a spacing below the wall y = 0, a dummy below it.
        let b = p.push(Kind::Wall, 0.0, -0.05, 0.01, 0.13);
        let d = p.push(Kind::WallDummy, 0.1, -0.15, 0.01, 0.13);
        for (k, dist) in [(b, 0.05), (d, 0.15)] {
            p.nx[k] = 0.0;
            p.ny[k] = 1.0;
            p.wall_dist[k] = dist;
        }
        // Fluid particle at (0.05, 0.08).
        let pair = |k: usize| Pair {
            j: k as u32,
            dx: p.x[k] - 0.05,
            dy: p.y[k] - 0.08,
            f: 0.0,
        };
        let pairs = [pair(b), pair(d)];
        let f = WallFrame::nearest(&p, &pairs).unwrap();
        assert!((f.d_fluid() - 0.08).abs() < 1e-12);
        let beta = no_slip_beta(&p, Some(&f), d, pairs[1].dx, pairs[1].dy, 0.025);
        let old = no_slip_beta(&p, None, d, pairs[1].dx, pairs[1].dy, 0.025);
        assert!((beta - (1.0 + 0.15 / 0.08)).abs() < 1e-12, "beta {beta}");
        assert!((beta - old).abs() < 1e-12);
    }
}
