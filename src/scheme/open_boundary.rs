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
    /// The elevation absorption layer before the outlet (eqs. 28-29) and the level it
    /// relaxes to, if the case has one of length > 0.
    pub outlet_layer: Option<(Layer, f64)>,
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
            // Lane occupancy and the x of each lane's last (upstream-most) particle.
            let (count, back) = (&mut work.count, &mut work.back);
            count.clear();
            count.resize(lanes.len(), 0);
            back.clear();
            back.resize(lanes.len(), x_in);
            for i in 0..n {
                if p.kind[i].is_inlet() {
                    let l = p.lane[i] as usize;
                    count[l] += 1;
                    back[l] = back[l].min(p.x[i]);
                }
            }
            for i in 0..n {
                if p.kind[i] == Kind::Outlet && p.x[i] >= x_out + len {
                    let l = (0..lanes.len())
                        .min_by(|&a, &b| count[a].cmp(&count[b]).then(back[b].total_cmp(&back[a])))
                        .expect("an inlet has lanes");
                    let x = if count[l] == 0 {
                        x_in - 0.5 * ob.dx
                    } else {
                        back[l] - ob.dx
                    };
                    p.kind[i] = Kind::InletDummy;
                    p.x[i] = x;
                    p.y[i] = lanes[l];
                    p.u[i] = inlet_velocity(case, lanes[l]);
                    p.v[i] = 0.0;
                    p.lane[i] = l as u32;
                    p.colour[i] = 1.0;
                    count[l] += 1;
                    back[l] = x;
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
