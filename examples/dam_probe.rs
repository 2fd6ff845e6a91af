//! Dam-break probe: run the collapsing column and print per-step diagnostics: max speed,
//! the fastest particle and its kind of neighbours, free-surface count, lowest fluid y,
//! fluid volume.
//!
//!     cargo run --release --example dam_probe -- DX T_END [CFL]   (CASE=path: another case)

use isph::config::parse_case;
use isph::particles::Kind;
use isph::scheme::Simulation;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let dx: f64 = a.first().map_or(0.02, |s| s.parse().unwrap());
    let t_end: f64 = a.get(1).map_or(3.0, |s| s.parse().unwrap());
    // CASE=path runs another dam-break case file (e.g. the validation one).
    let path = std::env::var("CASE").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/cases/dam-break.toml").to_string()
    });
    let text = std::fs::read_to_string(&path).unwrap();
    let mut case = parse_case(&text, "dam.toml").unwrap();
    case.resolution.dx = dx;
    case.time.t_end = t_end;
    if let Some(c) = a.get(2) {
        case.time.cfl = c.parse().unwrap();
    }
    if std::env::var("NOSHIFT").is_ok() {
        case.shifting.enabled = false;
    }
    if std::env::var("NORC").is_ok() {
        case.rhie_chow.enabled = false;
    }
    let mut sim = Simulation::new(case);
    let every = std::env::var("EVERY")
        .ok()
        .map_or(20, |s| s.parse().unwrap());
    let vol0: f64 = (0..sim.particles.len())
        .filter(|&i| sim.particles.kind[i] == Kind::Fluid)
        .map(|i| sim.particles.vol[i])
        .sum();
    let t0 = std::time::Instant::now();
    let mut prev_colour: std::collections::HashMap<u64, f64> = Default::default();
    let mut flips_total = 0usize;
    while sim.t < t_end - 1e-12 {
        let st = match sim.advance() {
            Ok(s) => s,
            Err(e) => {
                println!("FAILED at t {:.4} step {}: {e}", sim.t, sim.step);
                std::process::exit(1);
            }
        };
        {
            let p = &sim.particles;
            for i in 0..p.len() {
                if p.kind[i] == Kind::Fluid {
                    let old = prev_colour.insert(p.id[i] as u64, p.colour[i]);
                    if old.is_some_and(|c| c != p.colour[i]) {
                        flips_total += 1;
                    }
                }
            }
        }
        if sim.step.is_multiple_of(every) && std::env::var("FLIPS").is_ok() {
            println!(
                "  free-surface flag changes so far: {flips_total} ({:.0} per unit time)",
                flips_total as f64 / sim.t
            );
        }
        if sim.step.is_multiple_of(every) {
            if std::env::var("LOC").is_ok() {
                sim.refresh_neighbours(isph::scheme::Order::Keep);
                let p = &sim.particles;
                let mut d = vec![0.0; p.len()];
                isph::operators::divergence(&p.u, &p.v, &p.vol, &sim.lists, &sim.geo, &mut d);
                let k = (0..p.len())
                    .filter(|&i| p.kind[i] == Kind::Fluid && !p.is_free_surface(i))
                    .max_by(|&a, &b| d[a].abs().total_cmp(&d[b].abs()))
                    .unwrap();
                let kinds: Vec<String> = sim
                    .lists
                    .of(k)
                    .iter()
                    .map(|q| {
                        let j = q.j as usize;
                        format!(
                            "{:?}{}",
                            p.kind[j],
                            if p.is_free_surface(j) && p.kind[j] == Kind::Fluid {
                                "*"
                            } else {
                                ""
                            }
                        )
                    })
                    .collect();
                let nfs = kinds.iter().filter(|s| s.ends_with('*')).count();
                let nwall = kinds.iter().filter(|s| s.starts_with("Wall")).count();
                // Interior rows whose M_i has a small eigenvalue (Marrone et al. 2010:
                // lambda <= 0.2 is at the free surface for certain).
                let low: Vec<usize> = (0..p.len())
                    .filter(|&i| {
                        p.kind[i] == Kind::Fluid
                            && !p.is_free_surface(i)
                            && isph::operators::min_eigenvalue(&sim.geo.m[i]) <= 0.2
                    })
                    .collect();
                println!(
                    "  max div {:.3e} at ({:.3},{:.3}) p {:.3} nb {} fs-nb {nfs} wall-nb {nwall} lambda_min {:.3}; interior rows with lambda <= 0.2: {} (|p| max {:.3})",
                    d[k],
                    p.x[k],
                    p.y[k],
                    p.p[k],
                    kinds.len(),
                    isph::operators::min_eigenvalue(&sim.geo.m[k]),
                    low.len(),
                    low.iter().map(|&i| p.p[i].abs()).fold(0.0, f64::max)
                );
            }
            if std::env::var("NEG").is_ok() {
                let p = &sim.particles;
                let (mut rows, mut worst, mut worst_at) = (0, 0.0f64, (0.0, 0.0, 0usize));
                for i in 0..p.len() {
                    // Rows of the pressure equation: interior fluid, walls that see fluid.
                    let fluid_row = p.kind[i] == Kind::Fluid && !p.is_free_surface(i);
                    let wall_row = p.kind[i] == Kind::Wall
                        && sim
                            .lists
                            .of(i)
                            .iter()
                            .any(|q| p.kind[q.j as usize] == Kind::Fluid);
                    if !fluid_row && !wall_row {
                        continue;
                    }
                    let cs: Vec<f64> = sim
                        .lists
                        .of(i)
                        .iter()
                        .map(|q| isph::operators::laplacian_coeff(&sim.geo, i, q, &p.vol))
                        .collect();
                    let pos: f64 = cs.iter().filter(|c| **c > 0.0).sum();
                    let neg: f64 = -cs.iter().filter(|c| **c < 0.0).sum::<f64>();
                    if neg > 0.0 {
                        rows += 1;
                    }
                    if pos > 0.0 && neg / pos > worst {
                        worst = neg / pos;
                        worst_at = (p.x[i], p.y[i], cs.len());
                    }
                }
                println!("  rows with negative Laplacian weights: {rows}, worst neg/pos {worst:.3} at ({:.3},{:.3}) nb {}", worst_at.0, worst_at.1, worst_at.2);
            }
            if std::env::var("MU").is_ok() {
                // Diagonal of the projection's feedback: for a pressure increment at one
                // interior particle i, mu_ii = -(D G)_ii / A_ii with A = -lap the PPE
                // matrix and D G the divergence of the corrected gradient that corrects
                // the fluid velocities. The incremental projection is stable for a mode
                // with 0 < mu < 4/3 (its per-step map z^2 - 2(1-mu) z + (1-mu)).
                let p = &sim.particles;
                let geo = &sim.geo;
                let (mut bad, mut mu_max, mut mu_min, mut at) =
                    (0, f64::MIN, f64::MAX, (0.0, 0.0, 0usize));
                for i in 0..p.len() {
                    if p.kind[i] != Kind::Fluid || p.is_free_surface(i) {
                        continue;
                    }
                    let (mut sx, mut sy, mut a) = (0.0, 0.0, 0.0);
                    for q in sim.lists.of(i) {
                        let w = q.f * p.vol[q.j as usize];
                        sx += w * q.dx;
                        sy += w * q.dy;
                        a += isph::operators::laplacian_coeff(geo, i, q, &p.vol);
                    }
                    let a = 2.0 * geo.lap_l[i] * a;
                    // The air term (free_surface::add_air_pressure) cancels the self term
                    // of a particle that sees the free surface.
                    let sees_surface = sim.lists.of(i).iter().any(|q| {
                        let j = q.j as usize;
                        p.kind[j] == Kind::Fluid && p.is_free_surface(j)
                    });
                    let (gix, giy) = if sees_surface && std::env::var("MU_PLAIN").is_err() {
                        (0.0, 0.0)
                    } else {
                        isph::operators::apply_sym(&geo.g[i], -sx, -sy)
                    };
                    let mut dg = 0.0;
                    for q in sim.lists.of(i) {
                        let k = q.j as usize;
                        let (gkx, gky) = if p.kind[k] == Kind::Fluid {
                            let w = -q.f * p.vol[i];
                            isph::operators::apply_sym(&geo.g[k], w * q.dx, w * q.dy)
                        } else {
                            (0.0, 0.0)
                        };
                        let (wx, wy) = isph::operators::gradient_weight(geo, i, q, &p.vol);
                        dg += (gkx - gix) * wx + (gky - giy) * wy;
                    }
                    let mu = -dg / a;
                    if !(0.0..=4.0 / 3.0).contains(&mu) {
                        bad += 1;
                    }
                    if mu > mu_max {
                        mu_max = mu;
                        at = (p.x[i], p.y[i], sim.lists.of(i).len());
                    }
                    mu_min = mu_min.min(mu);
                }
                println!("  rows with mu_ii outside (0, 4/3): {bad}; mu in [{mu_min:.3}, {mu_max:.3}], max at ({:.3},{:.3}) nb {}", at.0, at.1, at.2);
            }
            if let Ok(bx) = std::env::var("MUBOX") {
                // Full mu_ii = -(D G e_i)_i / A_ii for rows in the box x0,x1,y0,y1: the
                // gradient (with the air term) of a unit increment at i and its dummies,
                // applied to the fluid velocities only, as in the step.
                let b: Vec<f64> = bx.split(',').map(|v| v.parse().unwrap()).collect();
                let p = &sim.particles;
                let geo = &sim.geo;
                let n = p.len();
                let mut out = Vec::new();
                for i in 0..n {
                    let rowkind = match p.kind[i] {
                        Kind::Fluid if !p.is_free_surface(i) => "fluid",
                        Kind::Wall
                            if sim
                                .lists
                                .of(i)
                                .iter()
                                .any(|q| p.kind[q.j as usize] == Kind::Fluid) =>
                        {
                            "wall"
                        }
                        _ => continue,
                    };
                    if p.x[i] < b[0] || p.x[i] > b[1] || p.y[i] < b[2] || p.y[i] > b[3] {
                        continue;
                    }
                    let f: Vec<f64> = (0..n)
                        .map(|k| {
                            let own =
                                k == i || (p.kind[k] == Kind::WallDummy && p.link[k] as usize == i);
                            if own {
                                1.0
                            } else {
                                0.0
                            }
                        })
                        .collect();
                    let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
                    isph::operators::gradient(&f, &p.vol, &sim.lists, geo, &mut gx, &mut gy);
                    isph::scheme::free_surface::add_air_pressure(
                        p, &sim.lists, geo, &f, None, &mut gx, &mut gy,
                    );
                    for k in 0..n {
                        if p.kind[k] != Kind::Fluid {
                            gx[k] = 0.0;
                            gy[k] = 0.0;
                        }
                    }
                    let mut d = 0.0;
                    let mut a = 0.0;
                    for q in sim.lists.of(i) {
                        let k = q.j as usize;
                        let (wx, wy) = isph::operators::gradient_weight(geo, i, q, &p.vol);
                        d += (gx[k] - gx[i]) * wx + (gy[k] - gy[i]) * wy;
                        if f[k] == 0.0 {
                            a += isph::operators::laplacian_coeff(geo, i, q, &p.vol);
                        }
                    }
                    let mu = -d / (2.0 * geo.lap_l[i] * a);
                    out.push((mu, rowkind, p.x[i], p.y[i], p.p[i]));
                }
                out.sort_by(|a, b| a.0.total_cmp(&b.0));
                let show = |v: &(f64, &str, f64, f64, f64)| {
                    format!(
                        "{} ({:.3},{:.3}) mu {:.2e} p {:.2}",
                        v.1, v.2, v.3, v.0, v.4
                    )
                };
                if let (Some(lo), Some(hi)) = (out.first(), out.last()) {
                    let bad = out
                        .iter()
                        .filter(|v| !(0.0..=4.0 / 3.0).contains(&v.0))
                        .count();
                    println!(
                        "  box rows {}: outside (0, 4/3) {bad}; lowest {}; highest {}",
                        out.len(),
                        show(lo),
                        show(hi)
                    );
                }
            }
            if std::env::var("WALLS").is_ok() {
                let p = &sim.particles;
                let (mut n_all_fs, mut pmax, mut pmin) = (0, f64::MIN, f64::MAX);
                for i in 0..p.len() {
                    if p.kind[i] != Kind::Wall {
                        continue;
                    }
                    let fl: Vec<usize> = sim
                        .lists
                        .of(i)
                        .iter()
                        .map(|q| q.j as usize)
                        .filter(|&j| p.kind[j] == Kind::Fluid)
                        .collect();
                    if !fl.is_empty() && fl.iter().all(|&j| p.is_free_surface(j)) {
                        n_all_fs += 1;
                        pmax = pmax.max(p.p[i]);
                        pmin = pmin.min(p.p[i]);
                    }
                }
                println!("  walls seeing only free-surface fluid: {n_all_fs}, p in [{pmin:.3}, {pmax:.3}]");
            }
            if let Ok(id) = std::env::var("TRACK") {
                let id: u64 = id.parse().unwrap();
                let p = &sim.particles;
                if let Some(i) =
                    (0..p.len()).find(|&i| p.id[i] as u64 == id && p.kind[i] == Kind::Fluid)
                {
                    let walls: Vec<String> = sim
                        .lists
                        .of(i)
                        .iter()
                        .filter(|q| p.kind[q.j as usize] == Kind::Wall)
                        .map(|q| format!("{:.2}", p.p[q.j as usize]))
                        .collect();
                    let nf = sim
                        .lists
                        .of(i)
                        .iter()
                        .filter(|q| p.kind[q.j as usize] == Kind::Fluid)
                        .count();
                    println!("  track {id}: ({:.4},{:.4}) u ({:.3},{:.3}) p {:.3} fs {} fluid-nb {nf} wall p {:?}", p.x[i], p.y[i], p.u[i], p.v[i], p.p[i], p.is_free_surface(i), walls);
                }
            }
            let p = &sim.particles;
            let k = (0..p.len())
                .filter(|&i| p.kind[i] == Kind::Fluid)
                .max_by(|&a, &b| p.u[a].hypot(p.v[a]).total_cmp(&p.u[b].hypot(p.v[b])))
                .unwrap();
            let ymin = (0..p.len())
                .filter(|&i| p.kind[i] == Kind::Fluid)
                .map(|i| p.y[i])
                .fold(f64::MAX, f64::min);
            let xmax = (0..p.len())
                .filter(|&i| p.kind[i] == Kind::Fluid)
                .map(|i| p.x[i])
                .fold(f64::MIN, f64::max);
            println!(
                "step {:5} t {:.4} dt {:.5} umax {:.3} at ({:.3},{:.3}) fs {} p {:.3} | max_div {:.2e} fs_count {} ymin {:.4} xmax {:.3} vol_err {:.2e} wall {:.0}s",
                sim.step, sim.t, st.dt, st.max_speed, p.x[k], p.y[k], p.is_free_surface(k), p.p[k],
                st.max_div, st.free_surface, ymin, xmax, st.fluid_volume / vol0 - 1.0, t0.elapsed().as_secs_f64()
            );
        }
    }
    println!(
        "DONE t {:.4} wall {:.0}s",
        sim.t,
        t0.elapsed().as_secs_f64()
    );
}
