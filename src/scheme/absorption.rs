//! Wave absorption layers (paper section 2.7, eqs. 27-29), after Mayer et al. (1998).
//!
//! After the inlet the fluid velocity is relaxed toward the inlet profile at the same
//! elevation (eq. 27); before the outlet the elevation of the free-surface particles is
//! relaxed toward the still-water level of the outlet (eq. 29), which keeps the outlet
//! level constant (section 3.1). Both are applied once per step to the state at its end,
//! phi <- phi (1 - gamma) + gamma phi_target, with the weight of eq. (28)
//!
//!   gamma = 1 - (exp(x_r^mu) - 1) / (exp(1) - 1),  mu = 3.5.
//!
//! The paper prints x_r = (x - x_start) / (x_start - x_end), which is <= 0 across the
//! layer whichever end is its start, so that x_r^3.5 is not real: the sign is a misprint.
//! Two readings put the target on the boundary line (gamma = 1 there, 0 at the inner
//! end; the other assignment of the ends would impose the target where the layer meets
//! the flow and not at the boundary, the opposite of absorbing):
//!
//! - **as printed** (`AbsorptionWeight::AsPrinted`): eq. (28)'s gamma is the target's
//!   weight and x_r = |x - x_b| / L counts from the boundary line x_b. gamma stays near 1
//!   over most of the layer (0.946 at its middle) and falls steeply at the inner end
//!   (d gamma / d x_r = -mu e / (e - 1) = -5.5 there): the layer starts abruptly.
//! - **ref. [40]'s** (`AbsorptionWeight::Fuhrman`, the default): Fuhrman, Madsen &
//!   Bingham (2006), the paper's source of eq. (28), and Jacobsen, Fuhrman & Fredsoe
//!   (2012, waves2Foam) use the function as the weight of the *computed* value with
//!   x_r = 0 at the inner end, so the target's weight is
//!   gamma = (exp(x_r^mu) - 1) / (exp(1) - 1), x_r = 1 - |x - x_b| / L: it rises from 0
//!   with zero slope where the layer meets the flow (0.054 at the middle) and steeply
//!   only near the boundary.
//!
//! Measured (`examples/wave_absorption.rs`; a long-wave pulse, amplitude 0.05 of the
//! depth 1, Gaussian half-width 1.5, moving right in a channel 16 long at dx = 0.1 into
//! an outlet layer 6 long; the reflection is the largest difference of the elevation at
//! x = 8 from that of the same pulse in a channel 40 long, whose outlet it does not reach
//! in the time, over the incident crest there; the difference between channels 40 and
//! 39 long, the noise floor, is 0.4%): as printed, elevation only (the paper's outlet
//! layer) 68%; as printed with the velocity relaxed too 40%; ref. [40]'s, elevation
//! only 37%; **ref. [40]'s with the velocity relaxed too 3.4%** (the default; a layer 3
//! long gives 9%). An abrupt start reflects, and so does holding the elevation while the
//! water under it keeps its speed: a level held fixed is an open end, which sends the
//! wave back inverted. Mayer et al. (1998, the paper's ref. [39]) relax every field;
//! `Absorption::velocity` adds the velocity to the outlet layer, toward the inlet's
//! profile at the same elevation. Like Mayer et al. and the paper, the relaxation is per
//! step, so its strength per unit time depends on dt.

use crate::config::AbsorptionWeight;
use crate::particles::{Kind, Particles};

/// The relaxation weight gamma of eq. (28) at x_r in [0, 1] (1 at 0, 0 at 1, falling
/// monotonically; 0 outside [0, 1]: outside the layer).
pub fn weight(xr: f64, mu: f64) -> f64 {
    if !(0.0..=1.0).contains(&xr) {
        return 0.0;
    }
    1.0 - (xr.powf(mu).exp() - 1.0) / (std::f64::consts::E - 1.0)
}

/// One layer: from the boundary line `line` over `length` in the direction `inward`
/// (+1 after the inlet, -1 before the outlet), with the exponent mu of eq. (28) and its
/// reading `shape`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layer {
    pub line: f64,
    pub length: f64,
    pub inward: f64,
    pub exponent: f64,
    pub shape: AbsorptionWeight,
}

impl Layer {
    /// The target's weight gamma at x: 1 on the boundary line, 0 at the inner end and
    /// outside the layer (and everywhere for a layer of length 0).
    pub fn gamma(&self, x: f64) -> f64 {
        if self.length <= 0.0 {
            return 0.0;
        }
        let s = (x - self.line) * self.inward / self.length;
        match self.shape {
            AbsorptionWeight::AsPrinted => weight(s, self.exponent),
            AbsorptionWeight::Fuhrman if (0.0..=1.0).contains(&s) => {
                1.0 - weight(1.0 - s, self.exponent)
            }
            AbsorptionWeight::Fuhrman => 0.0,
        }
    }
}

/// Eq. (27) over the fluid particles in `layer`: u <- u (1 - gamma) + gamma u_inlet(y),
/// v <- v (1 - gamma) (the inlet velocity is horizontal).
pub fn relax_velocity(p: &mut Particles, layer: &Layer, u_inlet: impl Fn(f64) -> f64) {
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid {
            continue;
        }
        let g = layer.gamma(p.x[i]);
        if g > 0.0 {
            p.u[i] = p.u[i] * (1.0 - g) + g * u_inlet(p.y[i]);
            p.v[i] *= 1.0 - g;
        }
    }
}

/// Eq. (29) over the free-surface fluid particles in `layer`: the elevation
/// zeta = y <- y (1 - gamma) + gamma `level`.
pub fn relax_elevation(p: &mut Particles, layer: &Layer, level: f64) {
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid || !p.is_free_surface(i) {
            continue;
        }
        let g = layer.gamma(p.x[i]);
        if g > 0.0 {
            p.y[i] = p.y[i] * (1.0 - g) + g * level;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// gamma = 1 on the boundary line and 0 at the inner end (exactly: exp(0) - 1 = 0 and
    /// (e - 1)/(e - 1) = 1), falls strictly between, and is 0 outside the layer; the
    /// paper's mu = 3.5 gives gamma(1/2) = 1 - (exp(2^-3.5) - 1)/(e - 1) = 0.946218...
    #[test]
    fn weight_is_one_at_the_boundary_zero_at_the_inner_end_and_monotone() {
        let mu = 3.5;
        assert_eq!(weight(0.0, mu), 1.0);
        assert_eq!(weight(1.0, mu), 0.0);
        let mid = 1.0 - (0.5f64.powf(3.5).exp() - 1.0) / (std::f64::consts::E - 1.0);
        assert_eq!(weight(0.5, mu), mid);
        assert!((mid - 0.946218).abs() < 1e-6, "{mid}");
        let mut last = 1.0;
        for k in 1..=1000 {
            let g = weight(k as f64 / 1000.0, mu);
            assert!(g < last && g >= 0.0, "gamma({}) = {g}", k as f64 / 1000.0);
            last = g;
        }
        assert_eq!(weight(-0.01, mu), 0.0);
        assert_eq!(weight(1.01, mu), 0.0);
        // The layers' orientation: after an inlet at x = 0 and before an outlet at x = 10.
        let inlet = Layer {
            line: 0.0,
            length: 2.0,
            inward: 1.0,
            exponent: mu,
            shape: AbsorptionWeight::AsPrinted,
        };
        let outlet = Layer {
            line: 10.0,
            inward: -1.0,
            ..inlet
        };
        assert_eq!(inlet.gamma(0.0), 1.0);
        assert_eq!(inlet.gamma(1.0), mid);
        assert_eq!(inlet.gamma(2.0), 0.0);
        assert_eq!(outlet.gamma(10.0), 1.0);
        assert_eq!(outlet.gamma(9.0), mid);
        assert_eq!(outlet.gamma(8.0), 0.0);
        assert_eq!(outlet.gamma(5.0), 0.0);
    }

    /// Ref. [40]'s reading: gamma = 1 on the boundary line and 0 at the inner end (exactly),
    /// strictly falling between, 0 outside; at the middle (exp(2^-3.5) - 1)/(e - 1) =
    /// 0.053782..., the mirror of the printed reading's 1 - 0.053782; and it leaves the
    /// inner end with zero slope: gamma(x_r) <= x_r^3.5 / (e - 1) e^{x_r^3.5} there, so
    /// at a hundredth of the layer from the inner end it is below 1e-7 (the printed
    /// reading's is 0.054 there, its steep start).
    #[test]
    fn ref_40s_weight_starts_from_zero_with_zero_slope_at_the_inner_end() {
        let layer = Layer {
            line: 10.0,
            length: 2.0,
            inward: -1.0,
            exponent: 3.5,
            shape: AbsorptionWeight::Fuhrman,
        };
        let printed = Layer {
            shape: AbsorptionWeight::AsPrinted,
            ..layer
        };
        assert_eq!(layer.gamma(10.0), 1.0);
        assert_eq!(layer.gamma(8.0), 0.0);
        assert_eq!(layer.gamma(7.9), 0.0);
        assert_eq!(layer.gamma(10.1), 0.0);
        let mid = (0.5f64.powf(3.5).exp() - 1.0) / (std::f64::consts::E - 1.0);
        assert!((layer.gamma(9.0) - mid).abs() < 1e-15);
        assert!((layer.gamma(9.0) + printed.gamma(9.0) - 1.0).abs() < 1e-15);
        assert!((mid - 0.053782).abs() < 1e-6, "{mid}");
        assert!(layer.gamma(8.02) < 1e-7, "{}", layer.gamma(8.02));
        assert!(printed.gamma(8.02) > 0.05, "{}", printed.gamma(8.02));
        let mut last = 0.0;
        for k in 1..=1000 {
            let g = layer.gamma(8.0 + 2.0 * k as f64 / 1000.0);
            assert!(g > last && g <= 1.0, "gamma at k = {k}: {g}");
            last = g;
        }
    }

    /// Fluid particles along x in [0, 3] at y = 0.5, each perturbed off the target (u_in =
    /// 2 y, v = 0) by (du, dv) = (0.3, -0.2). After n relaxations the deviation is exactly
    /// (1 - gamma(x))^n times the first one (to 1e-15: n multiplications), so the rate is
    /// the equations' own; beyond the layer (x > 2) and for other kinds nothing changes.
    #[test]
    fn velocity_layer_drives_a_perturbation_to_the_target_at_the_equations_rate() {
        let layer = Layer {
            line: 0.0,
            length: 2.0,
            inward: 1.0,
            exponent: 3.5,
            shape: AbsorptionWeight::Fuhrman,
        };
        let target = |y: f64| 2.0 * y;
        let mut p = Particles::default();
        for k in 0..31 {
            let i = p.push(Kind::Fluid, 0.1 * k as f64, 0.5, 0.01, 0.13);
            p.u[i] = target(0.5) + 0.3;
            p.v[i] = -0.2;
        }
        let w = p.push(Kind::Wall, 0.5, 0.5, 0.01, 0.13);
        let n = 5;
        for _ in 0..n {
            relax_velocity(&mut p, &layer, target);
        }
        for i in 0..31 {
            let decay = (1.0 - layer.gamma(p.x[i])).powi(n);
            assert!(
                (p.u[i] - target(0.5) - 0.3 * decay).abs() < 1e-15,
                "x = {}",
                p.x[i]
            );
            assert!((p.v[i] + 0.2 * decay).abs() < 1e-15, "x = {}", p.x[i]);
            if p.x[i] >= 2.0 {
                assert_eq!((p.u[i], p.v[i]), (target(0.5) + 0.3, -0.2));
            }
        }
        // On the boundary line the target is imposed in one step.
        assert_eq!((p.u[0], p.v[0]), (1.0, 0.0));
        assert_eq!((p.u[w], p.v[w]), (0.0, 0.0));
    }

    /// Free-surface particles before an outlet at x = 4 at elevations 1 + 0.05 sin(k)
    /// relax toward the level 1 as (1 - gamma)^n; particles off the surface keep their
    /// elevation.
    #[test]
    fn elevation_layer_drives_the_surface_to_the_still_water_level() {
        let layer = Layer {
            line: 4.0,
            length: 1.5,
            inward: -1.0,
            exponent: 3.5,
            shape: AbsorptionWeight::Fuhrman,
        };
        let mut p = Particles::default();
        let y0 = |k: usize| 1.0 + 0.05 * (k as f64).sin();
        for k in 0..41 {
            let i = p.push(Kind::Fluid, 0.1 * k as f64, y0(k), 0.01, 0.13);
            p.colour[i] = 0.0;
            let j = p.push(Kind::Fluid, 0.1 * k as f64, 0.5, 0.01, 0.13);
            p.colour[j] = 1.0;
        }
        assert!(p.is_free_surface(0) && !p.is_free_surface(1));
        let n = 3;
        for _ in 0..n {
            relax_elevation(&mut p, &layer, 1.0);
        }
        for k in 0..41 {
            let (i, j) = (2 * k, 2 * k + 1);
            let decay = (1.0 - layer.gamma(p.x[i])).powi(n);
            assert!(
                (p.y[i] - 1.0 - (y0(k) - 1.0) * decay).abs() < 1e-15,
                "k = {k}"
            );
            assert_eq!(p.y[j], 0.5);
        }
        assert_eq!(p.y[80], 1.0);
    }

    /// A layer of length 0 changes nothing, bit for bit.
    #[test]
    fn a_layer_of_length_zero_changes_nothing() {
        let layer = Layer {
            line: 0.0,
            length: 0.0,
            inward: 1.0,
            exponent: 3.5,
            shape: AbsorptionWeight::Fuhrman,
        };
        let mut p = Particles::default();
        for k in 0..11 {
            let i = p.push(Kind::Fluid, 0.1 * k as f64 - 0.5, 1.0, 0.01, 0.13);
            p.u[i] = 0.3 * k as f64;
            p.v[i] = 0.1;
            p.colour[i] = 0.0;
        }
        let before = (p.x.clone(), p.y.clone(), p.u.clone(), p.v.clone());
        relax_velocity(&mut p, &layer, |_| 1.0);
        relax_elevation(&mut p, &layer, 0.0);
        assert_eq!((p.x.clone(), p.y.clone(), p.u.clone(), p.v.clone()), before);
    }
}
