//! Oblique impacts (Chung & Ooi 2011): test 4, constant impact speed at incidence angles 5-85° on
//! a wall, with linear and with Hertz-Mindlin contacts; test 5, constant normal speed and varying
//! tangential speed; tests 6-8, constant normal speed and varying spin, on a wall, between two
//! equal spheres and between spheres of radius ratio 2.
//!
//! Rigid-body theory with Coulomb friction: with the initial slip of the contact point
//! u0 = v_t - (R1 ω1 + R2 ω2) (v_t the tangential velocity of sphere 1 relative to its partner,
//! spins about the axis that rolls it along v_t; a wall has no spin), a tangential impulse J
//! changes the slip by 3.5 J / m* (each sphere's I = 2/5 m R² adds 2.5 / m to its 1 / m), so the
//! contact slides throughout when |u0| >= 3.5 μ (1 + e) v_n, with J = -μ m* (1 + e) v_n sign(u0),
//! and otherwise sticks, with J = -2/7 m* u0. Each sphere then changes by Δv_t = ±J / m and
//! R Δω = -2.5 J / m (the torque is the tangential force times R on both). For a wall m* = m.
//!
//! Rigid-body theory has no tangential compliance. In the sticking regime the Cundall-Strack
//! spring stores the slip and gives part of it back before the contact ends, so the slip reverses:
//! J = -(1 + e_t) 2/7 m* u0 with a tangential restitution 0 <= e_t <= 1 that the spring and dashpot
//! set (measured values are in docs/validation.md).
//!
//! At every angle and spin, sticking or sliding, the outcome must also equal, within 2 %, that of
//! the same contact model integrated independently (`reference`: f64, one scalar tangential
//! direction, steps 500 times finer), which checks the tangential spring where rigid-body theory
//! does not apply.

mod support;

use glam::Vec3;
use granflow::layout::{ContactParams, MODEL_HERTZ};
use granflow::stepper::Stepper;
use granflow::world::World;
use serde_json::json;
use std::ops::RangeInclusive;
use std::sync::Arc;
use support::*;

const RADIUS: f32 = 0.005;

/// One sphere of an impact (or a wall: no inverse mass or inertia, no radius).
#[derive(Clone, Copy)]
struct Body {
    inverse_mass: f64,
    radius: f64,
    inverse_inertia: f64,
}

impl Body {
    fn sphere(radius: f32) -> Body {
        let r = radius as f64;
        let mass = 2500.0 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        Body { inverse_mass: 1.0 / mass, radius: r, inverse_inertia: 1.0 / (0.4 * mass * r * r) }
    }

    const WALL: Body = Body { inverse_mass: 0.0, radius: 0.0, inverse_inertia: 0.0 };
}

/// An impact's initial relative motion: sphere 1 approaches its partner at `normal_speed`, moves
/// along it at `tangential_speed` and spins at `spin[0]` (rad/s), the partner at `spin[1]`.
#[derive(Clone, Copy, Debug)]
struct Impact {
    normal_speed: f64,
    tangential_speed: f64,
    spin: [f64; 2],
}

impl Impact {
    fn slip(&self, bodies: &[Body; 2]) -> f64 {
        self.tangential_speed - (bodies[0].radius * self.spin[0] + bodies[1].radius * self.spin[1])
    }
}

/// What an impact changed: each body's tangential velocity and R times its spin, and the
/// normal restitution achieved.
#[derive(Clone, Copy, Debug)]
struct Outcome {
    dv_t: [f64; 2],
    r_domega: [f64; 2],
    restitution: f64,
}

fn effective_mass(bodies: &[Body; 2]) -> f64 {
    1.0 / (bodies[0].inverse_mass + bodies[1].inverse_mass)
}

/// Rigid-body theory with Coulomb friction (module comment); true when it slides throughout.
fn rigid_body(friction: f64, restitution: f64, bodies: &[Body; 2], impact: &Impact) -> (Outcome, bool) {
    let m_eff = effective_mass(bodies);
    let u0 = impact.slip(bodies);
    let v_n = impact.normal_speed;
    let sliding = u0.abs() >= 3.5 * friction * (1.0 + restitution) * v_n;
    let j = if sliding { -friction * m_eff * (1.0 + restitution) * v_n * u0.signum() } else { -2.0 / 7.0 * m_eff * u0 };
    let [a, b] = bodies;
    let outcome = Outcome {
        dv_t: [j * a.inverse_mass, -j * b.inverse_mass],
        r_domega: [-2.5 * j * a.inverse_mass, -2.5 * j * b.inverse_mass],
        restitution,
    };
    (outcome, sliding)
}

/// The same impact by an independent integration of the contact model in f64 with steps 500 times
/// finer: normal spring-dashpot (linear k or Hertz S_n = 2 E* sqrt(R* δ), elastic force 2/3 S_n δ)
/// with c = 2 ζ sqrt(m* S_n), clipped at zero; incremental tangential spring k_t = ratio S_n with
/// dashpot 2 ζ sqrt(m* k_t) and Coulomb cap (reset to the cap on slip); both spins.
fn reference(c: &ContactParams, bodies: &[Body; 2], impact: &Impact, dt: f64) -> Outcome {
    let (k_n, zeta, mu, ratio) =
        (c.normal_stiffness as f64, c.damping_ratio as f64, c.friction as f64, c.tangential_ratio as f64);
    let m_eff = effective_mass(bodies);
    let inverse_mass = bodies[0].inverse_mass + bodies[1].inverse_mass;
    let r_eff = if bodies[1].radius > 0.0 {
        bodies[0].radius * bodies[1].radius / (bodies[0].radius + bodies[1].radius)
    } else {
        bodies[0].radius
    };
    // Overlap δ, its rate, relative tangential velocity, spins, spring, tangential impulse.
    let (mut overlap, mut v_n, mut v_t) = (0.0f64, impact.normal_speed, impact.tangential_speed);
    let (mut omega, mut spring, mut impulse) = (impact.spin, 0.0f64, 0.0f64);
    let dt = dt / 500.0;
    loop {
        let slip = v_t - (bodies[0].radius * omega[0] + bodies[1].radius * omega[1]);
        let (elastic, stiffness) = if c.model == MODEL_HERTZ {
            let s = 2.0 * k_n * (r_eff * overlap).sqrt();
            (2.0 / 3.0 * s * overlap, s)
        } else {
            (k_n * overlap, k_n)
        };
        let normal = (elastic + 2.0 * zeta * (m_eff * stiffness).sqrt() * v_n).max(0.0);
        let k_t = ratio * stiffness;
        spring += slip * dt;
        let mut tangential = -k_t * spring - 2.0 * zeta * (m_eff * k_t).sqrt() * slip;
        if tangential.abs() > mu * normal {
            tangential = mu * normal * tangential.signum();
            spring = if k_t > 0.0 { -tangential / k_t } else { 0.0 };
        }
        v_n -= normal * inverse_mass * dt;
        v_t += tangential * inverse_mass * dt;
        for (w, body) in omega.iter_mut().zip(bodies) {
            *w -= body.radius * tangential * body.inverse_inertia * dt;
        }
        impulse += tangential * dt;
        overlap += v_n * dt;
        if overlap < 0.0 {
            let r_domega = [0, 1].map(|k| bodies[k].radius * (omega[k] - impact.spin[k]));
            return Outcome {
                dv_t: [impulse * bodies[0].inverse_mass, -impulse * bodies[1].inverse_mass],
                r_domega,
                restitution: -v_n / impact.normal_speed,
            };
        }
    }
}

/// The impact in the CPU stepper: sphere 1 of `RADIUS` falls along -z onto the floor plane
/// (`partner` None) or onto a resting sphere of radius `partner` at the origin, moving along +x
/// and spinning about y; run until the two part.
fn simulate(world: &Arc<World>, partner: Option<f32>, impact: &Impact) -> Outcome {
    let reach = RADIUS + partner.unwrap_or(0.0);
    let v = Vec3::new(impact.tangential_speed as f32, 0.0, -impact.normal_speed as f32);
    let mut particles = vec![sphere(Vec3::new(0.0, 0.0, reach * 1.001), RADIUS, v)];
    if let Some(r) = partner {
        particles.push(sphere(Vec3::ZERO, r, Vec3::ZERO));
    }
    let mut s = stepper(world, &particles, 1);
    for (k, w) in impact.spin.iter().enumerate().take(particles.len()) {
        s.state_mut().particles.angular_velocity[k].y = *w as f32;
    }
    let gap = |s: &mut granflow::cpu::CpuStepper| {
        let x = &s.state().particles.position;
        let other = if partner.is_some() { x[1].truncate() } else { Vec3::new(x[0].x, x[0].y, 0.0) };
        x[0].truncate().distance(other) - reach
    };
    let mut touched = false;
    for _ in 0..1_000_000 {
        step(&mut s, 1);
        touched |= gap(&mut s) < 0.0;
        if touched && gap(&mut s) > 0.0 {
            break;
        }
    }
    assert!(touched && gap(&mut s) > 0.0, "{impact:?}: the spheres did not part");
    // The stepper reorders its particles by cell: they are found by id.
    let p = &s.state().particles;
    let index = |id: u32| p.id.iter().position(|&i| i == id).expect("both spheres are present");
    let (v1, w1) = (p.velocity[index(0)], p.angular_velocity[index(0)].y as f64);
    let (v2, w2) = match partner {
        Some(_) => (p.velocity[index(1)], p.angular_velocity[index(1)].y as f64),
        None => (glam::Vec4::ZERO, 0.0),
    };
    let r2 = partner.unwrap_or(0.0) as f64;
    Outcome {
        dv_t: [v1.x as f64 - impact.tangential_speed, v2.x as f64],
        r_domega: [RADIUS as f64 * (w1 - impact.spin[0]), r2 * (w2 - impact.spin[1])],
        restitution: (v1.z - v2.z) as f64 / impact.normal_speed,
    }
}

/// Runs `impact` and checks it (module comment): the angular impulse of each sphere is 2.5 times
/// its tangential one (0.1 % at a wall, 1 % between spheres, below); the partner takes the
/// opposite momentum (10⁻⁴); the tangential impulse stays within μ times the normal one (0.1 %);
/// sliding within 2 % of rigid-body theory,
/// sticking with its tangential restitution e_t in `sticking` (below); each sphere's Δv_t and
/// R Δω within 2 % of the independent integration's, or of rigid-body theory's where that is
/// larger (where the impulse is a small remainder of a tangential oscillation, near normal
/// incidence, the reference's own results scatter by a few % of themselves between step sizes).
///
/// e_t: sticking, the contact point's slip oscillates with the tangential spring, at
/// sqrt(3.5 k_t / m*), over the contact, half a period of the normal oscillation sqrt(k_n / m*),
/// so it leaves at u0 cos(π sqrt(3.5 k_t / k_n)) before damping: reversed (e_t up to 1) for
/// k_t / k_n = 2/7, still running forwards (e_t down to -1) for Mindlin's 0.87 (Hertz, ν = 0.23).
/// Returns (outcome, rigid body, sliding).
fn check(
    world: &Arc<World>,
    partner: Option<f32>,
    impact: &Impact,
    label: &str,
    sticking: RangeInclusive<f64>,
) -> (Outcome, Outcome, bool) {
    let c = if partner.is_some() { &world.contacts.particle[0] } else { &world.contacts.wall[0] };
    let bodies = [Body::sphere(RADIUS), partner.map_or(Body::WALL, Body::sphere)];
    let (mu, e) = (c.friction as f64, c.restitution as f64);
    let got = simulate(world, partner, impact);
    let (rigid, sliding) = rigid_body(mu, e, &bodies, impact);
    let reference = reference(c, &bodies, impact, world.timing.dt);
    let tangential_restitution = got.dv_t[0] / rigid.dv_t[0] - 1.0;
    println!(
        "{label}: Δv_t {:+.5} (rigid body {:+.5}, {:+.2} %; reference {:+.5}, {:+.3} % of the larger), RΔω {:+.5}, partner Δv_t {:+.5} RΔω {:+.5}, e {:.4}, {}",
        got.dv_t[0],
        rigid.dv_t[0],
        tangential_restitution * 100.0,
        reference.dv_t[0],
        (got.dv_t[0] - reference.dv_t[0]) / reference.dv_t[0].abs().max(rigid.dv_t[0].abs()) * 100.0,
        got.r_domega[0],
        got.dv_t[1],
        got.r_domega[1],
        got.restitution,
        if sliding { "sliding".to_string() } else { format!("sticking, e_t {tangential_restitution:+.3}") }
    );
    let impulse = got.dv_t[0] / bodies[0].inverse_mass;
    let spheres = || (0..2).filter(|&k| bodies[k].inverse_mass > 0.0);
    // Between two spheres the centres move apart along the tangent during the contact, which turns
    // the normal: the normal impulse gains a tangential part without torque, of order
    // m* (1 + e) v_n Δv_t t_c / (R1 + R2), here up to 1.6×10⁻³ of the tangential impulse.
    let identity = if partner.is_some() { 1e-2 } else { 1e-3 };
    for k in spheres() {
        let expected = -2.5 * got.dv_t[k] * if k == 0 { 1.0 } else { -1.0 };
        assert!((got.r_domega[k] - expected).abs() <= identity * expected.abs(), "{label}: body {k} R Δω {got:?}");
    }
    if partner.is_some() {
        let partner_momentum = got.dv_t[1] / bodies[1].inverse_mass;
        assert!((impulse + partner_momentum).abs() <= 1e-4 * impulse.abs(), "{label}: momentum {got:?}");
    }
    let normal_impulse = effective_mass(&bodies) * (1.0 + got.restitution) * impact.normal_speed;
    assert!(impulse.abs() <= mu * normal_impulse * 1.001, "{label}: |J_t| {impulse} above μ J_n");
    if sliding {
        assert!(rel(got.dv_t[0], rigid.dv_t[0]) < 0.02, "{label} (sliding): Δv_t {got:?} against {rigid:?}");
    } else {
        assert!(sticking.contains(&tangential_restitution), "{label} (sticking): e_t = {tangential_restitution}");
    }
    let near = |a: f64, b: f64, scale: f64| (a - b).abs() < 0.02 * b.abs().max(scale.abs());
    for k in spheres() {
        assert!(
            near(got.dv_t[k], reference.dv_t[k], rigid.dv_t[k])
                && near(got.r_domega[k], reference.r_domega[k], rigid.r_domega[k]),
            "{label}: body {k} {got:?} against the reference {reference:?} (rigid body {rigid:?})"
        );
    }
    (got, rigid, sliding)
}

/// Test 4 at incidence angles 5-85° from the normal at `speed`.
fn incidence_angles(world: &Arc<World>, speed: f64, sticking: RangeInclusive<f64>) {
    let c = &world.contacts.wall[0];
    let threshold = (3.5 * c.friction as f64 * (1.0 + c.restitution as f64)).atan().to_degrees();
    println!("sliding for θ >= {threshold:.2}°");
    for theta in [5.0f64, 15.0, 25.0, 35.0, 45.0, 50.0, 55.0, 65.0, 75.0, 85.0] {
        let th = theta.to_radians();
        let impact = Impact { normal_speed: speed * th.cos(), tangential_speed: speed * th.sin(), spin: [0.0; 2] };
        check(world, None, &impact, &format!("θ = {theta:4.1}°"), sticking.clone());
    }
}

/// Test 4, linear: radius 5 mm, k_n = 10⁵ N/m, k_t/k_n = 2/7, e = 0.5, μ = 0.2, 1 m/s.
#[test]
fn sliding_and_sticking_regimes() {
    let world = world(&base_case(linear_material(1e5, 0.5, 0.2, 0.0), [0.0; 3], floor_plane(), 0.005));
    incidence_angles(&world, 1.0, 0.0..=1.0);
}

/// Chung & Ooi's alumina (E = 380 GPa, ν = 0.23, μ = 0.092, e = 0.98), at density 2500 kg/m³,
/// Hertz-Mindlin (S_t/S_n = 4 G*/E* = 2(1 - ν)/(2 - ν) = 0.87), at time-step fraction 0.005.
fn alumina_case(walls: serde_json::Value) -> serde_json::Value {
    let alumina = json!({"density": 2500.0, "normal_model": {"type": "hertz", "youngs_modulus": 3.8e11, "poisson_ratio": 0.23},
           "restitution": 0.98, "friction": 0.092});
    let mut case = base_case(alumina, [0.0; 3], walls, 0.005);
    // The particle set spans both sizes, so the neighbour search reaches a partner of 2 R.
    case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 0.01, "max": 0.02});
    case
}

/// Test 4, Hertz-Mindlin: alumina at 3.9 m/s.
#[test]
fn hertz_mindlin_sliding_and_sticking_regimes() {
    incidence_angles(&world(&alumina_case(floor_plane())), 3.9, -1.0..=1.0);
}

/// Test 5, Hertz-Mindlin alumina: 1 m/s normal onto a plane, tangential speeds 0.1 to 4 times
/// that, no spin. The contact sees only the slip of its point, so a sphere without tangential
/// velocity spinning backwards at the same slip (test 6) must change by the same impulse: Δv_t and
/// R Δω the same within 10⁻³.
#[test]
fn constant_normal_speed_at_varying_tangential_speeds() {
    let world = world(&alumina_case(floor_plane()));
    for ratio in [0.1f64, 0.3, 0.6, 1.0, 2.0, 4.0] {
        let impact = Impact { normal_speed: 1.0, tangential_speed: ratio, spin: [0.0; 2] };
        let (moving, _, _) = check(&world, None, &impact, &format!("v_t / v_n = {ratio:.1}"), -1.0..=1.0);
        let spinning = Impact { tangential_speed: 0.0, spin: [-ratio / RADIUS as f64, 0.0], ..impact };
        let (spun, _, _) = check(&world, None, &spinning, &format!("R ω0 / v_n = {:+.1}", -ratio), -1.0..=1.0);
        assert!(
            rel(spun.dv_t[0], moving.dv_t[0]) < 1e-3 && rel(spun.r_domega[0], moving.r_domega[0]) < 1e-3,
            "the same slip {ratio} v_n: {moving:?} moving, {spun:?} spinning"
        );
    }
}

/// Tests 6-8, Hertz-Mindlin alumina: 1 m/s normal, no tangential velocity, sphere 1 spinning at
/// ω0 with R ω0 from -4 to 4 times v_n (sliding beyond 3.5 μ (1 + e) = 0.638), on a wall, on an
/// equal sphere spinning at ω0 / 2, and on a sphere of twice the radius spinning at ω0 / 2.
#[test]
fn spinning_impacts_on_a_wall_and_between_spheres() {
    for (label, partner) in [("wall", None), ("equal sphere", Some(RADIUS)), ("sphere of 2 R", Some(2.0 * RADIUS))] {
        let walls = if partner.is_some() { json!([]) } else { floor_plane() };
        let world = world(&alumina_case(walls));
        for ratio in [-4.0f64, -1.0, -0.3, 0.1, 0.3, 1.0, 4.0] {
            let spin = ratio / RADIUS as f64;
            let impact = Impact { normal_speed: 1.0, tangential_speed: 0.0, spin: [spin, 0.5 * spin] };
            check(&world, partner, &impact, &format!("{label}, R ω0 / v_n = {ratio:+.1}"), -1.0..=1.0);
        }
    }
}
