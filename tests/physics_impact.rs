//! Normal impacts, sphere on wall and sphere on sphere, linear and Hertz: the achieved restitution
//! equals the input, and contact duration and peak overlap equal the model's exact values
//! (`physics::restitution::impact_profile`, which solves the clipped contact ODE to 1e-9).

mod support;

use glam::Vec3;
use granflow::physics::restitution::{NormalModel, impact_profile};
use granflow::stepper::Stepper;
use serde_json::json;
use support::*;

struct Measured {
    restitution: f64,
    contact_time: f64,
    max_overlap: f64,
}

const RADIUS: f32 = 0.005;
const SPEED: f32 = 0.5;

/// Runs one impact and measures e, t_c (by interpolating the overlap's zero crossings) and δ_max.
fn impact(material: serde_json::Value, two_spheres: bool, time_step_fraction: f64) -> Measured {
    let walls = if two_spheres { json!([]) } else { floor_plane() };
    let world = world(&base_case(material, [0.0, 0.0, 0.0], walls, time_step_fraction));
    let gap = 0.1 * RADIUS;
    let particles = if two_spheres {
        vec![
            sphere(Vec3::new(0.0, 0.0, -(RADIUS + 0.5 * gap)), RADIUS, Vec3::new(0.0, 0.0, 0.5 * SPEED)),
            sphere(Vec3::new(0.0, 0.0, RADIUS + 0.5 * gap), RADIUS, Vec3::new(0.0, 0.0, -0.5 * SPEED)),
        ]
    } else {
        vec![sphere(Vec3::new(0.0, 0.0, RADIUS + gap), RADIUS, Vec3::new(0.0, 0.0, -SPEED))]
    };
    let mut s = stepper(&world, &particles, 1);
    let dt = world.timing.dt;
    let overlap_of = |s: &mut granflow::cpu::CpuStepper| -> (f64, f64) {
        let p = &s.state().particles;
        if two_spheres {
            let d = (p.position[1].truncate() - p.position[0].truncate()).length() as f64;
            let rel_v = (p.velocity[1].z - p.velocity[0].z) as f64;
            (2.0 * RADIUS as f64 - d, rel_v)
        } else {
            (RADIUS as f64 - p.position[0].z as f64, p.velocity[0].z as f64)
        }
    };
    let (contact_time, max_overlap) = contact_span(&mut s, dt, |s| overlap_of(s).0);
    step(&mut s, 10);
    let (_, v_after) = overlap_of(&mut s);
    // The approach speed is SPEED in both set-ups (relative speed for two spheres).
    let restitution = v_after / SPEED as f64;
    Measured { restitution, contact_time, max_overlap }
}

/// The linear dashpot force jumps to c v0 at first touch, and the part of a step at which contact
/// begins is integrated with the force of its end: an error of order ζ ω0 dt in the impulse, which
/// matters most for strongly damped contacts and depends on where in a step contact begins. For
/// e = 0.1 the worst case over that phase is about 1.2 % at dt = t_c/500 and 9 % (sphere-wall) to
/// 13 % (sphere-sphere) at the default t_c/50 (docs/validation.md); t_c/1000 keeps every phase
/// within 1 %. Hertz damping vanishes at
/// first touch.
fn time_step_fraction(model: NormalModel) -> f64 {
    match model {
        NormalModel::Linear => 0.001,
        NormalModel::Hertz => 0.005,
    }
}

fn check(model: NormalModel, two_spheres: bool) {
    let mass = 2500.0 * 4.0 / 3.0 * std::f64::consts::PI * (RADIUS as f64).powi(3);
    let (m_eff, r_eff) = if two_spheres { (0.5 * mass, 0.5 * RADIUS as f64) } else { (mass, RADIUS as f64) };
    for e in [0.1, 0.3, 0.5, 0.7, 0.9] {
        let (material, stiffness) = match model {
            NormalModel::Linear => (linear_material(2e4, e, 0.0, 0.0), 2e4),
            // E* of two equal materials: E / (2 (1 - ν²)).
            NormalModel::Hertz => (hertz_material(1e8, e, 0.0, 0.0), 1e8 / (2.0 * (1.0 - 0.09))),
        };
        let world = world(&base_case(material.clone(), [0.0; 3], floor_plane(), 0.005));
        let zeta = world.contacts.particle[0].damping_ratio as f64;
        let expected = impact_profile(model, zeta, m_eff, stiffness, r_eff, SPEED as f64);
        let got = impact(material, two_spheres, time_step_fraction(model));
        let label = format!("{model:?} {} e = {e}", if two_spheres { "sphere-sphere" } else { "sphere-wall" });
        assert!(rel(got.restitution, e) < 0.01, "{label}: restitution {} (1 % tolerance)", got.restitution);
        assert!(
            rel(got.contact_time, expected.contact_time) < 0.02,
            "{label}: t_c {} vs {}",
            got.contact_time,
            expected.contact_time
        );
        assert!(
            rel(got.max_overlap, expected.max_overlap) < 0.02,
            "{label}: δ_max {} vs {}",
            got.max_overlap,
            expected.max_overlap
        );
        println!(
            "{label}: e {:.4} (err {:.2e}), t_c {:.4e} s (err {:.2e}), δ_max {:.4e} m (err {:.2e})",
            got.restitution,
            rel(got.restitution, e),
            got.contact_time,
            rel(got.contact_time, expected.contact_time),
            got.max_overlap,
            rel(got.max_overlap, expected.max_overlap)
        );
    }
}

#[test]
fn linear_sphere_on_wall() {
    check(NormalModel::Linear, false);
}

#[test]
fn linear_sphere_on_sphere() {
    check(NormalModel::Linear, true);
}

#[test]
fn hertz_sphere_on_wall() {
    check(NormalModel::Hertz, false);
}

#[test]
fn hertz_sphere_on_sphere() {
    check(NormalModel::Hertz, true);
}
