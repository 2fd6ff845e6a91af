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
/// with their prescribed or interpolated velocity too. In the velocity-Verlet step
/// (`verlet`) fluid particles go to x^n + dt u^n + dt^2/2 a^n, which is already the
/// end-of-step position to O(dt^3).
pub fn intermediate_position(p: &mut Particles, period: &Periodicity, dt: f64, verlet: bool) {
    let half_dt2 = 0.5 * dt * dt;
    for i in 0..p.len() {
        if moves(p.kind[i]) {
            p.x[i] += dt * p.u[i];
            p.y[i] += dt * p.v[i];
            if verlet && p.kind[i] == Kind::Fluid {
                p.x[i] += half_dt2 * p.ax[i];
                p.y[i] += half_dt2 * p.ay[i];
            }
            period.wrap(&mut p.x[i], &mut p.y[i]);
        }
    }
}

/// Eq. (14): x^{n+1} = x^n + dt (u^{n+1} + u^n)/2 for fluid particles. In the
/// velocity-Verlet step fluid particles stay at x* (eq. 9's Verlet form), where the
/// projection made u^{n+1} divergence-free.
pub fn final_position(
    p: &mut Particles,
    period: &Periodicity,
    dt: f64,
    start: &StartOfStep,
    verlet: bool,
) {
    let StartOfStep {
        x: x0,
        y: y0,
        u: u0,
        v: v0,
    } = start;
    for i in 0..p.len() {
        if p.kind[i] == Kind::Fluid && verlet {
            continue;
        }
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

/// The velocity-Verlet record of each fluid particle's acceleration, taken at the end
/// of a step (before shifting, whose velocity correction is an interpolation, not an
/// acceleration): the step mean a_m = (u^{n+1} - u^n)/dt, a midpoint value accurate to
/// O(dt^2), and the start-of-next-step acceleration by linear extrapolation of the last
/// two, a^{n+1} = 3/2 a_m - 1/2 a_m(previous), also O(dt^2) (taking consecutive steps
/// as equal: the CFL step changes slowly). After the first step only one mean exists:
/// a^{n+1} = a_m, O(dt), an O(dt^3) position error once.
pub fn record_acceleration(p: &mut Particles, dt: f64, start: &StartOfStep, first: bool) {
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid {
            continue;
        }
        let mx = (p.u[i] - start.u[i]) / dt;
        let my = (p.v[i] - start.v[i]) / dt;
        if first {
            p.ax[i] = mx;
            p.ay[i] = my;
        } else {
            p.ax[i] = 1.5 * mx - 0.5 * p.amx[i];
            p.ay[i] = 1.5 * my - 0.5 * p.amy[i];
        }
        p.amx[i] = mx;
        p.amy[i] = my;
    }
}

/// Fluid, inlet and outlet particles move; walls and bodies are fixed.
#[inline]
fn moves(k: Kind) -> bool {
    !k.is_wall()
}
