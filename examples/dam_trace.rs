//! Stage-by-stage trace of the dam break from a checkpoint: the state of one particle
//! (TRACK=id) after each stage of every step, to find which stage moves a particle into
//! the bed.
//!
//!     cargo run --release --example dam_trace -- CHECKPOINT STEPS   (TRACK=id, ALL=1)
//!
//! ALL=1 prints, each step, the fluid particle with the largest downward displacement
//! below y < dx and the stage split of that displacement. With TRACK: SCAN=1 prints the
//! free-surface scan's inputs for the particle (lambda, kernel-sum normal, neighbours
//! in Marrone's umbrella); WDIV=1 the plain and Rhie-Chow divergences of u* on the wall
//! rows beside it and its own term in them, and on its own row; DUMPID=STEP its neighbourhood at that step
//! as test literals (x/dx, y/dx, kind, previous colour). BOX=x0,x1,y0,y1 lists the
//! fluid particles in a box each step (flag, lambda, neighbour counts, p^n).

use isph::checkpoint;
use isph::config::parse_case;
use isph::particles::Kind;
use isph::scheme::{Backend, CpuBackend, Simulation, State, StepContext};

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let rs = checkpoint::read(std::path::Path::new(&a[0])).unwrap();
    let steps: usize = a.get(1).map_or(100, |s| s.parse().unwrap());
    let mut case = parse_case(&rs.case_toml, "ckpt").unwrap();
    if std::env::var("NORC").is_ok() {
        case.rhie_chow.enabled = false;
    }
    let mut sim = Simulation::from_state(case, rs.particles, rs.t, rs.step as usize, rs.initial_dt);
    let track: Option<i64> = std::env::var("TRACK").ok().map(|s| s.parse().unwrap());
    let mut b = CpuBackend::default();
    let dx = sim.params.dx;
    for _ in 0..steps {
        let dt = sim.time_step();
        let reorder = sim.step.is_multiple_of(isph::scheme::REORDER_INTERVAL);
        let mut s = State {
            particles: &mut sim.particles,
            lists: &mut sim.lists,
            grid: &mut sim.grid,
            geo: &mut sim.geo,
            normal: &mut sim.normal,
        };
        let ctx = StepContext {
            case: &sim.case,
            params: &sim.params,
            period: &sim.period,
            open: &sim.open,
            lanes: &sim.lanes,
            dt,
            verlet: false,
        };
        if reorder {
            b.reorder(&mut s, &ctx);
        }
        let n = s.particles.len();
        let snap = |p: &isph::particles::Particles| -> Vec<[f64; 5]> {
            (0..p.len())
                .map(|i| [p.x[i], p.y[i], p.u[i], p.v[i], p.p[i]])
                .collect()
        };
        let s0 = snap(s.particles);
        let c0: Vec<f64> = s.particles.colour.clone();
        b.intermediate_positions(&mut s, &ctx);
        b.neighbours(&mut s, &ctx);
        b.free_surface(&mut s, &ctx);
        b.open_boundary_values(&mut s, &ctx);
        b.dry_walls(&mut s, &ctx);
        b.dummies(&mut s, &ctx);
        let s1 = snap(s.particles); // x*, p^n (walls dried)
        if std::env::var("DUMP").is_ok() {
            let p = &*s.particles;
            for i in 0..n {
                if p.kind[i] == Kind::Fluid
                    && !p.is_free_surface(i)
                    && isph::operators::min_eigenvalue(&s.geo.m[i]) <= 0.2
                {
                    let nb: Vec<String> = s
                        .lists
                        .of(i)
                        .iter()
                        .map(|q| {
                            format!(
                                "({:.3},{:.3},{:?},c{})",
                                q.dx / dx,
                                q.dy / dx,
                                p.kind[q.j as usize],
                                p.colour[q.j as usize]
                            )
                        })
                        .collect();
                    println!(
                        "   DUMP step {} id {} at ({:.3},{:.3}) lam {:.3}: {}",
                        sim.step,
                        p.id[i],
                        p.x[i],
                        p.y[i],
                        isph::operators::min_eigenvalue(&s.geo.m[i]),
                        nb.join(" ")
                    );
                }
            }
        }
        if let (Some(id), true) = (track, std::env::var("FLIP").is_ok()) {
            let p = &*s.particles;
            if let Some(c) = (0..n).find(|&i| p.id[i] as i64 == id && p.kind[i] == Kind::Fluid) {
                let mut v = Vec::new();
                for q in s
                    .lists
                    .of(c)
                    .iter()
                    .chain(std::iter::once(&isph::neighbours::Pair {
                        j: c as u32,
                        ..s.lists.of(c)[0]
                    }))
                {
                    let j = q.j as usize;
                    if p.kind[j] == Kind::Fluid && (c0[j] < 0.5) != (p.colour[j] < 0.5) {
                        v.push(format!(
                            "{}:{}->{} p^n was {:.1}",
                            p.id[j],
                            if c0[j] < 0.5 { "fs" } else { "in" },
                            if p.colour[j] < 0.5 { "fs" } else { "in" },
                            s0[j][4]
                        ));
                    }
                }
                println!("   flips near {id}: {}", v.join("; "));
            }
        }
        if let Ok(bx) = std::env::var("BOX") {
            let v: Vec<f64> = bx.split(',').map(|t| t.parse().unwrap()).collect();
            let p = &*s.particles;
            for i in 0..n {
                if p.kind[i] == Kind::Fluid
                    && p.x[i] >= v[0]
                    && p.x[i] <= v[1]
                    && p.y[i] >= v[2]
                    && p.y[i] <= v[3]
                {
                    let (mut nf, mut nfs, mut nw) = (0, 0, 0);
                    for q in s.lists.of(i) {
                        match p.kind[q.j as usize] {
                            Kind::Fluid if p.is_free_surface(q.j as usize) => nfs += 1,
                            Kind::Fluid => nf += 1,
                            _ => nw += 1,
                        }
                    }
                    println!("   box step {} id {} ({:.3},{:.3}) fs {} lam {:.2} fluid {nf} fs {nfs} other {nw} p^n {:.2}", sim.step, p.id[i], p.x[i], p.y[i], p.is_free_surface(i), isph::operators::min_eigenvalue(&s.geo.m[i]), p.p[i]);
                }
            }
        }
        if let (Some(id), Ok(k)) = (track, std::env::var("DUMPID")) {
            let p = &*s.particles;
            if sim.step.to_string() == k {
                if let Some(i) = (0..n).find(|&i| p.id[i] as i64 == id && p.kind[i] == Kind::Fluid)
                {
                    for q in s.lists.of(i) {
                        let j = q.j as usize;
                        println!(
                            "        ({:.3}, {:.3}, Kind::{:?}, {:.1}),",
                            q.dx / dx,
                            q.dy / dx,
                            p.kind[j],
                            c0[j]
                        );
                    }
                }
            }
        }
        if let (Some(id), true) = (track, std::env::var("SCAN").is_ok()) {
            scan_of(&s, id, sim.params.h);
        }
        if let (Some(id), true) = (track, std::env::var("MU").is_ok()) {
            mu_rows(&s, id);
        }
        if let Ok(k) = std::env::var("SNAP") {
            // SNAP=STEP writes every particle at that step (after detection, before the
            // predictor) to snap-STEP.csv: id, kind, x, y, u, v, p^n, free surface, lambda.
            if k.split(',').any(|k| k == sim.step.to_string()) {
                let p = &*s.particles;
                let mut out = String::from("id,kind,x,y,u,v,p,fs,lam,nb\n");
                for i in 0..n {
                    out.push_str(&format!(
                        "{},{:?},{},{},{},{},{},{},{},{}\n",
                        p.id[i],
                        p.kind[i],
                        p.x[i],
                        p.y[i],
                        p.u[i],
                        p.v[i],
                        p.p[i],
                        p.is_free_surface(i) as u8,
                        isph::operators::min_eigenvalue(&s.geo.m[i]),
                        s.lists.of(i).len()
                    ));
                }
                std::fs::write(format!("snap-{}.csv", sim.step), out).unwrap();
            }
        }
        b.predictor(&mut s, &ctx).unwrap();
        let s2 = snap(s.particles); // u*
        if let (Some(id), true) = (track, std::env::var("WDIV").is_ok()) {
            wall_div(&s, &ctx, id);
        }
        let r = b.pressure_increment(&mut s, &ctx);
        if let Err(e) = r {
            println!("pressure failed {e}");
            return;
        }
        b.correction(&mut s, &ctx);
        let contacts = b.surface_contact(&mut s, &ctx);
        if contacts > 0 && track.is_some() {
            println!("   surface contacts this step: {contacts}");
        }
        let s3 = snap(s.particles); // u^{n+1}, p^{n+1}
        b.final_positions(&mut s, &ctx);
        let s4 = snap(s.particles); // x^{n+1}
        if let Some(id) = track {
            explain_shift(&s, &ctx, id);
        }
        b.shifting(&mut s, &ctx);
        let s5 = snap(s.particles);
        // As `Simulation::advance` (open channels: without these an outlet particle
        // reads as leaving the domain; the inlet level is not adjusted here).
        b.absorption(&mut s, &ctx);
        b.open_boundary_transfer(&mut s, &ctx);
        let chk = b.check_positions(&mut s, &ctx);
        let p = &*s.particles;
        let nb_desc = |i: usize| {
            let (mut nf, mut nfs, mut nw, mut nd) = (0, 0, 0, 0);
            let mut wp = Vec::new();
            for q in s.lists.of(i) {
                let j = q.j as usize;
                match p.kind[j] {
                    Kind::Fluid if p.is_free_surface(j) => nfs += 1,
                    Kind::Fluid => nf += 1,
                    Kind::Wall => {
                        nw += 1;
                        wp.push(format!("({:.2},{:.2}):{:.2}", p.x[j], p.y[j], p.p[j]));
                    }
                    _ => nd += 1,
                }
            }
            format!(
                "nb fluid {nf} fs {nfs} wall {nw} other {nd} walls {}",
                wp.join(" ")
            )
        };
        let show = |i: usize, tag: &str| {
            println!(
                "step {} t {:.4} dt {:.2e} {tag} id {} fs {}: x^n ({:.4},{:.4}) u^n ({:.3},{:.3}) p^n {:.3} | x* y {:.4} | u* ({:.3},{:.3}) | u' ({:.3},{:.3}) p' {:.3} | x' ({:.4},{:.4}) | shift ({:.2e},{:.2e}) | {}",
                sim.step, sim.t, dt, p.id[i], p.is_free_surface(i),
                s0[i][0], s0[i][1], s0[i][2], s0[i][3], s1[i][4], s1[i][1],
                s2[i][2], s2[i][3], s3[i][2], s3[i][3], s3[i][4], s4[i][0], s4[i][1],
                s5[i][0] - s4[i][0], s5[i][1] - s4[i][1], nb_desc(i)
            );
        };
        if let Some(id) = track {
            if let Some(i) = (0..n).find(|&i| p.id[i] as i64 == id && p.kind[i] == Kind::Fluid) {
                show(i, "track");
            }
        }
        if std::env::var("FAST").is_ok() {
            let k = (0..n)
                .filter(|&i| p.kind[i] == Kind::Fluid)
                .max_by(|&a, &b| p.u[a].hypot(p.v[a]).total_cmp(&p.u[b].hypot(p.v[b])))
                .unwrap();
            let m = (0..n)
                .max_by(|&a, &b| p.p[a].abs().total_cmp(&p.p[b].abs()))
                .unwrap();
            println!("fast step {} t {:.4} dt {:.2e} id {} at ({:.3},{:.3}) speed {:.2} fs {} | max|p| {:.1} {:?} id {} at ({:.3},{:.3}) nb {} lam {:.2}", sim.step, sim.t, dt, p.id[k], p.x[k], p.y[k], p.u[k].hypot(p.v[k]), p.is_free_surface(k), p.p[m], p.kind[m], p.id[m], p.x[m], p.y[m], s.lists.of(m).len(), isph::operators::min_eigenvalue(&s.geo.m[m]));
        }
        if std::env::var("ALL").is_ok() {
            if let Some(i) = (0..n)
                .filter(|&i| p.kind[i] == Kind::Fluid && s5[i][1] < 0.5 * dx)
                .min_by(|&a, &b| s5[a][1].total_cmp(&s5[b][1]))
            {
                show(i, "lowest");
            }
        }
        let _ = s;
        if let Err(e) = chk {
            println!("FAILED {e}");
            return;
        }
        sim.t += dt;
        sim.step += 1;
    }
}

/// The neighbours and ghosts of particle `id` that make its shift, before the shift.
fn explain_shift(s: &State<'_>, ctx: &StepContext<'_>, id: i64) {
    use isph::scheme::shifting;
    let p = &*s.particles;
    let Some(i) = (0..p.len()).find(|&i| p.id[i] as i64 == id && p.kind[i] == Kind::Fluid) else {
        return;
    };
    let cs = &ctx.case.shifting;
    let sp = shifting::ShiftParams {
        c: cs.coefficient,
        c_fs: cs.coefficient * cs.free_surface_factor,
        u_ref: ctx.params.u_ref,
        dt: ctx.dt,
        ghost_dx: ctx.params.dx,
        ghost_h: ctx.params.h,
        ghost_layers: ctx.params.dummy_layers,
    };
    let (gx, gy, _) = shifting::ghosts(p, s.normal, &sp, ctx.period);
    let support = isph::neighbours::max_support(&p.h);
    let mut near: Vec<(f64, String)> = Vec::new();
    for q in s.lists.of(i) {
        let j = q.j as usize;
        let (dx, dy) = (p.x[j] - p.x[i], p.y[j] - p.y[i]);
        let r = dx.hypot(dy);
        if r < support {
            near.push((
                r,
                format!(
                    "{:?}{} id {} d ({:.4},{:.4}) n ({:.2},{:.2})",
                    p.kind[j],
                    if p.is_free_surface(j) { "*" } else { "" },
                    p.id[j],
                    dx,
                    dy,
                    s.normal[j][0],
                    s.normal[j][1]
                ),
            ));
        }
    }
    let _ = (&gx, &gy);
    for o in 0..p.len() {
        if p.kind[o] != Kind::Fluid || !p.is_free_surface(o) {
            continue;
        }
        let [nx, ny] = s.normal[o];
        for k in 1..=sp.ghost_layers {
            let d = k as f64 * sp.ghost_dx * (p.h[o] / sp.ghost_h);
            let (dx, dy) = (p.x[o] + d * nx - p.x[i], p.y[o] + d * ny - p.y[i]);
            let r = dx.hypot(dy);
            if r < support && (nx != 0.0 || ny != 0.0) {
                let (mut nf, mut nw) = (0, 0);
                for q in s.lists.of(o) {
                    match p.kind[q.j as usize] {
                        Kind::Fluid => nf += 1,
                        _ => nw += 1,
                    }
                }
                near.push((r, format!("ghost{k} d ({dx:.4},{dy:.4}) of id {} at ({:.4},{:.4}) n ({nx:.2},{ny:.2}) lambda {:.2} nb fluid {nf} other {nw}", p.id[o], p.x[o], p.y[o], isph::operators::min_eigenvalue(&s.geo.m[o]))));
            }
        }
    }
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    let list: Vec<String> = near
        .iter()
        .take(6)
        .map(|(r, d)| format!("r {:.4} {d}", r))
        .collect();
    println!(
        "   shift of {id} at ({:.4},{:.4}) n ({:.2},{:.2}); nearest: {}",
        p.x[i],
        p.y[i],
        s.normal[i][0],
        s.normal[i][1],
        list.join("; ")
    );
}

/// mu_ii = -(D G e_i)_i / A_ii (the incremental projection's feedback of a unit
/// increment at row i, with the air term, on the fluid velocities) for the tracked
/// particle and its interior fluid neighbours.
fn mu_rows(s: &State<'_>, id: i64) {
    let p = &*s.particles;
    let geo = &*s.geo;
    let lists = &*s.lists;
    let n = p.len();
    let Some(c) = (0..n).find(|&i| p.id[i] as i64 == id && p.kind[i] == Kind::Fluid) else {
        return;
    };
    let mut rows: Vec<usize> = vec![c];
    rows.extend(
        lists
            .of(c)
            .iter()
            .map(|q| q.j as usize)
            .filter(|&j| p.kind[j] == Kind::Fluid && !p.is_free_surface(j)),
    );
    let mut out = Vec::new();
    for &i in &rows {
        if p.is_free_surface(i) {
            continue;
        }
        let f: Vec<f64> = (0..n).map(|k| if k == i { 1.0 } else { 0.0 }).collect();
        let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
        isph::operators::gradient(&f, &p.vol, lists, geo, &mut gx, &mut gy);
        isph::scheme::free_surface::add_air_pressure(p, lists, geo, &f, None, &mut gx, &mut gy);
        for k in 0..n {
            if p.kind[k] != Kind::Fluid {
                gx[k] = 0.0;
                gy[k] = 0.0;
            }
        }
        let (mut d, mut a) = (0.0, 0.0);
        for q in lists.of(i) {
            let k = q.j as usize;
            let (wx, wy) = isph::operators::gradient_weight(geo, i, q, &p.vol);
            d += (gx[k] - gx[i]) * wx + (gy[k] - gy[i]) * wy;
            a += isph::operators::laplacian_coeff(geo, i, q, &p.vol);
        }
        let mu = -d / (2.0 * geo.lap_l[i] * a);
        // The Rhie-Chow filter's mean-gradient term of the spike's gradient, over the
        // diagonal: p^{n+1}_i of a spike p^n = e_i is about -(mu + s) (predictor's
        // grad p^n, filter and solve; 0 where the filter's term is D G).
        let mut sm = 0.0;
        for q in lists.of(i) {
            let k = q.j as usize;
            sm += isph::operators::laplacian_coeff(geo, i, q, &p.vol)
                * 0.5
                * ((gx[i] + gx[k]) * q.dx + (gy[i] + gy[k]) * q.dy);
        }
        let s_over_a = sm / a;
        // Rhie-Chow's compact pair term on the spike, over the PPE diagonal.
        let mut rc = 0.0;
        for q in lists.of(i) {
            let r = q.r2().sqrt();
            let (wx, wy) = isph::operators::gradient_weight(geo, i, q, &p.vol);
            rc += -(2.0 / r) * (q.dx / r * wx + q.dy / r * wy);
        }
        let kappa = rc / (2.0 * geo.lap_l[i] * a);
        let sees = lists
            .of(i)
            .iter()
            .any(|q| p.is_free_surface(q.j as usize) && p.kind[q.j as usize] == Kind::Fluid);
        let (mut bx, mut by) = (0.0, 0.0);
        for q in lists.of(i) {
            let w = q.f * p.vol[q.j as usize];
            bx += w * q.dx;
            by += w * q.dy;
        }
        let (bx, by) = isph::operators::apply_sym(&geo.g[i], bx, by);
        out.push(format!(
            "{}{}:mu {:.2} s {s_over_a:.2} z {:.2} kappa {kappa:.2} lam {:.2} |b|dx {:.2} nb {}",
            p.id[i],
            if sees { "s" } else { "" },
            mu,
            -(mu + s_over_a),
            isph::operators::min_eigenvalue(&geo.m[i]),
            bx.hypot(by) * 0.02,
            lists.of(i).len()
        ));
    }
    println!("   mu rows: {}", out.join("; "));
}

/// The free-surface detection's inputs for particle `id`: lambda, the kernel-sum
/// normal, and every neighbour with its kind, colour and whether it lies in the
/// Marrone umbrella about that normal (radius h).
fn scan_of(s: &State<'_>, id: i64, h: f64) {
    let p = &*s.particles;
    let geo = &*s.geo;
    let Some(i) = (0..p.len()).find(|&i| p.id[i] as i64 == id && p.kind[i] == Kind::Fluid) else {
        return;
    };
    let (mut ax, mut ay) = (0.0, 0.0);
    for q in s.lists.of(i) {
        let w = q.f * p.vol[q.j as usize];
        ax += w * q.dx;
        ay += w * q.dy;
    }
    let (bx, by) = isph::operators::apply_sym(&geo.g[i], ax, ay);
    let bm = bx.hypot(by);
    let (nx, ny) = (-bx / bm, -by / bm);
    let r = h;
    let (tx, ty) = (r * nx, r * ny);
    let mut v = Vec::new();
    for q in s.lists.of(i) {
        let (jx, jy) = (q.dx - tx, q.dy - ty);
        let inside = if q.r2() >= 2.0 * r * r {
            jx * jx + jy * jy < r * r
        } else {
            (jx * ny - jy * nx).abs() + (jx * nx + jy * ny).abs() < r
        };
        if inside {
            v.push(format!(
                "{:?} id {} c{} d ({:.3},{:.3})",
                p.kind[q.j as usize],
                p.id[q.j as usize],
                p.colour[q.j as usize],
                q.dx / h,
                q.dy / h
            ));
        }
    }
    println!(
        "   scan {id}: fs {} lam {:.3} |b|h {:.3} n ({nx:.2},{ny:.2}) nb {} in umbrella: {}",
        p.is_free_surface(i),
        isph::operators::min_eigenvalue(&geo.m[i]),
        bm * h,
        s.lists.of(i).len(),
        v.join("; ")
    );
}

/// The plain and Rhie-Chow divergences of u* (over dt) on the wall rows beside `id`,
/// with each wall's pressure p^n and the tracked particle's term in the plain one.
fn wall_div(s: &State<'_>, ctx: &StepContext<'_>, id: i64) {
    let p = &*s.particles;
    let n = p.len();
    let Some(i) = (0..n).find(|&i| p.id[i] as i64 == id && p.kind[i] == Kind::Fluid) else {
        return;
    };
    let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
    isph::operators::gradient(&p.p, &p.vol, s.lists, s.geo, &mut gx, &mut gy);
    let g = Some((ctx.params.gx, ctx.params.gy));
    isph::scheme::free_surface::add_air_pressure(p, s.lists, s.geo, &p.p, g, &mut gx, &mut gy);
    let mut plain = vec![0.0; n];
    isph::operators::divergence(&p.u, &p.v, &p.vol, s.lists, s.geo, &mut plain);
    let mut rc = vec![0.0; n];
    let r = isph::operators::RhieChow {
        u: &p.u,
        v: &p.v,
        p: &p.p,
        gpx: &gx,
        gpy: &gy,
        dt: ctx.dt,
    };
    isph::operators::rhie_chow_divergence(&r, &p.vol, s.lists, s.geo, &mut rc);
    let mut out = Vec::new();
    for q in s.lists.of(i) {
        let w = q.j as usize;
        if p.kind[w] != Kind::Wall {
            continue;
        }
        let own = s.lists.of(w).iter().find(|k| k.j as usize == i).map(|k| {
            let (wx, wy) = isph::operators::gradient_weight(s.geo, w, k, &p.vol);
            p.u[i] * wx + p.v[i] * wy
        });
        out.push(format!(
            "w{} ({:.3},{:.3}) p {:.2} div {:.3e} rc {:.3e} own {:.3e} lam {:.2}",
            p.id[w],
            p.x[w],
            p.y[w],
            p.p[w],
            plain[w] / ctx.dt,
            rc[w] / ctx.dt,
            own.unwrap_or(0.0) / ctx.dt,
            isph::operators::min_eigenvalue(&s.geo.m[w])
        ));
    }
    println!("   walls of {id}: {}", out.join("; "));
    // Its own row: the Rhie-Chow filter's part is rc - div (issue 11: at the front
    // stagnation point it cancels the approach, README "The stagnation point").
    println!(
        "   row of {id}: div {:.3e} rc {:.3e} filter {:.3e}",
        plain[i] / ctx.dt,
        rc[i] / ctx.dt,
        (rc[i] - plain[i]) / ctx.dt
    );
}
