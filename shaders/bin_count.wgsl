// Binning stage 1, the twin of `GridSpec::cell_index` + `grid::count_per_cell` (src/grid/mod.rs):
// the cell of every particle (x fastest, clamped into the grid) and the number of particles per
// cell. `counts` has num_cells + 2 entries and is zeroed before (the last one stays 0 for the scan,
// which puts the total there).
//
// A particle that left the domain (radius negated by integrate.wgsl, removed by the host at the
// next synchronisation; the CPU removes it at once) goes to the parking cell, index num_cells,
// which no neighbour search visits: it costs the contact pass nothing, and the cell lists still
// order every particle, so the reorder (reorder.wgsl) moves the parked ones too, to the end.
//
// The cell coordinate is computed exactly, as the CPU's IEEE division would (grid_cells.wgsl,
// prepended with this file).

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(1) var<storage, read> position: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> cell_of: array<u32>;
@group(0) @binding(3) var<storage, read_write> counts: array<atomic<u32>>;

@compute @workgroup_size(64)
fn count_cells(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = thread_index(gid, groups);
    if i >= params.num_particles {
        return;
    }
    let d = position[i].xyz - params.grid_origin;
    let s = params.cell_size;
    let dims = params.grid_dims;
    let x = cell_coord(d.x, s, dims.x);
    let y = cell_coord(d.y, s, dims.y);
    let z = cell_coord(d.z, s, dims.z);
    let cell = select(x + dims.x * (y + dims.y * z), dims.x * dims.y * dims.z, position[i].w <= 0.0);
    cell_of[i] = cell;
    atomicAdd(&counts[cell], 1u);
}
