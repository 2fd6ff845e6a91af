//! Cell binning on the GPU: the counting sort of [`CellGrid::rebuild`] (paper section
//! 2.10) with a parallel prefix sum.
//!
//! | kernel | does | CPU twin |
//! |---|---|---|
//! | `cells.wgsl` | cell of each particle, counts per cell (atomics) | `CellGrid::cell_of`, the count loop |
//! | `scan.wgsl` | inclusive prefix sum of the counts: `cell_start` | the serial prefix sum |
//! | `scatter.wgsl` | each particle into a slot of its cell | `order[next[c]] = i` |
//! | `sort_cells.wgsl` | each cell's slots by particle index | (the CPU's loop is stable) |
//!
//! The result is integers only, so it equals the CPU's bit for bit (`cell_start` and
//! `order`): a deterministic grid, whatever the order the atomics ran in. The grid's
//! geometry (origin, cell size, counts per axis) comes from the host, which needs the
//! bounding box of the positions: a min/max reduction on the device remains to be done.

use super::{Gpu, GpuError, Kernel};
use crate::neighbours::CellGrid;

/// Threads per workgroup of the scan (scan.wgsl's `@workgroup_size` and tile).
const SCAN_BLOCK: usize = 256;

/// The compiled binning kernels.
pub struct Binning {
    cell_count: Kernel,
    scan_blocks: Kernel,
    add_offsets: Kernel,
    scatter: Kernel,
    sort_cells: Kernel,
}

/// A cell grid on the device: `start` is [`CellGrid::cell_start`] (cells + 1 entries),
/// `order` is [`CellGrid::order`], `cells` the cell of each particle.
pub struct DeviceGrid {
    pub start: wgpu::Buffer,
    pub order: wgpu::Buffer,
    pub cells: wgpu::Buffer,
    pub n_cells: usize,
    pub n: usize,
}

impl Binning {
    pub fn new(gpu: &Gpu) -> Result<Binning, GpuError> {
        let scan = include_str!("scan.wgsl");
        Ok(Binning {
            cell_count: gpu.kernel(include_str!("cells.wgsl"), "cell_count")?,
            scan_blocks: gpu.kernel_sized(scan, "scan_blocks", SCAN_BLOCK as u32)?,
            add_offsets: gpu.kernel_sized(scan, "add_offsets", SCAN_BLOCK as u32)?,
            scatter: gpu.kernel(include_str!("scatter.wgsl"), "scatter")?,
            sort_cells: gpu.kernel(include_str!("sort_cells.wgsl"), "sort_cells")?,
        })
    }

    /// Inclusive prefix sum of the `len` u32 in `data`, in place (scan.wgsl): each
    /// block of [`SCAN_BLOCK`] scanned, the block totals scanned the same way
    /// (recursively), then added back.
    pub fn scan(&self, gpu: &Gpu, data: &wgpu::Buffer, len: usize) -> Result<(), GpuError> {
        if len == 0 {
            return Ok(());
        }
        let blocks = len.div_ceil(SCAN_BLOCK);
        let sums = gpu.storage_u32("scan sums", blocks);
        gpu.run(&self.scan_blocks, &[data, &sums], len)?;
        if blocks > 1 {
            self.scan(gpu, &sums, blocks)?;
            gpu.run(&self.add_offsets, &[data, &sums], len)?;
        }
        Ok(())
    }

    /// Sort the slots `order[start[c]..start[c + 1]]` of each of the `n_cells` cells
    /// ascending (sort_cells.wgsl).
    pub fn sort_cells(
        &self,
        gpu: &Gpu,
        start: &wgpu::Buffer,
        order: &wgpu::Buffer,
        n_cells: usize,
    ) -> Result<(), GpuError> {
        gpu.run(&self.sort_cells, &[start, order], n_cells)
    }

    /// Bin the positions `(x, y)` (on the device, `n` each) into the cells of `grid`'s
    /// geometry (its `x0, y0, cell_w, cell_h, nx, ny`, as [`CellGrid::rebuild`] set
    /// them for these positions).
    pub fn bin(
        &self,
        gpu: &Gpu,
        xy: [&wgpu::Buffer; 2],
        n: usize,
        grid: &CellGrid,
    ) -> Result<DeviceGrid, GpuError> {
        let n_cells = grid.nx * grid.ny;
        let geom = gpu.upload_f64(
            "grid geometry",
            &[grid.x0, grid.y0, grid.cell_w, grid.cell_h],
        );
        let dims = gpu.upload_u32("grid dims", &[grid.nx as u32, grid.ny as u32]);
        let cells = gpu.storage_u32("cells", n);
        // Zeroed by wgpu on creation, as cell_count and scatter need.
        let start = gpu.storage_u32("cell start", n_cells + 1);
        let fill = gpu.storage_u32("cell fill", n_cells);
        let order = gpu.storage_u32("order", n);
        gpu.run(
            &self.cell_count,
            &[xy[0], xy[1], &geom, &dims, &cells, &start],
            n,
        )?;
        self.scan(gpu, &start, n_cells + 1)?;
        gpu.run(&self.scatter, &[&cells, &start, &fill, &order], n)?;
        self.sort_cells(gpu, &start, &order, n_cells)?;
        Ok(DeviceGrid {
            start,
            order,
            cells,
            n_cells,
            n,
        })
    }
}
