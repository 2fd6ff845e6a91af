//! Time-step criteria of the explicit parts of the step (see `config::schema::Time`).

use crate::config::Shifting;
use crate::neighbours::{max_support, CellGrid};
use crate::particles::{Kind, Particles, Periodicity};
use rayon::prelude::*;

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
