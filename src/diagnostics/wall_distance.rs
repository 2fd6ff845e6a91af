//! How close fluid particles come to the walls: the early sign of a particle about to
//! cross one (issue 8, item 3). The distance is that of the particle in front of the wall
//! line at its nearest wall boundary particle, in the tangent-line frame of
//! [`WallFrame`] (Morris, Fox & Zhu 1997): the wall line lies `wall_dist` along that
//! particle's normal.

use crate::neighbours::{CellGrid, Pair};
use crate::particles::{Kind, Particles, Periodicity};
use crate::scheme::boundary::WallFrame;
use rayon::prelude::*;

/// Fluid particles nearer a wall line than a threshold, and the nearest seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallProximity {
    /// Fluid particles closer to a wall line than the threshold (behind it included).
    pub near: usize,
    /// Smallest distance of a fluid particle in front of a wall line (negative: behind
    /// it); infinite when no fluid particle has a wall boundary particle within reach.
    pub min_distance: f64,
}

/// Distance of fluid particle i in front of the wall line at its nearest wall boundary
/// particle among those `grid` finds near it (3 x 3 cells), or None when there is none.
/// `grid` bins all particles in their current order; the walls are at rest, so a grid
/// built earlier in the step still finds them.
pub fn distance_to_wall(
    p: &Particles,
    grid: &CellGrid,
    period: &Periodicity,
    i: usize,
) -> Option<f64> {
    // The nearest wall boundary particle as a pair of i, for `WallFrame::nearest`.
    let mut best: Option<Pair> = None;
    grid.for_each_near(p.x[i], p.y[i], |k| {
        let j = k as usize;
        if j < p.len() && p.kind[j] == Kind::Wall {
            let (dx, dy) = period.min_image(p.x[j] - p.x[i], p.y[j] - p.y[i]);
            let q = Pair {
                j: k,
                dx,
                dy,
                f: 0.0,
            };
            if best.is_none_or(|b| q.r2() < b.r2()) {
                best = Some(q);
            }
        }
    });
    Some(WallFrame::nearest(p, std::slice::from_ref(&best?))?.d_fluid())
}

/// Count the fluid particles i closer to a wall than `threshold(i)` (the run uses a
/// quarter of the particle's own spacing, `setup::Params::spacing`) and find the
/// smallest distance, over the fluid particles `candidate` admits.
///
/// The step admits those with a wall particle in their neighbour list at x*: the cell
/// search costs as much as a neighbour pass, and the others cannot be near a wall. In
/// one step a particle moves less than a support radius, so one that had no wall
/// particle within its support at x* is still more than `threshold` from every wall
/// line, and the nearest particle to a wall is among those admitted whenever any fluid
/// particle is within a support of a wall.
pub fn wall_proximity(
    p: &Particles,
    grid: &CellGrid,
    period: &Periodicity,
    threshold: impl Fn(usize) -> f64 + Sync,
    candidate: impl Fn(usize) -> bool + Sync,
) -> WallProximity {
    // A count and a minimum: any reduction order gives the serial loop's result.
    (0..p.len())
        .into_par_iter()
        .filter(|&i| p.kind[i] == Kind::Fluid && candidate(i))
        .filter_map(|i| Some((i, distance_to_wall(p, grid, period, i)?)))
        .map(|(i, d)| WallProximity {
            near: (d < threshold(i)) as usize,
            min_distance: d,
        })
        .reduce(
            || WallProximity {
                near: 0,
                min_distance: f64::INFINITY,
            },
            |a, b| WallProximity {
                near: a.near + b.near,
                min_distance: a.min_distance.min(b.min_distance),
            },
        )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::parse_case;
    use crate::neighbours;
    use crate::scheme::Simulation;

    /// A tank with walls on the left, right and bottom (dx = 0.1): fluid laid half a
    /// spacing off each wall line.
    fn tank() -> Simulation {
        let text = r#"name = "walls"
[domain]
x = [0.0, 1.0]
y = [0.0, 1.5]
left = "wall"
right = "wall"
bottom = "wall"
top = "open"
[[fluid]]
x = [0.0, 1.0]
y = [0.0, 1.0]
[physics]
re = 100.0
gravity = [0.0, -1.0]
[resolution]
dx = 0.1
[time]
t_end = 0.1
"#;
        Simulation::new(parse_case(text, "walls.toml").unwrap())
    }

    fn grid(p: &Particles, period: &Periodicity) -> CellGrid {
        CellGrid::build(&p.x, &p.y, neighbours::max_support(&p.h), period)
    }

    /// As laid, every fluid particle next to a wall is half a spacing from its line and
    /// none is nearer than a quarter spacing.
    #[test]
    fn laid_fluid_is_half_a_spacing_off_the_walls() {
        let sim = tank();
        let p = &sim.particles;
        let g = grid(p, &sim.period);
        let w = wall_proximity(p, &g, &sim.period, |_| 0.025, |_| true);
        assert_eq!(w.near, 0);
        assert!((w.min_distance - 0.05).abs() < 1e-12, "{}", w.min_distance);
        // A particle in the bottom row is 0.05 above the bed's line y = 0.
        let i = (0..p.len())
            .find(|&i| {
                p.kind[i] == Kind::Fluid
                    && (p.y[i] - 0.05).abs() < 1e-9
                    && (p.x[i] - 0.45).abs() < 1e-9
            })
            .unwrap();
        let d = distance_to_wall(p, &g, &sim.period, i).unwrap();
        assert!((d - 0.05).abs() < 1e-12, "{d}");
    }

    /// The step admits only fluid particles with a wall neighbour at x*; over the first
    /// steps of a collapsing column (fluid runs along the bed) that gives the count and
    /// minimum of the full search.
    #[test]
    fn admitting_particles_with_a_wall_neighbour_changes_nothing() {
        let text = crate::testing::collapsing_column(0.05);
        let mut sim = Simulation::new(parse_case(&text, "column.toml").unwrap());
        for _ in 0..40 {
            sim.advance().unwrap();
            let p = &sim.particles;
            let g = grid(p, &sim.period);
            let all = wall_proximity(p, &g, &sim.period, |_| 0.025, |_| true);
            let lists = &sim.lists;
            let admitted = wall_proximity(
                p,
                &g,
                &sim.period,
                |_| 0.025,
                |i| {
                    lists
                        .of(i)
                        .iter()
                        .any(|q| p.kind[q.j as usize] == Kind::Wall)
                },
            );
            assert!(all.min_distance.is_finite());
            assert_eq!(admitted, all, "step {}", sim.step);
        }
    }

    /// Moving particles toward the walls: 0.02 from the bed and 0.01 behind the right
    /// wall line are counted (threshold 0.025) and the smallest distance is -0.01; a
    /// particle far from every wall has no distance.
    #[test]
    fn particles_near_or_behind_a_wall_are_counted() {
        let mut sim = tank();
        let p = &mut sim.particles;
        let fluid: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).collect();
        let (a, b, c) = (fluid[3], fluid[10], fluid[44]);
        p.x[a] = 0.45;
        p.y[a] = 0.02;
        p.x[b] = 1.01;
        p.y[b] = 0.55;
        // Far from every wall (the open top): no wall particle within reach.
        p.x[c] = 0.5;
        p.y[c] = 1.4;
        let g = grid(p, &sim.period);
        let w = wall_proximity(p, &g, &sim.period, |_| 0.025, |_| true);
        assert_eq!(w.near, 2);
        assert!((w.min_distance + 0.01).abs() < 1e-12, "{}", w.min_distance);
        assert!((distance_to_wall(p, &g, &sim.period, a).unwrap() - 0.02).abs() < 1e-12);
        assert_eq!(distance_to_wall(p, &g, &sim.period, c), None);
    }
}
