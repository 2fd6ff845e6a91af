//! `isph verify --backend gpu`: the operator verification table of [`crate::verify`]
//! computed with the GPU kernels. For each patch the device bins the positions
//! ([`Binning`], on the host's cell-grid geometry, as the backend's `neighbours` stage
//! does), builds the CRS neighbour lists ([`Lists`]) and the correction matrices
//! (`correction.wgsl`, eqs. 4, 5), and evaluates the operators on them:
//!
//! | row of the table | kernel | CPU twin | paper |
//! |---|---|---|---|
//! | gradient | `gradient.wgsl` | `operators::gradient` | eq. (3) |
//! | divergence | `divergence.wgsl` | `operators::divergence` | eq. (3) |
//! | laplacian | `laplacian.wgsl` | `operators::laplacian` (Schwaiger) | eqs. (3), (5) |
//! | rhie-chow-divergence | `gradient.wgsl`, then `rhie_chow.wgsl` | `operators::rhie_chow_divergence` | eqs. (24)-(26) |
//!
//! The Fatehi-Manzari rows are left out: the consistent Laplacian has no kernel yet. The
//! manufactured fields, the interior and the norms are the host's (`verify::Evaluate`):
//! the table differs from the CPU's by round-off only, within
//! [`crate::verify::roundoff_bounds`] (tests/cli.rs,
//! `verify_gpu_table_matches_the_cpu_within_round_off`).

use super::binning::Binning;
use super::lists::Lists;
use super::operators::{DeviceGeometry, DeviceLists, DeviceRhieChow, Operators};
use super::{Gpu, GpuError};
use crate::neighbours::{self, CellGrid};
use crate::particles::Periodicity;
use crate::verify::{Evaluate, Operator, Patch};

/// One patch's device data: positions, volumes, lists and correction matrices.
struct Prepared {
    vol: wgpu::Buffer,
    lists: DeviceLists,
    geo: DeviceGeometry,
}

/// The GPU kernels as a [`crate::verify::Evaluate`].
pub struct GpuEvaluate {
    gpu: &'static Gpu,
    bin: Binning,
    lists: Lists,
    ops: Operators,
    cur: Option<Prepared>,
}

fn text(e: GpuError) -> String {
    e.to_string()
}

impl GpuEvaluate {
    pub fn new(gpu: &'static Gpu) -> Result<GpuEvaluate, GpuError> {
        Ok(GpuEvaluate {
            gpu,
            bin: Binning::new(gpu)?,
            lists: Lists::new(gpu)?,
            ops: Operators::new(gpu)?,
            cur: None,
        })
    }

    fn cur(&self) -> Result<&Prepared, String> {
        self.cur
            .as_ref()
            .ok_or_else(|| "verify: no patch prepared on the device".to_string())
    }
}

impl Evaluate for GpuEvaluate {
    fn supports(&self, op: Operator) -> bool {
        op != Operator::LaplacianFatehiManzari
    }

    fn prepare(&mut self, pa: &Patch) -> Result<(), String> {
        let gpu = self.gpu;
        let p = &pa.p;
        let period = Periodicity::none();
        // The host sets the grid's geometry (bounding box, cell size 2 h_max), as in
        // the backend's neighbour stage; the device bins and builds the lists.
        let grid = CellGrid::build(&p.x, &p.y, neighbours::max_support(&p.h), &period);
        let (x, y, h) = (
            gpu.upload_f64("x", &p.x),
            gpu.upload_f64("y", &p.y),
            gpu.upload_f64("h", &p.h),
        );
        let vol = gpu.upload_f64("vol", &p.vol);
        let dg = self.bin.bin(gpu, [&x, &y], p.len(), &grid).map_err(text)?;
        let lists = self
            .lists
            .build(gpu, &self.bin, [&x, &y, &h], (&dg, &grid), &period)
            .map_err(text)?;
        let geo = self
            .ops
            .correction_matrices(gpu, &lists, &vol)
            .map_err(text)?;
        self.cur = Some(Prepared { vol, lists, geo });
        Ok(())
    }

    fn gradient(&mut self, pa: &Patch, f: &[f64]) -> Result<[Vec<f64>; 2], String> {
        let (gpu, c) = (self.gpu, self.cur()?);
        let fb = gpu.upload_f64("f", f);
        let [gx, gy] = self
            .ops
            .gradient(gpu, &c.lists, &c.vol, &c.geo, &fb)
            .map_err(text)?;
        let n = pa.p.len();
        Ok([gpu.download_f64(&gx, n), gpu.download_f64(&gy, n)])
    }

    fn divergence(&mut self, pa: &Patch, u: &[f64], v: &[f64]) -> Result<Vec<f64>, String> {
        let (gpu, c) = (self.gpu, self.cur()?);
        let (ub, vb) = (gpu.upload_f64("u", u), gpu.upload_f64("v", v));
        let d = self
            .ops
            .divergence(gpu, &c.lists, &c.vol, &c.geo, [&ub, &vb])
            .map_err(text)?;
        Ok(gpu.download_f64(&d, pa.p.len()))
    }

    fn laplacian(&mut self, pa: &Patch, consistent: bool, f: &[f64]) -> Result<Vec<f64>, String> {
        if consistent {
            return Err(GpuError::Unsupported(
                "the Fatehi-Manzari consistent Laplacian rows".into(),
            )
            .to_string());
        }
        let (gpu, c) = (self.gpu, self.cur()?);
        let fb = gpu.upload_f64("f", f);
        let l = self
            .ops
            .laplacian(gpu, &c.lists, &c.vol, &c.geo, &fb)
            .map_err(text)?;
        Ok(gpu.download_f64(&l, pa.p.len()))
    }

    fn rhie_chow_divergence(
        &mut self,
        pa: &Patch,
        [u, v, pr]: [&[f64]; 3],
        dt: f64,
    ) -> Result<Vec<f64>, String> {
        let (gpu, c) = (self.gpu, self.cur()?);
        let up = |name, a: &[f64]| gpu.upload_f64(name, a);
        let (ub, vb, pb) = (up("u", u), up("v", v), up("p", pr));
        // grad p on the device too (eq. 3), as the CPU's table takes it.
        let [gx, gy] = self
            .ops
            .gradient(gpu, &c.lists, &c.vol, &c.geo, &pb)
            .map_err(text)?;
        let rc = DeviceRhieChow {
            u: &ub,
            v: &vb,
            p: &pb,
            gpx: &gx,
            gpy: &gy,
            dt,
        };
        let d = self
            .ops
            .rhie_chow_divergence(gpu, &c.lists, &c.vol, &c.geo, &rc)
            .map_err(text)?;
        Ok(gpu.download_f64(&d, pa.p.len()))
    }
}
