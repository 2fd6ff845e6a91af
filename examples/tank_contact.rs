//! The hydrostatic tank (`cases/verification/hydrostatic-tank.toml` at spacing DX) to
//! time T, every 0.25: the bed pressure as `verification/solver.rs` measured it before
//! (`p0err`: the plain mean of the bed's boundary particles and the first fluid layer
//! under the middle half, against rho g H), the mean free-surface level less its start,
//! the largest speed, the number of contact walls (`scheme::contact`), the bed and
//! first-layer counts in that window (`nw`, `nf`), the bias that a count difference
//! gives the plain mean for exact hydrostatic values, and the mean hydrostatic error
//! p_i - rho g (H - y_i) of each of the two groups; then each contact wall: its place,
//! p, the static bound p_s, q = p - p_s and its fluid neighbours (id, x_ij / dx).
//!
//!     cargo run --release --example tank_contact -- DX T
use isph::config::parse_case;
use isph::particles::Kind;
use isph::scheme::{contact, Simulation};

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let dx: f64 = a[0].parse().unwrap();
    let t_end: f64 = a[1].parse().unwrap();
    let text = std::fs::read_to_string("cases/verification/hydrostatic-tank.toml").unwrap();
    let mut c = parse_case(&text, "t.toml").unwrap();
    c.resolution.dx = dx;
    let mut sim = Simulation::new(c);
    let top = (0..sim.particles.len())
        .filter(|&i| sim.particles.kind[i] == Kind::Fluid)
        .map(|i| sim.particles.y[i])
        .fold(0.0, f64::max);
    let mut next = 0.0;
    while sim.t < t_end - 1e-12 {
        sim.advance().unwrap();
        if sim.t + 1e-12 < next {
            continue;
        }
        next += 0.25;
        let p = &sim.particles;
        let g = (sim.params.gx, sim.params.gy);
        let walls = contact::contact_walls(p, &sim.lists, g);
        let (mut s, mut n) = (0.0, 0);
        for i in 0..p.len() {
            let mid = p.x[i] > 0.25 && p.x[i] < 0.75;
            let near = (p.kind[i] == Kind::Wall && p.ny[i] == 1.0)
                || (p.kind[i] == Kind::Fluid && p.y[i] < dx);
            if mid && near {
                s += p.p[i];
                n += 1;
            }
        }
        let p0 = s / n as f64;
        let (mut ew, mut nw, mut ef, mut nfl) = (0.0, 0, 0.0, 0);
        for i in 0..p.len() {
            if !(p.x[i] > 0.25 && p.x[i] < 0.75) {
                continue;
            }
            let e = p.p[i] - (-g.1) * (top - p.y[i]);
            if p.kind[i] == Kind::Wall && p.ny[i] == 1.0 {
                ew += e;
                nw += 1;
            } else if p.kind[i] == Kind::Fluid && p.y[i] < dx {
                ef += e;
                nfl += 1;
            }
        }
        // Bias of the two-population mean: (nw - nf) / (nw + nf) g dx / 2 for exact values.
        let bias = (nw as f64 - nfl as f64) / (nw + nfl) as f64 * (-g.1) * 0.5 * dx;
        let fs: Vec<usize> = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid && p.is_free_surface(i))
            .collect();
        let lvl = fs.iter().map(|&i| p.y[i]).sum::<f64>() / fs.len() as f64;
        let vmax = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(|i| p.u[i].hypot(p.v[i]))
            .fold(0.0, f64::max);
        println!(
            "t {:.3} step {} p0err {:+.3e} level-top {:+.3e} vmax {:.3e} contact {} nw {nw} nf {nfl} bias {:+.3e} wall_err {:+.3e} fluid_err {:+.3e}",
            sim.t,
            sim.step,
            (p0 + g.1 * top) / (-g.1 * top),
            lvl - top,
            vmax,
            walls.len(),
            bias,
            ew / nw as f64,
            ef / nfl as f64
        );
        for &(b, ps) in &walls {
            let nf: Vec<String> = sim
                .lists
                .of(b)
                .iter()
                .filter(|q| p.kind[q.j as usize] == Kind::Fluid)
                .map(|q| format!("{}({:.3},{:.3})", q.j, q.dx / dx, q.dy / dx))
                .collect();
            println!(
                "   wall {b} at ({:+.3},{:.3}) y-top {:+.2} dx  p {:+.4e} ps {:+.4e} q {:+.3e} fluid {}",
                p.x[b],
                p.y[b],
                (p.y[b] - top) / dx,
                p.p[b],
                ps,
                p.p[b] - ps,
                nf.join(" ")
            );
        }
    }
}
