//! `isph bench`: the cost of one time step on the free-surface benchmark tank
//! ([`crate::testing::benchmark_tank`]) at chosen sizes, per backend.
//!
//! For each size: microseconds per particle per step (wall clock, and the CPU time of all
//! threads, which a shared machine disturbs less), each stage's share of the step (the
//! solver's own stage clocks, `StepStats::seconds`), pressure iterations per step, and
//! the peak memory of the host (VmHWM) and of the device. `isph bench` runs each size in a
//! child process of its own (`--child`), so that each peak is that size's alone. With
//! two backends it prints the speed-up of the second over the first.
//!
//! Benchmarks are not tests: the numbers depend on the machine and its load; compare
//! them as ratios taken one after the other.

use crate::config::{parse_case, BackendChoice, Case};
use crate::scheme::select::{select, BackendInfo};
use crate::scheme::{Simulation, StageSeconds};
use crate::testing::benchmark_tank;
use serde::{Deserialize, Serialize};

/// Steps run before the clock starts: the first steps build the preconditioners and
/// grow every buffer to its steady size.
pub const WARM_UP_STEPS: usize = 3;

/// A benchmark size: a label such as `10k` (about that many fluid particles) and the
/// tank's particles per unit length (the fluid is 2 x 1, so 2 per_unit^2 particles).
#[derive(Debug, Clone, PartialEq)]
pub struct Size {
    pub label: String,
    pub per_unit: usize,
}

impl std::str::FromStr for Size {
    type Err = String;
    /// `2.5k`, `10k`, `640k`, `1.2M` or a plain count: the nearest tank with about that
    /// many fluid particles. The sizes of `examples/timing.rs` (2.5k to 160k) and 640k
    /// keep its tanks, which double per_unit from 35, so that timings stay comparable.
    fn from_str(s: &str) -> Result<Size, String> {
        let t = s.trim();
        let standard = [
            ("2.5k", 35),
            ("10k", 70),
            ("40k", 140),
            ("160k", 280),
            ("640k", 560),
        ];
        if let Some((_, per_unit)) = standard.iter().find(|(l, _)| *l == t) {
            return Ok(Size {
                label: t.to_string(),
                per_unit: *per_unit,
            });
        }
        let (num, mult) = match t.chars().last() {
            Some('k' | 'K') => (&t[..t.len() - 1], 1e3),
            Some('m' | 'M') => (&t[..t.len() - 1], 1e6),
            _ => (t, 1.0),
        };
        let count = num
            .parse::<f64>()
            .ok()
            .map(|v| v * mult)
            .filter(|c| c.is_finite() && *c >= 100.0 && *c <= 1e8)
            .ok_or_else(|| {
                format!("size `{s}`: give a particle count such as 2.5k, 10k, 640k or 1.2M (100 to 1e8)")
            })?;
        Ok(Size {
            label: t.to_string(),
            per_unit: ((count / 2.0).sqrt().round() as usize).max(7),
        })
    }
}

/// The benchmark tank of `size`.
pub fn tank_case(size: &Size) -> Case {
    let text = benchmark_tank("bench-tank", size.per_unit).toml();
    parse_case(&text, "bench-tank.toml").expect("the benchmark tank is a valid case")
}

/// One size on one backend.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Measurement {
    pub size: String,
    pub backend: String,
    /// All particles (fluid, walls, dummies).
    pub particles: usize,
    pub steps: usize,
    /// Wall-clock microseconds per particle per step.
    pub us_per_particle_step: f64,
    /// CPU microseconds (all threads) per particle per step, where /proc tells it.
    pub cpu_us_per_particle_step: Option<f64>,
    pub ms_per_step: f64,
    pub pressure_iterations_per_step: f64,
    /// Share of the step's wall time: neighbours, free surface, predictor, pressure,
    /// correction, shifting (the rest is bookkeeping between stages).
    pub shares: [f64; 6],
    /// Peak resident memory of the process (VmHWM), bytes.
    pub host_peak_bytes: Option<u64>,
    /// Peak device memory, bytes (GPU backend only).
    pub device_peak_bytes: Option<u64>,
}

/// Stage names in the order of [`Measurement::shares`].
pub const STAGES: [&str; 6] = ["neigh", "fs", "visc", "ppe", "corr", "shift"];

fn add(a: &mut StageSeconds, b: &StageSeconds) {
    a.neighbours += b.neighbours;
    a.free_surface += b.free_surface;
    a.predictor += b.predictor;
    a.pressure += b.pressure;
    a.correction += b.correction;
    a.shifting += b.shifting;
    a.total += b.total;
}

/// Peak resident memory of this process (VmHWM), bytes.
pub fn host_peak_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// CPU seconds (user + system, all threads) of this process so far, from
/// /proc/self/stat (clock ticks of 1/100 s).
pub fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are 14 and 15.
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Time `steps` steps of the tank of `size` on `backend`, after [`WARM_UP_STEPS`].
pub fn measure(size: &Size, backend: BackendChoice, steps: usize) -> Result<Measurement, String> {
    let sel = select(backend).map_err(|e| e.to_string())?;
    let case = tank_case(size);
    let stepper = sel.backend(&case).map_err(|e| e.to_string())?;
    let mut sim = Simulation::new(case);
    sim.set_backend(stepper);
    let info: BackendInfo = sim.backend_info();
    let n = sim.particles.len();
    for _ in 0..WARM_UP_STEPS {
        sim.advance().map_err(|e| format!("warm-up step: {e}"))?;
    }
    let cpu0 = cpu_seconds();
    let mut sum = StageSeconds::default();
    let mut iterations = 0;
    for _ in 0..steps {
        let st = sim.advance().map_err(|e| format!("timed step: {e}"))?;
        add(&mut sum, &st.seconds);
        iterations += st.pressure.iterations;
    }
    let per = |seconds: f64| 1e6 * seconds / steps as f64 / n as f64;
    let share = |v: f64| v / sum.total;
    Ok(Measurement {
        size: size.label.clone(),
        backend: info.name.to_string(),
        particles: n,
        steps,
        us_per_particle_step: per(sum.total),
        cpu_us_per_particle_step: cpu0.zip(cpu_seconds()).map(|(a, b)| per(b - a)),
        ms_per_step: 1e3 * sum.total / steps as f64,
        pressure_iterations_per_step: iterations as f64 / steps as f64,
        shares: [
            share(sum.neighbours),
            share(sum.free_surface),
            share(sum.predictor),
            share(sum.pressure),
            share(sum.correction),
            share(sum.shifting),
        ],
        host_peak_bytes: host_peak_bytes(),
        device_peak_bytes: None,
    })
}

fn mib(b: Option<u64>) -> String {
    b.map(|b| format!("{:.1}", b as f64 / (1024.0 * 1024.0)))
        .unwrap_or_else(|| "-".into())
}

/// The table `isph bench` prints: one row per measurement, and with a second backend a
/// speed-up column (the first backend's wall time per particle-step over this one's, at
/// the same size).
pub fn table(rows: &[Measurement]) -> String {
    let mut out = format!(
        "{:>6} {:>7} {:>9} {:>9} {:>9} {:>8} {:>7} |{}| {:>9} {:>9} {:>8}\n",
        "size",
        "backend",
        "particles",
        "us/p/step",
        "cpu us/p",
        "ms/step",
        "p iters",
        STAGES.map(|s| format!("{s:>6}")).join(" "),
        "host MiB",
        "dev MiB",
        "speed-up"
    );
    let first = rows.first().map(|r| r.backend.clone());
    for r in rows {
        let base = rows
            .iter()
            .find(|b| Some(&b.backend) == first.as_ref() && b.size == r.size);
        let speed_up = match base {
            Some(b) if Some(&r.backend) != first.as_ref() => {
                format!("{:.1}x", b.us_per_particle_step / r.us_per_particle_step)
            }
            _ => "-".into(),
        };
        out += &format!(
            "{:>6} {:>7} {:>9} {:>9.2} {:>9} {:>8.1} {:>7.1} |{}| {:>9} {:>9} {:>8}\n",
            r.size,
            r.backend,
            r.particles,
            r.us_per_particle_step,
            r.cpu_us_per_particle_step
                .map(|c| format!("{c:.2}"))
                .unwrap_or_else(|| "-".into()),
            r.ms_per_step,
            r.pressure_iterations_per_step,
            r.shares.map(|s| format!("{:>5.1}%", 100.0 * s)).join(" "),
            mib(r.host_peak_bytes),
            mib(r.device_peak_bytes),
            speed_up
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Checks: labels parse to the tank with about that many fluid particles
    /// (2 per_unit^2), the sizes of `examples/timing.rs` keep their tanks, and nonsense
    /// is a clear error.
    #[test]
    fn sizes_parse_to_their_tanks() {
        for (s, per_unit) in [("2.5k", 35), ("10k", 70), ("40k", 140), ("640k", 560)] {
            assert_eq!(s.parse::<Size>().unwrap().per_unit, per_unit, "{s}");
        }
        assert_eq!("20k".parse::<Size>().unwrap().per_unit, 100);
        assert_eq!("1.2M".parse::<Size>().unwrap().per_unit, 775);
        for bad in ["", "ten", "-5k", "10", "1e9"] {
            let e = bad.parse::<Size>().unwrap_err();
            assert!(e.contains("particle count"), "{bad}: {e}");
        }
    }

    /// Checks: a measurement of a small tank counts its particles and steps, its shares
    /// are fractions that sum to at most 1, and the table prints one row per
    /// measurement with the speed-up of a second backend (2x here, by construction).
    #[test]
    fn a_small_tank_is_measured_and_tabled() {
        let size = Size {
            label: "tiny".into(),
            per_unit: 10,
        };
        let m = measure(&size, BackendChoice::Cpu, 2).unwrap();
        assert_eq!(
            m.particles,
            Simulation::new(tank_case(&size)).particles.len()
        );
        assert_eq!(m.steps, 2);
        assert!(m.us_per_particle_step > 0.0);
        let total: f64 = m.shares.iter().sum();
        assert!(m.shares.iter().all(|s| *s >= 0.0) && total <= 1.0 + 1e-12);
        let mut other = m.clone();
        other.backend = "gpu".into();
        other.us_per_particle_step = m.us_per_particle_step / 2.0;
        let t = table(&[m, other]);
        assert_eq!(t.lines().count(), 3, "{t}");
        assert!(
            t.lines().nth(2).unwrap().trim_end().ends_with("2.0x"),
            "{t}"
        );
    }
}
