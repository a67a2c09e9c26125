//! A sphere on an incline with rolling resistance torque μ_r R F_n (tilted gravity on a floor):
//! at rest when tan α <= μ_r; rolling without slip at a = 5/7 g (sin α - μ_r cos α) while
//! tan α <= 3.5 μ - 2.5 μ_r; sliding at a = g (sin α - μ cos α) beyond. On a horizontal plate a
//! sphere rolling at v0 stops after s = 7 v0² / (10 μ_r g). Each within 1 %. The stopped sphere
//! then swings back by the elastic recoil of the EPSD spring and its overshoot, and comes to rest
//! where the spring is unwound (each within 2 %). Every test runs with linear and with Hertz
//! contacts: the regimes and distances do not depend on the normal law, the recoil does through
//! the tangent stiffness S_n at the resting overlap. Every test runs with a sphere and wall of one
//! material and of two, whose pair takes the mean μ, μ_r and η_r: the recoil's overshoot is set
//! by η_r (with the sphere's 0.1 instead of the mean 0.3 it would swing back 26 % farther, with
//! the wall's 0.5 15 % less).

mod support;

use glam::Vec3;
use granflow::stepper::Stepper;
use support::*;

const RADIUS: f32 = 0.005;
const FRICTION: f64 = 0.3;
const ROLLING: f64 = 0.1;
const G: f64 = 9.81;
/// η_r of the materials here, the case format's default.
const DEFAULT_ROLLING_DAMPING: f64 = 0.3;

fn mass() -> f64 {
    2500.0 * 4.0 / 3.0 * std::f64::consts::PI * (RADIUS as f64).powi(3)
}

/// The sphere's material and the wall's: alike, with `FRICTION`, `ROLLING` and the default η_r;
/// or unlike, μ 0.2, μ_r 0.05 and η_r 0.1 on a wall of μ 0.4, μ_r 0.15 and η_r 0.5, whose pair
/// takes the means (case-format.md, "How a material pair is resolved"), which are again
/// `FRICTION`, `ROLLING` and `DEFAULT_ROLLING_DAMPING`.
const PAIRINGS: [Pairing; 2] = [
    ("alike", |law| [law.material(0.5, FRICTION, ROLLING), law.material(0.5, FRICTION, ROLLING)]),
    ("unlike", |law| {
        [
            with_rolling_damping(law.material(0.5, 0.2, 0.05), 0.1),
            with_rolling_damping(law.material(0.5, 0.4, 0.15), 0.5),
        ]
    }),
];

fn with_rolling_damping(mut material: serde_json::Value, rolling_damping: f64) -> serde_json::Value {
    material["rolling_damping"] = rolling_damping.into();
    material
}

/// A pairing's name and its [sphere, wall] materials for a law.
type Pairing = (&'static str, fn(Law) -> [serde_json::Value; 2]);

/// Acceleration down a slope of α degrees, by least squares on v(t) over [0.05, 0.2] s, and the
/// displacement over the whole run.
fn slope([sphere_material, wall_material]: [serde_json::Value; 2], alpha_deg: f64) -> (f64, f64) {
    let a = alpha_deg.to_radians();
    let gravity = [G * a.sin(), 0.0, -G * a.cos()];
    let mut case = base_case(sphere_material, gravity, floor_plane(), 0.02);
    case["wall_materials"]["w"] = wall_material;
    let world = world(&case);
    let settled = RADIUS as f64 - resting_on_wall(&world, mass() * G * a.cos(), RADIUS as f64).overlap;
    let mut s = stepper(&world, &[sphere(Vec3::new(0.0, 0.0, settled as f32), RADIUS, Vec3::ZERO)], 1);
    let dt = world.timing.dt;
    let (mut t, mut sums) = (0.0, [0.0f64; 5]);
    while t < 0.2 {
        step(&mut s, 1);
        t += dt;
        if t > 0.05 {
            let v = s.state().particles.velocity[0].x as f64;
            sums[0] += 1.0;
            sums[1] += t;
            sums[2] += v;
            sums[3] += t * t;
            sums[4] += t * v;
        }
    }
    let [n, st, sv, stt, stv] = sums;
    let accel = (n * stv - st * sv) / (n * stt - st * st);
    (accel, s.state().particles.position[0].x as f64)
}

#[test]
fn at_rest_below_the_rolling_friction_angle() {
    let alpha = 0.8 * ROLLING.atan().to_degrees();
    for (law, (pairing, materials)) in LAWS.into_iter().flat_map(|law| PAIRINGS.map(|p| (law, p))) {
        let (accel, displacement) = slope(materials(law), alpha);
        // Free rolling would cover ½ (5/7) g sin α t² = 11 mm in 0.2 s; held, it moves by the
        // spring's wind-up only.
        let free = 0.5 * 5.0 / 7.0 * G * alpha.to_radians().sin() * 0.04;
        println!(
            "{law:?}, {pairing}, α = {alpha:.2}°: a = {accel:.3e} m/s², displacement {displacement:.3e} m \
             (free rolling {free:.3e} m)"
        );
        assert!(displacement.abs() < 1e-3 * free, "{law:?}, {pairing}: crept {displacement} m");
        assert!(accel.abs() < 1e-3 * G, "{law:?}, {pairing}: a = {accel}");
    }
}

/// With either law and either pairing of materials, the acceleration down a slope of `alpha`
/// degrees is `expected` within 1 %.
fn accelerates_as(alpha: f64, expected: f64, regime: &str) {
    for (law, (pairing, materials)) in LAWS.into_iter().flat_map(|law| PAIRINGS.map(|p| (law, p))) {
        let (accel, _) = slope(materials(law), alpha);
        println!(
            "{law:?}, {pairing}, α = {alpha}°: {regime} a = {accel:.5} m/s², theory {expected:.5} ({:+.3} %)",
            (accel / expected - 1.0) * 100.0
        );
        assert!(rel(accel, expected) < 0.01, "{law:?}, {pairing} at {alpha}°");
    }
}

#[test]
fn rolls_without_slip_between_the_angles() {
    for alpha in [10.0f64, 20.0, 35.0] {
        let a = alpha.to_radians();
        assert!(a.tan() <= 3.5 * FRICTION - 2.5 * ROLLING);
        let expected = 5.0 / 7.0 * G * (a.sin() - ROLLING * a.cos());
        accelerates_as(alpha, expected, "rolling");
    }
}

#[test]
fn slides_beyond_the_slip_angle() {
    for alpha in [45.0f64, 60.0] {
        let a = alpha.to_radians();
        assert!(a.tan() > 3.5 * FRICTION - 2.5 * ROLLING);
        let expected = G * (a.sin() - FRICTION * a.cos());
        accelerates_as(alpha, expected, "sliding");
    }
}

#[test]
fn rolling_sphere_stops_at_the_predicted_distance() {
    for (law, (pairing, materials)) in LAWS.into_iter().flat_map(|law| PAIRINGS.map(|p| (law, p))) {
        stops_at_the_predicted_distance(law, pairing, materials(law));
    }
}

fn stops_at_the_predicted_distance(law: Law, pairing: &str, [sphere_material, wall_material]: [serde_json::Value; 2]) {
    let v0 = 0.2f32;
    let mut case = base_case(sphere_material, [0.0, 0.0, -G], floor_plane(), 0.02);
    case["wall_materials"]["w"] = wall_material;
    let world = world(&case);
    let Resting { overlap: resting_overlap, stiffness: resting_stiffness, .. } =
        resting_on_wall(&world, mass() * G, RADIUS as f64);
    let settled = RADIUS as f64 - resting_overlap;
    let mut s = stepper(&world, &[sphere(Vec3::new(0.0, 0.0, settled as f32), RADIUS, Vec3::new(v0, 0.0, 0.0))], 1);
    // Rolling without slip from the start: ω_y = v / R.
    s.state_mut().particles.angular_velocity[0] = Vec3::new(0.0, v0 / RADIUS, 0.0).extend(0.0);
    let dt = world.timing.dt;
    let mut t = 0.0;
    // The angle turned about y, integrated here: the largest, the smallest since, the last.
    let (mut angle, mut largest, mut smallest_since) = (0.0f64, f64::MIN, 0.0f64);
    while t < 0.6 {
        step(&mut s, 1);
        t += dt;
        angle += s.state().particles.angular_velocity[0].y as f64 * dt;
        if angle > largest {
            (largest, smallest_since) = (angle, angle);
        }
        smallest_since = smallest_since.min(angle);
    }
    let distance = centre(s.state(), 0).x;
    let p = &s.state().particles;
    // A constant torque M_max = μ_r R m g from the start stops the sphere after 7 v0² / (10 μ_r g).
    // The EPSD spring of the new contact first winds up, k_r ω0 Δt a step, and while it is below
    // M_max the torque is the spring's less the dashpot's, c_r ω0 with c_r = 2 η_r sqrt(I_r k_r)
    // and I_r = 7/5 m R² (model C of Ai et al. 2011, as LIGGGHTS' epsd): the n steps before the
    // cap take the angular impulse n Δt (c_r ω0 + ½ (n + 1) k_r ω0 Δt - M_max) more than M_max
    // would. Only the rolling torque turns the sphere about its contact point, so its speed once
    // rolling is v0 less that impulse over 7/5 m R (linear here: the first step reaches the cap).
    let (m, r, omega0) = (mass(), RADIUS as f64, v0 as f64 / RADIUS as f64);
    let limit = ROLLING * r * m * G;
    let rolling_stiffness = 2.25 * resting_stiffness * (ROLLING * r).powi(2);
    let dashpot = 2.0 * DEFAULT_ROLLING_DAMPING * (1.4 * m * r * r * rolling_stiffness).sqrt();
    let below_cap = (limit / (rolling_stiffness * omega0 * dt)).floor();
    let extra = below_cap * dt * (dashpot * omega0 + 0.5 * (below_cap + 1.0) * rolling_stiffness * omega0 * dt - limit);
    let rolling_speed = v0 as f64 - extra / (1.4 * m * r);
    let expected = 7.0 * rolling_speed.powi(2) / (10.0 * ROLLING * G);
    println!(
        "{law:?}, {pairing}: {below_cap} steps below the cap, {:.3} % of v0 lost to the winding dashpot",
        (1.0 - rolling_speed / v0 as f64) * 100.0
    );
    println!(
        "{law:?}, {pairing}: stopped after {distance:.5} m, theory {expected:.5} m ({:+.3} %), final v = {:.2e} m/s",
        (distance / expected - 1.0) * 100.0,
        p.velocity[0].x
    );
    assert!(rel(distance, expected) < 0.01, "{law:?}, {pairing}");
    assert!(p.velocity[0].x.abs() < 1e-4, "{law:?}, {pairing}");
    // Once stopped, the EPSD spring, wound to M_max = μ_r R F_n, gives its angle M_max / k_r back
    // (k_r = 2.25 S_n μ_r² R², S_n at the resting overlap) as a damped oscillation of damping ratio
    // η_r about the contact point: the first swing back overshoots by exp(-π η_r / sqrt(1 - η_r²)),
    // and the sphere comes to rest M_max / k_r back. As distances rolled, R times the angles.
    let unwound = mass() * G / (2.25 * resting_stiffness * ROLLING);
    let overshoot =
        (-std::f64::consts::PI * DEFAULT_ROLLING_DAMPING / (1.0 - DEFAULT_ROLLING_DAMPING.powi(2)).sqrt()).exp();
    let (swing, rest) = ((largest - smallest_since) * RADIUS as f64, (largest - angle) * RADIUS as f64);
    println!(
        "{law:?}, {pairing}: after stopping: swung back {swing:.4e} m, theory {:.4e} m ({:+.2} %); at rest {rest:.4e} m back, \
         theory {unwound:.4e} m ({:+.2} %)",
        unwound * (1.0 + overshoot),
        (swing / (unwound * (1.0 + overshoot)) - 1.0) * 100.0,
        (rest / unwound - 1.0) * 100.0
    );
    assert!(rel(swing, unwound * (1.0 + overshoot)) < 0.02, "{law:?}, {pairing}");
    assert!(rel(rest, unwound) < 0.02, "{law:?}, {pairing}");
}
