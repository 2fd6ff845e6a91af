//! Operator verification: observed convergence of the SPH operators on manufactured
//! fields (the `isph verify` table and the `verification/` test suite).
//!
//! Particles fill the unit square on a regular lattice or one randomly perturbed by up
//! to 20% of dx in each coordinate; errors are measured on the particles whose whole
//! kernel support, and their neighbours' supports, lie inside the square (boundary truncation is a separate matter, see
//! the free-surface and wall tests), at fixed h/dx = 1.3, for dx = 1/20 ... 1/160.
//!
//! The operators come from an [`Evaluate`]: the CPU's ([`Cpu`]), or the GPU kernels
//! (`isph verify --backend gpu`, [`run_verification_gpu`]), which compute the neighbour
//! lists, correction matrices and operators themselves from the same positions; the
//! fields, interior and norms are this module's. [`roundoff_bounds`] states how far
//! another backend's table may lie from the CPU's by round-off alone.

use crate::neighbours::{self, NeighbourLists};
use crate::operators::{self, Geometry, Laplacian};
use crate::particles::{Kind, Particles, Periodicity};
use serde::Serialize;
use std::f64::consts::PI;

/// Resolutions of the convergence study (particles per unit length).
pub const RESOLUTIONS: [usize; 4] = [20, 40, 80, 160];
pub const H_OVER_DX: f64 = 1.3;
/// Maximum lattice perturbation, as a fraction of dx, per coordinate.
pub const PERTURBATION: f64 = 0.2;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Operator {
    Gradient,
    Divergence,
    /// Schwaiger's (the default).
    Laplacian,
    /// The second-order consistent Laplacian of Fatehi & Manzari (2011), the case option
    /// `[operators] laplacian = "fatehi-manzari"`.
    LaplacianFatehiManzari,
    RhieChowDivergence,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Lattice {
    Regular,
    Perturbed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Field {
    Linear,
    Quadratic,
    Trigonometric,
}

/// One row of the convergence table.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub operator: Operator,
    pub lattice: Lattice,
    pub field: Field,
    pub dx: Vec<f64>,
    pub l2: Vec<f64>,
    pub linf: Vec<f64>,
    /// Least-squares slope of log(l2) against log(dx); null when every error is at
    /// round-off level (the operator is exact on that field).
    pub order: Option<f64>,
}

/// Errors below this are round-off: the operator is exact there (sums of ~20 terms
/// of size |f|/h with h ~ 0.01 lose about 1e-12 absolute).
pub const ROUND_OFF: f64 = 1e-9;

const K: f64 = 2.0 * PI;

/// Scalar field and its gradient and Laplacian.
fn scalar(field: Field, x: f64, y: f64) -> (f64, [f64; 2], f64) {
    match field {
        Field::Linear => (1.0 + 2.0 * x - 3.0 * y, [2.0, -3.0], 0.0),
        Field::Quadratic => (x * x + x * y + 2.0 * y * y, [2.0 * x + y, x + 4.0 * y], 6.0),
        Field::Trigonometric => {
            let (s, c) = ((K * x).sin(), (K * y).cos());
            (
                s * c,
                [K * (K * x).cos() * c, -K * s * (K * y).sin()],
                -2.0 * K * K * s * c,
            )
        }
    }
}

/// Vector field and its divergence.
fn vector(field: Field, x: f64, y: f64) -> ([f64; 2], f64) {
    match field {
        Field::Linear => ([1.0 + 2.0 * x - y, 3.0 + x + 4.0 * y], 6.0),
        Field::Quadratic => ([x * x + y * y, x * y], 3.0 * x),
        Field::Trigonometric => (
            [(K * x).sin() * (K * y).cos(), (K * x).cos() * (K * y).sin()],
            2.0 * K * (K * x).cos() * (K * y).cos(),
        ),
    }
}

/// SplitMix64: a tiny deterministic generator, so the perturbed lattice is the same
/// on every machine without a `rand` dependency.
pub struct Rng(u64);
impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Particles on the unit square with neighbour lists and correction matrices.
pub struct Patch {
    pub p: Particles,
    pub lists: NeighbourLists,
    pub geo: Geometry,
    /// The same with the consistent Laplacian (Fatehi & Manzari) asked for.
    pub geo_fm: Geometry,
    pub dx: f64,
    /// Indices of particles whose full support lies inside the square.
    pub interior: Vec<usize>,
}

pub fn patch(n: usize, lattice: Lattice, seed: u64) -> Patch {
    let dx = 1.0 / n as f64;
    let h = H_OVER_DX * dx;
    let mut p = Particles::default();
    let mut rng = Rng::new(seed);
    for a in 0..n {
        for b in 0..n {
            let (mut x, mut y) = ((a as f64 + 0.5) * dx, (b as f64 + 0.5) * dx);
            if lattice == Lattice::Perturbed {
                x += PERTURBATION * dx * (2.0 * rng.uniform() - 1.0);
                y += PERTURBATION * dx * (2.0 * rng.uniform() - 1.0);
            }
            p.push(Kind::Fluid, x, y, dx * dx, h);
        }
    }
    let period = Periodicity::none();
    let lists = neighbours::sorted_lists(&mut p, &period);
    let mut geo = Geometry::default();
    operators::correction_matrices(&p.vol, &lists, &mut geo);
    let mut geo_fm = Geometry {
        laplacian: Laplacian::FatehiManzari,
        ..Geometry::default()
    };
    operators::correction_matrices(&p.vol, &lists, &mut geo_fm);
    // Two supports: the Rhie-Chow divergence uses gradients at the neighbours too.
    let margin = 4.0 * h + PERTURBATION * dx;
    let interior = (0..p.len())
        .filter(|&i| {
            let (x, y) = (p.x[i], p.y[i]);
            x > margin && x < 1.0 - margin && y > margin && y < 1.0 - margin
        })
        .collect();
    Patch {
        p,
        lists,
        geo,
        geo_fm,
        dx,
        interior,
    }
}

/// The operators a table is computed with: the CPU's ([`Cpu`], `crate::operators`) or
/// another backend's (the GPU kernels, `isph verify --backend gpu`). The manufactured
/// fields, the interior and the error norms are the host's for every backend; the
/// implementor computes the neighbour lists, correction matrices (eq. 4) and operators.
pub trait Evaluate {
    /// Whether this backend has `op` (a table leaves the others out).
    fn supports(&self, op: Operator) -> bool;
    /// Make `pa`'s particles those of the calls that follow: their neighbour lists and
    /// correction matrices, built by this backend from the positions.
    fn prepare(&mut self, pa: &Patch) -> Result<(), String>;
    /// The corrected gradient of eq. (3).
    fn gradient(&mut self, pa: &Patch, f: &[f64]) -> Result<[Vec<f64>; 2], String>;
    /// The corrected divergence of eq. (3).
    fn divergence(&mut self, pa: &Patch, u: &[f64], v: &[f64]) -> Result<Vec<f64>, String>;
    /// The Laplacian: Schwaiger's (eqs. 3, 5), or with `consistent` Fatehi & Manzari's.
    fn laplacian(&mut self, pa: &Patch, consistent: bool, f: &[f64]) -> Result<Vec<f64>, String>;
    /// The Rhie-Chow divergence (eqs. 24-26) with grad p from eq. (3).
    fn rhie_chow_divergence(
        &mut self,
        pa: &Patch,
        fields: [&[f64]; 3],
        dt: f64,
    ) -> Result<Vec<f64>, String>;
}

/// The CPU's operators (`crate::operators`), on the patch's own lists and geometry.
pub struct Cpu;

impl Evaluate for Cpu {
    fn supports(&self, _: Operator) -> bool {
        true
    }
    fn prepare(&mut self, _: &Patch) -> Result<(), String> {
        Ok(())
    }
    fn gradient(&mut self, pa: &Patch, f: &[f64]) -> Result<[Vec<f64>; 2], String> {
        let n = pa.p.len();
        let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
        operators::gradient(f, &pa.p.vol, &pa.lists, &pa.geo, &mut gx, &mut gy);
        Ok([gx, gy])
    }
    fn divergence(&mut self, pa: &Patch, u: &[f64], v: &[f64]) -> Result<Vec<f64>, String> {
        let mut d = vec![0.0; pa.p.len()];
        operators::divergence(u, v, &pa.p.vol, &pa.lists, &pa.geo, &mut d);
        Ok(d)
    }
    fn laplacian(&mut self, pa: &Patch, consistent: bool, f: &[f64]) -> Result<Vec<f64>, String> {
        let geo = if consistent { &pa.geo_fm } else { &pa.geo };
        let mut l = vec![0.0; pa.p.len()];
        operators::laplacian(f, &pa.p.vol, &pa.lists, geo, &mut l);
        Ok(l)
    }
    fn rhie_chow_divergence(
        &mut self,
        pa: &Patch,
        [u, v, pr]: [&[f64]; 3],
        dt: f64,
    ) -> Result<Vec<f64>, String> {
        let [gx, gy] = self.gradient(pa, pr)?;
        let rc = operators::RhieChow {
            u,
            v,
            p: pr,
            gpx: &gx,
            gpy: &gy,
            dt,
        };
        let mut d = vec![0.0; pa.p.len()];
        operators::rhie_chow_divergence(&rc, &pa.p.vol, &pa.lists, &pa.geo, &mut d);
        Ok(d)
    }
}

/// The manufactured inputs of `op` on `field` at the patch's particles: one scalar
/// (gradient, Laplacian) or the vector's two components (divergence), and for the
/// Rhie-Chow divergence the pressure of the same family third.
fn inputs(pa: &Patch, op: Operator, field: Field) -> Vec<Vec<f64>> {
    let p = &pa.p;
    let n = p.len();
    let s = || (0..n).map(|i| scalar(field, p.x[i], p.y[i]).0).collect();
    let w = |c: usize| (0..n).map(|i| vector(field, p.x[i], p.y[i]).0[c]).collect();
    match op {
        Operator::Gradient | Operator::Laplacian | Operator::LaplacianFatehiManzari => vec![s()],
        Operator::Divergence => vec![w(0), w(1)],
        Operator::RhieChowDivergence => vec![w(0), w(1), s()],
    }
}

/// Pointwise errors of `op` on `field`, computed by `eval` on a prepared patch.
fn pointwise(
    eval: &mut dyn Evaluate,
    pa: &Patch,
    op: Operator,
    field: Field,
) -> Result<Vec<f64>, String> {
    let p = &pa.p;
    let n = p.len();
    let f = inputs(pa, op, field);
    let mut err = vec![0.0; n];
    match op {
        Operator::Gradient => {
            let [gx, gy] = eval.gradient(pa, &f[0])?;
            for i in 0..n {
                let g = scalar(field, p.x[i], p.y[i]).1;
                err[i] = (gx[i] - g[0]).hypot(gy[i] - g[1]);
            }
        }
        Operator::Laplacian | Operator::LaplacianFatehiManzari => {
            let l = eval.laplacian(pa, op == Operator::LaplacianFatehiManzari, &f[0])?;
            for i in 0..n {
                err[i] = (l[i] - scalar(field, p.x[i], p.y[i]).2).abs();
            }
        }
        Operator::Divergence | Operator::RhieChowDivergence => {
            let d = if op == Operator::Divergence {
                eval.divergence(pa, &f[0], &f[1])?
            } else {
                // Pressure of the same family as the velocity; its gradient from the
                // corrected operator, as in the solver; dt proportional to dx (CFL).
                eval.rhie_chow_divergence(pa, [&f[0], &f[1], &f[2]], rhie_chow_dt(pa))?
            };
            for i in 0..n {
                err[i] = (d[i] - vector(field, p.x[i], p.y[i]).1).abs();
            }
        }
    }
    Ok(err)
}

/// The time step of the Rhie-Chow rows: proportional to dx, as a CFL step is.
fn rhie_chow_dt(pa: &Patch) -> f64 {
    pa.dx
}

/// (l2, linf) of pointwise values over the patch interior.
fn norms(pa: &Patch, err: &[f64]) -> (f64, f64) {
    let m = pa.interior.len() as f64;
    let l2 = (pa.interior.iter().map(|&i| err[i] * err[i]).sum::<f64>() / m).sqrt();
    let linf = pa.interior.iter().map(|&i| err[i]).fold(0.0, f64::max);
    (l2, linf)
}

/// Pointwise errors of one operator on one field over the patch interior: (l2, linf).
pub fn errors(pa: &Patch, op: Operator, field: Field) -> (f64, f64) {
    let err = pointwise(&mut Cpu, pa, op, field).expect("the CPU operators do not fail");
    norms(pa, &err)
}

/// Least-squares slope of log(e) against log(dx).
pub fn observed_order(dx: &[f64], e: &[f64]) -> Option<f64> {
    if e.iter().all(|&v| v < ROUND_OFF) {
        return None;
    }
    let xs: Vec<f64> = dx.iter().map(|v| v.ln()).collect();
    let ys: Vec<f64> = e.iter().map(|v| v.max(1e-300).ln()).collect();
    let mx = xs.iter().sum::<f64>() / xs.len() as f64;
    let my = ys.iter().sum::<f64>() / ys.len() as f64;
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    Some(sxy / sxx)
}

/// Every operator of the table, in its order.
pub const OPERATORS: [Operator; 5] = [
    Operator::Gradient,
    Operator::Divergence,
    Operator::Laplacian,
    Operator::LaplacianFatehiManzari,
    Operator::RhieChowDivergence,
];
/// Every field of the table, in its order.
pub const FIELDS: [Field; 3] = [Field::Linear, Field::Quadratic, Field::Trigonometric];
/// Every lattice of the table, in its order.
pub const LATTICES: [Lattice; 2] = [Lattice::Regular, Lattice::Perturbed];

/// The patches of one lattice, one per resolution of [`RESOLUTIONS`].
pub fn patches(lattice: Lattice) -> Vec<Patch> {
    RESOLUTIONS
        .iter()
        .map(|&n| patch(n, lattice, 42 + n as u64))
        .collect()
}

/// The whole table: every operator x lattice x field at every resolution.
pub fn run_verification() -> Vec<Row> {
    run_verification_with(&mut Cpu).expect("the CPU operators do not fail")
}

/// The table on the GPU kernels (`isph verify --backend gpu`, [`crate::gpu::verify`])
/// on the process's device; an error naming the adapters seen when there is none with
/// f64 shaders, or when built without the `gpu` feature.
pub fn run_verification_gpu() -> Result<Vec<Row>, String> {
    #[cfg(feature = "gpu")]
    {
        let gpu = crate::gpu::shared()
            .map_err(|e| crate::scheme::SelectError::NoAdapter(e.to_string()).to_string())?;
        let mut eval = crate::gpu::verify::GpuEvaluate::new(gpu).map_err(|e| {
            crate::scheme::SelectError::Device {
                adapter: gpu.adapter().to_string(),
                reason: e.to_string(),
            }
            .to_string()
        })?;
        run_verification_with(&mut eval)
    }
    #[cfg(not(feature = "gpu"))]
    Err(crate::scheme::SelectError::NotBuilt.to_string())
}

/// The table of [`run_verification`] computed by `eval`, without the operators it does
/// not support: the same particles, fields, interior and norms as the CPU's.
pub fn run_verification_with(eval: &mut dyn Evaluate) -> Result<Vec<Row>, String> {
    let ops: Vec<Operator> = OPERATORS
        .into_iter()
        .filter(|&op| eval.supports(op))
        .collect();
    let mut rows = Vec::new();
    for lattice in LATTICES {
        let patches = patches(lattice);
        // errs[patch][op][field] = (l2, linf): one patch's device data at a time.
        let mut errs = Vec::new();
        for pa in &patches {
            eval.prepare(pa)?;
            let mut by_op = Vec::new();
            for &op in &ops {
                let mut by_field = Vec::new();
                for field in FIELDS {
                    by_field.push(norms(pa, &pointwise(eval, pa, op, field)?));
                }
                by_op.push(by_field);
            }
            errs.push(by_op);
        }
        for (o, &op) in ops.iter().enumerate() {
            for (f, field) in FIELDS.into_iter().enumerate() {
                let l2: Vec<f64> = errs.iter().map(|e| e[o][f].0).collect();
                let linf: Vec<f64> = errs.iter().map(|e| e[o][f].1).collect();
                let dx: Vec<f64> = patches.iter().map(|pa| pa.dx).collect();
                let order = observed_order(&dx, &l2);
                rows.push(Row {
                    operator: op,
                    lattice,
                    field,
                    dx,
                    l2,
                    linf,
                    order,
                });
            }
        }
    }
    Ok(rows)
}

// ---------------------------------------------------------------------------------
// The round-off bound of another backend's table against the CPU's.

/// Unit round-off of f64.
const UNIT: f64 = f64::EPSILON / 2.0;

/// gamma(n) = n u / (1 - n u) (Higham, Accuracy and Stability of Numerical Algorithms,
/// 2nd ed., lemma 3.1).
fn gamma(n: usize) -> f64 {
    let nu = n as f64 * UNIT;
    nu / (1.0 - nu)
}

/// Rounded operations of `kernel::f` after x_ij (r^2 3, sqrt, q, alpha 4, t 2, the
/// product 4, h^2 and the quotient 2).
const F_OPS: usize = 17;

/// How far another backend's entries of one row of the table may lie from the CPU's by
/// round-off alone: |l2 - l2_cpu| <= `l2[k]`, |linf - linf_cpu| <= `linf[k]` at the
/// k-th resolution.
#[derive(Debug, Clone, Serialize)]
pub struct RowBound {
    pub operator: Operator,
    pub lattice: Lattice,
    pub field: Field,
    pub l2: Vec<f64>,
    pub linf: Vec<f64>,
}

/// The bounds of [`RowBound`] for every row of `ops` (in the table's order), from the
/// CPU's lists, geometry and fields. Schwaiger's operators only (no bound is derived
/// for the consistent Laplacian's 3x3 solve).
///
/// # The bound
/// The other backend (the GPU kernels) evaluates, from the same positions, volumes and
/// field values, the same expressions in the same order; the two may differ in rounding
/// only (a driver may fuse a*b + c into one FMA, and x_ij, F_ij are computed on each
/// side). Quantities both compute by one correctly rounded operation on the same inputs
/// (f_j - f_i, x_j - x_i) are the same bits on both and are treated as data. With
/// u = 2^-53 and gamma(n) = n u / (1 - n u), a sum of K terms, each a product of m
/// rounded operations, is within gamma(K + m) sum_k |t_k| of its exact value in any
/// order, with or without FMA (Higham, eq. 4.4 and lemma 3.1), on each backend: the two
/// are within 2 gamma(K + m) of that sum of magnitudes. Per particle, to first order:
/// * F_ij = C t^3, t = 1 - q/2, C = 5 alpha / h^2, in F_OPS = 17 operations: t carries
///   q's error (|dt| <= 2 gamma(5)), amplified where t is small, so |dF| <= gamma(17)
///   C t^2 (t + 6) =: gamma(17) F-hat; F-hat >= |F| replaces |F| in every magnitude and
///   F_OPS joins every count m.
/// * M_i's entries are sums of F V x x (m = 3): |dM_ab| <= 2 gamma(K + 3 + F_OPS)
///   sum F-hat V |x_a x_b|, and to first order G = M^-1 moves by |dG|_2 <= |G|_2^2
///   |dM|_2, |G|_2 = 1 / lambda_min(M_i): relatively delta_G = |dM|_F / lambda_min.
///   Every product of G with a vector s is then perturbed by at most delta_G |G|_2 |s|_2
///   in each component, on top of the product's own rounding.
/// * b = G a, a = sum F V x (m = 2, then G, 2 more): |db| <= delta_G |G|_2 |a-hat|_2 +
///   2 gamma(K + 4 + F_OPS) |G| a-hat per component, a-hat = sum F-hat V |x| (|G|
///   entrywise).
/// * L = 2 / s, s = sum F V (1 - b.x) |x|^2 (m = 8): |dL| / L <= |ds| / s + 2 gamma(1),
///   |ds| <= sum F-hat V |x|^2 (|db_x dx| + |db_y dy|) + 2 gamma(K + 8 + F_OPS) sum
///   F-hat V |x|^2 (1 + |b_x dx| + |b_y dy|).
/// * Each operator is a sum over the row of terms built from these factors: the bound
///   of each is its own sum's 2 gamma(K + m) of magnitudes plus each factor's
///   perturbation times the rest of the term in magnitude (see [`pointwise_bound`]).
///
/// The table's entries are norms over the interior of pointwise errors e_i =
/// |op_i - exact_i| (exact_i the same bits on both): |e_i - e_i,cpu| <= |op_i -
/// op_i,cpu| + 2 gamma(1) e_i (the subtraction, and the hypot of the gradient's two
/// components) <= B_i; so |linf - linf_cpu| <= max B_i, and by Minkowski's inequality
/// |l2 - l2_cpu| <= rms B_i, plus the norm's own rounding on each side, 2 gamma(M + 3)
/// l2 (M interior particles: M squares, their sum, the quotient and the root).
pub fn roundoff_bounds(ops: &[Operator]) -> Vec<RowBound> {
    let mut rows = Vec::new();
    for lattice in LATTICES {
        let patches = patches(lattice);
        for &op in ops {
            for field in FIELDS {
                let (mut l2, mut linf) = (Vec::new(), Vec::new());
                for pa in &patches {
                    let b = pointwise_bound(pa, op, field);
                    let err = pointwise(&mut Cpu, pa, op, field).expect("the CPU does not fail");
                    let (el2, elinf) = norms(pa, &err);
                    let m = pa.interior.len();
                    let rms =
                        (pa.interior.iter().map(|&i| b[i] * b[i]).sum::<f64>() / m as f64).sqrt();
                    let max = pa.interior.iter().map(|&i| b[i]).fold(0.0, f64::max);
                    l2.push(rms * (1.0 + 2.0 * gamma(m + 3)) + 2.0 * gamma(m + 3) * el2);
                    linf.push(max + 2.0 * gamma(1) * elinf);
                }
                rows.push(RowBound {
                    operator: op,
                    lattice,
                    field,
                    l2,
                    linf,
                });
            }
        }
    }
    rows
}

/// Per-pair magnitudes of the bound (see [`roundoff_bounds`]): F-hat V_j, and |x|.
struct PairMag {
    j: usize,
    /// F-hat V_j.
    w: f64,
    /// The pair's own |F| V_j.
    wv: f64,
    ax: f64,
    ay: f64,
    r2: f64,
}

/// Per-particle magnitudes of the correction data.
struct RowMag {
    pairs: Vec<PairMag>,
    k: usize,
    /// |G| entrywise.
    g: [f64; 3],
    /// |G|_2 = 1 / lambda_min(M_i).
    g2: f64,
    /// Relative perturbation of G (and first-order of everything made from it).
    delta_g: f64,
    /// |b| and the bound on its perturbation, per component.
    b: [f64; 2],
    db: [f64; 2],
    /// L_i and the bound on its perturbation.
    l: f64,
    dl: f64,
}

fn row_mag(pa: &Patch, i: usize) -> RowMag {
    let (p, geo) = (&pa.p, &pa.geo);
    let pairs: Vec<PairMag> = pa
        .lists
        .of(i)
        .iter()
        .map(|q| {
            let j = q.j as usize;
            let h = crate::kernel::pair_h(p.h[i], p.h[j]);
            let t = 1.0 - 0.5 * q.r2().sqrt() / h;
            let c = 5.0 * 7.0 / (4.0 * PI * h * h) / (h * h);
            PairMag {
                j,
                w: c * t * t * (t + 6.0) * p.vol[j],
                wv: (q.f * p.vol[j]).abs(),
                ax: q.dx.abs(),
                ay: q.dy.abs(),
                r2: q.r2(),
            }
        })
        .collect();
    let k = pairs.len();
    let g = geo.g[i].map(f64::abs);
    let gm = 2.0 * gamma(k + 3 + F_OPS);
    let (mut m0, mut m1, mut m2, mut ahx, mut ahy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for q in &pairs {
        m0 += gm * q.w * q.ax * q.ax;
        m1 += gm * q.w * q.ax * q.ay;
        m2 += gm * q.w * q.ay * q.ay;
        ahx += q.w * q.ax;
        ahy += q.w * q.ay;
    }
    let dm_f = (m0 * m0 + 2.0 * m1 * m1 + m2 * m2).sqrt();
    let g2 = 1.0 / operators::min_eigenvalue(&geo.m[i]);
    let delta_g = dm_f * g2;
    let bh = [g[0] * ahx + g[1] * ahy, g[1] * ahx + g[2] * ahy];
    let (ga, rb) = (delta_g * g2 * ahx.hypot(ahy), 2.0 * gamma(k + 4 + F_OPS));
    let db = bh.map(|v| ga + rb * v);
    let b = geo.b[i].map(f64::abs);
    let (mut ds, mut s) = (0.0, 0.0);
    for q in &pairs {
        ds += q.w * q.r2 * (db[0] * q.ax + db[1] * q.ay)
            + 2.0 * gamma(k + 8 + F_OPS) * q.w * q.r2 * (1.0 + b[0] * q.ax + b[1] * q.ay);
    }
    for q in pa.lists.of(i) {
        let bb = geo.b[i];
        s += q.f * p.vol[q.j as usize] * (1.0 - bb[0] * q.dx - bb[1] * q.dy) * q.r2();
    }
    let l = geo.lap_l[i];
    RowMag {
        pairs,
        k,
        g,
        g2,
        delta_g,
        b,
        db,
        l,
        dl: l * (ds / s.abs() + 2.0 * gamma(1)),
    }
}

/// B_i of [`roundoff_bounds`] for the gradient of `f`: per component.
fn gradient_bound(r: &RowMag, f: &[f64], i: usize) -> [f64; 2] {
    let (mut sx, mut sy) = (0.0, 0.0);
    for q in &r.pairs {
        let w = q.w * (f[q.j] - f[i]).abs();
        sx += w * q.ax;
        sy += w * q.ay;
    }
    // The sums (m = 4), G applied (2 more); G's own perturbation delta_G.
    let (c, dg) = (
        2.0 * gamma(r.k + 6 + F_OPS),
        r.delta_g * r.g2 * sx.hypot(sy),
    );
    [
        dg + c * (r.g[0] * sx + r.g[1] * sy),
        dg + c * (r.g[1] * sx + r.g[2] * sy),
    ]
}

/// Magnitudes of a Laplacian-weighted sum s_i sum_j c_ij d_ij and the bound on its
/// perturbation, given |d_ij| (`d`) and the bound on its own perturbation (`dd`), m the
/// operations of d_ij: 2 L [ (dL/L) sum |c| |d| + sum F-hat V (|db.x|) |d| + sum |c|
/// dd + 2 gamma(K + 6 + m + F_OPS) sum F-hat V (1 + |b.x|) |d| ].
fn laplacian_sum_bound(r: &RowMag, d: impl Fn(&PairMag) -> (f64, f64), m: usize) -> f64 {
    let g = 2.0 * gamma(r.k + 6 + m + F_OPS);
    let mut s = 0.0;
    for q in &r.pairs {
        let (dv, ddv) = d(q);
        let c = q.wv * (1.0 + r.b[0] * q.ax + r.b[1] * q.ay);
        s += (r.dl / r.l) * c * dv
            + q.w * (r.db[0] * q.ax + r.db[1] * q.ay) * dv
            + c * ddv
            + g * q.w * (1.0 + r.b[0] * q.ax + r.b[1] * q.ay) * dv;
    }
    // The row scale 2 L: one more product, on each side.
    2.0 * r.l * s * (1.0 + 2.0 * gamma(2))
}

/// The divergence's bound: 2 gamma(K + 8 + F_OPS) sum |du| (|G| F-hat V |x|)_x + |dv|
/// (...)_y, and G's perturbation, delta_G |G|_2 sum |(du, dv)|_2 |F-hat V x|_2.
fn divergence_bound(r: &RowMag, u: &[f64], v: &[f64], i: usize) -> f64 {
    let (mut s, mut sg) = (0.0, 0.0);
    for q in &r.pairs {
        let (px, py) = (q.w * q.ax, q.w * q.ay);
        let (du, dv) = ((u[q.j] - u[i]).abs(), (v[q.j] - v[i]).abs());
        s += du * (r.g[0] * px + r.g[1] * py) + dv * (r.g[1] * px + r.g[2] * py);
        sg += du.hypot(dv) * px.hypot(py);
    }
    2.0 * gamma(r.k + 8 + F_OPS) * s + r.delta_g * r.g2 * sg
}

/// B_i of [`roundoff_bounds`] for every particle of `pa` (zero where the operator has
/// no bound here: the consistent Laplacian).
pub fn pointwise_bound(pa: &Patch, op: Operator, field: Field) -> Vec<f64> {
    let n = pa.p.len();
    let f = inputs(pa, op, field);
    let rows: Vec<RowMag> = (0..n).map(|i| row_mag(pa, i)).collect();
    match op {
        Operator::Gradient => (0..n)
            .map(|i| {
                let [bx, by] = gradient_bound(&rows[i], &f[0], i);
                bx.hypot(by)
            })
            .collect(),
        Operator::Divergence => (0..n)
            .map(|i| divergence_bound(&rows[i], &f[0], &f[1], i))
            .collect(),
        Operator::Laplacian => (0..n)
            .map(|i| laplacian_sum_bound(&rows[i], |q| ((f[0][q.j] - f[0][i]).abs(), 0.0), 0))
            .collect(),
        Operator::LaplacianFatehiManzari => vec![0.0; n],
        Operator::RhieChowDivergence => {
            let (u, v, pr) = (&f[0], &f[1], &f[2]);
            let [gx, gy] = Cpu.gradient(pa, pr).expect("the CPU does not fail");
            let bg: Vec<[f64; 2]> = (0..n).map(|i| gradient_bound(&rows[i], pr, i)).collect();
            let dt = rhie_chow_dt(pa);
            let mut d = vec![0.0; n];
            operators::divergence(u, v, &pa.p.vol, &pa.lists, &pa.geo, &mut d);
            (0..n)
                .map(|i| {
                    let r = &rows[i];
                    // d_ij = (p_j - p_i) - m_ij, m_ij = 0.5 ((gx_i + gx_j) dx + ...):
                    // 5 operations and the subtraction; grad p's bounds as its
                    // perturbation.
                    let filter = laplacian_sum_bound(
                        r,
                        |q| {
                            let j = q.j;
                            let m = 0.5
                                * ((gx[i].abs() + gx[j].abs()) * q.ax
                                    + (gy[i].abs() + gy[j].abs()) * q.ay);
                            let dm =
                                0.5 * ((bg[i][0] + bg[j][0]) * q.ax + (bg[i][1] + bg[j][1]) * q.ay);
                            ((pr[j] - pr[i]).abs() + m, dm)
                        },
                        6,
                    );
                    let mut fv = 0.0;
                    for q in pa.lists.of(i) {
                        let j = q.j as usize;
                        let m = 0.5 * ((gx[i] + gx[j]) * q.dx + (gy[i] + gy[j]) * q.dy);
                        fv += operators::laplacian_coeff(&pa.geo, i, q, &pa.p.vol)
                            * (pr[j] - pr[i] - m);
                    }
                    let scale = dt * 2.0 * r.l;
                    // The divergence part, dt times the filter, the last product and
                    // subtraction (2 gamma(3) of their magnitudes).
                    divergence_bound(r, u, v, i)
                        + dt * filter
                        + 2.0 * gamma(3) * (d[i].abs() + scale * fv.abs())
                })
                .collect()
        }
    }
}

fn name<T: Serialize>(v: &T) -> String {
    serde_json::to_string(v)
        .unwrap()
        .trim_matches('"')
        .to_string()
}

/// The table as text.
pub fn format_table(rows: &[Row]) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "{:<24} {:<10} {:<14} {:>10} {:>10} {:>10} {:>10} {:>7}\n",
        "operator",
        "lattice",
        "field",
        "l2(1/20)",
        "l2(1/160)",
        "linf(1/20)",
        "linf(1/160)",
        "order"
    ));
    for r in rows {
        s.push_str(&format!(
            "{:<24} {:<10} {:<14} {:>10.3e} {:>10.3e} {:>10.3e} {:>10.3e} {:>7}\n",
            name(&r.operator),
            name(&r.lattice),
            name(&r.field),
            r.l2[0],
            r.l2[r.l2.len() - 1],
            r.linf[0],
            r.linf[r.linf.len() - 1],
            r.order
                .map(|o| format!("{o:.2}"))
                .unwrap_or_else(|| "exact".into())
        ));
    }
    s
}
