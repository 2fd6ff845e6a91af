//! Vorticity on a regular grid (`[output] vorticity_grid`, written with each frame as VTK
//! image data; issue 11 item 6).
//!
//! **On the particles, then onto the grid.** The vorticity omega = dv/dx - du/dy is
//! computed on each fluid particle with the solver's corrected gradient (eq. 3, Chen et
//! al. 1999: exact for linear velocity on any particle set), over all its neighbours, the
//! wall and dummy particles with their no-slip velocities included, as the viscous term
//! sees them. It is then carried to each grid point g by the normalised kernel sum
//! (Shepard, the form of eq. 31)
//!
//! ```text
//! omega(x_g) = sum_j omega_j W(|x_g - x_j|, h_j) V_j / phi(x_g),
//! phi(x_g)   = sum_j W(|x_g - x_j|, h_j) V_j       (fluid particles j)
//! ```
//!
//! Why not on the grid directly (the gradient of a kernel interpolant of u at x_g): a
//! grid point is not a particle, so it has no correction matrix, and the uncorrected
//! kernel gradient is not even exact on linear fields next to a wall, the cylinder or the
//! surface, where the vorticity matters most. Computed on the particles the values are
//! the solver's own; Shepard's sum reproduces constants exactly, so solid-body rotation
//! (omega = 2 Omega) and a linear shear come out exact everywhere phi > 0 (tested).
//!
//! `phi` is written beside omega: about 1 in the water, 1/2 on the free surface
//! ([`super::surface`]), 0 in the air and inside bodies. omega is NaN where no fluid
//! particle reaches the grid point (phi = 0); in ParaView, threshold on `phi` (> 0.5 is
//! the water) to hide the smeared values next to the surface.

use crate::config::VorticityGrid;
use crate::kernel;
use crate::neighbours::{self, CellGrid, NeighbourLists};
use crate::operators::{self, Geometry};
use crate::particles::{Kind, Particles, Periodicity};
use rayon::prelude::*;

/// The grid points of a [`VorticityGrid`]: nx x ny points from (x0, y0), x fastest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    pub origin: [f64; 2],
    pub spacing: f64,
    pub nx: usize,
    pub ny: usize,
}

impl Lattice {
    /// The points of `g`: from its lower-left corner every `spacing`, up to its upper
    /// and right edges (the last point at most `spacing` short of them: floor, plus one).
    pub fn of(g: &VorticityGrid) -> Lattice {
        let count = |a: f64, b: f64| ((b - a) / g.spacing + 1e-9).floor() as usize + 1;
        Lattice {
            origin: [g.x[0], g.y[0]],
            spacing: g.spacing,
            nx: count(g.x[0], g.x[1]),
            ny: count(g.y[0], g.y[1]),
        }
    }

    /// Position of point (i, j).
    pub fn point(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin[0] + i as f64 * self.spacing,
            self.origin[1] + j as f64 * self.spacing,
        ]
    }

    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// omega and phi on a [`Lattice`], x fastest.
#[derive(Debug, Clone, PartialEq)]
pub struct GridField {
    pub lattice: Lattice,
    pub omega: Vec<f64>,
    pub phi: Vec<f64>,
}

/// omega = dv/dx - du/dy on every particle, by the corrected gradient over `lists` with
/// the correction matrices `geo` (0 on particles that are not fluid).
pub fn particle_vorticity(p: &Particles, lists: &NeighbourLists, geo: &Geometry) -> Vec<f64> {
    let n = p.len();
    let (mut ux, mut uy) = (vec![0.0; n], vec![0.0; n]);
    let (mut vx, mut vy) = (vec![0.0; n], vec![0.0; n]);
    operators::gradient(&p.u, &p.vol, lists, geo, &mut ux, &mut uy);
    operators::gradient(&p.v, &p.vol, lists, geo, &mut vx, &mut vy);
    (0..n)
        .map(|i| {
            if p.kind[i] == Kind::Fluid {
                vx[i] - uy[i]
            } else {
                0.0
            }
        })
        .collect()
}

/// The vorticity of the particles `p` in their current positions on `lattice`: fresh
/// neighbour lists and correction matrices (the solver's are from the start of the last
/// step; the particles have moved since), the particle vorticity, and its Shepard sum at
/// each grid point. Reads `p` only.
pub fn on_grid(p: &Particles, period: &Periodicity, lattice: &Lattice) -> GridField {
    let support = neighbours::max_support(&p.h);
    let grid = CellGrid::build(&p.x, &p.y, support, period);
    let mut lists = NeighbourLists::default();
    neighbours::build_lists(p, &grid, period, &mut lists);
    let mut geo = Geometry::default();
    operators::correction_matrices(&p.vol, &lists, &mut geo);
    let omega_p = particle_vorticity(p, &lists, &geo);
    let (omega, phi): (Vec<f64>, Vec<f64>) = (0..lattice.len())
        .into_par_iter()
        .map(|k| {
            let [x, y] = lattice.point(k % lattice.nx, k / lattice.nx);
            let (mut s, mut m) = (0.0, 0.0);
            grid.for_each_near(x, y, |j| {
                let j = j as usize;
                if p.kind[j] != Kind::Fluid {
                    return;
                }
                let (dx, dy) = period.min_image(p.x[j] - x, p.y[j] - y);
                let w = kernel::w((dx * dx + dy * dy).sqrt(), p.h[j]) * p.vol[j];
                s += w * omega_p[j];
                m += w;
            });
            (if m > 0.0 { s / m } else { f64::NAN }, m)
        })
        .unzip();
    GridField {
        lattice: *lattice,
        omega,
        phi,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fluid on a 20%-perturbed lattice of spacing dx over [0, 2] x [0, 1], velocity `vel`.
    fn particles(dx: f64, vel: impl Fn(f64, f64) -> (f64, f64)) -> Particles {
        let mut p = Particles::default();
        let (nx, ny) = ((2.0 / dx).round() as usize, (1.0 / dx).round() as usize);
        for j in 0..ny {
            for i in 0..nx {
                // A fixed pseudo-random jitter of up to 0.2 dx (no rand dependency).
                let s = ((i * 7919 + j * 104729) % 1000) as f64 / 1000.0 - 0.5;
                let t = ((i * 3571 + j * 6133) % 1000) as f64 / 1000.0 - 0.5;
                let (x, y) = (
                    (i as f64 + 0.5 + 0.4 * s) * dx,
                    (j as f64 + 0.5 + 0.4 * t) * dx,
                );
                let k = p.push(Kind::Fluid, x, y, dx * dx, 1.3 * dx);
                (p.u[k], p.v[k]) = vel(x, y);
            }
        }
        p
    }

    fn lattice() -> Lattice {
        Lattice::of(&VorticityGrid {
            x: [0.0, 2.0],
            y: [0.0, 1.0],
            spacing: 0.05,
        })
    }

    /// Solid-body rotation u = Omega (-(y - yc), x - xc) has omega = 2 Omega exactly, and a
    /// linear shear u = (gamma y, 0) has omega = -gamma: the corrected gradient is exact on
    /// linear velocity on any particle set (here a perturbed one, edges included), and
    /// Shepard's sum is exact on constants, so every grid point the fluid reaches gets the
    /// value to rounding (1e-9 relative: sums of a few tens of terms of size 1/dx^2).
    #[test]
    fn rotation_and_shear_are_exact() {
        let none = Periodicity::none();
        let lat = lattice();
        let omega = 0.7;
        let p = particles(0.05, |x, y| (-omega * (y - 0.4), omega * (x - 1.1)));
        let g = on_grid(&p, &none, &lat);
        assert_eq!(g.omega.len(), lat.nx * lat.ny);
        assert_eq!((lat.nx, lat.ny), (41, 21));
        for (&w, &m) in g.omega.iter().zip(&g.phi) {
            assert!(
                m > 0.0,
                "every point of the grid is within reach of the fluid"
            );
            assert!((w - 2.0 * omega).abs() < 1e-9 * omega, "{w}");
        }
        let gamma = 1.9;
        let p = particles(0.05, |_, y| (gamma * y, 0.0));
        let g = on_grid(&p, &none, &lat);
        assert!(g.omega.iter().all(|&w| (w + gamma).abs() < 1e-9 * gamma));
    }

    /// A vorticity that varies: u = (-a y^2 / 2, 0) has omega = a y. On a regular lattice,
    /// at least one support from its edges, the corrected gradient of the quadratic u is
    /// exact (the dy^2 part of u_j - u_i is even in dy and drops out), and at a grid point
    /// on a particle (here every grid point is one) the weights' first moment vanishes by
    /// symmetry, so Shepard's sum of the linear omega_j is a y there, to rounding (1e-9).
    /// A grid placed at the wrong position, a wrong sign or a transposed gradient fail it.
    #[test]
    fn a_linear_vorticity_lands_where_it_belongs() {
        let none = Periodicity::none();
        let (dx, a) = (0.05, 3.0);
        let mut p = Particles::default();
        for j in 0..20 {
            for i in 0..40 {
                let (x, y) = ((i as f64 + 0.5) * dx, (j as f64 + 0.5) * dx);
                let k = p.push(Kind::Fluid, x, y, dx * dx, 1.3 * dx);
                p.u[k] = -0.5 * a * y * y;
            }
        }
        // Points on the particles, two supports (5.2 dx) and more inside the edges: the
        // particles the Shepard sum takes have full supports themselves.
        let lat = Lattice {
            origin: [6.5 * dx, 6.5 * dx],
            spacing: dx,
            nx: 27,
            ny: 7,
        };
        let g = on_grid(&p, &none, &lat);
        for j in 0..lat.ny {
            for i in 0..lat.nx {
                let [_, y] = lat.point(i, j);
                let w = g.omega[j * lat.nx + i];
                assert!(
                    (w - a * y).abs() < 1e-9,
                    "({i}, {j}): {w} against {}",
                    a * y
                );
            }
        }
    }

    /// Outside the fluid (beyond one support) omega is NaN and phi 0; in the interior phi
    /// is a quadrature of the kernel's unit integral, above the surface value 1/2 (on this
    /// 20%-perturbed lattice 0.91 at the point tested).
    #[test]
    fn outside_the_fluid_is_nan() {
        let none = Periodicity::none();
        let p = particles(0.05, |_, _| (1.0, 0.0));
        let lat = Lattice::of(&VorticityGrid {
            x: [-1.0, 3.0],
            y: [0.5, 0.5],
            spacing: 0.5,
        });
        let g = on_grid(&p, &none, &lat);
        assert_eq!((lat.nx, lat.ny), (9, 1));
        assert!(g.omega[0].is_nan() && g.phi[0] == 0.0);
        assert!(g.omega[8].is_nan() && g.phi[8] == 0.0);
        assert!(g.phi[4] > 0.5 && g.phi[4] < 1.5, "{}", g.phi[4]);
        assert!(g.omega[4].abs() < 1e-9);
    }
}
