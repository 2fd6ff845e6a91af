//! Time-series statistics of force coefficients (mean, lift amplitude, lift frequency).

use serde::Serialize;
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct ForceStats {
    pub mean_cd: f64,
    pub mean_cl: f64,
    /// Half the peak-to-peak range of Cl over the window.
    pub cl_amplitude: f64,
    /// Frequency of the largest spectral peak of Cl (excluding the mean), or None when the
    /// signal has no oscillation (amplitude below `STEADY`) or too few cycles.
    pub lift_frequency: Option<f64>,
    /// Start and end of the averaging window.
    pub window: (f64, f64),
}

/// Lift amplitude below which the lift is taken as steady (no shedding).
pub const STEADY: f64 = 1e-3;

/// Statistics over the last `fraction` of the record (by time).
pub fn force_stats(t: &[f64], cd: &[f64], cl: &[f64], fraction: f64) -> ForceStats {
    let n = t.len();
    if n == 0 {
        return ForceStats::default();
    }
    let t0 = t[n - 1] - fraction * (t[n - 1] - t[0]);
    let k0 = t.iter().position(|&x| x >= t0).unwrap_or(0);
    let (ts, cds, cls) = (&t[k0..], &cd[k0..], &cl[k0..]);
    let mean = |v: &[f64]| time_mean(ts, v);
    let (lo, hi) = cls
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let amp = 0.5 * (hi - lo);
    let freq = if amp > STEADY {
        peak_frequency(ts, cls)
    } else {
        None
    };
    ForceStats {
        mean_cd: mean(cds),
        mean_cl: mean(cls),
        cl_amplitude: amp,
        lift_frequency: freq,
        window: (ts[0], ts[ts.len() - 1]),
    }
}

/// Trapezoidal time average (steps may differ in length).
pub fn time_mean(t: &[f64], v: &[f64]) -> f64 {
    if t.len() < 2 {
        return v.first().copied().unwrap_or(0.0);
    }
    let mut s = 0.0;
    for k in 1..t.len() {
        s += 0.5 * (v[k] + v[k - 1]) * (t[k] - t[k - 1]);
    }
    s / (t[t.len() - 1] - t[0])
}

/// Dominant frequency of a signal sampled at uneven times: resampled to a uniform grid,
/// mean removed, Hann window, direct DFT (the records are a few thousand samples, so
/// O(N^2) is cheap and needs no FFT dependency), peak refined by parabolic interpolation
/// of the log magnitude. None with fewer than two cycles in the record.
pub fn peak_frequency(t: &[f64], v: &[f64]) -> Option<f64> {
    let n = 2048.min(4 * t.len()).max(16);
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let span = t1 - t0;
    if span <= 0.0 {
        return None;
    }
    let dt = span / (n - 1) as f64;
    let mut k = 0;
    let mut y: Vec<f64> = (0..n)
        .map(|i| {
            let ti = t0 + i as f64 * dt;
            while k + 1 < t.len() - 1 && t[k + 1] < ti {
                k += 1;
            }
            let (a, b) = (t[k], t[(k + 1).min(t.len() - 1)]);
            let s = if b > a {
                ((ti - a) / (b - a)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            v[k] + s * (v[(k + 1).min(t.len() - 1)] - v[k])
        })
        .collect();
    let m = y.iter().sum::<f64>() / n as f64;
    for (i, yi) in y.iter_mut().enumerate() {
        let w = 0.5 - 0.5 * (2.0 * PI * i as f64 / (n - 1) as f64).cos();
        *yi = (*yi - m) * w;
    }
    let mag: Vec<f64> = (0..n / 2)
        .map(|f| {
            let (mut re, mut im) = (0.0, 0.0);
            for (i, yi) in y.iter().enumerate() {
                let a = 2.0 * PI * (f * i) as f64 / n as f64;
                re += yi * a.cos();
                im -= yi * a.sin();
            }
            (re * re + im * im).sqrt()
        })
        .collect();
    // Skip the lowest bins (mean leakage through the window) and ask for two cycles: bin
    // k is k cycles over the record, so a peak that is not above bin 1 (the largest bin
    // from 2 on, leaning on a larger bin 1) is a record of fewer than two cycles. Without
    // this the parabola through bins 1-3 of such a record has no maximum between them
    // and its vertex may lie anywhere, below zero too (the Table 1 report printed a
    // surface frequency of -3.5 for a record of one time unit).
    let kmax = (2..mag.len()).max_by(|&a, &b| mag[a].total_cmp(&mag[b]))?;
    let df = 1.0 / (n as f64 * dt);
    if mag[kmax] <= mag[kmax - 1] {
        return None;
    }
    // kmax is now a strict local maximum (mag[kmax + 1] <= mag[kmax] by the search), so
    // the parabola's vertex lies within half a bin of it.
    let shift = if kmax + 1 < mag.len() {
        let (a, b, c) = (
            mag[kmax - 1].max(1e-300).ln(),
            mag[kmax].max(1e-300).ln(),
            mag[kmax + 1].max(1e-300).ln(),
        );
        let d = a - 2.0 * b + c;
        if d != 0.0 {
            0.5 * (a - c) / d
        } else {
            0.0
        }
    } else {
        0.0
    };
    Some((kmax as f64 + shift) * df)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sine of frequency 0.2 on uneven steps: the peak is found within 0.5% (Hann
    /// window + parabolic interpolation on ~20 cycles), amplitude and mean exact to the
    /// sampling (1%).
    #[test]
    fn lift_frequency_and_amplitude_of_a_sine() {
        let mut t = vec![0.0];
        while *t.last().unwrap() < 100.0 {
            let k = t.len() as f64;
            t.push(t.last().unwrap() + 0.05 + 0.02 * (k * 0.7).sin().abs());
        }
        let cl: Vec<f64> = t
            .iter()
            .map(|&x| 0.3 * (2.0 * PI * 0.2 * x).sin() - 0.1)
            .collect();
        let cd: Vec<f64> = t.iter().map(|_| 1.5).collect();
        let s = force_stats(&t, &cd, &cl, 1.0);
        assert!((s.lift_frequency.unwrap() - 0.2).abs() < 0.001, "{s:?}");
        assert!(
            (s.cl_amplitude - 0.3).abs() < 0.003 && (s.mean_cl + 0.1).abs() < 0.003,
            "{s:?}"
        );
        assert!((s.mean_cd - 1.5).abs() < 1e-12);
    }

    /// A record of 1.2 cycles of a sine has no frequency (its largest bin from 2 on leans
    /// on a larger bin 1; before, the parabolic refinement then returned frequencies far
    /// off, negative among them); 1.7 cycles give none or one within half a bin; 2.5
    /// cycles give theirs within a tenth of a bin. And no record, whatever its shape,
    /// gives a frequency below 1.5 cycles over its span, so none is negative.
    #[test]
    fn records_of_fewer_than_two_cycles_have_no_frequency() {
        let t: Vec<f64> = (0..400).map(|k| k as f64 * 0.0025).collect();
        let sine = |cycles: f64, phase: f64| -> Vec<f64> {
            t.iter()
                .map(|&x| (2.0 * PI * cycles * x + phase).sin())
                .collect()
        };
        for phase in [0.0, 0.7, 1.9, 3.0] {
            assert_eq!(peak_frequency(&t, &sine(1.2, phase)), None, "{phase}");
            // 1.7 cycles put the largest bin at 2: a frequency, but near the truth.
            if let Some(f) = peak_frequency(&t, &sine(1.7, phase)) {
                assert!((f - 1.7).abs() < 0.5, "{f} at phase {phase}");
            }
            let f = peak_frequency(&t, &sine(2.5, phase)).unwrap();
            assert!((f - 2.5).abs() < 0.1, "{f} at phase {phase}");
        }
        // A ramp with a wiggle, a spike, noise-like sums: never below 1.5 cycles.
        let span = t[t.len() - 1];
        let shapes: Vec<Vec<f64>> = vec![
            t.iter().map(|&x| x + 0.01 * (37.0 * x).sin()).collect(),
            t.iter().map(|&x| if x > 0.6 { 1.0 } else { 0.0 }).collect(),
            t.iter()
                .map(|&x| (13.0 * x).sin() + (71.0 * x * x).cos() + 0.3 * (5.0 * x).cos())
                .collect(),
        ];
        for v in shapes {
            if let Some(f) = peak_frequency(&t, &v) {
                assert!(f * span >= 1.5, "{f}: {} cycles", f * span);
            }
        }
    }

    /// A steady signal has no lift frequency.
    #[test]
    fn steady_lift_has_no_frequency() {
        let t: Vec<f64> = (0..500).map(|k| k as f64 * 0.1).collect();
        let c = vec![0.01; 500];
        assert_eq!(force_stats(&t, &c, &c, 0.5).lift_frequency, None);
    }
}
