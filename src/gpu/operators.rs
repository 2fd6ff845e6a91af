//! The explicit operators of [`crate::operators`] as GPU kernels, on neighbour lists
//! built on the host and uploaded ([`DeviceLists`]). Each kernel's WGSL (beside this
//! file) names the CPU function it mirrors and the paper's equation:
//!
//! | kernel | CPU twin | paper |
//! |---|---|---|
//! | `correction.wgsl` | [`crate::operators::correction_matrices`] (Schwaiger rows) | eq. (4), eq. (5) as corrected |
//! | `gradient.wgsl` | [`crate::operators::gradient`] | eq. (3) |
//! | `divergence.wgsl` | [`crate::operators::divergence`] | eq. (3) |
//! | `laplacian.wgsl` | [`crate::operators::laplacian`] (Schwaiger rows) | eqs. (3), (5) |
//! | `rhie_chow.wgsl` | [`crate::operators::rhie_chow_divergence`] (Schwaiger rows) | eqs. (24)-(26) |
//!
//! Each does its CPU twin's arithmetic in the same order, so the results differ by
//! round-off only: the driver may contract a*b + c into a fused multiply-add, which the
//! CPU build does not. The cross-backend tests (`tests` below) bound the difference.

use super::{Gpu, GpuError, Kernel};
use crate::neighbours::NeighbourLists;
use crate::operators::{Geometry, Laplacian};

const COMMON: &str = include_str!("common.wgsl");

/// Compile one operator kernel: the common prelude, then the kernel's own file.
fn kernel(gpu: &Gpu, body: &str, entry: &str) -> Result<Kernel, GpuError> {
    gpu.kernel(&format!("{COMMON}\n{body}"), entry)
}

/// Host neighbour lists on the device, in one compressed-row array (see common.wgsl).
pub struct DeviceLists {
    pub(super) row: wgpu::Buffer,
    pub(super) nbr: wgpu::Buffer,
    pub(super) pair: wgpu::Buffer,
    pub(super) n: usize,
}

impl DeviceLists {
    /// Flatten `lists` (row i = `lists.of(i)`, same pair order) and upload it.
    pub fn upload(gpu: &Gpu, lists: &NeighbourLists) -> DeviceLists {
        let n = lists.len();
        let mut row = Vec::with_capacity(n + 1);
        let mut nbr = Vec::with_capacity(lists.pair_count());
        let mut pair = Vec::with_capacity(3 * lists.pair_count());
        row.push(0u32);
        for i in 0..n {
            for q in lists.of(i) {
                nbr.push(q.j);
                pair.extend_from_slice(&[q.dx, q.dy, q.f]);
            }
            row.push(nbr.len() as u32);
        }
        DeviceLists {
            row: gpu.upload_u32("row", &row),
            nbr: gpu.upload_u32("nbr", &nbr),
            pair: gpu.upload_f64("pair", &pair),
            n,
        }
    }

    /// Particles (rows).
    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The lists back on the host, as (row pointer, neighbours, pairs (dx, dy, F)) in
    /// this layout: what the tests compare with the host's [`NeighbourLists`].
    pub fn download(&self, gpu: &Gpu) -> (Vec<u32>, Vec<u32>, Vec<f64>) {
        let row = gpu.download_u32(&self.row, self.n + 1);
        let pairs = row[self.n] as usize;
        (
            row,
            gpu.download_u32(&self.nbr, pairs),
            gpu.download_f64(&self.pair, 3 * pairs),
        )
    }
}

/// The correction data of [`Geometry`] on the device (Schwaiger rows only): M_i, G_i
/// and b_i as in `Geometry::{m, g, b}` (flattened), L_i as `Geometry::lap_l`.
pub struct DeviceGeometry {
    pub m: wgpu::Buffer,
    pub g: wgpu::Buffer,
    pub b: wgpu::Buffer,
    pub lap_l: wgpu::Buffer,
    n: usize,
}

impl DeviceGeometry {
    /// A host [`Geometry`] of `geo`'s correction data, for a Schwaiger case: the
    /// consistent Laplacian's arrays are not on the device yet.
    pub fn upload(gpu: &Gpu, geo: &Geometry) -> Result<DeviceGeometry, GpuError> {
        if geo.lap_consistent.iter().any(|&c| c) {
            return Err(GpuError::Unsupported(
                "the Fatehi-Manzari consistent Laplacian rows".into(),
            ));
        }
        Ok(DeviceGeometry {
            m: gpu.upload_f64("m", geo.m.as_flattened()),
            g: gpu.upload_f64("g", geo.g.as_flattened()),
            b: gpu.upload_f64("b", geo.b.as_flattened()),
            lap_l: gpu.upload_f64("lap_l", &geo.lap_l),
            n: geo.g.len(),
        })
    }

    /// The host [`Geometry`] of these arrays (Schwaiger's Laplacian on every row).
    pub fn download(&self, gpu: &Gpu) -> Geometry {
        let n = self.n;
        let m = gpu.download_f64(&self.m, 3 * n);
        let g = gpu.download_f64(&self.g, 3 * n);
        let b = gpu.download_f64(&self.b, 2 * n);
        Geometry {
            m: m.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            g: g.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            b: b.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
            lap_l: gpu.download_f64(&self.lap_l, n),
            laplacian: Laplacian::Schwaiger,
            lap_consistent: vec![false; n],
            ..Geometry::default()
        }
    }
}

/// The fields of the Rhie-Chow divergence on the device: [`crate::operators::RhieChow`].
pub struct DeviceRhieChow<'a> {
    pub u: &'a wgpu::Buffer,
    pub v: &'a wgpu::Buffer,
    pub p: &'a wgpu::Buffer,
    /// grad p^n (eq. 3).
    pub gpx: &'a wgpu::Buffer,
    pub gpy: &'a wgpu::Buffer,
    pub dt: f64,
}

/// The compiled operator kernels.
pub struct Operators {
    correction: Kernel,
    gradient: Kernel,
    divergence: Kernel,
    laplacian: Kernel,
    rhie_chow: Kernel,
}

impl Operators {
    pub fn new(gpu: &Gpu) -> Result<Operators, GpuError> {
        Ok(Operators {
            correction: kernel(gpu, include_str!("correction.wgsl"), "correction_matrices")?,
            gradient: kernel(gpu, include_str!("gradient.wgsl"), "gradient")?,
            divergence: kernel(gpu, include_str!("divergence.wgsl"), "divergence")?,
            laplacian: kernel(gpu, include_str!("laplacian.wgsl"), "laplacian")?,
            rhie_chow: kernel(gpu, include_str!("rhie_chow.wgsl"), "rhie_chow_divergence")?,
        })
    }

    /// [`crate::operators::correction_matrices`] with Schwaiger's Laplacian (eqs. 4, 5).
    pub fn correction_matrices(
        &self,
        gpu: &Gpu,
        lists: &DeviceLists,
        vol: &wgpu::Buffer,
    ) -> Result<DeviceGeometry, GpuError> {
        let n = lists.n;
        let geo = DeviceGeometry {
            m: gpu.storage("m", 3 * n),
            g: gpu.storage("g", 3 * n),
            b: gpu.storage("b", 2 * n),
            lap_l: gpu.storage("lap_l", n),
            n,
        };
        let bufs = [
            &lists.row,
            &lists.nbr,
            &lists.pair,
            vol,
            &geo.m,
            &geo.g,
            &geo.b,
            &geo.lap_l,
        ];
        gpu.run(&self.correction, &bufs, n)?;
        Ok(geo)
    }

    /// [`crate::operators::gradient`] (eq. 3) of `f` into `(gx, gy)`.
    pub fn gradient(
        &self,
        gpu: &Gpu,
        lists: &DeviceLists,
        vol: &wgpu::Buffer,
        geo: &DeviceGeometry,
        f: &wgpu::Buffer,
    ) -> Result<[wgpu::Buffer; 2], GpuError> {
        let n = lists.n;
        let (gx, gy) = (gpu.storage("gx", n), gpu.storage("gy", n));
        let bufs = [
            &lists.row,
            &lists.nbr,
            &lists.pair,
            vol,
            &geo.g,
            f,
            &gx,
            &gy,
        ];
        gpu.run(&self.gradient, &bufs, n)?;
        Ok([gx, gy])
    }

    /// [`crate::operators::divergence`] (eq. 3) of `(u, v)`.
    pub fn divergence(
        &self,
        gpu: &Gpu,
        lists: &DeviceLists,
        vol: &wgpu::Buffer,
        geo: &DeviceGeometry,
        uv: [&wgpu::Buffer; 2],
    ) -> Result<wgpu::Buffer, GpuError> {
        let n = lists.n;
        let out = gpu.storage("div", n);
        let bufs = [
            &lists.row,
            &lists.nbr,
            &lists.pair,
            vol,
            &geo.g,
            uv[0],
            uv[1],
            &out,
        ];
        gpu.run(&self.divergence, &bufs, n)?;
        Ok(out)
    }

    /// [`crate::operators::laplacian`] (eqs. 3, 5) of `f`, Schwaiger's rows.
    pub fn laplacian(
        &self,
        gpu: &Gpu,
        lists: &DeviceLists,
        vol: &wgpu::Buffer,
        geo: &DeviceGeometry,
        f: &wgpu::Buffer,
    ) -> Result<wgpu::Buffer, GpuError> {
        let n = lists.n;
        let out = gpu.storage("lap", n);
        let bufs = [
            &lists.row,
            &lists.nbr,
            &lists.pair,
            vol,
            &geo.b,
            &geo.lap_l,
            f,
            &out,
        ];
        gpu.run(&self.laplacian, &bufs, n)?;
        Ok(out)
    }

    /// [`crate::operators::rhie_chow_divergence`] (eqs. 24-26) of `rc`, Schwaiger's
    /// rows (the filter's weights are the pressure matrix's).
    pub fn rhie_chow_divergence(
        &self,
        gpu: &Gpu,
        lists: &DeviceLists,
        vol: &wgpu::Buffer,
        geo: &DeviceGeometry,
        rc: &DeviceRhieChow<'_>,
    ) -> Result<wgpu::Buffer, GpuError> {
        let n = lists.n;
        let out = gpu.storage("rhie-chow div", n);
        let dt = gpu.upload_f64("dt", &[rc.dt]);
        let bufs = [
            &lists.row,
            &lists.nbr,
            &lists.pair,
            vol,
            &geo.g,
            &geo.b,
            &geo.lap_l,
            rc.u,
            rc.v,
            rc.p,
            rc.gpx,
            rc.gpy,
            &dt,
            &out,
        ];
        gpu.run(&self.rhie_chow, &bufs, n)?;
        Ok(out)
    }
}
