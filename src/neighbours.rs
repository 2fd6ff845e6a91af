//! Neighbour search (paper section 2.10): a uniform cell grid whose cell membership is
//! stored in compressed-row form (row = cell, entries = particles), particles reordered
//! in cell order so that neighbours are close in memory, and compressed-row neighbour
//! lists (row = particle, entries = neighbours within the pair support 2 h_ij).

use crate::kernel;
use crate::particles::{Particles, Periodicity, ReorderScratch};
use rayon::prelude::*;

/// One neighbour j of particle i: x_ij = x_j - x_i (minimum image) and the kernel
/// gradient factor F_ij, so that grad_i W_ij = F_ij x_ij (see `kernel`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pair {
    pub j: u32,
    pub dx: f64,
    pub dy: f64,
    pub f: f64,
}

impl Pair {
    #[inline]
    pub fn r2(&self) -> f64 {
        self.dx * self.dx + self.dy * self.dy
    }
}

/// Rows per block of [`NeighbourLists`] (a power of two: the block of row i is a shift).
const LIST_BLOCK_SHIFT: usize = 10;
const LIST_BLOCK: usize = 1 << LIST_BLOCK_SHIFT;

/// Neighbour lists in blocks of [`LIST_BLOCK`] rows, each block in compressed-row form
/// (`end[i]`: the end of row i in its block's pairs), so that one pass fills them in
/// parallel with nothing counted first. The pairs of a row are in cell scan order
/// (ascending index apart from periodic wrap). Self excluded.
#[derive(Debug, Clone, Default)]
pub struct NeighbourLists {
    /// End of each row within its block.
    end: Vec<u32>,
    blocks: Vec<Vec<Pair>>,
    /// Pairs in all blocks.
    total: usize,
    /// Smallest |x_ij|^2 of each block's pairs, and over all blocks (infinite without
    /// pairs): what the time step's shifting limit needs to know of the closest pair
    /// (`scheme::time_step::PairFloor`), kept while the pairs are made.
    block_min_r2: Vec<f64>,
    min_r2: f64,
}

impl NeighbourLists {
    #[inline]
    pub fn of(&self, i: usize) -> &[Pair] {
        let start = if i.is_multiple_of(LIST_BLOCK) {
            0
        } else {
            self.end[i - 1] as usize
        };
        &self.blocks[i >> LIST_BLOCK_SHIFT][start..self.end[i] as usize]
    }
    pub fn len(&self) -> usize {
        self.end.len()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Pairs over all rows.
    pub fn pair_count(&self) -> usize {
        self.total
    }
    /// Mean number of neighbours per particle.
    pub fn mean_count(&self) -> f64 {
        self.total as f64 / self.len().max(1) as f64
    }
    /// The smallest squared pair distance |x_ij|^2 over all rows (infinite without
    /// pairs), as computed from the pairs' (dx, dy).
    pub fn min_r2(&self) -> f64 {
        self.min_r2
    }
}

impl NeighbourLists {
    /// Refill these lists from one compressed-row array: row i's pairs are
    /// `row[i]..row[i + 1]`, pair k with neighbour `nbr[k]` and `pair[3k..3k + 3]` =
    /// (dx, dy, F) (the GPU's layout, `gpu::lists`), in that order.
    pub fn fill_from_csr(&mut self, row: &[u32], nbr: &[u32], pair: &[f64]) {
        let n = row.len().saturating_sub(1);
        self.end.resize(n, 0);
        self.blocks.resize_with(n.div_ceil(LIST_BLOCK), Vec::new);
        self.block_min_r2.resize(self.blocks.len(), f64::INFINITY);
        for (b, (pairs, min_r2)) in self
            .blocks
            .iter_mut()
            .zip(self.block_min_r2.iter_mut())
            .enumerate()
        {
            pairs.clear();
            *min_r2 = f64::INFINITY;
            for i in b * LIST_BLOCK..((b + 1) * LIST_BLOCK).min(n) {
                for k in row[i] as usize..row[i + 1] as usize {
                    let q = Pair {
                        j: nbr[k],
                        dx: pair[3 * k],
                        dy: pair[3 * k + 1],
                        f: pair[3 * k + 2],
                    };
                    *min_r2 = min_r2.min(q.r2());
                    pairs.push(q);
                }
                self.end[i] = pairs.len() as u32;
            }
        }
        self.total = nbr.len();
        self.min_r2 = self
            .block_min_r2
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
    }
}

/// The cell grid in compressed-row form: the particles of cell c are
/// `order[cell_start[c]..cell_start[c+1]]`.
#[derive(Debug, Clone, Default)]
pub struct CellGrid {
    pub x0: f64,
    pub y0: f64,
    pub cell_w: f64,
    pub cell_h: f64,
    pub nx: usize,
    pub ny: usize,
    pub periodic_x: bool,
    pub periodic_y: bool,
    pub cell_start: Vec<usize>,
    pub order: Vec<u32>,
    /// Scratch of `rebuild`: the cell of each point, the next free slot of each cell.
    cells: Vec<u32>,
    next: Vec<usize>,
}

impl CellGrid {
    /// Bin points into cells of at least `cell_size` (the largest pair support).
    /// Along a periodic axis the grid covers the period exactly, with at least 3 cells.
    pub fn build(x: &[f64], y: &[f64], cell_size: f64, period: &Periodicity) -> CellGrid {
        let mut g = CellGrid::default();
        g.rebuild(x, y, cell_size, period);
        g
    }

    /// As [`CellGrid::build`], into this grid's storage (no allocation once it has
    /// held as many points and cells).
    pub fn rebuild(&mut self, x: &[f64], y: &[f64], cell_size: f64, period: &Periodicity) {
        assert!(cell_size > 0.0 && cell_size.is_finite());
        let (x0, cell_w, nx) = axis(x, cell_size, period.periodic_x, period.xmin, period.xmax);
        let (y0, cell_h, ny) = axis(y, cell_size, period.periodic_y, period.ymin, period.ymax);
        let g = self;
        (g.x0, g.y0, g.cell_w, g.cell_h, g.nx, g.ny) = (x0, y0, cell_w, cell_h, nx, ny);
        (g.periodic_x, g.periodic_y) = (period.periodic_x, period.periodic_y);
        g.cell_start.clear();
        g.cell_start.resize(nx * ny + 1, 0);
        g.order.resize(x.len(), 0);
        // Counting sort by cell (stable): prefix sum of the counts gives the row pointer.
        let mut cells = std::mem::take(&mut g.cells);
        x.par_iter()
            .zip(y.par_iter())
            .map(|(&xi, &yi)| g.cell_of(xi, yi) as u32)
            .collect_into_vec(&mut cells);
        for &c in &cells {
            g.cell_start[c as usize + 1] += 1;
        }
        for c in 0..nx * ny {
            g.cell_start[c + 1] += g.cell_start[c];
        }
        let mut next = std::mem::take(&mut g.next);
        next.clone_from(&g.cell_start);
        for (i, &c) in cells.iter().enumerate() {
            g.order[next[c as usize]] = i as u32;
            next[c as usize] += 1;
        }
        (g.cells, g.next) = (cells, next);
    }

    #[inline]
    fn coords(&self, x: f64, y: f64) -> (usize, usize) {
        let cx = (((x - self.x0) / self.cell_w).floor() as isize).clamp(0, self.nx as isize - 1);
        let cy = (((y - self.y0) / self.cell_h).floor() as isize).clamp(0, self.ny as isize - 1);
        (cx as usize, cy as usize)
    }

    /// The cell of (x, y) along a periodic axis (clamped, as [`CellGrid::coords`]);
    /// along a bounded one the unclamped index, which may lie outside the grid.
    #[inline]
    fn near_coords(&self, x: f64, y: f64) -> (isize, isize) {
        let index = |v: f64, v0: f64, w: f64, n: usize, periodic: bool| {
            let c = ((v - v0) / w).floor() as isize;
            if periodic {
                c.clamp(0, n as isize - 1)
            } else {
                c
            }
        };
        (
            index(x, self.x0, self.cell_w, self.nx, self.periodic_x),
            index(y, self.y0, self.cell_h, self.ny, self.periodic_y),
        )
    }

    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> usize {
        let (cx, cy) = self.coords(x, y);
        cy * self.nx + cx
    }

    /// Call `visit(k)` for every point k in the 3x3 block of cells around (x, y).
    #[inline]
    /// A point outside the grid sees only the cells within one cell of it: nothing
    /// when it is further away (the shifting's ghost grid, queried from every fluid
    /// particle, covers a strip along the surface).
    pub fn for_each_near(&self, x: f64, y: f64, mut visit: impl FnMut(u32)) {
        let (cx, cy) = self.near_coords(x, y);
        for oy in -1isize..=1 {
            let Some(yy) = wrap_index(cy + oy, self.ny, self.periodic_y) else {
                continue;
            };
            for ox in -1isize..=1 {
                let Some(xx) = wrap_index(cx + ox, self.nx, self.periodic_x) else {
                    continue;
                };
                let c = yy * self.nx + xx;
                for &k in &self.order[self.cell_start[c]..self.cell_start[c + 1]] {
                    visit(k);
                }
            }
        }
    }
}

fn axis(v: &[f64], cell: f64, periodic: bool, lo: f64, hi: f64) -> (f64, f64, usize) {
    if periodic {
        let l = hi - lo;
        let n = (l / cell).floor() as usize;
        assert!(
            n >= 3,
            "periodic length {l} holds fewer than 3 cells of the kernel support {cell}"
        );
        (lo, l / n as f64, n)
    } else {
        let (mn, mx) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        if !mn.is_finite() {
            return (0.0, cell, 1);
        }
        let n = (((mx - mn) / cell).floor() as usize + 1).max(1);
        (mn, cell, n)
    }
}

#[inline]
fn wrap_index(c: isize, n: usize, periodic: bool) -> Option<usize> {
    if c >= 0 && (c as usize) < n {
        Some(c as usize)
    } else if periodic {
        Some(c.rem_euclid(n as isize) as usize)
    } else {
        None
    }
}

/// Largest pair support 2 h_max: the cell size.
pub fn max_support(h: &[f64]) -> f64 {
    kernel::SUPPORT * h.iter().cloned().fold(0.0, f64::max)
}

/// Reorder the particles in cell order (paper section 2.10, "particle re-ordering") and
/// return the grid, whose `order` is then the identity.
pub fn sort_into_cells(p: &mut Particles, period: &Periodicity) -> CellGrid {
    let mut grid = CellGrid::default();
    sort_into_cells_in(p, period, &mut grid, &mut ReorderScratch::default());
    grid
}

/// Reorder `p` in cell order and build its neighbour lists: the neighbourhood of a
/// particle set at rest, for `isph verify` and the operator tests.
pub fn sorted_lists(p: &mut Particles, period: &Periodicity) -> NeighbourLists {
    let grid = sort_into_cells(p, period);
    let mut lists = NeighbourLists::default();
    build_lists(p, &grid, period, &mut lists);
    lists
}

/// As [`sort_into_cells`], into `grid`, permuting with the buffers of `scratch`.
pub fn sort_into_cells_in(
    p: &mut Particles,
    period: &Periodicity,
    grid: &mut CellGrid,
    scratch: &mut ReorderScratch,
) {
    grid.rebuild(&p.x, &p.y, max_support(&p.h), period);
    p.reorder_with(&grid.order, scratch);
    for (k, o) in grid.order.iter_mut().enumerate() {
        *o = k as u32;
    }
}

/// Build the compressed-row neighbour lists of `p` (already binned in `grid`):
/// j is a neighbour of i when |x_ij| < 2 h_ij, h_ij = (h_i + h_j)/2. One pass, each
/// block of rows into its own storage (which only grows in the first steps).
pub fn build_lists(
    p: &Particles,
    grid: &CellGrid,
    period: &Periodicity,
    lists: &mut NeighbourLists,
) {
    let n = p.len();
    let visit_pairs = |i: usize, out: &mut Vec<Pair>, min_r2: &mut f64| {
        let (xi, yi, hi) = (p.x[i], p.y[i], p.h[i]);
        grid.for_each_near(xi, yi, |k| {
            let j = k as usize;
            if j == i {
                return;
            }
            let (dx, dy) = period.min_image(p.x[j] - xi, p.y[j] - yi);
            let hij = kernel::pair_h(hi, p.h[j]);
            let r2 = dx * dx + dy * dy;
            let s = kernel::SUPPORT * hij;
            if r2 < s * s {
                *min_r2 = min_r2.min(r2);
                out.push(Pair {
                    j: k,
                    dx,
                    dy,
                    f: kernel::f(r2.sqrt(), hij),
                });
            }
        });
    };
    lists.end.resize(n, 0);
    lists.blocks.resize_with(n.div_ceil(LIST_BLOCK), Vec::new);
    lists.block_min_r2.resize(lists.blocks.len(), f64::INFINITY);
    lists
        .end
        .par_chunks_mut(LIST_BLOCK)
        .zip(lists.blocks.par_iter_mut())
        .zip(lists.block_min_r2.par_iter_mut())
        .enumerate()
        .for_each(|(b, ((end, pairs), min_r2))| {
            pairs.clear();
            *min_r2 = f64::INFINITY;
            for (k, e) in end.iter_mut().enumerate() {
                visit_pairs(b * LIST_BLOCK + k, pairs, min_r2);
                // At most LIST_BLOCK rows of tens of pairs: far below 2^32.
                *e = pairs.len() as u32;
            }
        });
    lists.total = lists.blocks.iter().map(Vec::len).sum();
    lists.min_r2 = lists
        .block_min_r2
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::Kind;
    use proptest::prelude::*;

    /// Checks: a query from outside a bounded grid (the shifting's ghost strip seen
    /// from the bulk) finds every point within one cell size, as brute force does, and
    /// visits nothing once it is two cells or more beyond the grid.
    #[test]
    fn queries_from_outside_the_grid() {
        let period = Periodicity::none();
        let (x, y): (Vec<f64>, Vec<f64>) = (0..200)
            .map(|k| (0.05 * (k % 40) as f64, 1.0 + 0.07 * (k / 40) as f64))
            .unzip();
        let cell = 0.26;
        let g = CellGrid::build(&x, &y, cell, &period);
        for (qx, qy) in [
            (0.5, 0.9),
            (-0.2, 1.1),
            (2.1, 1.5),
            (1.0, 0.5),
            (0.3, 0.2),
            (5.0, 1.2),
        ] {
            let mut seen = Vec::new();
            g.for_each_near(qx, qy, |k| seen.push(k as usize));
            for k in 0..x.len() {
                if (x[k] - qx).hypot(y[k] - qy) < cell {
                    assert!(seen.contains(&k), "({qx}, {qy}) misses point {k}");
                }
            }
            let beyond = (qy < 1.0 - 2.0 * cell) || (qx > 1.95 + 2.0 * cell);
            if beyond {
                assert!(seen.is_empty(), "({qx}, {qy}) visits {} points", seen.len());
            }
        }
    }

    /// A grid rebuilt in used storage (more points and cells, then fewer) equals a
    /// freshly built one.
    #[test]
    fn rebuild_in_used_storage_equals_build() {
        let period = Periodicity::none();
        let pts = |n: usize, scale: f64| -> (Vec<f64>, Vec<f64>) {
            let x = (0..n).map(|k| (k * 7 % 13) as f64 * scale).collect();
            let y = (0..n).map(|k| (k * 5 % 11) as f64 * scale).collect();
            (x, y)
        };
        let mut g = CellGrid::default();
        for (n, scale) in [(300, 0.5), (40, 0.2), (300, 0.5)] {
            let (x, y) = pts(n, scale);
            g.rebuild(&x, &y, 1.0, &period);
            let f = CellGrid::build(&x, &y, 1.0, &period);
            assert_eq!((g.nx, g.ny, g.x0, g.y0), (f.nx, f.ny, f.x0, f.y0));
            assert_eq!((&g.cell_start, &g.order), (&f.cell_start, &f.order));
        }
    }

    fn brute(p: &Particles, period: &Periodicity, i: usize) -> Vec<u32> {
        let mut v: Vec<u32> = (0..p.len())
            .filter(|&j| {
                if j == i {
                    return false;
                }
                let (dx, dy) = period.min_image(p.x[j] - p.x[i], p.y[j] - p.y[i]);
                let s = kernel::SUPPORT * kernel::pair_h(p.h[i], p.h[j]);
                dx * dx + dy * dy < s * s
            })
            .map(|j| j as u32)
            .collect();
        v.sort();
        v
    }

    fn check(pts: Vec<(f64, f64, f64)>, period: Periodicity) {
        let mut p = Particles::default();
        for (x, y, h) in pts {
            p.push(Kind::Fluid, x, y, 1.0, h);
        }
        let ids_before: Vec<(u32, f64)> = p.id.iter().cloned().zip(p.x.iter().cloned()).collect();
        let grid = sort_into_cells(&mut p, &period);
        // Reordering is a permutation: every particle still there with its data.
        let mut after: Vec<(u32, f64)> = p.id.iter().cloned().zip(p.x.iter().cloned()).collect();
        after.sort_by_key(|a| a.0);
        assert_eq!(after, ids_before);
        // Cell order: cell index is non-decreasing along the arrays.
        let cells: Vec<usize> = (0..p.len()).map(|i| grid.cell_of(p.x[i], p.y[i])).collect();
        assert!(cells.windows(2).all(|w| w[0] <= w[1]));
        let mut lists = NeighbourLists::default();
        build_lists(&p, &grid, &period, &mut lists);
        let mut min_r2 = f64::INFINITY;
        for i in 0..p.len() {
            let mut got: Vec<u32> = lists.of(i).iter().map(|q| q.j).collect();
            got.sort();
            assert_eq!(got, brute(&p, &period, i), "particle {i}");
            for q in lists.of(i) {
                let (dx, dy) =
                    period.min_image(p.x[q.j as usize] - p.x[i], p.y[q.j as usize] - p.y[i]);
                assert!((q.dx - dx).abs() < 1e-12 && (q.dy - dy).abs() < 1e-12);
                min_r2 = min_r2.min(q.r2());
            }
        }
        // The closest pair is the pairs' own minimum, bit for bit.
        assert_eq!(lists.min_r2(), min_r2);
    }

    /// `n` fluid particles scattered over 6 x 4 (a low-discrepancy pattern) with three
    /// smoothing lengths.
    fn scattered(n: usize) -> Particles {
        let mut p = Particles::default();
        for k in 0..n {
            let (x, y) = (
                (k as f64 * 0.618).fract() * 6.0,
                (k as f64 * 0.414).fract() * 4.0,
            );
            p.push(Kind::Fluid, x, y, 0.01, 0.08 + 0.02 * (k % 3) as f64);
        }
        p
    }

    /// Checks: lists over several blocks of rows (and rebuilt into used storage with
    /// fewer rows) hold exactly the brute-force neighbours of every particle, rows
    /// starting at a block boundary included.
    #[test]
    fn lists_over_several_blocks_match_brute_force() {
        let period = Periodicity::none();
        let mut lists = NeighbourLists::default();
        for n in [3 * LIST_BLOCK + 17, LIST_BLOCK + 1] {
            let mut p = scattered(n);
            let grid = sort_into_cells(&mut p, &period);
            build_lists(&p, &grid, &period, &mut lists);
            assert_eq!(lists.len(), n);
            let mut total = 0;
            for i in 0..n {
                let mut got: Vec<u32> = lists.of(i).iter().map(|q| q.j).collect();
                got.sort_unstable();
                assert_eq!(got, brute(&p, &period, i), "row {i} of {n}");
                total += got.len();
            }
            assert_eq!(lists.pair_count(), total);
            // Over every block (the storage held more blocks before the second size).
            let min_r2 = (0..n)
                .flat_map(|i| lists.of(i).iter().map(Pair::r2))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(lists.min_r2(), min_r2, "{n} rows");
        }
    }

    /// `fill_from_csr` of a list's own flattening gives it back exactly (over several
    /// blocks, into storage that held a larger list).
    #[test]
    fn fill_from_csr_round_trips() {
        let period = Periodicity::none();
        let mut refilled = NeighbourLists::default();
        for n in [3 * LIST_BLOCK + 17, LIST_BLOCK + 1] {
            let mut p = scattered(n);
            let lists = sorted_lists(&mut p, &period);
            let (mut row, mut nbr, mut pair) = (vec![0u32], Vec::new(), Vec::new());
            for i in 0..n {
                for q in lists.of(i) {
                    nbr.push(q.j);
                    pair.extend([q.dx, q.dy, q.f]);
                }
                row.push(nbr.len() as u32);
            }
            refilled.fill_from_csr(&row, &nbr, &pair);
            assert_eq!(refilled.len(), n);
            assert_eq!(refilled.pair_count(), lists.pair_count());
            assert_eq!(refilled.min_r2(), lists.min_r2());
            for i in 0..n {
                assert_eq!(refilled.of(i), lists.of(i), "row {i} of {n}");
            }
        }
    }

    proptest! {
        /// Cell-grid lists equal brute force on random sets with mixed h (factor 3 range).
        #[test]
        fn lists_match_brute_force(pts in prop::collection::vec((0.0..3.0f64, 0.0..2.0f64, 0.05..0.15f64), 1..300)) {
            check(pts, Periodicity::none());
        }

        /// Same with both axes periodic: pairs across the seams are found once, with the
        /// minimum-image separation.
        #[test]
        fn periodic_lists_match_brute_force(pts in prop::collection::vec((0.0..3.0f64, 0.0..2.0f64, 0.05..0.15f64), 1..300)) {
            let period = Periodicity { xmin: 0.0, xmax: 3.0, ymin: 0.0, ymax: 2.0, periodic_x: true, periodic_y: true };
            check(pts, period);
        }
    }
}
