//! A wave made inside an open channel and the outlet's absorption layer (issue 11, Done
//! when: reflected amplitude below 10% of incident; the numbers are in the doc of
//! `isph::scheme::absorption`).
//!
//!     cargo run --release --example wave_absorption -- DX L IN OUT A SIGMA XC T_END [EVERY]
//!
//! `isph::testing::wave_channel` L long at spacing DX to T_END with absorption layers IN
//! long after the inlet and OUT long before the outlet (0: none), and the right-going
//! long-wave pulse of `isph::testing::long_wave_pulse` (amplitude A, half-width SIGMA,
//! centre XC). Prints t and the surface elevation at the probes PROBES=x,x,... (default
//! 7, spaced L/8) every EVERY (default 0.25). OUTLET=', weight = "as-printed", velocity
//! = false' sets more keys of the outlet layer (here: the paper's as printed). The
//! reflection at a probe is the largest difference from the same run with L large
//! enough that the pulse does not reach the outlet layer by T_END.

use isph::testing::{wave_channel, wave_channel_series};

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().unwrap())
        .collect();
    let (dx, l, lin, lout) = (a[0], a[1], a[2], a[3]);
    let (amp, sigma, xc, t_end) = (a[4], a[5], a[6], a[7]);
    let every = a.get(8).copied().unwrap_or(0.25);
    let keys = std::env::var("OUTLET").unwrap_or_default();
    let case = wave_channel(l, dx, [lin, lout], &keys, t_end);
    let probes: Vec<f64> = match std::env::var("PROBES") {
        Ok(v) => v.split(',').map(|s| s.parse().unwrap()).collect(),
        Err(_) => (1..8).map(|k| k as f64 * l / 8.0).collect(),
    };
    println!("# t, then the elevation at x = {probes:?}");
    for (k, e) in wave_channel_series(case, [amp, sigma, xc], &probes, every)
        .iter()
        .enumerate()
    {
        let s: Vec<String> = e.iter().map(|v| format!("{v:+.5}")).collect();
        println!("{:.3} {}", k as f64 * every, s.join(" "));
    }
}
