// The physical reorder of the particle arrays by cell, twin of `Particles::permute`
// (src/world/particles.rs) as `CpuStepper::reorder` uses it: row k of an array becomes row
// `order[k]` of before, where `order` is the binning's cell lists of the current positions (cells
// in index order, increasing index within a cell, the parked particles last in the parking cell).
// Every array is a run of rows of `words_per_row` 32-bit words (a vec4 is 4, a history row is
// contact_slots × the slot's words); one thread per word gathers it into `gathered`, which the host
// copies back over the array, or which is the other half of a ping-pong pair.

@group(0) @binding(0) var<uniform> params: SimParams;
// x: words per row (y, z, w unused).
@group(0) @binding(1) var<uniform> shape: vec4<u32>;
@group(0) @binding(2) var<storage, read> order: array<u32>;
@group(0) @binding(3) var<storage, read> source: array<u32>;
@group(0) @binding(4) var<storage, read_write> gathered: array<u32>;

@compute @workgroup_size(64)
fn gather_rows(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let t = thread_index(gid, groups);
    let words = shape.x;
    if t >= params.num_particles * words {
        return;
    }
    let row = t / words;
    gathered[t] = source[order[row] * words + (t - row * words)];
}
