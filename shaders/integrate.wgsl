// Velocity Verlet, the twin of `CpuStepper::half_kick` and `drift` (src/cpu/mod.rs):
// half kick v += ½ dt (F/m + g), compensated, ω += ½ dt T/I with I = 2/5 m r², then drift
// x += v dt, compensated.
// A particle whose centre leaves the domain is parked where it left (velocity zeroed, radius
// negated: "removed"); the host removes and counts it at the next synchronisation, as
// `SimState::remove_outflow` does every step on the CPU.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(1) var<storage, read_write> position: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> velocity: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> angular_velocity: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> force: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> torque: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> velocity_residual: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> position_residual: array<vec4<f32>>;

// value + step with compensated summation (`cpu::compensated_add`): Knuth's TwoSum of value and
// step + residual, returning the sum and the new residual, what rounding the sum lost. `one` (the
// sign of dt) keeps the compiler from folding (a + b) - a into b, which would zero the residual.
struct CompensatedSum {
    sum: vec3<f32>,
    residual: vec3<f32>,
}

fn compensated_add(value: vec3<f32>, residual: vec3<f32>, step: vec3<f32>) -> CompensatedSum {
    let one = sign(params.dt);
    let a = value;
    let b = step + residual;
    let sum = a + b;
    let b_kept = sum - a * one;
    let a_kept = sum - b_kept * one;
    return CompensatedSum(sum, (a - a_kept) + (b - b_kept));
}

// The closing kick (after the contact pass) also adopts the free liquid the pass left in force.w.
fn half_kick(i: u32, closing: bool) {
    if position[i].w <= 0.0 {
        return;
    }
    let mass = velocity[i].w;
    let radius = position[i].w;
    let accel = force[i].xyz / mass + params.gravity;
    let v = compensated_add(velocity[i].xyz, velocity_residual[i].xyz, accel * (0.5 * params.dt));
    velocity_residual[i] = vec4<f32>(v.residual, 0.0);
    velocity[i] = vec4<f32>(v.sum, mass);
    let inertia = 0.4 * mass * radius * radius;
    let alpha = torque[i].xyz / inertia;
    angular_velocity[i] = vec4<f32>(angular_velocity[i].xyz + alpha * (0.5 * params.dt),
                                    select(angular_velocity[i].w, force[i].w, closing));
}

// x ← x + v dt with the residual carrying what rounding x loses (`cpu::drift`).
fn drift(i: u32) -> vec3<f32> {
    let x = compensated_add(position[i].xyz, position_residual[i].xyz, velocity[i].xyz * params.dt);
    position_residual[i] = vec4<f32>(x.residual, 0.0);
    return x.sum;
}

@compute @workgroup_size(64)
fn kick_drift(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = thread_index(gid, groups);
    if i >= params.num_particles {
        return;
    }
    half_kick(i, false);
    if position[i].w <= 0.0 {
        return;
    }
    let x = drift(i);
    let inside = all(x >= params.domain_min) && all(x < params.domain_max);
    if inside {
        position[i] = vec4<f32>(x, position[i].w);
    } else {
        position[i] = vec4<f32>(x, -position[i].w);
        velocity[i] = vec4<f32>(vec3<f32>(0.0), velocity[i].w);
        velocity_residual[i] = vec4<f32>(0.0);
        angular_velocity[i] = vec4<f32>(vec3<f32>(0.0), angular_velocity[i].w);
    }
}

@compute @workgroup_size(64)
fn kick(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = thread_index(gid, groups);
    if i >= params.num_particles {
        return;
    }
    half_kick(i, true);
}
