//! The dam-break front's sensitivity (`validation/dam-break.toml` at spacing DX, to
//! T = t sqrt(2 g / a) = TEND): at each T in steps of 0.1, the front (largest x of a
//! fluid particle with at least k fluid neighbours within 2h, plus dx/2, as
//! `diagnostics::front` with k = MIN_NEIGHBOURS = 4) for k = 0 (any particle, PySPH's
//! largest x), 1, 2, 4, 6, 8, 12; the toe's thickness (the highest fluid particle, plus
//! dx/2, within 2a, 5a... of the k = 4 front: 5 dx, 0.1 and 0.25); and the largest
//! speed of a particle within 5 dx of that front.
//!
//!     cargo run --release --example dam_front -- DX TEND
use isph::config::parse_case;
use isph::diagnostics::front;
use isph::particles::Kind;
use isph::scheme::Simulation;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let dx: f64 = a[0].parse().unwrap();
    let t_end: f64 = a[1].parse().unwrap();
    let text = std::fs::read_to_string("validation/dam-break.toml").unwrap();
    let mut c = parse_case(&text, "dam-break.toml").unwrap();
    c.resolution.dx = dx;
    let mut sim = Simulation::new(c);
    let ts = (2.0f64).sqrt(); // T = t sqrt(2 g / a), a = g = 1
    let ks = [0usize, 1, 2, 4, 6, 8, 12];
    println!("T front(k={ks:?}) toe_height(5dx,0.1,0.25) toe_speed");
    let mut next = 0.0;
    while sim.t * ts < t_end {
        if sim.t * ts >= next - 1e-9 {
            next += 0.1;
            let p = &sim.particles;
            // One more than the count for fluid particles, 0 for the rest: k + 1 of these
            // selects fluid with at least k fluid neighbours, k = 0 included.
            let counts: Vec<usize> = front::body_counts(p, &sim.period, sim.params.h)
                .iter()
                .zip(&p.kind)
                .map(|(&c, &kd)| if kd == Kind::Fluid { c + 1 } else { 0 })
                .collect();
            let fr: Vec<f64> = ks
                .iter()
                .map(|&k| front::front_x(&p.x, &counts, k + 1, dx).unwrap_or(f64::NAN))
                .collect();
            let f4 = fr[3];
            let toe = |w: f64| {
                (0..p.len())
                    .filter(|&i| p.kind[i] == Kind::Fluid && p.x[i] > f4 - w && p.x[i] < f4)
                    .map(|i| p.y[i] + 0.5 * dx)
                    .fold(0.0, f64::max)
            };
            let speed = (0..p.len())
                .filter(|&i| p.kind[i] == Kind::Fluid && p.x[i] > f4 - 5.0 * dx)
                .map(|i| p.u[i].hypot(p.v[i]))
                .fold(0.0, f64::max);
            let fs: Vec<String> = fr.iter().map(|f| format!("{f:.3}")).collect();
            println!(
                "{:.2} {} {:.3} {:.3} {:.3} {:.3}",
                sim.t * ts,
                fs.join(" "),
                toe(5.0 * dx),
                toe(0.1),
                toe(0.25),
                speed
            );
        }
        sim.advance().unwrap();
    }
}
