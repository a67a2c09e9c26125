// The particles an inflow must not overlap, twin of the filter in `OverlapIndex::from_positions`
// (src/world/inflow.rs): the centre and radius of every particle still in the domain whose centre
// lies in `region` (a box a little larger than the host's exact one, which the host applies), so
// the host can place what the inflows owe without reading every particle back. The order of
// `found` is the hardware's; the overlap test does not depend on it.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(1) var<uniform> region: InflowRegion;
@group(0) @binding(2) var<storage, read> position: array<vec4<f32>>;
// [0]: how many particles were found (also beyond `found`'s length: then the host reads them all).
@group(0) @binding(3) var<storage, read_write> found_count: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> found: array<vec4<f32>>;

@compute @workgroup_size(64)
fn particles_in_region(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = thread_index(gid, groups);
    if i >= params.num_particles {
        return;
    }
    let p = position[i];
    if p.w <= 0.0 || any(p.xyz < region.lo) || any(p.xyz > region.hi) {
        return;
    }
    let k = atomicAdd(&found_count[0], 1u);
    if k < arrayLength(&found) {
        found[k] = p;
    }
}
