//! A cylinder case file run to a fixed `t_end` and measured over a fixed window, as
//! `re40_window` does for the built-in Re = 40 case, but for any case file: with
//! refinement zones (issue 10, paper section 2.8) or, with `uniform`, with the zones
//! dropped and every particle at the zones' finest spacing (the cost criterion of issue
//! 10: zoned against uniform particles at the finest spacing in the same domain).
//!
//! `cargo run --release --example zones_window -- CASE T_END WINDOW STEPS_CSV [uniform]`
//! writes one row per step to STEPS_CSV (t, dt, particles, splits, merges, fluid volume
//! before and after the pass, Cd, Cl, pressure iterations, the step's wall seconds) and
//! prints one JSON line (with ZONES_WINDOW_WALL_LIMIT=S in the environment the run stops
//! after S wall seconds and the window is the last WINDOW of the time reached): Cd (time mean over the last WINDOW), L/D and the separation
//! angle (means of samples once per time unit over the window), particle counts, wall
//! and CPU seconds (process user + system time from /proc/self/stat, Linux; null
//! elsewhere), wall seconds per unit simulated time, and the fluid volume drift.
use isph::config::load_case;
use isph::diagnostics::wake;
use isph::neighbours::{self, CellGrid};
use isph::scheme::Simulation;
use std::io::Write;
use std::time::Instant;

/// User + system CPU seconds of this process (fields 14 and 15 of /proc/self/stat, in
/// clock ticks of 100 Hz, the Linux USER_HZ).
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let (u, k): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    Some((u + k) / 100.0)
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    assert!(
        a.len() == 4 || (a.len() == 5 && a[4] == "uniform"),
        "usage: zones_window CASE T_END WINDOW STEPS_CSV [uniform]"
    );
    let num = |s: &str| s.parse::<f64>().expect("T_END and WINDOW are numbers");
    let (t_end, window) = (num(&a[1]), num(&a[2]));
    let mut case = load_case(std::path::Path::new(&a[0])).unwrap_or_else(|e| panic!("{e}"));
    case.time.t_end = t_end;
    let deepest = case.zones.iter().map(|z| z.level).max().unwrap_or(0);
    let finest = case.resolution.dx / isph::zones::RATIO.powi(deepest as i32);
    if a.len() == 5 {
        case.zones.clear();
        case.resolution.dx = finest;
    }
    let isph::config::Body::Circle { centre, diameter } = case.bodies[0];
    let mut sim = Simulation::new(case);
    let n0 = sim.particles.len();
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&a[3]).expect("STEPS_CSV"));
    writeln!(
        csv,
        "step,t,dt,particles,splits,merges,volume_before,volume_after_merge,cd,cl,pressure_iters,seconds"
    )
    .unwrap();
    let (start, cpu0) = (Instant::now(), cpu_seconds());
    // A run may stop at a wall-clock limit (ZONES_WINDOW_WALL_LIMIT seconds) before
    // t_end: the window is then the last WINDOW of the time reached, so the histories
    // are kept and the means taken at the end.
    let limit: f64 = std::env::var("ZONES_WINDOW_WALL_LIMIT")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::INFINITY);
    // (t before, t after, cd, cd_p, cd_v, cl) per step; (t, L/D, separation) per time unit.
    let mut hist: Vec<[f64; 6]> = Vec::new();
    let mut samples: Vec<(f64, Option<f64>, Option<f64>)> = Vec::new();
    let (mut splits, mut merges, mut n_max, mut n_min) = (0, 0, n0, n0);
    let (mut vol0, mut vol_last, mut pass_change, mut pass_max) = (None, 0.0, 0.0, 0.0f64);
    let mut next_sample = 1.0;
    while sim.t < t_end && start.elapsed().as_secs_f64() < limit {
        let t_before = sim.t;
        let st = sim
            .advance()
            .unwrap_or_else(|e| panic!("step {} t {}: {e}", sim.step, sim.t));
        let (f, surface) = sim.body_forces()[0].clone();
        let r = st.refine;
        splits += r.splits;
        merges += r.merges;
        n_max = n_max.max(sim.particles.len());
        n_min = n_min.min(sim.particles.len());
        vol0.get_or_insert(r.before.volume);
        vol_last = r.after_merge.volume;
        // What the passes alone did to the volume (the inlet and outlet change it too).
        let d = (r.after_merge.volume - r.before.volume) / r.before.volume;
        pass_change += d;
        pass_max = pass_max.max(d.abs());
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            sim.step,
            sim.t,
            st.dt,
            sim.particles.len(),
            r.splits,
            r.merges,
            r.before.volume,
            r.after_merge.volume,
            f.cd,
            f.cl,
            st.pressure.iterations,
            st.seconds.total
        )
        .unwrap();
        csv.flush().unwrap();
        hist.push([t_before, sim.t, f.cd, f.cd_p, f.cd_v, f.cl]);
        if sim.t >= next_sample {
            next_sample += 1.0;
            let p = &sim.particles;
            let grid = CellGrid::build(&p.x, &p.y, neighbours::max_support(&p.h), &sim.period);
            let probe = 0.25 * finest;
            let l = wake::wake_length(p, &grid, &sim.period, centre, diameter, probe);
            samples.push((sim.t, l, wake::separation_angle(&surface)));
        }
    }
    // Time means by the rectangle rule on each step's own dt, over the last window.
    let t0 = sim.t - window;
    let (mut m, mut span) = ([0.0; 4], 0.0);
    for h in &hist {
        if h[1] > t0 {
            let w = h[1] - h[0].max(t0);
            for k in 0..4 {
                m[k] += w * h[2 + k];
            }
            span += w;
        }
    }
    let [cd, cdp, cdv, cl] = m.map(|v| v / span);
    let in_window = |s: &&(f64, Option<f64>, Option<f64>)| s.0 >= t0;
    let ld: Vec<f64> = samples
        .iter()
        .filter(in_window)
        .filter_map(|s| s.1)
        .collect();
    let sep: Vec<f64> = samples
        .iter()
        .filter(in_window)
        .filter_map(|s| s.2)
        .collect();
    csv.flush().unwrap();
    let wall = start.elapsed().as_secs_f64();
    let cpu = cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let sd = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len().max(2) - 1) as f64).sqrt()
    };
    let vol0 = vol0.unwrap_or(0.0);
    let opt = |v: Option<f64>| v.map_or("null".to_string(), |x| format!("{x:.1}"));
    println!(
        "{{\"case\": \"{}\", \"uniform\": {}, \"finest_dx\": {finest}, \"t_end\": {}, \"window\": [{t0}, {}], \"particles_start\": {n0}, \"particles_end\": {}, \"particles_min\": {n_min}, \"particles_max\": {n_max}, \"steps\": {}, \"splits\": {splits}, \"merges\": {merges}, \"volume_drift\": {:e}, \"pass_volume_change\": {pass_change:e}, \"pass_volume_change_max\": {pass_max:e}, \"cd\": {}, \"cd_p\": {}, \"cd_v\": {}, \"cl\": {}, \"wake_length\": {}, \"wake_length_sd\": {}, \"separation_deg\": {}, \"separation_sd\": {}, \"samples\": {}, \"wall_s\": {wall:.1}, \"cpu_s\": {}, \"wall_s_per_unit_time\": {:.1}}}",
        a[0],
        a.len() == 5,
        sim.t,
        sim.t,
        sim.particles.len(),
        sim.step,
        (vol_last - vol0) / vol0,
        cd,
        cdp,
        cdv,
        cl,
        mean(&ld),
        sd(&ld),
        mean(&sep),
        sd(&sep),
        ld.len(),
        opt(cpu),
        wall / sim.t
    );
}
