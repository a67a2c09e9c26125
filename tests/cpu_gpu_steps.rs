//! The GPU stepper against the CPU stepper over many steps: 500-step trajectories of 2,000
//! particles agree within 1e-3 of the smallest radius, dry and moist (bridges forming, holding and
//! rupturing, liquid conserved on both), and two GPU runs are bit-identical.
//! Runs on lavapipe in CI (GRANFLOW_REQUIRE_GPU=1 turns a missing adapter into a failure).

mod support;

use glam::Vec3;
use granflow::gpu::context::GpuContext;
use granflow::gpu::stepper::GpuStepper;
use granflow::record::Totals;
use granflow::stepper::{SimState, Stepper};
use granflow::world::sizes::Rng;
use serde_json::json;
use support::*;

/// 2,000 polydisperse spheres falling into a box of planes and onto an STL floor, dry or with the
/// given particle `moisture`.
fn setup(
    moisture: Option<serde_json::Value>,
) -> (std::sync::Arc<granflow::world::World>, Vec<granflow::world::particles::NewParticle>) {
    setup_with(moisture, None)
}

/// `setup` with `contact_slots` history slots per particle (None: the default).
fn setup_with(
    moisture: Option<serde_json::Value>,
    contact_slots: Option<u32>,
) -> (std::sync::Arc<granflow::world::World>, Vec<granflow::world::particles::NewParticle>) {
    let stl = flat_mesh_stl("gpu-steps", -0.05, -0.05, 0.1, 0.0, 6);
    let plane = |name: &str, point: [f64; 3], normal: [f64; 3]| json!({"name": name, "material": "w", "shape": {"type": "plane", "point": point, "normal": normal}});
    let walls = json!([
        {"name": "floor", "material": "w", "shape": {"type": "stl", "file": stl}},
        plane("x0", [-0.022, 0.0, 0.0], [1.0, 0.0, 0.0]),
        plane("x1", [0.022, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        plane("y0", [0.0, -0.022, 0.0], [0.0, 1.0, 0.0]),
        plane("y1", [0.0, 0.022, 0.0], [0.0, -1.0, 0.0]),
    ]);
    let mut case = base_case(hertz_material(2e8, 0.5, 0.5, 0.05), [0.0, 0.0, -9.81], walls, 0.1);
    case["domain"] = json!({"min": [-0.04, -0.04, -0.01], "max": [0.04, 0.04, 0.09]});
    case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 0.002, "max": 0.004});
    if let Some(m) = moisture {
        case["materials"]["m"]["moisture"] = m;
    }
    if let Some(slots) = contact_slots {
        case["numerics"] = json!({"contact_slots": slots});
    }
    let world = world(&case);
    let mut rng = Rng::new(8);
    let mut particles: Vec<granflow::world::particles::NewParticle> = Vec::new();
    while particles.len() < 2000 {
        let r = rng.range(0.001, 0.002) as f32;
        let p = Vec3::new(rng.range(-0.02, 0.02) as f32, rng.range(-0.02, 0.02) as f32, rng.range(0.002, 0.07) as f32);
        if particles.iter().all(|q| q.position.distance(p) > q.radius + r) {
            let v = Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * 0.5;
            particles.push(world.kinds[0].particle(p, r, v));
        }
    }
    (world, particles)
}

fn initial(world: &granflow::world::World, particles: &[granflow::world::particles::NewParticle]) -> SimState {
    let mut state = SimState::default();
    for (i, p) in particles.iter().enumerate() {
        state.particles.push(*p, i as u32, world.contact_slots(), world.wall_slots());
    }
    state.next_id = particles.len() as u32;
    state
}

/// Positions by persistent id.
fn by_id(state: &SimState) -> Vec<Vec3> {
    let mut out = vec![Vec3::ZERO; state.particles.len()];
    for (k, &id) in state.particles.id.iter().enumerate() {
        out[id as usize] = state.particles.position[k].truncate();
    }
    out
}

fn run(stepper: &mut dyn Stepper, steps: usize) -> Totals {
    let mut totals = Totals::default();
    for _ in 0..steps {
        stepper.step(&mut totals).expect("no blow-up");
    }
    stepper.report_pending(&mut totals);
    totals
}

#[test]
fn trajectories_agree_with_the_cpu_and_gpu_runs_repeat_exactly() {
    let Some(ctx) = gpu_or_skip() else { return };
    let (world, particles) = setup(None);
    let mut cpu = granflow::cpu::CpuStepper::new(world.clone(), initial(&world, &particles), 2);
    let cpu_totals = run(&mut cpu, 500);
    let mut gpu = GpuStepper::new(ctx, world.clone(), initial(&world, &particles)).unwrap();
    let gpu_totals = run(&mut gpu, 500);
    let (c, g) = (by_id(cpu.state()), by_id(gpu.state()));
    let worst = c.iter().zip(&g).map(|(a, b)| a.distance(*b)).fold(0.0f32, f32::max);
    let tolerance = 1e-3 * world.min_radius;
    println!(
        "largest position difference after 500 steps: {worst:.3e} m (tolerance {tolerance:.1e} m); impacts cpu {} gpu {}; dissipated cpu {:.6e} gpu {:.6e} J",
        cpu_totals.impacts,
        gpu_totals.impacts,
        cpu_totals.dissipated(),
        gpu_totals.dissipated()
    );
    assert!(worst <= tolerance);
    assert!(
        cpu_totals.impacts > 10 && cpu_totals.dissipated() > 0.0,
        "contacts must happen for the check to mean something"
    );
    assert!(rel(gpu_totals.dissipated(), cpu_totals.dissipated()) < 1e-3);
    // The same case again on the GPU: bit for bit.
    let ctx = GpuContext::new().unwrap().unwrap();
    let mut again = GpuStepper::new(ctx, world.clone(), initial(&world, &particles)).unwrap();
    run(&mut again, 500);
    assert!(again.state().particles == gpu.state().particles, "two GPU runs differ");
}

/// Moist spheres (5 wt %, Willett bridges with the viscous force): the same trajectory check, and
/// the liquid (free plus in bridges) is conserved on both paths to f32 rounding.
#[test]
fn moist_trajectories_agree_with_the_cpu() {
    let Some(ctx) = gpu_or_skip() else { return };
    let moisture = json!({"water_content_wt_pct": 5.0, "contact_angle_deg": 10.0, "viscosity": 1e-3});
    let (world, particles) = setup(Some(moisture));
    let start = initial(&world, &particles).particles.liquid_total();
    let mut cpu = granflow::cpu::CpuStepper::new(world.clone(), initial(&world, &particles), 2);
    run(&mut cpu, 500);
    let mut gpu = GpuStepper::new(ctx, world.clone(), initial(&world, &particles)).unwrap();
    run(&mut gpu, 500);
    let (c, g) = (by_id(cpu.state()), by_id(gpu.state()));
    let worst = c.iter().zip(&g).map(|(a, b)| a.distance(*b)).fold(0.0f32, f32::max);
    let tolerance = 1e-3 * world.min_radius;
    let bridges = |s: &SimState| s.particles.contacts_in_use().filter(|c| c.bridge_volume > 0.0).count();
    let (cpu_liquid, gpu_liquid) = (cpu.state().particles.liquid_total(), gpu.state().particles.liquid_total());
    println!(
        "moist: largest position difference {worst:.3e} m (tolerance {tolerance:.1e} m); bridges cpu {} gpu {}; \
         liquid start {start:.6e} cpu {cpu_liquid:.6e} gpu {gpu_liquid:.6e} m^3",
        bridges(cpu.state()),
        bridges(gpu.state())
    );
    assert!(bridges(cpu.state()) > 1000, "bridges must form for the check to mean something");
    assert!(worst <= tolerance);
    assert!(rel(cpu_liquid, start) < 1e-5 && rel(gpu_liquid, start) < 1e-5, "liquid is conserved");
}

/// Slot overflows and the deepest overlap are counted at every GPU step, not only at the steps the
/// host reads back: with 1 history slot per particle (too few once the spheres land) both
/// steppers count the same overflows over 500 steps (5 synchronisations), far more than the
/// steps at the synchronisations alone hold. Which contacts keep the few slots depends on
/// the order they are visited in: the CPU's neighbour list is ordered as the GPU's cell search.
#[test]
fn slot_overflows_are_counted_every_step_on_the_gpu() {
    let Some(ctx) = gpu_or_skip() else { return };
    let (world, particles) = setup_with(None, Some(1));
    let mut cpu = granflow::cpu::CpuStepper::new(world.clone(), initial(&world, &particles), 2);
    run(&mut cpu, 500);
    let mut gpu = GpuStepper::new(ctx, world.clone(), initial(&world, &particles)).unwrap();
    run(&mut gpu, 500);
    let (c, g) = (cpu.state().overflow, gpu.state().overflow);
    println!("contact overflows cpu {} gpu {}, wall cpu {} gpu {}", c.contact, g.contact, c.wall, g.wall);
    assert!(c.contact > 100, "the pack overflows its slots");
    assert!(rel(g.contact as f64, c.contact as f64) < 1e-3, "overflow counts");
    assert_eq!(g.wall, c.wall);
}
