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
//!
//! At every angle, sticking or sliding, the rebound must also equal, within 2 %, that of the same
//! contact model integrated independently (`reference`: f64, one scalar tangential direction,
//! steps 500 times finer), which checks the tangential spring where rigid-body theory does not
//! apply.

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

/// The same impact by an independent integration of the contact model in f64 with steps 500 times
/// finer: normal spring-dashpot clipped at zero, incremental tangential spring with dashpot and
/// Coulomb cap (reset to the cap on slip), the sphere's rotation. Returns (Δv_t, R Δω).
fn reference(theta_deg: f64) -> (f64, f64) {
    let world = world(&base_case(linear_material(1e5, RESTITUTION, FRICTION, 0.0), [0.0; 3], floor_plane(), 0.005));
    let c = &world.contacts.wall[0];
    let (k_n, zeta, mu) = (c.normal_stiffness as f64, c.damping_ratio as f64, c.friction as f64);
    let k_t = c.tangential_ratio as f64 * k_n;
    let r = RADIUS as f64;
    let m = 2500.0 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let inertia = 0.4 * m * r * r;
    let (c_n, c_t) = (2.0 * zeta * (m * k_n).sqrt(), 2.0 * zeta * (m * k_t).sqrt());
    let th = theta_deg.to_radians();
    // Overlap δ, its rate, tangential velocity, spin about y, spring.
    let (mut overlap, mut v_n, mut v_t, mut omega, mut spring) =
        (0.0f64, SPEED as f64 * th.cos(), SPEED as f64 * th.sin(), 0.0f64, 0.0f64);
    let v_t0 = v_t;
    let dt = world.timing.dt / 500.0;
    loop {
        // The contact point's slip: v_t - R ω (ω about y; rolling in +x is ω R = v_t).
        let slip = v_t - r * omega;
        let normal = (k_n * overlap + c_n * v_n).max(0.0);
        spring += slip * dt;
        let mut tangential = -k_t * spring - c_t * slip;
        if tangential.abs() > mu * normal {
            tangential = mu * normal * tangential.signum();
            spring = -tangential / k_t;
        }
        v_n -= normal / m * dt;
        v_t += tangential / m * dt;
        omega -= r * tangential / inertia * dt;
        overlap += v_n * dt;
        if overlap < 0.0 {
            return (v_t - v_t0, r * omega);
        }
    }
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
        // Every angle, sticking ones included: the model as integrated independently.
        let (ref_dv, ref_rw) = reference(theta);
        println!(
            "θ = {theta:4.1}°: reference Δv_t {ref_dv:+.5} ({:+.3} %), RΔω {ref_rw:+.5} ({:+.3} %)",
            (dv_t / ref_dv - 1.0) * 100.0,
            (r_domega / ref_rw - 1.0) * 100.0
        );
        assert!(rel(dv_t, ref_dv) < 0.02, "θ = {theta}°: Δv_t {dv_t} vs the reference {ref_dv}");
        assert!(rel(r_domega, ref_rw) < 0.02, "θ = {theta}°: R Δω {r_domega} vs the reference {ref_rw}");
        println!(
            "θ = {theta:4.1}°: Δv_t = {dv_t:+.5} (rigid body {expected_dv:+.5}, {:+.2} %), RΔω = {r_domega:+.5} (rigid body {expected_rw:+.5}, {:+.2} %)",
            (dv_t / expected_dv - 1.0) * 100.0,
            (r_domega / expected_rw - 1.0) * 100.0
        );
    }
}
