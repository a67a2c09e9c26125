//! Oblique impact of a sphere on a wall (Chung & Ooi 2011, test 4): constant impact speed at
//! incidence angles 5-85°. Rigid-body theory with Coulomb friction gives, for initial slip
//! u0 = v_t + R ω0 (here ω0 = 0): gross sliding when |u0| >= 3.5 μ (1 + e) v_n, with
//! Δv_t = -μ (1 + e) v_n and R Δω = -2.5 μ (1 + e) v_n; otherwise sticking, with Δv_t = -2 u0 / 7
//! and R Δω = -5 u0 / 7.
//!
//! Rigid-body theory has no tangential compliance. In the sticking regime the Cundall-Strack
//! spring stores the slip and gives part of it back before the contact ends (with k_t/k_n = 2/7
//! the tangential and normal oscillations have the same period), so the slip reverses: the
//! rebound is Δv_t = -(1 + e_t) 2 u0 / 7 with a tangential restitution 0 <= e_t <= 1 that the
//! spring and dashpot set (measured values are in docs/validation.md). For every angle the angular
//! impulse is the tangential impulse times R, so R Δω = 2.5 Δv_t exactly (I = 2/5 m R²).

mod support;

use glam::Vec3;
use granflow::stepper::Stepper;
use support::*;

const RADIUS: f32 = 0.005;
const SPEED: f32 = 1.0;
const FRICTION: f64 = 0.2;
const RESTITUTION: f64 = 0.5;

/// Returns (Δv_t, R Δω) for incidence angle θ from the normal.
fn impact(theta_deg: f64) -> (f64, f64) {
    let world = world(&base_case(linear_material(1e5, RESTITUTION, FRICTION, 0.0), [0.0; 3], floor_plane(), 0.005));
    let theta = theta_deg.to_radians() as f32;
    let v = Vec3::new(SPEED * theta.sin(), 0.0, -SPEED * theta.cos());
    let mut s = stepper(&world, &[sphere(Vec3::new(0.0, 0.0, RADIUS * 1.02), RADIUS, v)], 1);
    let mut touched = false;
    for _ in 0..100_000 {
        step(&mut s, 1);
        let z = s.state().particles.position[0].z;
        touched |= z < RADIUS;
        if touched && z > RADIUS * 1.01 {
            break;
        }
    }
    let p = &s.state().particles;
    let dv_t = (p.velocity[0].x - v.x) as f64;
    // ω about y: a sphere moving in +x that rolls without slip spins about +y (v = ω × (-R ẑ)... ω_y R = v_x).
    let r_domega = (p.angular_velocity[0].y * RADIUS) as f64;
    (dv_t, r_domega)
}

#[test]
fn sliding_and_sticking_regimes() {
    let threshold = (3.5 * FRICTION * (1.0 + RESTITUTION)).atan().to_degrees();
    println!("sliding for θ >= {threshold:.2}°");
    for theta in [5.0, 15.0, 25.0, 35.0, 45.0, 50.0, 55.0, 65.0, 75.0, 85.0] {
        let (dv_t, r_domega) = impact(theta);
        let th = theta.to_radians();
        let (v_t, v_n) = (SPEED as f64 * th.sin(), SPEED as f64 * th.cos());
        let (expected_dv, expected_rw) = if theta >= threshold {
            (-FRICTION * (1.0 + RESTITUTION) * v_n, 2.5 * FRICTION * (1.0 + RESTITUTION) * v_n)
        } else {
            (-2.0 * v_t / 7.0, 5.0 * v_t / 7.0)
        };
        // Friction and the contact point: R Δω = 2.5 Δv_t for any tangential impulse.
        assert!(rel(r_domega, -2.5 * dv_t) < 1e-3, "θ = {theta}°: R Δω {r_domega} vs -2.5 Δv_t {}", -2.5 * dv_t);
        // Coulomb bounds the tangential impulse by μ times the normal impulse.
        assert!(
            dv_t.abs() <= FRICTION * (1.0 + RESTITUTION) * v_n * 1.001,
            "θ = {theta}°: |Δv_t| {dv_t} above the Coulomb bound"
        );
        if theta >= threshold {
            assert!(rel(dv_t, expected_dv) < 0.02, "θ = {theta}° (sliding): Δv_t {dv_t} vs {expected_dv}");
        } else {
            let tangential_restitution = dv_t / expected_dv - 1.0;
            assert!(
                (0.0..=1.0).contains(&tangential_restitution),
                "θ = {theta}° (sticking): e_t = {tangential_restitution}"
            );
        }
        println!(
            "θ = {theta:4.1}°: Δv_t = {dv_t:+.5} (rigid body {expected_dv:+.5}, {:+.2} %), RΔω = {r_domega:+.5} (rigid body {expected_rw:+.5}, {:+.2} %)",
            (dv_t / expected_dv - 1.0) * 100.0,
            (r_domega / expected_rw - 1.0) * 100.0
        );
    }
}
