//! Kernels run with the largest loop counts a case can produce give the CPU's answer.
//!
//! llvmpipe (lavapipe) ends every loop silently once one batch of 8 invocations (one 256-bit
//! SIMD vector) has taken 65,535 loop passes in total (`granflow::gpu::loop_budget`). The loops
//! whose trip counts depend on the data are: the binning's in-cell sorts (bounded by `SORT_MAX`
//! and `RANK_MAX` whatever the case), and in the contact pass the neighbour candidates of 27 cells,
//! the history search inside that loop (slots × touching contacts), the triangles binned to a
//! cell and the sorting of wall candidates. `loop_budget::check` bounds the contact pass from the
//! case and refuses cases past the budget. Here:
//!
//! - the binning sorts at their limits, exactly as the CPU;
//! - the contact pass on the worst pack the check accepts (the largest size ratio with default
//!   slots: 8 large particles in one batch, each in a dense shell of small ones, every 27-cell
//!   neighbourhood packed, history rows full), within 1e-5 of the CPU;
//! - a fine STL mesh with as many triangles in one cell as the check accepts, beads pressed into
//!   it touching dozens of triangles each, within 1e-5 of the CPU;
//! - the check refuses the next size ratio and the next finer mesh with what to change, and on
//!   llvmpipe the same kernels pushed past the budget (`modelled_passes` > 65,535) do differ from
//!   the CPU, so these comparisons can fail; below the budget they agree.
//!
//! `modelled_passes` counts the passes of one batch the way llvmpipe does (measured: a loop of n
//! iterations costs n + 1 passes, a skipped inner loop 1, a pass counts while any lane loops).
//! Runs on lavapipe in CI (GRANFLOW_REQUIRE_GPU=1).

mod support;

use glam::{Vec3, Vec3A, Vec4};
use granflow::cpu::contacts::{ContactInputs, ContactOutputs, ContactScratch, particle_contacts};
use granflow::gpu::binning::{BinningTotals, GpuBinning, RANK_MAX, SORT_MAX, TOTAL_LEN};
use granflow::gpu::contact_pass::{ContactPassOutput, GpuContactPass};
use granflow::gpu::context::GpuContext;
use granflow::gpu::loop_budget::{
    self, LISTED_NEIGHBOURS, LLVMPIPE_LOOP_PASSES, LoopBudget, adapter_loop_budget, contact_pass_bound,
};
use granflow::grid::neighbours::NeighbourList;
use granflow::grid::{self, CellLists, GridSpec};
use granflow::layout::*;
use granflow::physics::wall_geometry::closest_point_on_triangle;
use granflow::world::World;
use granflow::world::particles::{Particles, occupied};
use granflow::world::sizes::Rng;
use serde_json::json;
use std::sync::Arc;
use support::*;

const LLVMPIPE: &str = "llvmpipe (LLVM 15.0.6, 256 bits)";

/// The adapter's budget, or llvmpipe's when it has none (the worst cases are built for it).
fn budget_of(ctx: &GpuContext) -> (LoopBudget, bool) {
    match adapter_loop_budget(&ctx.info.name) {
        Some(b) => (b, true),
        None => (LoopBudget { passes: LLVMPIPE_LOOP_PASSES, lanes: 8 }, false),
    }
}

// ---------------------------------------------------------------------------------------------
// Binning

fn binning_params(grid: &GridSpec, n: u32) -> SimParams {
    SimParams {
        grid_origin: grid.origin.to_array(),
        cell_size: grid.cell_size,
        grid_dims: grid.dims,
        num_particles: n,
        ..Default::default()
    }
}

/// The in-cell sorts at their limits in full binnings: cells of exactly `SORT_MAX` particles
/// filling whole batches of `sort_cells` lanes, and a cell of exactly `RANK_MAX` particles (the
/// rank sort's longest loop) whose items start mid-batch, next to a cell of `SORT_MAX + 1`. (The
/// insertion sort's worst order, cells of `SORT_MAX` reversed, needs the sort stage alone:
/// tests/gpu_binning.rs, `sort_stage_worst_case_cells`.)
#[test]
fn binning_sorts_at_their_limits_match_the_cpu() {
    let Some(ctx) = gpu_or_skip() else { return };
    let binning = GpuBinning::new(&ctx);
    let grid = GridSpec { origin: Vec3::ZERO, cell_size: 1.0, dims: [8, 4, 2] };
    let mut rng = Rng::new(11);
    let mut cell_sizes = vec![SORT_MAX; 16];
    cell_sizes.extend([3, 0, RANK_MAX, SORT_MAX + 1, 1]);
    cell_sizes.resize(grid.num_cells(), 5);
    // Particles of every cell, dealt in random order so the scatter interleaves them.
    let mut positions = Vec::new();
    for (c, &k) in cell_sizes.iter().enumerate() {
        let corner = grid.cell_center(c as u32) - 0.5;
        for _ in 0..k {
            let u = Vec3::new(rng.range(0.01, 0.99) as f32, rng.range(0.01, 0.99) as f32, rng.range(0.01, 0.99) as f32);
            positions.push((corner + u).extend(0.01));
        }
    }
    for i in (1..positions.len()).rev() {
        positions.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
    }
    let n = positions.len() as u32;
    let params = ctx.uniform("params", &binning_params(&grid, n));
    let pos = ctx.storage("positions", &positions);
    let bufs = binning.buffers(&ctx, n, grid.num_cells() as u32);
    let mut enc = ctx.device.create_command_encoder(&Default::default());
    binning.record(&ctx, &mut enc, &bufs, &params, &pos, n);
    ctx.queue.submit([enc.finish()]);
    let items: Vec<u32> = ctx.read(&bufs.items, n as usize).unwrap();
    let offsets: Vec<u32> = ctx.read(&bufs.offsets, grid.num_cells() + 1).unwrap();
    let totals = BinningTotals::from_words(&ctx.read::<u32>(&bufs.status_total, TOTAL_LEN).unwrap());
    let cells: Vec<u32> = positions.iter().map(|p| grid.cell_index(p.truncate())).collect();
    let mut lists = CellLists::default();
    grid::counting_sort(&cells, grid.num_cells(), &mut lists);
    let rank_start = lists.offsets[18];
    println!(
        "{n} particles; cells of {SORT_MAX} (insertion sort, {} passes at worst), {RANK_MAX} starting at item {rank_start} \
         (rank sort, {} passes): {totals:?}",
        loop_budget::insertion_sort_passes(),
        loop_budget::rank_sort_passes()
    );
    assert_eq!(lists.offsets[19] - rank_start, RANK_MAX);
    assert_ne!(rank_start % 8, 0, "the large cell starts inside a batch of lanes");
    assert!(offsets == lists.offsets, "offsets differ");
    let first = items.iter().zip(&lists.items).position(|(a, b)| a != b);
    assert!(first.is_none(), "items differ first at {first:?}");
    assert_eq!((totals.ranked_cells, totals.unsorted_cells, totals.max_count), (2, 0, RANK_MAX));
}

// ---------------------------------------------------------------------------------------------
// Contact pass: CPU reference, comparison, the pass count llvmpipe would take

struct Outputs {
    force: Vec<Vec4>,
    torque: Vec<Vec4>,
    contacts: Vec<ContactSlot>,
    wall_contacts: Vec<WallContactSlot>,
    summaries: Vec<ContactSummary>,
}

fn home_cells(world: &World, p: &Particles) -> Vec<u32> {
    p.position.iter().map(|x| world.grid.cell_index(x.truncate())).collect()
}

fn bin(world: &World, p: &Particles) -> CellLists {
    let mut lists = CellLists::default();
    grid::counting_sort(&home_cells(world, p), world.grid.num_cells(), &mut lists);
    lists
}

fn params_for(world: &World, p: &Particles) -> SimParams {
    let mut params = world.params;
    params.num_particles = p.len() as u32;
    params.contact_slots = world.contact_slots() as u32;
    params
}

fn cpu_pass(world: &World, p: &Particles, cells: &CellLists) -> Outputs {
    let n = p.len();
    let params = params_for(world, p);
    let (s, w) = (world.contact_slots(), world.wall_slots());
    let neighbours = NeighbourList::build(&world.grid, cells, &p.position, world.bridge_reach);
    let home_cells = home_cells(world, p);
    let inp = ContactInputs::new(world, &params, p, &neighbours, &home_cells);
    let mut out = Outputs {
        force: vec![Vec4::ZERO; n],
        torque: vec![Vec4::ZERO; n],
        contacts: vec![ContactSlot::default(); n * s],
        // The pass updates wall rows in place.
        wall_contacts: p.wall_contacts.clone(),
        summaries: vec![ContactSummary::default(); n],
    };
    let mut scratch = ContactScratch::default();
    for i in 0..n {
        particle_contacts(
            &inp,
            i,
            ContactOutputs {
                force: &mut out.force[i],
                torque: &mut out.torque[i],
                contacts: &mut out.contacts[i * s..(i + 1) * s],
                wall_contacts: &mut out.wall_contacts[i * w..(i + 1) * w],
                summary: &mut out.summaries[i],
            },
            &mut scratch,
        );
    }
    out
}

fn gpu_pass(ctx: &GpuContext, world: &World, p: &Particles, cells: &CellLists) -> ContactPassOutput {
    GpuContactPass::new(ctx, world).run_once(ctx, &params_for(world, p), p, cells).expect("GPU contact pass")
}

/// As tests/cpu_gpu_contacts.rs: within 1e-5 of the larger magnitude (or `scale`), 1e-9 absolute.
fn close(a: Vec3, b: Vec3, scale: f32) -> bool {
    (a - b).length() <= 1e-5 * scale.max(a.length()).max(b.length()) + 1e-9
}

/// Counts of what was compared, or the first difference.
#[derive(Debug, Default)]
struct Agreement {
    particle_contacts: usize,
    wall_contacts: usize,
    wall_overflow: u64,
    contact_overflow: u64,
    largest_force_difference: f32,
}

fn compare(world: &World, cpu: &Outputs, gpu: &ContactPassOutput) -> Result<Agreement, String> {
    let (s, w) = (world.contact_slots(), world.wall_slots());
    let mut a = Agreement::default();
    for i in 0..cpu.force.len() {
        let (fc, fg) = (cpu.force[i].truncate(), gpu.force[i].truncate());
        if !close(fc, fg, 0.0) {
            return Err(format!("force of {i}: cpu {fc:?} gpu {fg:?}"));
        }
        a.largest_force_difference = a.largest_force_difference.max((fc - fg).length() / fc.length().max(1e-30));
        let (tc, tg) = (cpu.torque[i].truncate(), gpu.torque[i].truncate());
        if !close(tc, tg, 0.0) {
            return Err(format!("torque of {i}: cpu {tc:?} gpu {tg:?}"));
        }
        let c = occupied(&cpu.contacts[i * s..(i + 1) * s], |c| c.partner);
        let g = occupied(&gpu.contacts[i * s..(i + 1) * s], |c| c.partner);
        if c.len() != g.len() {
            return Err(format!("contacts of {i}: cpu {} gpu {}", c.len(), g.len()));
        }
        for (x, y) in c.iter().zip(g) {
            let spring = Vec3::from(x.tangential_spring).length();
            if x.partner != y.partner
                || !close(x.tangential_spring.into(), y.tangential_spring.into(), spring)
                || !close(x.rolling_torque.into(), y.rolling_torque.into(), 0.0)
            {
                return Err(format!("contact {i}-{}: cpu {x:?} gpu {y:?}", x.partner));
            }
        }
        a.particle_contacts += c.len();
        let c = occupied(&cpu.wall_contacts[i * w..(i + 1) * w], |c| c.primitive);
        let g = occupied(&gpu.wall_contacts[i * w..(i + 1) * w], |c| c.primitive);
        if c.len() != g.len() {
            return Err(format!("wall contacts of {i}: cpu {} gpu {}", c.len(), g.len()));
        }
        for (x, y) in c.iter().zip(g) {
            if (x.primitive, x.feature, x.flags) != (y.primitive, y.feature, y.flags)
                || !close(x.force.into(), y.force.into(), 0.0)
                || !close(
                    x.tangential_spring.into(),
                    y.tangential_spring.into(),
                    Vec3::from(x.tangential_spring).length(),
                )
            {
                return Err(format!("wall contact of {i}: cpu {x:?} gpu {y:?}"));
            }
        }
        a.wall_contacts += c.len();
        let (sc, sg) = (&cpu.summaries[i], &gpu.summaries[i]);
        if (sc.contact_overflow, sc.wall_overflow, sc.max_overlap_partner)
            != (sg.contact_overflow, sg.wall_overflow, sg.max_overlap_partner)
        {
            return Err(format!("summary of {i}: cpu {sc:?} gpu {sg:?}"));
        }
        a.wall_overflow += sc.wall_overflow as u64;
        a.contact_overflow += sc.contact_overflow as u64;
    }
    Ok(a)
}

/// The loop passes llvmpipe takes for the batch of contact-pass lanes `lanes` (contacts.wgsl
/// loop by loop: a loop of n iterations n + 1 passes, a skipped one 1, a vector pass counted while
/// any lane is in the loop). Exact for the row lengths, the neighbour scan round by round, the
/// contact laws of the listed neighbours with their history search, the wall candidates and their
/// sorting; the de-duplication, wall history and wall normal-law loops after them
/// are taken at their bound (under 1,000 passes).
fn modelled_passes(world: &World, p: &Particles, cells: &CellLists, lanes: std::ops::Range<usize>) -> u64 {
    let s = world.contact_slots();
    let ws = world.wall_slots();
    let lanes: Vec<usize> = lanes.filter(|&i| i < p.len()).collect();
    let old = |i: usize| occupied(&p.contacts[i * s..(i + 1) * s], |c| c.partner);
    let old_wall = |i: usize| occupied(&p.wall_contacts[i * ws..(i + 1) * ws], |c| c.primitive).len();
    let max_over = |f: &dyn Fn(usize) -> usize| lanes.iter().map(|&i| f(i)).max().unwrap_or(0) as u64;
    let mut passes = max_over(&|i| old(i).len()) + 1 + max_over(&old_wall) + 1;
    // Neighbour scan: per lane the runs of 3 cells in (z, y) order, listed round by round.
    let g = &world.grid;
    let dims = g.dims.map(|d| d as i32);
    let runs: Vec<Vec<(u32, u32)>> = lanes
        .iter()
        .map(|&i| {
            let h = g.cell_coords(p.position[i].truncate());
            let (x_lo, x_hi) = ((h[0] - 1).max(0), (h[0] + 1).min(dims[0] - 1));
            let mut runs = Vec::new();
            for z in (h[2] - 1).max(0)..=(h[2] + 1).min(dims[2] - 1) {
                for y in (h[1] - 1).max(0)..=(h[1] + 1).min(dims[1] - 1) {
                    let first = g.linear_index([x_lo, y, z]) as usize;
                    let last = g.linear_index([x_hi, y, z]) as usize;
                    runs.push((cells.offsets[first], cells.offsets[last + 1]));
                }
            }
            runs
        })
        .collect();
    let reach2 = |i: usize, j: usize, beyond: f32| {
        let (pi, pj) = (p.position[i], p.position[j]);
        let reach = pi.w + pj.w + beyond;
        ((pj.truncate() - pi.truncate()).length_squared(), reach * reach)
    };
    let touching = |i: usize, j: usize| {
        let (d2, r2) = reach2(i, j, 0.0);
        j != i && p.position[j].w > 0.0 && d2 < r2 && d2 != 0.0
    };
    let listed = |i: usize, j: usize| {
        let (d2, r2) = reach2(i, j, world.params.listing_reach);
        j != i && p.position[j].w > 0.0 && d2 < r2
    };
    let search = |i: usize, j: usize| {
        let row = old(i);
        row.iter().position(|c| c.partner == p.id[j]).map_or(row.len() + 1, |k| k + 1) as u64
    };
    // Scan state per lane, as contacts.wgsl keeps it: next run, cursor and end of the current run.
    let capacity = LISTED_NEIGHBOURS as usize;
    let mut state: Vec<(usize, u32, u32)> = vec![(0, 0, 0); lanes.len()];
    let mut done = vec![false; lanes.len()];
    while done.iter().any(|d| !d) {
        passes += 1;
        let mut scan_passes = 0u64;
        let mut lists: Vec<Vec<usize>> = vec![Vec::new(); lanes.len()];
        for (lane, &i) in lanes.iter().enumerate() {
            if done[lane] {
                continue;
            }
            let (next_run, k, k_end) = &mut state[lane];
            let mut steps = 0u64;
            loop {
                steps += 1;
                if *k == *k_end {
                    if *next_run == runs[lane].len() {
                        break;
                    }
                    (*k, *k_end) = runs[lane][*next_run];
                    *next_run += 1;
                    continue;
                }
                if lists[lane].len() == capacity {
                    break;
                }
                let j = cells.items[*k as usize] as usize;
                *k += 1;
                if listed(i, j) {
                    lists[lane].push(j);
                }
            }
            scan_passes = scan_passes.max(steps);
        }
        passes += scan_passes;
        // The contact laws over the lists: per pass the longest history search of the lanes
        // (1 when none searches), and the partner's-share loop (dry: skipped, 1 pass).
        let longest = lists.iter().map(Vec::len).max().unwrap_or(0);
        passes += longest as u64 + 1;
        for c in 0..longest {
            let cost = lanes
                .iter()
                .zip(&lists)
                .filter_map(|(&i, list)| list.get(c).map(|&j| (i, j)))
                .filter(|&(i, j)| touching(i, j))
                .map(|(i, j)| search(i, j))
                .max()
                .unwrap_or(1);
            passes += cost + 1;
        }
        for (lane, list) in lists.iter().enumerate() {
            if !done[lane] && list.len() < capacity {
                done[lane] = true;
            }
        }
    }
    // Wall candidates and their insertion sort (triangles and planes).
    let prims = &world.walls.primitives;
    let walls = &world.walls;
    let lists: Vec<Vec<u32>> = lanes
        .iter()
        .map(|&i| {
            let home = g.cell_index(p.position[i].truncate());
            walls.wall_cells.cell(home).to_vec()
        })
        .collect();
    let q_max = lists.iter().map(|l| l.len()).max().unwrap_or(0);
    passes += q_max as u64 + 1;
    let mut kept: Vec<Vec<(f32, u32, u32)>> = vec![Vec::new(); lanes.len()];
    for q in 0..q_max {
        let mut cost = 1u64;
        for (lane, &i) in lanes.iter().enumerate() {
            let Some(&prim_index) = lists[lane].get(q) else { continue };
            let prim = &prims[prim_index as usize];
            let x = p.position[i].truncate();
            let r = p.position[i].w;
            let (point, feature) = match prim.kind {
                PRIMITIVE_TRIANGLE => {
                    let cp = closest_point_on_triangle(x.into(), prim.a.into(), prim.b.into(), prim.c.into());
                    (Vec3::from(cp.point), cp.feature)
                }
                PRIMITIVE_PLANE => {
                    if (x - Vec3::from(prim.a)).dot(prim.b.into()) <= 0.0 {
                        continue;
                    }
                    let normal = Vec3::from(prim.b);
                    (x - normal * (x - Vec3::from(prim.a)).dot(normal), FEATURE_FACE)
                }
                _ => panic!("the model handles triangles and planes"),
            };
            if point.distance_squared(x) >= r * r {
                continue;
            }
            let cand = (point.distance_squared(x), feature, prim_index);
            let list = &mut kept[lane];
            if list.len() == 16 {
                // `precedes` of contacts.wgsl: (distance², feature, primitive) below the last kept.
                if cand.partial_cmp(&list[15]) != Some(std::cmp::Ordering::Less) {
                    continue;
                }
                list.pop();
            }
            let at = list.iter().position(|c| cand < *c).unwrap_or(list.len());
            cost = cost.max((list.len() - at) as u64 + 1);
            list.insert(at, cand);
        }
        passes += cost;
    }
    let (w, wsl) = (16u64, ws as u64);
    // Liquid bookkeeping: bridge reach over the old wall row, shares of the new row's bridges,
    // liquid of ruptured particle and wall bridges.
    let new_row = |i: usize| p.position.iter().enumerate().filter(|&(j, _)| touching(i, j)).count().min(s);
    let bookkeeping = (max_over(&old_wall) + 1)
        + (max_over(&new_row) + 1)
        + (max_over(&|i| old(i).len()) + 1)
        + (max_over(&old_wall) + 1);
    // Bridges of wall contacts that ended or touch no longer passed on: the old wall row, and for
    // each of its bridges the accepted contacts, twice at most (the one continuing it, an heir).
    let old_wall_bridges = |i: usize| {
        occupied(&p.wall_contacts[i * ws..(i + 1) * ws], |c| c.primitive)
            .iter()
            .filter(|c| c.bridge_volume > 0.0)
            .count()
    };
    let passed_on = (max_over(&old_wall) + 1) + max_over(&old_wall_bridges) * 2 * (wsl + 1);
    passes
        + bookkeeping
        + passed_on
        + (w + 1)
        + w * (w + 1)
        + w * (wsl + 1)
        + (wsl + 1) * 6
        + wsl * (wsl + 1)
        + wsl * ((wsl + 1) + wsl * (wsl + 1))
}

/// The largest `modelled_passes` over all batches, with the batch's first lane.
fn worst_batch(world: &World, p: &Particles, cells: &CellLists, lanes: usize) -> (u64, usize) {
    (0..p.len().div_ceil(lanes))
        .map(|b| (modelled_passes(world, p, cells, b * lanes..(b + 1) * lanes), b * lanes))
        .max()
        .unwrap()
}

// ---------------------------------------------------------------------------------------------
// The worst particle pack

/// A world of particle radii `r` to `ratio × r`, a box of six planes 6 cells wide (cells are one
/// largest diameter), `slots` history slots (`None`: the default from the size ratio).
fn pack_world(ratio: f64, slots: Option<u32>) -> Arc<World> {
    let r = 0.001;
    let side = 6.0 * 2.0 * ratio * r * (1.0 + 1e-5);
    let plane = |point: [f64; 3], normal: [f64; 3]| json!({"name": format!("p{point:?}{normal:?}"), "material": "w", "shape": {"type": "plane", "point": point, "normal": normal}});
    let walls = json!([
        plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        plane([0.0, 0.0, side], [0.0, 0.0, -1.0]),
        plane([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        plane([side, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        plane([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        plane([0.0, side, 0.0], [0.0, -1.0, 0.0]),
    ]);
    let mut case = base_case(hertz_material(5e7, 0.5, 0.4, 0.05), [0.0, 0.0, -9.81], walls, 0.02);
    case["domain"] = json!({"min": [0.0, 0.0, 0.0], "max": [side, side, side]});
    case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 2.0 * r, "max": 2.0 * ratio * r});
    if let Some(s) = slots {
        case["numerics"] = json!({"contact_slots": s});
    }
    let w = world(&case);
    assert_eq!(w.grid.dims, [6, 6, 6]);
    w
}

/// The worst pack for the contact pass: 8 large particles (one batch of lanes, indices 0..8),
/// each at the centre of its own block of 3 × 3 × 3 cells, in a shell of small particles touching
/// it as densely as a greedy placement on the sphere allows, with `fill` every cell packed with
/// small particles (jittered FCC at 1 % overlap), and history rows as full as a valid state allows:
/// the large particles' rows hold `min(slots, touching bound)` entries, the first ones partners
/// that no longer touch and then half of the current partners (found last), so every search
/// walks most of the row; small particles' rows hold their current partners in random order.
fn worst_pack(world: &World, seed: u64, valid_rows: bool, fill: bool) -> Particles {
    let r = world.min_radius;
    let big = world.max_radius;
    let c = world.grid.cell_size;
    let (s, ws) = (world.contact_slots(), world.wall_slots());
    let mut rng = Rng::new(seed);
    fn jitter(rng: &mut Rng, amount: f32) -> Vec3 {
        Vec3::new(rng.range(-1.0, 1.0) as f32, rng.range(-1.0, 1.0) as f32, rng.range(-1.0, 1.0) as f32) * amount
    }
    let centres: Vec<Vec3> = (0..8)
        .map(|k| {
            // Each large particle leans towards another of the 8 rows of cells around its home
            // row, so that the lanes meet most of their partners in different rows.
            let (dy, dz) = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)][k];
            let home = Vec3::new((1 + 3 * (k & 1)) as f32, (1 + 3 * ((k >> 1) & 1)) as f32, (1 + 3 * (k >> 2)) as f32);
            (home + 0.5) * c + Vec3::new(0.0, dy as f32, dz as f32) * (LEAN * c)
        })
        .map(|x| x + jitter(&mut rng, 0.05 * r))
        .collect();
    // Small particles with a sort key: (cell, place in the cell), shells tagged with their block.
    let mut small: Vec<(Vec3, u32, f32, Option<usize>)> = Vec::new();
    // Shells: greedy on a Fibonacci spiral of directions, centres at big + 0.98 r.
    let shell_radius = big + 0.98 * r;
    let mut shells: Vec<Vec<Vec3>> = Vec::new();
    for (b, &x) in centres.iter().enumerate() {
        let mut shell: Vec<Vec3> = Vec::new();
        let m = 20_000;
        for k in 0..m {
            let z = 1.0 - 2.0 * (k as f32 + 0.5) / m as f32;
            let phi = k as f32 * 2.399_963;
            let d = Vec3::new((1.0 - z * z).sqrt() * phi.cos(), (1.0 - z * z).sqrt() * phi.sin(), z);
            let q = x + d * shell_radius;
            if shell.iter().all(|o| o.distance(q) >= 1.97 * r) {
                shell.push(q);
            }
        }
        // In every cell, block b's shell comes after 12 b other particles, so that the 8 large
        // lanes meet their touching partners at different steps of the neighbour loop (the
        // searches of one vector pass overlap, and the budget counts the longest).
        small.extend(shell.iter().map(|&q| (q, world.grid.cell_index(q), 12.0 * b as f32 + 0.5, Some(b))));
        shells.push(shell);
    }
    // Jittered FCC of small particles at 1 % overlap, clear of the walls, the large ones and shells.
    let spacing = 2.0 * r * 0.99;
    let a = spacing * std::f32::consts::SQRT_2;
    let lo = r * 1.02;
    let hi = 6.0 * c - r * 1.02;
    let cells_per_side = ((hi - lo) / a).ceil() as i32;
    let basis = [Vec3::ZERO, Vec3::new(0.5, 0.5, 0.0), Vec3::new(0.5, 0.0, 0.5), Vec3::new(0.0, 0.5, 0.5)];
    let mut in_cell = vec![0u32; world.grid.num_cells()];
    for i in (0..=cells_per_side).filter(|_| fill) {
        for j in 0..=cells_per_side {
            for k in 0..=cells_per_side {
                for b in basis {
                    let q = Vec3::splat(lo)
                        + (Vec3::new(i as f32, j as f32, k as f32) + b) * a
                        + jitter(&mut rng, 0.002 * r);
                    if q.cmplt(Vec3::splat(lo)).any() || q.cmpgt(Vec3::splat(hi)).any() {
                        continue;
                    }
                    let clear = centres.iter().zip(&shells).all(|(&x, shell)| {
                        let d = x.distance(q);
                        d >= big + r * 1.001
                            && (d > shell_radius + 2.0 * r || shell.iter().all(|o| o.distance(q) >= 1.97 * r))
                    });
                    if clear {
                        let cell = world.grid.cell_index(q);
                        small.push((q, cell, in_cell[cell as usize] as f32, None));
                        in_cell[cell as usize] += 1;
                    }
                }
            }
        }
    }
    small.sort_by(|x, y| (x.1, x.2).partial_cmp(&(y.1, y.2)).unwrap());
    let mut positions: Vec<(Vec3, f32)> = centres.iter().map(|&x| (x, big)).collect();
    positions.extend(small.iter().map(|s| (s.0, r)));
    let shell_ids: Vec<Vec<u32>> =
        (0..8).map(|b| (0..small.len()).filter(|&k| small[k].3 == Some(b)).map(|k| (8 + k) as u32).collect()).collect();
    let mut p = Particles::default();
    for (i, &(x, radius)) in positions.iter().enumerate() {
        let v = jitter(&mut rng, 0.05);
        p.push(sphere(x, radius, v), i as u32, s, ws);
        p.angular_velocity[i] = jitter(&mut rng, 2.0).extend(0.0);
    }
    // Current partners from a pass without history, then the rows described above.
    let cells = bin(world, &p);
    let fresh = cpu_pass(world, &p, &cells);
    let bound = loop_budget::max_touching(big as f64, r as f64) as usize;
    for i in 0..p.len() {
        let mut partners: Vec<u32> =
            occupied(&fresh.contacts[i * s..(i + 1) * s], |c| c.partner).iter().map(|c| c.partner).collect();
        for k in (1..partners.len()).rev() {
            partners.swap(k, (rng.next_u64() % (k as u64 + 1)) as usize);
        }
        let row: Vec<u32> = if i < 8 {
            // A valid state holds at most as many as can touch; the control past the budget does not.
            let len = if valid_rows { s.min(bound) } else { s };
            let known = (partners.len() / 2).min(len);
            // Stale partners: the shell of another block, which touches nothing of this one.
            let other = &shell_ids[(i + 1) % 8];
            let stale = (0..len - known).map(|k| other[k % other.len()]);
            stale.chain(partners[..known].iter().copied()).collect()
        } else {
            partners.into_iter().take(s).collect()
        };
        for (k, &partner) in row.iter().enumerate() {
            p.contacts[i * s + k] = ContactSlot {
                tangential_spring: jitter(&mut rng, 2e-6 * r).into(),
                partner,
                rolling_torque: jitter(&mut rng, 1e-9).into(),
                ..ContactSlot::default()
            };
        }
    }
    p
}

/// How far (in cells) the large particles lean from their cell's centre.
const LEAN: f32 = 0.45;

/// The largest size ratio (in steps of 0.05) whose default-slot world the check accepts.
fn largest_accepted_ratio(budget: &LoopBudget) -> f64 {
    let mut best = 1.0;
    for k in 0..100 {
        let ratio = 1.0 + 0.05 * k as f64;
        if contact_pass_bound(&pack_world(ratio, None), budget.lanes).total() <= budget.passes {
            best = ratio;
        }
    }
    best
}

/// Whether the history rows of `world`'s filled worst pack fit one storage binding of
/// `max_binding` bytes: at most 4 small particles per FCC cell of the fill, the 8 large ones and
/// their shells (each at most the touching bound).
fn pack_fits(world: &World, max_binding: u64) -> bool {
    let fcc_cells =
        (6.0 * world.grid.cell_size / (2.0 * world.min_radius * 0.99 * std::f32::consts::SQRT_2)).ceil() + 1.0;
    let touching = loop_budget::max_touching(world.max_radius as f64, world.min_radius as f64);
    let particles = 4 * (fcc_cells as u64).pow(3) + 8 * (touching + 1);
    particles * world.contact_slots() as u64 * std::mem::size_of::<ContactSlot>() as u64 <= max_binding
}

/// The largest size ratio up to `ratio` (in steps of 0.05) whose filled worst pack fits one
/// storage binding of the adapter.
fn largest_runnable_ratio(ctx: &GpuContext, ratio: f64) -> f64 {
    let max_binding = ctx.device.limits().max_storage_buffer_binding_size;
    let mut r = ratio;
    while !pack_fits(&pack_world(r, None), max_binding) {
        r -= 0.05;
    }
    r
}

#[test]
fn contact_pass_on_the_worst_pack_the_check_accepts_matches_the_cpu() {
    let Some(ctx) = gpu_or_skip() else { return };
    let (budget, llvmpipe) = budget_of(&ctx);
    let accepted = largest_accepted_ratio(&budget);
    assert!(loop_budget::check(LLVMPIPE, &pack_world(accepted + 0.05, None)).is_err(), "the next ratio is refused");
    // Past some ratio the pack's history rows outgrow one storage binding before its loops
    // outgrow the budget: the pack runs at the largest ratio that fits.
    let ratio = largest_runnable_ratio(&ctx, accepted);
    let world = pack_world(ratio, None);
    if llvmpipe {
        loop_budget::check(&ctx.info.name, &world).expect("the worst accepted case is accepted");
    }
    let p = worst_pack(&world, 1, true, true);
    let cells = bin(&world, &p);
    let bound = contact_pass_bound(&world, budget.lanes);
    let (worst, lane) = worst_batch(&world, &p, &cells, budget.lanes as usize);
    let most_in_cell = cells.offsets.windows(2).map(|w| w[1] - w[0]).max().unwrap();
    let touching_big = (0..8).map(|i| {
        occupied(&p.contacts[i * world.contact_slots()..(i + 1) * world.contact_slots()], |c| c.partner).len()
    });
    let cpu = cpu_pass(&world, &p, &cells);
    let big_contacts: Vec<usize> = (0..8)
        .map(|i| {
            occupied(&cpu.contacts[i * world.contact_slots()..(i + 1) * world.contact_slots()], |c| c.partner).len()
                + cpu.summaries[i].contact_overflow as usize
        })
        .collect();
    let gpu = gpu_pass(&ctx, &world, &p, &cells);
    let agreement = compare(&world, &cpu, &gpu);
    println!(
        "size ratio {ratio:.2} (the check accepts up to {accepted:.2}, bound {} passes), {} slots, {} particles, up to {most_in_cell} in one cell; \
         large particles touch {big_contacts:?} (bound {}), history rows {:?}; bound {} passes, worst batch (lanes {lane}..) \
         modelled at {worst} passes of {}; {agreement:?}",
        contact_pass_bound(&pack_world(accepted, None), budget.lanes).total(),
        world.contact_slots(),
        p.len(),
        bound.touching,
        touching_big.collect::<Vec<_>>(),
        bound.total(),
        budget.passes
    );
    let agreement = agreement.unwrap();
    assert_eq!(lane, 0, "the batch of the 8 large particles is the worst");
    assert!(worst <= bound.total(), "the bound holds: {worst} > {}", bound.total());
    assert!(worst > bound.total() / 2, "a worst case near the bound: {worst} of {}", bound.total());
    assert!(agreement.particle_contacts > 6 * p.len(), "a dense pack");
}

/// Beyond the budget the comparison fails (so the test above could), and the model of the passes
/// is right: the large particles and their shells (the fill left out, so that long rows fit one
/// binding) with more slots and rows filled with stale partners (longer history searches than a
/// valid state has), just under the budget, agree with the CPU; pushed 15 % past it, they differ
/// on llvmpipe.
#[test]
fn past_the_budget_llvmpipe_differs_from_the_cpu_and_the_check_refuses() {
    let Some(ctx) = gpu_or_skip() else { return };
    let (budget, llvmpipe) = budget_of(&ctx);
    let ratio = largest_accepted_ratio(&budget);
    let refused = loop_budget::check(LLVMPIPE, &pack_world(ratio, Some(1024))).expect_err("1024 slots are refused");
    let text = refused.to_string();
    println!("{text}");
    for needle in
        ["loop passes", "history search", "--backend cpu", "numerics.contact_slots (now 1024)", "size distribution"]
    {
        assert!(text.contains(needle), "{needle}: {text}");
    }
    if !llvmpipe {
        eprintln!("{} has no loop budget: the truncation control runs on llvmpipe only", ctx.info.name);
        return;
    }
    // Slots giving a worst batch just under the budget, and 15 % over it.
    let ratio = largest_runnable_ratio(&ctx, ratio);
    let worst_for = |slots: u32| {
        let world = pack_world(ratio, Some(slots));
        let p = worst_pack(&world, 2, false, false);
        let cells = bin(&world, &p);
        (worst_batch(&world, &p, &cells, budget.lanes as usize).0, world, p, cells)
    };
    let default = pack_world(ratio, None).contact_slots() as u32;
    let (mut lo, mut hi) = (default, 1024);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if worst_for(mid).0 <= budget.passes { lo = mid } else { hi = mid }
    }
    let mut over = hi;
    while worst_for(over).0 < budget.passes * 115 / 100 {
        assert!(over < 1024, "1024 slots should take the pack past the budget");
        over = (over + (over / 10).max(1)).min(1024);
    }
    // Just past the budget (no assertion: the model may be off by a few passes), under it, 15 % over.
    for (slots, expect_agreement) in [(hi, None), (lo, Some(true)), (over, Some(false))] {
        let (worst, world, p, cells) = worst_for(slots);
        let result = compare(&world, &cpu_pass(&world, &p, &cells), &gpu_pass(&ctx, &world, &p, &cells));
        println!("{slots} slots: worst batch modelled at {worst} passes of {}: {result:?}", budget.passes);
        if let Some(expected) = expect_agreement {
            assert_eq!(result.is_ok(), expected, "{slots} slots, {worst} passes: {result:?}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Many triangles in one cell

/// The square [x0, x0 + side]² at z = 0 cut into n × n × 2 triangles, as an ASCII STL whose
/// triangles come farthest from the sphere centre `toward` first.
fn sorted_mesh_stl(n: usize, x0: f64, side: f64, toward: Vec3) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("granflow-budget-mesh-{n}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let h = side / n as f64;
    let mut triangles: Vec<[[f64; 3]; 3]> = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (xa, ya) = (x0 + i as f64 * h, x0 + j as f64 * h);
            let (xb, yb) = (xa + h, ya + h);
            triangles.push([[xa, ya, 0.0], [xb, ya, 0.0], [xb, yb, 0.0]]);
            triangles.push([[xa, ya, 0.0], [xb, yb, 0.0], [xa, yb, 0.0]]);
        }
    }
    // The order the contact pass ranks candidates in: distance², then feature.
    let key = |t: &[[f64; 3]; 3]| {
        let [a, b, c] = t.map(|v| Vec3A::from_array(v.map(|x| x as f32)));
        let cp = closest_point_on_triangle(toward.into(), a, b, c);
        (Vec3::from(cp.point).distance_squared(toward), cp.feature)
    };
    triangles.sort_by(|a, b| key(b).partial_cmp(&key(a)).unwrap());
    let mut text = String::from("solid sorted\n");
    for t in &triangles {
        text.push_str("facet normal 0 0 1\n outer loop\n");
        for v in t {
            text.push_str(&format!("  vertex {} {} {}\n", v[0], v[1], v[2]));
        }
        text.push_str(" endloop\nendfacet\n");
    }
    text.push_str("endsolid sorted\n");
    let path = dir.join("fine.stl");
    std::fs::write(&path, text).unwrap();
    path
}

/// A 0.12 mm square of an STL floor cut into n × n × 2 triangles, all binned to the cells around
/// it, under a 4 mm bead pressed 0.5 % into it over the square's far corner: every triangle is
/// within its contact disc, and as the triangles come nearer in list order each one is inserted
/// in front of the 16 kept, the longest sort. 15 more beads rest in the air around it.
fn mesh_case(n: usize) -> (Arc<World>, Particles) {
    let r = 0.002f32;
    let side = 0.000_12;
    let corner = Vec3::new(0.022 + side as f32, 0.022 + side as f32, r * 0.995);
    let stl = sorted_mesh_stl(n, 0.022, side, corner);
    let walls = json!([{"name": "fine", "material": "w", "shape": {"type": "stl", "file": stl}}]);
    let mut case = base_case(hertz_material(5e7, 0.5, 0.4, 0.05), [0.0, 0.0, -9.81], walls, 0.02);
    case["domain"] = json!({"min": [0.0, 0.0, -0.008], "max": [0.048, 0.048, 0.04]});
    case["particle_sets"][0]["size"] = json!({"type": "constant", "diameter": 2.0 * r});
    let world = world(&case);
    let (s, w) = (world.contact_slots(), world.wall_slots());
    let mut p = Particles::default();
    p.push(sphere(corner, r, Vec3::new(0.05, -0.02, -0.1)), 0, s, w);
    for k in 1..16 {
        let angle = k as f32 * 0.4;
        let x = corner + Vec3::new(angle.cos(), angle.sin(), 1.5) * (2.2 * r) + Vec3::new(0.0, 0.0, 0.001 * k as f32);
        p.push(sphere(x, r, Vec3::new(0.0, 0.0, -0.2)), k, s, w);
    }
    (world, p)
}

#[test]
fn fine_mesh_with_the_most_triangles_per_cell_the_check_accepts_matches_the_cpu() {
    let Some(ctx) = gpu_or_skip() else { return };
    let (budget, llvmpipe) = budget_of(&ctx);
    let accepted = |n: usize| contact_pass_bound(&mesh_case(n).0, budget.lanes).total() <= budget.passes;
    let mut n = 10;
    while accepted(n + 1) {
        n += 1;
    }
    let (world, p) = mesh_case(n);
    if llvmpipe {
        loop_budget::check(&ctx.info.name, &world).expect("accepted");
    }
    let finer = mesh_case(n + 1).0;
    let refused = loop_budget::check(LLVMPIPE, &finer).expect_err("the next finer mesh is refused");
    assert!(refused.to_string().contains("coarser wall mesh"), "{refused}");
    let cells = bin(&world, &p);
    let bound = contact_pass_bound(&world, budget.lanes);
    let (worst, _) = worst_batch(&world, &p, &cells, budget.lanes as usize);
    let cpu = cpu_pass(&world, &p, &cells);
    let gpu = gpu_pass(&ctx, &world, &p, &cells);
    let result = compare(&world, &cpu, &gpu);
    println!(
        "{n} x {n} x 2 triangles in a 0.12 mm square: up to {} wall candidates in a cell; bound {} passes, worst batch \
         modelled at {worst} of {}; the pressed bead touched {} triangles (16 kept); {result:?}",
        bound.wall_candidates,
        bound.total(),
        budget.passes,
        cpu.summaries[0].wall_overflow + 16
    );
    let a = result.unwrap();
    assert_eq!(cpu.summaries[0].wall_overflow as usize + 16, 2 * n * n, "the pressed bead touches every triangle");
    assert!(a.wall_contacts >= 1 && a.wall_overflow == 2 * (n * n) as u64 - 16, "{a:?}");
    assert!(worst <= bound.total() && worst > budget.passes * 7 / 10, "{worst}");
    if llvmpipe {
        // A mesh 30 % finer than accepted runs past the budget, and the comparison sees it.
        let (world, p) = mesh_case(n * 13 / 10);
        let cells = bin(&world, &p);
        let (worst, _) = worst_batch(&world, &p, &cells, budget.lanes as usize);
        let result = compare(&world, &cpu_pass(&world, &p, &cells), &gpu_pass(&ctx, &world, &p, &cells));
        println!("{} x {0} x 2 triangles: worst batch modelled at {worst} passes: {result:?}", n * 13 / 10);
        assert!(worst > budget.passes && result.is_err(), "{worst}: {result:?}");
    }
}
