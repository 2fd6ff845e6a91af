//! Free-surface detection (section 2.4) on shapes whose boundary is known, and the
//! modified shifting (section 2.9): it evens out a disturbed lattice, pushes away from
//! crowding, and never moves a free-surface particle outward along its normal.

use isph::neighbours::{self, CellGrid, NeighbourLists};
use isph::operators::{self, Geometry};
use isph::particles::{Kind, Particles, Periodicity};
use isph::scheme::free_surface::{add_air_pressure, detect, Detection};
use isph::scheme::shifting::{ghosts, shift_vectors, Ghosts, ShiftParams};
use std::collections::HashSet;

const DX: f64 = 0.05;
const H: f64 = 1.3 * DX;

struct Set {
    p: Particles,
    lists: NeighbourLists,
    geo: Geometry,
    normal: Vec<[f64; 2]>,
    period: Periodicity,
}

fn build(points: &[(f64, f64)], period: Periodicity) -> Set {
    let mut p = Particles::default();
    for &(x, y) in points {
        p.push(Kind::Fluid, x, y, DX * DX, H);
    }
    let grid = neighbours::sort_into_cells(&mut p, &period);
    let mut lists = NeighbourLists::default();
    neighbours::build_lists(&p, &grid, &period, &mut lists);
    let mut geo = Geometry::default();
    operators::correction_matrices(&p.vol, &lists, &mut geo);
    Set {
        p,
        lists,
        geo,
        normal: Vec::new(),
        period,
    }
}

fn detect_all(s: &mut Set) {
    // Paper defaults: scan radius h (Marrone et al. 2010), eigenvalue screen 0.75.
    let det = Detection {
        radius: H,
        eigenvalue_threshold: 0.75,
    };
    detect(
        &mut s.p,
        &s.lists,
        &s.geo,
        &det,
        H,
        &mut s.normal,
        &mut Vec::new(),
    );
}

/// Lattice sites (a, b) -> positions.
fn at(sites: &HashSet<(i32, i32)>) -> Vec<(f64, f64)> {
    let mut v: Vec<(i32, i32)> = sites.iter().cloned().collect();
    v.sort();
    v.iter()
        .map(|&(a, b)| (a as f64 * DX, b as f64 * DX))
        .collect()
}

/// On a lattice, the boundary is the set of sites with a missing 4-neighbour.
fn lattice_boundary(sites: &HashSet<(i32, i32)>) -> HashSet<(i32, i32)> {
    sites
        .iter()
        .filter(|&&(a, b)| {
            [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|(da, db)| !sites.contains(&(a + da, b + db)))
        })
        .cloned()
        .collect()
}

fn flagged_sites(s: &Set) -> HashSet<(i32, i32)> {
    (0..s.p.len())
        .filter(|&i| s.p.is_free_surface(i))
        .map(|i| {
            (
                (s.p.x[i] / DX).round() as i32,
                (s.p.y[i] / DX).round() as i32,
            )
        })
        .collect()
}

/// A square block: exactly its perimeter is flagged, from a cold start (all colours 1)
/// and again when tracking from the previous colours.
#[test]
fn square_block_flags_exactly_its_perimeter() {
    let sites: HashSet<(i32, i32)> = (0..20).flat_map(|a| (0..20).map(move |b| (a, b))).collect();
    let mut s = build(&at(&sites), Periodicity::none());
    detect_all(&mut s);
    assert_eq!(flagged_sites(&s), lattice_boundary(&sites));
    detect_all(&mut s);
    assert_eq!(flagged_sites(&s), lattice_boundary(&sites));
}

/// A block with a square hole: the outer perimeter and the hole's rim, nothing else.
#[test]
fn block_with_hole_flags_outer_and_inner_boundaries() {
    let sites: HashSet<(i32, i32)> = (0..24)
        .flat_map(|a| (0..24).map(move |b| (a, b)))
        .filter(|&(a, b)| !((9..15).contains(&a) && (9..15).contains(&b)))
        .collect();
    let mut s = build(&at(&sites), Periodicity::none());
    detect_all(&mut s);
    let expect = lattice_boundary(&sites);
    let got = flagged_sites(&s);
    assert_eq!(
        got,
        expect,
        "missing {:?}, extra {:?}",
        expect.difference(&got).collect::<Vec<_>>(),
        got.difference(&expect).collect::<Vec<_>>()
    );
}

/// A disc of concentric rings (ring k at radius k dx with round(2 pi k) particles):
/// exactly the outer ring is flagged.
#[test]
fn disc_flags_exactly_its_outer_ring() {
    let rings = 12;
    let mut pts = vec![(0.0, 0.0)];
    let mut ring_of = vec![0];
    for k in 1..=rings {
        let m = (2.0 * std::f64::consts::PI * k as f64).round() as usize;
        for l in 0..m {
            let th = 2.0 * std::f64::consts::PI * (l as f64 + 0.5 * (k % 2) as f64) / m as f64;
            pts.push((k as f64 * DX * th.cos(), k as f64 * DX * th.sin()));
            ring_of.push(k);
        }
    }
    let mut s = build(&pts, Periodicity::none());
    detect_all(&mut s);
    for i in 0..s.p.len() {
        let k = ring_of[s.p.id[i] as usize];
        assert_eq!(
            s.p.is_free_surface(i),
            k == rings,
            "ring {k} at ({}, {})",
            s.p.x[i],
            s.p.y[i]
        );
    }
}

/// Normals of the block's free-surface particles point outward.
#[test]
fn free_surface_normals_point_outward() {
    let sites: HashSet<(i32, i32)> = (0..20).flat_map(|a| (0..20).map(move |b| (a, b))).collect();
    let mut s = build(&at(&sites), Periodicity::none());
    detect_all(&mut s);
    let c = 9.5 * DX;
    for i in 0..s.p.len() {
        if s.p.is_free_surface(i) {
            let [nx, ny] = s.normal[i];
            assert!((s.p.x[i] - c) * nx + (s.p.y[i] - c) * ny > 0.0);
        }
    }
}

fn shift_params() -> ShiftParams {
    ShiftParams {
        c: 0.05,
        c_fs: 0.025,
        u_ref: 1.0,
        dt: 0.1 * DX,
        ghost_dx: DX,
        ghost_layers: 3,
    }
}

fn shifts(s: &Set) -> Vec<[f64; 2]> {
    let sp = shift_params();
    let (gx, gy, gv) = ghosts(&s.p, &s.normal, &sp);
    let support = 2.0 * H;
    let grid = CellGrid::build(&gx, &gy, support, &s.period);
    let mut out = vec![[0.0; 2]; s.p.len()];
    shift_vectors(
        &s.p,
        &s.lists,
        &s.period,
        &s.normal,
        &Ghosts {
            x: &gx,
            y: &gy,
            vol: &gv,
            grid: &grid,
            support,
        },
        &sp,
        &mut out,
    );
    out
}

/// A particle squeezed towards one neighbour is pushed away from it (the sign trap of
/// eq. 33, where x_ij = x_j - x_i).
#[test]
fn shifting_pushes_away_from_crowded_neighbours() {
    let mut pts: Vec<(f64, f64)> = (0..20)
        .flat_map(|a| (0..20).map(move |b| (a as f64 * DX, b as f64 * DX)))
        .collect();
    let k = 10 * 20 + 10;
    pts[k].0 += 0.3 * DX; // now crowding its right-hand neighbour
    let period = Periodicity {
        xmin: -0.5 * DX,
        xmax: 19.5 * DX,
        ymin: -0.5 * DX,
        ymax: 19.5 * DX,
        periodic_x: true,
        periodic_y: true,
    };
    let mut s = build(&pts, period);
    s.normal = vec![[0.0; 2]; s.p.len()];
    let d = shifts(&s);
    let i = (0..s.p.len()).find(|&i| s.p.id[i] as usize == k).unwrap();
    assert!(
        d[i][0] < 0.0 && d[i][1].abs() < 1e-12 * d[i][0].abs().max(1e-300) + 1e-15,
        "{:?}",
        d[i]
    );
}

/// Repeated shifting of a randomly disturbed periodic lattice makes it more uniform:
/// the standard deviation of nearest-neighbour distances falls.
#[test]
fn shifting_makes_a_disturbed_lattice_more_uniform() {
    let mut rng = isph::verify::Rng::new(3);
    let n = 24;
    let pts: Vec<(f64, f64)> = (0..n)
        .flat_map(|a| (0..n).map(move |b| (a, b)))
        .map(|(a, b)| (a as f64 * DX, b as f64 * DX))
        .map(|(x, y)| {
            (
                x + 0.3 * DX * (2.0 * rng.uniform() - 1.0),
                y + 0.3 * DX * (2.0 * rng.uniform() - 1.0),
            )
        })
        .collect();
    let period = Periodicity {
        xmin: -0.5 * DX,
        xmax: (n as f64 - 0.5) * DX,
        ymin: -0.5 * DX,
        ymax: (n as f64 - 0.5) * DX,
        periodic_x: true,
        periodic_y: true,
    };
    let spread = |s: &Set| {
        let d: Vec<f64> = (0..s.p.len())
            .map(|i| {
                s.lists
                    .of(i)
                    .iter()
                    .map(|q| q.r2().sqrt())
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let m = d.iter().sum::<f64>() / d.len() as f64;
        (d.iter().map(|v| (v - m).powi(2)).sum::<f64>() / d.len() as f64).sqrt()
    };
    let mut pts = pts;
    let s0 = spread(&build(&pts, period));
    for _ in 0..50 {
        let mut s = build(&pts, period);
        s.normal = vec![[0.0; 2]; s.p.len()];
        let d = shifts(&s);
        pts = (0..s.p.len())
            .map(|i| {
                let (mut x, mut y) = (s.p.x[i] + d[i][0], s.p.y[i] + d[i][1]);
                period.wrap(&mut x, &mut y);
                (x, y)
            })
            .collect();
    }
    let s1 = spread(&build(&pts, period));
    assert!(s1 < 0.7 * s0, "spread {s0} -> {s1}");
}

/// Free-surface particles only move tangentially (eq. 34): the shift's component
/// along the outward normal is zero, on a disturbed block.
#[test]
fn shifting_never_moves_a_free_surface_particle_outward() {
    let mut rng = isph::verify::Rng::new(5);
    let pts: Vec<(f64, f64)> = (0..20)
        .flat_map(|a| (0..20).map(move |b| (a as f64 * DX, b as f64 * DX)))
        .map(|(x, y)| {
            (
                x + 0.1 * DX * (2.0 * rng.uniform() - 1.0),
                y + 0.1 * DX * (2.0 * rng.uniform() - 1.0),
            )
        })
        .collect();
    let mut s = build(&pts, Periodicity::none());
    detect_all(&mut s);
    let d = shifts(&s);
    let mut seen = 0;
    for i in 0..s.p.len() {
        if s.p.is_free_surface(i) {
            let [nx, ny] = s.normal[i];
            assert!(
                d[i][0] * nx + d[i][1] * ny <= 1e-18,
                "particle {i}: {:?} . {:?}",
                d[i],
                s.normal[i]
            );
            seen += 1;
        }
    }
    assert!(seen > 60);
}

/// Sheets one and two particles thick (periodic along x, so they have no ends): every
/// particle is on the free surface. In the middle of such a sheet the neighbours sit
/// symmetrically along it, so the kernel-sum normal and the colour gradient both
/// vanish; the detection used to give up there and keep the previous colour
/// (interior), which left pressure rows with 5 free-surface neighbours out of 6 in the
/// dam-break toe (p reached +-2000 there before the run blew up).
#[test]
fn thin_sheets_are_all_free_surface() {
    for layers in [1, 2] {
        let sites: HashSet<(i32, i32)> = (0..40)
            .flat_map(|a| (0..layers).map(move |b| (a, b)))
            .collect();
        let period = Periodicity {
            xmin: -0.5 * DX,
            xmax: 39.5 * DX,
            ymin: 0.0,
            ymax: 0.0,
            periodic_x: true,
            periodic_y: false,
        };
        let mut s = build(&at(&sites), period);
        detect_all(&mut s);
        let missed: Vec<(i32, i32)> = sites.difference(&flagged_sites(&s)).cloned().collect();
        assert!(missed.is_empty(), "{layers} layers: not flagged {missed:?}");
    }
}

/// Divergence at i of the corrected gradient of a pressure spike at i alone (plus the
/// air term where given): -(D G)_ii / (-lap)_ii is the mu of the incremental projection's
/// per-step feedback, unstable where negative (src/scheme/free_surface.rs).
fn spike_divergence(s: &Set, i: usize, air: bool) -> f64 {
    let n = s.p.len();
    let mut f = vec![0.0; n];
    f[i] = 1.0;
    let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
    operators::gradient(&f, &s.p.vol, &s.lists, &s.geo, &mut gx, &mut gy);
    if air {
        add_air_pressure(&s.p, &s.lists, &s.geo, &f, None, &mut gx, &mut gy);
    }
    let mut d = vec![0.0; n];
    operators::divergence(&gx, &gy, &s.p.vol, &s.lists, &s.geo, &mut d);
    d[i]
}

/// A pressure spike beside the free surface expands, with the air term: on a square
/// block (flat surfaces and corners, the support cut by air) the divergence of the
/// gradient of a spike at any interior particle is negative (mu > 0). On a regular
/// lattice the plain gradient passes this too (its self term |b_i|^2 loses to the
/// neighbours' terms); it fails on the disordered, few-neighbour rows of the dam-break
/// toe, which `verification/solver.rs` runs through.
#[test]
fn pressure_spike_beside_the_surface_expands() {
    let sites: HashSet<(i32, i32)> = (0..20).flat_map(|a| (0..20).map(move |b| (a, b))).collect();
    let mut s = build(&at(&sites), Periodicity::none());
    detect_all(&mut s);
    let interior: Vec<usize> = (0..s.p.len())
        .filter(|&i| !s.p.is_free_surface(i))
        .collect();
    for &i in &interior {
        let d = spike_divergence(&s, i, true);
        assert!(d < 0.0, "({:.3}, {:.3}): {d}", s.p.x[i], s.p.y[i]);
    }
}

/// The air term keeps a fluid at rest exact: on the same block, p = rho g (H - y), zero
/// on the top row, has the gradient (0, -g) to round-off at the interior particles
/// under the top surface (their nearest surface particle is above them, and the air's
/// static extension is the same linear field).
#[test]
fn air_term_keeps_the_hydrostatic_gradient_exact() {
    let sites: HashSet<(i32, i32)> = (0..20).flat_map(|a| (0..20).map(move |b| (a, b))).collect();
    let mut s = build(&at(&sites), Periodicity::none());
    detect_all(&mut s);
    let (g, top) = (1.0, 19.0 * DX);
    let n = s.p.len();
    let f: Vec<f64> = (0..n).map(|i| g * (top - s.p.y[i])).collect();
    let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
    operators::gradient(&f, &s.p.vol, &s.lists, &s.geo, &mut gx, &mut gy);
    add_air_pressure(
        &s.p,
        &s.lists,
        &s.geo,
        &f,
        Some((0.0, -g)),
        &mut gx,
        &mut gy,
    );
    // Rows under the top surface (a vertical free surface is no state of rest).
    let under_top = |i: usize| s.p.y[i] > 15.5 * DX && s.p.x[i] > 3.5 * DX && s.p.x[i] < 15.5 * DX;
    for i in (0..n).filter(|&i| !s.p.is_free_surface(i) && under_top(i)) {
        // Round-off of sums of ~20 terms of size g.
        assert!(
            gx[i].abs() < 1e-9 && (gy[i] + g).abs() < 1e-9,
            "({:.3}, {:.3}): {} {}",
            s.p.x[i],
            s.p.y[i],
            gx[i],
            gy[i]
        );
    }
}
