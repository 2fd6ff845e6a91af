//! The particle store: structure of arrays, one home for every per-particle datum.

use serde::{Deserialize, Serialize};

/// What a particle is. Stored as `u8` so the GPU backend can mirror it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Kind {
    /// Moves with the flow.
    Fluid = 0,
    /// Wall boundary particle (paper section 2.3): on the wall's inner layer, a row of the
    /// pressure Poisson equation, velocity of the wall.
    Wall = 1,
    /// Dummy particle behind a wall boundary particle, linked to it: takes its pressure
    /// (corrected for body force along the normal), and the no-slip wall velocity.
    WallDummy = 2,
    /// Inlet boundary particle (section 2.3, Fig. 1): moves at the inlet velocity, a row
    /// of the pressure equation like a wall boundary particle; melts into fluid when it
    /// crosses the inlet line.
    InletBoundary = 3,
    /// Inlet dummy behind an inlet boundary particle (same lane), copying its pressure;
    /// also the reserve that recycling refills.
    InletDummy = 4,
    /// Particle in the outlet buffer: velocity interpolated from the fluid at the outlet
    /// line; recycled to the inlet when it leaves the buffer.
    Outlet = 5,
}

impl Kind {
    /// Solid-side particle: a wall boundary or dummy particle.
    #[inline]
    pub fn is_wall(self) -> bool {
        matches!(self, Kind::Wall | Kind::WallDummy)
    }

    /// Inlet boundary or inlet dummy particle.
    #[inline]
    pub fn is_inlet(self) -> bool {
        matches!(self, Kind::InletBoundary | Kind::InletDummy)
    }

    /// A particle of the flow: fluid, or an inlet or outlet particle, the flow
    /// continued into the open boundaries' lanes and buffer (section 2.3). A wall that
    /// sees one is wet: under the inlet lanes and the outlet buffer the bed carries the
    /// pressure of the water above it, as it does under the fluid.
    #[inline]
    pub fn is_flow(self) -> bool {
        matches!(
            self,
            Kind::Fluid | Kind::InletBoundary | Kind::InletDummy | Kind::Outlet
        )
    }

    /// A dummy: its pressure comes from the particle it is linked to.
    #[inline]
    pub fn is_dummy(self) -> bool {
        matches!(self, Kind::WallDummy | Kind::InletDummy)
    }
}

/// Value of `link` for particles that are linked to nothing.
pub const NO_LINK: u32 = u32::MAX;

/// All particle data, structure of arrays. Index i means the same particle in every array.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Particles {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub p: Vec<f64>,
    /// Particle volume V (area in 2D), constant in time.
    pub vol: Vec<f64>,
    /// Smoothing length.
    pub h: Vec<f64>,
    pub kind: Vec<Kind>,
    /// Colour function of eq. (6): 0 at the free surface, 1 elsewhere.
    pub colour: Vec<f64>,
    /// For a dummy: index of its boundary particle. NO_LINK otherwise.
    pub link: Vec<u32>,
    /// For wall particles: unit normal of the wall line, pointing into the fluid.
    pub nx: Vec<f64>,
    pub ny: Vec<f64>,
    /// For wall particles: distance behind the wall line (> 0), for the no-slip
    /// extrapolation of Morris et al. (1997).
    pub wall_dist: Vec<f64>,
    /// Stable identity (creation order), kept through reordering, for output.
    pub id: Vec<u32>,
    /// For inlet particles: the inlet lane (row) they belong to. NO_LINK otherwise.
    pub lane: Vec<u32>,
    /// The pressure increment of the last step (eq. 11), the next pressure solve's
    /// initial guess: consecutive increments are close, so the solve starts nearer its
    /// answer than from zero.
    pub dp: Vec<f64>,
    /// The particle's acceleration at the start of the step, extrapolated from its last two
    /// step-mean accelerations (`scheme::positions`, the second-order integrator); 0 where
    /// there is no history yet.
    pub ax: Vec<f64>,
    pub ay: Vec<f64>,
    /// The particle's mean acceleration over the last step, (u^{n} - u^{n-1}) / dt.
    pub amx: Vec<f64>,
    pub amy: Vec<f64>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Append one particle; returns its index.
    pub fn push(&mut self, kind: Kind, x: f64, y: f64, vol: f64, h: f64) -> usize {
        let i = self.x.len();
        self.x.push(x);
        self.y.push(y);
        self.u.push(0.0);
        self.v.push(0.0);
        self.p.push(0.0);
        self.vol.push(vol);
        self.h.push(h);
        self.kind.push(kind);
        self.colour.push(1.0);
        self.link.push(NO_LINK);
        self.nx.push(0.0);
        self.ny.push(0.0);
        self.wall_dist.push(0.0);
        self.id.push(i as u32);
        self.lane.push(NO_LINK);
        self.dp.push(0.0);
        self.ax.push(0.0);
        self.ay.push(0.0);
        self.amx.push(0.0);
        self.amy.push(0.0);
        i
    }

    /// Append a copy of particle `i` of `src` (every array, its id and link as they are);
    /// returns its index here. The split and merge pass (`scheme::refine`) builds the
    /// resized store with it.
    pub fn push_from(&mut self, src: &Particles, i: usize) -> usize {
        let k = self.x.len();
        self.x.push(src.x[i]);
        self.y.push(src.y[i]);
        self.u.push(src.u[i]);
        self.v.push(src.v[i]);
        self.p.push(src.p[i]);
        self.vol.push(src.vol[i]);
        self.h.push(src.h[i]);
        self.kind.push(src.kind[i]);
        self.colour.push(src.colour[i]);
        self.link.push(src.link[i]);
        self.nx.push(src.nx[i]);
        self.ny.push(src.ny[i]);
        self.wall_dist.push(src.wall_dist[i]);
        self.id.push(src.id[i]);
        self.lane.push(src.lane[i]);
        self.dp.push(src.dp[i]);
        self.ax.push(src.ax[i]);
        self.ay.push(src.ay[i]);
        self.amx.push(src.amx[i]);
        self.amy.push(src.amy[i]);
        k
    }

    /// Permute every array so that new index k holds old particle `order[k]`;
    /// links are remapped to the new indices.
    pub fn reorder(&mut self, order: &[u32]) {
        self.reorder_with(order, &mut ReorderScratch::default());
    }

    /// As [`Particles::reorder`], permuting through the buffers of `scratch` (each
    /// array swaps storage with its buffer: no allocation once they hold n entries).
    pub fn reorder_with(&mut self, order: &[u32], scratch: &mut ReorderScratch) {
        let n = self.len();
        assert_eq!(order.len(), n);
        let ReorderScratch {
            inverse,
            f64s,
            kinds,
            u32s,
        } = scratch;
        inverse.clear();
        inverse.resize(n, 0);
        for (k, &o) in order.iter().enumerate() {
            inverse[o as usize] = k as u32;
        }
        fn perm<T: Copy>(v: &mut Vec<T>, order: &[u32], tmp: &mut Vec<T>) {
            tmp.clear();
            tmp.extend(order.iter().map(|&o| v[o as usize]));
            std::mem::swap(v, tmp);
        }
        perm(&mut self.x, order, f64s);
        perm(&mut self.y, order, f64s);
        perm(&mut self.u, order, f64s);
        perm(&mut self.v, order, f64s);
        perm(&mut self.p, order, f64s);
        perm(&mut self.vol, order, f64s);
        perm(&mut self.h, order, f64s);
        perm(&mut self.kind, order, kinds);
        perm(&mut self.colour, order, f64s);
        perm(&mut self.link, order, u32s);
        perm(&mut self.nx, order, f64s);
        perm(&mut self.ny, order, f64s);
        perm(&mut self.wall_dist, order, f64s);
        perm(&mut self.id, order, u32s);
        perm(&mut self.lane, order, u32s);
        perm(&mut self.dp, order, f64s);
        perm(&mut self.ax, order, f64s);
        perm(&mut self.ay, order, f64s);
        perm(&mut self.amx, order, f64s);
        perm(&mut self.amy, order, f64s);
        for l in self.link.iter_mut() {
            if *l != NO_LINK {
                *l = inverse[*l as usize];
            }
        }
    }

    /// Number of particles of a kind.
    pub fn count(&self, kind: Kind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Is particle i on the free surface (colour 0)?
    #[inline]
    pub fn is_free_surface(&self, i: usize) -> bool {
        self.colour[i] < 0.5
    }
}

/// The rectangle the particles live in, with the periodic axes that wrap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Periodicity {
    pub xmin: f64,
    pub xmax: f64,
    pub ymin: f64,
    pub ymax: f64,
    pub periodic_x: bool,
    pub periodic_y: bool,
}

impl Periodicity {
    pub fn none() -> Self {
        Periodicity {
            xmin: 0.0,
            xmax: 0.0,
            ymin: 0.0,
            ymax: 0.0,
            periodic_x: false,
            periodic_y: false,
        }
    }

    /// Minimum-image separation vector (x_j - x_i along each periodic axis).
    #[inline]
    pub fn min_image(&self, mut dx: f64, mut dy: f64) -> (f64, f64) {
        if self.periodic_x {
            let l = self.xmax - self.xmin;
            dx -= l * (dx / l).round();
        }
        if self.periodic_y {
            let l = self.ymax - self.ymin;
            dy -= l * (dy / l).round();
        }
        (dx, dy)
    }

    /// Bring a position back into the periodic box.
    #[inline]
    pub fn wrap(&self, x: &mut f64, y: &mut f64) {
        if self.periodic_x {
            let l = self.xmax - self.xmin;
            *x = self.xmin + (*x - self.xmin).rem_euclid(l);
        }
        if self.periodic_y {
            let l = self.ymax - self.ymin;
            *y = self.ymin + (*y - self.ymin).rem_euclid(l);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reordering through a used scratch gives the same store as a fresh reorder: the
    /// buffers swapped in carry nothing over (sizes 7, then 5, then 7 again).
    #[test]
    fn reorder_with_reused_scratch_equals_reorder() {
        let make = |n: usize| {
            let mut p = Particles::default();
            for k in 0..n {
                p.push(Kind::Fluid, k as f64, 2.0 * k as f64, 1.0 + k as f64, 0.5);
                p.u[k] = -(k as f64);
            }
            p.kind[1] = Kind::WallDummy;
            p.link[1] = 0;
            p
        };
        let mut scratch = ReorderScratch::default();
        for (n, order) in [
            (7, vec![6, 0, 5, 1, 4, 2, 3]),
            (5, vec![4, 2, 0, 1, 3]),
            (7, vec![1, 0, 3, 2, 5, 4, 6]),
        ] {
            let (mut a, mut b) = (make(n), make(n));
            a.reorder(&order);
            b.reorder_with(&order, &mut scratch);
            assert_eq!((a.x, a.y, a.u, a.vol), (b.x, b.y, b.u, b.vol));
            assert_eq!((a.kind, a.link, a.id), (b.kind, b.link, b.id));
        }
    }

    /// Reordering permutes every array together and remaps links to the new indices.
    #[test]
    fn reorder_keeps_links_pointing_at_the_same_particle() {
        let mut p = Particles::default();
        for k in 0..5 {
            p.push(Kind::Wall, k as f64, 0.0, 1.0, 1.0);
        }
        p.kind[3] = Kind::WallDummy;
        p.link[3] = 1;
        p.reorder(&[4, 3, 2, 1, 0]);
        assert_eq!(p.x, vec![4.0, 3.0, 2.0, 1.0, 0.0]);
        assert_eq!(p.link[1], 3);
        assert_eq!(p.x[p.link[1] as usize], 1.0);
        assert_eq!(p.id, vec![4, 3, 2, 1, 0]);
    }

    /// Copying every particle with `push_from` gives the same store: every array is
    /// copied (a field left out would leave its array short and the stores unequal).
    #[test]
    fn push_from_copies_every_array() {
        let mut p = Particles::default();
        for k in 0..4 {
            let i = p.push(Kind::Wall, k as f64, 1.0 - k as f64, 0.5, 0.25);
            p.u[i] = 1.5 * k as f64;
            p.v[i] = -0.5;
            p.p[i] = 3.0;
            p.colour[i] = 0.0;
            p.nx[i] = 1.0;
            p.ny[i] = -1.0;
            p.wall_dist[i] = 0.1;
            p.lane[i] = 7;
            p.id[i] = 10 + k as u32;
            p.dp[i] = 0.25 * k as f64;
        }
        p.kind[2] = Kind::WallDummy;
        p.link[2] = 1;
        let mut q = Particles::default();
        for i in 0..p.len() {
            q.push_from(&p, i);
        }
        assert_eq!(q, p);
    }

    /// Minimum image and wrap on a periodic unit square.
    #[test]
    fn periodic_minimum_image() {
        let d = Periodicity {
            xmin: 0.0,
            xmax: 1.0,
            ymin: 0.0,
            ymax: 2.0,
            periodic_x: true,
            periodic_y: false,
        };
        let (dx, dy) = d.min_image(0.9, 1.5);
        assert!((dx + 0.1).abs() < 1e-15 && dy == 1.5);
        let (mut x, mut y) = (1.25, 3.0);
        d.wrap(&mut x, &mut y);
        assert!((x - 0.25).abs() < 1e-15 && y == 3.0);
    }
}

/// Buffers of [`Particles::reorder_with`], one per element type.
#[derive(Debug, Clone, Default)]
pub struct ReorderScratch {
    inverse: Vec<u32>,
    f64s: Vec<f64>,
    kinds: Vec<Kind>,
    u32s: Vec<u32>,
}
