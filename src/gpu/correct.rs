//! Step 4 of the time step on the device (section 2.5): the correction of eqs. (12) and
//! (13) and the dummies after it, the CPU backend's `correction` stage
//! ([`crate::scheme::pressure::correct`], then [`crate::scheme::boundary::update_dummies`]).
//!
//! | kernel | CPU twin | paper |
//! |---|---|---|
//! | `gradient.wgsl` | [`crate::operators::gradient`] of dp | eq. (3) |
//! | `air_pressure.wgsl` | [`crate::scheme::free_surface::add_air_pressure`] (no ambient pressure) | eq. (3) with the air's share of the support |
//! | `correct.wgsl` | the update loop of [`crate::scheme::pressure::correct`] | eqs. (12), (13) |
//! | `dummies.wgsl` | [`crate::scheme::boundary::update_dummies`] | section 2.3 |
//!
//! Each does its twin's arithmetic in the same order (the air term's least-squares
//! value with nalgebra's LU, partial pivoting included), so the two differ by round-off
//! only (`tests_correct.rs` states the bound). The branches (a surface neighbour, a cut
//! support, a singular fit) are decided on the same values, so they agree but where a
//! value lies within round-off of its threshold.

use super::operators::{DeviceGeometry, DeviceLists, Operators};
use super::{Gpu, GpuError, Kernel};
use crate::particles::{Particles, Periodicity};

const COMMON: &str = include_str!("common.wgsl");

/// The particle data of the correction on the device, besides the lists and geometry.
pub struct CorrectionInputs<'a> {
    /// `Particles::kind` as u32.
    pub kind: &'a wgpu::Buffer,
    /// `Particles::colour` (the free surface: colour < 0.5).
    pub colour: &'a wgpu::Buffer,
    /// `Particles::link`.
    pub link: &'a wgpu::Buffer,
    /// The positions the lists were built at (x*).
    pub x: &'a wgpu::Buffer,
    pub y: &'a wgpu::Buffer,
    /// The pressure increment of eq. (11).
    pub dp: &'a wgpu::Buffer,
    pub dt: f64,
    /// The body force (`Params::gx`, `gy`).
    pub gravity: [f64; 2],
    pub period: &'a Periodicity,
}

/// The compiled correction kernels.
pub struct Correction {
    air: Kernel,
    correct: Kernel,
    dummies: Kernel,
}

impl Correction {
    pub fn new(gpu: &Gpu) -> Result<Correction, GpuError> {
        let air = include_str!("air_pressure.wgsl");
        Ok(Correction {
            air: gpu.kernel(&format!("{COMMON}\n{air}"), "air_pressure")?,
            correct: gpu.kernel(include_str!("correct.wgsl"), "correct")?,
            dummies: gpu.kernel(include_str!("dummies.wgsl"), "dummies")?,
        })
    }

    /// The kinds of `p` as the kernels read them (`Kind`'s u8 values).
    pub fn kinds(p: &Particles) -> Vec<u32> {
        p.kind.iter().map(|&k| k as u8 as u32).collect()
    }

    /// Eqs. (12), (13) and the dummies on `uvp` = (u*, v*, p^n) in place, which become
    /// (u^{n+1}, v^{n+1}, p^{n+1}) with the dummies refreshed: the CPU backend's
    /// `correction`. `Particles::dp` (the next solve's guess) is the host's to set.
    pub fn run(
        &self,
        gpu: &Gpu,
        ops: &Operators,
        near: (&DeviceLists, &wgpu::Buffer, &DeviceGeometry),
        inp: &CorrectionInputs<'_>,
        uvp: [&wgpu::Buffer; 3],
    ) -> Result<(), GpuError> {
        let (lists, vol, geo) = near;
        let n = lists.len();
        let [gx, gy] = ops.gradient(gpu, lists, vol, geo, inp.dp)?;
        let air = [
            &lists.row,
            &lists.nbr,
            &lists.pair,
            vol,
            inp.kind,
            inp.colour,
            &geo.m,
            &geo.g,
            inp.dp,
            &gx,
            &gy,
        ];
        gpu.run(&self.air, &air, n)?;
        let dt = gpu.upload_f64("dt", &[inp.dt]);
        let [u, v, p] = uvp;
        gpu.run(
            &self.correct,
            &[inp.kind, &gx, &gy, inp.dp, &dt, u, v, p],
            n,
        )?;
        let per = inp.period;
        let lx = if per.periodic_x {
            per.xmax - per.xmin
        } else {
            0.0
        };
        let ly = if per.periodic_y {
            per.ymax - per.ymin
        } else {
            0.0
        };
        let params = gpu.upload_f64("dummy params", &[inp.gravity[0], inp.gravity[1], lx, ly]);
        gpu.run(
            &self.dummies,
            &[inp.kind, inp.link, inp.x, inp.y, &params, u, v, p],
            n,
        )
    }
}
