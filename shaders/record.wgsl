// Accumulates what the recorders need between host read-backs, per particle (deterministic):
// contact work (the four terms of `ContactSummary`, as `StepWork` sums them on the CPU), the
// energy ½ m |v_rel|² of each new wall contact (as `WallImpact::kinetic_energy`), and the extremes
// the CPU checks every step: slot overflows and the deepest overlap with its partner, so that
// nothing between two read-backs goes unseen. The host sums the particles in f64.
// Each impact is also counted in `impact_count` and appended to `impact_log` at the count's slot
// (an atomic, so the slots are the hardware's order; the host sorts the events), with what
// `CpuStepper::report` hands the recorders: velocity relative to the surface, point, normal from
// the centre, mass, particle and primitive. A full log still counts every impact and its energy.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(1) var<storage, read> summaries: array<ContactSummary>;
@group(0) @binding(2) var<storage, read> wall_contacts: array<WallContactSlot>;
@group(0) @binding(3) var<storage, read> velocity: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> primitives: array<WallPrimitive>;
@group(0) @binding(5) var<storage, read_write> work: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> impact_energy: array<f32>;
// Per particle since the last synchronisation: particle and wall slot overflows, the largest
// overlap ratio (f32 bits) and its partner (`ContactSummary::max_overlap_partner`).
@group(0) @binding(7) var<storage, read_write> extremes: array<vec4<u32>>;
@group(0) @binding(8) var<storage, read> position: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read> id: array<u32>;
@group(0) @binding(10) var<storage, read_write> impact_count: array<atomic<u32>>;
@group(0) @binding(11) var<storage, read_write> impact_log: array<ImpactEvent>;
// Raised, and kept until the host uploads again, when a particle is no longer physical as
// `check_blowup` judges it: an overlap beyond BLOWUP_OVERLAP of the smaller radius, or a position
// or velocity not finite. The host watches it without waiting (`GpuStepper::watch_alarm`).
@group(0) @binding(12) var<storage, read_write> alarm: array<atomic<u32>>;

// Neither infinite nor NaN, from the bits (WGSL lets compilers assume floats are finite).
fn all_finite(v: vec4<f32>) -> bool {
    let exponent = vec4<u32>(0x7f800000u);
    return all((bitcast<vec4<u32>>(v) & exponent) != exponent);
}

// glam's `normalize_or_zero`, as the CPU computes the impact normal: d times 1 / |d|, zero when
// that is not finite and positive.
fn normalize_or_zero(d: vec3<f32>) -> vec3<f32> {
    let rcp = 1.0 / sqrt(dot(d, d));
    return select(vec3<f32>(0.0), d * rcp, rcp > 0.0 && rcp < bitcast<f32>(0x7f800000u));
}

@compute @workgroup_size(64)
fn accumulate(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = thread_index(gid, groups);
    if i >= params.num_particles {
        return;
    }
    let s = summaries[i];
    work[i] += vec4<f32>(s.particle_damping, s.particle_sliding, s.wall_damping, s.wall_sliding);
    var e = extremes[i];
    e.x += s.contact_overflow;
    e.y += s.wall_overflow;
    if s.max_overlap_ratio > bitcast<f32>(e.z) {
        e.z = bitcast<u32>(s.max_overlap_ratio);
        e.w = s.max_overlap_partner;
    }
    extremes[i] = e;
    if s.max_overlap_ratio > BLOWUP_OVERLAP || !all_finite(position[i]) || !all_finite(velocity[i]) {
        atomicOr(&alarm[0], 1u);
    }
    let row = i * params.wall_slots;
    for (var k = 0u; k < select(0u, params.wall_slots, s.new_wall_contacts > 0u); k += 1u) {
        let slot = wall_contacts[row + k];
        if slot.primitive == EMPTY_SLOT {
            break;
        }
        if (slot.flags & WALL_NEW_CONTACT) != 0u {
            let prim = primitives[slot.primitive];
            let surface = prim.surface_velocity + cross(prim.angular_velocity, slot.point - prim.a);
            let v = velocity[i].xyz - surface;
            impact_energy[i] += 0.5 * velocity[i].w * dot(v, v);
            let e = atomicAdd(&impact_count[0], 1u);
            if e < arrayLength(&impact_log) {
                let normal = normalize_or_zero(slot.point - position[i].xyz);
                impact_log[e] = ImpactEvent(v, id[i], slot.point, slot.primitive, normal, velocity[i].w, params.step,
                                            array<u32, 3>(0u, 0u, 0u));
            }
        }
    }
}
