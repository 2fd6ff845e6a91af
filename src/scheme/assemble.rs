//! Parallel assembly of a CSR matrix from per-row entry lists (paper section 2.10:
//! count entries per row, prefix-sum into the row pointer, fill). Rows are built in
//! blocks; each block sorts and merges its rows' (column, value) entries, so duplicate
//! columns (a dummy summed into its boundary particle's column) are added together.

use crate::linalg::CsrMatrix;
use rayon::prelude::*;

const BLOCK: usize = 2048;

/// The per-block entry lists of [`assemble_into`], kept between assemblies so that a
/// matrix of no more entries than before is assembled without allocating.
#[derive(Debug, Default)]
pub struct Assembly {
    blocks: Vec<Block>,
}

#[derive(Debug, Default)]
struct Block {
    counts: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
    /// Entries of the row being built.
    scratch: Vec<(u32, f64)>,
}

/// Build an n x n CSR matrix. `row(i, entries)` pushes (column, value) pairs of row i
/// (any order, duplicates allowed); the diagonal must be among them.
pub fn assemble<F>(n: usize, row: F) -> CsrMatrix
where
    F: Fn(usize, &mut Vec<(u32, f64)>) + Sync,
{
    let mut a = CsrMatrix::default();
    assemble_into(n, row, &mut a, &mut Assembly::default());
    a
}

/// As [`assemble`], into the storage of `a`, with the block lists of `work`.
pub fn assemble_into<F>(n: usize, row: F, a: &mut CsrMatrix, work: &mut Assembly)
where
    F: Fn(usize, &mut Vec<(u32, f64)>) + Sync,
{
    work.blocks.resize_with(n.div_ceil(BLOCK), Block::default);
    work.blocks.par_iter_mut().enumerate().for_each(|(b, blk)| {
        let (s, e) = (b * BLOCK, ((b + 1) * BLOCK).min(n));
        let Block {
            counts,
            cols,
            vals,
            scratch,
        } = blk;
        counts.clear();
        cols.clear();
        vals.clear();
        for i in s..e {
            scratch.clear();
            row(i, scratch);
            scratch.sort_unstable_by_key(|a| a.0);
            let before = cols.len();
            for &(c, v) in scratch.iter() {
                if cols.len() > before && *cols.last().unwrap() == c {
                    *vals.last_mut().unwrap() += v;
                } else {
                    cols.push(c);
                    vals.push(v);
                }
            }
            counts.push(cols.len() - before);
        }
    });
    let mut row_ptr = std::mem::take(&mut a.row_ptr);
    let mut col_idx = std::mem::take(&mut a.col_idx);
    let mut values = std::mem::take(&mut a.values);
    row_ptr.clear();
    col_idx.clear();
    values.clear();
    row_ptr.push(0);
    for blk in &work.blocks {
        for &c in &blk.counts {
            row_ptr.push(row_ptr.last().unwrap() + c);
        }
        col_idx.extend_from_slice(&blk.cols);
        values.extend_from_slice(&blk.vals);
    }
    *a = CsrMatrix::new(n, row_ptr, col_idx, values);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Assembling into used storage (a larger matrix, then a smaller one) gives the
    /// matrix a fresh assembly gives.
    #[test]
    fn assemble_into_used_storage_equals_assemble() {
        let row = |n: usize| {
            move |i: usize, e: &mut Vec<(u32, f64)>| {
                e.push((((i + 3) % n) as u32, 1.0 + i as f64));
                e.push((i as u32, 4.0));
                e.push((((i + 3) % n) as u32, 0.25));
            }
        };
        let (mut a, mut work) = (CsrMatrix::default(), Assembly::default());
        for n in [5000, 300, 4100] {
            assemble_into(n, row(n), &mut a, &mut work);
            assert_eq!(a, assemble(n, row(n)), "n = {n}");
        }
    }

    /// Duplicates are summed, columns sorted, and the result equals the dense sum.
    #[test]
    fn duplicates_are_summed_and_sorted() {
        let n = 5000;
        let a = assemble(n, |i, e| {
            e.push(((i + 1) as u32 % n as u32, 1.0));
            e.push((i as u32, 2.0));
            e.push(((i + 1) as u32 % n as u32, 0.5));
        });
        for i in 0..n {
            let cols = &a.col_idx[a.row_ptr[i]..a.row_ptr[i + 1]];
            let vals = &a.values[a.row_ptr[i]..a.row_ptr[i + 1]];
            assert!(cols.windows(2).all(|w| w[0] < w[1]));
            let k = cols
                .iter()
                .position(|&c| c as usize == (i + 1) % n)
                .unwrap();
            assert_eq!(vals[k], 1.5);
            let d = cols.iter().position(|&c| c as usize == i).unwrap();
            assert_eq!(vals[d], 2.0);
        }
    }
}
