//! Inlet by particle melting, outlet buffer, and mass conservation by recycling
//! (paper section 2.3, Fig. 1). The particle count never changes: particles only
//! change kind.

use super::absorption::Layer;
use crate::config::{Absorption, Case, Side};
use crate::kernel;
use crate::neighbours::CellGrid;
use crate::particles::{Kind, Particles, Periodicity, NO_LINK};
use crate::setup::{edge_rows, inlet_velocity};

/// Geometry of the open boundaries of a case.
#[derive(Debug, Clone, Copy)]
pub struct OpenBoundaries {
    /// Inlet line x (left side), if any.
    pub inlet: Option<f64>,
    /// Outlet line x (right side) and buffer length, if any.
    pub outlet: Option<(f64, f64)>,
    pub dx: f64,
    /// The velocity absorption layer after the inlet (eqs. 27-28), if the case has one
    /// of length > 0.
    pub inlet_layer: Option<Layer>,
    /// The absorption layer before the outlet (eqs. 28-29) and the level it relaxes the
    /// surface to, if the case has one of length > 0.
    pub outlet_layer: Option<(Layer, f64)>,
    /// Whether the outlet layer relaxes the velocity too (`Absorption::velocity`).
    pub outlet_layer_velocity: bool,
}

impl OpenBoundaries {
    pub fn of(case: &Case, h: f64) -> Self {
        let d = &case.domain;
        let inlet = (d.left == Side::Inlet).then_some(d.x[0]);
        let outlet = (d.right == Side::Outlet).then_some(d.x[1]);
        let layer = |line: f64, inward: f64, a: &Absorption| {
            (a.length > 0.0).then_some(Layer {
                line,
                length: a.length,
                inward,
                exponent: a.exponent,
                shape: a.weight,
            })
        };
        let inlet_layer = inlet.zip(case.inlet.as_ref()).and_then(|(x, i)| {
            let a = i.absorption.as_ref()?;
            layer(x, 1.0, a)
        });
        let outlet_layer = outlet.and_then(|x| {
            let l = layer(x, -1.0, case.outlet.absorption.as_ref()?)?;
            Some((l, still_water_level_at(case, x)?))
        });
        OpenBoundaries {
            inlet,
            outlet: outlet.map(|x| (x, case.outlet.buffer_supports * 4.0 * h)),
            dx: case.resolution.dx,
            inlet_layer,
            outlet_layer,
            outlet_layer_velocity: case.outlet.absorption.as_ref().is_some_and(|a| a.velocity),
        }
    }
}

/// The still-water level at the vertical line `x`: the top particle row of the fluid
/// regions that touch it (where the free-surface condition p = 0 holds at the start), or
/// None when no region does.
pub fn still_water_level_at(case: &Case, x: f64) -> Option<f64> {
    edge_rows(case, x).into_iter().reduce(f64::max)
}

/// Inlet particles move at the prescribed velocity (set it, so every stage sees it).
pub fn set_inlet_velocity(p: &mut Particles, case: &Case) {
    for i in 0..p.len() {
        if p.kind[i].is_inlet() {
            p.u[i] = inlet_velocity(case, p.y[i]);
            p.v[i] = 0.0;
        }
    }
}

/// Outlet particle velocity (section 2.3): drag the particle horizontally to the outlet
/// line and interpolate from the fluid over the half of the support inside the domain,
/// u_o = sum_j u_j W_oj V_j / sum_j W_oj V_j (normalised, Kazemi et al. 2017).
pub fn interpolate_outlet(p: &mut Particles, grid: &CellGrid, period: &Periodicity, x_out: f64) {
    let n = p.len();
    for i in 0..n {
        if p.kind[i] != Kind::Outlet {
            continue;
        }
        let (xo, yo) = (x_out, p.y[i]);
        let (mut su, mut sv, mut sw) = (0.0, 0.0, 0.0);
        grid.for_each_near(xo, yo, |k| {
            let j = k as usize;
            if p.kind[j] != Kind::Fluid || p.x[j] > x_out {
                return;
            }
            let (dx, dy) = period.min_image(p.x[j] - xo, p.y[j] - yo);
            let w = kernel::w(dx.hypot(dy), p.h[j]) * p.vol[j];
            su += w * p.u[j];
            sv += w * p.v[j];
            sw += w;
        });
        if sw > 0.0 {
            p.u[i] = su / sw;
            p.v[i] = sv / sw;
        }
    }
}

/// What the kind updates did in one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Transfers {
    pub melted: usize,
    pub to_outlet: usize,
    pub recycled: usize,
}

/// Per-lane counts of [`transfer`], kept between steps so that their storage is reused.
#[derive(Debug, Clone, Default)]
pub struct LaneWork {
    count: Vec<usize>,
    back: Vec<f64>,
    front: Vec<usize>,
}

/// Kind changes at the end of a step: an inlet boundary particle that crossed the inlet
/// line melts into fluid; fluid that crossed the outlet line becomes an outlet particle,
/// and an outlet particle that moved back across it becomes fluid again;
/// an outlet particle past the buffer is recycled to the inlet as a dummy of the lane with
/// the fewest particles (ties: the lane whose last particle is nearest the inlet line),
/// one spacing behind that lane's last particle. Then in each lane the particle nearest
/// the inlet line is the boundary particle and the others are its dummies.
///
/// The way back is the paper's rule read both ways (section 2.3: a particle is an outlet
/// particle because it lies beyond the outlet line). One way only, the outlet line was
/// a ratchet: where the flow at the line is not outward (still water, whose velocity
/// there is noise about zero), every excursion past the line was kept, outlet particles
/// drifted back into the domain with the interpolated velocity, never fluid again, and
/// crowded the fluid until the shifting limit collapsed the step (still water 2 long,
/// t = 22.9: `cargo run --release --example channel_probe -- 2 40 0 0.5`). A stream that
/// leaves the domain (every case with an outlet before the free-surface channel) has
/// no outlet particle behind the line, so the rule does not act there.
pub fn transfer(
    p: &mut Particles,
    ob: &OpenBoundaries,
    case: &Case,
    lanes: &[f64],
    work: &mut LaneWork,
) -> Transfers {
    let mut t = Transfers::default();
    let n = p.len();
    if let Some(x_in) = ob.inlet {
        for i in 0..n {
            if p.kind[i].is_inlet() && p.x[i] >= x_in {
                p.kind[i] = Kind::Fluid;
                p.link[i] = NO_LINK;
                p.lane[i] = NO_LINK;
                p.colour[i] = 1.0;
                t.melted += 1;
            }
        }
    }
    if let Some((x_out, len)) = ob.outlet {
        for i in 0..n {
            if p.kind[i] == Kind::Fluid && p.x[i] >= x_out {
                p.kind[i] = Kind::Outlet;
                t.to_outlet += 1;
            } else if p.kind[i] == Kind::Outlet && p.x[i] < x_out {
                // Back across the outlet line: fluid again (not counted in `Transfers`).
                p.kind[i] = Kind::Fluid;
            }
        }
        if let Some(x_in) = ob.inlet {
            lane_occupancy(p, x_in, lanes.len(), work);
            for i in 0..n {
                if p.kind[i] == Kind::Outlet && p.x[i] >= x_out + len {
                    let (l, x) = reserve_slot(work, x_in, ob.dx);
                    p.kind[i] = Kind::InletDummy;
                    p.x[i] = x;
                    p.y[i] = lanes[l];
                    p.u[i] = inlet_velocity(case, lanes[l]);
                    p.v[i] = 0.0;
                    p.lane[i] = l as u32;
                    p.colour[i] = 1.0;
                    t.recycled += 1;
                }
            }
        }
    }
    if ob.inlet.is_some() {
        designate_lanes_with(p, lanes.len(), &mut work.front);
    }
    t
}

/// In each lane the inlet particle nearest the inlet line is the boundary particle; the
/// others are dummies linked to it. `front` is storage for each lane's front particle.
pub fn designate_lanes_with(p: &mut Particles, lanes: usize, front: &mut Vec<usize>) {
    front.clear();
    front.resize(lanes, usize::MAX);
    for i in 0..p.len() {
        if p.kind[i].is_inlet() {
            let l = p.lane[i] as usize;
            if front[l] == usize::MAX || p.x[i] > p.x[front[l]] {
                front[l] = i;
            }
        }
    }
    for i in 0..p.len() {
        if p.kind[i].is_inlet() {
            let f = front[p.lane[i] as usize];
            if f == i {
                p.kind[i] = Kind::InletBoundary;
                p.link[i] = NO_LINK;
            } else {
                p.kind[i] = Kind::InletDummy;
                p.link[i] = f as u32;
            }
        }
    }
}

/// The free-surface elevation where a disturbance enters the inlet absorption layer:
/// over the band one layer length wide just downstream of the layer, the mean, over its
/// columns of width dx that hold a free-surface fluid particle, of the highest such
/// particle (the top of each water column, so that a particle flagged on the surface
/// under a splash or at a bubble does not pull the mean down). Not inside the layer:
/// there eq. (27) relaxes v to 0 with gamma near 1 (0.95 at its middle), so the surface
/// in the layer is held at the inlet's own level and only moves where gamma falls to 0
/// at its inner end. None without an inlet, an inlet layer or a surface particle in the
/// band. `tops` is storage per column.
pub fn inlet_layer_level(p: &Particles, ob: &OpenBoundaries, tops: &mut Vec<f64>) -> Option<f64> {
    let layer = ob.inlet_layer?;
    let x0 = ob.inlet? + layer.length;
    let columns = (layer.length / ob.dx).ceil().max(1.0) as usize;
    tops.clear();
    tops.resize(columns, f64::NEG_INFINITY);
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid || !p.is_free_surface(i) {
            continue;
        }
        let c = ((p.x[i] - x0) / ob.dx).floor();
        if c >= 0.0 && (c as usize) < columns {
            let t = &mut tops[c as usize];
            *t = t.max(p.y[i]);
        }
    }
    let (sum, n) = tops
        .iter()
        .filter(|t| t.is_finite())
        .fold((0.0, 0usize), |(s, n), &t| (s + t, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// The moving inlet level of section 2.7 (after the paper's ref. [41]): "if the
/// free-surface level increase is equal or larger than the initial particle spacing, a
/// further particle layer is added, and vice versa", the level measured where the
/// disturbance enters the inlet absorption layer ([`inlet_layer_level`]). The inlet's own
/// level is its top lane (in still water the top lane and the fluid's top row are one
/// row). At most one lane a step changes; the band of one spacing between adding and
/// removing keeps the level from chattering on the surface particles' jitter.
///
/// - Adding: the new lane, one spacing above the top lane, takes `layers` + 1 particles
///   (its boundary particle and the dummies of a full kernel support) from the reserve:
///   each from the upstream end of the lane holding most, none taken from a lane left
///   with fewer than `layers` + 1. Without enough reserve nothing is added this step (the
///   outlet's recycling refills the reserve). The new particles move at the inlet
///   velocity at their height ("the same damping model": eq. 27 with gamma = 1 there).
/// - Removing: the top lane's particles join the reserve behind the lanes holding
///   fewest, as recycled particles do (the lowest lane is never removed).
///
/// The particle count never changes. Returns +1 for a lane added, -1 for one removed and
/// 0 otherwise.
pub fn adjust_inlet_level(
    p: &mut Particles,
    ob: &OpenBoundaries,
    case: &Case,
    lanes: &mut Vec<f64>,
    layers: usize,
    work: &mut LaneWork,
) -> i32 {
    let moving = case.inlet.as_ref().is_some_and(|i| i.moving_level);
    let (true, Some(&top)) = (moving && ob.inlet.is_some(), lanes.last()) else {
        return 0;
    };
    let Some(level) = inlet_layer_level(p, ob, &mut work.back) else {
        return 0;
    };
    let dx = ob.dx;
    // Half a part in 1e9 of a spacing of slack: a level exactly one spacing up is "equal".
    let slack = 1e-9 * dx;
    let change = if level >= top + dx - slack {
        add_lane(p, ob, case, lanes, layers, work)
    } else if level <= top - dx + slack && lanes.len() > 1 {
        remove_top_lane(p, ob, case, lanes, work);
        -1
    } else {
        0
    };
    if change != 0 {
        designate_lanes_with(p, lanes.len(), &mut work.front);
    }
    change
}

/// Count the inlet particles of each of the first `lanes` lanes, and each one's
/// upstream-most x (x_in when empty), into `work`.
fn lane_occupancy(p: &Particles, x_in: f64, lanes: usize, work: &mut LaneWork) {
    let (count, back) = (&mut work.count, &mut work.back);
    count.clear();
    count.resize(lanes, 0);
    back.clear();
    back.resize(lanes, x_in);
    for i in 0..p.len() {
        let l = p.lane[i] as usize;
        if p.kind[i].is_inlet() && l < lanes {
            count[l] += 1;
            back[l] = back[l].min(p.x[i]);
        }
    }
}

/// Where a particle joins the reserve (section 2.3, Fig. 1): the lane holding fewest
/// (ties: the one whose last particle is nearest the inlet line), one spacing behind its
/// last particle, or half a spacing behind the line in an empty lane. Counts it in.
fn reserve_slot(work: &mut LaneWork, x_in: f64, dx: f64) -> (usize, f64) {
    let (count, back) = (&mut work.count, &mut work.back);
    let l = (0..count.len())
        .min_by(|&a, &b| count[a].cmp(&count[b]).then(back[b].total_cmp(&back[a])))
        .expect("an inlet has lanes");
    let x = if count[l] == 0 {
        x_in - 0.5 * dx
    } else {
        back[l] - dx
    };
    count[l] += 1;
    back[l] = x;
    (l, x)
}

/// [`adjust_inlet_level`]'s new lane on top: +1, or 0 when the reserve is short.
fn add_lane(
    p: &mut Particles,
    ob: &OpenBoundaries,
    case: &Case,
    lanes: &mut Vec<f64>,
    layers: usize,
    work: &mut LaneWork,
) -> i32 {
    let (x_in, dx) = (ob.inlet.expect("an inlet"), ob.dx);
    let need = layers + 1;
    lane_occupancy(p, x_in, lanes.len(), work);
    let spare: usize = work.count.iter().map(|&c| c.saturating_sub(need)).sum();
    if spare < need {
        return 0;
    }
    let (lane, y) = (lanes.len(), lanes[lanes.len() - 1] + dx);
    let u = inlet_velocity(case, y);
    for c in 0..need {
        // The donor holds most (ties: the lowest lane); spare >= need keeps it above need.
        let count = &mut work.count;
        let d = (0..lane)
            .max_by(|&a, &b| count[a].cmp(&count[b]).then(b.cmp(&a)))
            .expect("an inlet has lanes");
        let i = (0..p.len())
            .filter(|&i| p.kind[i].is_inlet() && p.lane[i] as usize == d)
            .min_by(|&a, &b| p.x[a].total_cmp(&p.x[b]))
            .expect("the donor holds particles");
        count[d] -= 1;
        p.kind[i] = Kind::InletDummy;
        p.x[i] = x_in - (c as f64 + 0.5) * dx;
        p.y[i] = y;
        p.u[i] = u;
        p.v[i] = 0.0;
        // The lane is the surface row: p = 0 until its first solve.
        p.p[i] = 0.0;
        p.lane[i] = lane as u32;
        p.colour[i] = 1.0;
    }
    lanes.push(y);
    1
}

/// [`adjust_inlet_level`]'s removal of the top lane: its particles join the reserve of
/// the others ([`reserve_slot`]).
fn remove_top_lane(
    p: &mut Particles,
    ob: &OpenBoundaries,
    case: &Case,
    lanes: &mut Vec<f64>,
    work: &mut LaneWork,
) {
    let (x_in, dx) = (ob.inlet.expect("an inlet"), ob.dx);
    let top = lanes.len() - 1;
    lane_occupancy(p, x_in, top, work);
    for i in 0..p.len() {
        if p.kind[i].is_inlet() && p.lane[i] as usize == top {
            let (l, x) = reserve_slot(work, x_in, dx);
            p.kind[i] = Kind::InletDummy;
            p.x[i] = x;
            p.y[i] = lanes[l];
            p.u[i] = inlet_velocity(case, lanes[l]);
            p.v[i] = 0.0;
            p.lane[i] = l as u32;
            p.colour[i] = 1.0;
        }
    }
    lanes.pop();
}

/// The inlet lanes of a particle store: the case's, continued upward one spacing apart
/// or cut to the lanes its inlet particles occupy, so that a checkpoint taken after
/// [`adjust_inlet_level`] changed them resumes with the same lanes (the top lane is
/// never empty: it is made full and refilled first by recycling).
pub fn lanes_of(case: &Case, p: &Particles) -> Vec<f64> {
    let mut lanes = crate::setup::inlet_lanes(case);
    let occupied = (0..p.len())
        .filter(|&i| p.kind[i].is_inlet())
        .map(|i| p.lane[i] as usize + 1)
        .max();
    if let (Some(n), Some(&last)) = (occupied, lanes.last()) {
        let dx = case.resolution.dx;
        let base = lanes.len();
        lanes.extend((base..n).map(|k| last + (k + 1 - base) as f64 * dx));
        lanes.truncate(n);
    }
    lanes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::parse_case;
    use crate::scheme::Simulation;

    /// Still water 1 deep in the open channel (dx 0.1, inlet layer 0.5 long), and the
    /// inlet level's inputs.
    fn channel(tables: &str) -> Simulation {
        let text = crate::testing::open_channel(
            2.0,
            false,
            &format!("[inlet]\nvelocity = 0.0\nabsorption = {{ length = 0.5 }}\n{tables}"),
        );
        Simulation::new(parse_case(&text, "c.toml").unwrap())
    }

    /// Raise every free-surface fluid particle of the band past the inlet layer (0.5 to
    /// 1.0 from the inlet line) by `by`.
    fn lift_layer_surface(sim: &mut Simulation, by: f64) {
        let (p, x_in) = (&mut sim.particles, sim.open.inlet.unwrap());
        for i in 0..p.len() {
            let x = p.x[i] - x_in;
            if p.kind[i] == Kind::Fluid && p.is_free_surface(i) && (0.5..1.0).contains(&x) {
                p.y[i] += by;
            }
        }
    }

    fn adjust(sim: &mut Simulation, work: &mut LaneWork) -> i32 {
        let layers = sim.params.dummy_layers;
        adjust_inlet_level(
            &mut sim.particles,
            &sim.open,
            &sim.case,
            &mut sim.lanes,
            layers,
            work,
        )
    }

    /// Inlet particles of each lane, by lane.
    fn per_lane(sim: &Simulation) -> Vec<Vec<usize>> {
        let p = &sim.particles;
        let mut v = vec![Vec::new(); sim.lanes.len()];
        for i in (0..p.len()).filter(|&i| p.kind[i].is_inlet()) {
            v[p.lane[i] as usize].push(i);
        }
        v
    }

    /// Every lane holds a boundary particle at the front and at least a kernel support
    /// of particles, on its own height, and its dummies link to its boundary particle.
    fn assert_lanes_whole(sim: &Simulation) {
        let (p, x_in, dx) = (&sim.particles, sim.open.inlet.unwrap(), sim.params.dx);
        for (l, ids) in per_lane(sim).iter().enumerate() {
            assert!(
                ids.len() > sim.params.dummy_layers,
                "lane {l}: {}",
                ids.len()
            );
            let b: Vec<usize> = ids
                .iter()
                .copied()
                .filter(|&i| p.kind[i] == Kind::InletBoundary)
                .collect();
            assert_eq!(b.len(), 1, "lane {l}");
            for &i in ids {
                assert_eq!(p.y[i], sim.lanes[l], "lane {l}");
                assert!(p.x[i] < x_in && p.x[i] <= p.x[b[0]]);
                if i != b[0] {
                    assert_eq!(p.link[i] as usize, b[0]);
                }
            }
            // The front stands half a spacing behind the line (as laid out), to round-off.
            assert!((p.x[b[0]] - (x_in - 0.5 * dx)).abs() < 1e-12 || ids.len() > 1);
        }
    }

    /// The lane rule of section 2.7, both ways and its band: a surface a spacing above
    /// the top lane adds one (filled from the reserve, the count kept, the lanes whole,
    /// the new lane's particles at the inlet velocity and with p = 0), one just under a
    /// spacing changes nothing, and one a spacing below the (new) top removes it again;
    /// `lanes_of` recovers the lanes from the store after each change (resume).
    #[test]
    fn the_inlet_level_follows_the_surface_over_the_inlet_layer() {
        let mut sim = channel("");
        let mut work = LaneWork::default();
        let (n, lanes0, dx) = (sim.particles.len(), sim.lanes.clone(), sim.params.dx);
        assert_eq!(adjust(&mut sim, &mut work), 0, "still water");
        // 0.99 dx up: inside the band.
        lift_layer_surface(&mut sim, 0.99 * dx);
        assert_eq!(adjust(&mut sim, &mut work), 0);
        // A spacing up: one lane more.
        lift_layer_surface(&mut sim, 0.01 * dx);
        assert_eq!(adjust(&mut sim, &mut work), 1);
        assert_eq!(sim.lanes.len(), lanes0.len() + 1);
        let top = *sim.lanes.last().unwrap();
        assert!((top - (lanes0.last().unwrap() + dx)).abs() < 1e-12);
        assert_eq!(sim.particles.len(), n);
        assert_lanes_whole(&sim);
        let new = &per_lane(&sim)[lanes0.len()];
        assert_eq!(new.len(), sim.params.dummy_layers + 1);
        for &i in new {
            assert_eq!(sim.particles.p[i], 0.0);
            assert_eq!(sim.particles.u[i], 0.0, "the inlet velocity, here 0");
        }
        assert_eq!(lanes_of(&sim.case, &sim.particles), sim.lanes);
        // The surface a spacing under the new top lane (back where it was): removed.
        lift_layer_surface(&mut sim, -dx);
        assert_eq!(adjust(&mut sim, &mut work), -1);
        assert_eq!(sim.lanes, lanes0);
        assert_eq!(sim.particles.len(), n);
        assert_lanes_whole(&sim);
        assert_eq!(lanes_of(&sim.case, &sim.particles), lanes0);
        // And a spacing under the case's top lane: removed below the case's lanes.
        lift_layer_surface(&mut sim, -dx);
        assert_eq!(adjust(&mut sim, &mut work), -1);
        assert_eq!(sim.lanes[..], lanes0[..lanes0.len() - 1]);
        assert_lanes_whole(&sim);
        assert_eq!(lanes_of(&sim.case, &sim.particles), sim.lanes);
    }

    /// `moving_level = false` fixes the level; a reserve too short for a new lane's
    /// support adds nothing (and takes nothing).
    #[test]
    fn a_fixed_level_or_a_short_reserve_adds_no_lane() {
        for tables in ["moving_level = false\n", "reserve_columns = 0\n"] {
            let mut sim = channel(tables);
            let mut work = LaneWork::default();
            let (before, lanes0) = (sim.particles.clone(), sim.lanes.clone());
            let by = 1.5 * sim.params.dx;
            lift_layer_surface(&mut sim, by);
            let lifted = sim.particles.clone();
            assert_eq!(adjust(&mut sim, &mut work), 0, "{tables}");
            assert_eq!(sim.lanes, lanes0);
            assert_eq!(sim.particles.x, lifted.x);
            assert_eq!(sim.particles.kind, before.kind);
        }
    }
}
