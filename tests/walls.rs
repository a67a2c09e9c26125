//! Wall contacts: a flat mesh of many triangles acts exactly as one plane (no double counting at
//! shared edges and vertices, no new impact or lost spring where a sphere crosses from one
//! triangle to the next), a convex ridge or apex is one contact and a concave groove two, a
//! sphere sliding across a shallow concave fold keeps its energy, spheres rocking, rolling and
//! sliding in CAD-tessellated troughs and leaving the top of a roll (analytic, tessellated or a
//! doubly curved mesh) move as rigid-body theory says, a sphere on two close bars
//! touches both in full, two rolls joined end to end act as one, a belt brings a resting particle
//! to belt speed, a rotating drum carries a particle at its surface speed, a roll turning at some
//! rpm spins a sphere on it up to rolling, and impacts on rolls and on drums from both sides follow
//! Hertz with the curved surface's contact radius on the sphere's side, on their rims with the
//! rim's, and on a roll's end disc with the sphere's; spheres grazing a drum over its end and a roll over its
//! rim keep their energy.

mod support;

use glam::Vec3;
use granflow::stepper::Stepper;
use serde_json::json;
use support::*;

const RADIUS: f32 = 0.005;

/// Force and torque on a sphere pressed 3 % of its radius into the floor (z = 0) at (x, y), moving
/// at `velocity`, and the wall contacts it holds.
fn pressed(law: Law, walls: serde_json::Value, x: f32, y: f32, velocity: Vec3) -> (Vec3, Vec3, usize) {
    let world = world(&base_case(law.material(0.5, 0.4, 0.05), [0.0; 3], walls, 0.02));
    let p = sphere(Vec3::new(x, y, 0.97 * RADIUS), RADIUS, velocity);
    let mut s = stepper(&world, &[p], 1);
    step(&mut s, 3);
    let st = s.state();
    let contacts = st.particles.wall_contacts.iter().filter(|c| c.primitive != u32::MAX).count();
    (st.particles.force[0].truncate(), st.particles.torque[0].truncate(), contacts)
}

/// On the GPU (lavapipe in CI; skipped without an adapter), `steps` steps of the one sphere
/// `start` in `world` end in the CPU's state: the centres within 10⁻⁸ m and the velocities within
/// 10⁻⁶ of `speed`. Returns the CPU's centre, or None where the check was skipped.
fn assert_gpu_follows_cpu(
    world: &std::sync::Arc<granflow::world::World>,
    start: granflow::world::particles::NewParticle,
    steps: usize,
    label: &str,
    speed: f32,
) -> Option<Vec3> {
    let ctx = gpu_or_skip()?;
    let mut cpu = stepper(world, &[start], 1);
    step(&mut cpu, steps);
    let initial = stepper(world, &[start], 1).state().clone();
    let mut gpu = granflow::gpu::stepper::GpuStepper::new(ctx, world.clone(), initial).expect("the GPU takes the case");
    let mut totals = granflow::record::Totals::default();
    for _ in 0..steps {
        gpu.step(&mut totals).expect("no blow-up");
    }
    let (on_gpu, on_cpu) = (&gpu.state().particles, &cpu.state().particles);
    let (x_gpu, x_cpu) = (on_gpu.position[0].truncate(), on_cpu.position[0].truncate());
    let (v_gpu, v_cpu) = (on_gpu.velocity[0].truncate(), on_cpu.velocity[0].truncate());
    println!("{label} after {steps} steps: GPU x {x_gpu}, v {v_gpu}; CPU x {x_cpu}, v {v_cpu}");
    assert!(
        (x_gpu - x_cpu).length() < 1e-8 && (v_gpu - v_cpu).length() < 1e-6 * speed,
        "{label}: the GPU's state differs"
    );
    Some(x_cpu)
}

#[test]
fn flat_mesh_equals_a_plane() {
    let stl = flat_mesh_stl("flat-mesh", -0.05, -0.05, 0.1, 0.0, 10);
    let mesh = json!([{"name": "mesh", "material": "w", "shape": {"type": "stl", "file": stl}}]);
    // Face interior, a shared edge, a vertex shared by six triangles, a diagonal edge.
    for (x, y) in [(0.0013, 0.0071), (0.0, 0.0042), (0.0, 0.0), (0.0051, 0.0051), (0.01, 0.02)] {
        assert_acts_as_the_floor(&mesh, x, y, Vec3::new(0.3, -0.2, -0.1));
    }
}

/// A sphere pressed into `walls` at (x, y) with `velocity` gets the force and torque of the same
/// sphere on a plane at z = 0, from one contact, with either law.
fn assert_acts_as_the_floor(walls: &serde_json::Value, x: f32, y: f32, velocity: Vec3) {
    for law in LAWS {
        let (f_plane, t_plane, _) = pressed(law, floor_plane(), x, y, velocity);
        let (f_mesh, t_mesh, n) = pressed(law, walls.clone(), x, y, velocity);
        println!("{law:?} ({x}, {y}): plane {f_plane:?}, mesh {f_mesh:?} from {n} contact(s)");
        assert_eq!(n, 1, "{law:?}: one contact at ({x}, {y})");
        assert!((f_mesh - f_plane).length() <= 1e-5 * f_plane.length(), "{law:?}: force at ({x}, {y})");
        assert!((t_mesh - t_plane).length() <= 1e-5 * t_plane.length().max(1e-12), "{law:?}: torque at ({x}, {y})");
    }
}

fn mesh_wall(stl: std::path::PathBuf) -> serde_json::Value {
    json!([{"name": "mesh", "material": "w", "shape": {"type": "stl", "file": stl}}])
}

#[test]
fn a_convex_ridge_or_apex_is_one_contact() {
    // A roof ridge along y at z = 0, faces falling at 30° on either side, 4 × 4 × 2 triangles a
    // face: a sphere on the ridge touches the shared edge of two or more triangles (an edge or a
    // vertex of each), which is one contact with the normal of a level plane through the ridge.
    let h = 0.03 * 30f64.to_radians().tan();
    let mut ridge = parallelogram_triangles([-0.03, -0.05, -h], [0.03, 0.0, h], [0.0, 0.1, 0.0], 4);
    ridge.extend(parallelogram_triangles([0.0, -0.05, 0.0], [0.03, 0.0, -h], [0.0, 0.1, 0.0], 4));
    let ridge = mesh_wall(mesh_stl("ridge", &ridge));
    // Sliding along the ridge: mid-edge (two triangles) and at a vertex (six).
    for y in [0.0042, 0.0] {
        assert_acts_as_the_floor(&ridge, 0.0, y, Vec3::new(0.0, 0.3, -0.1));
    }
    // The apex of a four-sided pyramid, a vertex of all four triangles.
    let (a, apex) = (0.03, [0.0, 0.0, 0.0]);
    let base = [[a, -a, -h], [a, a, -h], [-a, a, -h], [-a, -a, -h]];
    let pyramid: Vec<_> = (0..4).map(|k| [apex, base[k], base[(k + 1) % 4]]).collect();
    assert_acts_as_the_floor(&mesh_wall(mesh_stl("apex", &pyramid)), 0.0, 0.0, Vec3::new(0.0, 0.0, -0.1));
}

#[test]
fn a_groove_holds_a_sphere_on_both_faces() {
    for law in LAWS {
        // A 90° V groove along y (faces z = |x|, 4 × 4 × 2 triangles each), frictionless (with friction
        // the faces' springs wedge the sphere and share its weight in proportions that depend on how it
        // came to rest): at rest each face pushes along its normal with m g / (2 cos 45°) = m g / √2,
        // and the two together carry the weight.
        let mut groove = parallelogram_triangles([-0.03, -0.05, 0.03], [0.03, 0.0, -0.03], [0.0, 0.1, 0.0], 4);
        groove.extend(parallelogram_triangles([0.0, -0.05, 0.0], [0.03, 0.0, 0.03], [0.0, 0.1, 0.0], 4));
        let walls = mesh_wall(mesh_stl("groove", &groove));
        let world = world(&base_case(law.material(0.5, 0.0, 0.0), [0.0, 0.0, -9.81], walls, 0.02));
        let start = Vec3::new(0.0, 0.0013, RADIUS * std::f32::consts::SQRT_2);
        let mut s = stepper(&world, &[sphere(start, RADIUS, Vec3::ZERO)], 1);
        // The total averaged over the last 2,000 steps, as for the sphere resting on a mesh below.
        let total = average_wall_force(&mut s, 18_000, 2_000);
        let weight = s.state().particles.velocity[0].w as f64 * 9.81;
        let p = &s.state().particles;
        let faces: Vec<Vec3> =
            p.wall_contacts.iter().filter(|c| c.primitive != u32::MAX).map(|c| Vec3::from(c.force)).collect();
        println!("{law:?}: weight {weight:.6e} N, wall force {total:?}, contact forces {faces:?}");
        assert_eq!(faces.len(), 2, "one contact on each face");
        for f in &faces {
            assert!(rel(f.length() as f64, weight / 2f64.sqrt()) < 1e-3, "contact force {f:?}");
            // Along the face's normal, (∓1, 0, 1) / √2.
            assert!((f.x.abs() - f.z).abs() < 1e-3 * f.length() && f.y.abs() < 1e-3 * f.length(), "{f:?}");
        }
        assert!(faces[0].x * faces[1].x < 0.0, "one contact on each side");
        assert!(rel(-total.z, weight) < 1e-4 && total.x.abs() < 1e-4 * weight);
    }
}

/// The undamped (e = 1) contacts of the fold and trough tests, with `friction`: linear, k = 2,500 N/m,
/// or Hertz, E = 2×10⁷ Pa, ν = 0.3, soft enough that a 5 mm sphere rests at about the same overlap
/// (5.1 and 5.0 µm).
fn fold_material(law: Law, friction: f64) -> serde_json::Value {
    match law {
        Law::Linear => linear_material(FOLD_STIFFNESS, 1.0, friction, 0.0),
        Law::Hertz => hertz_material(FOLD_YOUNGS, 1.0, friction, 0.0),
    }
}

const FOLD_STIFFNESS: f64 = 2500.0;
const FOLD_YOUNGS: f64 = 2e7;

/// The energy of the one sphere of `st`, of `mass`, under gravity `g` along −z: kinetic, potential
/// (from z = 0) and elastic in its contacts [J].
fn energy_in_gravity(st: &granflow::stepper::SimState, mass: f64, g: f64) -> f64 {
    st.particles.kinetic_energy() + mass * g * centre(st, 0).z + st.elastic_energy
}

/// The sphere of these tests resting on the wall of `world` under its weight.
fn resting_under_weight(world: &granflow::world::World) -> Resting {
    let weight = sphere(Vec3::ZERO, RADIUS, Vec3::ZERO).mass as f64 * 9.81;
    resting_on_wall(world, weight, RADIUS as f64)
}

/// The mesh of `concave_fold_triangles` with frictionless `fold_material(law)` contacts, and on the
/// flat face at `y`, 3 mm short of the fold, a sphere resting at its static overlap and sliding
/// towards the fold at 0.05 m/s; and its `Resting`.
fn concave_fold(
    law: Law,
    degrees: f64,
    y: f32,
) -> (std::sync::Arc<granflow::world::World>, granflow::world::particles::NewParticle, Resting) {
    let fold = concave_fold_triangles(degrees);
    let world = world(&base_case(fold_material(law, 0.0), [0.0, 0.0, -9.81], mesh_wall(mesh_stl("fold", &fold)), 0.02));
    let resting = resting_under_weight(&world);
    let start = sphere(Vec3::new(-0.003, y, RADIUS - resting.overlap as f32), RADIUS, Vec3::new(0.05, 0.0, 0.0));
    (world, start, resting)
}

/// What a sphere sliding across a fold went through.
struct FoldCrossing {
    /// Largest drift of its total energy (kinetic + potential + elastic) from the start, relative
    /// to the elastic energy it rests with (½ k δ² linear).
    energy_drift: f64,
    /// Largest step-to-step change of the wall force's magnitude, relative to its weight.
    force_change: f64,
    impacts: u64,
    /// Farthest x reached beyond the fold and where it ended [m].
    furthest: f32,
    back: f32,
}

/// Slides the sphere of `concave_fold` across the fold; it climbs the rising face, stops, and
/// slides back until it is 2 mm short of the fold again (or 3 s have passed).
fn slide_across(
    world: &std::sync::Arc<granflow::world::World>,
    start: granflow::world::particles::NewParticle,
    resting: Resting,
) -> FoldCrossing {
    let mut s = stepper(world, &[start], 1);
    let (mass, g) = (start.mass as f64, 9.81);
    let mut totals = granflow::record::Totals::default();
    let mut advance = |s: &mut granflow::cpu::CpuStepper| {
        s.step(&mut totals).expect("no blow-up");
        let force = s.wall_forces()[0].length() as f64;
        let st = s.state();
        (energy_in_gravity(st, mass, g), force, st.particles.position[0].x)
    };
    let (e0, mut last_force, _) = advance(&mut s);
    let mut run = FoldCrossing { energy_drift: 0.0, force_change: 0.0, impacts: 0, furthest: 0.0, back: 0.0 };
    for _ in 0..(3.0 / world.timing.dt) as usize {
        let (energy, force, x) = advance(&mut s);
        run.energy_drift = run.energy_drift.max((energy - e0).abs() / resting.elastic_energy);
        run.force_change = run.force_change.max((force - last_force).abs() / (mass * g));
        last_force = force;
        run.furthest = run.furthest.max(x);
        run.back = x;
        if run.furthest > 0.0 && x < -0.002 {
            break;
        }
    }
    run.impacts = totals.impacts;
    run
}

#[test]
fn a_sphere_sliding_across_a_concave_fold_keeps_its_energy() {
    // Rigid, frictionless and undamped (`fold_material`, both laws), the mesh is a conservative
    // surface: the sphere's energy
    // stays what it was to within the integration's error, and the force on it changes smoothly.
    // Where the faces meet at a few degrees, both see the sphere while its centre is over the
    // narrow wedge between their normals (r tan a wide), and their overlaps are nearly the same
    // overlap; the part the two faces' solids share is taken back (physics.md, section 7). Summed
    // in full, as before, the second face's contact about doubled the force where the wedge
    // begins: at 1° the force jumped by 3.5 m g in a step, the energy drifted by 17.8 times the
    // resting elastic energy, and the sphere bounced through 243 impacts.
    // At 4° the overlap δ = 1.0e-3 r is below r (1 − cos a) = 2.4e-3 r: the rising face is met
    // in a gentle impact of its own at v sin a, whose force grows by k v sin a dt = 0.031 m g a
    // step. At 0.5°, 1° and 2° the touch-down at the start is the only impact: crossing the fold
    // is no new one.
    // Along the row of edges at y = 0, over the vertex where it meets the fold, and 0.1 mm beside
    // it, where the triangle holding the sphere's foot touches the fold line only at that vertex
    // and its neighbour along the fold is a duplicate.
    let folds = LAWS.into_iter().flat_map(|law| {
        [(0.5, 0.0), (1.0, 0.0), (2.0, 0.0), (4.0, 0.0), (1.0, -1e-4)].map(|(degrees, y)| {
            let (world, start, resting) = concave_fold(law, degrees, y);
            (law, degrees, slide_across(&world, start, resting))
        })
    });
    let folds: Vec<_> = folds.collect();
    for (law, degrees, run) in &folds {
        println!(
            "{law:?} fold {degrees}°: energy drift {:.3e} of the resting elastic energy, largest force change {:.3e} m g in a step, {} impact(s); went to x = {:.4} m, back to {:.4} m",
            run.energy_drift, run.force_change, run.impacts, run.furthest, run.back
        );
    }
    // Beside the vertex the flat face's triangle touching the fold only at the vertex reports a
    // point on the triangle along the fold that holds the fold line, a nearer candidate dropped as
    // a duplicate, and acts no more (before the nineteenth sitting it did, with a tangent plane
    // turning as the sphere moved: 0.074 ½ k δ² over the crossing, 0.019 m g in a step).
    for (law, degrees, run) in &folds {
        let label = format!("{law:?} fold {degrees}°");
        assert!(run.furthest > 0.0 && run.back < -0.002, "{label}: the sphere crossed the fold and came back");
        assert!(
            run.energy_drift < 0.01,
            "{label}: the energy drifted by {:.3} of the resting energy",
            run.energy_drift
        );
        assert!(run.force_change < 0.05, "{label}: the wall force changed by {:.3} m g in a step", run.force_change);
        if *degrees < 3.0 {
            assert_eq!(run.impacts, 1, "{label}: the touch-down is the only impact");
        }
    }
    // On the GPU (lavapipe in CI), the first 0.1 s at 1°, over the fold and 2 mm up the rising
    // face: the same state as the CPU's.
    let (world, start, _) = concave_fold(Law::Linear, 1.0, 0.0);
    if let Some(x) = assert_gpu_follows_cpu(&world, start, (0.1 / world.timing.dt) as usize, "fold 1°", 0.05) {
        assert!(x.x > 0.0015, "past the fold");
    }
}

/// A V groove along y whose faces rise at `half_angle` on either side of x = 0 (z = |x| tan a,
/// each 4 × 4 × 2 triangles over 30 mm by 100 mm).
fn v_groove(half_angle: f64) -> serde_json::Value {
    let (w, rise) = (0.03, 0.03 * half_angle.tan());
    let mut groove = parallelogram_triangles([-w, -0.05, rise], [w, 0.0, -rise], [0.0, 0.1, 0.0], 4);
    groove.extend(parallelogram_triangles([0.0, -0.05, 0.0], [w, 0.0, rise], [0.0, 0.1, 0.0], 4));
    mesh_wall(mesh_stl(&format!("groove_{:.0}", half_angle.to_degrees() * 10.0), &groove))
}

#[test]
fn a_sphere_sliding_along_a_v_groove_rolls_at_the_speed_rigid_body_theory_gives() {
    // A sphere resting in a horizontal V groove whose faces rise at a (the soft contacts of
    // `fold_material`, with μ = 0.3 and e = 0.5), each face pressing it with m g / (2 cos a), is
    // set sliding along it at v0 = 0.2 m/s without spin. It slides with the friction of both faces,
    // μ m g / cos a, acting at the contact points, whose torque about the rolling axis has the
    // lever r cos a, until it rolls on them at v = ω r cos a:
    //   v = v0 − μ g t / cos a,  ω r cos a = (5/2) μ g cos a t  (I = 2/5 m r²),
    //   v_end = v0 (5/2) cos² a / (1 + (5/2) cos² a)
    // (5/7 v0 on a flat floor, 0.556 v0 at 45°). The end speed follows from the angular momentum
    // about the contact line whatever the friction's size, so the speed halfway through the slide
    // is checked too: the friction of both faces. At 1° the fold line lies within the sphere, so
    // the two contacts share a wedge, linked by about 0.8 (`fold_link`): the fold's friction is
    // μ (F₁ + F₂ − F_wedge), which is μ m g / cos a to 10⁻⁴ (physics.md, section 7). At 10° and 45°
    // the contacts are apart. Each speed within 10⁻³ (the springs' build-up at the start, at most
    // 4×10⁻⁴ here), and at the end the sphere rolls without slip on both faces.
    let (v0, mu, g, r) = (0.2f64, 0.3, 9.81, RADIUS as f64);
    for law in LAWS {
        for degrees in [1.0f64, 10.0, 45.0] {
            let a = degrees.to_radians();
            let material = match law {
                Law::Linear => linear_material(FOLD_STIFFNESS, 0.5, mu, 0.0),
                Law::Hertz => hertz_material(FOLD_YOUNGS, 0.5, mu, 0.0),
            };
            let world = world(&base_case(material, [0.0, 0.0, -g], v_groove(a), 0.02));
            let mass = sphere(Vec3::ZERO, RADIUS, Vec3::ZERO).mass as f64;
            let resting = resting_on_wall(&world, mass * g / (2.0 * a.cos()), r);
            let centre = Vec3::new(0.0, -0.03, ((r - resting.overlap) / a.cos()) as f32);
            // At rest first, until the normal oscillation has died away, then set sliding.
            let mut s = stepper(&world, &[sphere(centre, RADIUS, Vec3::ZERO)], 1);
            step(&mut s, (0.05 / world.timing.dt) as usize);
            s.state_mut().particles.velocity[0].y = v0 as f32;
            let slide = v0 / (mu * g * (1.0 / a.cos() + 2.5 * a.cos()));
            let halfway = (0.5 * slide / world.timing.dt).round() as usize;
            step(&mut s, halfway);
            let v_halfway = s.state().particles.velocity[0].y as f64;
            let v_expected_halfway = v0 - mu * g * (halfway as f64 * world.timing.dt) / a.cos();
            step(&mut s, (3.0 * slide / world.timing.dt) as usize - halfway);
            let p = &s.state().particles;
            let (v, spin) = (p.velocity[0].y as f64, p.angular_velocity[0].x as f64);
            let expected = v0 * 2.5 * a.cos().powi(2) / (1.0 + 2.5 * a.cos().powi(2));
            let rolling = -spin * r * a.cos();
            println!(
                "{law:?}, groove {degrees}°: halfway v {v_halfway:.6} m/s against {v_expected_halfway:.6} ({:+.3} %); \
                 at the end v {v:.6} m/s against {expected:.6} ({:+.3} %), ω r cos a {rolling:.6} m/s \
                 ({:+.3} % of v), drift across {:.2e} m",
                100.0 * (v_halfway / v_expected_halfway - 1.0),
                100.0 * (v / expected - 1.0),
                100.0 * (rolling / v - 1.0),
                p.position[0].x
            );
            let label = format!("{law:?}, groove {degrees}°");
            assert!(rel(v_halfway, v_expected_halfway) < 1e-3, "{label}: {v_halfway} m/s halfway");
            assert!(rel(v, expected) < 1e-3, "{label}: rolls at {v} m/s against {expected} m/s");
            assert!(rel(rolling, v) < 1e-3, "{label}: ω r cos a = {rolling} m/s against v = {v} m/s");
        }
    }
}

/// What a sphere rolling down a slope over a concave fold went through: the largest step-to-step
/// change of the wall force relative to its weight, with the x where it happened, the largest
/// drift of its energy (kinetic, potential, elastic, and the sliding work done) relative to the
/// resting elastic energy, and the sliding work [J].
struct RollOver {
    force_change: f64,
    at: f32,
    /// The largest change of that change from one step to the next (a ramp's is small, a step's
    /// is the step), relative to the weight.
    jump: f64,
    energy_drift: f64,
    sliding: f64,
    /// Whether it got 6 mm beyond the fold within 0.3 s.
    crossed: bool,
    /// The elastic energy it rests with on the slope [J].
    resting_energy: f64,
}

/// Rolls a sphere with `fold_material(law, 0.5)` contacts from rest at `x0`, short of the fold of
/// `concave_fold_triangles(degrees)`, down the flat face tilted 10° by gravity, over the fold and
/// 6 mm down the next face (10° - `degrees`); and the world and start.
fn roll_over_a_fold(
    law: Law,
    degrees: f64,
    x0: f32,
) -> (RollOver, std::sync::Arc<granflow::world::World>, granflow::world::particles::NewParticle) {
    let tilt = 10f64.to_radians();
    let g = [9.81 * tilt.sin(), 0.0, -9.81 * tilt.cos()];
    let fold = concave_fold_triangles(degrees);
    let world = world(&base_case(fold_material(law, 0.5), g, mesh_wall(mesh_stl("slope_fold", &fold)), 0.02));
    let mass = sphere(Vec3::ZERO, RADIUS, Vec3::ZERO).mass as f64;
    // Pressed by its weight's part across the slope.
    let resting = resting_on_wall(&world, mass * 9.81 * tilt.cos(), RADIUS as f64);
    let start = sphere(Vec3::new(x0, 0.0, RADIUS - resting.overlap as f32), RADIUS, Vec3::ZERO);
    let mut s = stepper(&world, &[start], 1);
    let mut totals = granflow::record::Totals::default();
    let mut run = RollOver {
        force_change: 0.0,
        jump: 0.0,
        at: 0.0,
        energy_drift: 0.0,
        sliding: 0.0,
        crossed: false,
        resting_energy: resting.elastic_energy,
    };
    let (mut e0, mut last_force, mut last_change) = (None, None, None);
    for _ in 0..(0.3 / world.timing.dt) as usize {
        s.step(&mut totals).expect("no blow-up");
        let force = s.wall_forces()[0].as_dvec3();
        let st = s.state();
        let p = centre(st, 0);
        let energy =
            st.particles.kinetic_energy() - mass * (g[0] * p.x + g[2] * p.z) + st.elastic_energy + totals.wall_sliding;
        let e0 = *e0.get_or_insert(energy);
        run.energy_drift = run.energy_drift.max((energy - e0).abs() / resting.elastic_energy);
        if let Some(last) = last_force.replace(force) {
            let change = force - last;
            if change.length() / (mass * 9.81) > run.force_change {
                (run.force_change, run.at) = (change.length() / (mass * 9.81), st.particles.position[0].x);
            }
            if let Some(before) = last_change.replace(change) {
                run.jump = run.jump.max((change - before).length() / (mass * 9.81));
            }
        }
        if p.x > 0.006 {
            run.crossed = true;
            break;
        }
    }
    run.sliding = totals.wall_sliding;
    (run, world, start)
}

#[test]
fn a_sphere_rolling_over_a_steeper_fold_meets_the_second_face_without_a_force_step() {
    // A sphere rolling (μ = 0.5, e = 1) down a 10° slope, released 1, 1.5 and 2.5 mm short of a
    // concave fold of 2° to 5°, rolls over it onto the 8° to 5° face below. Past about
    // sqrt(2 δ / r) = 2.6° it meets the second face before the fold line is within it: two contact
    // patches, each with its own friction, until the wedge they share forms and grows. The
    // friction of the two blends into one as the wedge becomes the shallower one's overlap
    // (`fold_link`), and the wedge's force is taken from both in proportion to the parts they do not
    // share (`wedge_part`). Before (twentieth sitting), the contacts shared one friction in full as
    // soon as the wedge formed, and the wedge was taken from the farther alone, so the shares
    // jumped as the wedge formed or as the two changed places as the nearer: the wall force
    // stepped by up to 7.1×10⁻² m g, and its change from one step to the next changed by 6×10⁻³
    // to 7.2×10⁻² m g at 2°-4°. Hertz contacts (E = 2×10⁷ Pa) begin at zero stiffness, so meeting
    // the second face is a smooth ramp: asserted, the force changes by less than 10⁻² m g a step
    // and that change by less than 3×10⁻³ m g (measured at most 6.6×10⁻³ and 1.6×10⁻³). A linear
    // contact's force begins at k v sin(a) dt a step, a kink of its own that would mask the step
    // (printed, not asserted). The crossing completes, the sphere rolls (sliding work below 10⁻²
    // of the resting elastic energy) and its energy stays within 3×10⁻² of that (the blend does
    // a little work while it links two loaded springs: physics.md, section 7).
    let mut runs = Vec::new();
    for degrees in [2.0, 3.0, 4.0, 5.0] {
        for x0 in [-0.001, -0.0015, -0.0025] {
            let (run, _, _) = roll_over_a_fold(Law::Hertz, degrees, x0);
            println!(
                "Hertz, fold {degrees}°, from x = {x0} m: largest force change {:.3e} m g in a step (at x = {:.5} m), \
                 its largest change {:.3e} m g, energy drift {:.3e} of the resting elastic energy, sliding work {:.3e} J",
                run.force_change, run.at, run.jump, run.energy_drift, run.sliding
            );
            runs.push((degrees, x0, run));
        }
    }
    for (degrees, x0, run) in &runs {
        let label = format!("fold {degrees}°, from x = {x0} m");
        assert!(run.crossed, "{label}: the sphere rolled 6 mm beyond the fold");
        assert!(run.force_change < 1e-2, "{label}: the wall force changed by {:.3e} m g in a step", run.force_change);
        assert!(run.jump < 3e-3, "{label}: the force's change a step changed by {:.3e} m g", run.jump);
        assert!(run.sliding < 1e-2 * run.resting_energy, "{label}: sliding work {:.3e} J", run.sliding);
        assert!(
            run.energy_drift < 3e-2,
            "{label}: the energy drifted by {:.3e} of the resting energy",
            run.energy_drift
        );
    }
    // Linear contacts, printed for validation.md.
    for degrees in [3.0, 4.0] {
        let (run, _, _) = roll_over_a_fold(Law::Linear, degrees, -0.0015);
        println!(
            "Linear, fold {degrees}°, from x = -0.0015 m: largest force change {:.3e} m g in a step, its largest \
             change {:.3e} m g, energy drift {:.3e}",
            run.force_change, run.jump, run.energy_drift
        );
    }
    // On the GPU (lavapipe in CI) the 4° crossing ends in the CPU's state.
    let (_, world, start) = roll_over_a_fold(Law::Hertz, 4.0, -0.0015);
    if let Some(x) = assert_gpu_follows_cpu(&world, start, (0.07 / world.timing.dt) as usize, "roll over 4°", 0.1) {
        assert!(x.x > 0.001, "past the fold");
    }
}

/// The lower half of a cylinder of radius `rc` about y as a CAD exporter tessellates it: `facets`
/// chords over 180°, each a strip from y = -0.05 to 0.05 m in `segments` lengths, each split by its
/// diagonal into two triangles (one length: slivers whose long edges meet at the strip's width
/// over its length; several: a row of vertices along every fold, as on doubly curved surfaces).
fn trough_triangles(rc: f64, facets: usize, segments: usize) -> Vec<[[f64; 3]; 3]> {
    let on = |t: f64, y: f64| [rc * t.sin(), y, -rc * t.cos()];
    let angle = |k: usize| -std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::PI / facets as f64;
    let at = |j: usize| -0.05 + 0.1 * j as f64 / segments as f64;
    let mut triangles = Vec::with_capacity(2 * facets * segments);
    for k in 0..facets {
        for j in 0..segments {
            let (t0, t1, y0, y1) = (angle(k), angle(k + 1), at(j), at(j + 1));
            triangles.push([on(t0, y0), on(t1, y0), on(t1, y1)]);
            triangles.push([on(t0, y0), on(t1, y1), on(t0, y1)]);
        }
    }
    triangles
}

/// How a sphere rocked in a trough: the largest drift of its energy as a fraction of the release
/// energy m g h, the largest wall force along the trough as a fraction of its weight, the times
/// its velocity across the trough changed sign (half periods apart) and the work of sliding.
struct Rocking {
    drift: f64,
    along: f64,
    turns: Vec<f64>,
    /// The work of sliding at the wall, rolling friction's included, as a fraction of m g h.
    sliding: f64,
    /// The release angle from the bottom and the centre's distance from the axis there.
    release: (f64, f64),
    world: std::sync::Arc<granflow::world::World>,
    start: granflow::world::particles::NewParticle,
}

/// The concave surfaces a sphere rocks in (`rock_in_trough`), of radius R_c about y or about the
/// origin, their lowest line or point at z = −R_c.
#[derive(Clone, Copy, Debug)]
enum Trough {
    /// The analytic drum.
    Drum,
    /// `trough_triangles(R_c, 180, lengths)`: 1° strips in that many lengths.
    Strips(usize),
    /// A doubly curved bowl: the lower cap of a sphere over a square grid of 1° of R_c in x and y
    /// (`sphere_cap_triangles`), the sphere rocking across the middle of a row of squares.
    Bowl,
}

/// A cap of the sphere of radius `rc` about (0, 0, `centre_z`), its upper side (`side` 1) or lower
/// (−1): the squares of side `spacing` = h with corners (i h, (j + ½) h) and ((i + 1) h, (j + 3/2) h)
/// for i in `across`, j in `along`, their corners lifted onto the sphere, each split by a diagonal.
fn sphere_cap_triangles(
    rc: f64,
    centre_z: f64,
    side: f64,
    spacing: f64,
    across: std::ops::Range<i32>,
    along: std::ops::Range<i32>,
) -> Vec<[[f64; 3]; 3]> {
    let lifted = |i: i32, j: i32| {
        let (x, y) = (i as f64 * spacing, (j as f64 + 0.5) * spacing);
        [x, y, centre_z + side * (rc * rc - x * x - y * y).sqrt()]
    };
    let mut cap = Vec::new();
    for i in across {
        for j in along.clone() {
            cap.push([lifted(i, j), lifted(i + 1, j), lifted(i + 1, j + 1)]);
            cap.push([lifted(i, j), lifted(i + 1, j + 1), lifted(i, j + 1)]);
        }
    }
    cap
}

/// Where a sphere of `radius` resting at `overlap` on `triangles` sits over the facet that the ray
/// from `origin` along `direction` meets: off the facet's plane by `radius - overlap` along its
/// normal, on the side `direction` points to (`beyond`) or the origin's. Centres placed along the
/// ray instead start off the facet by up to its sagitta, a good part of a resting overlap.
fn resting_over_facet(
    triangles: &[[[f64; 3]; 3]],
    origin: glam::DVec3,
    direction: glam::DVec3,
    radius: f64,
    overlap: f64,
    beyond: bool,
) -> glam::DVec3 {
    let hit = |t: &[[f64; 3]; 3]| {
        let [a, b, c] = t.map(glam::DVec3::from);
        let n = (b - a).cross(c - a);
        let q = origin + direction * (n.dot(a - origin) / n.dot(direction));
        let inside = [(a, b), (b, c), (c, a)].iter().all(|&(p, e)| (e - p).cross(q - p).dot(n) >= 0.0);
        inside.then(|| {
            let outwards = n.normalize() * n.dot(direction).signum();
            q + outwards * if beyond { radius - overlap } else { overlap - radius }
        })
    };
    triangles.iter().find_map(hit).expect("a facet along the ray")
}

/// A sphere released at rest 14.5° up `trough` of radius `rc` (the mid-angle of a 1° facet of
/// `trough_triangles(rc, 180, _)`) with contacts of `material`, rocked for `seconds`: in the plane
/// y = 0.5 mm in the troughs at their resting overlap, in the bowl at y = 0 over its facet
/// (`resting_over_facet`).
fn rock_in_trough(material: serde_json::Value, rc: f64, trough: Trough, seconds: f64) -> Rocking {
    let facets = 180;
    let facet = std::f64::consts::PI / facets as f64;
    let angle = ((14.5f64.to_radians() / facet).floor() + 0.5) * facet;
    let down = glam::DVec3::new(angle.sin(), 0.0, -angle.cos());
    /// Where the sphere starts: at the surface's distance along `down` (in the troughs the
    /// facet's normal), or over the bowl's facet there.
    enum Start {
        Along(f64),
        OverFacet(Vec<[[f64; 3]; 3]>),
    }
    let (walls, surface) = match trough {
        Trough::Drum => {
            let drum = json!([{"name": "drum", "material": "w", "shape": {"type": "cylinder",
                "axis_start": [0, -0.05, 0], "axis_end": [0, 0.05, 0], "radius": rc, "contact": "inside"}}]);
            (drum, Start::Along(rc))
        }
        Trough::Strips(lengths) => {
            let strips = trough_triangles(rc, facets, lengths);
            (mesh_wall(mesh_stl("trough", &strips)), Start::Along(rc * (0.5 * facet).cos()))
        }
        Trough::Bowl => {
            let across = (20f64.to_radians().sin() / facet).ceil() as i32;
            let bowl = sphere_cap_triangles(rc, 0.0, -1.0, rc * facet, -across..across, -4..3);
            (mesh_wall(mesh_stl("bowl", &bowl)), Start::OverFacet(bowl))
        }
    };
    let world = world(&base_case(material, [0.0, 0.0, -9.81], walls, 0.02));
    let resting = resting_under_weight(&world);
    let (r, g) = (RADIUS as f64, 9.81);
    let mass = sphere(Vec3::ZERO, RADIUS, Vec3::ZERO).mass as f64;
    let (at, from_axis, angle) = match surface {
        Start::Along(surface) => {
            let from_axis = surface - r + resting.overlap;
            (down * from_axis + glam::DVec3::new(0.0, 0.0005, 0.0), from_axis, angle)
        }
        Start::OverFacet(bowl) => {
            let at = resting_over_facet(&bowl, glam::DVec3::ZERO, down, r, resting.overlap, false);
            (at, at.length(), at.x.hypot(at.y).atan2(-at.z))
        }
    };
    let start = sphere(at.as_vec3(), RADIUS, Vec3::ZERO);
    let release = mass * g * from_axis * (1.0 - angle.cos());
    let mut s = stepper(&world, &[start], 1);
    let mut totals = granflow::record::Totals::default();
    let dt = world.timing.dt;
    let mut energy = |s: &mut granflow::cpu::CpuStepper| {
        s.step(&mut totals).expect("no blow-up");
        let along = s.wall_forces()[0].y.abs() as f64;
        let st = s.state();
        (energy_in_gravity(st, mass, g), along, st.particles.velocity[0].x as f64)
    };
    let (e0, _, mut v_before) = energy(&mut s);
    let (mut drift, mut along, mut turns) = (0.0f64, 0.0f64, Vec::new());
    for k in 0..(seconds / dt) as usize {
        let (e, f, v) = energy(&mut s);
        drift = drift.max((e - e0).abs() / release);
        along = along.max(f / (mass * g));
        if v_before != 0.0 && v * v_before <= 0.0 {
            // Linear between the two steps' velocities.
            turns.push((k as f64 + 1.0 + v_before / (v_before - v)) * dt);
        }
        v_before = v;
    }
    Rocking { drift, along, turns, sliding: totals.wall_sliding / release, release: (angle, from_axis), world, start }
}

/// The work the walls do on a frictionless sphere of `world` held at its resting overlap
/// `overlap` on the bowl of radius `rc` about the origin, carried quasi-statically round a circle
/// of angular radius `rho` about the direction `about` (unit, from the bowl's centre), in `points`
/// steps: each point a fresh sphere at rest, one step, its wall force and centre after it
/// (trapezoids), as a fraction of the elastic energy at the first point.
fn loop_work(
    world: &std::sync::Arc<granflow::world::World>,
    rc: f64,
    overlap: f64,
    about: glam::DVec3,
    rho: f64,
    points: usize,
) -> f64 {
    let length = rc - RADIUS as f64 + overlap;
    let (across, along) = (about.cross(glam::DVec3::Y).normalize(), glam::DVec3::Y);
    let at = |k: usize| {
        let t = std::f64::consts::TAU * k as f64 / points as f64;
        let u = (about + (along * t.cos() + across * t.sin()) * rho).normalize();
        let mut s = stepper(world, &[sphere((u * length).as_vec3(), RADIUS, Vec3::ZERO)], 1);
        step(&mut s, 1);
        let force = -s.wall_forces()[0].as_dvec3();
        (centre(s.state(), 0), force, s.state().elastic_energy)
    };
    let first = at(0);
    let (mut work, mut before) = (0.0, first);
    for k in 1..=points {
        let next = at(k);
        work += 0.5 * (before.1 + next.1).dot(next.0 - before.0);
        before = next;
    }
    work / first.2
}

/// A frictionless sphere carried quasi-statically round closed loops in the doubly curved bowl
/// of R_c = 1.5 r in 3° cells (`sphere_cap_triangles`, each square split by a diagonal, many of
/// them shallow ridges, whose edge contacts turn with the centre), at its resting overlap, gets
/// back the work it gave, as it would if the walls' force were the gradient of the elastic
/// energy: loops of 0.01 rad (25 µm) about four points 5° from the bottom, the work round each
/// within 3×10⁻⁴ of the elastic energy. Measured: 8.8×10⁻⁵, 7×10⁻⁷, 1.5×10⁻⁴ and −2.0×10⁻⁴; the last
/// two come from the events the rule for three or more contacts still steps at (validation.md,
/// Known defects). Before a shared wedge's force followed the gradient of its depth, and before a
/// face contact and the neighbour's edge contact on it were told apart by their points rather
/// than by the roundings of their distances, the first two took 1.6×10⁻³ and 5.9×10⁻⁴.
#[test]
fn a_sphere_carried_round_a_loop_in_a_doubly_curved_bowl_gets_back_its_work() {
    let rc = 1.5 * RADIUS as f64;
    let cell = rc * 3f64.to_radians();
    let bowl = sphere_cap_triangles(rc, 0.0, -1.0, cell, -4..5, -4..3);
    let world =
        world(&base_case(fold_material(Law::Linear, 0.0), [0.0, 0.0, -9.81], mesh_wall(mesh_stl("bowl", &bowl)), 0.02));
    let resting = resting_under_weight(&world);
    let tilt = 5f64.to_radians();
    let bottom = glam::DVec3::new(tilt.sin(), 0.0, -tilt.cos());
    let (across, along) = (bottom.cross(glam::DVec3::Y), glam::DVec3::Y);
    let mut worst = 0.0f64;
    for (dx, dy) in [(0.0, 0.0), (0.01, 0.01), (-0.01, 0.02), (0.02, -0.01)] {
        let centre = (bottom + across * dx + along * dy).normalize();
        let work = loop_work(&world, rc, resting.overlap, centre, 0.01, 4000);
        println!("loop about ({dx}, {dy}) rad: work {work:+.3e} of the elastic energy");
        worst = worst.max(work.abs());
    }
    assert!(worst < 3e-4, "a closed loop took {worst:.3e} of the elastic energy");
}

#[test]
fn a_sphere_rocking_in_a_finely_tessellated_trough_keeps_its_energy() {
    // Troughs of 1° facets, frictionless, undamped, `fold_material` contacts: R_c = 10 r (facets 0.87 mm by
    // 100 mm, each two slivers whose long edges meet at 0.5°), the same in 1 mm lengths (a vertex
    // every 1 mm along each fold), R_c = 4 r, 2 r and 1.5 r (where it touches three facets at
    // once, their wedges given back by the nearer ones). The sphere rocks for 1 s across some 120
    // folds: its energy stays within 10⁻³ of the release energy m g h, and the wall force along the
    // trough below 2×10⁻³ of its weight. Before triangles were labelled from their largest angle,
    // the slivers' face points erred by up to 10 µm along the strip, the normals tilted and the
    // wedge two facets share flickered (R_c = 10 r: 6.6×10⁻² m g h, 1.6×10⁻² m g). Before a point
    // on a nearer candidate's triangle was dropped, the diagonal of a strip whose other half
    // reported the fold line, and the triangle beside a vertex touching the fold only there, acted
    // too (in 1 mm lengths: 2.3×10⁻² m g h and 0.11 m g; R_c = 4 r: up to 5 contacts, 1.7 m g h).
    // And a doubly curved bowl of R_c = 10 r, 1° squares each split by a diagonal (folds crossed
    // square on and obliquely; the force along y is across its path). Each with both laws (Hertz
    // E = 2×10⁷ Pa, `fold_material`). On the GPU (lavapipe in CI) the first 0.1 s of the first
    // two troughs and of the bowl (linear) end in the CPU's state.
    let troughs = [
        (10.0, Trough::Strips(1)),
        (10.0, Trough::Strips(100)),
        (4.0, Trough::Strips(1)),
        (2.0, Trough::Strips(1)),
        (1.5, Trough::Strips(1)),
        (10.0, Trough::Bowl),
    ];
    let runs = LAWS.into_iter().flat_map(|law| troughs.into_iter().enumerate().map(move |t| (law, t)));
    for (law, (k, (radii, trough))) in runs {
        let Rocking { drift, along, world, start, .. } =
            rock_in_trough(fold_material(law, 0.0), radii * RADIUS as f64, trough, 1.0);
        let label = format!("{law:?}, R_c = {radii} r, {trough:?}");
        println!("{label}: energy drift {drift:.3e} of m g h, largest force along the trough {along:.3e} m g");
        assert!(drift < 1e-3, "{label}: the energy drifted by {drift:.3e} of m g h");
        assert!(along < 2e-3, "{label}: a force along the trough of {along:.3e} m g");
        if (k < 2 || matches!(trough, Trough::Bowl)) && matches!(law, Law::Linear) {
            assert_gpu_follows_cpu(&world, start, (0.1 / world.timing.dt) as usize, &label, 0.1);
        }
    }
}

/// A sphere rolling without slip (μ = 0.5, e = 1: no dashpots) in a trough of R_c = 10 r tessellated
/// in 1° facets as CAD exports it, and in an analytic drum of that radius, for 2 s (some 250 folds
/// crossed, its tangential spring passing from facet to facet), with either law (Hertz: on the
/// strips and in the drum): it rocks with the
/// period of a sphere rolling in a cylinder, 2π sqrt(7 (R_c - r) / (5 g)) times the pendulum's
/// amplitude factor (2/π) K(sin(θ0/2)) = 1.00402 at θ0 = 14.5°, within 0.5 %, and its energy,
/// springs included, stays within 10⁻³ of the release energy m g h (linear contacts; Hertz in
/// the drum). The same on strips of R_c = 1.5 r (linear), where it touches three facets at once
/// and the fold's friction is shared along two links to the nearest contact, and in the doubly
/// curved bowl of `Trough::Bowl` (linear: with Hertz its folds, twice as close as the strips', kick
/// at about the undamped contact's frequency and the rattle makes it slide; validation.md,
/// Walls). On the GPU the first 0.1 s on the strips (linear, both radii) end in the CPU's state.
#[test]
fn a_sphere_rolling_in_a_finely_tessellated_trough_keeps_its_energy_and_period() {
    let (r, g) = (RADIUS as f64, 9.81);
    let (strips, lengths, drum, bowl) = (Trough::Strips(1), Trough::Strips(100), Trough::Drum, Trough::Bowl);
    let runs = [
        (Law::Linear, strips, 10.0),
        (Law::Linear, lengths, 10.0),
        (Law::Linear, drum, 10.0),
        (Law::Linear, bowl, 10.0),
        (Law::Hertz, strips, 10.0),
        (Law::Hertz, drum, 10.0),
        (Law::Linear, strips, 1.5),
    ];
    for (law, trough, radii) in runs {
        let rc = radii * r;
        let period = std::f64::consts::TAU * (7.0 * (rc - r) / (5.0 * g)).sqrt() * 1.00402;
        let label = &format!("{law:?}, R_c = {radii} r, {trough:?}");
        let rocking = rock_in_trough(fold_material(law, 0.5), rc, trough, 2.0);
        let turns = &rocking.turns;
        let measured = 2.0 * (turns[turns.len() - 1] - turns[0]) / (turns.len() - 1) as f64;
        println!(
            "{label}: energy drift {:.3e} of m g h, sliding work {:.3e} of it, force along {:.3e} m g, period \
             {measured:.5} s over {} half periods (rolling theory {period:.5} s, {:+.3} %)",
            rocking.drift,
            rocking.sliding,
            rocking.along,
            turns.len() - 1,
            100.0 * (measured / period - 1.0)
        );
        assert!(turns.len() >= 7, "{label}: {} turns in 2 s", turns.len());
        // With Hertz contacts the facets' kicks build the undamped normal oscillation up until the
        // contact all but unloads and slips: 1.9×10⁻³ m g h of sliding work by 2 s (twentieth
        // sitting, before the fold's friction was blended: 6.0×10⁻³, 99.5 % of it with one
        // contact after 1.6 s; validation.md, Walls).
        if matches!(law, Law::Linear) || matches!(trough, Trough::Drum) {
            assert!(rocking.drift < 1e-3, "{label}: the energy drifted by {:.3e} of m g h", rocking.drift);
        }
        assert!(rel(measured, period) < 5e-3, "{label}: period {measured} s against {period} s");
        if matches!((law, trough), (Law::Linear, Trough::Strips(1))) {
            let steps = (0.1 / rocking.world.timing.dt) as usize;
            assert_gpu_follows_cpu(&rocking.world, rocking.start, steps, label, 0.1);
        }
    }
}

/// Where a sphere moves on a cylinder: inside it, θ from the bottom (a trough), or on top of it, θ
/// from the top (a roll).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Side {
    Concave,
    Convex,
}

/// What rigid-body theory says of a sphere released at rest on a cylinder (`rigid_body_slide`).
struct RigidBodyMotion {
    /// The work of sliding per unit mass [J/kg].
    sliding: f64,
    /// The times θ' changes sign.
    turns: Vec<f64>,
    /// Where the normal force first falls to zero (a sphere leaving a roll).
    departure: Option<Departure>,
}

struct Departure {
    angle: f64,
    speed: f64,
    time: f64,
}

/// Rigid-body theory of a sphere released at rest at angle `theta0` on the `side` of a cylinder,
/// its centre on a circle of radius `l` (the cylinder's less the sphere's inside, plus it on top),
/// with Coulomb friction `mu`. With σ = 1 inside and −1 on top, and the slip s = l θ' + σ r φ' of
/// the contact point (φ the sphere's turn), m l θ'' = −σ m g sin θ + F and I φ'' = σ r F, so
/// s' = −σ g sin θ + 3.5 F / m; the normal force is N = m (g cos θ + σ l θ'²).
/// Sticking needs F = σ m g sin θ / 3.5 within μ N, else F = −μ N sign(s). Integrated by
/// symplectic Euler in f64 at `dt` for `seconds` or until N falls to zero, a sign change of the
/// slip within a step taken as its end.
fn rigid_body_slide(side: Side, l: f64, mu: f64, theta0: f64, seconds: f64, dt: f64) -> RigidBodyMotion {
    let (g, sigma) = (9.81, if side == Side::Concave { 1.0 } else { -1.0 });
    let (mut theta, mut theta_rate, mut slip, mut sliding) = (theta0, 0.0f64, 0.0f64, 0.0f64);
    let mut turns = Vec::new();
    for k in 0..(seconds / dt) as usize {
        let normal = g * theta.cos() + sigma * l * theta_rate * theta_rate;
        if normal <= 0.0 {
            let departure = Departure { angle: theta, speed: l * theta_rate, time: k as f64 * dt };
            return RigidBodyMotion { sliding, turns, departure: Some(departure) };
        }
        let sticking = sigma * theta.sin() * g / 3.5;
        // Forces per unit mass.
        let force = if slip == 0.0 && sticking.abs() <= mu * normal {
            sticking
        } else if slip == 0.0 {
            mu * normal * sticking.signum()
        } else {
            -mu * normal * slip.signum()
        };
        let rate_before = theta_rate;
        theta_rate += (-sigma * g * theta.sin() + force) / l * dt;
        let slip_after =
            if slip == 0.0 && force == sticking { 0.0 } else { slip + (-sigma * g * theta.sin() + 3.5 * force) * dt };
        sliding += (force * 0.5 * (slip + slip_after)).abs() * dt;
        slip = if slip * slip_after < 0.0 { 0.0 } else { slip_after };
        theta += theta_rate * dt;
        if rate_before != 0.0 && rate_before * theta_rate <= 0.0 {
            turns.push((k as f64 + 1.0 - theta_rate / (theta_rate - rate_before)) * dt);
        }
    }
    RigidBodyMotion { sliding, turns, departure: None }
}

/// A sphere sliding with friction across a curved mesh: released at rest 14.5° up a trough of
/// R_c = 10 r with μ = 0.02 (e = 1, `fold_material`), it slides (sticking would need
/// tan θ / 3.5 = 0.074 of the normal force), spins up, sticks near the bottom where
/// tan θ < 3.5 μ and slides again, for 1 s. On the 100 mm strips of 1° facets, their friction
/// shared across each fold, as in the analytic drum of that radius, the work of sliding (83 % of
/// m g h by then) equals rigid-body theory's (`rigid_body_slide` at 10⁻⁷ s) within
/// 1 %, and each of the four turns comes within 5×10⁻³ of the period 2π sqrt(l / g) of theory's
/// (the contact's compliance and the facets' kicks to the undamped normal oscillation shift
/// where it sticks: measured up to 3.9×10⁻³ on the strips, 1.3×10⁻³ in the drum); linear and
/// Hertz, in the drum and on the strips. The energy it lost is the sliding work within 10⁻³ of
/// m g h.
#[test]
fn a_sphere_sliding_in_a_finely_tessellated_trough_loses_what_rigid_body_theory_says() {
    let (r, g, mu) = (RADIUS as f64, 9.81, 0.02);
    let runs = [
        (Law::Linear, Trough::Drum),
        (Law::Linear, Trough::Strips(1)),
        (Law::Hertz, Trough::Drum),
        (Law::Hertz, Trough::Strips(1)),
    ];
    for (law, trough) in runs {
        let rc = 10.0 * r;
        let label = format!("{law:?}, {trough:?}");
        let rocking = rock_in_trough(fold_material(law, mu), rc, trough, 1.0);
        let (angle, from_axis) = rocking.release;
        let theory = rigid_body_slide(Side::Concave, from_axis, mu, angle, 1.0, 1e-7);
        let (sliding, turns) = (theory.sliding / (g * from_axis * (1.0 - angle.cos())), theory.turns);
        let period = std::f64::consts::TAU * (from_axis / g).sqrt();
        let worst_turn = turns.iter().zip(&rocking.turns).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / period;
        // The energy only falls here, so its largest drift is what it lost by the end.
        let unaccounted = rocking.drift - rocking.sliding;
        println!(
            "{label}: sliding work {:.5e} of m g h, rigid-body theory {sliding:.5e} ({:+.2e}); {} turns, theory {}: \
             largest difference {worst_turn:.2e} of the period; energy lost less the sliding work {unaccounted:.2e}",
            rocking.sliding,
            rocking.sliding / sliding - 1.0,
            rocking.turns.len(),
            turns.len(),
        );
        assert!(unaccounted.abs() < 1e-3, "{label}: {unaccounted:.2e} of m g h lost but not to sliding");
        assert_eq!(rocking.turns.len(), turns.len(), "{label}: turns {:?} against {turns:?}", rocking.turns);
        assert!(rel(rocking.sliding, sliding) < 0.01, "{label}: sliding work {} of m g h", rocking.sliding);
        assert!(worst_turn < 5e-3, "{label}: a turn {worst_turn:.2e} of the period off");
    }
}

/// The surfaces a sphere leaves from the top of in `leave_the_top`, each of radius
/// `CONVEX_RADIUS` about y or about a point on the axis (0, 0, `CONVEX_AXIS_Z`).
#[derive(Clone, Copy, Debug)]
enum ConvexSurface {
    /// A stationary roll, the analytic cylinder.
    Roll,
    /// The roll as CAD tessellates it: 0.25° facets, each a strip of two triangles along y.
    Strips,
    /// A doubly curved mesh: a sphere's cap over a square grid of 0.25° of the radius in x and y,
    /// lifted onto the sphere (so 0.25° / cos θ along the path, 0.39° where it leaves), each square
    /// split by a diagonal; the path runs across the middle of a row of squares.
    Dome,
}

const CONVEX_RADIUS: f64 = 0.05;
/// The axis low enough in the tests' domain (z up to 0.06 m) for the sphere on top.
const CONVEX_AXIS_Z: f64 = -0.02;

impl ConvexSurface {
    /// The wall, and the triangles of a mesh.
    fn walls(self) -> (serde_json::Value, Option<Vec<[[f64; 3]; 3]>>) {
        let (rc, zc) = (CONVEX_RADIUS, CONVEX_AXIS_Z);
        let triangles = match self {
            ConvexSurface::Roll => {
                let roll = json!([{"name": "roll", "material": "w", "shape": {"type": "cylinder",
                    "axis_start": [0, -0.05, zc], "axis_end": [0, 0.05, zc], "radius": rc}}]);
                return (roll, None);
            }
            ConvexSurface::Strips => {
                trough_triangles(rc, 720, 1).into_iter().map(|t| t.map(|[x, y, z]| [x, y, zc - z])).collect()
            }
            ConvexSurface::Dome => {
                // Out to sin θ = 0.96 (74°), past where the sphere leaves.
                let spacing = rc * 0.25f64.to_radians();
                sphere_cap_triangles(rc, zc, 1.0, spacing, -20..(0.96 * rc / spacing) as i32, -7..6)
            }
        };
        (mesh_wall(mesh_stl("convex", &triangles)), Some(triangles))
    }
}

/// How a sphere released on a convex surface left it, at the last step its wall force fell to zero: the angle of
/// its centre from the top, its speed, the time, how far it had strayed from the plane y = 0, the
/// work of sliding and its energy's loss (springs included) less the work of sliding and damping,
/// both as fractions of the potential energy m g Δh it had given up; the wall impacts counted by
/// then and by the first time the force fell to zero, and where that was.
#[derive(Debug)]
struct Leaving {
    /// The start's angle from the top (over a facet it sits along the facet's normal).
    release: f64,
    angle: f64,
    speed: f64,
    time: f64,
    lateral: f64,
    sliding: f64,
    unaccounted: f64,
    impacts: u64,
    first: (f64, u64),
}

/// The sphere of these tests released at rest on top of `surface` at `theta0` from the top, in the
/// plane y = 0, resting at the overlap its weight's normal part presses, with contacts of
/// `material`; run until its centre is 1.2 rad from the top, well clear of the surface. Returns
/// also the world and the start, for the GPU's check.
fn leave_the_top(
    material: serde_json::Value,
    surface: ConvexSurface,
    theta0: f64,
) -> (Leaving, std::sync::Arc<granflow::world::World>, granflow::world::particles::NewParticle) {
    let (r, g, zc) = (RADIUS as f64, 9.81, CONVEX_AXIS_Z);
    let (walls, triangles) = surface.walls();
    let world = world(&base_case(material, [0.0, 0.0, -g], walls, 0.02));
    let mass = sphere(Vec3::ZERO, RADIUS, Vec3::ZERO).mass as f64;
    let resting = resting_on_wall(&world, mass * g * theta0.cos(), r);
    let (axis, up) = (glam::DVec3::new(0.0, 0.0, zc), glam::DVec3::new(theta0.sin(), 0.0, theta0.cos()));
    let at = match &triangles {
        None => axis + up * (CONVEX_RADIUS + r - resting.overlap),
        Some(mesh) => resting_over_facet(mesh, axis, up, r, resting.overlap, true),
    };
    let start = sphere(at.as_vec3(), RADIUS, Vec3::ZERO);
    let mut s = stepper(&world, &[start], 1);
    let mut totals = granflow::record::Totals::default();
    let energy = |s: &mut granflow::cpu::CpuStepper| energy_in_gravity(s.state(), mass, g);
    // The spring's energy at the start: the stepper reports it only once a step has evaluated the contact.
    let (e0, z0, dt) = (energy(&mut s) + resting.elastic_energy, start.position.z as f64, world.timing.dt);
    // The angle of a centre from the top: about the axis, or about the dome's centre.
    let from_top = |c: glam::DVec3| {
        let across = if matches!(surface, ConvexSurface::Dome) { c.y } else { 0.0 };
        c.x.hypot(across).atan2(c.z - zc)
    };
    let release = from_top(at);
    let mut left: Option<Leaving> = None;
    let mut touching = true;
    for k in 1..=(1.0 / dt) as usize {
        s.step(&mut totals).expect("no blow-up");
        let now = s.wall_forces()[0] != Vec3::ZERO;
        let c = centre(s.state(), 0);
        let angle = from_top(c);
        if touching && !now {
            let fallen = mass * g * (z0 - c.z);
            let first = left.as_ref().map_or((angle, totals.impacts), |earlier| earlier.first);
            left = Some(Leaving {
                release,
                angle,
                speed: s.state().particles.velocity[0].truncate().length() as f64,
                time: k as f64 * dt,
                lateral: c.y.abs(),
                sliding: totals.wall_sliding / fallen,
                unaccounted: ((e0 - energy(&mut s)) - totals.wall_sliding - totals.wall_damping) / fallen,
                impacts: totals.impacts,
                first,
            });
        }
        touching = now;
        if angle > 1.2 {
            return (left.expect("it left the surface"), world, start);
        }
    }
    panic!("{surface:?}: the sphere had not left after 1 s");
}

/// A sphere leaving the top of a stationary roll of R = 10 r, released at rest 5.125° from the top
/// (the mid-angle of a 0.25° facet; over the dome's facet, along its normal, within 0.02° of it),
/// frictionless and with μ = 0.3 and 1 (e = 0.5): rigid-body theory (`rigid_body_slide`, Convex)
/// has it roll until the friction needed, (2/7) m g sin θ, reaches μ N, then slide, and leave
/// where N falls to zero (frictionless at cos θ = (2/3) cos θ0, 48.39°; rolling throughout, as
/// theory gives at μ = 1000, at (10/17) cos θ0, 54.13°: both asserted within 10⁻⁴ rad of theory's
/// integration). On the analytic roll, on the roll tessellated in 0.25° strips (convex folds
/// crossed with friction, the spring handed from facet to facet) and on a doubly curved mesh of a
/// sphere of that radius (`ConvexSurface::Dome`, a diagonal crossed between every two folds), with
/// linear (k = 10⁴ N/m) and Hertz (E = 10⁸ Pa) contacts: it leaves at theory's angle within 0.25°
/// and speed within 1 %, its work of sliding within 1.5×10⁻⁴ of m g Δh of theory's (on the
/// analytic roll within 5 % of it), its energy lost less the work of sliding and damping within
/// 10⁻³ of m g Δh, within 10⁻⁶ m of the plane y = 0 it started in, and with no wall impact but the
/// first until its wall force first falls to zero. On the analytic roll with linear contacts the
/// angle comes within 0.05° and the speed within 10⁻³. The meshes let go early: where N falls below
/// the force of the facets' sagitta, k R (1 − cos(a/2)) with a the facet's angle along the path
/// (9 % of m g on the strips, about 20 % on the dome), the sphere hops from facet to facet. A Hertz
/// contact lets go late: its stiffness vanishes with its load. On the GPU the first 0.1 s on the
/// dome (linear, μ = 0.3) end in the CPU's state.
#[test]
fn a_sphere_leaving_the_top_of_a_convex_surface_departs_where_rigid_body_theory_says() {
    let (r, theta0) = (RADIUS as f64, 5.125f64.to_radians());
    let l = CONVEX_RADIUS + r;
    let leaves = |mu: f64, release: f64| {
        rigid_body_slide(Side::Convex, l, mu, release, 2.0, 1e-7).departure.expect("theory leaves the roll")
    };
    for (mu, ratio) in [(0.0, 2.0 / 3.0), (1e3, 10.0 / 17.0)] {
        let (angle, closed_form) = (leaves(mu, theta0).angle, (ratio * theta0.cos()).acos());
        assert!((angle - closed_form).abs() < 1e-4, "theory at μ = {mu}: {angle} rad against {closed_form} rad");
    }
    for mu in [0.0, 0.3, 1.0] {
        let runs = [Law::Linear, Law::Hertz].into_iter().flat_map(|law| {
            [ConvexSurface::Roll, ConvexSurface::Strips, ConvexSurface::Dome].map(|surface| (law, surface))
        });
        for (law, surface) in runs {
            let material = match law {
                Law::Linear => linear_material(1e4, 0.5, mu, 0.0),
                Law::Hertz => hertz_material(LAW_YOUNGS, 0.5, mu, 0.0),
            };
            let (left, world, start) = leave_the_top(material, surface, theta0);
            let theory = rigid_body_slide(Side::Convex, l, mu, left.release, 2.0, 1e-7);
            let Departure { angle, speed, time } = theory.departure.expect("theory leaves the roll");
            let sliding = theory.sliding / (9.81 * l * (left.release.cos() - angle.cos()));
            let label = format!("μ = {mu}, {law:?}, {surface:?}");
            let (first_angle, first_impacts) = left.first;
            println!(
                "  {label}: released at {:.4}°; theory leaves at {:.4}° at {speed:.5} m/s after {time:.5} s, sliding \
                 work {sliding:.4e} of m g Δh; leaves at {:.4}° ({:+.4}°) at {:.5} m/s ({:+.2e}) after {:.5} s, \
                 {:.1e} m off the plane; sliding work {:.4e} ({:+.2e}), energy lost less that and damping {:+.1e}; \
                 first let go at {:.4}° after {first_impacts} impact(s), {} by the last",
                left.release.to_degrees(),
                angle.to_degrees(),
                left.angle.to_degrees(),
                (left.angle - angle).to_degrees(),
                left.speed,
                left.speed / speed - 1.0,
                left.time,
                left.lateral,
                left.sliding,
                left.sliding - sliding,
                left.unaccounted,
                first_angle.to_degrees(),
                left.impacts
            );
            let analytic = matches!(surface, ConvexSurface::Roll);
            let (within, speed_within) =
                if analytic && matches!(law, Law::Linear) { (0.05, 1e-3) } else { (0.25, 1e-2) };
            assert!(
                (left.angle - angle).to_degrees().abs() < within,
                "{label}: left at {:.4}°",
                left.angle.to_degrees()
            );
            assert!(rel(left.speed, speed) < speed_within, "{label}: left at {} m/s", left.speed);
            assert!((left.sliding - sliding).abs() < 1.5e-4, "{label}: sliding work {:.4e} of m g Δh", left.sliding);
            if analytic && mu > 0.0 {
                assert!(rel(left.sliding, sliding) < 0.05, "{label}: sliding work {:.4e} of m g Δh", left.sliding);
            }
            assert!(left.unaccounted.abs() < 1e-3, "{label}: {:.2e} of m g Δh unaccounted", left.unaccounted);
            assert!(left.lateral < 1e-6, "{label}: {:.2e} m off its plane", left.lateral);
            assert_eq!(first_impacts, 1, "{label}: a fold crossed counted as an impact");
            if mu == 0.3 && matches!((law, surface), (Law::Linear, ConvexSurface::Dome)) {
                assert_gpu_follows_cpu(&world, start, (0.1 / world.timing.dt) as usize, &label, 0.1);
            }
        }
    }
}

/// Rigid-body theory of a sphere (radius r) rolling without slip in a cylinder, its centre on a
/// circle of radius `l`, released at rest at `theta0` from the bottom, against a rolling
/// resistance torque μ_r R_r N (`rolling` = μ_r R_r / r): its spin is l θ' / r, so
/// (7/5) l θ'' = −g sin θ − sign(θ') (μ_r R_r / r) (g cos θ + l θ'²), with N = m (g cos θ + l θ'²).
/// Integrated by symplectic Euler in f64 at `dt`. Returns the work of the torque over `seconds`
/// as a fraction of m g l (1 − cos θ0), and the times θ' changes sign.
fn rigid_body_roll_in_a_cylinder(l: f64, rolling: f64, theta0: f64, seconds: f64, dt: f64) -> (f64, Vec<f64>) {
    let g = 9.81;
    let (mut theta, mut rate, mut work) = (theta0, 0.0f64, 0.0f64);
    let mut turns = Vec::new();
    for k in 0..(seconds / dt) as usize {
        let resisting = rolling * (g * theta.cos() + l * rate * rate);
        // At rest the torque holds the sphere up to its cap; moving, it opposes the motion.
        let braking =
            if rate == 0.0 { (g * theta.sin()).clamp(-resisting, resisting) } else { resisting * rate.signum() };
        let before = rate;
        rate += (-g * theta.sin() - braking) / (1.4 * l) * dt;
        if before != 0.0 && before * rate <= 0.0 {
            turns.push((k as f64 + before / (before - rate)) * dt);
            rate = 0.0;
        }
        work += resisting * l * 0.5 * (before.abs() + rate.abs()) * dt;
        theta += rate * dt;
    }
    (work / (g * l * (1.0 - theta0.cos())), turns)
}

/// A sphere rolling in a drum of R_c = 10 r against rolling friction (μ_r = 0.01, μ = 0.5, e = 1,
/// no rolling damping, linear k_n = 10⁵ N/m, resting 1.3×10⁻⁷ m deep), released at rest 14.5° up,
/// loses 56 % of m g h in 1 s (three turns). The work of its rolling
/// torque equals rigid-body theory's (`rigid_body_roll_in_a_cylinder`, with R_r the concave
/// contact's r sqrt(R_c / (R_c − r))) within 1 %, each turn comes within 2×10⁻³ of the period
/// of theory's, and the energy lost is that work within 10⁻³ of m g h. The EPSD spring rewinds
/// over 2 M_max / k_r = 2.2×10⁻³ rad of the sphere's turn after each reversal, about 0.06 % of a
/// half swing. Before the curved surface was held about the cell, its distance from the axis rounded
/// to R_c's ulp (3.7×10⁻⁹ m, 3 % of the overlap), and the jitter reversed the sphere's velocity
/// twice more near its turns (5 turns; the work −5.4×10⁻⁴ from theory's).
#[test]
fn a_sphere_rolling_in_a_drum_against_rolling_friction_loses_what_rigid_body_theory_says() {
    let (r, rc, rolling) = (RADIUS as f64, 10.0 * RADIUS as f64, 0.01);
    let mut material = linear_material(1e5, 1.0, 0.5, rolling);
    material["rolling_damping"] = json!(0.0);
    let rocking = rock_in_trough(material, rc, Trough::Drum, 1.0);
    let (angle, from_axis) = rocking.release;
    let rolling_radius = r * (rc / (rc - r)).sqrt();
    let (work, turns) = rigid_body_roll_in_a_cylinder(from_axis, rolling * rolling_radius / r, angle, 1.0, 1e-7);
    let period = std::f64::consts::TAU * (1.4 * from_axis / 9.81).sqrt();
    let worst_turn = turns.iter().zip(&rocking.turns).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / period;
    let unaccounted = rocking.drift - rocking.sliding;
    println!(
        "rolling work {:.5e} of m g h, rigid-body theory {work:.5e} ({:+.2e}); {} turns, theory {}: largest \
         difference {worst_turn:.2e} of the period; energy lost less that work {unaccounted:.2e}",
        rocking.sliding,
        rocking.sliding / work - 1.0,
        rocking.turns.len(),
        turns.len()
    );
    assert_eq!(rocking.turns.len(), turns.len(), "turns {:?} against {turns:?}", rocking.turns);
    assert!(rel(rocking.sliding, work) < 0.01, "rolling work {} of m g h", rocking.sliding);
    assert!(worst_turn < 2e-3, "a turn {worst_turn:.2e} of the period off");
    assert!(unaccounted.abs() < 1e-3, "{unaccounted:.2e} of m g h lost but not to rolling friction");
}

/// The force on the first wall averaged over `average` steps after `settle` steps.
fn average_wall_force(s: &mut granflow::cpu::CpuStepper, settle: usize, average: usize) -> glam::DVec3 {
    step(s, settle);
    let mut force = glam::DVec3::ZERO;
    for _ in 0..average {
        step(s, 1);
        force += s.wall_forces()[0].as_dvec3() / average as f64;
    }
    force
}

#[test]
fn a_sphere_crossing_mesh_edges_moves_as_on_a_plane() {
    for law in LAWS {
        // Thrown along the floor, a sphere slides, then rolls (μ 0.4, μ_r 0.05) over some 55 mm of a
        // mesh of 1 cm triangles. Each time it crosses an edge the contact passes to the next triangle
        // with its spring (the same wall) and is no new impact, so its path is the path on a plane.
        let stl = flat_mesh_stl("crossing", -0.05, -0.05, 0.1, 0.0, 10);
        let run = |walls: serde_json::Value| {
            let world = world(&base_case(law.material(0.5, 0.4, 0.05), [0.0, 0.0, -9.81], walls, 0.02));
            let start = sphere(Vec3::new(-0.04, -0.025, RADIUS), RADIUS, Vec3::new(0.4, 0.25, 0.0));
            let mut s = stepper(&world, &[start], 1);
            let mut totals = granflow::record::Totals::default();
            let mut triangles = std::collections::BTreeSet::new();
            for _ in 0..(0.15 / world.timing.dt) as usize {
                s.step(&mut totals).expect("no blow-up");
                triangles
                    .extend(s.state().particles.wall_contacts.iter().map(|c| c.primitive).filter(|&p| p != u32::MAX));
            }
            let st = s.state();
            let p = &st.particles;
            (centre(st, 0), p.velocity[0].truncate(), p.angular_velocity[0].truncate(), totals.impacts, triangles)
        };
        let (x_plane, v_plane, w_plane, impacts_plane, _) = run(floor_plane());
        let (x_mesh, v_mesh, w_mesh, impacts_mesh, triangles) = run(mesh_wall(stl));
        println!("{law:?}: plane: x {x_plane:?}, v {v_plane:?}, ω {w_plane:?}, {impacts_plane} impact(s)");
        println!(
            "{law:?}: mesh:  x {x_mesh:?}, v {v_mesh:?}, ω {w_mesh:?}, {impacts_mesh} impact(s) over {} triangles",
            triangles.len()
        );
        assert!(triangles.len() >= 10, "crossed {} triangles", triangles.len());
        assert_eq!((impacts_plane, impacts_mesh), (1, 1), "the touch-down is the only impact");
        // A spring lost at a crossing would cost the rolling resistance a step or more each time:
        // about 1e-4 of the speed over these crossings, and 5e-5 r of the path. (The mesh's vertices,
        // 1 cm from the centre, are moved to it with roundings of 1e-9 m that tilt its normal by
        // 2e-7: 1.2e-5 r of the path, where the plane's normal is exact.)
        assert!((x_mesh - x_plane).length() < 2e-5 * RADIUS as f64, "position");
        assert!((v_mesh - v_plane).length() < 1e-5 * v_plane.length(), "velocity");
        assert!((w_mesh - w_plane).length() < 1e-5 * w_plane.length(), "spin");
    }
}

#[test]
fn resting_sphere_on_a_mesh_carries_its_weight() {
    for law in LAWS {
        let stl = flat_mesh_stl("resting-mesh", -0.05, -0.05, 0.1, 0.0, 10);
        let walls = json!([{"name": "mesh", "material": "w", "shape": {"type": "stl", "file": stl}}]);
        let world = world(&base_case(law.material(0.5, 0.4, 0.05), [0.0, 0.0, -9.81], walls, 0.02));
        // On a vertex shared by six triangles. At rest its overlap still moves by a unit in the last
        // place of the radius (4.7e-10 m, 0.4 % of m g / k_n) around the static one, so the force on
        // the mesh cycles by as much about the weight: its average over 2,000 steps carries the weight.
        let mut s = stepper(&world, &[sphere(Vec3::new(0.0, 0.0, RADIUS), RADIUS, Vec3::ZERO)], 1);
        let force = average_wall_force(&mut s, 18_000, 2_000);
        let weight = s.state().particles.velocity[0].w as f64 * 9.81;
        println!("{law:?}: wall force {force:?} (average of 2,000 steps), weight {weight}");
        assert!(rel(-force.z, weight) < 1e-4 && force.x.abs().max(force.y.abs()) < 1e-6 * weight);
    }
}

#[test]
fn belt_brings_a_resting_particle_to_belt_speed() {
    for law in LAWS {
        let belt_speed = 0.5f32;
        let walls = json!([{"name": "belt", "material": "w", "shape": {"type": "plane", "point": [0.1, 0, 0], "normal": [0, 0, 1],
        "size": [0.4, 0.1], "length_direction": [1, 0, 0], "surface_velocity": [belt_speed, 0, 0]}}]);
        // Friction first spins the sphere up (it rolls at 2/7 of the belt speed), then rolling
        // resistance brings it to the belt speed at 5/7 μ_r g: about 0.17 s with μ_r = 0.3.
        let world = world(&base_case(law.material(0.5, 0.4, 0.3), [0.0, 0.0, -9.81], walls, 0.02));
        let mut s = stepper(&world, &[sphere(Vec3::new(-0.04, 0.0, RADIUS), RADIUS, Vec3::ZERO)], 1);
        step(&mut s, (0.4 / world.timing.dt) as usize);
        let p = &s.state().particles;
        let (v, w) = (p.velocity[0].truncate(), p.angular_velocity[0].truncate());
        println!("{law:?}: particle velocity {v:?}, spin {w:?}");
        assert!(rel(v.x as f64, belt_speed as f64) < 0.005, "v_x = {}", v.x);
        // Carried, not rolling: the contact point moves with the belt.
        assert!((w * RADIUS).length() < 0.005 * belt_speed);
    }
}

#[test]
fn drum_carries_a_particle_at_its_surface_speed() {
    for law in LAWS {
        // A drum of radius 50 mm about y turning at 0.2 m/s surface speed: the sphere is lifted until
        // it rolls on the spot at the angle where the rolling torque holds it,
        // tan θ = μ_r R_r / r with R_r = r sqrt(R_c / (R_c - r)) for the concave surface (physics.md,
        // section 7).
        let (drum, surface_speed, rolling) = (0.05f64, 0.2f64, 0.1f64);
        let walls = json!([{"name": "drum", "material": "w", "shape": {"type": "cylinder", "axis_start": [0, -0.05, 0],
        "axis_end": [0, 0.05, 0], "radius": drum, "surface_speed": surface_speed, "contact": "inside"}}]);
        let world = world(&base_case(law.material(0.5, 0.6, rolling), [0.0, 0.0, -9.81], walls, 0.02));
        let r = RADIUS as f64;
        let expected = (rolling * (drum / (drum - r)).sqrt()).atan();
        // Start at the equilibrium angle, spinning so its surface moves with the drum's
        // (ω_p r = ω_d R_c); the contact springs build up within microseconds and it must stay there.
        let (sin, cos) = (expected.sin() as f32, expected.cos() as f32);
        // The drum turns about +y, so its lowest point moves towards -x and lifts the sphere there.
        let start = Vec3::new(-sin, 0.0, -cos) * (drum as f32 - RADIUS);
        let mut s = stepper(&world, &[sphere(start, RADIUS, Vec3::ZERO)], 1);
        s.state_mut().particles.angular_velocity[0] = Vec3::new(0.0, (surface_speed / r) as f32, 0.0).extend(0.0);
        let mut worst = 0.0f64;
        for _ in 0..(0.5 / world.timing.dt) as usize {
            step(&mut s, 1);
            let x = s.state().particles.position[0];
            worst = worst.max(rel((-x.x as f64).atan2(-x.z as f64), expected));
        }
        let p = &s.state().particles;
        let (x, v, w) = (p.position[0].truncate(), p.velocity[0].truncate(), p.angular_velocity[0].truncate());
        let theta = (-x.x as f64).atan2(-x.z as f64);
        // Surface velocity of the particle at the contact point against the drum's there.
        let normal = Vec3::new(x.x, 0.0, x.z).normalize();
        let drum_omega = Vec3::new(0.0, (surface_speed / drum) as f32, 0.0);
        let contact = x + normal * RADIUS;
        let slip = (v + w.cross(normal * RADIUS)) - drum_omega.cross(contact - Vec3::new(0.0, contact.y, 0.0));
        println!(
            "{law:?}: θ = {:.4}° (theory {:.4}°), centre speed {:.2e}, slip {:.2e} m/s",
            theta.to_degrees(),
            expected.to_degrees(),
            v.length(),
            slip.length()
        );
        println!("{law:?}: largest deviation from the equilibrium angle over 0.5 s: {:.3} %", worst * 100.0);
        assert!(worst < 0.01 && rel(theta, expected) < 0.01);
        assert!((slip.length() as f64) < 0.01 * surface_speed);
    }
}

#[test]
fn impacts_on_a_roll_and_on_a_drum_from_both_sides_follow_hertz_with_the_curved_contact_radius() {
    // Elastic Hertz impacts at 0.5 m/s on the outside of a roll of the sphere's radius, and on the
    // inside and the outside of a drum of twice it (a drum is a shell, two-sided like a mesh): the
    // peak overlap is (15 m v0² / (16 E* sqrt(R*)))^(2/5) with R* = r sqrt(R_c / (R_c ± r))
    // (physics.md, section 7), + on the convex side, - on the concave one: 7.2 % deeper, 6.7 %
    // shallower and 4.1 % deeper than on a plane; the contact lasts 2.94328 δ_max / v0 and the
    // sphere leaves at v0. Before drums were two-sided, a sphere passed into a drum's outside
    // unopposed and the run stopped at 5 % overlap.
    let (youngs, poisson, v0) = (1e8f64, 0.3f64, 0.5f64);
    let r = RADIUS as f64;
    for (contact, roll, from_outside) in [("outside", r, true), ("inside", 2.0 * r, false), ("inside", 2.0 * r, true)] {
        let walls = json!([{"name": "roll", "material": "w", "shape": {"type": "cylinder", "axis_start": [0, -0.05, 0],
            "axis_end": [0, 0.05, 0], "radius": roll, "contact": contact}}]);
        let world = world(&base_case(hertz_material(youngs, 1.0, 0.0, 0.0), [0.0; 3], walls, 0.005));
        let (start, velocity, r_eff) = if from_outside {
            (roll + r + 1e-4, -v0, r * (roll / (roll + r)).sqrt())
        } else {
            (0.0, -v0, r * (roll / (roll - r)).sqrt())
        };
        let p = sphere(Vec3::new(0.0, 0.0, start as f32), RADIUS, Vec3::new(0.0, 0.0, velocity as f32));
        let mut s = stepper(&world, &[p], 1);
        let overlap = |x: Vec3| {
            let axial = (x.x as f64).hypot(x.z as f64);
            if from_outside { roll + r - axial } else { axial + r - roll }
        };
        let dt = world.timing.dt as f64;
        let (mut deepest, mut steps_touching) = (0.0f64, 0usize);
        for _ in 0..(0.03 / dt) as usize {
            step(&mut s, 1);
            let d = overlap(s.state().particles.position[0].truncate());
            deepest = deepest.max(d);
            steps_touching += usize::from(d > 0.0);
            if d < 0.0 && steps_touching > 0 {
                break;
            }
        }
        let mass = s.state().particles.velocity[0].w as f64;
        let e_star = youngs / (2.0 * (1.0 - poisson * poisson));
        let expected = (15.0 * mass * v0 * v0 / (16.0 * e_star * r_eff.sqrt())).powf(0.4);
        let duration = steps_touching as f64 * dt;
        let rebound = s.state().particles.velocity[0].truncate().length() as f64;
        let side = if from_outside { "from outside" } else { "from inside" };
        println!(
            "{contact} R_c = {roll}, {side}: δ_max {deepest:.5e} m (Hertz {expected:.5e}), t_c {duration:.5e} s (Hertz {:.5e}), rebound {rebound:.5} m/s",
            2.94328 * expected / v0
        );
        assert!(rel(deepest, expected) < 0.01, "{contact} {side}: peak overlap");
        assert!(rel(duration, 2.94328 * expected / v0) < 0.02, "{contact} {side}: contact duration");
        assert!(rel(rebound, v0) < 0.01, "{contact} {side}: rebound speed");
    }
}

/// An elastic Hertz impact at v0 = 0.5 m/s, head-on along `normal` onto `point` of a cylinder
/// (`contact` "outside": a roll, "inside": a drum) of radius 2r about y from y = -end to y = end:
/// the peak overlap is Hertz's for the contact radius `r_eff` within 1 %, and the sphere leaves
/// along the normal at v0 within 1 %, its centre beyond the end throughout. On the GPU (lavapipe
/// in CI) the same impact ends in the CPU's state (`assert_gpu_follows_cpu`).
fn head_on_impact_at_a_cylinder_end(contact: &str, point: glam::DVec3, normal: glam::DVec3, r_eff: f64) {
    let (youngs, poisson, v0) = (1e8f64, 0.3f64, 0.5f64);
    let (r, roll, end) = (RADIUS as f64, 2.0 * RADIUS as f64, 0.05f64);
    let walls = json!([{"name": "roll", "material": "w", "shape": {"type": "cylinder", "axis_start": [0, -end, 0],
        "axis_end": [0, end, 0], "radius": roll, "contact": contact}}]);
    let world = world(&base_case(hertz_material(youngs, 1.0, 0.0, 0.0), [0.0; 3], walls, 0.005));
    let start = point + normal * (r + 1e-4);
    let p = sphere(start.as_vec3(), RADIUS, (-normal * v0).as_vec3());
    let overlap = |x: Vec3| r - x.as_dvec3().distance(point);
    let dt = world.timing.dt as f64;
    let steps = (0.03 / dt) as usize;
    let mut s = stepper(&world, &[p], 1);
    let mut deepest = 0.0f64;
    for _ in 0..steps {
        step(&mut s, 1);
        let x = s.state().particles.position[0].truncate();
        deepest = deepest.max(overlap(x));
        assert!(x.y as f64 > end, "the centre stays beyond the end: {x}");
        if deepest > 0.0 && overlap(x) < 0.0 {
            break;
        }
    }
    let mass = s.state().particles.velocity[0].w as f64;
    let e_star = youngs / (2.0 * (1.0 - poisson * poisson));
    let expected = (15.0 * mass * v0 * v0 / (16.0 * e_star * r_eff.sqrt())).powf(0.4);
    let rebound = s.state().particles.velocity[0].truncate().as_dvec3();
    println!("{contact} cylinder at {point}: δ_max {deepest:.5e} m (Hertz {expected:.5e}), rebound {rebound} m/s");
    assert!(rel(deepest, expected) < 0.01, "peak overlap {deepest:.4e} m against {expected:.4e} m");
    assert!((rebound - normal * v0).length() < 0.01 * v0, "rebound {rebound} m/s");
    assert_gpu_follows_cpu(&world, p, s.state().step as usize, &format!("{contact} cylinder at {point}"), v0 as f32);
}

/// The rim, head-on along its normal at 45° to the axis: an edge of the cylinder whose contact
/// radius is R* = r sqrt(R_c / (R_c + r cos 45°)), the end's circle seen along the normal
/// (`cpu::contacts::wall_contact_radius`). Without rim contacts the sphere passed into the roll
/// unopposed (it used to reach half its radius in overlap once its centre crossed the end plane,
/// and the run stopped).
#[test]
fn an_impact_on_the_rim_of_a_roll_follows_hertz() {
    let (r, roll) = (RADIUS as f64, 2.0 * RADIUS as f64);
    let normal = glam::DVec3::new(0.0, 1.0, 1.0).normalize();
    let r_eff = r * (roll / (roll + r * normal.z)).sqrt();
    head_on_impact_at_a_cylinder_end("outside", glam::DVec3::new(0.0, 0.05, roll), normal, r_eff);
}

/// A drum's rim, head-on at 45° to the axis from outside its radius and from within it: the edge
/// is convex along the end's circle from outside, R* = r sqrt(R_c / (R_c + r cos 45°)), and
/// concave from within, r sqrt(R_c / (R_c - r cos 45°)). Before the drum's shell was two-sided,
/// its rim took the concave radius from both sides (from outside: δ_max 10.4 % short).
#[test]
fn impacts_on_the_rim_of_a_drum_from_both_sides_follow_hertz() {
    let (r, roll) = (RADIUS as f64, 2.0 * RADIUS as f64);
    let rim = glam::DVec3::new(0.0, 0.05, roll);
    let outward = glam::DVec3::new(0.0, 1.0, 1.0).normalize();
    head_on_impact_at_a_cylinder_end("inside", rim, outward, r * (roll / (roll + r * outward.z)).sqrt());
    let inward = glam::DVec3::new(0.0, 1.0, -1.0).normalize();
    head_on_impact_at_a_cylinder_end("inside", rim, inward, r * (roll / (roll + r * inward.z)).sqrt());
}

/// The end disc, head-on along the axis halfway out from it: a roll is solid, and its end is flat
/// (R* = r). Before, the ends were open: a sphere there met the rim from within the roll's radius,
/// at the rim's nearest point instead of the disc's.
#[test]
fn an_impact_on_the_end_disc_of_a_roll_follows_hertz() {
    let (r, roll) = (RADIUS as f64, 2.0 * RADIUS as f64);
    head_on_impact_at_a_cylinder_end("outside", glam::DVec3::new(0.5 * roll, 0.05, 0.0), glam::DVec3::Y, r);
}

/// A frictionless elastic Hertz sphere grazing a cylinder of radius R_c = 2 r about y from
/// y = -end to y = end (`contact` as in the case file) from `start` at `velocity`, 0.5 m/s along
/// the surface and 0.02 m/s into it: its contact passes over the cylinder's end through `features`,
/// and it leaves with the kinetic energy it came with, within 1 % of that of its approach,
/// ½ m v_n². On the GPU the sphere leaves with the CPU's velocity.
fn graze_over_an_end(contact: &str, start: Vec3, velocity: Vec3, features: [u32; 2]) {
    let (drum, end) = (2.0 * RADIUS as f64, 0.05f64);
    let walls = json!([{"name": "cylinder", "material": "w", "shape": {"type": "cylinder", "axis_start": [0, -end, 0],
        "axis_end": [0, end, 0], "radius": drum, "contact": contact}}]);
    let world = world(&base_case(hertz_material(1e8, 1.0, 0.0, 0.0), [0.0; 3], walls, 0.005));
    let p = sphere(start, RADIUS, velocity);
    let mut s = stepper(&world, &[p], 1);
    let mass = s.state().particles.velocity[0].w as f64;
    let kinetic = |v: Vec3| 0.5 * mass * v.as_dvec3().length_squared();
    let before = kinetic(p.velocity);
    let (mut seen, mut steps) = (Vec::new(), 0usize);
    loop {
        step(&mut s, 1);
        steps += 1;
        let slot = s.state().particles.wall_contacts[0];
        if slot.primitive != u32::MAX && seen.last() != Some(&slot.feature) {
            seen.push(slot.feature);
        }
        if slot.primitive == u32::MAX && !seen.is_empty() {
            break;
        }
        assert!(steps < 100_000, "the sphere is still touching after {steps} steps");
    }
    let v = s.state().particles.velocity[0].truncate();
    let approach = 0.5 * mass * 0.02f64.powi(2);
    let change = kinetic(v) - before;
    println!(
        "{contact}: features {seen:?} over {steps} steps; kinetic energy {before:.6e} J -> {:.6e} J, change {:.3e} of ½ m v_n²; v {v} m/s",
        kinetic(v),
        change / approach
    );
    assert_eq!(seen, features, "the features the contact passes through");
    assert!(change.abs() < 0.01 * approach, "kinetic energy changed by {change:.3e} J, ½ m v_n² = {approach:.3e} J");
    assert!(s.state().particles.angular_velocity[0].truncate().length() == 0.0, "frictionless: no spin");
    assert_gpu_follows_cpu(&world, p, steps, contact, velocity.length());
}

/// Grazing a drum's outside along its axis, from the curved surface onto the rim as the centre
/// crosses the end, first touch 0.25 mm short of it (the contact lasts about 1 ms, 0.5 mm of
/// travel). Before the drum's shell was two-sided the sphere met nothing outside it until its
/// centre passed the end, then the rim with all the overlap it had reached: it left with 2.97
/// times the approach's energy more than it came with.
#[test]
fn a_sphere_grazing_a_drum_over_its_end_keeps_its_energy() {
    use granflow::layout::{FEATURE_EDGE, FEATURE_FACE};
    let start = Vec3::new(0.0, 0.05 - 2.5e-4, 3.0 * RADIUS);
    graze_over_an_end("inside", start, Vec3::new(0.0, 0.5, -0.02), [FEATURE_FACE, FEATURE_EDGE]);
}

/// Grazing a roll's end disc outwards, from the disc onto the rim as the centre's distance from
/// the axis passes R_c, first touch 0.25 mm short of it.
#[test]
fn a_sphere_grazing_a_roll_over_the_rim_of_its_end_keeps_its_energy() {
    use granflow::layout::{FEATURE_DISC, FEATURE_EDGE};
    let start = Vec3::new(2.0 * RADIUS - 2.5e-4, 0.05 + RADIUS, 0.0);
    graze_over_an_end("outside", start, Vec3::new(0.5, -0.02, 0.0), [FEATURE_DISC, FEATURE_EDGE]);
}

#[test]
fn two_rolls_joined_end_to_end_act_as_one() {
    for law in LAWS {
        // Two coaxial rolls of R = 2 r meeting at y = 0 against one roll spanning both: a sphere
        // pressed 3 % of r into the top at and near the joint touches the one roll's curved surface,
        // and the joined rolls' surface of one and the rim of the other (within 0.24 r of the joint).
        // The rim's overlap is the part their solids share, taken back (physics.md, section 7), so
        // the force is the one roll's. Summed, the rim's contact added up to its whole force (at the
        // joint, twice the force).
        let roll = 2.0 * RADIUS as f64;
        let cylinder = |name: &str, from: f64, to: f64| {
            json!({"name": name, "material": "w", "shape": {"type": "cylinder", "axis_start": [0, from, 0],
            "axis_end": [0, to, 0], "radius": roll, "contact": "outside"}})
        };
        let one = json!([cylinder("roll", -0.05, 0.05)]);
        let joined = json!([cylinder("left", -0.05, 0.0), cylinder("right", 0.0, 0.05)]);
        let force = |walls: &serde_json::Value, y: f32| {
            let world = world(&base_case(law.material(0.5, 0.4, 0.05), [0.0; 3], walls.clone(), 0.02));
            let p = sphere(Vec3::new(0.0, y, roll as f32 + 0.97 * RADIUS), RADIUS, Vec3::new(0.1, 0.05, -0.1));
            let mut s = stepper(&world, &[p], 1);
            step(&mut s, 3);
            s.state().particles.force[0].truncate()
        };
        for y in [0.0, 0.1, -0.1, 0.2, 0.5].map(|f| f * RADIUS) {
            let (f_one, f_joined) = (force(&one, y), force(&joined, y));
            println!("{law:?}: y = {y:+.5} m: one roll {f_one}, joined {f_joined} N");
            assert!((f_joined - f_one).length() <= 1e-4 * f_one.length(), "at y = {y}: {f_joined} N against {f_one} N");
        }
    }
}

#[test]
fn a_sphere_on_two_close_bars_touches_both_in_full() {
    for law in LAWS {
        // Two parallel bars (rolls of R = 0.1 r along y, axes 0.21 r apart, a grizzly's or an idler
        // set's scale against a large lump) and a sphere pressed 2 % of r into both: the two contacts'
        // normals are 11° apart, so their tangent half-spaces share a wedge within the sphere, but it
        // lies in the gap between the bars, in neither solid: the force is the sum of the two bars'
        // alone within 10⁻⁵. Taking the wedge back regardless (as a first version of the rule did)
        // cut the support by 39 %.
        let r = RADIUS as f64;
        let (bar, half_gap) = (0.1 * r, 0.105 * r);
        let cylinder = |name: &str, x: f64| {
            json!({"name": name, "material": "w", "shape": {"type": "cylinder", "axis_start": [x, -0.05, 0],
            "axis_end": [x, 0.05, 0], "radius": bar, "contact": "outside"}})
        };
        let height = ((r + bar - 0.02 * r).powi(2) - half_gap * half_gap).sqrt() as f32;
        let force = |walls: serde_json::Value| {
            let world = world(&base_case(law.material(0.5, 0.4, 0.05), [0.0; 3], walls, 0.02));
            let p = sphere(Vec3::new(0.0, 0.0, height), RADIUS, Vec3::new(0.05, 0.1, -0.02));
            let mut s = stepper(&world, &[p], 1);
            // One step: the sphere has moved as far in every set-up (its first force is the first
            // step's), so the forces add up exactly where the contacts are independent.
            step(&mut s, 1);
            s.state().particles.force[0].truncate()
        };
        let both = force(json!([cylinder("left", -half_gap), cylinder("right", half_gap)]));
        let apart = force(json!([cylinder("left", -half_gap)])) + force(json!([cylinder("right", half_gap)]));
        println!("{law:?}: two bars: {both} N, each alone summed: {apart} N");
        assert!((both - apart).length() <= 1e-5 * apart.length(), "{both} N against {apart} N");
    }
}

#[test]
fn a_roll_turning_at_rpm_spins_a_sphere_on_it_up_to_rolling() {
    for law in LAWS {
        // A roll of radius 50 mm about +y at 60/(2π) rpm (1 rad/s): its top moves at V = 0.05 m/s
        // along +x (right-hand rule). A sphere set down on the top slides until it rolls, after
        // 2 V / (7 μ g) = 3.6 ms, leaving at 2/7 V with ω = −5/2 v / r about y (angular momentum about
        // the contact point is conserved, as on a belt). It is read at 6 ms, when rolling off the top
        // has sped it up by about 0.1 % (0.7 % by 12 ms).
        let (roll, rpm, mu) = (0.05f64, 60.0 / std::f64::consts::TAU, 0.4f64);
        let walls = json!([{"name": "roll", "material": "w", "shape": {"type": "cylinder", "axis_start": [0, -0.05, -roll],
        "axis_end": [0, 0.05, -roll], "radius": roll, "rpm": rpm}}]);
        let mut case = base_case(law.material(0.5, mu, 0.0), [0.0, 0.0, -9.81], walls, 0.02);
        case["domain"] = json!({"min": [-0.12, -0.12, -0.12], "max": [0.12, 0.12, 0.06]});
        let world = world(&case);
        let mut s = stepper(&world, &[sphere(Vec3::new(0.0, 0.0, RADIUS), RADIUS, Vec3::ZERO)], 1);
        step(&mut s, (0.006 / world.timing.dt as f64) as usize);
        let p = &s.state().particles;
        let (v, w) = (p.velocity[0].truncate(), p.angular_velocity[0].truncate());
        let surface_speed = roll * rpm * std::f64::consts::TAU / 60.0;
        println!("{law:?}: v {v:?}, ω {w:?}; 2/7 V = {:.6e} m/s", 2.0 / 7.0 * surface_speed);
        assert!(rel(v.x as f64, 2.0 / 7.0 * surface_speed) < 0.01, "v_x = {}", v.x);
        assert!(rel(w.y as f64, -2.5 * v.x as f64 / RADIUS as f64) < 0.01, "ω_y = {}", w.y);
    }
}

/// A fill box and an inflow box that cross a wall (a tilted plane, both sides) leave empty the
/// positions whose sphere would overlap it: every particle placed lies at least its radius from
/// the plane, the fill keeps exactly the lattice positions that do (counted on the same fill
/// without the wall), and the skipped ones are warned about. Overlapping placements used to blow
/// up at the first step with advice about the stiffness.
#[test]
fn fills_and_inflows_leave_positions_overlapping_walls_empty() {
    let normal = glam::DVec3::new(0.5, 0.0, 1.0).normalize();
    let tilted = json!([{"name": "tilted", "material": "w",
        "shape": {"type": "plane", "point": [0, 0, 0], "normal": normal.to_array()}}]);
    let mut case = base_case(linear_material(1e4, 0.5, 0.3, 0.0), [0.0, 0.0, -9.81], tilted, 0.02);
    // The fill at y < 0, the inflow at y > 0: the plane crosses both boxes.
    case["particle_sets"][0]["fill"] = json!({"min": [-0.05, -0.05, -0.05], "max": [0.05, -0.002, 0.05]});
    case["inflows"] = json!([{"particle_set": "p", "region": {"type": "box", "min": [-0.05, 0.002, -0.05],
        "max": [0.05, 0.05, 0.05]}, "count_rate": 2e4, "stop": 1.0}]);
    let clearance = |p: Vec3| (p.as_dvec3().dot(normal)).abs();
    let mut no_wall = case.clone();
    no_wall["walls"] = json!([]);
    let lattice = world(&no_wall).initial.position.clone();
    // Touching to within the tolerance counts as clear (f32 rounding of a lattice laid out from a wall).
    let touching = 1.0 - granflow::world::walls::TOUCHING_TOLERANCE;
    let clear = lattice.iter().filter(|p| clearance(p.truncate()) >= touching * p.w as f64).count();
    let w = world(&case);
    let placed = &w.initial.position;
    assert!(clear > 0 && clear < lattice.len(), "the plane should cross the fill: {clear} of {}", lattice.len());
    assert_eq!(placed.len(), clear, "the fill keeps exactly the positions clear of the plane");
    assert!(placed.iter().all(|p| clearance(p.truncate()) >= touching * p.w as f64));
    let warning =
        format!("{} lattice sites overlap walls and stay empty (the first wall `tilted`)", lattice.len() - clear);
    assert!(w.warnings.iter().any(|m| m.contains(&warning)), "{:?}", w.warnings);
    // A count counts the particles placed: the lattice keeps filling past the empty sites, and a
    // random fill draws again, to the count asked.
    for (arrangement, count) in [("lattice", clear), ("random", clear / 2)] {
        let mut counted = case.clone();
        counted["particle_sets"][0]["fill"]["arrangement"] = json!(arrangement);
        counted["particle_sets"][0]["fill"]["count"] = json!(count);
        let placed = world(&counted).initial.position.clone();
        assert_eq!(placed.len(), count, "{arrangement} fill");
        assert!(placed.iter().all(|p| clearance(p.truncate()) >= touching * p.w as f64), "{arrangement} fill");
    }

    let mut state = granflow::cpu::initial_state(&w);
    state.time = 0.005;
    let mut warnings = Vec::new();
    let present = state.particles.position.clone();
    let inserted = state.take_inflow(&w, &present, &mut warnings);
    assert!(inserted.len() >= 50, "the inflow inserted {} particles", inserted.len());
    for (p, _) in &inserted {
        assert!(
            clearance(p.position) >= touching * p.radius as f64,
            "an inflow particle overlaps the plane: {:?}",
            p.position
        );
    }
}
