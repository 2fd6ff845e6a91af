//! Compressed-row neighbour lists on the GPU, from the cell grid of [`super::binning`]:
//! [`crate::neighbours::build_lists`] (paper section 2.10) as two kernels and a scan.
//!
//! | kernel | does | CPU twin |
//! |---|---|---|
//! | `list_count.wgsl` | pairs of each row (`lists.wgsl`'s `visit`) | the loop of `build_lists` |
//! | `scan.wgsl` | the row pointer | the blocks' `end` |
//! | `list_fill.wgsl` | each row's pairs (j, x_ij, F_ij) | `build_lists`'s `visit_pairs` |
//!
//! Both passes run the one `visit` of `lists.wgsl`, so they agree on every row. The rows
//! come out in the CPU's order (cells and slots visited in `CellGrid::for_each_near`'s
//! order), so the neighbour indices are the CPU's exactly; x_ij and F_ij are the same
//! expressions and differ by round-off only (`tests.rs` states the bound).
//!
//! The total pair count is read back once per build (4 bytes) to size the pair arrays:
//! a topology change, once per neighbour search, not per kernel.

use super::binning::{Binning, DeviceGrid};
use super::operators::DeviceLists;
use super::{Gpu, GpuError, Kernel};
use crate::neighbours::CellGrid;
use crate::particles::Periodicity;

/// The compiled list kernels.
pub struct Lists {
    count: Kernel,
    fill: Kernel,
}

impl Lists {
    pub fn new(gpu: &Gpu) -> Result<Lists, GpuError> {
        let prelude = include_str!("lists.wgsl");
        Ok(Lists {
            count: gpu.kernel(
                &format!("{prelude}\n{}", include_str!("list_count.wgsl")),
                "list_count",
            )?,
            fill: gpu.kernel(
                &format!("{prelude}\n{}", include_str!("list_fill.wgsl")),
                "list_fill",
            )?,
        })
    }

    /// The neighbour lists of the particles at `xyh` = (x, y, h) on the device, binned
    /// in `dev` (by [`Binning::bin`] with the geometry of `grid`), periodic as `period`.
    pub fn build(
        &self,
        gpu: &Gpu,
        bin: &Binning,
        xyh: [&wgpu::Buffer; 3],
        dev: (&DeviceGrid, &CellGrid),
        period: &Periodicity,
    ) -> Result<DeviceLists, GpuError> {
        let (dg, grid) = dev;
        let n = dg.n;
        let geom = gpu.upload_f64(
            "list geometry",
            &[
                grid.x0,
                grid.y0,
                grid.cell_w,
                grid.cell_h,
                period.xmax - period.xmin,
                period.ymax - period.ymin,
            ],
        );
        let dims = gpu.upload_u32(
            "list dims",
            &[
                grid.nx as u32,
                grid.ny as u32,
                grid.periodic_x as u32,
                grid.periodic_y as u32,
            ],
        );
        // Zeroed on creation: row[0] = 0 for the inclusive scan.
        let row = gpu.storage_u32("row", n + 1);
        let common = [xyh[0], xyh[1], xyh[2], &geom, &dims, &dg.start, &dg.order];
        let mut bufs = common.to_vec();
        bufs.push(&row);
        gpu.run(&self.count, &bufs, n)?;
        bin.scan(gpu, &row, n + 1)?;
        let pairs = gpu.download_u32_at(&row, n) as usize;
        let nbr = gpu.storage_u32("nbr", pairs);
        let pair = gpu.storage("pair", 3 * pairs);
        bufs.extend([&nbr, &pair]);
        gpu.run(&self.fill, &bufs, n)?;
        Ok(DeviceLists { row, nbr, pair, n })
    }
}
