//! Surge front and residual column height of a collapsing water column (dam break), as
//! Martin & Moyce (1952, Phil. Trans. R. Soc. A 244, 312-324) measured them: the distance
//! z of the leading edge from the rear wall and the height of the column at that wall.
//!
//! Only particles of the fluid body count: a fluid particle counts when at least
//! [`MIN_NEIGHBOURS`] other fluid particles lie within the kernel support 2h of it, so a
//! splash particle or droplet thrown ahead of the surge does not move the front.

use crate::neighbours::CellGrid;
use crate::particles::{Kind, Particles, Periodicity};

/// Fluid neighbours (within 2h) a particle needs to count as part of the fluid body.
///
/// With h = 1.3 dx the support 2h = 2.6 dx holds, on a square lattice, about 20 others in
/// the bulk, 12 under a flat surface, 7 at a convex corner, 4 inside a sheet one
/// particle thick and 5 at the tip of a sheet two particles thick (the thin toe of the
/// surge along the bed). A lone particle has 0, a pair 1 each, a droplet of 4 at most
/// 3: with 4 needed, droplets of up to four particles never count, a sheet two particles
/// thick counts up to its tip, and a sheet one particle thick counts up to two spacings
/// behind its tip (whose particle has only 2 neighbours): the front of such a sheet is
/// then placed 2 dx short, the price of not following single particles.
pub const MIN_NEIGHBOURS: usize = 4;

/// For every particle, how many other fluid particles lie within `radius` of it (0 for
/// particles that are not fluid).
pub fn fluid_neighbour_counts(
    x: &[f64],
    y: &[f64],
    fluid: &[bool],
    radius: f64,
    period: &Periodicity,
) -> Vec<usize> {
    let idx: Vec<usize> = (0..x.len()).filter(|&i| fluid[i]).collect();
    let fx: Vec<f64> = idx.iter().map(|&i| x[i]).collect();
    let fy: Vec<f64> = idx.iter().map(|&i| y[i]).collect();
    let mut counts = vec![0; x.len()];
    if idx.is_empty() {
        return counts;
    }
    let grid = CellGrid::build(&fx, &fy, radius, period);
    let r2 = radius * radius;
    for (a, &i) in idx.iter().enumerate() {
        let mut n = 0;
        grid.for_each_near(fx[a], fy[a], |b| {
            let b = b as usize;
            if b != a {
                let (dx, dy) = period.min_image(fx[b] - fx[a], fy[b] - fy[a]);
                if dx * dx + dy * dy <= r2 {
                    n += 1;
                }
            }
        });
        counts[i] = n;
    }
    counts
}

/// Front position: the largest x of a particle with at least `min_neighbours` fluid
/// neighbours (`counts` from [`fluid_neighbour_counts`]), plus half a spacing `dx`:
/// a particle stands for the square of side dx around it, so the fluid's edge lies half
/// a spacing beyond the outermost centre (at t = 0 the front is then exactly the
/// column's width). None when no particle qualifies.
pub fn front_x(x: &[f64], counts: &[usize], min_neighbours: usize, dx: f64) -> Option<f64> {
    x.iter()
        .zip(counts)
        .filter(|&(_, &c)| c >= min_neighbours)
        .map(|(&xi, _)| xi)
        .reduce(f64::max)
        .map(|m| m + 0.5 * dx)
}

/// Column height at the wall x = `x_wall` (the fluid on the side x > x_wall): the largest
/// y of a qualifying particle in the strip x_wall < x < x_wall + `strip`, plus half a
/// spacing (as [`front_x`]). The strip of two spacings holds the first two particle
/// columns off the wall, where the surface meets the wall (its slope there is small, so
/// the strip's width biases the height little); None when the strip holds none.
pub fn column_height(
    x: &[f64],
    y: &[f64],
    counts: &[usize],
    min_neighbours: usize,
    x_wall: f64,
    strip: f64,
    dx: f64,
) -> Option<f64> {
    (0..x.len())
        .filter(|&i| counts[i] >= min_neighbours && x[i] > x_wall && x[i] < x_wall + strip)
        .map(|i| y[i])
        .reduce(f64::max)
        .map(|m| m + 0.5 * dx)
}

/// [`fluid_neighbour_counts`] of the fluid particles of `p` within the kernel support
/// 2h: what [`ColumnMeasures::of`] selects the fluid body by.
pub fn body_counts(p: &Particles, period: &Periodicity, h: f64) -> Vec<usize> {
    let fluid: Vec<bool> = p.kind.iter().map(|&k| k == Kind::Fluid).collect();
    fluid_neighbour_counts(&p.x, &p.y, &fluid, 2.0 * h, period)
}

/// Front and column height of a state, measured from the left wall at `x_wall`; the
/// height is measured above `y_bed`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColumnMeasures {
    /// Distance of the front from the wall.
    pub front: Option<f64>,
    /// Height of the column at the wall above the bed.
    pub height: Option<f64>,
}

impl ColumnMeasures {
    /// The measures from the [`body_counts`] of `p` (spacing `dx`).
    pub fn of(p: &Particles, counts: &[usize], dx: f64, x_wall: f64, y_bed: f64) -> Self {
        ColumnMeasures {
            front: front_x(&p.x, counts, MIN_NEIGHBOURS, dx).map(|f| f - x_wall),
            height: column_height(&p.x, &p.y, counts, MIN_NEIGHBOURS, x_wall, 2.0 * dx, dx)
                .map(|t| t - y_bed),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DX: f64 = 0.02;
    const H: f64 = 1.3 * DX;

    /// A block of nx by ny particles at spacing DX, the first centre at (x0, y0).
    fn block(nx: usize, ny: usize, x0: f64, y0: f64) -> (Vec<f64>, Vec<f64>) {
        let mut x = Vec::new();
        let mut y = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                x.push(x0 + i as f64 * DX);
                y.push(y0 + j as f64 * DX);
            }
        }
        (x, y)
    }

    fn counts(x: &[f64], y: &[f64]) -> Vec<usize> {
        fluid_neighbour_counts(x, y, &vec![true; x.len()], 2.0 * H, &Periodicity::none())
    }

    /// The column at rest (1 wide, 2 high, first centre half a spacing off the wall at
    /// x = 0 and the bed at y = 0): front 1 and height 2, to rounding.
    #[test]
    fn column_at_rest_has_its_width_and_height() {
        let (x, y) = block(50, 100, 0.5 * DX, 0.5 * DX);
        let c = counts(&x, &y);
        let f = front_x(&x, &c, MIN_NEIGHBOURS, DX).unwrap();
        let t = column_height(&x, &y, &c, MIN_NEIGHBOURS, 0.0, 2.0 * DX, DX).unwrap();
        assert!((f - 1.0).abs() < 1e-12, "{f}");
        assert!((t - 2.0).abs() < 1e-12, "{t}");
    }

    /// Neighbour counts on the lattice are those MIN_NEIGHBOURS' justification states:
    /// 20 in the bulk, 12 under a flat surface, 7 at a corner.
    #[test]
    fn lattice_counts_are_as_documented() {
        let (x, y) = block(20, 20, 0.0, 0.0);
        let c = counts(&x, &y);
        let at = |i: usize, j: usize| c[j * 20 + i];
        assert_eq!(at(10, 10), 20);
        assert_eq!(at(10, 19), 12);
        assert_eq!(at(19, 19), 7);
    }

    /// A lone splash particle, a pair and a droplet of four ahead of the surge do not move
    /// the front; a droplet of five in a plus shape (each particle has 4 neighbours)
    /// does.
    #[test]
    fn splash_ahead_of_the_front_is_ignored() {
        let (mut x, mut y) = block(60, 10, 0.5 * DX, 0.5 * DX);
        let body_front = 60.0 * DX;
        // Lone particle far ahead, a pair, a square droplet of four.
        let extra: [(f64, f64); 7] = [
            (2.0, 0.1),
            (1.6, 0.3),
            (1.6 + DX, 0.3),
            (1.8, 0.05),
            (1.8 + DX, 0.05),
            (1.8, 0.05 + DX),
            (1.8 + DX, 0.05 + DX),
        ];
        for (a, b) in extra {
            x.push(a);
            y.push(b);
        }
        let c = counts(&x, &y);
        let f = front_x(&x, &c, MIN_NEIGHBOURS, DX).unwrap();
        assert!((f - body_front).abs() < 1e-12, "{f}");
        // A plus-shaped droplet of five: each has four neighbours and counts.
        for (a, b) in [
            (2.5, 0.2),
            (2.5 + DX, 0.2),
            (2.5 - DX, 0.2),
            (2.5, 0.2 + DX),
            (2.5, 0.2 - DX),
        ] {
            x.push(a);
            y.push(b);
        }
        let c = counts(&x, &y);
        let f = front_x(&x, &c, MIN_NEIGHBOURS, DX).unwrap();
        assert!((f - (2.5 + 1.5 * DX)).abs() < 1e-12, "{f}");
    }

    /// A sheet two particles thick running ahead along the bed counts to its tip; a
    /// sheet one particle thick counts to two spacings behind its tip, as documented.
    #[test]
    fn thin_sheets_along_the_bed() {
        let (mut x, mut y) = block(30, 30, 0.5 * DX, 0.5 * DX);
        let (sx, sy) = block(40, 2, 30.5 * DX, 0.5 * DX);
        x.extend(&sx);
        y.extend(&sy);
        let c = counts(&x, &y);
        let f = front_x(&x, &c, MIN_NEIGHBOURS, DX).unwrap();
        assert!((f - 70.0 * DX).abs() < 1e-12, "two-particle sheet: {f}");

        let (mut x, mut y) = block(30, 30, 0.5 * DX, 0.5 * DX);
        let (sx, sy) = block(40, 1, 30.5 * DX, 0.5 * DX);
        x.extend(&sx);
        y.extend(&sy);
        let c = counts(&x, &y);
        let f = front_x(&x, &c, MIN_NEIGHBOURS, DX).unwrap();
        assert!((f - 68.0 * DX).abs() < 1e-12, "one-particle sheet: {f}");
    }

    /// The column height is read in the strip by the wall: a jet thrown up further out
    /// and a lone drop above the column by the wall do not count.
    #[test]
    fn column_height_ignores_drops_and_the_rest_of_the_surface() {
        // A residual column 1.2 high by the wall, a thin layer further out.
        let (mut x, mut y) = block(10, 60, 0.5 * DX, 0.5 * DX);
        let (lx, ly) = block(100, 5, 10.5 * DX, 0.5 * DX);
        x.extend(&lx);
        y.extend(&ly);
        // A tall jet of 3 x 100 particles at x ~ 1.5 (far outside the strip).
        let (jx, jy) = block(3, 100, 1.5, 5.5 * DX);
        x.extend(&jx);
        y.extend(&jy);
        // A lone drop in the strip above the column.
        x.push(0.5 * DX);
        y.push(1.8);
        let c = counts(&x, &y);
        let t = column_height(&x, &y, &c, MIN_NEIGHBOURS, 0.0, 2.0 * DX, DX).unwrap();
        assert!((t - 1.2).abs() < 1e-12, "{t}");
        // Without fluid in the strip there is no height.
        assert_eq!(
            column_height(&x, &y, &c, MIN_NEIGHBOURS, 5.0, 2.0 * DX, DX),
            None
        );
    }

    /// Non-fluid particles neither count as neighbours nor as the front.
    #[test]
    fn only_fluid_counts() {
        let (x, y) = block(10, 10, 0.0, 0.0);
        let mut fluid = vec![true; x.len()];
        // The outer column (i = 9) is wall.
        for j in 0..10 {
            fluid[j * 10 + 9] = false;
        }
        let c = fluid_neighbour_counts(&x, &y, &fluid, 2.0 * H, &Periodicity::none());
        assert!(c.iter().zip(&fluid).all(|(&n, &f)| f || n == 0));
        let f = front_x(&x, &c, MIN_NEIGHBOURS, DX).unwrap();
        assert!((f - 8.5 * DX).abs() < 1e-12, "{f}");
    }
}
