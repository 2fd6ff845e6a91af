//! Position updates of the time step: eqs. (9) and (14).

use crate::particles::{Kind, Particles, Periodicity};

/// Positions and velocities at the start of the step, x^n and u^n (eq. 14 needs them).
#[derive(Debug, Clone, Default)]
pub struct StartOfStep {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
}

impl StartOfStep {
    /// Copy x^n and u^n (reusing the storage).
    pub fn save(&mut self, p: &Particles) {
        self.x.clone_from(&p.x);
        self.y.clone_from(&p.y);
        self.u.clone_from(&p.u);
        self.v.clone_from(&p.v);
    }
}

/// Eq. (9): x* = x^n + dt u^n for fluid particles; inlet and outlet particles move
/// with their prescribed or interpolated velocity too.
pub fn intermediate_position(p: &mut Particles, period: &Periodicity, dt: f64) {
    for i in 0..p.len() {
        if moves(p.kind[i]) {
            p.x[i] += dt * p.u[i];
            p.y[i] += dt * p.v[i];
            period.wrap(&mut p.x[i], &mut p.y[i]);
        }
    }
}

/// Eq. (14): x^{n+1} = x^n + dt (u^{n+1} + u^n)/2 for fluid particles.
pub fn final_position(p: &mut Particles, period: &Periodicity, dt: f64, start: &StartOfStep) {
    let StartOfStep {
        x: x0,
        y: y0,
        u: u0,
        v: v0,
    } = start;
    for i in 0..p.len() {
        if p.kind[i] == Kind::Fluid {
            p.x[i] = x0[i] + 0.5 * dt * (p.u[i] + u0[i]);
            p.y[i] = y0[i] + 0.5 * dt * (p.v[i] + v0[i]);
            period.wrap(&mut p.x[i], &mut p.y[i]);
        } else if moves(p.kind[i]) {
            p.x[i] = x0[i] + dt * p.u[i];
            p.y[i] = y0[i] + dt * p.v[i];
            period.wrap(&mut p.x[i], &mut p.y[i]);
        }
    }
}

/// Fluid, inlet and outlet particles move; walls and bodies are fixed.
#[inline]
fn moves(k: Kind) -> bool {
    !k.is_wall()
}
