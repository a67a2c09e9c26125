//! Unlike materials: the pair constants of case-format.md's mixing rules ("How a material pair is
//! resolved"), seen through whole impacts rather than in the tables.
//!
//! Two spheres of different radius (5 and 2.5 mm), density (2500 and 7800 kg/m³), stiffness and
//! restitution collide head on, and the small one falls on a wall of a third material. With every
//! restitution 1 the peak overlap and the contact duration are the elastic closed forms for the
//! pair's mixed stiffness, R* = r1 r2 / (r1 + r2) and m* = m1 m2 / (m1 + m2) (at a wall r and m):
//! linear k = 2 k1 k2 / (k1 + k2), δ_max = v0 sqrt(m*/k), t_c = π sqrt(m*/k); Hertz
//! 1/E* = (1 − ν1²)/E1 + (1 − ν2²)/E2, δ_max = (15 m* v0² / (16 E* sqrt(R*)))^(2/5),
//! t_c = 2.94328 δ_max / v0; each within 1 %. With restitutions e1 and e2 they rebound with
//! (e1 + e2)/2 within 1 %, or with an `interactions` entry's value where one names the pair. A
//! sphere striking the wall obliquely enough to slide throughout changes its tangential velocity by
//! −μ (1 + e) v_n and R times its spin by 2.5 μ (1 + e) v_n (Chung & Ooi 2011, test 4), with the
//! mean friction and restitution, or the entry's, within 2 %. A sphere rocking on the wall, its
//! contact stuck, swings at the pair's mixed tangential stiffness (period within 10⁻³). Two moist
//! spheres of unlike materials settle where the bridge mixed from both materials' moisture holds
//! them against the mixed spring (overlap within 1 %).

mod support;

use glam::Vec3;
use granflow::stepper::{SimState, Stepper};
use granflow::world::particles::NewParticle;
use serde_json::{Value, json};
use support::*;

const SPEED: f64 = 0.5;

/// One material of the pair tests: normal law constants, density, restitution, friction.
#[derive(Clone, Copy)]
struct Solid {
    /// k_n [N/m] (linear) or E [Pa] (Hertz).
    stiffness: f64,
    poisson: f64,
    density: f64,
    restitution: f64,
    friction: f64,
    /// `tangential_stiffness_ratio`, where given.
    tangential_ratio: Option<f64>,
}

impl Solid {
    fn json(&self, law: Law) -> Value {
        let model = match law {
            Law::Linear => json!({"type": "linear", "stiffness": self.stiffness}),
            Law::Hertz => json!({"type": "hertz", "youngs_modulus": self.stiffness, "poisson_ratio": self.poisson}),
        };
        let mut material = json!({"density": self.density, "normal_model": model, "restitution": self.restitution,
               "friction": self.friction, "rolling_friction": 0.0});
        if let Some(ratio) = self.tangential_ratio {
            material["tangential_stiffness_ratio"] = json!(ratio);
        }
        material
    }

    fn with_restitution(self, restitution: f64) -> Solid {
        Solid { restitution, ..self }
    }
}

const RADIUS_A: f64 = 0.005;
const RADIUS_B: f64 = 0.0025;

/// Particle materials `a` (index 0) and `b` (index 1) and the wall material `w`, all elastic:
/// k_n 2e4, 8e4 and 5e4 N/m (linear, `b` and `w` with k_t/k_n 0.2 and 0.4) or E 1e8, 4e8 and
/// 2e8 Pa (Hertz, Mindlin's k_t).
fn solids(law: Law) -> [Solid; 3] {
    let linear = matches!(law, Law::Linear);
    let stiffness = |k_n: f64, youngs: f64| if linear { k_n } else { youngs };
    let ratio = |r: f64| linear.then_some(r);
    [
        Solid {
            stiffness: stiffness(2e4, 1e8),
            poisson: 0.3,
            density: 2500.0,
            restitution: 1.0,
            friction: 0.2,
            tangential_ratio: None,
        },
        Solid {
            stiffness: stiffness(8e4, 4e8),
            poisson: 0.2,
            density: 7800.0,
            restitution: 1.0,
            friction: 0.2,
            tangential_ratio: ratio(0.2),
        },
        Solid {
            stiffness: stiffness(5e4, 2e8),
            poisson: 0.25,
            density: 7800.0,
            restitution: 1.0,
            friction: 0.6,
            tangential_ratio: ratio(0.4),
        },
    ]
}

/// The pair's mixed stiffness by the documented rule, computed here from the materials.
fn mixed_stiffness(law: Law, one: Solid, two: Solid) -> f64 {
    match law {
        Law::Linear => 2.0 * one.stiffness * two.stiffness / (one.stiffness + two.stiffness),
        Law::Hertz => 1.0 / ((1.0 - one.poisson.powi(2)) / one.stiffness + (1.0 - two.poisson.powi(2)) / two.stiffness),
    }
}

fn mass(solid: Solid, radius: f64) -> f64 {
    solid.density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3)
}

/// Elastic peak overlap and contact duration of a head-on impact at `SPEED`.
fn elastic(law: Law, m_eff: f64, stiffness: f64, r_eff: f64) -> (f64, f64) {
    match law {
        Law::Linear => (SPEED * (m_eff / stiffness).sqrt(), std::f64::consts::PI * (m_eff / stiffness).sqrt()),
        Law::Hertz => {
            let overlap = (15.0 * m_eff * SPEED * SPEED / (16.0 * stiffness * r_eff.sqrt())).powf(0.4);
            (overlap, 2.94328 * overlap / SPEED)
        }
    }
}

/// The case: materials `a`, `b`, wall material `w`, a floor plane, no gravity, dt a small
/// fraction of the contact time (as in `physics_impact.rs`), and the given `interactions`.
fn case(law: Law, [a, b, w]: [Solid; 3], interactions: Value) -> Value {
    let fraction = match law {
        Law::Linear => 0.001,
        Law::Hertz => 0.005,
    };
    case_with(law, [a, b, w], interactions, [0.0; 3], fraction)
}

fn case_with(law: Law, [a, b, w]: [Solid; 3], interactions: Value, gravity: [f64; 3], fraction: f64) -> Value {
    json!({
        "domain": {"min": [-0.06, -0.06, -0.06], "max": [0.3, 0.06, 0.06]},
        "time": {"gravity": gravity, "end_time": 1.0, "output_interval": 0.1, "time_step_fraction": fraction},
        "materials": {"a": a.json(law), "b": b.json(law)},
        "wall_materials": {"w": w.json(law)},
        "interactions": interactions,
        "particle_sets": [
            {"name": "a", "material": "a", "size": {"type": "constant", "diameter": 2.0 * RADIUS_A}},
            {"name": "b", "material": "b", "size": {"type": "constant", "diameter": 2.0 * RADIUS_B}},
        ],
        "walls": floor_plane(),
    })
}

fn particle(solid: Solid, material: u32, radius: f64, z: f64, velocity: Vec3) -> NewParticle {
    let position = Vec3::new(0.0, 0.0, z as f32);
    NewParticle { position, radius: radius as f32, velocity, mass: mass(solid, radius) as f32, material, liquid: 0.0 }
}

/// What an impact did: restitution, contact duration (the overlap's zero crossings interpolated),
/// peak overlap, and the striking sphere's change of tangential velocity and of R ω_y.
#[derive(Debug)]
struct Outcome {
    restitution: f64,
    contact_time: f64,
    max_overlap: f64,
    dv_t: f64,
    r_domega: f64,
}

/// Where `a` and `b` meet, well clear of the floor [m].
const MEET: f64 = 0.03;

/// `a` and `b` head on along z (zero momentum, approach speed `SPEED`), or, with `on_wall`, `b`
/// onto the floor at `SPEED` with `tangential` speed along x; run until they part.
fn impact(law: Law, solids: [Solid; 3], interactions: Value, on_wall: bool, tangential: f64) -> Outcome {
    let world = world(&case(law, solids, interactions));
    let [a, b, _] = solids;
    let gap = 0.05 * RADIUS_B;
    let particles = if on_wall {
        vec![particle(b, 1, RADIUS_B, RADIUS_B + gap, Vec3::new(tangential as f32, 0.0, -SPEED as f32))]
    } else {
        let (m_a, m_b) = (mass(a, RADIUS_A), mass(b, RADIUS_B));
        let (v_a, v_b) = (SPEED * m_b / (m_a + m_b), SPEED * m_a / (m_a + m_b));
        vec![
            particle(a, 0, RADIUS_A, MEET - (RADIUS_A + 0.5 * gap), Vec3::new(0.0, 0.0, v_a as f32)),
            particle(b, 1, RADIUS_B, MEET + RADIUS_B + 0.5 * gap, Vec3::new(0.0, 0.0, -v_b as f32)),
        ]
    };
    let mut s = stepper(&world, &particles, 1);
    let dt = world.timing.dt;
    // The stepper may reorder its particles by cell: they are found by id (b is the last).
    let index = |state: &SimState, id: u32| state.particles.id.iter().position(|&i| i == id).unwrap();
    let striking = particles.len() as u32 - 1;
    let overlap_of = |s: &mut granflow::cpu::CpuStepper| {
        let state = s.state();
        let b = centre(state, index(state, striking));
        if on_wall { RADIUS_B - b.z } else { RADIUS_A + RADIUS_B - (b - centre(state, index(state, 0))).length() }
    };
    let (contact_time, max_overlap) = contact_span(&mut s, dt, overlap_of);
    let state = s.state();
    let (b, p) = (index(state, striking), &state.particles);
    let (vb, wb) = (p.velocity[b], p.angular_velocity[b]);
    let rebound = if on_wall { vb.z as f64 } else { (vb.z - p.velocity[index(state, 0)].z) as f64 };
    Outcome {
        restitution: rebound / SPEED,
        contact_time,
        max_overlap,
        dv_t: vb.x as f64 - tangential,
        r_domega: RADIUS_B * wb.y as f64,
    }
}

#[test]
fn unlike_elastic_solids_collide_with_the_mixed_stiffness_radius_and_mass() {
    for law in LAWS {
        let solids = solids(law);
        let [a, b, w] = solids;
        let (m_a, m_b) = (mass(a, RADIUS_A), mass(b, RADIUS_B));
        let pairs = [
            (
                "a on b",
                false,
                mixed_stiffness(law, a, b),
                m_a * m_b / (m_a + m_b),
                RADIUS_A * RADIUS_B / (RADIUS_A + RADIUS_B),
            ),
            ("b on wall w", true, mixed_stiffness(law, b, w), m_b, RADIUS_B),
        ];
        for (label, on_wall, stiffness, m_eff, r_eff) in pairs {
            let got = impact(law, solids, json!([]), on_wall, 0.0);
            let (overlap, duration) = elastic(law, m_eff, stiffness, r_eff);
            println!(
                "{law:?} {label}: δ_max {:.5e} m, theory {overlap:.5e} ({:+.2e}); t_c {:.5e} s, theory {duration:.5e} \
                 ({:+.2e}); e {:.5}",
                got.max_overlap,
                got.max_overlap / overlap - 1.0,
                got.contact_time,
                got.contact_time / duration - 1.0,
                got.restitution
            );
            assert!(rel(got.max_overlap, overlap) < 0.01, "{law:?} {label}: δ_max {}", got.max_overlap);
            assert!(rel(got.contact_time, duration) < 0.01, "{law:?} {label}: t_c {}", got.contact_time);
            assert!(rel(got.restitution, 1.0) < 0.01, "{law:?} {label}: e {}", got.restitution);
        }
    }
}

#[test]
fn unlike_solids_rebound_with_the_mean_restitution_or_the_pairs_own() {
    for law in LAWS {
        let [a, b, w] = solids(law);
        let solids = [a.with_restitution(0.3), b.with_restitution(0.7), w.with_restitution(0.9)];
        let own = json!([{"materials": ["b", "w"], "restitution": 0.4}]);
        let cases = [
            ("a on b, mean of 0.3 and 0.7", false, json!([]), 0.5),
            ("b on wall w, mean of 0.7 and 0.9", true, json!([]), 0.8),
            ("b on wall w, the pair's own 0.4", true, own, 0.4),
        ];
        for (label, on_wall, interactions, expected) in cases {
            let got = impact(law, solids, interactions, on_wall, 0.0);
            println!("{law:?} {label}: e {:.5} ({:+.2e})", got.restitution, got.restitution / expected - 1.0);
            assert!(rel(got.restitution, expected) < 0.01, "{law:?} {label}: e {}", got.restitution);
        }
    }
}

#[test]
fn a_sliding_impact_on_another_material_takes_the_mean_friction_or_the_pairs_own() {
    // v_t = 3 m/s at v_n = 0.5 m/s (80.5° from the normal): the slip exceeds 3.5 μ (1 + e) v_n for
    // every pair below (at most 1.5 m/s), so the sphere slides throughout.
    let tangential = 3.0;
    for law in LAWS {
        let [a, b, w] = solids(law);
        let solids = [a, b.with_restitution(0.6), w.with_restitution(0.8)];
        let own = json!([{"materials": ["b", "w"], "friction": 0.1, "restitution": 0.9}]);
        let cases = [("mean μ 0.4, e 0.7", json!([]), 0.4, 0.7), ("the pair's own μ 0.1, e 0.9", own, 0.1, 0.9)];
        for (label, interactions, friction, restitution) in cases {
            assert!(tangential >= 3.5 * friction * (1.0 + restitution) * SPEED);
            let got = impact(law, solids, interactions, true, tangential);
            let impulse = friction * (1.0 + restitution) * SPEED;
            println!(
                "{law:?} {label}: Δv_t {:.5} m/s, theory {:.5} ({:+.2e}); R Δω {:.5} m/s, theory {:.5} ({:+.2e})",
                got.dv_t,
                -impulse,
                got.dv_t / -impulse - 1.0,
                got.r_domega,
                2.5 * impulse,
                got.r_domega / (2.5 * impulse) - 1.0
            );
            assert!(rel(got.dv_t, -impulse) < 0.02, "{law:?} {label}: Δv_t {}", got.dv_t);
            assert!(rel(got.r_domega, 2.5 * impulse) < 0.02, "{law:?} {label}: R Δω {}", got.r_domega);
        }
    }
}

#[test]
fn a_sphere_rocking_on_another_material_oscillates_at_the_mixed_tangential_stiffness() {
    // Sphere `b` rests on the floor under gravity at its resting overlap δ (linear m g / k, Hertz
    // (3 m g / (4 E* sqrt(r)))^(2/3)), and its contact point is set slipping at u: the stuck
    // tangential spring then swings it about the contact, the force acting on the translation
    // (1/m) and the spin (r²/I = 2.5/m), so the slip oscillates at ω = sqrt(3.5 k_t / m). The
    // pair's k_t: linear the mean ratio (0.2 + 0.4)/2 times the mixed k; Hertz Mindlin's
    // 8 G* sqrt(r δ), 1/G* = (2 − ν1)/G1 + (2 − ν2)/G2 with G = E / (2 (1 + ν)). The period
    // within 10⁻³: the mean of the two materials' own Mindlin ratios, 2 (1 − ν)/(2 − ν), would
    // be 0.6 % stiffer here and miss it by 3.1×10⁻³. u = 5×10⁻⁵ m/s keeps the spring's force
    // below a tenth of μ m g.
    let g = 9.81;
    let u = 5e-5;
    for law in LAWS {
        let solids = solids(law);
        let [_, b, w] = solids;
        let world = world(&case_with(law, solids, json!([]), [0.0, 0.0, -g], 0.02));
        let m = mass(b, RADIUS_B);
        let stiffness = mixed_stiffness(law, b, w);
        let (overlap, tangential_stiffness) = match law {
            Law::Linear => (m * g / stiffness, 0.5 * (0.2 + 0.4) * stiffness),
            Law::Hertz => {
                let overlap = (3.0 * m * g / (4.0 * stiffness * RADIUS_B.sqrt())).powf(2.0 / 3.0);
                let shear = |s: Solid| s.stiffness / (2.0 * (1.0 + s.poisson));
                let g_star = 1.0 / ((2.0 - b.poisson) / shear(b) + (2.0 - w.poisson) / shear(w));
                (overlap, 8.0 * g_star * (RADIUS_B * overlap).sqrt())
            }
        };
        let period = 2.0 * std::f64::consts::PI * (m / (3.5 * tangential_stiffness)).sqrt();
        assert!(
            tangential_stiffness * u * period / (2.0 * std::f64::consts::PI) < 0.1 * w.friction.min(b.friction) * m * g
        );
        let rest = particle(b, 1, RADIUS_B, RADIUS_B - overlap, Vec3::new(u as f32, 0.0, 0.0));
        let mut s = stepper(&world, &[rest], 1);
        let dt = world.timing.dt;
        // The slip v_x − r ω_y changes sign every half period: its crossings, interpolated.
        let slip = |s: &mut granflow::cpu::CpuStepper| {
            let p = &s.state().particles;
            p.velocity[0].x as f64 - RADIUS_B * p.angular_velocity[0].y as f64
        };
        let (mut previous, mut t, mut crossings) = (slip(&mut s), 0.0, Vec::new());
        while crossings.len() < 21 {
            step(&mut s, 1);
            t += dt;
            let now = slip(&mut s);
            if now * previous < 0.0 {
                crossings.push(t - dt * now / (now - previous));
            }
            previous = now;
            assert!(t < 30.0 * period, "{law:?}: the slip does not oscillate");
        }
        let measured = (crossings[20] - crossings[0]) / 10.0;
        println!(
            "{law:?}: k_t {tangential_stiffness:.5e} N/m, period {measured:.5e} s, theory {period:.5e} s ({:+.2e}), \
             {:.0} steps a period",
            measured / period - 1.0,
            period / dt
        );
        assert!(rel(measured, period) < 1e-3, "{law:?}: period {measured}");
    }
}

/// The moisture of one particle material in `unlike_moist_spheres_settle_where_the_mixed_bridge_holds_them`.
#[derive(Clone, Copy)]
struct Moisture {
    water_wt_pct: f64,
    surface_tension: f64,
    contact_angle_deg: f64,
    asperity_height: f64,
}

impl Moisture {
    fn json(&self, law: &str) -> Value {
        json!({"water_content_wt_pct": self.water_wt_pct, "surface_tension": self.surface_tension,
               "contact_angle_deg": self.contact_angle_deg, "asperity_height": self.asperity_height,
               "bridge_force_law": law})
    }

    /// The liquid a sphere of `solid` and `radius` carries, w m / ρ_water [m³].
    fn liquid(&self, solid: Solid, radius: f64) -> f64 {
        self.water_wt_pct / 100.0 * mass(solid, radius) / 1000.0
    }
}

/// Two unlike moist spheres (5 and 2.5 mm, 2500 and 7800 kg/m³, 1 and 2 wt % water, σ 0.072 and
/// 0.05 N/m, θ 20° and 50°, asperities 50 and 30 µm, and their own stiffnesses) meet slowly
/// without gravity and settle where the mixed spring balances the bridge's pull. The bridge is
/// mixed as case-format.md says: the mean σ, the angle whose cosine is the mean of the cosines,
/// the asperity heights summed (the law evaluated at that separation), and the liquid of both
/// shares, V = s(r_a, r_b) V_a + s(r_b, r_a) V_b (`bridge_share`, V = w m / ρ_water). The pull is
/// computed here from those values with the law's own function, and the overlap must be
/// F / k (linear, k the harmonic mean) or (3 F / (4 E* sqrt(R*)))^(2/3) (Hertz) within 1 %.
/// Measured within 2.4×10⁻⁵. Each rule matters by more than the tolerance here: the plain mean
/// angle (35° against 37.7°) would give 4.3 % more pull, the larger asperity alone 3.0 %, either
/// material's σ 18 %.
#[test]
fn unlike_moist_spheres_settle_where_the_mixed_bridge_holds_them() {
    use granflow::physics::capillary::{bridge_share, toroidal_force, willett_force};
    let wet = [
        Moisture { water_wt_pct: 1.0, surface_tension: 0.072, contact_angle_deg: 20.0, asperity_height: 50e-6 },
        Moisture { water_wt_pct: 2.0, surface_tension: 0.05, contact_angle_deg: 50.0, asperity_height: 30e-6 },
    ];
    for (law, bridge_law) in [(Law::Linear, "willett"), (Law::Linear, "toroidal"), (Law::Hertz, "willett")] {
        // Soft spheres, so that the overlap is resolved far below the centres' rounding.
        let [a, b, w] = solids(law).map(|s| Solid { stiffness: s.stiffness / 100.0, ..s.with_restitution(0.3) });
        let mut case = case_with(law, [a, b, w], json!([]), [0.0; 3], 0.02);
        for (name, moisture) in ["a", "b"].into_iter().zip(wet) {
            case["materials"][name]["moisture"] = moisture.json(bridge_law);
        }
        let world = world(&case);
        let approach = Vec3::new(0.002, 0.0, 0.0);
        let gap = 1e-4f32;
        let spheres = [
            world.kinds[0].particle(Vec3::new(-(RADIUS_A as f32 + gap), 0.0, MEET as f32), RADIUS_A as f32, approach),
            world.kinds[1].particle(Vec3::new(RADIUS_B as f32 + gap, 0.0, MEET as f32), RADIUS_B as f32, -approach),
        ];
        let mut s = stepper(&world, &spheres, 1);
        step(&mut s, (0.2 / world.timing.dt) as usize);

        let volume = bridge_share(RADIUS_A as f32, RADIUS_B as f32) as f64 * wet[0].liquid(a, RADIUS_A)
            + bridge_share(RADIUS_B as f32, RADIUS_A as f32) as f64 * wet[1].liquid(b, RADIUS_B);
        let sigma = 0.5 * (wet[0].surface_tension + wet[1].surface_tension);
        let cosines = wet.map(|m| m.contact_angle_deg.to_radians().cos());
        let theta = (0.5 * (cosines[0] + cosines[1])).acos();
        let separation = wet[0].asperity_height + wet[1].asperity_height;
        let force_law = if bridge_law == "toroidal" { toroidal_force } else { willett_force };
        let pull =
            force_law(volume as f32, separation as f32, RADIUS_A as f32, RADIUS_B as f32, sigma as f32, theta as f32)
                as f64;
        let stiffness = mixed_stiffness(law, a, b);
        let expected = match law {
            Law::Linear => pull / stiffness,
            Law::Hertz => {
                let r_eff = RADIUS_A * RADIUS_B / (RADIUS_A + RADIUS_B);
                (3.0 * pull / (4.0 * stiffness * r_eff.sqrt())).powf(2.0 / 3.0)
            }
        };
        let state = s.state();
        let p = &state.particles;
        let overlap = RADIUS_A + RADIUS_B - (centre(state, 1) - centre(state, 0)).length();
        let held = p.bridge_volume(0, p.id[1]) as f64;
        let speed = (p.velocity[1] - p.velocity[0]).truncate().length();
        println!(
            "{law:?} {bridge_law}: overlap {overlap:.5e} m, expected {expected:.5e} m ({:+.2e}; pull {pull:.4e} N); \
             bridge {held:.5e} m³ against {volume:.5e} m³; relative speed {speed:.1e} m/s",
            overlap / expected - 1.0
        );
        assert!(rel(held, volume) < 1e-5, "{law:?} {bridge_law}: the bridge holds {held:e} m³, not {volume:e} m³");
        assert!(p.bridge_volume(1, p.id[0]) as f64 == held, "both sides see the same bridge");
        assert!(rel(overlap, expected) < 0.01, "{law:?} {bridge_law}: overlap {overlap:e}, expected {expected:e}");
    }
}
