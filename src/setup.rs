//! Initial particle layout from a checked case: fluid lattice, walls of boundary
//! particles with dummy layers (paper section 2.3), initial fields.

use crate::blasius;
use crate::config::{Body, Case, InitialPressure, InitialVelocity, Side};
use crate::particles::{Kind, Particles, Periodicity};
use crate::zones::{self, Layout};
use std::f64::consts::PI;

/// Derived numbers of a case that every stage needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub dx: f64,
    pub h: f64,
    /// Kinematic viscosity 1/Re (non-dimensional, paper eq. 2).
    pub nu: f64,
    pub gx: f64,
    pub gy: f64,
    pub u_ref: f64,
    pub dummy_layers: usize,
}

impl Params {
    pub fn of(case: &Case) -> Params {
        let dx = case.resolution.dx;
        let h = case.resolution.h_over_dx * dx;
        let layers = if case.resolution.dummy_layers > 0 {
            case.resolution.dummy_layers
        } else {
            (2.0 * case.resolution.h_over_dx).ceil() as usize
        };
        Params {
            dx,
            h,
            nu: 1.0 / case.physics.re,
            gx: case.physics.gravity[0],
            gy: case.physics.gravity[1],
            u_ref: case.physics.reference_velocity,
            dummy_layers: layers,
        }
    }

    /// The particle spacing that goes with smoothing length `h`: `dx` times h / h_0.
    /// Refinement zones (`crate::zones`) give each level its own spacing and h, in the
    /// ratio of level 0; a particle of level 0 gets `dx` itself (h / h_0 is exactly 1),
    /// so a case without zones is unchanged bit for bit.
    #[inline]
    pub fn spacing(&self, h: f64) -> f64 {
        self.dx * (h / self.h)
    }
}

pub fn periodicity(case: &Case) -> Periodicity {
    let d = &case.domain;
    Periodicity {
        xmin: d.x[0],
        xmax: d.x[1],
        ymin: d.y[0],
        ymax: d.y[1],
        periodic_x: d.left == Side::Periodic,
        periodic_y: d.bottom == Side::Periodic,
    }
}

/// Lay out all particles of a case.
pub fn build(case: &Case) -> Particles {
    let pr = Params::of(case);
    let mut p = Particles::default();
    let (dx, h, vol) = (pr.dx, pr.h, pr.dx * pr.dx);
    let zones = Layout::of(case);
    for region in &case.fluid {
        let nx = ((region.x[1] - region.x[0]) / dx).round().max(1.0) as usize;
        let ny = ((region.y[1] - region.y[0]) / dx).round().max(1.0) as usize;
        let height = region.y[1] - region.y[0];
        // Top particle layer: where p = 0 is imposed by the free-surface condition.
        let top = region.y[0] + (ny as f64 - 0.5) * dx;
        for a in 0..nx {
            let x = region.x[0] + (a as f64 + 0.5) * dx;
            let eta = region
                .surface_wave
                .map(|w| w.amplitude * (w.wavenumber * (x - region.x[0])).cos())
                .unwrap_or(0.0);
            let stretch = 1.0 + eta / height;
            for b in 0..ny {
                let y0 = region.y[0] + (b as f64 + 0.5) * dx;
                let y = region.y[0] + (y0 - region.y[0]) * stretch;
                if inside_body(case, x, y) || zones.level_at(x, y) > 0 {
                    continue;
                }
                let i = p.push(Kind::Fluid, x, y, vol, h);
                let (u, v) = initial_velocity(case, x, y);
                p.u[i] = u;
                p.v[i] = v;
                p.p[i] =
                    initial_pressure(case, &pr, x, y, region.y[0] + (top - region.y[0]) * stretch);
            }
        }
    }
    add_zone_particles(case, &pr, &zones, &mut p);
    let first_wall = p.len();
    add_open_boundaries(case, &pr, &mut p);
    add_walls(case, &pr, &mut p);
    add_bodies(case, &pr, &zones, &mut p);
    if case.physics.initial_pressure == InitialPressure::Hydrostatic {
        // Walls continue the hydrostatic field of the highest fluid surface; zero above it.
        let top = case
            .fluid
            .iter()
            .map(|r| r.y[0] + (((r.y[1] - r.y[0]) / dx).round() - 0.5) * dx)
            .fold(f64::NEG_INFINITY, f64::max);
        for i in first_wall..p.len() {
            p.p[i] = (pr.gy * (p.y[i] - top)).max(0.0);
        }
    }
    p
}

/// The fluid particles of the refinement zones (paper section 2.8): each zone's lattice
/// (its rectangle in nx by ny cells of about its level's spacing, `zones::Rect`), one
/// particle at the centre of each cell that lies in a fluid region, outside the finer
/// zones and the bodies, with the cell's area as volume and its level's smoothing length.
/// The initial pressure is that of the fluid region the cell lies in; a cell above that
/// region's top particle layer holds the free surface's p = 0.
fn add_zone_particles(case: &Case, pr: &Params, zones: &Layout, p: &mut Particles) {
    for r in &zones.rects {
        let (sx, sy) = r.pitch();
        let h = zones::level_h(pr.h, r.level);
        for a in 0..r.nx {
            let x = r.x[0] + (a as f64 + 0.5) * sx;
            for b in 0..r.ny {
                let y = r.y[0] + (b as f64 + 0.5) * sy;
                let region = case
                    .fluid
                    .iter()
                    .find(|f| x >= f.x[0] && x < f.x[1] && y >= f.y[0] && y < f.y[1]);
                let Some(region) = region else { continue };
                if zones.level_at(x, y) != r.level || inside_body(case, x, y) {
                    continue;
                }
                let i = p.push(Kind::Fluid, x, y, sx * sy, h);
                let (u, v) = initial_velocity(case, x, y);
                p.u[i] = u;
                p.v[i] = v;
                let ny = ((region.y[1] - region.y[0]) / pr.dx).round();
                let top = region.y[0] + (ny - 0.5) * pr.dx;
                let p0 = initial_pressure(case, pr, x, y, top);
                p.p[i] = if case.physics.initial_pressure == InitialPressure::Hydrostatic {
                    p0.max(0.0)
                } else {
                    p0
                };
            }
        }
    }
}

fn initial_velocity(case: &Case, x: f64, y: f64) -> (f64, f64) {
    let u0 = case.physics.reference_velocity;
    match case.physics.initial_velocity {
        InitialVelocity::Rest => (0.0, 0.0),
        InitialVelocity::Uniform => (u0, 0.0),
        InitialVelocity::TaylorGreen => (
            -u0 * (2.0 * PI * x).cos() * (2.0 * PI * y).sin(),
            u0 * (2.0 * PI * x).sin() * (2.0 * PI * y).cos(),
        ),
    }
}

fn initial_pressure(case: &Case, pr: &Params, x: f64, y: f64, top: f64) -> f64 {
    let u0 = case.physics.reference_velocity;
    match case.physics.initial_pressure {
        InitialPressure::Zero => 0.0,
        // p = rho g . (x - x_top) with the zero at the top particle layer.
        InitialPressure::Hydrostatic => pr.gy * (y - top),
        InitialPressure::TaylorGreen => {
            -0.25 * u0 * u0 * ((4.0 * PI * x).cos() + (4.0 * PI * y).cos())
        }
    }
}

/// Walls on the sides marked `wall`: boundary particles half a spacing behind the wall
/// line (so the wall line lies midway between them and the first fluid layer), then
/// `dummy_layers` dummies along the outward normal. Where two walls meet, the corner
/// point of the first layer (half a spacing behind both wall lines) is a boundary
/// particle with the diagonal normal, its wall line through the domain's corner; the
/// rest of the corner is filled with dummies linked to the nearest boundary particle.
///
/// A boundary particle's row (section 2.3) answers for fluid that approaches it. With
/// the corner point a dummy, fluid running into the corner (the dam break's jet down
/// the far wall at impact) passed below the last boundary particle of one wall and
/// beside the last of the other, moving away from both; both rows saw expansion, their
/// contact bound held them at the static value (`scheme::contact`), the dummy between
/// took a linked wall's pressure, and nothing pushed the fluid back (issue 8: dam
/// break at dx = 0.02, t = 2.24, a particle at speed 5 through the bed at x = 4.016:
/// `WDIV=1 TRACK=4908 cargo run --release --example dam_trace`, which prints each
/// wall row's divergence and the particle's part in it).
fn add_walls(case: &Case, pr: &Params, p: &mut Particles) {
    let d = &case.domain;
    let dx = pr.dx;
    let layers = pr.dummy_layers;
    let vol = dx * dx;
    let ext = (layers + 1) as f64 * dx;
    let first_wall = p.len();
    let is_wall = |s: Side| s == Side::Wall;
    // Each wall: (side, normal into the fluid, wall-line coordinate).
    struct W {
        horizontal: bool,
        line: f64,
        nx: f64,
        ny: f64,
        lo: f64,
        hi: f64,
        lo_corner: bool,
        hi_corner: bool,
    }
    // Horizontal walls continue under the inlet lanes and the outlet buffer, so the fluid
    // there keeps full support (and the inlet reserve a floor to slide on).
    let (lo_x, hi_x) = horizontal_wall_extent(case, pr);
    let mut walls = Vec::new();
    if is_wall(d.bottom) {
        walls.push(W {
            horizontal: true,
            line: d.y[0],
            nx: 0.0,
            ny: 1.0,
            lo: lo_x,
            hi: hi_x,
            lo_corner: is_wall(d.left),
            hi_corner: is_wall(d.right),
        });
    }
    if is_wall(d.top) {
        walls.push(W {
            horizontal: true,
            line: d.y[1],
            nx: 0.0,
            ny: -1.0,
            lo: lo_x,
            hi: hi_x,
            lo_corner: is_wall(d.left),
            hi_corner: is_wall(d.right),
        });
    }
    if is_wall(d.left) {
        walls.push(W {
            horizontal: false,
            line: d.x[0],
            nx: 1.0,
            ny: 0.0,
            lo: d.y[0],
            hi: d.y[1],
            lo_corner: false,
            hi_corner: false,
        });
    }
    if is_wall(d.right) {
        walls.push(W {
            horizontal: false,
            line: d.x[1],
            nx: -1.0,
            ny: 0.0,
            lo: d.y[0],
            hi: d.y[1],
            lo_corner: false,
            hi_corner: false,
        });
    }
    let mut corner_dummies = Vec::new();
    let beyond = outlet_lattice_end(case, pr);
    for w in &walls {
        let n_along = ((w.hi - w.lo) / dx).round() as isize;
        // The boundary particle of each column (by a - a0), for the bed beyond the
        // outlet buffer's end, whose columns are the mirror images of those before it.
        let mut column_boundary: Vec<usize> = Vec::new();
        let (a0, a1) = (
            if w.lo_corner {
                -((ext / dx).round() as isize)
            } else {
                0
            },
            if w.hi_corner {
                n_along + (ext / dx).round() as isize
            } else {
                n_along
            },
        );
        for a in a0..a1 {
            let s = w.lo + (a as f64 + 0.5) * dx;
            let in_range = a >= 0 && a < n_along;
            let mut boundary = usize::MAX;
            // Beyond the outlet buffer's end: dummies of the mirror column's boundary
            // particle (`outlet_lattice_end`).
            let mirror = beyond.filter(|&x_w| w.horizontal && s > x_w).map(|x_w| {
                let am = ((2.0 * x_w - w.lo) / dx - 0.5).round() as isize - a;
                column_boundary[(am - a0) as usize]
            });
            for k in 0..=layers {
                let off = (k as f64 + 0.5) * dx;
                let (x, y) = if w.horizontal {
                    (s, w.line - off * w.ny)
                } else {
                    (w.line - off * w.nx, s)
                };
                // The corner point of the first layer is a boundary particle of its own,
                // facing the corner along the diagonal (see `add_walls`).
                let corner = k == 0
                    && w.horizontal
                    && ((a == n_along && w.hi_corner) || (a == -1 && w.lo_corner));
                let kind = if (k == 0 && in_range || corner) && mirror.is_none() {
                    Kind::Wall
                } else {
                    Kind::WallDummy
                };
                let i = p.push(kind, x, y, vol, pr.h);
                p.nx[i] = w.nx;
                p.ny[i] = w.ny;
                p.wall_dist[i] = off;
                if corner {
                    let side = if a < 0 { 1.0 } else { -1.0 };
                    p.nx[i] = side * std::f64::consts::FRAC_1_SQRT_2;
                    p.ny[i] = w.ny * std::f64::consts::FRAC_1_SQRT_2;
                    p.wall_dist[i] = off * std::f64::consts::SQRT_2;
                }
                if let Some(b) = mirror {
                    p.link[i] = b as u32;
                } else if kind == Kind::Wall {
                    boundary = i;
                } else if in_range {
                    p.link[i] = boundary as u32;
                } else {
                    corner_dummies.push(i);
                }
            }
            column_boundary.push(boundary);
        }
    }
    // Corner dummies: link to the nearest boundary particle and take its normal and
    // the distance behind its wall line.
    let boundaries: Vec<usize> = (first_wall..p.len())
        .filter(|&i| p.kind[i] == Kind::Wall)
        .collect();
    for &i in &corner_dummies {
        let b = *boundaries
            .iter()
            .min_by(|&&a, &&b| {
                let da = (p.x[a] - p.x[i]).powi(2) + (p.y[a] - p.y[i]).powi(2);
                let db = (p.x[b] - p.x[i]).powi(2) + (p.y[b] - p.y[i]).powi(2);
                da.partial_cmp(&db).unwrap()
            })
            .expect("a corner implies two walls");
        p.link[i] = b as u32;
        p.nx[i] = p.nx[b];
        p.ny[i] = p.ny[b];
        // Distance behind b's wall line: wall line point is x_b + d_b n_b.
        let (wx, wy) = (
            p.x[b] + p.wall_dist[b] * p.nx[b],
            p.y[b] + p.wall_dist[b] * p.ny[b],
        );
        p.wall_dist[i] = -((p.x[i] - wx) * p.nx[b] + (p.y[i] - wy) * p.ny[b]);
    }
}

/// The end of the outlet buffer's lattice (its last column is half a spacing before it),
/// where the case has an outlet: beyond it the bed is the mirror image of the bed before
/// it. The bed continues past the buffer so that the buffer keeps a full support, but
/// no water stands on that part: its boundary particles saw only the buffer's last
/// columns, and those beyond them none (dry: p = 0 under water 0.9 deep), and the rows
/// of the bed there answered with a Rhie-Chow source of |div| = 3.6 in the first step
/// of still water, which took 22% of the hydrostatic pressure off the buffer's bed in
/// two steps and drained the channel through the outlet (issue 11: the rows traced in
/// `cargo run --release --example channel_probe -- 2 0.02 0 0`). As dummies of the
/// mirror column, the bed beyond the end continues the pressure of the bed before it
/// with a zero gradient normal to the outlet, the outlet's own condition (section 2.3),
/// the same continuation as the free-surface detection's (`free_surface::continued_beyond`).
pub fn outlet_lattice_end(case: &Case, pr: &Params) -> Option<f64> {
    let d = &case.domain;
    (d.right == Side::Outlet).then(|| {
        let len = case.outlet.buffer_supports * 4.0 * pr.h;
        d.x[1] + (len / pr.dx).round() * pr.dx
    })
}

/// x-extent of the bottom and top walls: the domain, plus the inlet lanes (with room for
/// a few recycled columns beyond the reserve) and the outlet buffer plus one support.
fn horizontal_wall_extent(case: &Case, pr: &Params) -> (f64, f64) {
    let d = &case.domain;
    let mut lo = d.x[0];
    let mut hi = d.x[1];
    if d.left == Side::Inlet {
        let reserve = case.inlet.as_ref().map(|i| i.reserve_columns).unwrap_or(0);
        lo -= (pr.dummy_layers + 1 + reserve + 3) as f64 * pr.dx;
    }
    if d.right == Side::Outlet {
        hi += case.outlet.buffer_supports * 4.0 * pr.h + (pr.dummy_layers + 1) as f64 * pr.dx;
    }
    (lo, hi)
}

/// Is (x, y) inside a body (behind its wall line)?
pub fn inside_body(case: &Case, x: f64, y: f64) -> bool {
    case.bodies.iter().any(|b| match *b {
        Body::Circle { centre, diameter } => (x - centre[0]).hypot(y - centre[1]) < 0.5 * diameter,
    })
}

/// Prescribed inlet speed at height y (sections 2.3, 3.1): uniform; the Blasius layer
/// over the bed (`inlet.blasius`, [`blasius::velocity`]); or the case's profile
/// interpolated linearly and held constant beyond its ends.
pub fn inlet_velocity(case: &Case, y: f64) -> f64 {
    let Some(inlet) = &case.inlet else { return 0.0 };
    if let Some(b) = &inlet.blasius {
        let nu = 1.0 / case.physics.re;
        let bed = case.domain.y[0];
        return blasius::velocity(inlet.velocity, nu, b.development_length, y, bed);
    }
    let pr = &inlet.profile;
    if pr.is_empty() {
        return inlet.velocity;
    }
    if y <= pr[0][0] {
        return pr[0][1];
    }
    for w in pr.windows(2) {
        if y <= w[1][0] {
            let s = (y - w[0][0]) / (w[1][0] - w[0][0]);
            return w[0][1] + s * (w[1][1] - w[0][1]);
        }
    }
    pr[pr.len() - 1][1]
}

/// Heights of the fluid particle rows of the regions that touch the vertical line x_edge.
pub fn edge_rows(case: &Case, x_edge: f64) -> Vec<f64> {
    let dx = case.resolution.dx;
    let mut ys = Vec::new();
    for r in case
        .fluid
        .iter()
        .filter(|r| (r.x[0] - x_edge).abs() < 1e-9 || (r.x[1] - x_edge).abs() < 1e-9)
    {
        let ny = ((r.y[1] - r.y[0]) / dx).round() as usize;
        ys.extend((0..ny).map(|b| r.y[0] + (b as f64 + 0.5) * dx));
    }
    ys
}

/// Heights of the inlet lanes, indexed by lane.
pub fn inlet_lanes(case: &Case) -> Vec<f64> {
    if case.domain.left == Side::Inlet {
        edge_rows(case, case.domain.x[0])
    } else {
        Vec::new()
    }
}

/// Inlet lanes and outlet buffer (section 2.3). Inlet: one lane per fluid row touching
/// the left side; each lane holds the inlet boundary particle half a spacing behind the
/// inlet line and, behind it, dummies for kernel support plus the recycling reserve.
/// Outlet: the buffer beyond the right side prefilled with outlet particles, so the
/// fluid near the outlet line has full support from the start.
fn add_open_boundaries(case: &Case, pr: &Params, p: &mut Particles) {
    let d = &case.domain;
    let (dx, h, vol) = (pr.dx, pr.h, pr.dx * pr.dx);
    let rows = |x_edge: f64| edge_rows(case, x_edge);
    if d.left == Side::Inlet {
        let reserve = case.inlet.as_ref().map(|i| i.reserve_columns).unwrap_or(0);
        let columns = pr.dummy_layers + 1 + reserve;
        for (lane, &y) in inlet_lanes(case).iter().enumerate() {
            let u = inlet_velocity(case, y);
            let mut boundary = 0;
            for c in 0..columns {
                let x = d.x[0] - (c as f64 + 0.5) * dx;
                let kind = if c == 0 {
                    Kind::InletBoundary
                } else {
                    Kind::InletDummy
                };
                let i = p.push(kind, x, y, vol, h);
                p.u[i] = u;
                p.lane[i] = lane as u32;
                if c == 0 {
                    boundary = i;
                } else {
                    p.link[i] = boundary as u32;
                }
            }
        }
    }
    if d.right == Side::Outlet {
        let len = case.outlet.buffer_supports * 4.0 * h;
        let cols = (len / dx).round() as usize;
        for y in rows(d.x[1]) {
            for c in 0..cols {
                let x = d.x[1] + (c as f64 + 0.5) * dx;
                let i = p.push(Kind::Outlet, x, y, vol, h);
                let (u, v) = initial_velocity(case, x, y);
                p.u[i] = u;
                p.v[i] = v;
            }
        }
    }
}

/// Bodies: boundary particles at equal spacing on a ring half a spacing inside the
/// surface, dummies on the same rays further in (full kernel support), each dummy
/// linked to the boundary particle of its ray. Volumes follow the ring spacing, so
/// kernel sums see the right particle density on the shrinking inner rings.
///
/// A body inside a refinement zone takes the spacing and smoothing length of the zone's
/// level (`zones::Layout::body_level`; level 0: `resolution.dx`).
fn add_bodies(case: &Case, pr: &Params, zones: &Layout, p: &mut Particles) {
    for b in &case.bodies {
        let level = zones.body_level(b);
        let (dx, h) = if level == 0 {
            (pr.dx, pr.h)
        } else {
            (
                pr.dx / zones::RATIO.powi(level as i32),
                zones::level_h(pr.h, level),
            )
        };
        let Body::Circle { centre, diameter } = *b;
        let r_wall = 0.5 * diameter;
        let n = ((PI * diameter / dx).round() as usize).max(8);
        for k in 0..n {
            let th = 2.0 * PI * (k as f64 + 0.5) / n as f64;
            let (nx, ny) = (th.cos(), th.sin());
            let mut boundary = 0;
            for layer in 0..=pr.dummy_layers {
                let off = (layer as f64 + 0.5) * dx;
                let r = r_wall - off;
                if r <= 0.25 * dx {
                    break;
                }
                let vol = dx * 2.0 * PI * r / n as f64;
                let kind = if layer == 0 {
                    Kind::Wall
                } else {
                    Kind::WallDummy
                };
                let i = p.push(kind, centre[0] + r * nx, centre[1] + r * ny, vol, h);
                p.nx[i] = nx;
                p.ny[i] = ny;
                p.wall_dist[i] = off;
                if layer == 0 {
                    boundary = i;
                } else {
                    p.link[i] = boundary as u32;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::parse_case;

    /// An open channel 2 long and 1 deep over a bed, with the `[inlet]` table given.
    pub(crate) fn channel(inlet: &str) -> String {
        crate::testing::open_channel(2.0, true, inlet)
    }

    /// The inlet lanes take the Blasius profile at their heights: every inlet particle's
    /// u is U f'(y sqrt(U Re / x0)) exactly (the same function), below 0.99 U inside
    /// delta_99 = 4.91 x0 / sqrt(U x0 Re) = 0.98 (x0 = 4, Re = 100) and above it within 1%
    /// of U; and the profile stays on them through a step (set_inlet_velocity). The
    /// uniform inlet keeps u = U on every lane.
    #[test]
    fn inlet_lanes_take_the_blasius_profile() {
        let case = parse_case(
            &channel("[inlet]\nvelocity = 1.0\nblasius = { development_length = 4.0 }\n"),
            "c.toml",
        )
        .unwrap();
        let mut p = build(&case);
        let delta = crate::blasius::Blasius::get().eta_at(0.99) * 4.0 / (4.0f64 * 100.0).sqrt();
        let check = |p: &Particles| {
            let mut lanes = 0;
            for i in 0..p.len() {
                if p.kind[i].is_inlet() {
                    let y = p.y[i];
                    let want = crate::blasius::velocity(1.0, 0.01, 4.0, y, 0.0);
                    assert_eq!(p.u[i], want, "lane at y = {y}");
                    assert!(if y < delta { want < 0.99 } else { want >= 0.99 });
                    lanes += 1;
                }
            }
            assert!(lanes > 0);
        };
        check(&p);
        for i in 0..p.len() {
            if p.kind[i].is_inlet() {
                p.u[i] = -5.0;
            }
        }
        crate::scheme::open_boundary::set_inlet_velocity(&mut p, &case);
        check(&p);
        let uniform = parse_case(&channel("[inlet]\nvelocity = 1.0\n"), "c.toml").unwrap();
        let p = build(&uniform);
        assert!((0..p.len())
            .filter(|&i| p.kind[i].is_inlet())
            .all(|i| p.u[i] == 1.0));
    }

    /// The new optional tables survive `case.resolved.toml` (and the exponent's default is
    /// written out); a case without them writes none of them, so its resolved text (and
    /// its hash in the provenance block) is what it was before they existed.
    #[test]
    fn blasius_and_absorption_tables_round_trip() {
        let text = channel(
            "[inlet]\nvelocity = 1.0\nblasius = { development_length = 4.0 }\n\
             absorption = { length = 0.5 }\n[outlet]\nabsorption = { length = 0.5 }\n",
        );
        let case = parse_case(&text, "c.toml").unwrap();
        let resolved = crate::config::resolved_toml(&case);
        assert!(resolved.contains("exponent = 3.5"), "{resolved}");
        assert_eq!(parse_case(&resolved, "r.toml").unwrap(), case);
        let plain = parse_case(&channel("[inlet]\nvelocity = 1.0\n"), "c.toml").unwrap();
        let resolved = crate::config::resolved_toml(&plain);
        for key in ["blasius", "absorption", "exponent"] {
            assert!(!resolved.contains(key), "{resolved}");
        }
    }

    /// Absorption layers: a negative length, a non-positive exponent, an outlet layer
    /// without a free surface and layers longer together than the domain are errors
    /// naming the key.
    #[test]
    fn bad_absorption_layers_are_errors() {
        let err = |tables: &str| {
            parse_case(&channel(tables), "c.toml")
                .unwrap_err()
                .to_string()
        };
        let e = err("[inlet]\nabsorption = { length = -1.0 }\n");
        assert!(e.contains("inlet.absorption.length"), "{e}");
        let e = err("[inlet]\nabsorption = { length = 1.0, exponent = 0.0 }\n");
        assert!(e.contains("inlet.absorption.exponent"), "{e}");
        let e = err(
            "[inlet]\n[outlet]\nabsorption = { length = 1.0 }\n[free_surface]\nenabled = false\n",
        );
        assert!(
            e.contains("outlet.absorption") && e.contains("free_surface"),
            "{e}"
        );
        let e = err(
            "[inlet]\nabsorption = { length = 1.5 }\n[outlet]\nabsorption = { length = 1.0 }\n",
        );
        assert!(e.contains("must fit in the domain"), "{e}");
        let ok =
            "[inlet]\nabsorption = { length = 1.0 }\n[outlet]\nabsorption = { length = 1.0 }\n";
        assert!(parse_case(&channel(ok), "c.toml").is_ok());
    }

    /// A Blasius inlet with a profile too, over a periodic bottom, or with a non-positive
    /// development length is an error naming the key.
    #[test]
    fn bad_blasius_inlets_are_errors() {
        let with = |inlet: &str, from: &str, to: &str| {
            parse_case(&channel(inlet).replace(from, to), "c.toml")
                .unwrap_err()
                .to_string()
        };
        let b = "[inlet]\nblasius = { development_length = 4.0 }\n";
        let e = with(b, "development_length = 4.0", "development_length = 0.0");
        assert!(e.contains("inlet.blasius.development_length"), "{e}");
        let e = with(b, "blasius =", "profile = [[0.0, 1.0]]\nblasius =");
        assert!(e.contains("not both"), "{e}");
        let e = with(b, "bottom = \"wall\"", "bottom = \"open\"");
        assert!(e.contains("needs a bed"), "{e}");
    }

    /// A 4 x 2 box with a level-1 and a level-2 zone: every fluid particle has the
    /// smoothing length of the level at its position, its zone's cell area as volume,
    /// and the volumes tile the box (the zone edges lie on the lattice below, so the
    /// sum is the area to the round-off of some 6000 additions, 1e-12 relative).
    #[test]
    fn zone_particles_take_their_level_and_tile_the_fluid() {
        let text = "[domain]\nx = [0.0, 4.0]\ny = [0.0, 2.0]\nleft = \"open\"\nright = \"open\"\n\
             bottom = \"open\"\ntop = \"open\"\n[[fluid]]\nx = [0.0, 4.0]\ny = [0.0, 2.0]\n\
             [resolution]\ndx = 0.1\n[time]\nt_end = 1.0\n\
             [[zone]]\nx = [1.0, 3.0]\ny = [0.5, 1.5]\nlevel = 1\n\
             [[zone]]\nx = [1.6, 2.4]\ny = [0.85, 1.15]\nlevel = 2\n";
        let case = parse_case(text, "z.toml").unwrap();
        let zones = Layout::of(&case);
        let p = build(&case);
        let mut counts = [0usize; 3];
        for i in 0..p.len() {
            let level = zones.level_at(p.x[i], p.y[i]);
            assert_eq!(zones.level_of_h(p.h[i]), level, "particle {i}");
            assert_eq!(p.h[i], zones::level_h(0.13, level));
            counts[level as usize] += 1;
        }
        // Level 0: 40 x 20 cells less the 10 x 20 of zone 1.
        assert_eq!(counts[0], 800 - 200);
        assert!(counts[1] > 0 && counts[2] > 0);
        let total: f64 = p.vol.iter().sum();
        assert!((total - 8.0).abs() < 1e-12 * 8.0, "{total}");
    }
}
