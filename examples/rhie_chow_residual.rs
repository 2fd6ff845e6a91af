//! How much of the Rhie-Chow filter's residual (eq. 24: R_i = s_i sum_j c_ij B_ij,
//! B_ij = p_j - p_i - (grad p_i + grad p_j) . x_ij / 2, `operators::rhie_chow_divergence`)
//! the pressure carries over time, with the filter on and off, in the stream onto a
//! cylinder of `verification/stagnation.rs` (U = 1, Re 180, dx 0.2, inlet at x0). R is
//! what a checkerboard of the pressure shows up as (on it R is the pressure equation's
//! Laplacian of the checkerboard), so its size away from walls asks whether the
//! checkerboard of the unfiltered pressure stays bounded (README, "The Rhie-Chow filter's
//! dependence on dt").
//!
//! `cargo run --release --example rhie_chow_residual -- X0 T_END EVERY [off]` prints,
//! every EVERY time units, the RMS and largest |R| over fluid rows that see no wall or dummy (away
//! from the body), and the largest |R| over the rows that see one, with that row's R
//! split by the kind of neighbour j of each pair (fluid, wall, dummy).
//!
//! `-- X0 potential` instead: R at t = 0 of the potential-flow pressure
//! p = (1 - |u|^2) / 2, |u|^2 = 1 - 2 cos(2 theta) a^2/r^2 + a^4/r^4 (a = 0.5), set on every
//! particle (its analytic continuation inside the body, singular at r = 0), and again
//! with the wall particles at the wall line's value at their angle and the dummies as
//! copies of them (as the solver's wall-side pressures are): the residual of a smooth
//! stagnation-point field on this layout.
use isph::config::parse_case;
use isph::operators::{self, RhieChow};
use isph::particles::Kind;
use isph::scheme::Simulation;
use isph::testing::Channel;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    assert!(
        args.len() == 2 || args.len() == 3 || args.len() == 4,
        "usage: rhie_chow_residual X0 T_END EVERY [off]"
    );
    let x0: f64 = args[0].parse().expect("X0");
    if args[1] == "potential" {
        potential(x0);
        return;
    }
    let t_end: f64 = args[1].parse().expect("T_END");
    let every: f64 = args[2].parse().expect("EVERY");
    let off = args.get(3).map(String::as_str) == Some("off");
    let mut sim = stream(x0, t_end, !off);
    let mut next = every;
    while sim.t < t_end {
        if let Err(e) = sim.advance() {
            println!("t = {:.3}: {e}", sim.t);
            return;
        }
        if sim.t < next {
            continue;
        }
        next += every;
        print!("filter {} t {:.2}: ", if off { "off" } else { "on" }, sim.t);
        report(&sim);
    }
}

/// The stream onto the cylinder of `verification/stagnation.rs`.
fn stream(x0: f64, t_end: f64, filter: bool) -> Simulation {
    let channel = Channel::stagnation_stream(x0, t_end);
    let mut case = parse_case(&channel.toml(), "stagnation.toml").expect("case");
    case.rhie_chow.enabled = filter;
    // LAPLACIAN=fatehi-manzari: the consistent Laplacian (`[operators] laplacian`), whose
    // weights the filter takes too.
    if std::env::var("LAPLACIAN").as_deref() == Ok("fatehi-manzari") {
        case.operators.laplacian = isph::operators::Laplacian::FatehiManzari;
    }
    Simulation::new(case)
}

/// The potential-flow pressure at t = 0 (see the module's comment).
fn potential(x0: f64) {
    let mut sim = stream(x0, 1.0, true);
    let p = &mut sim.particles;
    for i in 0..p.len() {
        let (x, y) = (p.x[i], p.y[i]);
        let r2 = x * x + y * y;
        let cos2 = (x * x - y * y) / r2;
        let a2 = 0.25;
        let u2 = 1.0 - 2.0 * cos2 * a2 / r2 + a2 * a2 / (r2 * r2);
        p.p[i] = 0.5 * (1.0 - u2);
    }
    print!("potential flow, continued inside the body: ");
    report(&sim);
    // The wall particles at the wall line's value at their angle (|u|^2 = 4 sin^2 theta
    // on r = a), the dummies as copies of theirs: the solver's wall-side pressures.
    let p = &mut sim.particles;
    for i in 0..p.len() {
        if p.kind[i] == Kind::Wall {
            let s2 = p.y[i] * p.y[i] / (p.x[i] * p.x[i] + p.y[i] * p.y[i]);
            p.p[i] = 0.5 * (1.0 - 4.0 * s2);
        }
    }
    for i in 0..p.len() {
        if p.kind[i] == Kind::WallDummy {
            p.p[i] = p.p[p.link[i] as usize];
        }
    }
    print!("potential flow, walls at the wall line's value, dummies as copies: ");
    report(&sim);
}

/// Prints R away from walls and at the worst row that sees a wall, split by kind.
fn report(sim: &Simulation) {
    let p = &sim.particles;
    let n = p.len();
    let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
    operators::gradient(&p.p, &p.vol, &sim.lists, &sim.geo, &mut gx, &mut gy);
    let zero = vec![0.0; n];
    let rc = RhieChow {
        u: &zero,
        v: &zero,
        p: &p.p,
        gpx: &gx,
        gpy: &gy,
        dt: 1.0,
    };
    // With u = 0 and dt = 1 the Rhie-Chow divergence is -R.
    let mut r = vec![0.0; n];
    operators::rhie_chow_divergence(&rc, &p.vol, &sim.lists, &sim.geo, &mut r);
    let sees_wall = |i: usize| {
        sim.lists
            .of(i)
            .iter()
            .any(|q| matches!(p.kind[q.j as usize], Kind::Wall | Kind::WallDummy))
    };
    let (mut s2, mut k, mut inner_max, mut wall_max) = (0.0, 0usize, 0.0f64, 0.0f64);
    let mut worst = usize::MAX;
    for i in (0..n).filter(|&i| p.kind[i] == Kind::Fluid && !p.is_free_surface(i)) {
        if sees_wall(i) {
            if r[i].abs() > wall_max {
                wall_max = r[i].abs();
                worst = i;
            }
        } else {
            s2 += r[i] * r[i];
            k += 1;
            inner_max = inner_max.max(r[i].abs());
        }
    }
    println!(
        "away from walls RMS |R| {:.3} max {:.3} ({k} rows); rows that see a wall max {:.3}",
        (s2 / k.max(1) as f64).sqrt(),
        inner_max,
        wall_max
    );
    if worst == usize::MAX {
        return;
    }
    // R of that row by neighbour kind: s_i c_ij B_ij summed over j of each kind
    // (the sum of the three is R_i = minus the divergence printed above).
    let i = worst;
    let mut by_kind = [0.0; 3];
    let mut count = [0usize; 3];
    for q in sim.lists.of(i) {
        let j = q.j as usize;
        let b = p.p[j] - p.p[i] - 0.5 * ((gx[i] + gx[j]) * q.dx + (gy[i] + gy[j]) * q.dy);
        let c = operators::laplacian_scale(&sim.geo, i)
            * operators::laplacian_coeff(&sim.geo, i, q, &p.vol)
            * b;
        let k = match p.kind[j] {
            Kind::Wall => 1,
            Kind::WallDummy => 2,
            _ => 0,
        };
        by_kind[k] += c;
        count[k] += 1;
    }
    println!(
            "  row {} at ({:.3}, {:.3}), r {:.3}: R {:.3} = fluid {:.3} ({}) + wall {:.3} ({}) + dummy {:.3} ({})",
            p.id[i],
            p.x[i],
            p.y[i],
            p.x[i].hypot(p.y[i]),
            -r[i],
            by_kind[0],
            count[0],
            by_kind[1],
            count[1],
            by_kind[2],
            count[2]
        );
}
