// Binning stage 3, the twin of `grid::scatter`: particle indices into their cell's range of
// `items`, in increasing index within each cell like the CPU's stable scatter.
//
// `scatter` claims slots with atomics (cursor = a copy of the offsets), so the order within a cell
// is whatever the hardware did; `sort_cells` and `rank_large` then restore index order:
// - `sort_cells`, one thread per cell, insertion-sorts cells of k <= SORT_MAX items from `unsorted`
//   into `items`. That costs k outer + k (k + 1) / 2 inner loop iterations at worst, under
//   llvmpipe's budget of 65,535 loop passes (all loops together, shared by the 8 invocations of
//   one SIMD vector, whose loops here run in step; see src/gpu/loop_budget.rs) for k <= 360
//   (measured on lavapipe: reversed cells of 360 items sort right, of 361 they do not);
//   SORT_MAX = 256 keeps half of the budget spare (33,153 passes at worst).
// - `rank_large`, one thread per slot, places each item of a larger cell at its rank (the number of
//   smaller items in its cell): k iterations, correct for k <= RANK_MAX (measured on lavapipe: a
//   cell of about 59,000 items sorts right). It returns at once when sort_cells found no large cell.
// - Cells of more than RANK_MAX items are still grouped correctly but in scatter order, and are
//   counted in status[STATUS_UNSORTED]: the host must treat a non-zero count as an error.
// status: [cells sorted by rank, cells left unsorted, largest cell, 1 + the highest unsorted cell
// (0: none)]; zeroed before.
// `accumulate_status` adds each binning's status into `status_total` (kept between host
// synchronisations, read back with the other summaries): [cell-binnings sorted by rank, cell-
// binnings left unsorted, largest cell, binnings accumulated, 1 + the highest unsorted cell], sums
// saturating at 2^32 - 1.

const SORT_MAX: u32 = 256u;
const RANK_MAX: u32 = 60000u;
const STATUS_RANKED: u32 = 0u;
const STATUS_UNSORTED: u32 = 1u;
const STATUS_MAX_COUNT: u32 = 2u;
const STATUS_UNSORTED_CELL: u32 = 3u;
const TOTAL_RANKED: u32 = 0u;
const TOTAL_UNSORTED: u32 = 1u;
const TOTAL_MAX_COUNT: u32 = 2u;
const TOTAL_BINNINGS: u32 = 3u;
const TOTAL_UNSORTED_CELL: u32 = 4u;

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(1) var<storage, read> cell_of: array<u32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read_write> cursor: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> unsorted: array<u32>;
@group(0) @binding(5) var<storage, read_write> items: array<u32>;
@group(0) @binding(6) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read_write> status_total: array<u32>;

// The grid's cells and the parking cell of particles that left the domain (bin_count.wgsl).
fn num_bins() -> u32 {
    return params.grid_dims.x * params.grid_dims.y * params.grid_dims.z + 1u;
}

@compute @workgroup_size(64)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = thread_index(gid, groups);
    if i >= params.num_particles {
        return;
    }
    let slot = atomicAdd(&cursor[cell_of[i]], 1u);
    unsorted[slot] = i;
}

@compute @workgroup_size(64)
fn sort_cells(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = thread_index(gid, groups);
    if c >= num_bins() {
        return;
    }
    let start = offsets[c];
    let k = offsets[c + 1u] - start;
    if k == 0u {
        return;
    }
    atomicMax(&status[STATUS_MAX_COUNT], k);
    if k > SORT_MAX {
        atomicAdd(&status[select(STATUS_RANKED, STATUS_UNSORTED, k > RANK_MAX)], 1u);
        if k > RANK_MAX {
            atomicMax(&status[STATUS_UNSORTED_CELL], c + 1u);
        }
        return;
    }
    for (var t = 0u; t < k; t++) {
        let v = unsorted[start + t];
        var j = t;
        loop {
            if j == 0u {
                break;
            }
            let w = items[start + j - 1u];
            if w < v {
                break;
            }
            items[start + j] = w;
            j -= 1u;
        }
        items[start + j] = v;
    }
}

@compute @workgroup_size(64)
fn rank_large(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = thread_index(gid, groups);
    // Nothing to do in the usual case of no large cell (one word, the same for all threads).
    if s >= params.num_particles || atomicLoad(&status[STATUS_RANKED]) + atomicLoad(&status[STATUS_UNSORTED]) == 0u {
        return;
    }
    let v = unsorted[s];
    let c = cell_of[v];
    let start = offsets[c];
    let end = offsets[c + 1u];
    let k = end - start;
    if k <= SORT_MAX {
        return;
    }
    if k > RANK_MAX {
        items[s] = v;
        return;
    }
    var rank = 0u;
    for (var t = start; t < end; t++) {
        rank += select(0u, 1u, unsorted[t] < v);
    }
    items[start + rank] = v;
}

fn saturating_add(a: u32, b: u32) -> u32 {
    let sum = a + b;
    return select(sum, 0xffffffffu, sum < a);
}

// One thread, after `sort_cells` and `rank_large` of the same binning.
@compute @workgroup_size(1)
fn accumulate_status() {
    let ranked = atomicLoad(&status[STATUS_RANKED]);
    let unsorted = atomicLoad(&status[STATUS_UNSORTED]);
    status_total[TOTAL_RANKED] = saturating_add(status_total[TOTAL_RANKED], ranked);
    status_total[TOTAL_UNSORTED] = saturating_add(status_total[TOTAL_UNSORTED], unsorted);
    status_total[TOTAL_MAX_COUNT] = max(status_total[TOTAL_MAX_COUNT], atomicLoad(&status[STATUS_MAX_COUNT]));
    status_total[TOTAL_BINNINGS] = saturating_add(status_total[TOTAL_BINNINGS], 1u);
    status_total[TOTAL_UNSORTED_CELL] = max(status_total[TOTAL_UNSORTED_CELL],
                                            atomicLoad(&status[STATUS_UNSORTED_CELL]));
}
