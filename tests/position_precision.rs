//! Precision of positions far from the origin and of velocities at short time steps (physics.md,
//! section 8). Centres are f32, and
//! 4 m from the origin f32 resolves 4.8e-7 m: a drift step below half of that was rounded away,
//! and overlaps came in steps of 2.4e-7 m at 3 m. The drift now carries what rounding loses
//! (compensated summation) and the contacts are measured from the full centres, so a slow sphere
//! moves as far as v t says and a resting one sinks to its static overlap m g / k_n, resolved to a
//! unit in the last place of the centre-to-contact distance (r against a wall, 2r between two
//! spheres) instead of the coordinate's. Velocities are f32 too, and the kicks are compensated
//! the same way. On the CPU and on the GPU, which must agree to the bit.

mod support;

use glam::Vec3;
use granflow::gpu::stepper::GpuStepper;
use granflow::record::Totals;
use granflow::stepper::{SimState, Stepper};
use granflow::world::World;
use granflow::world::particles::NewParticle;
use serde_json::{Value, json};
use std::sync::Arc;
use support::*;

const RADIUS: f32 = 0.005;
/// Linear stiffness [N/m] under which a sphere of RADIUS (density 2500) rests 6.0e-8 m deep in
/// a wall, a quarter of the 2.4e-7 m f32 resolves 3 m from the origin.
const STIFFNESS: f64 = 2.14e5;

/// A case whose domain, 4 cm wide, reaches from the origin to `far` (4.2 m along x or 3.2 m
/// along z): its centre is nearer the origin than its diagonal, so it is simulated in the case's
/// own coordinates (not moved to its centre, `world::internal_origin`), with the far
/// coordinates' coarse resolution.
fn far_case(far: [f64; 3], gravity: [f64; 3], walls: Value) -> Value {
    let mut case = base_case(linear_material(STIFFNESS, 0.3, 0.5, 0.0), gravity, walls, 0.02);
    case["domain"] = json!({"min": [-0.02, -0.02, -0.02], "max": far});
    case
}

fn state(world: &World, particles: &[NewParticle]) -> SimState {
    let mut state = SimState::default();
    for (i, p) in particles.iter().enumerate() {
        state.particles.push(*p, i as u32, world.contact_slots(), world.wall_slots());
    }
    state.next_id = particles.len() as u32;
    state
}

/// Steps `stepper` `n` times, calling `each` after every step; returns the wall impacts.
fn run(stepper: &mut dyn Stepper, n: usize, mut each: impl FnMut(&mut dyn Stepper)) -> u64 {
    let mut totals = Totals::default();
    for _ in 0..n {
        stepper.step(&mut totals).expect("no blow-up");
        each(stepper);
    }
    totals.impacts
}

/// The CPU stepper and, where there is an adapter, the GPU stepper, on the same start.
fn steppers(world: &Arc<World>, particles: &[NewParticle]) -> Vec<(&'static str, Box<dyn Stepper>)> {
    let mut all: Vec<(&'static str, Box<dyn Stepper>)> =
        vec![("cpu", Box::new(granflow::cpu::CpuStepper::new(world.clone(), state(world, particles), 1)))];
    if let Some(ctx) = gpu_or_skip() {
        all.push(("gpu", Box::new(GpuStepper::new(ctx, world.clone(), state(world, particles)).unwrap())));
    }
    all
}

/// A free sphere at x = 4 m moving at 5 mm/s, 1.7e-8 m a step where f32 resolves 4.8e-7 m there:
/// after 5,000 steps it has moved v t (8.7e-5 m) within 1e-6 of it (measured 1.7e-7), where it
/// used to stand still.
#[test]
fn slow_drift_far_from_the_origin_is_not_lost() {
    let world = world(&far_case([4.2, 0.02, 0.02], [0.0; 3], json!([])));
    let (x0, v) = (Vec3::new(4.0, 0.0, 0.0), Vec3::new(0.005, 0.0, 0.0));
    assert!(v.x * world.params.dt < 0.1 * (4.0f32.next_up() - 4.0), "each step is below the resolution");
    let steps = 5_000;
    let mut ends = Vec::new();
    for (name, mut stepper) in steppers(&world, &[sphere(x0, RADIUS, v)]) {
        run(stepper.as_mut(), steps, |_| {});
        let s = stepper.state();
        let moved = centre(s, 0).x - x0.x as f64;
        let expected = steps as f64 * (v.x * world.params.dt) as f64;
        println!("{name}: moved {moved:.9e} m, v t = {expected:.9e} m ({:+.2e})", moved / expected - 1.0);
        assert!(rel(moved, expected) < 1e-6, "{name}: moved {moved:e} m, v t = {expected:e} m");
        ends.push((s.particles.position.clone(), s.particles.position_residual.clone()));
    }
    assert!(ends.windows(2).all(|w| w[0] == w[1]), "the GPU's centre and residual equal the CPU's");
}

/// A sphere resting on a plane at z = 3 m, and one resting on it: the bottom one rests 2 m g / k
/// deep in the plane (1.2e-7 m, half the 2.4e-7 m f32 resolves at 3 m), the top one m g / k
/// (6.0e-8 m) in the bottom one. Averaged over 2,000 steps after settling, each overlap is its
/// static value within a unit in the last place of its centre-to-contact distance (4.7e-10 m
/// against the plane, 9.3e-10 m between the spheres: 0.4 % and 1.6 %; measured −0.085 % and
/// +0.106 %), the plane carries the weight of both within 1e-4, and the bottom sphere's contact
/// with the plane never breaks (no impact after the first). Before, overlaps came in whole
/// 2.4e-7 m steps; compensating the drift alone, with contacts still between the f32 centres,
/// made resting spheres flicker in and out of contact.
#[test]
fn spheres_resting_far_from_the_origin_sink_to_their_static_overlaps() {
    let floor = json!([{"name": "floor", "material": "w",
                         "shape": {"type": "plane", "point": [0, 0, 3.0], "normal": [0, 0, 1]}}]);
    let world = world(&far_case([0.02, 0.02, 3.2], [0.0, 0.0, -9.81], floor));
    let at = |z: f32| sphere(Vec3::new(0.0, 0.0, z), RADIUS, Vec3::ZERO);
    let spheres = [at(3.0 + RADIUS), at(3.0 + 3.0 * RADIUS)];
    let weight = spheres[0].mass as f64 * 9.81;
    let (settle, average) = (2_000, 2_000);
    let mut ends = Vec::new();
    for (name, mut stepper) in steppers(&world, &spheres) {
        let first_impacts = run(stepper.as_mut(), settle, |_| {});
        let (mut wall, mut pair, mut force) = (0.0, 0.0, 0.0);
        let later_impacts = run(stepper.as_mut(), average, |s| {
            force += -s.wall_forces()[0].z as f64 / average as f64;
            let (bottom, top) = (centre(s.state(), 0), centre(s.state(), 1));
            wall += (3.0 + RADIUS as f64 - bottom.z) / average as f64;
            pair += (2.0 * RADIUS as f64 - (top.z - bottom.z)) / average as f64;
        });
        let (wall_static, pair_static) = (2.0 * weight / STIFFNESS, weight / STIFFNESS);
        let ulp = |d: f32| (d.next_up() - d) as f64;
        println!(
            "{name}: in the plane {wall:.5e} m (static {wall_static:.5e}, {:+.3} %), between the spheres {pair:.5e} m \
             (static {pair_static:.5e}, {:+.3} %), plane force {force:.6e} N (weights {:.6e})",
            100.0 * (wall / wall_static - 1.0),
            100.0 * (pair / pair_static - 1.0),
            2.0 * weight
        );
        assert!((wall - wall_static).abs() <= ulp(RADIUS), "{name}: in the plane {wall:e} m");
        assert!((pair - pair_static).abs() <= ulp(2.0 * RADIUS), "{name}: between the spheres {pair:e} m");
        assert!(rel(force, 2.0 * weight) < 1e-4, "{name}: the plane carries {force} N");
        // The GPU reports impacts when it next synchronises, so the count is over both windows.
        assert_eq!(first_impacts + later_impacts, 1, "{name}: wall impacts (the touch-down only)");
        let s = stepper.state();
        ends.push((s.particles.position.clone(), s.particles.position_residual.clone()));
    }
    assert!(ends.windows(2).all(|w| w[0] == w[1]), "the GPU's centres and residuals equal the CPU's");
}

/// A bead falling at 5 m/s with dt = 0.2 µs: a half kick of gravity, 9.81e-7 m/s, is 2.06 units
/// in the last place of its speed (4.77e-7 m/s), and rounded to 2 every kick it gained 2.8 % too
/// little speed (5.4e-4 m/s in 10,000 steps; one bead fell 1.26 % slow after 0.1 s). Compensated,
/// velocity plus residual is the sum of the kicks within 1e-8 m/s, and the centre follows
/// x0 + v0 t + g t²/2 (exact for velocity Verlet under a constant force) within 1e-9 m.
#[test]
fn free_fall_gains_every_kick_at_a_short_time_step() {
    let mut case = base_case(linear_material(STIFFNESS, 0.3, 0.5, 0.0), [0.0, 0.0, -9.81], json!([]), 0.02);
    case["time"]["time_step"] = json!(2e-7);
    let world = world(&case);
    let dt = world.params.dt;
    let half_kick = world.params.gravity[2] * (0.5 * dt);
    let (z0, v0) = (0.05f32, -5.0f32);
    assert!(half_kick.abs() < 2.1 * (5.0f32.next_up() - 5.0), "each kick is a few units of the speed");
    let steps = 10_000;
    let mut ends = Vec::new();
    for (name, mut stepper) in steppers(&world, &[sphere(Vec3::new(0.0, 0.0, z0), RADIUS, Vec3::Z * v0)]) {
        run(stepper.as_mut(), steps, |_| {});
        let s = stepper.state();
        let p = &s.particles;
        let speed = p.velocity[0].z as f64 + p.velocity_residual[0].z as f64;
        let expected = v0 as f64 + 2.0 * steps as f64 * half_kick as f64;
        let t = steps as f64 * dt as f64;
        let fallen = centre(s, 0).z - z0 as f64;
        let expected_fall = v0 as f64 * t + half_kick as f64 / dt as f64 * t * t;
        println!(
            "{name}: v = {speed:.10} m/s, sum of the kicks {expected:.10} m/s ({:+.2e}); fell {fallen:.10e} m, \
             kinematics {expected_fall:.10e} m ({:+.2e} m)",
            speed - expected,
            fallen - expected_fall
        );
        assert!((speed - expected).abs() < 1e-8, "{name}: v = {speed} m/s, the kicks sum to {expected} m/s");
        assert!((fallen - expected_fall).abs() < 1e-9, "{name}: fell {fallen} m, kinematics {expected_fall} m");
        ends.push((p.position.clone(), p.position_residual.clone(), p.velocity.clone(), p.velocity_residual.clone()));
    }
    assert!(ends.windows(2).all(|w| w[0] == w[1]), "the GPU's centre, velocity and residuals equal the CPU's");
}

/// A 15 mm lump of the quick-start chute's stiffness (linear k_n = 10⁷ N/m) sliding frictionless
/// over a wall, touching it at `start` where its surface faces along `normal`: started pressed on
/// it at its static overlap under its weight's share along the normal (gravity −z), settled for
/// 2,000 steps, in which the GPU must end in the CPU's state, then slid on by the CPU for 18,000
/// steps. Over those the normal force must stay within 25 % of that share and average it within
/// 10⁻³, and the lump must slide more than 5 mm along `along`; the figures are printed under
/// `label`.
fn slide_a_stiff_lump(
    label: &str,
    wall: Value,
    domain: Value,
    start: glam::DVec3,
    normal: glam::DVec3,
    velocity: Vec3,
    along: glam::DVec3,
) {
    let (r, stiffness) = (0.015f32, 1e7);
    let pressing_fraction = normal.z;
    let mut case = base_case(linear_material(stiffness, 0.5, 0.0, 0.0), [0.0, 0.0, -9.81], wall, 0.02);
    case["domain"] = domain;
    case["particle_sets"][0]["size"]["diameter"] = json!(2.0 * r);
    let world = world(&case);
    let lump = sphere(Vec3::ZERO, r, velocity);
    let pressing = lump.mass as f64 * 9.81 * pressing_fraction;
    let centre_at = start + normal * (r as f64 - pressing / stiffness);
    let lump = NewParticle { position: centre_at.as_vec3(), ..lump };
    let mut ends = Vec::new();
    let mut all = steppers(&world, &[lump]);
    for (_, stepper) in &mut all {
        run(stepper.as_mut(), 2_000, |_| {});
        let s = stepper.state();
        ends.push((s.particles.position.clone(), s.particles.position_residual.clone()));
    }
    assert!(ends.windows(2).all(|w| w[0] == w[1]), "the GPU's centre and residual equal the CPU's");
    let cpu = all[0].1.as_mut();
    let (mut worst, mut mean) = (0.0f64, 0.0f64);
    run(cpu, 18_000, |s| {
        let force = -s.wall_forces()[0].as_dvec3().dot(normal) / pressing;
        worst = worst.max((force - 1.0).abs());
        mean += force / 18_000.0;
    });
    let (mean, slid) = (mean - 1.0, (centre(cpu.state(), 0) - centre_at).dot(along));
    println!("{label}: normal force within {worst:.3e} of its weight's share, mean {mean:+.2e}; slid {slid:.4} m");
    assert!(worst < 0.25, "{label}: the normal force strayed {worst:.3e} from the weight's share");
    assert!(mean.abs() < 1e-3, "{label}: mean normal force off by {mean} of the weight's share");
    assert!(slid > 5e-3, "{label}: slid only {slid} m");
}

/// The lump slides down a plate tilted by 30°, 2 m square (`slide_a_stiff_lump`): as two triangles;
/// as the same two turned by 45°, so that it slides down the diagonal they share (an edge
/// contact of both); and as an infinite plane through the plate's corner, 1.4 m away. It rests
/// 3.1×10⁻⁸ m deep (m g cos α / k_n). Faces and edges are met from their surface about the
/// lump's grid cell (`CellSurface`), so the overlap is resolved as lengths of the cell's size
/// are (cells of 3.125 cm: lengths below that resolve to 1.9–3.7×10⁻⁹ m, 6–12 % of the overlap,
/// and the distance takes a few such roundings): over 18,000 steps the normal force stays within
/// 25 % of m g cos α (measured 8.4 %, 8.6 % and 10.6 %) and averages it within 10⁻³ (measured
/// 1.5×10⁻⁵ at most). Before, the face was solved from the vertices moved to the centre, and the
/// plane from its point moved there, each bringing the rounding of its distance (about 10⁻⁷ m,
/// three times the overlap), changing as the lump moved: the force strayed up to 2.0 and 2.6
/// times m g cos α from it (this test on the code before the cell surfaces), and down the shared
/// edge, its points interpolated between the moved vertices a metre away, up to 1.86 times
/// (`29cff19`).
#[test]
fn a_stiff_sphere_sliding_on_a_plate_metres_wide_keeps_its_overlap() {
    let alpha = 30f64.to_radians();
    let start = glam::DVec3::new(0.7, 0.3, 0.4);
    let (along, across) = (glam::DVec3::new(alpha.cos(), 0.0, alpha.sin()), glam::DVec3::Y);
    let normal = along.cross(across);
    let corner = start - along - across;
    let plate = parallelogram_triangles(corner.into(), (2.0 * along).into(), (2.0 * across).into(), 1);
    // The same plate turned by 45° about its normal: its two triangles share the diagonal from
    // start − along to start + along, down which the lump slides.
    let turned = parallelogram_triangles((start - along).into(), (along - across).into(), (along + across).into(), 1);
    let walls = [
        (
            "two triangles",
            json!([{"name": "plate", "material": "w", "shape": {"type": "stl", "file": mesh_stl("plate", &plate)}}]),
        ),
        (
            "two triangles, down their shared edge",
            json!([{"name": "plate", "material": "w", "shape": {"type": "stl", "file": mesh_stl("turned", &turned)}}]),
        ),
        (
            "a plane through the corner",
            json!([{"name": "plate", "material": "w",
                    "shape": {"type": "plane", "point": corner.to_array(), "normal": normal.to_array()}}]),
        ),
    ];
    let domain = json!({"min": [0.0, 0.0, 0.0], "max": [0.9, 0.5, 0.6]});
    for (label, wall) in walls {
        slide_a_stiff_lump(label, wall, domain.clone(), start, normal, Vec3::ZERO, -along);
    }
}

/// The lump slides down the end disc of a roll of R = 0.5 m, its axis tilted by 30° (so the disc
/// is), starting 0.25 m from the disc's centre. Its distance from the disc's plane is taken from the
/// roll's ends as held about its cell (`CellSurface::from_start`, `from_end`), so over 18,000
/// steps the normal force stays within 25 % of m g cos 30° (measured 12.7 %) and averages it
/// within 10⁻³ (measured −6.3×10⁻⁷); the GPU ends the 2,000 settling steps in the CPU's state.
/// Before, the disc was met from the axis' ends moved to the centre, bringing the rounding of
/// their distance from it (the disc's centre 0.25 m away, the other end farther), and the force
/// strayed up to 2.11 times m g cos 30° (this test on `29cff19`, before the ends were held about
/// the cell).
#[test]
fn a_stiff_sphere_sliding_on_the_end_disc_of_a_wide_roll_keeps_its_overlap() {
    let tilt = 30f64.to_radians();
    let axis = glam::DVec3::new(tilt.sin(), 0.0, tilt.cos());
    let end = glam::DVec3::new(0.45, 0.05, 0.3);
    let start = end + glam::DVec3::new(0.0, 0.25, 0.0);
    let roll = json!([{"name": "roll", "material": "w", "shape": {"type": "cylinder",
        "axis_start": (end - 0.4 * axis).to_array(), "axis_end": end.to_array(), "radius": 0.5, "contact": "outside"}}]);
    let domain = json!({"min": [0.0, 0.0, 0.0], "max": [0.9, 0.5, 0.6]});
    // Down the disc's slope, across the axis.
    let down = glam::DVec3::new(tilt.cos(), 0.0, -tilt.sin());
    slide_a_stiff_lump("end disc", roll, domain, start, axis, Vec3::ZERO, down);
}

/// The lump slides at 0.1 m/s along the bottom of a drum of R = 0.5 m (axis along y), where it
/// rests m g / k_n = 3.5×10⁻⁸ m deep. Its distance from the axis is taken from the drum's surface
/// about its cell (`CellSurface`: ρ² − R² from the anchor's, computed in f64, plus terms of R
/// times lengths of the cell's size), so over 18,000 steps the normal force stays within 25 % of
/// m g (measured 2.2 %) and averages it within 10⁻³ (measured 2.7×10⁻⁶). Before, the distance
/// from the axis was an f32 length of R's size, whose unit in the last place at 0.485 m
/// (3.0×10⁻⁸ m) is about the overlap, and its rounding changed as the lump moved: the force strayed up to
/// 0.64 m g from it (this test on the code with only faces and planes held about the cell).
#[test]
fn a_stiff_sphere_sliding_in_a_drum_of_half_a_metre_keeps_its_overlap() {
    let drum = json!([{"name": "drum", "material": "w", "shape": {"type": "cylinder", "axis_start": [0.5, -0.5, 0.6],
        "axis_end": [0.5, 1.0, 0.6], "radius": 0.5, "contact": "inside"}}]);
    let domain = json!({"min": [0.4, 0.0, 0.05], "max": [0.6, 0.3, 0.6]});
    let (start, velocity) = (glam::DVec3::new(0.5, 0.05, 0.1), Vec3::new(0.0, 0.1, 0.0));
    slide_a_stiff_lump("drum", drum, domain, start, glam::DVec3::Z, velocity, glam::DVec3::Y);
}

/// The lump slides at 0.1 m/s along the ridge of a roof: two triangles 1.7 m long, falling away
/// at 30° on either side of the edge they share (level, at 30° to y), an edge contact of both
/// whose point lies 30° off their faces' normals, so the part within the face's plane counts.
/// Two roofs: eaves 1 m from the ridge, so that the ridge is each triangle's longest edge, and
/// 2 m, so that it is one of the two edges at the largest angle (between them the three labellings
/// of an edge in `closest_point_on_triangle`, on the GPU too). That part is taken from the edge's line as held
/// about the cell (`CellSurface::edge_offsets`), so over 18,000 steps the normal force stays
/// within 25 % of m g (measured 5.7 % and 5.4 %) and averages it within 10⁻³ (measured 5.2×10⁻⁶
/// at most); the GPU ends the 2,000 settling steps in the CPU's state. With that part solved from
/// the vertices moved to the centre, bringing the rounding of their distance (the far vertices a
/// metre away), the force strayed up to 0.55 m g on the first roof (this test on `b40ade1`).
#[test]
fn a_stiff_sphere_sliding_along_the_ridge_of_wide_triangles_keeps_its_overlap() {
    // The ridge runs level at 30° to y through the start, the faces fall away from it.
    let start = glam::DVec3::new(0.45, 0.2, 0.3);
    let along = glam::DVec3::new(0.5, 3f64.sqrt() / 2.0, 0.0);
    let across = along.cross(glam::DVec3::Z);
    let fall = 30f64.to_radians();
    let (a, b) = (start - 0.9 * along, start + 0.8 * along);
    for width in [1.0, 2.0] {
        let eave = |side: f64| start + 0.1 * along + width * (side * fall.cos() * across - fall.sin() * glam::DVec3::Z);
        // Each triangle faces up.
        let facing_up = |[a, b, c]: [glam::DVec3; 3]| if (b - a).cross(c - a).z > 0.0 { [a, b, c] } else { [a, c, b] };
        let roof = [[a, b, eave(1.0)], [a, b, eave(-1.0)]].map(|t| facing_up(t).map(|v| v.to_array()));
        let wall =
            json!([{"name": "roof", "material": "w", "shape": {"type": "stl", "file": mesh_stl("roof", &roof)}}]);
        let domain = json!({"min": [0.0, 0.0, 0.0], "max": [0.9, 0.5, 0.6]});
        let velocity = (0.1 * along).as_vec3();
        let label = format!("ridge, eaves {width} m away");
        slide_a_stiff_lump(&label, wall, domain, start, glam::DVec3::Z, velocity, along);
    }
}
