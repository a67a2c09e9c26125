//! The GPU stepper reads its binning status back at synchronisations: crowded cells sorted by rank
//! are counted and warned about once, a cell too crowded for the in-cell sort stops the run with
//! a message naming the cell, the count and what to change. The crowded cell here is the parking
//! cell: particles that left the domain wait there, outside every neighbour search, for the host to
//! remove them at the next output. Runs on lavapipe in CI (GRANFLOW_REQUIRE_GPU=1).

mod support;

use glam::Vec3;
use granflow::gpu::binning::{RANK_MAX, SORT_MAX};
use granflow::gpu::context::GpuContext;
use granflow::gpu::stepper::GpuStepper;
use granflow::record::Totals;
use granflow::stepper::{SimState, Stepper, StopKind};
use granflow::world::particles::NewParticle;
use granflow::world::sizes::Rng;
use serde_json::json;
use support::*;

/// A box of 4 mm beads on a floor; `leaving` beads start within half a step of the domain's
/// −z face inside the footprint of one cell, moving down at 1 m/s, so all of them leave in the
/// first step and are parked; 200 beads rest on the floor elsewhere.
fn setup(leaving: usize) -> (std::sync::Arc<granflow::world::World>, SimState) {
    let walls = json!([{"name": "floor", "material": "w", "shape": {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}}]);
    let mut case = base_case(linear_material(2e4, 0.5, 0.5, 0.0), [0.0, 0.0, -9.81], walls, 0.02);
    case["domain"] = json!({"min": [-0.05, -0.05, -0.01], "max": [0.05, 0.05, 0.05]});
    case["particle_sets"][0]["size"] = json!({"type": "constant", "diameter": 0.004});
    let world = world(&case);
    let grid = world.grid;
    let dt = world.params.dt;
    let mut rng = Rng::new(3);
    let mut particles: Vec<NewParticle> = Vec::new();
    // The outlet cell: (2, 3, 0), its x-y footprint.
    let lo = grid.origin + Vec3::new(2.0, 3.0, 0.0) * grid.cell_size;
    for _ in 0..leaving {
        let p = Vec3::new(
            lo.x + rng.range(0.01, 0.99) as f32 * grid.cell_size,
            lo.y + rng.range(0.01, 0.99) as f32 * grid.cell_size,
            world.params.domain_min[2] + rng.range(0.0, 0.4) as f32 * dt,
        );
        particles.push(sphere(p, 0.002, Vec3::new(0.0, 0.0, -1.0)));
    }
    // Resting beads on a lattice far from the outlet cell.
    for k in 0..200 {
        let p = Vec3::new(
            0.01 + 0.0045 * (k % 8) as f32,
            0.01 + 0.0045 * ((k / 8) % 5) as f32,
            0.002 + 0.0045 * (k / 40) as f32,
        );
        particles.push(sphere(p, 0.002, Vec3::ZERO));
    }
    let mut state = SimState::default();
    for (i, p) in particles.iter().enumerate() {
        state.particles.push(*p, i as u32, world.contact_slots(), world.wall_slots());
    }
    state.next_id = particles.len() as u32;
    (world, state)
}

#[test]
fn crowded_cells_sorted_by_rank_are_counted_and_warned_about_once() {
    let Some(ctx) = gpu_or_skip() else { return };
    let leaving = 300;
    assert!(leaving as u32 > SORT_MAX);
    let (world, state) = setup(leaving);
    let mut gpu = GpuStepper::new(ctx, world.clone(), state).unwrap();
    let mut totals = Totals::default();
    for _ in 0..10 {
        gpu.step(&mut totals).expect("no stop");
    }
    // The first read-back: 10 binnings, each with the one crowded cell.
    let outflow = gpu.state().outflow.total_count();
    let b = gpu.binning_totals();
    let warnings = gpu.take_warnings();
    println!("after 10 steps: {b:?}, {outflow} left the domain; warnings: {warnings:?}");
    assert_eq!(outflow, leaving as u64, "all the beads at the outlet left in the first step");
    assert_eq!(b.binnings, 10);
    assert_eq!(b.ranked_cells, 10, "one crowded cell in each of the 10 binnings");
    assert_eq!(b.unsorted_cells, 0);
    assert_eq!(b.max_count, leaving as u32, "the parked beads fill the parking cell");
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("sorted by rank") && warnings[0].contains(&format!("largest {leaving}")),
        "{warnings:?}"
    );
    // The synchronisation removed them: no crowded cell any more, and no second warning.
    for _ in 0..10 {
        gpu.step(&mut totals).expect("no stop");
    }
    assert_eq!(gpu.binning_totals(), b, "the totals change only at a synchronisation");
    gpu.state();
    let b = gpu.binning_totals();
    println!("after 20 steps: {b:?}");
    assert_eq!((b.binnings, b.ranked_cells, b.unsorted_cells), (20, 10, 0));
    assert!(gpu.take_warnings().is_empty());
    let notes = gpu.run_notes();
    assert!(notes[0].contains("over 20 steps: largest cell 300 particles; 10 cell-steps"), "{notes:?}");
}

#[test]
fn a_cell_too_crowded_to_sort_stops_the_run_with_what_to_change() {
    let Some(ctx) = gpu_or_skip() else { return };
    let leaving = RANK_MAX as usize + 1000;
    let (world, state) = setup(leaving);
    let mut gpu = GpuStepper::new(ctx, world.clone(), state).unwrap();
    let mut totals = Totals::default();
    for _ in 0..3 {
        gpu.step(&mut totals).expect("the binning status is read only at the next synchronisation");
    }
    // An output interval: the read-back finds the unsorted cell; the error waits for the driver.
    gpu.state();
    let stop = gpu.take_stop().expect("the run must stop");
    let text = stop.to_string();
    println!("{text}");
    assert_eq!(stop.kind, StopKind::Gpu);
    assert!(text.starts_with("the GPU run had to stop at t = "), "{text}");
    assert!(text.contains(&format!("more than {RANK_MAX} particles")), "{text}");
    assert!(text.contains(&format!("largest cell: {leaving} particles")), "{text}");
    assert!(text.contains("the list of particles that left the domain since the last output"), "{text}");
    assert!(text.contains("--backend cpu") && text.contains("time.output_interval"), "{text}");
    let b = gpu.binning_totals();
    assert_eq!((b.binnings, b.unsorted_cells, b.unsorted_cell), (3, 3, Some(world.grid.num_cells() as u32)));
    // Through `step` instead: the same stop, returned by the step after the read-back.
    let (world, state) = setup(leaving);
    let ctx = GpuContext::new().unwrap().unwrap();
    let mut gpu = GpuStepper::new(ctx, world, state).unwrap();
    gpu.step(&mut totals).unwrap();
    gpu.state();
    let err = gpu.step(&mut totals).expect_err("the step after the read-back returns the stop");
    assert_eq!(err.kind, StopKind::Gpu);
    assert!(err.to_string().contains("largest cell"), "{err}");
}
