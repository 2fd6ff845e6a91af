//! Open-channel probe (issue 11): still water or a uniform stream 1 deep in an open
//! channel over a bed, with or without absorption layers; prints the fluid volume, the
//! surface's deviation from the still-water level, the hydrostatic pressure error and
//! which inlet and outlet particles are on the free surface.
//!
//!     cargo run --release --example channel_probe -- LENGTH T_END [U] [LAYER]
//!
//! U: the inlet speed (0: still water); LAYER: the absorption layer length (0: none).

use isph::particles::Kind;
use isph::scheme::Simulation;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let arg = |k: usize, d: f64| a.get(k).map_or(d, |s| s.parse().unwrap());
    let (length, t_end, u, layer) = (arg(0, 2.0), arg(1, 10.0), arg(2, 0.0), arg(3, 0.5));
    let mut tables = format!("[inlet]\nvelocity = {u:?}\n");
    if let Ok(x0) = std::env::var("BLASIUS") {
        tables += &format!("blasius = {{ development_length = {x0} }}\n");
    }
    if layer > 0.0 {
        tables += &format!("absorption = {{ length = {layer:?} }}\n");
        tables += &format!("[outlet]\nabsorption = {{ length = {layer:?} }}\n");
    }
    let text = isph::testing::open_channel(length, u != 0.0, &tables);
    let mut case = isph::config::parse_case(&text, "c.toml").unwrap();
    case.time.t_end = t_end;
    if u != 0.0 {
        case.physics.reference_velocity = u;
    }
    if let Ok(re) = std::env::var("RE") {
        case.physics.re = re.parse().unwrap();
    }
    let mut sim = Simulation::new(case);
    let level = 0.95;
    let every = std::env::var("EVERY")
        .ok()
        .map_or(1.0, |s| s.parse().unwrap());
    let mut next = 0.0;
    let n0 = count(&sim);
    loop {
        if sim.t >= next - 1e-12 {
            report(&sim, level, n0);
            next += every;
        }
        if sim.t >= t_end - 1e-12 {
            break;
        }
        if let Err(e) = sim.advance() {
            println!("FAILED at t {:.4}: {e}", sim.t);
            report(&sim, level, n0);
            break;
        }
    }
}

fn count(sim: &Simulation) -> usize {
    sim.particles
        .kind
        .iter()
        .filter(|&&k| k == Kind::Fluid)
        .count()
}

fn report(sim: &Simulation, level: f64, n0: usize) {
    let p = &sim.particles;
    let g = -sim.params.gy;
    let mut surf: f64 = 0.0;
    let mut perr: f64 = 0.0;
    let mut worst = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid {
            continue;
        }
        if p.is_free_surface(i) {
            surf = surf.max((p.y[i] - level).abs());
        } else {
            let want = g * (level - p.y[i]);
            let e = (p.p[i] - want).abs() / (g * level);
            if e > perr {
                perr = e;
                worst = (p.x[i], p.y[i]);
            }
        }
    }
    let out_fs: Vec<String> = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Outlet && p.is_free_surface(i))
        .map(|i| format!("({:.2},{:.2})", p.x[i], p.y[i]))
        .collect();
    let (umax, fast) = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| (p.u[i].hypot(p.v[i]), i))
        .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a });
    print!(
        "fastest ({:.3},{:.3}) c {} ",
        p.x[fast], p.y[fast], p.colour[fast]
    );
    if std::env::var("PROFILE").is_ok() {
        let mut top: Vec<(f64, f64)> = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid && p.is_free_surface(i))
            .map(|i| (p.x[i], p.y[i]))
            .collect();
        top.sort_by(|a, b| a.0.total_cmp(&b.0));
        let s: Vec<String> = top
            .iter()
            .map(|(x, y)| format!("{x:.2}:{:+.4}", y - level))
            .collect();
        println!("   surface {}", s.join(" "));
    }
    if std::env::var("DETAIL").is_ok() {
        // Bottom row and the row at mid-depth: x, kind, u, v, p - hydrostatic.
        let mut rows: Vec<usize> = (0..p.len())
            .filter(|&i| {
                matches!(p.kind[i], Kind::Fluid | Kind::Outlet | Kind::InletBoundary)
                    && ((p.y[i] - 0.05).abs() < 0.03 || (p.y[i] - 0.95).abs() < 0.03)
            })
            .collect();
        rows.sort_by(|&a, &b| {
            (p.y[a] > 0.5)
                .cmp(&(p.y[b] > 0.5))
                .then(p.x[a].total_cmp(&p.x[b]))
        });
        for i in rows {
            println!(
                "   x {:.3} y {:.3} {:?} c {} u {:+.4} v {:+.4} dp {:+.4}",
                p.x[i],
                p.y[i],
                p.kind[i],
                p.colour[i],
                p.u[i],
                p.v[i],
                p.p[i] - g * (level - p.y[i])
            );
        }
    }
    let water = (0..p.len())
        .filter(|&i| matches!(p.kind[i], Kind::Fluid | Kind::Outlet))
        .count();
    print!("water {water} ");
    println!(
        "t {:7.3} step {:5} fluid {} ({:+.3}%) surf dev {:.4} p err {:.4} at ({:.2},{:.2}) umax {:.4} outlet fs {}",
        sim.t,
        sim.step,
        count(sim),
        100.0 * (count(sim) as f64 / n0 as f64 - 1.0),
        surf,
        perr,
        worst.0,
        worst.1,
        umax,
        out_fs.join(" ")
    );
}
