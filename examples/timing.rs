//! Whole-step timing per stage, from the solver's own stage clocks (`StepStats::seconds`).
//!
//!     cargo run --release --example timing -- 10k      (also 2.5k, 40k, 160k, 640k; one per
//!                                                       process so the peak memory is clean)
//!
//! `STEPS=N` times N steps instead of 10 (for a profiler). The measurement is
//! `isph::bench::measure`, as in `isph bench`; this prints it in the columns of the
//! before/after tables of the issues.
//!
//! Prints microseconds per particle per step (wall clock, and the CPU time of all
//! threads, which a shared machine disturbs less), the share of each stage, pressure
//! iterations per step, and peak resident memory (VmHWM) per particle.

use isph::bench::{measure, Size};
use isph::config::BackendChoice;

fn main() {
    let sizes: Vec<String> = std::env::args().skip(1).collect();
    let sizes = if sizes.is_empty() {
        vec!["10k".to_string()]
    } else {
        sizes
    };
    let steps = std::env::var("STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    println!("rayon threads: {}", rayon::current_num_threads());
    println!(
        "{:>9} {:>10} {:>10} {:>8} {:>7} | {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} | {:>9}",
        "particles",
        "us/part/st",
        "cpu us/p/s",
        "ms/step",
        "p iters",
        "neigh",
        "fs",
        "visc",
        "ppe",
        "corr",
        "shift",
        "B/part"
    );
    for s in sizes {
        let size: Size = s.parse().unwrap_or_else(|e| panic!("{e}"));
        let m = measure(&size, BackendChoice::Cpu, steps).unwrap_or_else(|e| panic!("{e}"));
        let [neigh, fs, visc, ppe, corr, shift] = m.shares.map(|v| 100.0 * v);
        println!(
            "{:>9} {:>10.2} {:>10} {:>8.1} {:>7.1} | {:>5.1}% {:>5.1}% {:>5.1}% {:>5.1}% {:>5.1}% {:>5.1}% | {:>9}",
            m.particles,
            m.us_per_particle_step,
            m.cpu_us_per_particle_step
                .map(|c| format!("{c:.2}"))
                .unwrap_or_else(|| "?".into()),
            m.ms_per_step,
            m.pressure_iterations_per_step,
            neigh,
            fs,
            visc,
            ppe,
            corr,
            shift,
            m.host_peak_bytes
                .map(|b| (b / m.particles as u64).to_string())
                .unwrap_or_else(|| "?".into())
        );
    }
}
