//! Liquid bridges in the stepper: equilibrium overlap of two moist spheres, rupture at S_c,
//! liquid conservation over a moist gas, and a moist sphere hanging under a plate. The force laws
//! themselves are checked against a Young-Laplace solution in tests/capillary_laws.rs.

mod support;

use glam::Vec3;
use granflow::layout::EMPTY_SLOT;
use granflow::physics::capillary::{bridge_share, capillary_force, rupture_distance};
use granflow::stepper::Stepper;
use granflow::world::World;
use granflow::world::sizes::Rng;
use serde_json::{Value, json};
use support::*;

const SIGMA: f64 = 0.072;

/// A case with moist material `m` (`wt` % water, contact angle `theta_deg`, `law`) and walls `w`.
fn moist_case(material: Value, wt: f64, theta_deg: f64, law: &str, gravity: [f64; 3], walls: Value) -> Value {
    let mut case = base_case(material, gravity, walls, 0.02);
    case["materials"]["m"]["moisture"] = json!({"water_content_wt_pct": wt, "surface_tension": SIGMA, "contact_angle_deg": theta_deg, "bridge_force_law": law});
    case["wall_materials"]["w"]["moisture"] = json!({"contact_angle_deg": theta_deg});
    case
}

fn moist_sphere(world: &World, position: Vec3, radius: f32, velocity: Vec3) -> granflow::world::particles::NewParticle {
    world.kinds[0].particle(position, radius, velocity)
}

/// Two equal moist spheres meeting slowly settle where the spring balances the capillary pull,
/// which is capped at its contact value: k δ = F_cap(V, 0) (linear) and 4/3 E* sqrt(R*) δ^{3/2} =
/// F_cap(V, 0) (Hertz), V the two shares of the spheres' liquid. Within 1 %.
#[test]
fn two_moist_spheres_settle_at_the_equilibrium_overlap() {
    let r = 0.002f32;
    for (material, law) in [
        (linear_material(200.0, 0.3, 0.3, 0.0), "willett"),
        (linear_material(200.0, 0.3, 0.3, 0.0), "toroidal"),
        (hertz_material(1e6, 0.3, 0.3, 0.0), "willett"),
    ] {
        let world = world(&moist_case(material, 2.0, 0.0, law, [0.0; 3], json!([])));
        let a = moist_sphere(&world, Vec3::new(-r * 1.005, 0.0, 0.0), r, Vec3::new(0.005, 0.0, 0.0));
        let b = moist_sphere(&world, Vec3::new(r * 1.005, 0.0, 0.0), r, Vec3::new(-0.005, 0.0, 0.0));
        let liquid = a.liquid;
        let mut s = stepper(&world, &[a, b], 1);
        step(&mut s, 40_000);
        let p = &s.state().particles;
        let overlap = 2.0 * r - p.position[0].truncate().distance(p.position[1].truncate());
        let table = &world.contacts.particle[0];
        assert_ne!(table.bridge_law, granflow::layout::BRIDGE_NONE, "a wet pair");
        let volume = 2.0 * bridge_share(r, r) * liquid;
        let pull = capillary_force(table, volume, 0.0, r, r);
        let expected = if table.model == granflow::layout::MODEL_HERTZ {
            (3.0 * pull / (4.0 * table.normal_stiffness * (0.5 * r).sqrt())).powf(2.0 / 3.0)
        } else {
            pull / table.normal_stiffness
        };
        let speed = p.velocity[0].truncate().length();
        println!(
            "{law} model {}: overlap {overlap:.5e} m, expected {expected:.5e} m (pull {pull:.4e} N), speed {speed:.1e}",
            table.model
        );
        assert!(((overlap / expected) - 1.0).abs() < 0.01, "{law}: overlap {overlap:e}, expected {expected:e}");
        assert!(p.bridge_volume(0, p.id[1]) == volume, "the bridge holds both shares");
        assert!(p.bridge_volume(1, p.id[0]) == volume, "both sides see the same bridge");
    }
}

/// Two bridged spheres pulled apart fast (the bridge barely slows them): the bridge holds while
/// the gap is below S_c = (1 + θ/2) V^{1/3} and ruptures in the first step at or beyond it, so the
/// gap at rupture lies within one step's travel past S_c; each sphere gets its share back.
#[test]
fn bridge_ruptures_at_the_critical_separation() {
    let r = 0.002f32;
    for theta_deg in [0.0, 30.0] {
        let world =
            world(&moist_case(linear_material(1e3, 0.9, 0.3, 0.0), 5.0, theta_deg, "willett", [0.0; 3], json!([])));
        let touching = r * (1.0 - 1e-4);
        let a = moist_sphere(&world, Vec3::new(-touching, 0.0, 0.0), r, Vec3::ZERO);
        let b = moist_sphere(&world, Vec3::new(touching, 0.0, 0.0), r, Vec3::ZERO);
        let liquid = a.liquid;
        let mut s = stepper(&world, &[a, b], 1);
        step(&mut s, 2);
        let p = &s.state().particles;
        let volume = p.bridge_volume(0, p.id[1]);
        assert!(volume > 0.0, "a bridge formed");
        let speed = 0.5f32;
        for (k, sign) in [(0usize, -1.0f32), (1, 1.0)] {
            s.state_mut().particles.velocity[k] =
                Vec3::new(sign * speed, 0.0, 0.0).extend(s.state().particles.velocity[k].w);
        }
        let critical = rupture_distance(volume, (theta_deg as f32).to_radians());
        let dt = world.params.dt;
        let gap = |s: &mut granflow::cpu::CpuStepper| {
            let p = &s.state().particles;
            p.position[0].truncate().distance(p.position[1].truncate()) - 2.0 * r
        };
        let mut held_at = f32::NAN;
        let mut ruptured = false;
        while !ruptured {
            let g = gap(&mut s);
            if s.state().particles.contacts[0].partner == EMPTY_SLOT {
                let travel = 2.0 * speed * dt;
                println!(
                    "θ = {theta_deg}°: held at gap {held_at:.6e} m, ruptured at {g:.6e} m, S_c = {critical:.6e} m, step travel {travel:.2e} m"
                );
                assert!(held_at < critical && g >= critical, "rupture between the last held gap and the next");
                assert!(g - critical <= 1.01 * travel, "within one step's travel");
                let p = &s.state().particles;
                for k in 0..2 {
                    assert!(
                        (p.angular_velocity[k].w - liquid).abs() <= 1e-6 * liquid,
                        "sphere {k} gets its share back"
                    );
                }
                ruptured = true;
            } else {
                assert!(g < 10.0 * critical, "the bridge outlived its rupture distance");
                held_at = g;
                step(&mut s, 1);
            }
        }
    }
}

/// A gas of 1,000 moist spheres in a box of planes and a mesh: bridges form and rupture by the
/// thousand, and the liquid (free plus in bridges) stays what it was within 1e-6 (f32 rounding).
#[test]
fn liquid_is_conserved_in_a_moist_gas() {
    let stl = flat_mesh_stl("moist-gas", -0.05, -0.05, 0.1, -0.03, 8);
    let plane = |name: &str, point: [f64; 3], normal: [f64; 3]| json!({"name": name, "material": "w", "shape": {"type": "plane", "point": point, "normal": normal}});
    let walls = json!([
        {"name": "floor", "material": "w", "shape": {"type": "stl", "file": stl}},
        plane("top", [0.0, 0.0, 0.03], [0.0, 0.0, -1.0]),
        plane("x0", [-0.03, 0.0, 0.0], [1.0, 0.0, 0.0]),
        plane("x1", [0.03, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        plane("y0", [0.0, -0.03, 0.0], [0.0, 1.0, 0.0]),
        plane("y1", [0.0, 0.03, 0.0], [0.0, -1.0, 0.0]),
    ]);
    let mut case = moist_case(linear_material(2e4, 0.9, 0.3, 0.02), 3.0, 20.0, "willett", [0.0, 0.0, -2.0], walls);
    case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 0.002, "max": 0.004});
    let world = world(&case);
    let mut rng = Rng::new(11);
    let mut particles: Vec<granflow::world::particles::NewParticle> = Vec::new();
    while particles.len() < 1000 {
        let r = rng.range(0.001, 0.002) as f32;
        let p = Vec3::new(
            rng.range(-0.027, 0.027) as f32,
            rng.range(-0.027, 0.027) as f32,
            rng.range(-0.027, 0.027) as f32,
        );
        if particles.iter().all(|q| q.position.distance(p) > q.radius + r) {
            let v = Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * 0.3;
            particles.push(moist_sphere(&world, p, r, v));
        }
    }
    let mut s = stepper(&world, &particles, 2);
    let start = s.state().particles.liquid_total();
    let bridged = |s: &mut granflow::cpu::CpuStepper| {
        let p = &s.state().particles;
        let slots = p.contacts.len() / p.len();
        let mut set = std::collections::BTreeSet::new();
        for (i, row) in p.contacts.chunks(slots).enumerate() {
            for c in row.iter().take_while(|c| c.partner != EMPTY_SLOT).filter(|c| c.liquid_given > 0.0) {
                set.insert((p.id[i], c.partner));
            }
        }
        let walls = p.wall_contacts_in_use().filter(|c| c.bridge_volume > 0.0).count();
        (set, walls)
    };
    let (mut formed, mut ruptured, mut worst) = (0usize, 0usize, 0.0f64);
    let (mut before, mut wall_bridges) = bridged(&mut s);
    for _ in 0..200 {
        step(&mut s, 100);
        let (now, walls) = bridged(&mut s);
        formed += now.difference(&before).count();
        ruptured += before.difference(&now).count();
        wall_bridges = wall_bridges.max(walls);
        before = now;
        worst = worst.max(rel(s.state().particles.liquid_total(), start));
    }
    println!(
        "{formed} bridge sides formed, {ruptured} ruptured (sampled), up to {wall_bridges} wall bridges; worst liquid drift {worst:.2e}"
    );
    assert!(
        formed > 1000 && ruptured > 1000 && wall_bridges > 10,
        "bridges must come and go for the check to mean something"
    );
    assert!(worst < 1e-6, "liquid drift {worst:e}");
}

/// A moist sphere touching the underside of a plate hangs there when the wall bridge's pull at
/// contact (half its liquid, wall as a sphere of infinite radius) exceeds its weight, and drops
/// when it does not: at 0.9 and 1.1 times the threshold radius, for two moistures and both laws.
/// The same under a mesh ceiling folded by 1° (a faceted liner): at the fold the sphere touches
/// both faces, whose overlaps are nearly one overlap (physics.md, section 7), and one meniscus
/// holds it, so the threshold is the plate's (within cos 1° = 0.99985); a bridge on each face
/// would pull about twice as hard and hold the sphere of 1.1 times the threshold.
#[test]
fn moist_sphere_hangs_under_a_plate_below_the_threshold() {
    let plate = json!([{"name": "plate", "material": "w", "shape": {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, -1]}}]);
    // The fold along y at x = 0 is the ceiling's highest line; the faces fall away from it at 1°.
    let drop = 0.05 * 1f64.to_radians().tan();
    let mut fold = parallelogram_triangles([-0.05, -0.05, -drop], [0.05, 0.0, drop], [0.0, 0.1, 0.0], 2);
    fold.extend(parallelogram_triangles([0.0, -0.05, 0.0], [0.05, 0.0, -drop], [0.0, 0.1, 0.0], 2));
    let folded =
        json!([{"name": "liner", "material": "w", "shape": {"type": "stl", "file": mesh_stl("wet-fold", &fold)}}]);
    let g = 9.81f32;
    for (ceiling, walls) in [("plate", plate), ("1° fold", folded)] {
        for law in ["willett", "toroidal"] {
            for wt in [1.0, 5.0] {
                let world = world(&moist_case(
                    linear_material(100.0, 0.3, 0.3, 0.0),
                    wt,
                    0.0,
                    law,
                    [0.0, 0.0, -g as f64],
                    walls.clone(),
                ));
                let table = world.contacts.wall[0];
                let kind = &world.kinds[0];
                // Pull at contact minus weight, as a function of radius; bisect its root.
                let excess = |r: f32| {
                    let p = kind.particle(Vec3::ZERO, r, Vec3::ZERO);
                    capillary_force(&table, bridge_share(r, 0.0) * p.liquid, 0.0, r, 0.0) - p.mass * g
                };
                let (mut lo, mut hi) = (1e-4f32, 2e-2f32);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if excess(mid) > 0.0 { lo = mid } else { hi = mid }
                }
                let threshold = 0.5 * (lo + hi);
                for (factor, hangs) in [(0.9f32, true), (1.1, false)] {
                    let r = factor * threshold;
                    // Below the fold line, off the mesh's vertices.
                    let p = kind.particle(Vec3::new(0.0, 0.0013, -r * (1.0 - 1e-4)), r, Vec3::ZERO);
                    let mut s = stepper(&world, &[p], 1);
                    let steps = (0.3 / world.params.dt) as usize;
                    step(&mut s, steps);
                    // A dropped sphere falls out of the domain and is removed.
                    let particles = &s.state().particles;
                    let z = particles.position.first().map_or(f32::NEG_INFINITY, |x| x.z);
                    let held = z > -r - rupture_distance(bridge_share(r, 0.0) * p.liquid, 0.0);
                    let bridges = particles.wall_contacts_in_use().filter(|c| c.bridge_volume > 0.0).count();
                    println!(
                        "{ceiling}, {law}, {wt} wt %: threshold radius {threshold:.4e} m; r = {r:.4e} m: centre at \
                         {z:.4e} m, held {held}, {bridges} wall bridge(s)"
                    );
                    assert_eq!(held, hangs, "{ceiling}, {law}, {wt} wt %, r = {factor} × threshold");
                    if hangs {
                        assert_eq!(bridges, 1, "{ceiling}, {law}, {wt} wt %: one meniscus holds the sphere");
                    }
                }
            }
        }
    }
}

/// A moist sphere sliding across a shallow concave fold of a mesh (1°, frictionless and undamped,
/// as in tests/walls.rs) keeps one meniscus: the rising face's contact begins inside the flat
/// face's wedge and holds no bridge of its own, and when the flat face's contact ends its bridge
/// passes to it. So exactly one wall bridge holds the sphere at every step, the liquid stays what
/// it was, and the wall force turns with the contact, by 2 sin(0.5°) = 0.017 of the capillary pull
/// where the bridge passes, never stepping by a whole second pull. The first 0.1 s, across the
/// fold and through the handover, on the GPU: the same state.
#[test]
fn a_moist_sphere_crossing_a_shallow_fold_keeps_one_meniscus() {
    let fold = json!([{"name": "liner", "material": "w", "shape": {"type": "stl", "file": mesh_stl("wet-crossing", &concave_fold_triangles(1.0))}}]);
    let stiffness = 2500.0;
    let world =
        world(&moist_case(linear_material(stiffness, 1.0, 0.0, 0.0), 1.0, 20.0, "willett", [0.0, 0.0, -9.81], fold));
    let r = 0.005f32;
    let probe = moist_sphere(&world, Vec3::ZERO, r, Vec3::ZERO);
    let table = world.contacts.wall[0];
    let pull = capillary_force(&table, bridge_share(r, 0.0) * probe.liquid, 0.0, r, 0.0) as f64;
    // Resting at the overlap where the spring carries weight and pull.
    let resting = (probe.mass as f64 * 9.81 + pull) / stiffness;
    let start = moist_sphere(&world, Vec3::new(-0.003, 0.0013, r - resting as f32), r, Vec3::new(0.05, 0.0, 0.0));
    let liquid = start.liquid as f64;
    let mut s = stepper(&world, &[start], 1);
    let mut totals = granflow::record::Totals::default();
    let (mut worst_step, mut last_force) = (0.0f64, None::<Vec3>);
    let (mut bridges_seen, mut worst_liquid, mut furthest, mut handed_over_by) = (Vec::new(), 0.0f64, 0.0f32, None);
    let bridged_primitive = |p: &granflow::world::particles::Particles| {
        p.wall_contacts_in_use().find(|c| c.bridge_volume > 0.0).map(|c| c.primitive)
    };
    step(&mut s, 1);
    let flat_face = bridged_primitive(&s.state().particles).expect("a bridge forms at the start");
    for k in 0..(2.0 / world.params.dt) as usize {
        s.step(&mut totals).expect("no blow-up");
        let force = s.wall_forces()[0];
        let p = &s.state().particles;
        if let Some(last) = last_force {
            worst_step = worst_step.max((force - last).length() as f64 / pull);
        }
        last_force = Some(force);
        let bridges = p.wall_contacts_in_use().filter(|c| c.bridge_volume > 0.0).count();
        if !bridges_seen.contains(&bridges) {
            bridges_seen.push(bridges);
        }
        worst_liquid = worst_liquid.max((p.liquid_total() - liquid).abs() / liquid);
        if handed_over_by.is_none() && bridged_primitive(p).is_some_and(|q| q != flat_face) {
            handed_over_by = Some(k);
        }
        furthest = furthest.max(p.position[0].x);
        if furthest > 0.0 && p.position[0].x < -0.002 {
            break;
        }
    }
    println!(
        "capillary pull {pull:.4e} N; wall bridges held {bridges_seen:?}; largest force step {worst_step:.4} of the pull; \
         liquid drift {worst_liquid:.2e}; bridge on the rising face from step {handed_over_by:?}; furthest x {furthest:.4} m"
    );
    let handed_over_by = handed_over_by.expect("the bridge passed to the rising face");
    assert!(furthest > 0.001, "the sphere crossed the fold");
    assert_eq!(bridges_seen, vec![1], "one wall bridge at every step");
    assert!(worst_liquid < 1e-6, "liquid drift {worst_liquid:.2e}");
    assert!(worst_step < 0.05, "the wall force stepped by {worst_step:.3} of the capillary pull");
    let Some(ctx) = gpu_or_skip() else { return };
    let steps = (0.1 / world.params.dt) as usize;
    assert!(handed_over_by < steps, "the handover lies within the GPU's steps");
    let mut cpu = stepper(&world, &[start], 1);
    step(&mut cpu, steps);
    let initial = stepper(&world, &[start], 1).state().clone();
    let mut gpu = granflow::gpu::stepper::GpuStepper::new(ctx, world.clone(), initial).expect("the GPU takes the case");
    for _ in 0..steps {
        gpu.step(&mut totals).expect("no blow-up");
    }
    let (on_gpu, on_cpu) = (&gpu.state().particles, &cpu.state().particles);
    let (x_gpu, x_cpu) = (on_gpu.position[0].truncate(), on_cpu.position[0].truncate());
    let (v_gpu, v_cpu) = (on_gpu.velocity[0].truncate(), on_cpu.velocity[0].truncate());
    let bridge = |p: &granflow::world::particles::Particles| {
        p.wall_contacts_in_use()
            .filter(|c| c.bridge_volume > 0.0)
            .map(|c| (c.primitive, c.bridge_volume))
            .collect::<Vec<_>>()
    };
    println!(
        "after {steps} steps: GPU x {x_gpu}, v {v_gpu}, bridges {:?}; CPU x {x_cpu}, v {v_cpu}, bridges {:?}",
        bridge(on_gpu),
        bridge(on_cpu)
    );
    assert_eq!(bridge(on_gpu), bridge(on_cpu), "the same bridge on the same face");
    // The capillary law's exp and pow round differently on the GPU (lavapipe) than in Rust's libm,
    // which shifts the undamped bounce on the contact spring: centres within 1e-8 m (2e-6 r),
    // velocities within the bounce's angular frequency sqrt(k / m) times that (measured: 4.8e-10 m
    // and 6.0e-7 m/s).
    let (dx, dv) = ((x_gpu - x_cpu).length() as f64, (v_gpu - v_cpu).length() as f64);
    let frequency = (stiffness / start.mass as f64).sqrt();
    assert!(dx < 1e-8 && dv < frequency * 1e-8, "the GPU's state differs by {dx:.2e} m, {dv:.2e} m/s");
}
