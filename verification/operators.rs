//! Operator convergence against the theory of each discretisation (see src/verify.rs).

use isph::verify::{self, Field, Lattice, Operator, Row, ROUND_OFF};
use std::sync::OnceLock;

fn table() -> &'static [Row] {
    static T: OnceLock<Vec<Row>> = OnceLock::new();
    T.get_or_init(verify::run_verification)
}

fn row(op: Operator, lattice: Lattice, field: Field) -> &'static Row {
    table()
        .iter()
        .find(|r| r.operator == op && r.lattice == lattice && r.field == field)
        .unwrap()
}

const OPS: [Operator; 5] = [
    Operator::Gradient,
    Operator::Divergence,
    Operator::Laplacian,
    Operator::LaplacianFatehiManzari,
    Operator::RhieChowDivergence,
];

/// Linear fields: the corrected gradient and divergence are exact on any lattice
/// (G_i inverts the first moment exactly); the Laplacian with the corrected
/// first-order term is exact too; the Rhie-Chow bracket vanishes for linear p.
/// Exact means round-off: below 1e-9 at every resolution.
#[test]
fn every_operator_is_exact_on_linear_fields_on_any_lattice() {
    for op in OPS {
        for lattice in [Lattice::Regular, Lattice::Perturbed] {
            let r = row(op, lattice, Field::Linear);
            assert!(
                r.linf.iter().all(|&e| e < ROUND_OFF),
                "{op:?} {lattice:?}: {:?}",
                r.linf
            );
        }
    }
}

/// Quadratic fields on a regular lattice: the odd (third) kernel moments vanish by
/// symmetry, so gradient, divergence, Rhie-Chow divergence and the Laplacian (whose
/// scalar L_i is fixed by |x - x_i|^2, eq. 5 corrected) are exact.
#[test]
fn quadratic_fields_are_exact_on_a_regular_lattice() {
    for op in OPS {
        let r = row(op, Lattice::Regular, Field::Quadratic);
        assert!(
            r.linf.iter().all(|&e| e < ROUND_OFF),
            "{op:?}: {:?}",
            r.linf
        );
    }
}

/// The Laplacian of x^2 + y^2 is 4 in the interior (the paper's printed eq. 5, L = Tr(G),
/// would give 8): checked directly, on the perturbed lattice too, where the
/// normalisation L_i = 2 / sum_j c_ij r_ij^2 makes it exact by construction.
#[test]
fn laplacian_of_r_squared_is_four() {
    for lattice in [Lattice::Regular, Lattice::Perturbed] {
        let pa = verify::patch(40, lattice, 7);
        let p = &pa.p;
        let f: Vec<f64> = (0..p.len())
            .map(|i| p.x[i] * p.x[i] + p.y[i] * p.y[i])
            .collect();
        let mut l = vec![0.0; p.len()];
        isph::operators::laplacian(&f, &p.vol, &pa.lists, &pa.geo, &mut l);
        for &i in &pa.interior {
            assert!((l[i] - 4.0).abs() < 1e-9, "{lattice:?}: {}", l[i]);
        }
    }
}

/// Smooth fields, regular lattice: second order for every operator (the leading error
/// is the fourth kernel moment, O(h^2) at fixed h/dx). Margin 0.2 below 2 for the
/// pre-asymptotic coarsest level (dx = 1/20 has only 2.6 particles per h).
#[test]
fn smooth_fields_converge_at_second_order_on_a_regular_lattice() {
    for op in OPS {
        let r = row(op, Lattice::Regular, Field::Trigonometric);
        let o = r.order.unwrap();
        assert!(o > 1.8, "{op:?}: order {o}");
        assert!(r.l2.windows(2).all(|w| w[1] < w[0]), "{op:?}: {:?}", r.l2);
    }
}

/// Perturbed lattice (20% of dx): the third moments no longer vanish, so first-order
/// operators drop to first order (theory: O(eps h), margin 0.2 below 1); the SPH
/// Laplacian, exact only up to linear fields plus |x|^2, does not converge at fixed
/// h/dx (its error is O(eps) and steady): assert that it stays bounded instead, with
/// a relative L2 error below 10% of the field's Laplacian (|lap f| ~ 2 k^2 = 79, measured 3%)
/// and no growth (order above -0.2).
#[test]
fn perturbed_lattice_orders_match_theory() {
    for op in [
        Operator::Gradient,
        Operator::Divergence,
        Operator::RhieChowDivergence,
    ] {
        for field in [Field::Quadratic, Field::Trigonometric] {
            let o = row(op, Lattice::Perturbed, field).order.unwrap();
            assert!(o > 0.8, "{op:?} {field:?}: order {o}");
        }
    }
    let r = row(
        Operator::Laplacian,
        Lattice::Perturbed,
        Field::Trigonometric,
    );
    let scale = 2.0 * (2.0 * std::f64::consts::PI).powi(2) / 2.0; // RMS of |lap f|
    assert!(r.l2.iter().all(|&e| e < 0.1 * scale), "{:?}", r.l2);
    assert!(r.order.unwrap() > -0.2);
}

/// The table has every operator x lattice x field at >= 4 resolutions.
#[test]
fn table_is_complete() {
    assert_eq!(table().len(), 5 * 2 * 3);
    assert!(table()
        .iter()
        .all(|r| r.dx.len() >= 4 && r.l2.len() == r.dx.len()));
}

/// The consistent Laplacian (Fatehi & Manzari 2011) on the 20%-perturbed lattice: exact
/// (round-off, below 1e-9 at every resolution) on the quadratic field, where Schwaiger's
/// has an O(1) error, and convergent at order >= 1 on the smooth field: its leading
/// error is the third-derivative term, O(h) on a disordered set (measured 1.20; no
/// margin below 1, the issue asks for order >= 1).
#[test]
fn consistent_laplacian_is_exact_on_quadratics_and_first_order_on_a_perturbed_lattice() {
    let op = Operator::LaplacianFatehiManzari;
    let r = row(op, Lattice::Perturbed, Field::Quadratic);
    assert!(r.linf.iter().all(|&e| e < ROUND_OFF), "{:?}", r.linf);
    let r = row(op, Lattice::Perturbed, Field::Trigonometric);
    let o = r.order.unwrap();
    assert!(o >= 1.0, "order {o}");
    assert!(r.l2.windows(2).all(|w| w[1] < w[0]), "{:?}", r.l2);
    // And it beats Schwaiger's at every resolution there.
    let s = row(
        Operator::Laplacian,
        Lattice::Perturbed,
        Field::Trigonometric,
    );
    assert!(
        r.l2.iter().zip(&s.l2).all(|(a, b)| a < b),
        "{:?} {:?}",
        r.l2,
        s.l2
    );
}

/// Every monomial of degree <= 2 (1, x, y, x^2, xy, y^2), each alone, on two disordered
/// sets: the 20%-perturbed lattice and a fully random cloud (uniform points, the same
/// count, pairs as close as they fall). The consistent Laplacian is exact wherever its
/// correction exists: round-off (1e-9, see ROUND_OFF) on every interior row that uses
/// it. Rows where the 3x3 system is singular keep Schwaiger's and are excluded, but
/// there must be none in the interior of these sets. Schwaiger's is not exact on xy on
/// the same set (the check that the test can fail).
#[test]
fn consistent_laplacian_is_exact_on_every_quadratic_monomial() {
    use isph::neighbours;
    use isph::operators::{self, Geometry, Laplacian};
    use isph::particles::{Kind, Particles, Periodicity};
    let n = 40;
    let dx = 1.0 / n as f64;
    let h = verify::H_OVER_DX * dx;
    let mut rng = verify::Rng::new(2011);
    let mut cloud = Particles::default();
    for _ in 0..n * n {
        let (x, y) = (rng.uniform(), rng.uniform());
        cloud.push(Kind::Fluid, x, y, dx * dx, h);
    }
    let lattice = verify::patch(n, Lattice::Perturbed, 9).p;
    // Each monomial f(x, y) with its Laplacian.
    type Monomial = (fn(f64, f64) -> f64, f64);
    let monomials: [Monomial; 6] = [
        (|_, _| 1.0, 0.0),
        (|x, _| x, 0.0),
        (|_, y| y, 0.0),
        (|x, _| x * x, 2.0),
        (|x, y| x * y, 0.0),
        (|_, y| y * y, 2.0),
    ];
    for (name, mut p) in [("perturbed lattice", lattice), ("random cloud", cloud)] {
        let period = Periodicity::none();
        let lists = neighbours::sorted_lists(&mut p, &period);
        let mut geo = Geometry {
            laplacian: Laplacian::FatehiManzari,
            ..Geometry::default()
        };
        operators::correction_matrices(&p.vol, &lists, &mut geo);
        let mut schwaiger = Geometry::default();
        operators::correction_matrices(&p.vol, &lists, &mut schwaiger);
        let margin = 2.0 * h;
        let interior: Vec<usize> = (0..p.len())
            .filter(|&i| {
                let (x, y) = (p.x[i], p.y[i]);
                x > margin && x < 1.0 - margin && y > margin && y < 1.0 - margin
            })
            .collect();
        assert!(interior.len() > n * n / 2, "{name}");
        assert!(
            interior.iter().all(|&i| geo.lap_consistent[i]),
            "{name}: an interior row without the correction"
        );
        let mut worst_schwaiger = 0.0f64;
        for (k, (f, lap)) in monomials.iter().enumerate() {
            let v: Vec<f64> = (0..p.len()).map(|i| f(p.x[i], p.y[i])).collect();
            let mut l = vec![0.0; p.len()];
            operators::laplacian(&v, &p.vol, &lists, &geo, &mut l);
            for &i in &interior {
                assert!(
                    (l[i] - lap).abs() < ROUND_OFF,
                    "{name}, monomial {k}: {} against {lap}",
                    l[i]
                );
            }
            operators::laplacian(&v, &p.vol, &lists, &schwaiger, &mut l);
            if k == 4 {
                for &i in &interior {
                    worst_schwaiger = worst_schwaiger.max((l[i] - lap).abs());
                }
            }
        }
        assert!(worst_schwaiger > 1e-3, "{name}: Schwaiger exact on xy?");
    }
}

/// On a regular lattice the consistent row is Schwaiger's: B_i is isotropic and the
/// gradient term is Schwaiger's b_i . x_ij (symmetric third moments vanish), so every
/// weight agrees to round-off (1e-12 relative: a few operations on O(1) sums).
#[test]
fn consistent_laplacian_equals_schwaiger_on_a_regular_lattice() {
    use isph::operators::{self, Geometry, Laplacian};
    let pa = verify::patch(30, Lattice::Regular, 1);
    let mut fm = Geometry {
        laplacian: Laplacian::FatehiManzari,
        ..Geometry::default()
    };
    operators::correction_matrices(&pa.p.vol, &pa.lists, &mut fm);
    for &i in &pa.interior {
        assert!(fm.lap_consistent[i] && !pa.geo.lap_consistent[i]);
        for q in pa.lists.of(i) {
            let a = operators::laplacian_scale(&fm, i)
                * operators::laplacian_coeff(&fm, i, q, &pa.p.vol);
            let b = operators::laplacian_scale(&pa.geo, i)
                * operators::laplacian_coeff(&pa.geo, i, q, &pa.p.vol);
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{a} {b}");
        }
    }
}

/// Two particle sizes side by side, as at a zone edge (issue 10, item 4; paper section
/// 2.8): the unit square, its left half a lattice of spacing 1/30 and h = 1.3 dx, its
/// right half of spacing dx / sqrt 3 and h / sqrt 3 (eq. 30), every position moved by
/// up to 10% of its spacing. With the pair smoothing length of `kernel::pair_h`:
/// - the lists are mutual and the operators symmetric: j lists i with the opposite
///   offset and the same F (bit for bit, W_ij = W_ji and grad_i W_ij = -grad_j W_ji);
/// - the corrected gradient (eq. 3) and Schwaiger's Laplacian with its corrected
///   first-order term (eq. 5) are exact on linear fields on every row a support from
///   the outer edges, the rows across the size change included;
/// - the consistent Laplacian (Fatehi & Manzari) is exact on all quadratics there.
///
/// Exact means round-off (ROUND_OFF = 1e-9, the bound of the uniform-lattice rows; the
/// sums are O(1) with 30-60 terms). An h taken from one end of the pair only breaks the
/// first check, and a correction that mixes the sizes breaks the others.
#[test]
fn two_size_particles_across_a_zone_edge() {
    use isph::kernel;
    use isph::neighbours;
    use isph::operators::{self, Geometry, Laplacian};
    use isph::particles::{Kind, Particles, Periodicity};
    let dx0 = 1.0 / 30.0;
    let h0 = verify::H_OVER_DX * dx0;
    let mut rng = verify::Rng::new(30);
    let mut p = Particles::default();
    // (x0, columns, rows, level): 15 x 30 coarse cells, 26 x 52 fine.
    for (x0, cols, rows, level) in [(0.0, 15, 30, 0), (0.5, 26, 52, 1)] {
        let (sx, sy) = (0.5 / cols as f64, 1.0 / rows as f64);
        let h = h0 / 3f64.sqrt().powi(level);
        for a in 0..cols {
            for b in 0..rows {
                let jx = 0.2 * (rng.uniform() - 0.5);
                let jy = 0.2 * (rng.uniform() - 0.5);
                let (x, y) = (x0 + (a as f64 + 0.5 + jx) * sx, (b as f64 + 0.5 + jy) * sy);
                p.push(Kind::Fluid, x, y, sx * sy, h);
            }
        }
    }
    let period = Periodicity::none();
    let lists = neighbours::sorted_lists(&mut p, &period);
    // Mutual lists, opposite offsets, one F.
    for i in 0..p.len() {
        for q in lists.of(i) {
            let back = lists.of(q.j as usize).iter().find(|b| b.j as usize == i);
            let b = back.unwrap_or_else(|| panic!("{} lists {i}, not back", q.j));
            assert!(
                b.dx == -q.dx && b.dy == -q.dy && b.f == q.f,
                "pair {i} {}",
                q.j
            );
        }
    }
    let margin = kernel::SUPPORT * h0;
    let interior: Vec<usize> = (0..p.len())
        .filter(|&i| {
            let (x, y) = (p.x[i], p.y[i]);
            x > margin && x < 1.0 - margin && y > margin && y < 1.0 - margin
        })
        .collect();
    // Rows whose support holds both sizes: at least one column of each side.
    let mixed = interior
        .iter()
        .filter(|&&i| {
            let hi = p.h[i];
            lists.of(i).iter().any(|q| p.h[q.j as usize] != hi)
        })
        .count();
    assert!(mixed > 100, "{mixed} rows see both sizes");
    let mut fm = Geometry {
        laplacian: Laplacian::FatehiManzari,
        ..Geometry::default()
    };
    operators::correction_matrices(&p.vol, &lists, &mut fm);
    let mut schwaiger = Geometry::default();
    operators::correction_matrices(&p.vol, &lists, &mut schwaiger);
    let n = p.len();
    let lin: Vec<f64> = (0..n).map(|i| 3.0 + 2.0 * p.x[i] - 5.0 * p.y[i]).collect();
    let (mut gx, mut gy, mut l) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    operators::gradient(&lin, &p.vol, &lists, &schwaiger, &mut gx, &mut gy);
    operators::laplacian(&lin, &p.vol, &lists, &schwaiger, &mut l);
    for &i in &interior {
        assert!(
            (gx[i] - 2.0).abs() < ROUND_OFF && (gy[i] + 5.0).abs() < ROUND_OFF,
            "gradient at {i}: ({}, {})",
            gx[i],
            gy[i]
        );
        assert!(
            l[i].abs() < ROUND_OFF,
            "Schwaiger, linear, at {i}: {}",
            l[i]
        );
    }
    type Monomial = (fn(f64, f64) -> f64, f64);
    let monomials: [Monomial; 4] = [
        (|x, _| x, 0.0),
        (|x, _| x * x, 2.0),
        (|x, y| x * y, 0.0),
        (|_, y| y * y, 2.0),
    ];
    assert!(interior.iter().all(|&i| fm.lap_consistent[i]));
    for (k, (f, lap)) in monomials.iter().enumerate() {
        let v: Vec<f64> = (0..n).map(|i| f(p.x[i], p.y[i])).collect();
        operators::laplacian(&v, &p.vol, &lists, &fm, &mut l);
        for &i in &interior {
            assert!(
                (l[i] - lap).abs() < ROUND_OFF,
                "consistent, monomial {k}, at {i}: {} against {lap}",
                l[i]
            );
        }
    }
}
