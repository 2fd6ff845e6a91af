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
    let lists = neighbours::sorted_lists(&mut p, &period);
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

/// Lists and correction matrices of `p` (no periodicity) without reordering it, so
/// that a test's particle indices stay those it pushed.
fn in_storage_order(p: &Particles) -> (NeighbourLists, Geometry) {
    let period = Periodicity::none();
    let grid = CellGrid::build(&p.x, &p.y, 2.0 * H, &period);
    let mut lists = NeighbourLists::default();
    neighbours::build_lists(p, &grid, &period, &mut lists);
    let mut geo = Geometry::default();
    operators::correction_matrices(&p.vol, &lists, &mut geo);
    (lists, geo)
}

fn detect_all(s: &mut Set) {
    // Paper defaults: scan radius h (Marrone et al. 2010), eigenvalue screen 0.75.
    let det = Detection {
        scan_radius: 1.0,
        eigenvalue_threshold: 0.75,
        outlet_end: None,
    };
    detect(
        &mut s.p,
        &s.lists,
        &s.geo,
        &det,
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
        ghost_h: H,
        ghost_layers: 3,
    }
}

fn shifts(s: &Set) -> Vec<[f64; 2]> {
    let sp = shift_params();
    let (gx, gy, gv) = ghosts(&s.p, &s.normal, &sp, &s.period);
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

/// Two drops that pass each other within a step (two free-surface particles, each the
/// other's only real neighbour, detected half a spacing apart along x and shifted where
/// they have moved to, 0.001 dx apart across their normals, with their ghosts) get a
/// shift of at most C_fs U dt each: for a lone pair R_i of eq. (33) is
/// (r_avg / r)^2 n = n when r_avg (eq. 32) is taken over the real neighbours, the
/// stiffness the shifting limit of the time step accounts for. With the ghosts in r_avg
/// (about a spacing) it was some (dx / 0.001 dx)^2 = 1e6 times that: the dam break at
/// dx = 0.02 shifted such a drop by 4.7 column widths, through the bed (README, "Two
/// drops that meet").
#[test]
fn two_drops_passing_each_other_are_not_thrown_apart() {
    let mut s = build(&[(0.0, 0.0), (0.5 * DX, 0.0)], Periodicity::none());
    detect_all(&mut s);
    assert!(s.p.is_free_surface(0) && s.p.is_free_surface(1));
    // Moved within the step: the lists and normals are the detection's.
    s.p.x[1] = 0.0;
    s.p.y[1] = 1e-3 * DX;
    let d = shifts(&s);
    let sp = shift_params();
    let bound = sp.c_fs * sp.u_ref * sp.dt;
    for (i, di) in d.iter().enumerate() {
        // |R| = 1 from the pair; a ghost a spacing away, offset by at most r across,
        // adds r^2 (r / dx^3) = (r / dx)^3 = 1e-9 (measured 1.1e-9); 1e-6 leaves room.
        assert!(
            di[0].hypot(di[1]) <= bound * (1.0 + 1e-6),
            "drop {i}: shift {di:?}, bound {bound:e}"
        );
    }
}

/// Ghosts are laid only where there is air (`shifting::ghosts_into`). Two blocks,
/// periodic along x, face each other across a gap of air 3 dx wide: wider than the
/// support (2.6 dx), so each block is free surface on its own, but not wider than the
/// ghost columns (3 layers of dx); the upper block is offset by 0.1 dx along x. The
/// third ghost of each block's surface particles used to land 0.1 dx from a particle
/// of the other block, which eq. (33), with its weight r_avg^2 / r^2, then shifted by
/// 0.7 dx in one step (in the dam-break toe a ghost 0.09 dx from an interior particle
/// shifted it by 2 dx, through the bed: cases/dam-break.toml at dx = 0.02, t = 1.65).
#[test]
fn ghosts_stay_out_of_fluid_across_a_thin_gap_of_air() {
    let n = 24;
    let gap = 3.0;
    let pts: Vec<(f64, f64)> = (0..n)
        .flat_map(|a| (0..5).map(move |b| (a, b as f64)))
        .map(|(a, b)| (a as f64, b))
        .chain((0..n).flat_map(|a| (0..5).map(move |b| (a as f64 + 0.1, 4.0 + gap + b as f64))))
        .map(|(a, b)| (a * DX, b * DX))
        .collect();
    let period = Periodicity {
        xmin: -0.5 * DX,
        xmax: (n as f64 - 0.5) * DX,
        ymin: 0.0,
        ymax: 0.0,
        periodic_x: true,
        periodic_y: false,
    };
    let mut s = build(&pts, period);
    detect_all(&mut s);
    // Both faces of the gap are free surface, with normals across it.
    let faces = (0..s.p.len())
        .filter(|&i| s.p.is_free_surface(i) && (s.p.y[i] - 4.0 * DX).abs() < 1e-9)
        .count();
    assert_eq!(faces, n);
    let sp = shift_params();
    let (gx, gy, _) = ghosts(&s.p, &s.normal, &sp, &s.period);
    // No ghost inside a real particle's place: the ghost's own disc of area DX^2.
    let radius = DX / std::f64::consts::PI.sqrt();
    for k in 0..gx.len() {
        for j in 0..s.p.len() {
            let (dx, dy) = s.period.min_image(s.p.x[j] - gx[k], s.p.y[j] - gy[k]);
            assert!(
                dx.hypot(dy) >= radius,
                "ghost {k} at {:.3} dx of particle {j}",
                dx.hypot(dy) / DX
            );
        }
    }
    // The shifts stay at the lattice's scale. Eq. (34) weighs a neighbour at r by
    // C U dt (r_avg / r)^2; the nearest a kept ghost may lie is sqrt(V / pi) = 0.56 DX,
    // and r_avg is about 1.5 DX here, so no neighbour adds more than 7 C U dt
    // (0.035 DX). Measured: 0.010 DX; with the ghosts laid into the other block, 0.73 DX
    // (a ghost 0.1 DX beside a surface particle of the other block, along it).
    let a = shift_params().c * shift_params().u_ref * shift_params().dt;
    let worst = shifts(&s)
        .iter()
        .map(|v| v[0].hypot(v[1]))
        .fold(0.0, f64::max);
    assert!(worst <= 7.0 * a, "largest shift {:.4} dx", worst / DX);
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

/// The Rhie-Chow filter (eqs. 24-26, `operators::rhie_chow_divergence`) of a pressure
/// spike is dt times the pressure equation's Laplacian of it, on every row of a block
/// whose supports are cut by its edges and corners: the filter's pair weights are the
/// Schwaiger weights of the matrix. With the printed weights (2/r) n . G_i grad W V,
/// which follow G_i's Rayleigh quotient along each pair, the ratio grew where the cut
/// makes G_i large (up to 1.9 beside the dam-break toe), and the incremental projection
/// maps a spike p_i to about (1 - ratio) p_i per step: beyond 2, it flips sign and grows.
#[test]
fn rhie_chow_filter_of_a_spike_is_the_pressure_equations_laplacian() {
    let sites: HashSet<(i32, i32)> = (0..12).flat_map(|a| (0..12).map(move |b| (a, b))).collect();
    let s = build(&at(&sites), Periodicity::none());
    let n = s.p.len();
    let dt = 0.1 * DX;
    let zero = vec![0.0; n];
    let (mut div, mut lap) = (vec![0.0; n], vec![0.0; n]);
    let mut worst: f64 = 0.0;
    for i in 0..n {
        let mut spike = vec![0.0; n];
        spike[i] = 1.0;
        // The compact part alone: no velocity, no gradient (the mean-gradient part of
        // the bracket is the wide stencil, the same in both forms).
        let rc = operators::RhieChow {
            u: &zero,
            v: &zero,
            p: &spike,
            gpx: &zero,
            gpy: &zero,
            dt,
        };
        operators::rhie_chow_divergence(&rc, &s.p.vol, &s.lists, &s.geo, &mut div);
        operators::laplacian(&spike, &s.p.vol, &s.lists, &s.geo, &mut lap);
        worst = worst.max((div[i] / (-dt * lap[i]) - 1.0).abs());
    }
    // Both sides are the same sum in a different order: round-off.
    assert!(worst < 1e-12, "largest |ratio - 1| {worst:.3e}");
}

/// Marrone et al. (2010): a particle whose M_i has lambda_min <= 0.2 is on the free
/// surface, whatever the scan finds (`free_surface::SURELY_SURFACE`). The neighbourhood
/// here is one from the dam break at dx = 0.02 (step 600, a sparse layer 1.8 dx above
/// the bed, beside the toe; positions in dx from the particle, the neighbours' colours
/// as they were): lambda_min = 0.19 and the scan's umbrella holds a neighbour, so it
/// stayed interior, and such rows amplified their pressure 3 to 9 fold per step with
/// alternating sign until a particle went through the bed.
#[test]
fn a_particle_with_a_small_eigenvalue_is_free_surface() {
    let nb: [(f64, f64, Kind, f64); 10] = [
        (-1.130, -2.319, Kind::Wall, 1.0),
        (-0.986, -1.394, Kind::Fluid, 0.0),
        (-0.824, -0.965, Kind::Fluid, 0.0),
        (-0.130, -2.319, Kind::Wall, 1.0),
        (0.870, -2.319, Kind::Wall, 1.0),
        (1.433, -0.836, Kind::Fluid, 1.0),
        (0.843, 1.680, Kind::Fluid, 1.0),
        (0.021, 1.371, Kind::Fluid, 1.0),
        (1.644, 1.070, Kind::Fluid, 1.0),
        (2.286, 0.800, Kind::Fluid, 1.0),
    ];
    let mut p = Particles::default();
    p.push(Kind::Fluid, 0.0, 0.0, DX * DX, H);
    for &(x, y, kind, _) in &nb {
        p.push(kind, x * DX, y * DX, DX * DX, H);
    }
    for (k, &(.., c)) in nb.iter().enumerate() {
        p.colour[k + 1] = c;
    }
    let (lists, geo) = in_storage_order(&p);
    let i = (0..p.len())
        .find(|&i| p.x[i] == 0.0 && p.y[i] == 0.0)
        .unwrap();
    let lambda = operators::min_eigenvalue(&geo.m[i]);
    assert!(lambda <= 0.2, "{lambda}");
    let det = Detection {
        scan_radius: 1.0,
        eigenvalue_threshold: 0.75,
        outlet_end: None,
    };
    let mut normal = Vec::new();
    detect(&mut p, &lists, &geo, &det, &mut normal, &mut Vec::new());
    assert!(
        p.is_free_surface(i),
        "lambda_min {lambda:.3}: left interior"
    );
}

/// A droplet held against a wall, whose fluid neighbours are both on the surface, is on
/// the surface too (issue 8: the neighbourhood of particle 1208 at step 403 of the dam
/// break at dx = 0.04, in spacings; the wall is at x = 0.248 to the right). The scan
/// leaves it interior: the walls and dummies fill half its support (lambda 0.52) and
/// the surface particle at (-2.49, 0.21), 1.9 h away along the normal, lies in the
/// umbrella. As an interior row its pressure moved nothing and its equation fought the
/// walls' for the same constraint: the wall pressures flipped sign every step, growing
/// 2.3 times, until the droplet went through the wall.
#[test]
fn a_droplet_against_a_wall_without_interior_neighbours_is_free_surface() {
    let nb: [(f64, f64, Kind, f64); 15] = [
        (0.248, -1.720, Kind::Wall, 1.0),
        (0.248, -0.720, Kind::Wall, 1.0),
        (1.248, -1.720, Kind::WallDummy, 1.0),
        (1.248, -0.720, Kind::WallDummy, 1.0),
        (2.248, -0.720, Kind::WallDummy, 1.0),
        (-2.488, 0.211, Kind::Fluid, 0.0),
        (-1.301, 1.177, Kind::Fluid, 0.0),
        (0.248, 0.280, Kind::Wall, 1.0),
        (0.248, 1.280, Kind::Wall, 1.0),
        (0.248, 2.280, Kind::Wall, 1.0),
        (1.248, 0.280, Kind::WallDummy, 1.0),
        (2.248, 0.280, Kind::WallDummy, 1.0),
        (1.248, 1.280, Kind::WallDummy, 1.0),
        (2.248, 1.280, Kind::WallDummy, 1.0),
        (1.248, 2.280, Kind::WallDummy, 1.0),
    ];
    let mut p = Particles::default();
    p.push(Kind::Fluid, 0.0, 0.0, DX * DX, H);
    p.colour[0] = 0.0;
    for &(x, y, kind, c) in &nb {
        let k = p.push(kind, x * DX, y * DX, DX * DX, H);
        p.colour[k] = c;
    }
    let (lists, geo) = in_storage_order(&p);
    // The scan alone leaves it interior (the case the rule is for): lambda above
    // Marrone's surely-surface 0.2, and a neighbour in the umbrella.
    let lambda = operators::min_eigenvalue(&geo.m[0]);
    assert!(lambda > 0.2 && lambda < 0.75, "{lambda}");
    let det = Detection {
        scan_radius: 1.0,
        eigenvalue_threshold: 0.75,
        outlet_end: None,
    };
    let mut normal = Vec::new();
    detect(&mut p, &lists, &geo, &det, &mut normal, &mut Vec::new());
    for k in [6, 7] {
        assert!(p.is_free_surface(k), "neighbour {k} interior");
    }
    assert!(p.is_free_surface(0), "the droplet left interior");
    // Its normal points away from the wall, into the air.
    assert!(normal[0][0] < -0.9, "{:?}", normal[0]);
}

/// A rarefied patch of fluid with no surface particle in it: a 24 x 24 lattice with 40%
/// of its sites removed (a fixed pseudo-random pattern), every particle interior (as the
/// scan left the dam break's patch after the impact on the far wall). Rows whose
/// support is cut (lambda_min < 0.75) get the air term with the linear estimate of
/// their neighbours (`add_air_pressure`), so a pressure spike expands its own particle
/// ((D G)_ii < 0, mu > 0); the plain corrected gradient compresses it on some of these
/// rows (mu < 0: the spike grew 1.5 times per step in the dam break at dx = 0.02).
/// The gradient of a linear field stays exact.
#[test]
fn pressure_spike_in_a_rarefied_patch_expands() {
    let mut state: u64 = 12345;
    let mut sites = HashSet::new();
    for a in 0..24 {
        for b in 0..24 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            if (state >> 33) % 10 >= 4 {
                sites.insert((a, b));
            }
        }
    }
    let s = build(&at(&sites), Periodicity::none());
    let n = s.p.len();
    assert!(s.p.colour.iter().all(|&c| c == 1.0));
    // Rows of the patch itself: 3 spacings (more than the support, 2.6) inside the
    // lattice's outer edge, which a scan would call free surface. On that edge, rows
    // with 4 to 7 neighbours, 4 of 338 cut rows still compress (2 of them not with the
    // plain gradient): there the fix is the surface's air term, not this one.
    let inside = |i: usize| {
        let (a, b) = (s.p.x[i] / DX, s.p.y[i] / DX);
        a > 2.5 && a < 20.5 && b > 2.5 && b < 20.5
    };
    let cut: Vec<usize> = (0..n)
        .filter(|&i| inside(i) && operators::min_eigenvalue(&s.geo.m[i]) < 0.75)
        .collect();
    assert!(cut.len() > 100, "{}", cut.len());
    let compressed = cut
        .iter()
        .filter(|&&i| spike_divergence(&s, i, false) >= 0.0)
        .count();
    assert!(
        compressed > 0,
        "the plain gradient compresses no spike here"
    );
    for &i in &cut {
        let d = spike_divergence(&s, i, true);
        assert!(d < 0.0, "({:.3}, {:.3}): {d}", s.p.x[i], s.p.y[i]);
    }
    let f: Vec<f64> = (0..n)
        .map(|i| 1.0 + 2.0 * s.p.x[i] - 3.0 * s.p.y[i])
        .collect();
    let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
    operators::gradient(&f, &s.p.vol, &s.lists, &s.geo, &mut gx, &mut gy);
    add_air_pressure(&s.p, &s.lists, &s.geo, &f, None, &mut gx, &mut gy);
    for &i in &cut {
        // Round-off of sums of ~10 terms of size 1/dx, through G_i and the 3x3 fit.
        assert!(
            (gx[i] - 2.0).abs() < 1e-8 && (gy[i] + 3.0).abs() < 1e-8,
            "({:.3}, {:.3}): {} {}",
            s.p.x[i],
            s.p.y[i],
            gx[i],
            gy[i]
        );
    }
}

/// Two splash particles 0.33 dx apart with no other neighbour (issue 8: the dam break at
/// dx = 0.02, t = 5.04): M_i is singular (rank one), and the Laplacian of each row must
/// still be diffusive, a positive weight on u_j - u_i, so that viscosity brings their
/// velocities together. With the first-order correction b_i computed from the
/// fallback G_i = (2/tr M) I, b_i . x_ij = 2 and the weight was -w: the pair's
/// viscous term drove them apart, and one was kicked from speed 1.4 to 10 in a step.
#[test]
fn a_lone_pair_diffuses() {
    let mut p = Particles::default();
    p.push(Kind::Fluid, 0.0, 0.0, DX * DX, H);
    p.push(Kind::Fluid, 0.08 * DX, 0.32 * DX, DX * DX, H);
    let (lists, geo) = in_storage_order(&p);
    for i in 0..2 {
        assert_eq!(lists.of(i).len(), 1);
        let u = [i as f64, 1.0 - i as f64];
        let mut lap = vec![0.0; 2];
        operators::laplacian(&u, &p.vol, &lists, &geo, &mut lap);
        // u_j - u_i = +-1: the Laplacian has its sign.
        assert!(lap[i] * (u[1 - i] - u[i]) > 0.0, "row {i}: {}", lap[i]);
    }
}

/// A splash particle whose two neighbours nearly lie on a line through it (issue 8: the
/// dam break at dx = 0.02, t = 3.25, particle 4830 with two neighbours a few degrees
/// off a line through it, one of them at p = -0.53): M_i's smallest eigenvalue was
/// about 0.005, and M_i^-1 turned the neighbour's pressure into a gradient about 200
/// times the plain sum's, which shot the particle up the far wall at 13 sqrt(g a) in
/// one step (`FAST=1 cargo run --release --example dam_trace -- CKPT 100` from that
/// run's step-1400 checkpoint). With the eigenvalue floor of surface rows
/// (`operators::floor_surface_gradients`) the corrected gradient is at most
/// 1 / EIGEN_FLOOR = 20 times the plain sum
/// |sum_j (f_j - f_i) grad W V_j|; without it this case gives 95 times.
#[test]
fn a_nearly_collinear_neighbourhood_gets_a_bounded_gradient() {
    let mut p = Particles::default();
    p.push(Kind::Fluid, 0.0, 0.0, DX * DX, H);
    p.push(Kind::Fluid, 1.45 * DX, -0.1 * DX, DX * DX, H);
    p.push(Kind::Fluid, -2.15 * DX, 0.02 * DX, DX * DX, H);
    let (lists, mut geo) = in_storage_order(&p);
    assert_eq!(lists.of(0).len(), 2);
    let lambda = operators::min_eigenvalue(&geo.m[0]);
    assert!(
        lambda < 0.02,
        "the case must be ill-conditioned: lambda {lambda}"
    );
    // A splash: every particle on the surface (the detection's verdict here).
    p.colour.fill(0.0);
    assert_eq!(operators::floor_surface_gradients(&mut geo, &p), 3);
    let f = [0.0, -0.53, 0.0];
    let (mut gx, mut gy) = (vec![0.0; 3], vec![0.0; 3]);
    operators::gradient(&f, &p.vol, &lists, &geo, &mut gx, &mut gy);
    let (mut sx, mut sy) = (0.0, 0.0);
    for q in lists.of(0) {
        let w = q.f * p.vol[q.j as usize] * (f[q.j as usize] - f[0]);
        sx += w * q.dx;
        sy += w * q.dy;
    }
    let ratio = gx[0].hypot(gy[0]) / sx.hypot(sy);
    // ||G||_2 <= 1 / EIGEN_FLOOR: the bound itself, plus round-off.
    assert!(
        ratio <= (1.0 + 1e-12) / operators::EIGEN_FLOOR,
        "corrected gradient {ratio} times the plain sum (lambda_min {lambda})"
    );
}

/// The floor of surface rows (`operators::floor_surface_gradients`) leaves the corners
/// and wedges of a lattice of fluid alone: at the tip of a lattice wedge of 45, 60, 75,
/// 90 (a block's corner) and 120 degrees, a surface particle, the corrected gradient
/// stays exact on linear fields (lambda_min 0.065 to 0.29). A floor of 0.2 fails this
/// at the 45 to 75 degree tips.
#[test]
fn the_corners_and_wedges_of_a_lattice_keep_an_exact_gradient() {
    for deg in [45.0f64, 60.0, 75.0, 90.0, 120.0] {
        let a = deg.to_radians();
        let mut p = Particles::default();
        p.push(Kind::Fluid, 0.0, 0.0, DX * DX, H);
        for i in -8i32..9 {
            for j in -8i32..9 {
                let t = (j as f64).atan2(i as f64);
                if (i, j) != (0, 0) && t >= -1e-9 && t <= a + 1e-9 {
                    p.push(Kind::Fluid, i as f64 * DX, j as f64 * DX, DX * DX, H);
                }
            }
        }
        let (lists, mut geo) = in_storage_order(&p);
        let lambda = operators::min_eigenvalue(&geo.m[0]);
        assert!(
            lambda > operators::EIGEN_FLOOR,
            "{deg} degrees: lambda_min {lambda}"
        );
        p.colour.fill(0.0);
        operators::floor_surface_gradients(&mut geo, &p);
        let f: Vec<f64> = (0..p.len())
            .map(|i| 3.0 * p.x[i] - 2.0 * p.y[i] + 1.0)
            .collect();
        let n = p.len();
        let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
        operators::gradient(&f, &p.vol, &lists, &geo, &mut gx, &mut gy);
        // Round-off of sums of O(1 / dx) terms amplified by |G| <= 1 / lambda_min.
        assert!(
            (gx[0] - 3.0).abs() < 1e-9 && (gy[0] + 2.0).abs() < 1e-9,
            "{deg} degrees (lambda_min {lambda}): ({}, {})",
            gx[0],
            gy[0]
        );
    }
}

/// `floored_inverse` is M's inverse where lambda_min >= EIGEN_FLOOR, and floors M's
/// eigenvalues elsewhere: G M v_k = min(1, lambda_k / floor) v_k on M's eigenvectors.
#[test]
fn the_correction_matrix_floors_only_small_eigenvalues() {
    let floor = operators::EIGEN_FLOOR;
    let spectra = [
        (1.0, 1.0),
        (1.2, 0.5),
        (0.9, 0.2),
        (1.0, 0.19),
        (0.6, 1e-3),
        (0.1, 0.05),
        (0.7, 0.0),
    ];
    for &(l1, l2) in &spectra {
        for k in 0..12 {
            let t = k as f64 * 0.27;
            let (s, c) = f64::sin_cos(t);
            // M = l1 v1 v1^T + l2 v2 v2^T, v1 = (c, s), v2 = (-s, c).
            let m = [
                l1 * c * c + l2 * s * s,
                (l1 - l2) * c * s,
                l1 * s * s + l2 * c * c,
            ];
            let g = operators::floored_inverse(m);
            for (l, v) in [(l1, [c, s]), (l2, [-s, c])] {
                let (mx, my) = operators::apply_sym(&m, v[0], v[1]);
                let (gx, gy) = operators::apply_sym(&g, mx, my);
                let want = (l / floor).min(1.0);
                // Round-off of a 2x2 inverse or eigen-decomposition, |G| <= 1 / floor.
                let tol = 1e-13 / floor;
                assert!(
                    (gx - want * v[0]).abs() < tol && (gy - want * v[1]).abs() < tol,
                    "M eigenvalues ({l1}, {l2}), angle {t}: G M v = ({gx}, {gy}), want {want} v"
                );
            }
            if operators::min_eigenvalue(&m) >= floor {
                let det = m[0] * m[2] - m[1] * m[1];
                assert_eq!(
                    g,
                    [m[2] / det, -m[1] / det, m[0] / det],
                    "the exact inverse"
                );
            }
        }
    }
}

/// The pressure equation counts the air beside a free surface as the correction's
/// gradient does (issue 8, `free_surface::air_in_laplacian`). The row of -lap dp of a
/// fluid particle beside the surface is Schwaiger's Laplacian (eq. 5) with the
/// air-counting gradient in its first-order term:
///   -2 L_i sum_j F_ij V_j [dp_j - dp_i - x_ij . (grad dp_i + (dp_i - 0) b_i)],
/// the air's increment 0 as in the correction. Without it the matrix row is the plain
/// Laplacian, Neumann across the cut support, while the gradient of eq. (12) sees the
/// air as a Dirichlet value: in the validation dam break (dx = 0.02, t = 1.66) the
/// one-step pressure map then had a period-2 mode with z = -1.39 to -1.61 on the rim of
/// an air pocket under the toe (`examples/dam_mode.rs`), and 0.67 to 0.77 with the term.
/// A disordered block (each site moved by up to 0.2 dx) with its surface detected; an
/// increment with dp = 0 on the surface and arbitrary values inside.
#[test]
fn pressure_rows_beside_the_surface_count_the_air_as_the_gradient_does() {
    let mut state: u64 = 777;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 33) as f64 / (1u64 << 31) as f64 - 0.5
    };
    let mut pts = Vec::new();
    for a in 0..16 {
        for b in 0..12 {
            pts.push(((a as f64 + 0.4 * rnd()) * DX, (b as f64 + 0.4 * rnd()) * DX));
        }
    }
    let mut s = build(&pts, Periodicity::none());
    detect_all(&mut s);
    let n = s.p.len();
    let dp: Vec<f64> = (0..n)
        .map(|i| if s.p.is_free_surface(i) { 0.0 } else { rnd() })
        .collect();
    let m = isph::scheme::pressure_matrix(&s.p, &s.lists, &s.geo, None);
    let mut adp = vec![0.0; n];
    m.a.spmv(&dp, &mut adp);
    let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
    operators::gradient(&dp, &s.p.vol, &s.lists, &s.geo, &mut gx, &mut gy);
    add_air_pressure(&s.p, &s.lists, &s.geo, &dp, None, &mut gx, &mut gy);
    let mut plain = vec![0.0; n];
    operators::laplacian(&dp, &s.p.vol, &s.lists, &s.geo, &mut plain);
    let (mut rows, mut largest_air) = (0, 0.0_f64);
    for i in 0..n {
        let beside = !s.p.is_free_surface(i)
            && s.lists
                .of(i)
                .iter()
                .any(|q| s.p.is_free_surface(q.j as usize));
        if !beside {
            continue;
        }
        let mut sum = 0.0;
        for q in s.lists.of(i) {
            let j = q.j as usize;
            let w = q.f * s.p.vol[j];
            sum += w * (dp[j] - dp[i] - q.dx * gx[i] - q.dy * gy[i]);
        }
        let expected = -2.0 * s.geo.lap_l[i] * sum;
        // Sums of ~20 terms of size |dp| / dx^2 = 400 to round-off: 1e-9 relative.
        let scale = 1e-9 * 400.0 * 20.0;
        assert!(
            (adp[i] - expected).abs() < scale,
            "({:.3}, {:.3}): matrix {} against {expected}",
            s.p.x[i],
            s.p.y[i],
            adp[i]
        );
        largest_air = largest_air.max((expected + plain[i]).abs() / expected.abs().max(1.0));
        rows += 1;
    }
    assert!(rows > 40, "{rows} rows beside the surface");
    // The air's part is not small on these rows (the test would pass a plain row
    // otherwise): at least a tenth of the row's value somewhere.
    assert!(largest_air > 0.1, "largest share of the air {largest_air}");
}
