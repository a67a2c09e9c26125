//! The GPU counting sort (bin_count.wgsl, scan.wgsl, scatter.wgsl via `gpu::binning`) against its
//! CPU twin in `grid`: exact equality of the scan, the cell of every particle and the cell lists.
//! Runs on whatever adapter there is (lavapipe in CI); without one it skips, unless
//! GRANFLOW_REQUIRE_GPU=1.

use glam::{Vec3, Vec4};
use granflow::gpu::binning::*;
use granflow::gpu::context::GpuContext;
use granflow::grid::{self, CellLists, GridSpec};
use granflow::layout::SimParams;
use std::sync::OnceLock;
use std::time::Instant;
use wgpu::naga;

struct Gpu {
    ctx: GpuContext,
    binning: GpuBinning,
}

/// One device for all tests of this file; `None` (skip) without an adapter.
fn gpu() -> Option<&'static Gpu> {
    static GPU: OnceLock<Option<Gpu>> = OnceLock::new();
    let gpu = GPU.get_or_init(|| {
        let required = std::env::var("GRANFLOW_REQUIRE_GPU").as_deref() == Ok("1");
        let ctx = match GpuContext::new() {
            Ok(Some(ctx)) => ctx,
            Ok(None) => {
                assert!(!required, "GRANFLOW_REQUIRE_GPU=1 but there is no GPU adapter");
                return None;
            }
            Err(e) => {
                assert!(!required, "GRANFLOW_REQUIRE_GPU=1 but the GPU failed to open: {e:#}");
                eprintln!("GPU failed to open: {e:#}");
                return None;
            }
        };
        eprintln!("{}", ctx.describe());
        let binning = GpuBinning::new(&ctx);
        Some(Gpu { ctx, binning })
    });
    if gpu.is_none() {
        eprintln!("no GPU adapter: skipping");
    }
    gpu.as_ref()
}

/// splitmix64: reproducible test data without a dependency.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u32) -> u32 {
        (((self.next_u64() >> 32) * n as u64) >> 32) as u32
    }
    fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn submit(gpu: &Gpu, encoder: wgpu::CommandEncoder) {
    gpu.ctx.queue.submit([encoder.finish()]);
    gpu.ctx.device.poll(wgpu::PollType::wait_indefinitely()).expect("GPU poll");
}

fn encoder(gpu: &Gpu) -> wgpu::CommandEncoder {
    gpu.ctx.device.create_command_encoder(&Default::default())
}

fn params(grid: &GridSpec, num_particles: u32) -> SimParams {
    SimParams {
        grid_origin: grid.origin.to_array(),
        cell_size: grid.cell_size,
        grid_dims: grid.dims,
        num_particles,
        ..Default::default()
    }
}

struct GpuResult {
    /// The grid's cells and the parking cell after them (num_cells + 2 offsets).
    lists: CellLists,
    cell_of: Vec<u32>,
    status: Vec<u32>,
    seconds: f64,
}

/// Bins `positions` on the GPU (`runs` times with the same buffers, timing the last).
fn gpu_bin(gpu: &Gpu, grid: &GridSpec, positions: &[Vec4], runs: usize) -> GpuResult {
    let ctx = &gpu.ctx;
    let n = positions.len() as u32;
    let num_cells = grid.num_cells() as u32;
    let params_buf = ctx.uniform("params", &params(grid, n));
    let pos_buf = ctx.storage("positions", positions);
    let bufs = gpu.binning.buffers(ctx, n, num_cells);
    let binds = gpu.binning.bind(ctx, &bufs, &params_buf, &pos_buf);
    submit(gpu, encoder(gpu)); // uploads done before timing
    let mut seconds = 0.0;
    for _ in 0..runs {
        let start = Instant::now();
        let mut enc = encoder(gpu);
        gpu.binning.record_bound(&mut enc, &bufs, &binds, n);
        submit(gpu, enc);
        seconds = start.elapsed().as_secs_f64();
    }
    GpuResult {
        lists: CellLists {
            offsets: ctx.read(&bufs.offsets, num_cells as usize + 2).unwrap(),
            items: ctx.read(&bufs.items, n as usize).unwrap(),
        },
        cell_of: ctx.read(&bufs.cell_of, n as usize).unwrap(),
        status: ctx.read(&bufs.status, STATUS_LEN).unwrap(),
        seconds,
    }
}

/// The CPU's counting sort, with the GPU's parking cell (index num_cells) for particles that left
/// the domain (radius negated; the CPU stepper removes them instead).
fn cpu_bin(grid: &GridSpec, positions: &[Vec4]) -> (Vec<u32>, CellLists) {
    let parking = grid.num_cells() as u32;
    let cells: Vec<u32> =
        positions.iter().map(|p| if p.w < 0.0 { parking } else { grid.cell_index(p.truncate()) }).collect();
    let mut lists = CellLists::default();
    grid::counting_sort(&cells, grid.num_cells() + 1, &mut lists);
    (cells, lists)
}

/// Bins on both sides and asserts equality; returns the GPU status.
fn check_binning(gpu: &Gpu, grid: &GridSpec, positions: &[Vec4], what: &str) -> Vec<u32> {
    let (cells, lists) = cpu_bin(grid, positions);
    let got = gpu_bin(gpu, grid, positions, 1);
    assert!(got.cell_of == cells, "{what}: cell of particle differs at {:?}", first_difference(&got.cell_of, &cells));
    assert!(
        got.lists.offsets == lists.offsets,
        "{what}: offsets differ at {:?}",
        first_difference(&got.lists.offsets, &lists.offsets)
    );
    assert!(
        got.lists.items == lists.items,
        "{what}: items differ at {:?}",
        first_difference(&got.lists.items, &lists.items)
    );
    let max_count = lists.offsets.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
    assert_eq!(got.status[STATUS_MAX_COUNT], max_count, "{what}: largest cell");
    got.status
}

fn first_difference(a: &[u32], b: &[u32]) -> Option<(usize, u32, u32)> {
    if a.len() != b.len() {
        return Some((a.len().min(b.len()), a.len() as u32, b.len() as u32));
    }
    a.iter().zip(b).position(|(x, y)| x != y).map(|i| (i, a[i], b[i]))
}

/// Positions uniform in the grid's box widened by `margin` cells on every side (clamped cells).
fn random_positions(rng: &mut Rng, grid: &GridSpec, n: usize, margin: f32) -> Vec<Vec4> {
    let dims = Vec3::from_array(grid.dims.map(|d| d as f32));
    let lo = grid.origin - margin * grid.cell_size;
    let extent = (dims + 2.0 * margin) * grid.cell_size;
    (0..n).map(|_| (lo + Vec3::new(rng.unit(), rng.unit(), rng.unit()) * extent).extend(0.005)).collect()
}

#[test]
fn shader_constants_match_rust() {
    let constants = |source: &str| {
        let full = granflow::gpu::context::with_common(source);
        let module = naga::front::wgsl::parse_str(&full).expect("parses");
        move |name: &str| -> u32 {
            let (_, c) = module.constants.iter().find(|(_, c)| c.name.as_deref() == Some(name)).expect(name);
            match module.global_expressions[c.init] {
                naga::Expression::Literal(naga::Literal::U32(v)) => v,
                ref e => panic!("{name}: {e:?}"),
            }
        }
    };
    let scan = constants(granflow::gpu::shaders::SCAN);
    assert_eq!(scan("SCAN_BLOCK"), SCAN_BLOCK);
    assert_eq!(scan("SCAN_THREADS") * scan("SCAN_PER_THREAD"), SCAN_BLOCK);
    let scatter = constants(granflow::gpu::shaders::SCATTER);
    assert_eq!(scatter("SORT_MAX"), SORT_MAX);
    assert_eq!(scatter("RANK_MAX"), RANK_MAX);
    assert_eq!(scatter("STATUS_RANKED") as usize, STATUS_RANKED);
    assert_eq!(scatter("STATUS_UNSORTED") as usize, STATUS_UNSORTED);
    assert_eq!(scatter("STATUS_MAX_COUNT") as usize, STATUS_MAX_COUNT);
    // The worst insertion sort (k outer + k (k + 1) / 2 inner iterations) fits llvmpipe's budget.
    const { assert!(SORT_MAX + SORT_MAX * (SORT_MAX + 1) / 2 < 65_535 && RANK_MAX < 65_535) };
}

#[test]
fn scan_matches_cpu() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(1);
    let sizes = [1, 2, 3, 255, 256, 257, 1000, 1023, 1024, 1025, 65_537, 1_048_576, 1_048_577, 1_000_003, 10_000_000];
    for n in sizes {
        let values: Vec<u32> = (0..n).map(|_| rng.below(6)).collect();
        let mut expected = values.clone();
        grid::exclusive_scan(&mut expected);
        let buffer = gpu.ctx.storage("scan values", &values);
        submit(gpu, encoder(gpu));
        let start = Instant::now();
        let mut enc = encoder(gpu);
        gpu.binning.exclusive_scan(&gpu.ctx, &mut enc, &buffer, n);
        submit(gpu, enc);
        let seconds = start.elapsed().as_secs_f64();
        let got: Vec<u32> = gpu.ctx.read(&buffer, n as usize).unwrap();
        assert!(got == expected, "scan of {n}: first difference {:?}", first_difference(&got, &expected));
        if n >= 1_000_000 {
            eprintln!("scan of {n}: {:.1} ms", seconds * 1e3);
        }
    }
}

#[test]
fn scan_of_counts_puts_total_last() {
    let Some(gpu) = gpu() else { return };
    let mut counts = vec![3, 0, 2, 5, 0, 0];
    let buffer = gpu.ctx.storage("counts", &counts);
    let mut enc = encoder(gpu);
    gpu.binning.exclusive_scan(&gpu.ctx, &mut enc, &buffer, counts.len() as u32);
    submit(gpu, enc);
    grid::exclusive_scan(&mut counts);
    assert_eq!(counts, vec![0, 3, 3, 5, 10, 10]);
    assert_eq!(gpu.ctx.read::<u32>(&buffer, counts.len()).unwrap(), counts);
}

#[test]
fn counting_sort_matches_cpu() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(2);
    let grids = [
        GridSpec { origin: Vec3::ZERO, cell_size: 1.0, dims: [1, 1, 1] },
        GridSpec { origin: Vec3::new(-0.06, -0.06, -0.06), cell_size: 0.01, dims: [36, 12, 12] },
        GridSpec { origin: Vec3::new(0.3, -1.7, 2.0), cell_size: 0.13, dims: [7, 5, 3] },
        GridSpec { origin: Vec3::new(-5.0, 0.0, 0.0), cell_size: 0.1, dims: [1000, 1, 1] },
        GridSpec { origin: Vec3::new(1.0, 2.0, 3.0), cell_size: 0.037, dims: [3, 200, 2] },
        GridSpec::covering(Vec3::new(-0.5, -0.25, 0.0), Vec3::new(0.5, 0.25, 0.3), 0.0123),
    ];
    for grid in &grids {
        for n in [0, 1, 63, 64, 65, 1000, 50_000] {
            let positions = random_positions(&mut rng, grid, n, 0.5);
            let status = check_binning(gpu, grid, &positions, &format!("{n} particles in {:?}", grid.dims));
            assert_eq!(status[STATUS_UNSORTED], 0);
        }
    }
    // Dense: ~100 particles a cell, up to ~140, all insertion-sorted.
    let grid = GridSpec { origin: Vec3::ZERO, cell_size: 0.1, dims: [10, 10, 10] };
    let positions = random_positions(&mut rng, &grid, 100_000, 0.0);
    let status = check_binning(gpu, &grid, &positions, "dense");
    assert!(status[STATUS_MAX_COUNT] > 100 && status[STATUS_MAX_COUNT] <= SORT_MAX, "{status:?}");
    assert_eq!(status[STATUS_RANKED], 0);
}

#[test]
fn cell_of_64_particles() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(3);
    let grid = GridSpec { origin: Vec3::new(-1.0, -1.0, 0.0), cell_size: 0.05, dims: [40, 40, 20] };
    let mut positions = random_positions(&mut rng, &grid, 20_000, 0.0);
    // 64 particles in cell (7, 3, 11), interleaved with the others so the scatter races.
    let corner = grid.origin + Vec3::new(7.0, 3.0, 11.0) * grid.cell_size;
    for k in 0..64 {
        let p = corner + Vec3::new(rng.unit(), rng.unit(), rng.unit()) * (0.999 * grid.cell_size);
        positions[k * 311 + 5] = p.extend(0.01);
    }
    let status = check_binning(gpu, &grid, &positions, "64 in one cell");
    assert!(status[STATUS_MAX_COUNT] >= 64);
    assert_eq!(status[STATUS_RANKED], 0);
}

/// Particles that left the domain (radius negated) go to the parking cell after every grid cell,
/// in increasing index like any cell, and no grid cell holds them: the CPU's counting sort with
/// one more cell for them gives the same lists.
#[test]
fn parked_particles_go_to_the_parking_cell_last() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(11);
    let grid = GridSpec { origin: Vec3::ZERO, cell_size: 0.01, dims: [30, 20, 10] };
    let mut positions = random_positions(&mut rng, &grid, 50_000, 0.0);
    for (i, p) in positions.iter_mut().enumerate() {
        if i % 7 == 3 {
            p.w = -p.w;
        }
    }
    let status = check_binning(gpu, &grid, &positions, "every 7th parked");
    let parked = (0..positions.len()).filter(|i| i % 7 == 3).count() as u32;
    assert_eq!(status[STATUS_MAX_COUNT], parked, "the parking cell is the largest and counted");
}

/// Points within a few ULP of every cell face, so that a division that is not correctly rounded
/// would put some of them into the neighbouring cell.
#[test]
fn cell_index_is_exact_at_cell_faces() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(4);
    let mut corrected = 0;
    let grids = [
        GridSpec { origin: Vec3::new(-0.06, -0.06, -0.06), cell_size: 0.01, dims: [36, 12, 12] },
        GridSpec { origin: Vec3::new(0.1, -3.7, 0.0), cell_size: 0.1, dims: [50, 30, 20] },
        GridSpec { origin: Vec3::new(-1.0, 2.5, 1e-3), cell_size: 1.0 / 3.0, dims: [9, 9, 9] },
        GridSpec { origin: Vec3::new(12.0, -0.3, -7.0), cell_size: 0.00731, dims: [500, 7, 300] },
        GridSpec { origin: Vec3::new(-100.0, 0.0, 0.0), cell_size: 0.037, dims: [4000, 3, 3] },
    ];
    for grid in &grids {
        let face = |rng: &mut Rng, k: usize| -> f32 {
            let m = rng.below(grid.dims[k] + 1) as f32;
            let mut x = if rng.below(2) == 0 {
                grid.origin[k] + m * grid.cell_size
            } else {
                (grid.origin[k] as f64 + m as f64 * grid.cell_size as f64) as f32
            };
            for _ in 0..rng.below(4) {
                x = if rng.below(2) == 0 { x.next_up() } else { x.next_down() };
            }
            x
        };
        let positions: Vec<Vec4> =
            (0..100_000).map(|_| Vec4::new(face(&mut rng, 0), face(&mut rng, 1), face(&mut rng, 2), 0.005)).collect();
        // How often the shader's first guess (a reciprocal) is off and the exact test corrects it.
        corrected += positions
            .iter()
            .flat_map(|p| (0..3).map(move |k| (p[k] - grid.origin[k], k)))
            .filter(|&(d, k)| {
                let clamp = |q: f32| q.floor().clamp(0.0, grid.dims[k] as f32 - 1.0);
                d > 0.0 && clamp(d * (1.0 / grid.cell_size)) != clamp(d / grid.cell_size)
            })
            .count();
        check_binning(gpu, grid, &positions, &format!("faces of {:?}", grid.dims));
    }
    eprintln!("{corrected} coordinates where the reciprocal guess was corrected");
    assert!(corrected > 100, "the face test should exercise the correction ({corrected})");
}

#[test]
fn large_cells_sorted_by_rank() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(5);
    let grid = GridSpec { origin: Vec3::ZERO, cell_size: 0.1, dims: [20, 20, 20] };
    let mut positions = random_positions(&mut rng, &grid, 30_000, 0.0);
    let in_cell = |rng: &mut Rng, c: [f32; 3]| {
        (grid.origin + (Vec3::from_array(c) + Vec3::new(rng.unit(), rng.unit(), rng.unit()) * 0.999) * grid.cell_size)
            .extend(0.005)
    };
    // SORT_MAX + 1 particles in one cell, 5,000 in another, interleaved with the rest.
    for k in 0..(SORT_MAX as usize + 1) {
        positions[k * 96 + 1] = in_cell(&mut rng, [3.0, 4.0, 5.0]);
    }
    for k in 0..5000 {
        positions[k * 4 + 2] = in_cell(&mut rng, [19.0, 0.0, 7.0]);
    }
    let status = check_binning(gpu, &grid, &positions, "large cells");
    assert_eq!(status[STATUS_RANKED], 2, "{status:?}");
    assert_eq!(status[STATUS_UNSORTED], 0, "{status:?}");
    assert!(status[STATUS_MAX_COUNT] >= 5000);
}

#[test]
fn oversized_cell_is_flagged_and_still_grouped() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(6);
    let grid = GridSpec { origin: Vec3::ZERO, cell_size: 1.0, dims: [4, 4, 4] };
    let mut positions = random_positions(&mut rng, &grid, 80_000, 0.0);
    for (i, p) in positions.iter_mut().enumerate() {
        if i % 8 != 0 {
            *p = Vec4::new(1.5, 2.5, 0.5, 0.005);
        }
    }
    let (cells, lists) = cpu_bin(&grid, &positions);
    let got = gpu_bin(gpu, &grid, &positions, 1);
    assert_eq!(got.cell_of, cells);
    assert_eq!(got.lists.offsets, lists.offsets);
    let big = grid.linear_index([1, 2, 0]);
    assert!(lists.cell(big).len() as u32 > RANK_MAX);
    assert_eq!(got.status[STATUS_UNSORTED], 1, "{:?}", got.status);
    for c in 0..grid.num_cells() as u32 {
        let mut cell = got.lists.cell(c).to_vec();
        if c == big {
            cell.sort_unstable();
        }
        assert_eq!(cell, lists.cell(c), "cell {c}");
    }
}

/// `status_total` sums the status of every binning recorded with the same buffers: three
/// binnings of different particles (a calm one, one with two cells sorted by rank, one with a
/// cell too large to sort) give exactly the sums, the largest cell and the unsorted cell.
#[test]
fn status_totals_sum_over_binnings() {
    let Some(gpu) = gpu() else { return };
    let ctx = &gpu.ctx;
    let mut rng = Rng(9);
    let grid = GridSpec { origin: Vec3::ZERO, cell_size: 1.0, dims: [20, 20, 10] };
    let n = RANK_MAX as usize + 2000;
    let calm = random_positions(&mut rng, &grid, n, 0.0);
    let mut ranked = calm.clone();
    for k in 0..600 {
        ranked[k] = Vec4::new(0.5, 0.5, 0.5, 0.005);
        ranked[n - 1 - k] = Vec4::new(5.5, 4.5, 3.5, 0.005);
    }
    let mut crowded = calm.clone();
    for p in crowded.iter_mut().take(RANK_MAX as usize + 1) {
        *p = Vec4::new(2.5, 1.5, 3.5, 0.005);
    }
    let params_buf = ctx.uniform("params", &params(&grid, n as u32));
    let pos_buf = ctx.storage("positions", &calm);
    let bufs = gpu.binning.buffers(ctx, n as u32, grid.num_cells() as u32);
    let binds = gpu.binning.bind(ctx, &bufs, &params_buf, &pos_buf);
    let mut expected = BinningTotals::default();
    for positions in [&calm, &ranked, &crowded, &calm] {
        ctx.queue.write_buffer(&pos_buf, 0, bytemuck::cast_slice(positions));
        let mut enc = encoder(gpu);
        gpu.binning.record_bound(&mut enc, &bufs, &binds, n as u32);
        submit(gpu, enc);
        let (_, lists) = cpu_bin(&grid, positions);
        let sizes: Vec<u32> = lists.offsets.windows(2).map(|w| w[1] - w[0]).collect();
        let unsorted = sizes.iter().rposition(|&k| k > RANK_MAX).map(|c| c as u32);
        expected.add(&BinningTotals {
            binnings: 1,
            ranked_cells: sizes.iter().filter(|&&k| k > SORT_MAX && k <= RANK_MAX).count() as u64,
            unsorted_cells: sizes.iter().filter(|&&k| k > RANK_MAX).count() as u64,
            max_count: sizes.iter().copied().max().unwrap(),
            unsorted_cell: unsorted,
        });
    }
    let got = BinningTotals::from_words(&ctx.read::<u32>(&bufs.status_total, TOTAL_LEN).unwrap());
    eprintln!("{got:?}");
    assert_eq!(got, expected);
    assert_eq!((got.binnings, got.ranked_cells, got.unsorted_cells), (4, 2, 1));
    assert_eq!(got.unsorted_cell, Some(grid.linear_index([2, 1, 3])));
    assert_eq!(got.max_count, RANK_MAX + 1 + expected_extra(&calm, &grid, [2, 1, 3], RANK_MAX as usize + 1));
}

/// Particles of `positions` beyond the first `skip` in cell `c`.
fn expected_extra(positions: &[Vec4], grid: &GridSpec, c: [i32; 3], skip: usize) -> u32 {
    let cell = grid.linear_index(c);
    positions[skip..].iter().filter(|p| grid.cell_index(p.truncate()) == cell).count() as u32
}

/// The sort stage alone on cells written in reverse order (the worst case of the insertion sort,
/// `SORT_MAX` items in most cells) and in random order: on llvmpipe a loop cut by the iteration
/// budget would leave a cell unsorted.
#[test]
fn sort_stage_worst_case_cells() {
    let Some(gpu) = gpu() else { return };
    let ctx = &gpu.ctx;
    let mut rng = Rng(7);
    let mut sizes = vec![SORT_MAX; 16];
    sizes.extend([0, 1, 2, SORT_MAX - 1, 64, 3, 0, SORT_MAX, 100, 200, 5, 0, 0, 1, SORT_MAX, 77]);
    for reversed in [true, false] {
        let mut offsets = vec![0u32];
        let mut unsorted = Vec::new();
        let mut cell_of = Vec::new();
        let n: u32 = sizes.iter().sum();
        // Each cell holds a random subset of 0..n: deal indices to cells at random.
        let mut ids: Vec<u32> = (0..n).collect();
        for i in (1..ids.len()).rev() {
            ids.swap(i, rng.below(i as u32 + 1) as usize);
        }
        let mut expected = Vec::new();
        let mut cell_of_id = vec![0u32; n as usize];
        for (c, &k) in sizes.iter().enumerate() {
            let start = unsorted.len();
            let mut cell: Vec<u32> = ids[start..start + k as usize].to_vec();
            cell.sort_unstable();
            expected.extend_from_slice(&cell);
            if reversed {
                cell.reverse();
            } else {
                for i in (1..cell.len()).rev() {
                    cell.swap(i, rng.below(i as u32 + 1) as usize);
                }
            }
            for &id in &cell {
                cell_of_id[id as usize] = c as u32;
            }
            unsorted.extend_from_slice(&cell);
            offsets.push(unsorted.len() as u32);
        }
        // The parking cell of particles that left the domain, after the grid's cells: empty.
        offsets.push(unsorted.len() as u32);
        cell_of.extend_from_slice(&cell_of_id);
        let grid = GridSpec { origin: Vec3::ZERO, cell_size: 1.0, dims: [sizes.len() as u32, 1, 1] };
        let bufs = gpu.binning.buffers(ctx, n, sizes.len() as u32);
        let params_buf = ctx.uniform("params", &params(&grid, n));
        let pos_buf = ctx.storage("positions", &[Vec4::ZERO]);
        let binds = gpu.binning.bind(ctx, &bufs, &params_buf, &pos_buf);
        ctx.queue.write_buffer(&bufs.offsets, 0, bytemuck::cast_slice(&offsets));
        ctx.queue.write_buffer(&bufs.unsorted, 0, bytemuck::cast_slice(&unsorted));
        ctx.queue.write_buffer(&bufs.cell_of, 0, bytemuck::cast_slice(&cell_of));
        let mut enc = encoder(gpu);
        enc.clear_buffer(&bufs.status, 0, None);
        gpu.binning.record_sort(&mut enc, &bufs, &binds, n);
        submit(gpu, enc);
        let items: Vec<u32> = ctx.read(&bufs.items, n as usize).unwrap();
        assert!(items == expected, "reversed {reversed}: first difference {:?}", first_difference(&items, &expected));
        let status: Vec<u32> = ctx.read(&bufs.status, STATUS_LEN).unwrap();
        assert_eq!(status[STATUS_MAX_COUNT], SORT_MAX);
        assert_eq!(status[STATUS_RANKED] + status[STATUS_UNSORTED], 0);
    }
}

/// More than 65,535 × 64 particles and cells: the 1D kernels run as 2D dispatches. 10^7 cells,
/// and 8 million particles: about as many as one 128 MiB storage binding (lavapipe's) holds as
/// vec4 positions (8.39 million; 10^7 would need 160 MB).
#[test]
fn two_d_dispatch_matches_cpu() {
    let Some(gpu) = gpu() else { return };
    let mut rng = Rng(8);
    let grid = GridSpec { origin: Vec3::new(-0.5, -1.0, 0.25), cell_size: 0.01, dims: [250, 200, 200] };
    let n = 8_000_000;
    assert!(n > 65_535 * 64 && grid.num_cells() == 10_000_000);
    let positions = random_positions(&mut rng, &grid, n, 0.2);
    let start = Instant::now();
    let (cells, lists) = cpu_bin(&grid, &positions);
    let cpu_seconds = start.elapsed().as_secs_f64();
    let got = gpu_bin(gpu, &grid, &positions, 2);
    assert!(got.cell_of == cells, "cell of particle differs at {:?}", first_difference(&got.cell_of, &cells));
    assert!(
        got.lists.offsets == lists.offsets,
        "offsets differ at {:?}",
        first_difference(&got.lists.offsets, &lists.offsets)
    );
    assert!(got.lists.items == lists.items, "items differ at {:?}", first_difference(&got.lists.items, &lists.items));
    eprintln!(
        "binning of {n} particles in {} cells: GPU {:.1} ms, CPU (serial) {:.1} ms",
        grid.num_cells(),
        got.seconds * 1e3,
        cpu_seconds * 1e3
    );
}
