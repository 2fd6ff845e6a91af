//! Free-surface elevation at given x (the probes of `[output] surface_probes`, written to
//! `surface.csv`; issue 11 item 6, the signal whose spectral peak the paper's Fig. 28
//! calls f_xi).
//!
//! **Definition.** The surface height at x is the highest y on the vertical line through
//! x where the water fraction
//!
//! ```text
//! phi(x, y) = sum_j W(|x - x_j|, h_j) V_j        (over the water particles j)
//! ```
//!
//! is 1/2. phi is the Shepard denominator of eq. (31)'s normalised kernel sum: 1 inside
//! the water (to the lattice's quadrature error), 0 in the air, and, since W is radially
//! symmetric with unit integral, exactly 1/2 on the edge of a uniform half-plane of water,
//! which for particles on a lattice of spacing dx (cell centres) is the line dx/2 above
//! the top row: the still-water level of the case, not the top row's height.
//!
//! Why this and not "the highest free-surface particle within +-dx of x": a particle
//! height jumps by up to a spacing when particles enter or leave the band (noise at the
//! sampling frequency, and a bias of about dx/2 below the surface); it depends on the
//! free-surface detection; and a single detached droplet would be read as the surface.
//! phi is smooth (W is C2) in x, y and in time as particles move, needs no detection,
//! and one particle alone reaches at most W(0, h) V = 7 / (4 pi 1.3^2) = 0.33 < 1/2 at
//! h = 1.3 dx, so an isolated droplet or a spray particle does not register. Where the
//! surface overturns the probe reads the top of the crest (the highest crossing).
//!
//! Water particles are every kind but walls and their dummies (fluid, inlet and outlet
//! particles: they carry water up to the open boundaries), with their own h and V, so
//! refinement zones need nothing special.
//!
//! The elevation is written as the height y in the case's coordinates (the bed, or
//! whatever the case puts at y = 0, is the datum); a reader subtracts the still-water
//! level. A probe with no water under it reads NaN.

use crate::kernel;
use crate::particles::{Kind, Particles, Periodicity};

/// The water fraction at which the surface lies (see the module docs).
pub const SURFACE_FRACTION: f64 = 0.5;

/// Coarse scan step down the probe line, in units of the smallest h of the particles near
/// it. phi changes over one h from 1 to 0 across the surface, so at h/4 no crossing of a
/// surface layer (at least one spacing, 0.77 h, thick) is stepped over.
const SCAN_STEP: f64 = 0.25;

/// Bisection steps after the scan brackets the crossing: the bracket (h/4) shrinks by
/// 2^-40, below rounding for any h of a case.
const BISECTIONS: usize = 40;

/// Whether particle kind `k` is water for the probes.
fn is_water(k: Kind) -> bool {
    !matches!(k, Kind::Wall | Kind::WallDummy)
}

/// The water particles that can reach the line x: (dy origin-free y, h, V) and their x
/// offset, sorted by y. Reach is the particle's own support 2 h_j.
struct Band {
    /// (y_j, |x_j - x|, h_j, V_j), sorted by y_j.
    rows: Vec<[f64; 4]>,
    /// Largest support 2 h_j in the band.
    reach: f64,
    /// Smallest h_j in the band.
    h_min: f64,
}

impl Band {
    fn empty() -> Band {
        Band {
            rows: Vec::new(),
            reach: 0.0,
            h_min: f64::INFINITY,
        }
    }

    /// The bands of every probe in `probes`, in one pass over the particles (a case reads
    /// tens of probes every step).
    fn all(p: &Particles, period: &Periodicity, probes: &[f64]) -> Vec<Band> {
        let mut bands: Vec<Band> = probes.iter().map(|_| Band::empty()).collect();
        // Probes by x, so that each particle visits only those within its support (all
        // of them across a periodic seam).
        let mut order: Vec<usize> = (0..probes.len()).collect();
        order.sort_by(|&a, &b| probes[a].total_cmp(&probes[b]));
        let sorted: Vec<f64> = order.iter().map(|&k| probes[k]).collect();
        for i in 0..p.len() {
            if !is_water(p.kind[i]) || !p.y[i].is_finite() || !p.x[i].is_finite() {
                continue;
            }
            let s = kernel::SUPPORT * p.h[i];
            let range = if period.periodic_x {
                0..sorted.len()
            } else {
                sorted.partition_point(|&x| x <= p.x[i] - s)
                    ..sorted.partition_point(|&x| x < p.x[i] + s)
            };
            for k in range {
                let (dx, _) = period.min_image(p.x[i] - sorted[k], 0.0);
                if dx.abs() < s {
                    let band = &mut bands[order[k]];
                    band.rows.push([p.y[i], dx.abs(), p.h[i], p.vol[i]]);
                    band.reach = band.reach.max(s);
                    band.h_min = band.h_min.min(p.h[i]);
                }
            }
        }
        for band in &mut bands {
            band.rows.sort_unstable_by(|a, b| a[0].total_cmp(&b[0]));
        }
        bands
    }

    /// phi at height y on the line.
    fn phi(&self, y: f64) -> f64 {
        let lo = self.rows.partition_point(|r| r[0] <= y - self.reach);
        let hi = self.rows.partition_point(|r| r[0] < y + self.reach);
        self.rows[lo..hi]
            .iter()
            .map(|&[yj, ax, h, v]| {
                let dy = yj - y;
                kernel::w((ax * ax + dy * dy).sqrt(), h) * v
            })
            .sum()
    }
}

/// The surface height at x (see the module docs); NaN when no water reaches the line.
pub fn surface_height(p: &Particles, period: &Periodicity, x: f64) -> f64 {
    surface_heights(p, period, &[x])[0]
}

/// The surface height at each probe x.
pub fn surface_heights(p: &Particles, period: &Periodicity, probes: &[f64]) -> Vec<f64> {
    Band::all(p, period, probes).iter().map(height_on).collect()
}

/// The surface height on the line of `band`.
fn height_on(band: &Band) -> f64 {
    let (Some(first), Some(last)) = (band.rows.first(), band.rows.last()) else {
        return f64::NAN;
    };
    let step = SCAN_STEP * band.h_min;
    // From above the highest particle's support down to below the lowest one's.
    let (top, bottom) = (last[0] + band.reach, first[0] - band.reach);
    let mut upper = top;
    while upper > bottom {
        let lower = upper - step;
        if band.phi(lower) >= SURFACE_FRACTION {
            let (mut a, mut b) = (lower, upper);
            for _ in 0..BISECTIONS {
                let m = 0.5 * (a + b);
                if band.phi(m) >= SURFACE_FRACTION {
                    a = m;
                } else {
                    b = m;
                }
            }
            return 0.5 * (a + b);
        }
        upper = lower;
    }
    f64::NAN
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Water on a lattice of spacing dx filling [0, 4] x [0, depth] (cell centres), with
    /// `h_over_dx`.
    fn block(dx: f64, depth: f64, h_over_dx: f64, wave: impl Fn(f64) -> f64) -> Particles {
        let mut p = Particles::default();
        let nx = (4.0 / dx).round() as usize;
        for i in 0..nx {
            let x = (i as f64 + 0.5) * dx;
            let top = depth + wave(x);
            let ny = (top / dx).round() as usize;
            // Stretch the column so that its cells end at `top`.
            let dy = top / ny as f64;
            for k in 0..ny {
                p.push(
                    Kind::Fluid,
                    x,
                    (k as f64 + 0.5) * dy,
                    dx * dy,
                    h_over_dx * dx,
                );
            }
        }
        p
    }

    /// A flat lattice surface: the height is the still-water level (dx/2 above the top
    /// row), not the top row. The tolerance, 1% of dx, is the quadrature error of the
    /// lattice sum of W next to an edge at h = 1.3 dx (measured 0.13-0.54% of dx here);
    /// the top row's own height is 50% of dx below and would fail it.
    #[test]
    fn flat_surface_is_the_still_water_level() {
        let none = Periodicity::none();
        for dx in [0.1, 0.05] {
            let p = block(dx, 1.0, 1.3, |_| 0.0);
            for x in [1.0, 1.37, 2.5] {
                let eta = surface_height(&p, &none, x);
                assert!((eta - 1.0).abs() < 0.01 * dx, "dx {dx}, x {x}: {eta}");
            }
        }
    }

    /// A gentle wave (amplitude 0.05, wavelength 2) is followed: the error falls with dx
    /// (smoothing over the support, O(h^2 eta''), and the edge quadrature error, 0.5% of
    /// dx) and is below 1% of the amplitude at dx 0.02 (eta'' = 0.05 pi^2 = 0.49, h =
    /// 0.026, so h^2 eta'' / 2 = 1.7e-4, 0.33% of the amplitude; measured 1.6e-4).
    #[test]
    fn a_wave_is_followed() {
        let none = Periodicity::none();
        let wave = |x: f64| 0.05 * (std::f64::consts::PI * x).cos();
        let mut errs = Vec::new();
        for dx in [0.04, 0.02] {
            let p = block(dx, 1.0, 1.3, wave);
            let err = [0.9, 1.5, 2.0, 2.6]
                .iter()
                .map(|&x| (surface_height(&p, &none, x) - 1.0 - wave(x)).abs())
                .fold(0.0, f64::max);
            errs.push(err);
        }
        assert!(errs[1] < 0.01 * 0.05, "{errs:?}");
        assert!(errs[1] < errs[0], "{errs:?}");
    }

    /// A lone droplet above the surface does not register; walls (a bed and a lid of
    /// wall particles above the water) are not water; no water under the probe is NaN.
    #[test]
    fn droplets_walls_and_dry_lines() {
        let none = Periodicity::none();
        let dx = 0.05;
        let mut p = block(dx, 1.0, 1.3, |_| 0.0);
        p.push(Kind::Fluid, 2.0, 1.4, dx * dx, 1.3 * dx);
        for k in 0..80 {
            p.push(Kind::Wall, k as f64 * dx, 1.8, dx * dx, 1.3 * dx);
            p.push(Kind::WallDummy, k as f64 * dx, 1.85, dx * dx, 1.3 * dx);
        }
        let eta = surface_height(&p, &none, 2.0);
        assert!((eta - 1.0).abs() < 0.01 * dx, "{eta}");
        assert!(surface_height(&p, &none, 7.0).is_nan());
        assert!(surface_height(&Particles::default(), &none, 1.0).is_nan());
        // Probes in any order read what each reads alone (the one-pass banding).
        let probes = [3.1, 2.0, 7.0, 0.4, 2.05];
        let all = surface_heights(&p, &none, &probes);
        for (&x, &h) in probes.iter().zip(&all) {
            let one = surface_height(&p, &none, x);
            assert!(
                h == one || (h.is_nan() && one.is_nan()),
                "{x}: {h} against {one}"
            );
        }
    }
}
