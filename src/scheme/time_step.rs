//! Time-step criteria of the explicit parts of the step (see `config::schema::Time`).

use crate::config::Shifting;
use crate::kernel;
use crate::neighbours::{max_support, CellGrid, NeighbourLists};
use crate::particles::{Kind, Particles, Periodicity};
use rayon::prelude::*;

/// Whether the time step may skip the search of [`shifting_limit`] where
/// [`shifting_limit_floor`] proves that it cannot set the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LimitSearch {
    /// Search only where the floor is below the other criteria's step: the step is
    /// bit for bit the same as with `Always` (`skipping_the_search_never_changes_dt`).
    #[default]
    WhereItCanBind,
    /// Search every step (for the tests that prove the skip changes nothing).
    Always,
}

/// Which time-step criterion set the step (`config::schema::Time`), for the diagnosis
/// of a collapsing step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Criterion {
    /// `time.dt` of the case.
    Fixed,
    /// The CFL condition dt = cfl h / max |u|, at this largest fluid speed.
    Cfl { speed: f64 },
    /// The body-force condition dt = force_number sqrt(h / |g|).
    BodyForce,
    /// The stability limit of the explicit shift ([`shifting_limit`]).
    Shifting,
}

impl Criterion {
    /// What set the step, and what that means, in words.
    pub fn describe(&self) -> String {
        match self {
            Criterion::Fixed => "time.dt".into(),
            Criterion::Cfl { speed } => {
                format!("the CFL condition at a fluid speed of {speed:.3e}: velocities are blowing up")
            }
            Criterion::BodyForce => "the body-force condition".into(),
            Criterion::Shifting => {
                "the shifting stability limit: two particles (or a particle and a wall) nearly coincide"
                    .into()
            }
        }
    }
}

/// Stability limit of the explicit shift (section 2.9, eqs. 32-34).
///
/// The shift dr_i = -a R_i, a = C U dt, is one explicit gradient step on the pair
/// repulsion r_avg^2 / r (R_i is its gradient, weighted by V_j / V_i). Along the line of
/// a pair at distance r its stiffness is 2 r_avg^2 / r^3, and both particles move when
/// j is fluid, so a perturbation of the pair's separation is multiplied by
/// 1 - 2 m a r_avg^2 V_j/V_i / r^3 per step (m = 2 for a fluid neighbour, 1 for a fixed
/// wall particle). The step stays stable, |1 - ...| <= 1, while
///     a <= r^3 V_i / (m r_avg^2 V_j),   i.e.   dt <= r^3 V_i / (m C U r_avg^2 V_j),
/// over every pair (C_fs for a free-surface particle). On the initial lattice this is
/// about 4 dx / (C U), far above the CFL step; it binds where the flow squeezes
/// particles together (a hyperbolic stagnation point squeezes the lattice as
/// exp(-strain rate * t)), and there the shift overshot: in Taylor-Green at dx = 0.02
/// the largest |dr_i| reached 0.4 of i's nearest spacing at 0.41 dx and 3 a step later,
/// and the run blew up at t = 0.17 for every cfl >= 0.19 (`verification/solver.rs`).
/// Pair distances are taken at the current positions (a fresh cell search), so the
/// limit depends only on the state between steps; the pairs are those within the pair
/// support 2 h_ij, the shift's own (on uniform particles, the cell grid's support).
/// `grid` is scratch storage for that search (rebuilt here, so no allocation once warm).
pub fn shifting_limit(
    p: &Particles,
    period: &Periodicity,
    shifting: &Shifting,
    u_ref: f64,
    grid: &mut CellGrid,
) -> f64 {
    let c = shifting.coefficient;
    let c_fs = c * shifting.free_surface_factor;
    let support = max_support(&p.h);
    grid.rebuild(&p.x, &p.y, support, period);
    let grid = &*grid;
    let s2 = support * support;
    (0..p.len())
        .into_par_iter()
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| {
            let coef = if p.is_free_surface(i) { c_fs } else { c };
            if coef <= 0.0 || u_ref <= 0.0 {
                return f64::INFINITY;
            }
            // Eq. (32) over the real neighbours, and the pair that binds.
            let (mut sum_rv, mut sum_v) = (0.0, 0.0);
            let mut worst = f64::INFINITY; // min over j of r^3 / (m V_j)
            grid.for_each_near(p.x[i], p.y[i], |k| {
                let j = k as usize;
                if j == i {
                    return;
                }
                let (dx, dy) = period.min_image(p.x[j] - p.x[i], p.y[j] - p.y[i]);
                let r2 = dx * dx + dy * dy;
                // The pairs of the shift: within the pair support (`kernel::pair_h`; with
                // refinement zones smaller than the cell grid's largest support).
                let s = crate::kernel::SUPPORT * crate::kernel::pair_h(p.h[i], p.h[j]);
                if r2 >= s2 || r2 >= s * s || r2 == 0.0 {
                    return;
                }
                let r = r2.sqrt();
                sum_rv += r * p.vol[j];
                sum_v += p.vol[j];
                let m = if p.kind[j] == Kind::Fluid { 2.0 } else { 1.0 };
                worst = worst.min(r2 * r / (m * p.vol[j]));
            });
            if sum_v == 0.0 {
                return f64::INFINITY;
            }
            let r_avg = sum_rv / sum_v;
            worst * p.vol[i] / (coef * u_ref * r_avg * r_avg)
        })
        .reduce(|| f64::INFINITY, f64::min)
}

/// Relative and absolute slack of [`PairFloor::distance_floor`] and
/// [`shifting_limit_floor`] against rounding. The distances compared are computed as
/// fl(x_j - x_i) (relative error eps/2), squared, summed and rooted (a few eps relative)
/// and, across a periodic side, less l round(dx / l) (absolute error about eps l). Each
/// slack is some 10^3-10^4 times those errors (eps = 2.2e-16), and far below anything
/// that decides a skip (the floor is compared with a step some 3 times smaller on a
/// lattice).
const REL_SLACK: f64 = 1e-12;
const ABS_SLACK_PER_PERIOD: f64 = 1e-12;
/// The floor of the limit is a product and quotient of some ten rounded factors, each
/// within REL_SLACK of its exact value or rounded once (eps/2), and r_avg is a rounded
/// weighted mean that may exceed S by a few eps: 1e-9 covers all of them many times over.
const LIMIT_SLACK: f64 = 1e-9;

/// What the last neighbour search saw, kept so that the next time step can bound every
/// pair distance without a search of its own: the identities, positions and smallest
/// smoothing length of the particles when the lists were built, and the lists' closest
/// pair. The CPU backend records it with every list it builds and drops it when it
/// reorders or the store is replaced ([`Backend::pair_distance_floor`]).
///
/// [`Backend::pair_distance_floor`]: super::Backend::pair_distance_floor
#[derive(Debug, Clone, Default)]
pub struct PairFloor {
    /// Whether the record is of the store's current order.
    valid: bool,
    id: Vec<u32>,
    x: Vec<f64>,
    y: Vec<f64>,
    /// The lists' smallest pair distance r_min (infinite without pairs).
    r_min: f64,
    /// SUPPORT h_min: every pair the lists left out was at least this far apart, since a
    /// pair is listed when |x_ij| < SUPPORT (h_i + h_j)/2 (`neighbours::build_lists`).
    reach: f64,
}

impl PairFloor {
    /// Record the state at which `lists` were just built from `p` (storage reused).
    pub fn record(&mut self, p: &Particles, lists: &NeighbourLists) {
        self.id.clone_from(&p.id);
        self.x.clone_from(&p.x);
        self.y.clone_from(&p.y);
        self.r_min = lists.min_r2().sqrt();
        // A smoothing length that is not a positive number lists nothing: no reach.
        let mut h_min = f64::INFINITY;
        for &h in &p.h {
            h_min = if h > 0.0 { h_min.min(h) } else { 0.0 };
            if h_min == 0.0 {
                break;
            }
        }
        self.reach = kernel::SUPPORT * h_min;
        self.valid = lists.len() == p.len();
    }

    /// The store's order or contents changed: nothing is known until the next lists.
    pub fn invalidate(&mut self) {
        self.valid = false;
    }

    /// A lower bound on |x_j - x_i| (minimum image) over every pair of distinct
    /// particles of `p` now, or None where the record is not of this store (another
    /// length, another order, or none).
    ///
    /// With D = max_i |x_i - x_i^then| (the displacement since the lists, as a minimum
    /// image: the bound below holds for any representative modulo the periods), the
    /// triangle inequality gives r_ij >= r_ij^then - 2 D for every pair. A listed pair
    /// had r_ij^then >= r_min, an unlisted one r_ij^then >= `reach`, so
    ///     r_ij >= min(r_min, reach) - 2 D,
    /// less the rounding slack ([`REL_SLACK`]); 0 when that is negative.
    pub fn distance_floor(&self, p: &Particles, period: &Periodicity) -> Option<f64> {
        let n = p.len();
        if !self.valid || self.x.len() != n {
            return None;
        }
        let (d2, same) = (0..n)
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| {
                let (dx, dy) = period.min_image(p.x[i] - self.x[i], p.y[i] - self.y[i]);
                let d2 = dx * dx + dy * dy;
                // f64::max drops a NaN: a position gone NaN must give no bound.
                let d2 = if d2.is_nan() { f64::INFINITY } else { d2 };
                (d2, p.id[i] == self.id[i])
            })
            .reduce(|| (0.0, true), |a, b| (a.0.max(b.0), a.1 && b.1));
        if !same || !d2.is_finite() {
            return None;
        }
        let mut abs_slack = 0.0;
        if period.periodic_x {
            abs_slack += ABS_SLACK_PER_PERIOD * (period.xmax - period.xmin);
        }
        if period.periodic_y {
            abs_slack += ABS_SLACK_PER_PERIOD * (period.ymax - period.ymin);
        }
        let r = self.r_min.min(self.reach) * (1.0 - REL_SLACK)
            - 2.0 * d2.sqrt() * (1.0 + REL_SLACK)
            - abs_slack;
        Some(r.max(0.0))
    }
}

/// A lower bound on [`shifting_limit`] from a lower bound `r_lo` on every pair distance
/// ([`PairFloor::distance_floor`]); where it reaches the step of the other criteria the
/// limit cannot set the step, and the time step skips its search.
///
/// [`shifting_limit`] is the minimum over fluid i (with coef_i > 0 and a neighbour) of
///     L_i = min_j (r_ij^3 / (m_j V_j)) V_i / (coef_i U r_avg,i^2),
/// over the j with 0 < r_ij < S (S = SUPPORT h_max, the cell size), m_j <= 2, and
/// r_avg,i = sum_j r_ij V_j / sum_j V_j (eq. 32). With every volume positive, r_avg,i is a
/// weighted mean of distances below S, so r_avg,i < S; and r_ij >= r_lo, V_j <= V_max,
/// V_i >= V_min (fluid), coef_i <= max(C, C_fs). So
///     L_i >= r_lo^3 V_min / (2 V_max max(C, C_fs) U S^2),
/// which is returned less [`LIMIT_SLACK`]. Infinite where the limit is (no fluid, a
/// zero coefficient or reference speed), 0 where a volume is not positive (no bound).
pub fn shifting_limit_floor(p: &Particles, r_lo: f64, shifting: &Shifting, u_ref: f64) -> f64 {
    let c = shifting
        .coefficient
        .max(shifting.coefficient * shifting.free_surface_factor);
    if c <= 0.0 || u_ref <= 0.0 {
        return f64::INFINITY;
    }
    if r_lo <= 0.0 {
        return 0.0;
    }
    let (mut v_min_fluid, mut v_max, mut h_max) = (f64::INFINITY, 0.0f64, 0.0f64);
    for i in 0..p.len() {
        let v = p.vol[i];
        // Written so that a NaN volume gives no bound either.
        if !(v > 0.0 && v.is_finite()) {
            return 0.0;
        }
        if p.kind[i] == Kind::Fluid {
            v_min_fluid = v_min_fluid.min(v);
        }
        v_max = v_max.max(v);
        h_max = h_max.max(p.h[i]);
    }
    if v_min_fluid == f64::INFINITY {
        return f64::INFINITY;
    }
    let s = kernel::SUPPORT * h_max;
    r_lo * r_lo * r_lo * v_min_fluid / (2.0 * v_max * c * u_ref * s * s) * (1.0 - LIMIT_SLACK)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two fluid particles alone at distance r, equal volumes: r_avg = r and m = 2, so
    /// the limit is r^3 / (2 C U r^2) = r / (2 C U).
    #[test]
    fn a_lone_pair_limit_is_r_over_2_c_u() {
        let mut p = Particles::default();
        let r = 0.01;
        p.push(Kind::Fluid, 0.0, 0.0, 1e-4, 0.013);
        p.push(Kind::Fluid, r, 0.0, 1e-4, 0.013);
        let period = Periodicity::none();
        let sh = Shifting {
            coefficient: 0.05,
            ..Shifting::default()
        };
        let dt = shifting_limit(&p, &period, &sh, 1.0, &mut CellGrid::default());
        assert!((dt - r / (2.0 * 0.05)).abs() < 1e-12 * dt, "dt {dt}");
    }

    /// Particles of two sizes (refinement zones, h and 3 h): a coarse particle beyond
    /// the pair support 2 (h + 3 h) / 2 = 4 h of the fine pair, but inside the cell
    /// grid's largest support 6 h, is not one of the fine particles' shift neighbours
    /// and leaves their limit r / (2 C U) as it was; it has no pair of its own (no
    /// limit). Counting it, as the search over the largest support did, shrank the
    /// fine particles' limit (dt fell by half in 40 steps of a zoned cylinder run).
    #[test]
    fn the_limit_counts_only_pairs_within_their_pair_support() {
        let mut p = Particles::default();
        let (r, h) = (0.01, 0.013);
        p.push(Kind::Fluid, 0.0, 0.0, 1e-4, h);
        p.push(Kind::Fluid, r, 0.0, 1e-4, h);
        // 4.6 h from both fine particles: outside 4 h, inside 6 h.
        p.push(Kind::Fluid, 0.5 * r, 0.06, 9e-4, 3.0 * h);
        let period = Periodicity::none();
        let sh = Shifting {
            coefficient: 0.05,
            ..Shifting::default()
        };
        let dt = shifting_limit(&p, &period, &sh, 1.0, &mut CellGrid::default());
        // As the lone pair: round-off of a few operations.
        assert!((dt - r / (2.0 * 0.05)).abs() < 1e-12 * dt, "dt {dt}");
    }

    /// The collapse diagnosis names the criterion that set the step: a fluid particle
    /// moved almost onto its neighbour makes the shifting limit bind (a CFL hint would
    /// mislead there), a fast particle the CFL condition at its speed.
    #[test]
    fn the_binding_criterion_is_named() {
        use crate::config::parse_case;
        use crate::scheme::Simulation;
        let tank = crate::testing::Tank {
            name: "criterion",
            width: 0.5,
            height: 0.75,
            depth: 0.5,
            dx: 0.05,
            t_end: 1.0,
            max_steps: None,
        };
        let case = parse_case(&tank.toml(), "criterion.toml").unwrap();
        let mut sim = Simulation::new(case);
        let (dt, bound) = sim.time_step_and_bound();
        assert!(dt > 0.0 && matches!(bound, Criterion::Cfl { .. } | Criterion::BodyForce));
        let p = &mut sim.particles;
        let fluid: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).collect();
        let (a, b) = (fluid[fluid.len() / 2], fluid[fluid.len() / 2 + 1]);
        // b to 1% of a spacing from a: r^3 falls by 10^6.
        let (xb, yb) = (p.x[b], p.y[b]);
        p.x[b] = p.x[a] + 0.01 * 0.05;
        p.y[b] = p.y[a];
        assert_eq!(sim.time_step_and_bound().1, Criterion::Shifting);
        let p = &mut sim.particles;
        (p.x[b], p.y[b]) = (xb, yb);
        p.u[a] = 1e3;
        assert_eq!(sim.time_step_and_bound().1, Criterion::Cfl { speed: 1e3 });
    }
}

#[cfg(test)]
mod floor_tests {
    use super::*;
    use crate::config::parse_case;
    use crate::neighbours::sorted_lists;
    use crate::scheme::Simulation;
    use proptest::prelude::*;

    /// The smallest minimum-image distance over the pairs of distinct positions, by
    /// brute force (coincident pairs are left out, as the limit's search leaves them).
    fn closest_pair(p: &Particles, period: &Periodicity) -> f64 {
        let mut r_min = f64::INFINITY;
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                let (dx, dy) = period.min_image(p.x[j] - p.x[i], p.y[j] - p.y[i]);
                let r = (dx * dx + dy * dy).sqrt();
                if r > 0.0 {
                    r_min = r_min.min(r);
                }
            }
        }
        r_min
    }

    /// A 12 x 10 lattice of spacing 0.05 on [0, 0.6] x [0, 0.5], each point moved by
    /// `jitter` (in spacings) and given the kind, volume factor and surface flag of
    /// `attrs`, smoothing lengths 0.06-0.07.
    fn jittered(jitter: &[(f64, f64)], attrs: &[(bool, f64, bool)]) -> Particles {
        let mut p = Particles::default();
        for (k, (&(jx, jy), &(fluid, vol, surface))) in jitter.iter().zip(attrs).enumerate() {
            let (x, y) = (
                0.05 * ((k % 12) as f64 + 0.5 + jx),
                0.05 * ((k / 12) as f64 + 0.5 + jy),
            );
            let kind = if fluid { Kind::Fluid } else { Kind::Wall };
            let h = 0.06 + 0.01 * ((k * 7) % 5) as f64 / 4.0;
            let i = p.push(kind, x, y, 0.0025 * vol, h);
            p.colour[i] = if surface { 0.0 } else { 1.0 };
        }
        p
    }

    proptest! {
        /// Checks the two bounds of the skip on random sets: after the lists of a
        /// jittered lattice (mixed kinds, volumes, h and surface flags) and a random
        /// displacement of every particle, with and without periodic sides, the distance
        /// floor is at most the closest pair's distance, and the limit's floor at most
        /// the limit that the search finds.
        #[test]
        fn the_floors_are_below_the_closest_pair_and_the_limit(
            jitter in prop::collection::vec((-0.3..0.3f64, -0.3..0.3f64), 120),
            attrs in prop::collection::vec((prop::bool::weighted(0.8), 0.5..1.5f64, prop::bool::weighted(0.2)), 120),
            moves in prop::collection::vec((-1.0..1.0f64, -1.0..1.0f64), 120),
            amp in 0.0..0.15f64,
            periodic in any::<bool>(),
        ) {
            let period = Periodicity {
                xmin: 0.0, xmax: 0.6, ymin: 0.0, ymax: 0.5,
                periodic_x: periodic, periodic_y: periodic,
            };
            let mut p = jittered(&jitter, &attrs);
            let lists = sorted_lists(&mut p, &period);
            let mut floor = PairFloor::default();
            floor.record(&p, &lists);
            // Displacements up to amp spacings along each axis, kept in the box.
            for (i, &(mx, my)) in moves.iter().enumerate() {
                if p.kind[i] == Kind::Fluid {
                    p.x[i] += 0.05 * amp * mx;
                    p.y[i] += 0.05 * amp * my;
                    period.wrap(&mut p.x[i], &mut p.y[i]);
                }
            }
            let r_lo = floor.distance_floor(&p, &period).unwrap();
            prop_assert!(r_lo <= closest_pair(&p, &period), "r_lo {r_lo}");
            let sh = Shifting { coefficient: 0.05, ..Shifting::default() };
            let bound = shifting_limit_floor(&p, r_lo, &sh, 1.0);
            let limit = shifting_limit(&p, &period, &sh, 1.0, &mut CellGrid::default());
            prop_assert!(bound <= limit, "floor {bound} above the limit {limit}");
        }
    }

    /// Checks that the record describes only the store it was made of: a reorder (the
    /// same positions under other indices), another length, a position gone NaN or an
    /// explicit drop give no floor; at the recorded positions the floor is the closest
    /// listed pair less the slack.
    #[test]
    fn the_record_is_of_its_own_store_only() {
        let period = Periodicity::none();
        let jitter = vec![(0.1, -0.2); 120];
        let attrs = vec![(true, 1.0, false); 120];
        let mut p = jittered(&jitter, &attrs);
        let lists = sorted_lists(&mut p, &period);
        let mut floor = PairFloor::default();
        assert_eq!(floor.distance_floor(&p, &period), None, "nothing recorded");
        floor.record(&p, &lists);
        let r = floor.distance_floor(&p, &period).unwrap();
        // A uniform shift keeps the lattice: the closest pair is one spacing; the slack
        // is 1e-12 relative.
        assert!(r <= 0.05 && r > 0.05 * (1.0 - 1e-11), "floor {r}");
        let mut swapped = p.clone();
        swapped.id.swap(3, 4);
        assert_eq!(floor.distance_floor(&swapped, &period), None, "reordered");
        let mut longer = p.clone();
        longer.push(Kind::Fluid, 0.3, 0.3, 0.0025, 0.065);
        assert_eq!(floor.distance_floor(&longer, &period), None, "longer");
        let mut nan = p.clone();
        nan.x[7] = f64::NAN;
        assert_eq!(floor.distance_floor(&nan, &period), None, "NaN position");
        floor.invalidate();
        assert_eq!(floor.distance_floor(&p, &period), None, "dropped");
    }

    /// Runs a case twice, searching the shifting limit every step and skipping it where
    /// the floor allows, and checks that every step's dt and the final state are the
    /// same bit for bit, that the floor stayed below the limit at every step, and
    /// returns how many steps skipped the search.
    fn same_steps(text: &str, steps: usize) -> usize {
        let case = parse_case(text, "skip.toml").unwrap();
        let mut always = Simulation::new(case.clone());
        always.limit_search = LimitSearch::Always;
        // (`new`'s own first step may have skipped, before the policy was set.)
        let skipped_at_start = always.searches_skipped;
        let mut skip = Simulation::new(case);
        assert_eq!(always.initial_dt.to_bits(), skip.initial_dt.to_bits());
        let mut grid = CellGrid::default();
        for k in 0..steps {
            let (sh, u_ref) = (&skip.case.shifting, skip.params.u_ref);
            let p = &skip.particles;
            if let Some(r_lo) = skip.backend.pair_distance_floor(p, &skip.period) {
                let bound = shifting_limit_floor(p, r_lo, sh, u_ref);
                let limit = shifting_limit(p, &skip.period, sh, u_ref, &mut grid);
                assert!(
                    bound <= limit,
                    "step {k}: floor {bound} above the limit {limit}"
                );
            }
            let a = always.advance().unwrap();
            let b = skip.advance().unwrap();
            assert_eq!(
                a.dt.to_bits(),
                b.dt.to_bits(),
                "step {k}: dt {} and {}",
                a.dt,
                b.dt
            );
        }
        let (a, b) = (&always.particles, &skip.particles);
        for (name, fa, fb) in [
            ("x", &a.x, &b.x),
            ("y", &a.y, &b.y),
            ("u", &a.u, &b.u),
            ("p", &a.p, &b.p),
        ] {
            assert!(
                fa.iter().zip(fb).all(|(s, t)| s.to_bits() == t.to_bits()),
                "{name} differs"
            );
        }
        assert_eq!(always.searches_skipped, skipped_at_start);
        skip.searches_skipped
    }

    /// Checks that skipping the search never changes the step, on a violent case (a
    /// collapsing column, walls and a free surface, the fluid running along the bed)
    /// and on a periodic lattice (Taylor-Green at CFL 0.25, particles wrapping round the
    /// sides), and that the skip happened there (else this would test nothing).
    #[test]
    fn skipping_the_search_never_changes_dt() {
        let column = same_steps(&crate::testing::collapsing_column(0.05), 60);
        let tg = include_str!("../../cases/verification/taylor-green.toml")
            .replace("dx = 0.02", "dx = 0.05")
            .replace("cfl = 0.05", "cfl = 0.25");
        let periodic = same_steps(&tg, 40);
        eprintln!("skipped: column {column} of 61, taylor-green {periodic} of 41");
        assert!(
            column > 0 && periodic > 0,
            "column {column}, taylor-green {periodic}"
        );
    }
}
