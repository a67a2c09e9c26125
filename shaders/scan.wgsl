// Binning stage 2, the twin of `grid::exclusive_scan`: exclusive prefix sum in place over
// `scan.n` u32 values, reduce-then-scan in several dispatches (no spin-waits or look-back, which
// llvmpipe's loop budget breaks). `scan_blocks` scans each block of SCAN_BLOCK values in workgroup
// memory and writes the block's total to `block_sums`; the host scans the block sums the same way
// (recursively, one level per factor of SCAN_BLOCK), then `add_block_offsets` adds each block's
// scanned offset. Within a block each thread scans SCAN_PER_THREAD consecutive values and one
// thread the SCAN_THREADS thread sums: four barriers in all, where a Hillis-Steele scan of the
// thread sums takes two a doubling (llvmpipe runs a barrier by switching every invocation's
// coroutine: on 4,225 spheres, 11,000 cells, the scan took 1.2 ms of a step against 2.1 ms). An
// invocation loops 4 SCAN_PER_THREAD + SCAN_THREADS = 128 times at most (133 loop passes,
// gpu/loop_budget.rs).
// Block b is workgroup `wid.x + wid.y * groups.x` (2D beyond 65,535 workgroups).

struct ScanParams {
    n: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

const SCAN_THREADS: u32 = 64u;
const SCAN_PER_THREAD: u32 = 16u;
const SCAN_BLOCK: u32 = 1024u; // SCAN_THREADS * SCAN_PER_THREAD

@group(0) @binding(0) var<uniform> scan: ScanParams;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> block_sums: array<u32>;

var<workgroup> tile: array<u32, SCAN_BLOCK>;
var<workgroup> partial: array<u32, SCAN_THREADS>;

@compute @workgroup_size(SCAN_THREADS)
fn scan_blocks(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let block = wid.x + wid.y * groups.x;
    let base = block * SCAN_BLOCK;
    // Coalesced load, zero past the end.
    for (var k = 0u; k < SCAN_PER_THREAD; k++) {
        let idx = base + k * SCAN_THREADS + lid;
        var v = 0u;
        if idx < scan.n {
            v = data[idx];
        }
        tile[k * SCAN_THREADS + lid] = v;
    }
    workgroupBarrier();
    // Each thread scans its SCAN_PER_THREAD consecutive values.
    var sum = 0u;
    for (var k = 0u; k < SCAN_PER_THREAD; k++) {
        let t = lid * SCAN_PER_THREAD + k;
        let v = tile[t];
        tile[t] = sum;
        sum += v;
    }
    // One thread scans the thread sums (exclusive) and writes the block's total.
    partial[lid] = sum;
    workgroupBarrier();
    if lid == 0u {
        var running = 0u;
        for (var t = 0u; t < SCAN_THREADS; t++) {
            let v = partial[t];
            partial[t] = running;
            running += v;
        }
        if base < scan.n {
            block_sums[block] = running;
        }
    }
    workgroupBarrier();
    let before = partial[lid];
    for (var k = 0u; k < SCAN_PER_THREAD; k++) {
        tile[lid * SCAN_PER_THREAD + k] += before;
    }
    workgroupBarrier();
    for (var k = 0u; k < SCAN_PER_THREAD; k++) {
        let idx = base + k * SCAN_THREADS + lid;
        if idx < scan.n {
            data[idx] = tile[k * SCAN_THREADS + lid];
        }
    }
}

// After the block sums were scanned: data[i] += block_sums[block of i].
@compute @workgroup_size(SCAN_THREADS)
fn add_block_offsets(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let block = wid.x + wid.y * groups.x;
    let base = block * SCAN_BLOCK;
    if block == 0u || base >= scan.n {
        return;
    }
    let offset = block_sums[block];
    for (var k = 0u; k < SCAN_PER_THREAD; k++) {
        let idx = base + k * SCAN_THREADS + lid;
        if idx < scan.n {
            data[idx] += offset;
        }
    }
}
