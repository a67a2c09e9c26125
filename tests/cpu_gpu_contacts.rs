//! The GPU contact pass against the CPU reference, from identical states: forces, torques and
//! contact histories of a dense polydisperse pack touching an STL mesh, a belt and a rotating
//! cylinder agree within 1e-5 relative (1e-9 N absolute floor), dry and moist (liquid bridges
//! forming, holding separated spheres, rupturing; both force laws). Runs on lavapipe in CI.

mod support;

use glam::{Vec3, Vec4};
use granflow::cpu::contacts::{ContactInputs, ContactOutputs, ContactScratch, particle_contacts};
use granflow::gpu::contact_pass::GpuContactPass;
use granflow::gpu::context::GpuContext;
use granflow::grid::neighbours::NeighbourList;
use granflow::grid::{CellLists, counting_sort};
use granflow::layout::*;
use granflow::stepper::Stepper;
use granflow::world::sizes::Rng;
use serde_json::json;
use support::*;

fn close(a: Vec3, b: Vec3, scale: f32) -> bool {
    (a - b).length() <= 1e-5 * scale.max(a.length()).max(b.length()) + 1e-9
}

/// What a compared pass held.
#[derive(Debug, Default)]
struct Held {
    pairs: usize,
    wall_pairs: usize,
    /// Particle bridges: carried over (each side reads its partner's share), formed in this pass,
    /// holding separated spheres.
    bridges: usize,
    formed: usize,
    separated: usize,
    wall_bridges: usize,
}

#[test]
fn one_contact_pass_matches_the_cpu() {
    let Some(ctx) = gpu_or_skip() else { return };
    let held = compare_one_pass(&ctx, None);
    assert_eq!(held.bridges + held.formed + held.wall_bridges, 0, "a dry pack has no bridges");
}

/// Moist material (5 wt %, σ = 0.072 N/m, θ = 10° on the particles, 20° on the walls): bridges
/// in every state, with the viscous force on (Willett) and off (toroidal).
#[test]
fn one_moist_contact_pass_matches_the_cpu() {
    let Some(ctx) = gpu_or_skip() else { return };
    for (law, viscosity) in [("willett", 1e-3), ("toroidal", 0.0)] {
        let moisture = json!({"water_content_wt_pct": 5.0, "contact_angle_deg": 10.0, "bridge_force_law": law,
                              "viscosity": viscosity});
        let held = compare_one_pass(&ctx, Some(moisture));
        eprintln!("{law}: {held:?}");
        // Bridges forming in the pass itself are covered by the trajectory test (tests/cpu_gpu_steps.rs):
        // from a state just after a contact pass, positions have not moved.
        assert!(held.bridges > 100, "{law}: bridges active");
        assert!(held.separated > 0, "{law}: bridges holding separated spheres");
        assert!(held.wall_bridges > 0, "{law}: wall bridges");
    }
}

/// Sum of the magnitudes of the forces on particle i: elastic normal forces and bridge forces
/// (bounded by 2π R σ cos θ, Willett's contact value, doubled for the toroidal law) at particle
/// contacts, and the wall contacts' total forces.
fn contact_force_terms(world: &granflow::world::World, p: &granflow::world::particles::Particles, i: usize) -> f32 {
    let (slots, wall_slots) = (world.contact_slots(), world.wall_slots());
    let n_mat = world.material_names.len();
    let mut sum = 0.0;
    for c in p.contacts[i * slots..(i + 1) * slots].iter().take_while(|c| c.partner != EMPTY_SLOT) {
        let j = p.id.iter().position(|&id| id == c.partner).unwrap();
        let (ri, rj) = (p.position[i].w, p.position[j].w);
        let table = &world.contacts.particle[p.material[i] as usize * n_mat + p.material[j] as usize];
        let overlap = ri + rj - p.position[i].truncate().distance(p.position[j].truncate());
        let r_eff = ri * rj / (ri + rj);
        if overlap > 0.0 {
            sum += granflow::physics::normal_force(table, overlap, 0.0, 1.0, r_eff).force;
        }
        sum += 4.0 * std::f32::consts::PI * 2.0 * r_eff * table.surface_tension;
    }
    for c in p.wall_contacts[i * wall_slots..(i + 1) * wall_slots].iter().take_while(|c| c.primitive != EMPTY_SLOT) {
        sum += Vec3::from(c.force).length();
    }
    sum
}

fn compare_one_pass(ctx: &GpuContext, moisture: Option<serde_json::Value>) -> Held {
    let stl = flat_mesh_stl("gpu-mesh", -0.06, -0.06, 0.12, -0.03, 8);
    let walls = json!([
        {"name": "mesh", "material": "w", "shape": {"type": "stl", "file": stl}},
        {"name": "belt", "material": "w", "shape": {"type": "plane", "point": [0.0, 0.03, 0.0], "normal": [0.0, -1.0, 0.0],
            "size": [0.12, 0.12], "length_direction": [1.0, 0.0, 0.0], "surface_velocity": [0.5, 0.0, 0.0]}},
        {"name": "roll", "material": "w", "shape": {"type": "cylinder", "axis_start": [0.0, -0.05, 0.0], "axis_end": [0.0, 0.05, 0.0],
            "radius": 0.04, "rpm": 30.0, "contact": "inside"}},
    ]);
    let mut case = base_case(hertz_material(5e7, 0.5, 0.4, 0.05), [0.0, 0.0, -9.81], walls, 0.02);
    case["domain"] = json!({"min": [-0.06, -0.06, -0.06], "max": [0.06, 0.06, 0.06]});
    case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 0.002, "max": 0.006});
    if let Some(m) = &moisture {
        case["materials"]["m"]["moisture"] = m.clone();
        case["wall_materials"]["w"]["moisture"] = json!({"contact_angle_deg": 20.0});
    }
    let world = world(&case);
    // A polydisperse gas, settled for a while so contacts carry history.
    let mut rng = Rng::new(4);
    let mut particles = Vec::new();
    while particles.len() < 2500 {
        let r = rng.range(0.001, 0.003) as f32;
        let p = Vec3::new(
            rng.range(-0.035, 0.035) as f32,
            rng.range(-0.025, 0.025) as f32,
            rng.range(-0.025, 0.035) as f32,
        );
        if p.length() < 0.037 - r {
            // Faster when moist, so that bridges keep forming against the cohesion.
            let speed = if moisture.is_some() { 2.0 } else { 0.2 };
            let v = Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * speed;
            particles.push(world.kinds[0].particle(p, r, v));
        }
    }
    let mut s = stepper(&world, &particles, 2);
    let mut totals = granflow::record::Totals::default();
    for _ in 0..300 {
        let _ = s.step(&mut totals);
    }
    let state = s.state().clone();
    let p = &state.particles;
    let n = p.len();
    let cells_of: Vec<u32> = p.position.iter().map(|x| world.grid.cell_index(x.truncate())).collect();
    let mut cells = CellLists::default();
    counting_sort(&cells_of, world.grid.num_cells(), &mut cells);
    let mut params = world.params;
    params.num_particles = n as u32;
    let (slots, wall_slots) = (world.contact_slots(), world.wall_slots());

    // CPU reference of the same pass.
    let neighbours = NeighbourList::build(&world.grid, &cells, &p.position, world.bridge_reach);
    let inputs = ContactInputs::new(&world, &params, p, &neighbours, &cells_of);
    let mut force = vec![Vec4::ZERO; n];
    let mut torque = vec![Vec4::ZERO; n];
    let mut contacts = vec![ContactSlot::default(); n * slots];
    // The pass updates wall rows in place.
    let mut wall_contacts = p.wall_contacts.clone();
    let mut summaries = vec![ContactSummary::default(); n];
    let mut scratch = ContactScratch::default();
    for i in 0..n {
        let out = ContactOutputs {
            force: &mut force[i],
            torque: &mut torque[i],
            contacts: &mut contacts[i * slots..(i + 1) * slots],
            wall_contacts: &mut wall_contacts[i * wall_slots..(i + 1) * wall_slots],
            summary: &mut summaries[i],
        };
        particle_contacts(&inputs, i, out, &mut scratch);
    }

    let gpu = GpuContactPass::new(ctx, &world).run_once(ctx, &params, p, &cells).expect("GPU contact pass");
    let mut held = Held::default();
    let force_scale = force.iter().map(|f| f.truncate().length()).fold(0.0f32, f32::max);
    for i in 0..n {
        // The net force is a sum that can cancel (a capillary pull against a spring): its rounding
        // is relative to the terms, so the scale is the sum of the contact forces' magnitudes.
        let force_terms = contact_force_terms(&world, p, i);
        assert!(
            close(force[i].truncate(), gpu.force[i].truncate(), force_terms),
            "force of {i}: cpu {:?} gpu {:?}",
            force[i],
            gpu.force[i]
        );
        assert!(
            close(torque[i].truncate(), gpu.torque[i].truncate(), 0.0),
            "torque of {i}: cpu {:?} gpu {:?}",
            torque[i],
            gpu.torque[i]
        );
        let row = |v: &[ContactSlot]| {
            v[i * slots..(i + 1) * slots].iter().take_while(|c| c.partner != EMPTY_SLOT).copied().collect::<Vec<_>>()
        };
        // The free liquid left after bridges formed and ruptured.
        let liquid_scale = p.angular_velocity[i].w;
        assert!(
            (force[i].w - gpu.force[i].w).abs() <= 1e-5 * liquid_scale + 1e-20,
            "liquid of {i}: cpu {:e} gpu {:e}",
            force[i].w,
            gpu.force[i].w
        );
        let (c, g) = (row(&contacts), row(&gpu.contacts));
        let old_partners: Vec<u32> = row(&p.contacts).iter().map(|s| s.partner).collect();
        assert_eq!(c.len(), g.len(), "contacts of {i}");
        for (a, b) in c.iter().zip(&g) {
            assert_eq!(a.partner, b.partner);
            let bridge_close = |x: f32, y: f32| (x - y).abs() <= 1e-5 * x.abs().max(y.abs());
            assert!(bridge_close(a.liquid_given, b.liquid_given), "liquid given {i}-{}: {a:?} {b:?}", a.partner);
            assert!(a.liquid_given >= 0.0 && b.liquid_given >= 0.0, "a new bridge's share left unscaled: {a:?} {b:?}");
            if a.liquid_given > 0.0 && !old_partners.contains(&a.partner) {
                held.formed += 1;
            } else if a.liquid_given > 0.0 {
                held.bridges += 1;
                let j = p.id.iter().position(|&id| id == a.partner).unwrap();
                if p.position[i].truncate().distance(p.position[j].truncate()) > p.position[i].w + p.position[j].w {
                    held.separated += 1;
                }
            }
            let spring_scale = Vec3::from(a.tangential_spring).length();
            assert!(
                close(a.tangential_spring.into(), b.tangential_spring.into(), spring_scale),
                "spring of {i}-{}: cpu {a:?} gpu {b:?}",
                a.partner
            );
            assert!(
                close(a.rolling_torque.into(), b.rolling_torque.into(), 0.0),
                "rolling spring of {i}-{}",
                a.partner
            );
        }
        held.pairs += c.len();
        let wrow = |v: &[WallContactSlot]| {
            v[i * wall_slots..(i + 1) * wall_slots]
                .iter()
                .take_while(|c| c.primitive != EMPTY_SLOT)
                .copied()
                .collect::<Vec<_>>()
        };
        let (c, g) = (wrow(&wall_contacts), wrow(&gpu.wall_contacts));
        assert_eq!(c.len(), g.len(), "wall contacts of {i}");
        for (a, b) in c.iter().zip(&g) {
            assert_eq!((a.primitive, a.feature, a.flags), (b.primitive, b.feature, b.flags));
            assert!(close(a.force.into(), b.force.into(), 0.0));
            assert!(
                (a.bridge_volume - b.bridge_volume).abs() <= 1e-5 * a.bridge_volume.abs().max(b.bridge_volume.abs())
            );
            held.wall_bridges += usize::from(a.bridge_volume > 0.0);
            assert!(close(
                a.tangential_spring.into(),
                b.tangential_spring.into(),
                Vec3::from(a.tangential_spring).length()
            ));
        }
        held.wall_pairs += c.len();
        assert_eq!(summaries[i].contact_overflow, gpu.summaries[i].contact_overflow);
        assert_eq!(summaries[i].max_overlap_partner, gpu.summaries[i].max_overlap_partner);
    }
    let kinds: std::collections::BTreeSet<u32> = wall_contacts
        .chunks(wall_slots)
        .flat_map(|r| {
            r.iter()
                .take_while(|c| c.primitive != EMPTY_SLOT)
                .map(|c| world.walls.primitives[c.primitive as usize].wall)
        })
        .collect();
    eprintln!(
        "{n} particles, {} particle contacts, {} wall contacts on walls {kinds:?}, largest force {force_scale:.3e} N",
        held.pairs, held.wall_pairs
    );
    assert!(held.pairs > n, "a dense pack: more contacts than particles");
    assert_eq!(kinds.len(), 3, "the mesh, the belt and the cylinder all carry contacts");
    held
}
