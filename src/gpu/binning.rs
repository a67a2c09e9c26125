//! GPU binning by counting sort, stage for stage the twin of `crate::grid::counting_sort`:
//! `bin_count.wgsl` (cell per particle, count per cell), `scan.wgsl` (exclusive prefix sum, multi
//! level), `scatter.wgsl` (atomic scatter, then the cells put back into index order). The result
//! in `BinningBuffers::offsets` (num_cells + 1, then the parking cell) and `BinningBuffers::items`
//! (num_particles) equals the CPU's `CellLists` exactly for particles inside the domain. Particles
//! that left it (radius negated) go to the parking cell, `num_cells`, after every grid cell: the
//! CPU removes them at once, the GPU when the host next synchronises. Everything is recorded into
//! the caller's encoder: no read-back.

use super::context::{GpuContext, WORKGROUP_SIZE, dispatch_size};
use super::shaders::{SCAN, SCATTER, bin_count};

/// Values per scan block (`SCAN_BLOCK` in scan.wgsl): one workgroup of 64 threads, 16 each.
pub const SCAN_BLOCK: u32 = 1024;
/// Cells of at most this many particles are insertion-sorted by one thread (`SORT_MAX` in
/// scatter.wgsl); the llvmpipe loop budget would allow 360.
pub const SORT_MAX: u32 = 256;
/// Larger cells up to this many particles are sorted by rank, one thread per item (`RANK_MAX`).
pub const RANK_MAX: u32 = 60_000;
/// `status[STATUS_RANKED]`: cells of more than `SORT_MAX` particles (sorted by rank, correct).
pub const STATUS_RANKED: usize = 0;
/// `status[STATUS_UNSORTED]`: cells of more than `RANK_MAX` particles, grouped correctly but not
/// in index order. Non-zero means the grid's cells are far too large for the particles.
pub const STATUS_UNSORTED: usize = 1;
/// `status[STATUS_MAX_COUNT]`: the most particles in one cell.
pub const STATUS_MAX_COUNT: usize = 2;
/// `status[STATUS_UNSORTED_CELL]`: 1 + the highest cell left unsorted, 0 when none was.
pub const STATUS_UNSORTED_CELL: usize = 3;
/// Entries of the status buffer.
pub const STATUS_LEN: usize = 4;
/// `status_total[TOTAL_RANKED]`: cells sorted by rank, summed over the binnings accumulated.
pub const TOTAL_RANKED: usize = 0;
/// `status_total[TOTAL_UNSORTED]`: cells left unsorted (more than `RANK_MAX` particles), summed
/// over the binnings accumulated.
pub const TOTAL_UNSORTED: usize = 1;
/// `status_total[TOTAL_MAX_COUNT]`: the most particles in one cell in any binning accumulated.
pub const TOTAL_MAX_COUNT: usize = 2;
/// `status_total[TOTAL_BINNINGS]`: how many binnings were accumulated.
pub const TOTAL_BINNINGS: usize = 3;
/// `status_total[TOTAL_UNSORTED_CELL]`: 1 + the highest cell left unsorted in any binning, 0: none.
pub const TOTAL_UNSORTED_CELL: usize = 4;
/// Entries of the status totals.
pub const TOTAL_LEN: usize = 5;

/// What the binnings since the totals were last cleared found (`BinningBuffers::status_total`
/// read back; sums saturate at 2^32 - 1 on the device).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BinningTotals {
    /// Binnings (steps) accumulated.
    pub binnings: u64,
    /// Cells of more than `SORT_MAX` particles, sorted by rank (correct, slower), summed over binnings.
    pub ranked_cells: u64,
    /// Cells of more than `RANK_MAX` particles, grouped but not in index order, summed over binnings.
    pub unsorted_cells: u64,
    /// The most particles in one cell.
    pub max_count: u32,
    /// The highest cell (linear index) left unsorted, if any.
    pub unsorted_cell: Option<u32>,
}

impl BinningTotals {
    /// From the `TOTAL_LEN` words of `BinningBuffers::status_total`.
    pub fn from_words(words: &[u32]) -> BinningTotals {
        BinningTotals {
            binnings: words[TOTAL_BINNINGS] as u64,
            ranked_cells: words[TOTAL_RANKED] as u64,
            unsorted_cells: words[TOTAL_UNSORTED] as u64,
            max_count: words[TOTAL_MAX_COUNT],
            unsorted_cell: words[TOTAL_UNSORTED_CELL].checked_sub(1),
        }
    }

    /// Both periods together.
    pub fn add(&mut self, other: &BinningTotals) {
        self.binnings += other.binnings;
        self.ranked_cells += other.ranked_cells;
        self.unsorted_cells += other.unsorted_cells;
        self.max_count = self.max_count.max(other.max_count);
        self.unsorted_cell = self.unsorted_cell.max(other.unsorted_cell);
    }
}

/// The pipelines of the binning stages.
pub struct GpuBinning {
    count_cells: wgpu::ComputePipeline,
    scan_blocks: wgpu::ComputePipeline,
    add_block_offsets: wgpu::ComputePipeline,
    scatter: wgpu::ComputePipeline,
    sort_cells: wgpu::ComputePipeline,
    rank_large: wgpu::ComputePipeline,
    accumulate_status: wgpu::ComputePipeline,
}

/// The buffers of one binning, allocated once for at most `max_particles` particles in a grid of
/// `num_cells` cells. After `GpuBinning::record`, `offsets` and `items` hold the cell lists.
pub struct BinningBuffers {
    pub max_particles: u32,
    pub num_cells: u32,
    /// Cell of each particle (max_particles).
    pub cell_of: wgpu::Buffer,
    /// Counts, then (after the scan) the offsets of each cell's items; num_cells + 2 entries: the
    /// grid's cells, the parking cell (`num_cells`) and the number of particles.
    pub offsets: wgpu::Buffer,
    /// Per-cell write cursors of the scatter (num_cells + 1, the parking cell last).
    pub cursor: wgpu::Buffer,
    /// Items grouped by cell in scatter order (max_particles).
    pub unsorted: wgpu::Buffer,
    /// Items grouped by cell, in increasing index within each cell (max_particles).
    pub items: wgpu::Buffer,
    /// `STATUS_LEN` counters of the last binning, see `STATUS_RANKED`, `STATUS_UNSORTED`,
    /// `STATUS_MAX_COUNT`; zeroed by every binning.
    pub status: wgpu::Buffer,
    /// `TOTAL_LEN` counters summed over every binning since the buffers were made (see
    /// `TOTAL_RANKED`...; `BinningTotals::from_words`), so the host reads them only when it
    /// synchronises.
    pub status_total: wgpu::Buffer,
    scan: ScanPlan,
}

/// The bind groups of one binning over given params and position buffers (make once, record
/// every step).
pub struct BinningBindGroups {
    count: wgpu::BindGroup,
    scatter: wgpu::BindGroup,
    sort: wgpu::BindGroup,
    rank: wgpu::BindGroup,
    accumulate: wgpu::BindGroup,
}

/// A prepared exclusive scan of the first `n` values of one buffer: per level a uniform with the
/// level's size, the block sums and the bind groups.
pub struct ScanPlan {
    n: u32,
    levels: Vec<ScanLevel>,
}

struct ScanLevel {
    blocks: u32,
    scan: wgpu::BindGroup,
    add: wgpu::BindGroup,
    _size: wgpu::Buffer,
    _sums: wgpu::Buffer,
}

/// Workgroup counts for `groups` workgroups, 2D beyond 65,535 (blocks of the scan).
fn groups_2d(groups: u32) -> (u32, u32) {
    let groups = groups.max(1);
    if groups <= 65_535 { (groups, 1) } else { (65_535, groups.div_ceil(65_535)) }
}

/// A bind group for group 0 of `pipeline` from (binding, buffer) pairs.
fn bind(ctx: &GpuContext, pipeline: &wgpu::ComputePipeline, entries: &[(u32, &wgpu::Buffer)]) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> =
        entries.iter().map(|&(binding, b)| wgpu::BindGroupEntry { binding, resource: b.as_entire_binding() }).collect();
    ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

fn zeroed(ctx: &GpuContext, label: &str, count: usize) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: (count as u64 * 4).max(16),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

fn dispatch_threads(pass: &mut wgpu::ComputePass, pipeline: &wgpu::ComputePipeline, bind: &wgpu::BindGroup, n: u32) {
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind, &[]);
    let (x, y) = dispatch_size(n);
    pass.dispatch_workgroups(x, y, 1);
}

impl GpuBinning {
    pub fn new(ctx: &GpuContext) -> Self {
        GpuBinning {
            count_cells: ctx.pipeline("bin_count.wgsl", &bin_count(), "count_cells"),
            scan_blocks: ctx.pipeline("scan.wgsl", SCAN, "scan_blocks"),
            add_block_offsets: ctx.pipeline("scan.wgsl", SCAN, "add_block_offsets"),
            scatter: ctx.pipeline("scatter.wgsl", SCATTER, "scatter"),
            sort_cells: ctx.pipeline("scatter.wgsl", SCATTER, "sort_cells"),
            rank_large: ctx.pipeline("scatter.wgsl", SCATTER, "rank_large"),
            accumulate_status: ctx.pipeline("scatter.wgsl", SCATTER, "accumulate_status"),
        }
    }

    /// The buffers for up to `max_particles` particles in a grid of `num_cells` cells (the
    /// product of the params' `grid_dims`).
    pub fn buffers(&self, ctx: &GpuContext, max_particles: u32, num_cells: u32) -> BinningBuffers {
        let max_binding = ctx.device.limits().max_storage_buffer_binding_size;
        assert!(
            (num_cells as u64 + 2) * 4 <= max_binding && max_particles as u64 * 4 <= max_binding,
            "binning of {max_particles} particles in {num_cells} cells exceeds one storage binding ({max_binding} bytes)"
        );
        let offsets = zeroed(ctx, "cell offsets", num_cells as usize + 2);
        let scan = self.scan_plan(ctx, &offsets, num_cells + 2);
        BinningBuffers {
            max_particles,
            num_cells,
            cell_of: zeroed(ctx, "cell of particle", max_particles as usize),
            offsets,
            cursor: zeroed(ctx, "cell cursor", num_cells as usize + 1),
            unsorted: zeroed(ctx, "cell items unsorted", max_particles as usize),
            items: zeroed(ctx, "cell items", max_particles as usize),
            status: zeroed(ctx, "binning status", STATUS_LEN),
            status_total: zeroed(ctx, "binning status totals", TOTAL_LEN),
            scan,
        }
    }

    /// The bind groups of a binning of the particles in `positions` (array<vec4<f32>>) with the
    /// grid and particle count of `params` (a `SimParams` uniform).
    pub fn bind(
        &self,
        ctx: &GpuContext,
        bufs: &BinningBuffers,
        params: &wgpu::Buffer,
        positions: &wgpu::Buffer,
    ) -> BinningBindGroups {
        BinningBindGroups {
            count: bind(ctx, &self.count_cells, &[(0, params), (1, positions), (2, &bufs.cell_of), (3, &bufs.offsets)]),
            scatter: bind(
                ctx,
                &self.scatter,
                &[(0, params), (1, &bufs.cell_of), (3, &bufs.cursor), (4, &bufs.unsorted)],
            ),
            sort: bind(
                ctx,
                &self.sort_cells,
                &[(0, params), (2, &bufs.offsets), (4, &bufs.unsorted), (5, &bufs.items), (6, &bufs.status)],
            ),
            rank: bind(
                ctx,
                &self.rank_large,
                &[
                    (0, params),
                    (1, &bufs.cell_of),
                    (2, &bufs.offsets),
                    (4, &bufs.unsorted),
                    (5, &bufs.items),
                    (6, &bufs.status),
                ],
            ),
            accumulate: bind(ctx, &self.accumulate_status, &[(6, &bufs.status), (7, &bufs.status_total)]),
        }
    }

    /// Records the whole binning (clear, count, scan, scatter, sort, status totals) of the first `num_particles`
    /// particles, which must equal `params.num_particles`; the grid is `params`' and must have
    /// `bufs.num_cells` cells. Makes the bind groups on the spot; `record_bound` reuses them.
    pub fn record(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        bufs: &BinningBuffers,
        params: &wgpu::Buffer,
        positions: &wgpu::Buffer,
        num_particles: u32,
    ) {
        let binds = self.bind(ctx, bufs, params, positions);
        self.record_bound(encoder, bufs, &binds, num_particles);
    }

    /// `record` with bind groups made before by `bind`.
    pub fn record_bound(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bufs: &BinningBuffers,
        binds: &BinningBindGroups,
        num_particles: u32,
    ) {
        self.record_cells(encoder, bufs, binds, num_particles);
        self.record_status(encoder, binds);
    }

    /// The cell lists alone (count, scan, scatter, sort), their status left out of the totals: the
    /// binning a reorder needs between steps.
    pub fn record_cells(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bufs: &BinningBuffers,
        binds: &BinningBindGroups,
        num_particles: u32,
    ) {
        self.record_count(encoder, bufs, binds, num_particles);
        self.record_scan(encoder, &bufs.scan);
        self.record_scatter(encoder, bufs, binds, num_particles);
        self.record_sort(encoder, bufs, binds, num_particles);
    }

    /// Stage 5: add the status of the binning just recorded into `status_total`.
    pub fn record_status(&self, encoder: &mut wgpu::CommandEncoder, binds: &BinningBindGroups) {
        let mut pass = encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("bin status"), timestamp_writes: None });
        pass.set_pipeline(&self.accumulate_status);
        pass.set_bind_group(0, &binds.accumulate, &[]);
        pass.dispatch_workgroups(1, 1, 1);
    }

    /// Stage 1: zero the counts and the status, count the particles per cell.
    pub fn record_count(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bufs: &BinningBuffers,
        binds: &BinningBindGroups,
        num_particles: u32,
    ) {
        assert!(
            num_particles <= bufs.max_particles,
            "{num_particles} particles in binning buffers for {}",
            bufs.max_particles
        );
        encoder.clear_buffer(&bufs.offsets, 0, None);
        encoder.clear_buffer(&bufs.status, 0, None);
        let mut pass = encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("bin count"), timestamp_writes: None });
        dispatch_threads(&mut pass, &self.count_cells, &binds.count, num_particles);
    }

    /// Stage 3: scatter the particles into `unsorted` (the offsets must be scanned).
    pub fn record_scatter(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bufs: &BinningBuffers,
        binds: &BinningBindGroups,
        num_particles: u32,
    ) {
        encoder.copy_buffer_to_buffer(&bufs.offsets, 0, &bufs.cursor, 0, (bufs.num_cells as u64 + 1) * 4);
        let mut pass = encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("bin scatter"), timestamp_writes: None });
        dispatch_threads(&mut pass, &self.scatter, &binds.scatter, num_particles);
    }

    /// Stage 4: `items` = `unsorted` with each cell in increasing index (`cell_of` and `offsets`
    /// must hold the binning of `unsorted`, the status must be zeroed).
    pub fn record_sort(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bufs: &BinningBuffers,
        binds: &BinningBindGroups,
        num_particles: u32,
    ) {
        let mut pass = encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("bin sort"), timestamp_writes: None });
        dispatch_threads(&mut pass, &self.sort_cells, &binds.sort, bufs.num_cells + 1);
        dispatch_threads(&mut pass, &self.rank_large, &binds.rank, num_particles);
    }

    /// A prepared exclusive scan of the first `n` u32 of `buffer`, in place; the scan of a counts
    /// array with one extra zero at the end puts the total there (as `grid::exclusive_scan`).
    pub fn scan_plan(&self, ctx: &GpuContext, buffer: &wgpu::Buffer, n: u32) -> ScanPlan {
        assert!(buffer.size() >= n as u64 * 4, "scan of {n} values in a buffer of {} bytes", buffer.size());
        let mut levels = Vec::new();
        let mut level_n = n;
        let mut data = buffer.clone();
        while level_n > 0 {
            let blocks = level_n.div_ceil(SCAN_BLOCK);
            let size = ctx.uniform("scan size", &[level_n, 0, 0, 0]);
            let sums = zeroed(ctx, "scan block sums", blocks as usize);
            let scan = bind(ctx, &self.scan_blocks, &[(0, &size), (1, &data), (2, &sums)]);
            let add = bind(ctx, &self.add_block_offsets, &[(0, &size), (1, &data), (2, &sums)]);
            levels.push(ScanLevel { blocks, scan, add, _size: size, _sums: sums.clone() });
            if blocks == 1 {
                break;
            }
            data = sums;
            level_n = blocks;
        }
        ScanPlan { n, levels }
    }

    /// Records a scan prepared by `scan_plan`: scan the blocks level by level up, then add the
    /// scanned block sums level by level down.
    pub fn record_scan(&self, encoder: &mut wgpu::CommandEncoder, plan: &ScanPlan) {
        if plan.n == 0 {
            return;
        }
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("scan"), timestamp_writes: None });
        pass.set_pipeline(&self.scan_blocks);
        for level in &plan.levels {
            pass.set_bind_group(0, &level.scan, &[]);
            let (x, y) = groups_2d(level.blocks);
            pass.dispatch_workgroups(x, y, 1);
        }
        pass.set_pipeline(&self.add_block_offsets);
        for level in plan.levels.iter().rev().skip(1) {
            pass.set_bind_group(0, &level.add, &[]);
            let (x, y) = groups_2d(level.blocks);
            pass.dispatch_workgroups(x, y, 1);
        }
    }

    /// Exclusive scan in place of the first `n` u32 of `buffer` (a standalone scan for tests and
    /// one-off use: its small scratch buffers are made per call; `scan_plan` makes them once).
    pub fn exclusive_scan(&self, ctx: &GpuContext, encoder: &mut wgpu::CommandEncoder, buffer: &wgpu::Buffer, n: u32) {
        let plan = self.scan_plan(ctx, buffer, n);
        self.record_scan(encoder, &plan);
    }
}

const _: () = assert!(WORKGROUP_SIZE == 64, "the binning shaders use @workgroup_size(64)");
