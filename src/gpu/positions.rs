//! The position updates of the time step on the device: the CPU backend's
//! `intermediate_positions` and `final_positions` stages
//! ([`crate::scheme::positions`]).
//!
//! | kernel | CPU twin | paper |
//! |---|---|---|
//! | `positions_intermediate.wgsl` | [`crate::scheme::positions::intermediate_position`] | eq. (9) |
//! | `positions_final.wgsl` | [`crate::scheme::positions::final_position`] | eq. (14) |
//!
//! Both wrap into the periodic box as `Periodicity::wrap` does (`positions.wgsl`, with
//! Rust's exact `%` for moves under two periods a step). Each does its twin's
//! arithmetic in the same order: the results are the CPU's but where the driver fuses
//! x + dt u into one multiply-add (`tests_positions.rs` states the bound).

use super::{Gpu, GpuError, Kernel};
use crate::particles::{Particles, Periodicity};

const PRELUDE: &str = include_str!("positions.wgsl");

/// x^n and u^n on the device, kept from eq. (9) for eq. (14) (the CPU backend's
/// `StartOfStep`).
pub struct DeviceStart {
    pub x: wgpu::Buffer,
    pub y: wgpu::Buffer,
    pub u: wgpu::Buffer,
    pub v: wgpu::Buffer,
    pub n: usize,
}

/// The compiled position kernels.
pub struct Positions {
    intermediate: Kernel,
    fin: Kernel,
}

fn params(gpu: &Gpu, dt: f64, period: &Periodicity) -> wgpu::Buffer {
    let flag = |b: bool| if b { 1.0 } else { 0.0 };
    gpu.upload_f64(
        "position params",
        &[
            dt,
            period.xmin,
            period.xmax,
            period.ymin,
            period.ymax,
            flag(period.periodic_x),
            flag(period.periodic_y),
        ],
    )
}

/// The kinds of `p` as the kernels read them (`Kind`'s u8 values).
fn kinds(gpu: &Gpu, p: &Particles) -> wgpu::Buffer {
    let k: Vec<u32> = p.kind.iter().map(|&k| k as u8 as u32).collect();
    gpu.upload_u32("kind", &k)
}

impl Positions {
    pub fn new(gpu: &Gpu) -> Result<Positions, GpuError> {
        let src = |body: &str| format!("{PRELUDE}\n{body}");
        Ok(Positions {
            intermediate: gpu.kernel(
                &src(include_str!("positions_intermediate.wgsl")),
                "intermediate_position",
            )?,
            fin: gpu.kernel(&src(include_str!("positions_final.wgsl")), "final_position")?,
        })
    }

    /// Eq. (9) on `p`'s positions: x* = x^n + dt u^n where the particle moves, then
    /// wrapped; `p.x`, `p.y` become x*. Returns x^n and u^n, left on the device for
    /// [`Positions::final_position`].
    pub fn intermediate_position(
        &self,
        gpu: &Gpu,
        p: &mut Particles,
        period: &Periodicity,
        dt: f64,
    ) -> Result<DeviceStart, GpuError> {
        let n = p.len();
        let start = DeviceStart {
            x: gpu.upload_f64("x^n", &p.x),
            y: gpu.upload_f64("y^n", &p.y),
            u: gpu.upload_f64("u^n", &p.u),
            v: gpu.upload_f64("v^n", &p.v),
            n,
        };
        let (x, y) = (gpu.storage("x*", n), gpu.storage("y*", n));
        gpu.copy_f64(&start.x, &x, n);
        gpu.copy_f64(&start.y, &y, n);
        let (kind, prm) = (kinds(gpu, p), params(gpu, dt, period));
        let bufs = [&kind, &start.u, &start.v, &prm, &x, &y];
        gpu.run(&self.intermediate, &bufs, n)?;
        p.x = gpu.download_f64(&x, n);
        p.y = gpu.download_f64(&y, n);
        Ok(start)
    }

    /// Eq. (14) on `p` (u, v = u^{n+1}; x, y = x*) from `start` (x^n, u^n of
    /// [`Positions::intermediate_position`] on the same particles): `p.x`, `p.y`
    /// become x^{n+1}.
    pub fn final_position(
        &self,
        gpu: &Gpu,
        p: &mut Particles,
        period: &Periodicity,
        dt: f64,
        start: &DeviceStart,
    ) -> Result<(), GpuError> {
        let n = p.len();
        assert_eq!(start.n, n, "eq. (14) on other particles than eq. (9)'s");
        let (kind, prm) = (kinds(gpu, p), params(gpu, dt, period));
        let (u, v) = (gpu.upload_f64("u", &p.u), gpu.upload_f64("v", &p.v));
        let (x, y) = (gpu.upload_f64("x*", &p.x), gpu.upload_f64("y*", &p.y));
        let bufs = [
            &kind, &start.x, &start.y, &start.u, &start.v, &u, &v, &prm, &x, &y,
        ];
        gpu.run(&self.fin, &bufs, n)?;
        p.x = gpu.download_f64(&x, n);
        p.y = gpu.download_f64(&y, n);
        Ok(())
    }
}
