//! Wall contacts: a flat mesh of many triangles acts exactly as one plane (no double counting at
//! shared edges and vertices), a belt brings a resting particle to belt speed, and a rotating drum
//! carries a particle at its surface speed.

mod support;

use glam::Vec3;
use granflow::stepper::Stepper;
use serde_json::json;
use support::*;

const RADIUS: f32 = 0.005;

/// Force and torque on a sphere pressed into the floor at (x, y) with a sliding velocity.
fn pressed(walls: serde_json::Value, x: f32, y: f32) -> (Vec3, Vec3, usize) {
    let world = world(&base_case(linear_material(1e5, 0.5, 0.4, 0.05), [0.0; 3], walls, 0.02));
    let p = sphere(Vec3::new(x, y, 0.97 * RADIUS), RADIUS, Vec3::new(0.3, -0.2, -0.1));
    let mut s = stepper(&world, &[p], 1);
    step(&mut s, 3);
    let st = s.state();
    let contacts = st.particles.wall_contacts.iter().filter(|c| c.primitive != u32::MAX).count();
    (st.particles.force[0].truncate(), st.particles.torque[0].truncate(), contacts)
}

#[test]
fn flat_mesh_equals_a_plane() {
    let stl = flat_mesh_stl("flat-mesh", -0.05, -0.05, 0.1, 0.0, 10);
    let mesh = json!([{"name": "mesh", "material": "w", "shape": {"type": "stl", "file": stl}}]);
    // Face interior, a shared edge, a vertex shared by six triangles, a diagonal edge.
    for (x, y) in [(0.0013, 0.0071), (0.0, 0.0042), (0.0, 0.0), (0.0051, 0.0051), (0.01, 0.02)] {
        let (f_plane, t_plane, _) = pressed(floor_plane(), x, y);
        let (f_mesh, t_mesh, n) = pressed(mesh.clone(), x, y);
        println!("({x}, {y}): plane {f_plane:?}, mesh {f_mesh:?} from {n} contact(s)");
        assert_eq!(n, 1, "one contact at ({x}, {y})");
        assert!((f_mesh - f_plane).length() <= 1e-5 * f_plane.length(), "force at ({x}, {y})");
        assert!((t_mesh - t_plane).length() <= 1e-5 * t_plane.length().max(1e-12), "torque at ({x}, {y})");
    }
}

#[test]
fn resting_sphere_on_a_mesh_carries_its_weight() {
    let stl = flat_mesh_stl("resting-mesh", -0.05, -0.05, 0.1, 0.0, 10);
    let walls = json!([{"name": "mesh", "material": "w", "shape": {"type": "stl", "file": stl}}]);
    let world = world(&base_case(linear_material(1e5, 0.5, 0.4, 0.05), [0.0, 0.0, -9.81], walls, 0.02));
    // On a vertex shared by six triangles.
    let mut s = stepper(&world, &[sphere(Vec3::new(0.0, 0.0, RADIUS), RADIUS, Vec3::ZERO)], 1);
    step(&mut s, 20_000);
    let weight = s.state().particles.velocity[0].w as f64 * 9.81;
    let force = s.wall_forces()[0];
    println!("wall force {force:?}, weight {weight}");
    assert!(rel(-force.z as f64, weight) < 1e-4);
}

#[test]
fn belt_brings_a_resting_particle_to_belt_speed() {
    let belt_speed = 0.5f32;
    let walls = json!([{"name": "belt", "material": "w", "shape": {"type": "plane", "point": [0.1, 0, 0], "normal": [0, 0, 1],
        "size": [0.4, 0.1], "length_direction": [1, 0, 0], "surface_velocity": [belt_speed, 0, 0]}}]);
    // Friction first spins the sphere up (it rolls at 2/7 of the belt speed), then rolling
    // resistance brings it to the belt speed at 5/7 μ_r g: about 0.17 s with μ_r = 0.3.
    let world = world(&base_case(linear_material(1e5, 0.5, 0.4, 0.3), [0.0, 0.0, -9.81], walls, 0.02));
    let mut s = stepper(&world, &[sphere(Vec3::new(-0.04, 0.0, RADIUS), RADIUS, Vec3::ZERO)], 1);
    step(&mut s, (0.4 / world.timing.dt) as usize);
    let p = &s.state().particles;
    let (v, w) = (p.velocity[0].truncate(), p.angular_velocity[0].truncate());
    println!("particle velocity {v:?}, spin {w:?}");
    assert!(rel(v.x as f64, belt_speed as f64) < 0.005, "v_x = {}", v.x);
    // Carried, not rolling: the contact point moves with the belt.
    assert!((w * RADIUS).length() < 0.005 * belt_speed);
}

#[test]
fn drum_carries_a_particle_at_its_surface_speed() {
    // A drum of radius 50 mm about y turning at 0.2 m/s surface speed: the sphere is lifted until
    // it rolls on the spot at the angle where the rolling torque holds it,
    // tan θ = μ_r R_r / r with R_r = r sqrt(R_c / (R_c - r)) for the concave surface (physics.md,
    // section 7).
    let (drum, surface_speed, rolling) = (0.05f64, 0.2f64, 0.1f64);
    let walls = json!([{"name": "drum", "material": "w", "shape": {"type": "cylinder", "axis_start": [0, -0.05, 0],
        "axis_end": [0, 0.05, 0], "radius": drum, "surface_speed": surface_speed, "contact": "inside"}}]);
    let world = world(&base_case(linear_material(1e5, 0.5, 0.6, rolling), [0.0, 0.0, -9.81], walls, 0.02));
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
        "θ = {:.4}° (theory {:.4}°), centre speed {:.2e}, slip {:.2e} m/s",
        theta.to_degrees(),
        expected.to_degrees(),
        v.length(),
        slip.length()
    );
    println!("largest deviation from the equilibrium angle over 0.5 s: {:.3} %", worst * 100.0);
    assert!(worst < 0.01 && rel(theta, expected) < 0.01);
    assert!((slip.length() as f64) < 0.01 * surface_speed);
}
