//! Wall rows at a contact line (section 2.3 with the free-surface condition of 2.4):
//! the wall may push the fluid off but not pull it.
//!
//! A wall boundary particle solves the pressure equation (section 2.3). Where all the
//! fluid it sees is free-surface fluid (p = 0: the toe of a front sliding along the bed,
//! a film or a stranded particle on a wall), its row is the only pressure unknown
//! between that fluid and the wall, and its pressure is the only force that keeps the
//! fluid out of the wall. Its source is the divergence of the fluid moving past it; where
//! the fluid moves away the row answers with suction (issue 8: -0.04 to -0.97 under the
//! dam-break toe and under a particle on the left wall, which both were pulled into the
//! wall and left the domain). In the continuum such a wall point is on the free surface
//! itself: the fluid next to it is at the ambient pressure, so there is no fluid
//! interior that could carry a tension to the wall, and the fluid leaves the wall
//! instead (the contact line moves). The wall point's pressure is bounded below by the
//! ambient pressure plus the static head from the surface to it, the value the Neumann
//! condition dp/dn = rho g . n of section 2.3 gives it in a fluid at rest:
//!   p_b >= p_s = rho g . (x_b - x_j),  x_j the nearest free-surface neighbour (p_j = 0).
//! (Above the surface level p_s < 0: a tank at rest keeps its hydrostatic wall values;
//! under a sheet on the bed p_s > 0.) The wall point obeys the unilateral (Signorini)
//! contact condition
//!   p_b >= p_s,  the pressure equation where p_b > p_s,  p_b = p_s where the fluid
//!   separates,
//! which is the static surface condition on the part that separates and the pressure
//! equation on the part that is pressed. Walls that see interior fluid keep their
//! pressure equation whatever its sign (suction below a body is physical there).
//!
//! Solved by the primal active-set method (Hintermüller, Ito & Kunisch 2002) on the
//! assembled system: rows whose new pressure comes out below p_s become Dirichlet rows
//! p^{n+1} = p_s (dp = p_s - p^n) and the system is solved again, until no contact wall
//! is below its bound. Each pass only adds rows, so it ends after at most as many passes as
//! there are contact walls (in practice one or two).

use crate::linalg::CsrMatrix;
use crate::neighbours::{NeighbourLists, Pair};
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
fn make_identity_row(a: &mut CsrMatrix, i: usize) {
    for k in a.row_ptr[i]..a.row_ptr[i + 1] {
        a.values[k] = if a.col_idx[k] as usize == i { 1.0 } else { 0.0 };
    }
}

/// Enforce p^{n+1} = p_now + dp >= p_s on the `candidates` rows (index, p_s) of the solved system
/// a dp = rhs by the active-set passes described in the module doc. `solve(a, rhs, dp)`
/// re-solves in place (dp holds the previous solution as the initial guess). Returns
/// how many rows were made Dirichlet and the summed result of the re-solves. `fixed` is
/// scratch (reused storage).
pub fn unilateral_walls<S, E>(
    a: &mut CsrMatrix,
    rhs: &mut [f64],
    dp: &mut [f64],
    p_now: &[f64],
    candidates: &[(usize, f64)],
    fixed: &mut Vec<bool>,
    mut solve: S,
) -> Result<(usize, usize), E>
where
    S: FnMut(&CsrMatrix, &[f64], &mut [f64]) -> Result<usize, E>,
{
    fixed.clear();
    fixed.resize(candidates.len(), false);
    let (mut n_fixed, mut iterations) = (0, 0);
    loop {
        let mut added = false;
        for (k, &(i, ps)) in candidates.iter().enumerate() {
            if !fixed[k] && p_now[i] + dp[i] < ps {
                fixed[k] = true;
                added = true;
                n_fixed += 1;
                make_identity_row(a, i);
                rhs[i] = ps - p_now[i];
            }
        }
        if !added {
            return Ok((n_fixed, iterations));
        }
        iterations += solve(a, rhs, dp)?;
        // The Krylov solve meets the identity rows only to its tolerance: hold them exact.
        for (k, &(i, ps)) in candidates.iter().enumerate() {
            if fixed[k] {
                dp[i] = ps - p_now[i];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1D chain: node 0 is a contact wall, nodes 1..n interior fluid, node n+1 the free
    /// surface (dp = 0, column dropped). -lap dp = s with a source that pulls at the
    /// wall (fluid leaving it). Without the condition the wall pressure is negative;
    /// with it the wall is at p = 0 exactly and the rest solves the Dirichlet problem.
    #[test]
    fn contact_wall_never_pulls_and_the_rest_is_the_dirichlet_solution() {
        let n = 6; // unknowns 0..n (0 = wall)
        let mut row_ptr = vec![0];
        let (mut col, mut val) = (vec![], vec![]);
        for i in 0..n {
            if i > 0 {
                col.push((i - 1) as u32);
                val.push(-1.0);
            }
            col.push(i as u32);
            val.push(if i == 0 { 1.0 } else { 2.0 });
            if i + 1 < n {
                col.push((i + 1) as u32);
                val.push(-1.0);
            }
            row_ptr.push(col.len());
        }
        let mut a = CsrMatrix::new(n, row_ptr, col, val);
        let dense = |a: &CsrMatrix| {
            let mut m = vec![vec![0.0; n]; n];
            for i in 0..n {
                for k in a.row_ptr[i]..a.row_ptr[i + 1] {
                    m[i][a.col_idx[k] as usize] = a.values[k];
                }
            }
            m
        };
        // Gaussian elimination (tiny, well conditioned).
        let gauss = |a: &CsrMatrix, b: &[f64], x: &mut [f64]| -> Result<usize, ()> {
            let mut m = dense(a);
            let mut r = b.to_vec();
            for c in 0..n {
                for k in c + 1..n {
                    let f = m[k][c] / m[c][c];
                    for j in c..n {
                        m[k][j] -= f * m[c][j];
                    }
                    r[k] -= f * r[c];
                }
            }
            for c in (0..n).rev() {
                let s: f64 = (c + 1..n).map(|j| m[c][j] * x[j]).sum();
                x[c] = (r[c] - s) / m[c][c];
            }
            Ok(1)
        };
        let p_now = vec![0.0; n];
        // Suction at the wall row: the fluid beside it moves away.
        let mut rhs = vec![0.0; n];
        rhs[0] = -1.0;
        rhs[2] = 0.1;
        let mut dp = vec![0.0; n];
        gauss(&a, &rhs, &mut dp).unwrap();
        assert!(dp[0] < -0.1, "the plain system pulls: {}", dp[0]);
        let (fixed, _) = unilateral_walls(
            &mut a,
            &mut rhs,
            &mut dp,
            &p_now,
            &[(0, 0.0)],
            &mut Vec::new(),
            gauss,
        )
        .unwrap();
        assert_eq!(fixed, 1);
        assert_eq!(dp[0], 0.0);
        // Interior: the Dirichlet problem dp_0 = 0, dp_n = 0, -lap dp = 0.1 at node 2.
        let mut reference = vec![0.0; n];
        let mut b = CsrMatrix::new(n, a.row_ptr.clone(), a.col_idx.clone(), a.values.clone());
        make_identity_row(&mut b, 0);
        let mut rb = rhs.clone();
        rb[0] = 0.0;
        gauss(&b, &rb, &mut reference).unwrap();
        for i in 0..n {
            // Same elimination on the same matrix: equal to round-off.
            assert!(
                (dp[i] - reference[i]).abs() < 1e-12,
                "{i}: {} {}",
                dp[i],
                reference[i]
            );
        }
        assert!(dp.iter().all(|&d| d >= 0.0));
    }

    /// Pressed walls keep their pressure equation: with a compressing source nothing is
    /// fixed and the solution is untouched.
    #[test]
    fn pressed_contact_wall_keeps_its_row() {
        let mut a = CsrMatrix::new(
            2,
            vec![0, 2, 4],
            vec![0, 1, 0, 1],
            vec![1.0, -1.0, -1.0, 2.0],
        );
        let mut rhs = vec![1.0, 0.0];
        let mut dp = vec![2.0, 1.0]; // solution of a dp = rhs
        let before = a.values.clone();
        let (fixed, it) = unilateral_walls(
            &mut a,
            &mut rhs,
            &mut dp,
            &[0.0, 0.0],
            &[(0, 0.0)],
            &mut Vec::new(),
            |_, _, _| Err::<usize, ()>(()),
        )
        .unwrap();
        assert_eq!((fixed, it), (0, 0));
        assert_eq!(a.values, before);
        assert_eq!(dp, vec![2.0, 1.0]);
    }
}
