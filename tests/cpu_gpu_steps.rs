//! The GPU stepper against the CPU stepper over many steps: 500-step trajectories of 2,000
//! particles agree within 1e-3 of the smallest radius, dry and moist (bridges forming, holding and
//! rupturing, liquid conserved on both), and two GPU runs are bit-identical.
//! Runs on lavapipe in CI (GRANFLOW_REQUIRE_GPU=1 turns a missing adapter into a failure).

mod support;

use glam::Vec3;
use granflow::gpu::context::GpuContext;
use granflow::gpu::stepper::GpuStepper;
use granflow::record::{Fanout, ImpactLog, Totals};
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

/// `setup` with the given `numerics` (None: the defaults).
fn setup_with(
    moisture: Option<serde_json::Value>,
    numerics: Option<serde_json::Value>,
) -> (std::sync::Arc<granflow::world::World>, Vec<granflow::world::particles::NewParticle>) {
    let stl = flat_mesh_stl("gpu-steps", -0.05, -0.05, 0.1, 0.0, 6);
    let mut walls = vec![json!({"name": "floor", "material": "w", "shape": {"type": "stl", "file": stl}})];
    walls.extend(side_planes());
    let mut case = base_case(hertz_material(2e8, 0.5, 0.5, 0.05), [0.0, 0.0, -9.81], json!(walls), 0.1);
    case["domain"] = json!({"min": [-0.04, -0.04, -0.01], "max": [0.04, 0.04, 0.09]});
    case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 0.002, "max": 0.004});
    if let Some(m) = moisture {
        case["materials"]["m"]["moisture"] = m;
    }
    if let Some(numerics) = numerics {
        case["numerics"] = numerics;
    }
    let world = world(&case);
    let particles = scattered_spheres(&world, 8, 0.002, |rng| {
        Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * 0.5
    });
    (world, particles)
}

/// The four side walls of the 44 mm square box the spheres move in.
fn side_planes() -> Vec<serde_json::Value> {
    let plane = |name: &str, point: [f64; 3], normal: [f64; 3]| json!({"name": name, "material": "w", "shape": {"type": "plane", "point": point, "normal": normal}});
    vec![
        plane("x0", [-0.022, 0.0, 0.0], [1.0, 0.0, 0.0]),
        plane("x1", [0.022, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        plane("y0", [0.0, -0.022, 0.0], [0.0, 1.0, 0.0]),
        plane("y1", [0.0, 0.022, 0.0], [0.0, -1.0, 0.0]),
    ]
}

/// 2,000 non-overlapping spheres of radius 1–2 mm at random in x, y ∈ [−20, 20] mm and
/// z ∈ [`z_min`, 70 mm], with the velocity `velocity` draws.
fn scattered_spheres(
    world: &granflow::world::World,
    seed: u64,
    z_min: f64,
    mut velocity: impl FnMut(&mut Rng) -> Vec3,
) -> Vec<granflow::world::particles::NewParticle> {
    let mut rng = Rng::new(seed);
    let mut particles: Vec<granflow::world::particles::NewParticle> = Vec::new();
    while particles.len() < 2000 {
        let r = rng.range(0.001, 0.002) as f32;
        let p = Vec3::new(rng.range(-0.02, 0.02) as f32, rng.range(-0.02, 0.02) as f32, rng.range(z_min, 0.07) as f32);
        if particles.iter().all(|q| q.position.distance(p) > q.radius + r) {
            let v = velocity(&mut rng);
            particles.push(world.kinds[0].particle(p, r, v));
        }
    }
    particles
}

/// The state at t = 0 with `particles` and the world's inflows not yet started.
fn initial(world: &granflow::world::World, particles: &[granflow::world::particles::NewParticle]) -> SimState {
    let mut state = SimState {
        inflow: world.inflows.iter().map(granflow::world::inflow::InflowProgress::new).collect(),
        ..Default::default()
    };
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
    run_logged(stepper, steps).0
}

/// `run`, with every impact the stepper reports one by one.
fn run_logged(stepper: &mut dyn Stepper, steps: usize) -> (Totals, ImpactLog) {
    let (mut totals, mut log) = (Totals::default(), ImpactLog::default());
    for _ in 0..steps {
        stepper.step(&mut Fanout(vec![&mut totals, &mut log])).expect("no blow-up");
    }
    stepper.report_pending(&mut Fanout(vec![&mut totals, &mut log]));
    (totals, log)
}

/// The GPU reports the CPU's impacts (sorted the same way): same steps, particles, primitives and
/// masses, and velocity, point and normal within `tolerance` (m/s, m, 1).
fn assert_same_impacts(cpu: &ImpactLog, gpu: &ImpactLog, tolerance: f32) -> usize {
    let sorted = |log: &ImpactLog| {
        let mut v = log.0.clone();
        v.sort_by(|a, b| {
            (a.0, a.1.particle_id, a.1.primitive).partial_cmp(&(b.0, b.1.particle_id, b.1.primitive)).unwrap()
        });
        v
    };
    let (c, g) = (sorted(cpu), sorted(gpu));
    assert_eq!(c.len(), g.len(), "impact count");
    let mut worst = 0.0f32;
    for ((tc, a), (tg, b)) in c.iter().zip(&g) {
        assert_eq!((tc, a.particle_id, a.primitive, a.wall, a.mass), (tg, b.particle_id, b.primitive, b.wall, b.mass));
        worst =
            worst.max(a.velocity.distance(b.velocity)).max(a.point.distance(b.point)).max(a.normal.distance(b.normal));
    }
    println!("{} impacts on both, largest difference of velocity, point or normal {worst:.2e}", c.len());
    assert!(worst <= tolerance, "{worst} > {tolerance}");
    c.len()
}

#[test]
fn trajectories_agree_with_the_cpu_and_gpu_runs_repeat_exactly() {
    let Some(ctx) = gpu_or_skip() else { return };
    let (world, particles) = setup(None);
    let mut cpu = granflow::cpu::CpuStepper::new(world.clone(), initial(&world, &particles), 2);
    let (cpu_totals, cpu_log) = run_logged(&mut cpu, 500);
    let mut gpu = GpuStepper::new(ctx, world.clone(), initial(&world, &particles)).unwrap();
    let (gpu_totals, gpu_log) = run_logged(&mut gpu, 500);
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
    // The force on each wall after the last step, from each stepper's own wall-contact rows: within
    // the one-step tolerance, 1e-5 relative with a 1e-9 N floor (measured: 1.5e-8 N of 1.15 N on
    // the mesh, where 500 steps left the positions 5e-9 m apart).
    let (cpu_forces, gpu_forces) = (cpu.wall_forces(), gpu.wall_forces());
    assert_eq!(cpu_forces.len(), gpu_forces.len());
    assert!(cpu_forces.iter().any(|f| f.length() > 0.1), "some wall carries the spheres: {cpu_forces:?}");
    for (w, (c, g)) in cpu_forces.iter().zip(&gpu_forces).enumerate() {
        println!("wall {w}: cpu {c:?} gpu {g:?} N, difference {:.3e} N", c.distance(*g));
        assert!(c.distance(*g) <= 1e-5 * c.length() + 1e-9, "wall {w}: cpu {c:?} gpu {g:?}");
    }
    // Each impact, one by one, as the energy maps will read them.
    assert_eq!(assert_same_impacts(&cpu_log, &gpu_log, 1e-5), cpu_totals.impacts as usize);
    assert!(rel(gpu_totals.impact_energy, cpu_totals.impact_energy) < 1e-5);
    // With a log of 5 impacts: 5 reported one by one (which ones is the hardware's order), the
    // rest as a count and an energy, so the totals are the same; the run warns once.
    let (small_log, _) = setup_with(None, Some(json!({"gpu_impact_log": 5})));
    let ctx = GpuContext::new().unwrap().unwrap();
    let mut logging = GpuStepper::new(ctx, small_log.clone(), initial(&small_log, &particles)).unwrap();
    let (totals, log) = run_logged(&mut logging, 500);
    let warnings = logging.take_warnings();
    println!(
        "log of 5: {} logged, totals {} impacts, {:.6e} J; {warnings:?}",
        log.0.len(),
        totals.impacts,
        totals.impact_energy
    );
    assert_eq!((log.0.len(), totals.impacts), (5, cpu_totals.impacts));
    assert!(rel(totals.impact_energy, cpu_totals.impact_energy) < 1e-5);
    assert!(warnings.len() == 1 && warnings[0].contains("numerics.gpu_impact_log"), "{warnings:?}");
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
    let bridges = |s: &SimState| s.particles.contacts_in_use().filter(|c| c.liquid_given > 0.0).count();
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
    let (world, particles) = setup_with(None, Some(json!({"contact_slots": 1})));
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

/// Inflow, outflow and the reorder on the device follow the CPU step for step: 2,000 spheres
/// falling at 3 m/s out of the domain's open floor while an inflow at the top feeds 4e5 per
/// second into a region they still crowd (so the overlap test rejects places), inserting every
/// 5 steps, arrays reordered every 40 steps. After 700 steps both steppers have inserted and removed the same particles and
/// hold them in the same order, at positions within 1e-3 of the smallest radius; and a GPU run
/// whose state is read every 37 steps (a read-back, removal of the parked particles, upload), in
/// buffers the inflow outgrows, is bit-identical to one read only at the end.
#[test]
fn inflow_outflow_and_reorders_follow_the_cpu_and_reading_the_state_changes_nothing() {
    let Some(ctx) = gpu_or_skip() else { return };
    let mut case = base_case(hertz_material(2e8, 0.5, 0.5, 0.05), [0.0, 0.0, -9.81], json!(side_planes()), 0.1);
    case["domain"] = json!({"min": [-0.04, -0.04, 0.0], "max": [0.04, 0.04, 0.09]});
    case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 0.002, "max": 0.004});
    case["inflows"] = json!([{"particle_set": "p", "region": {"type": "box", "min": [-0.02, -0.02, 0.055], "max": [0.02, 0.02, 0.075]},
                              "count_rate": 4e5, "stop": 0.004, "velocity": [0.0, 0.0, -3.0], "velocity_spread": 0.3, "seed": 5}]);
    case["numerics"] = json!({"reorder_interval": 40, "insert_interval": 5});
    let world = world(&case);
    let particles = scattered_spheres(&world, 9, 0.0021, |rng| {
        Vec3::new(rng.normal() as f32 * 0.3, rng.normal() as f32 * 0.3, -3.0)
    });
    let steps = 700;
    let mut cpu = granflow::cpu::CpuStepper::new(world.clone(), initial(&world, &particles), 2);
    let (_, cpu_log) = run_logged(&mut cpu, steps);
    let mut gpu = GpuStepper::new(ctx, world.clone(), initial(&world, &particles)).unwrap();
    let (_, gpu_log) = run_logged(&mut gpu, steps);
    let (c, g) = (cpu.state().clone(), gpu.state().clone());
    let worst = c
        .particles
        .position
        .iter()
        .zip(&g.particles.position)
        .map(|(a, b)| a.truncate().distance(b.truncate()))
        .fold(0.0f32, f32::max);
    let tolerance = 1e-3 * world.min_radius;
    println!(
        "after {steps} steps: inserted cpu {} gpu {}, left cpu {} gpu {}, present cpu {} gpu {}; largest position \
         difference {worst:.3e} m (tolerance {tolerance:.1e} m)",
        c.inserted_count,
        g.inserted_count,
        c.outflow.total_count(),
        g.outflow.total_count(),
        c.particles.len(),
        g.particles.len()
    );
    assert!(c.inserted_count > 100 && c.outflow.total_count() > 50, "inflow and outflow must both happen");
    assert!(c.inserted_count < (4e5 * c.time / 2.0) as u64, "the region is crowded: places are rejected");
    assert_eq!((g.inserted_count, g.outflow.total_count()), (c.inserted_count, c.outflow.total_count()));
    assert_eq!(g.particles.id, c.particles.id, "the same particles in the same order");
    assert!(worst <= tolerance);
    assert!(rel(g.outflow.total_mass(), c.outflow.total_mass()) < 1e-12);
    assert!(assert_same_impacts(&cpu_log, &gpu_log, 1e-5) > 10, "spheres hit the side walls");
    // Read every 37 steps, and in buffers sized for 2,010 particles, which the inflow outgrows (a
    // read-back and an upload into buffers twice the size): the same run to the bit.
    case["numerics"]["max_particles"] = json!(2010);
    let small = support::world(&case);
    let ctx = GpuContext::new().unwrap().unwrap();
    let mut read_often = GpuStepper::new(ctx, small.clone(), initial(&small, &particles)).unwrap();
    let mut totals = Totals::default();
    for k in 1..=steps {
        read_often.step(&mut totals).expect("no blow-up");
        if k % 37 == 0 {
            read_often.state();
        }
    }
    let r = read_often.state();
    // The slots past a row's end hold whatever a step long ago left there: not part of the state.
    assert!(same_particles(&r.particles, &g.particles), "reading the state changed the run");
    assert_eq!((r.inserted_count, &r.outflow), (g.inserted_count, &g.outflow));
}

/// Every particle array equal to the bit, and each history row's occupied slots.
fn same_particles(a: &granflow::world::particles::Particles, b: &granflow::world::particles::Particles) -> bool {
    use granflow::layout::EMPTY_SLOT;
    let rows = |p: &granflow::world::particles::Particles| {
        let (s, w) = (p.contacts.len() / p.len(), p.wall_contacts.len() / p.len());
        let contacts: Vec<Vec<_>> =
            p.contacts.chunks(s).map(|r| r.iter().take_while(|c| c.partner != EMPTY_SLOT).copied().collect()).collect();
        let walls: Vec<Vec<_>> = p
            .wall_contacts
            .chunks(w)
            .map(|r| r.iter().take_while(|c| c.primitive != EMPTY_SLOT).copied().collect())
            .collect();
        (contacts, walls)
    };
    (&a.position, &a.velocity, &a.angular_velocity, &a.force, &a.torque, &a.material, &a.id)
        == (&b.position, &b.velocity, &b.angular_velocity, &b.force, &b.torque, &b.material, &b.id)
        && (&a.position_residual, &a.velocity_residual) == (&b.position_residual, &b.velocity_residual)
        && rows(a) == rows(b)
}

/// A run that blows up stops on the GPU within a few steps of the CPU, without waiting for an
/// output: beads resting on a floor of k = 5 N/m sink past 5 % of their radius under gravity. The
/// GPU raises an alarm on the device, which the host watches without waiting.
#[test]
fn a_blow_up_stops_the_gpu_within_a_few_steps_of_the_cpu() {
    let Some(ctx) = gpu_or_skip() else { return };
    let world = world(&base_case(linear_material(5.0, 0.5, 0.3, 0.0), [0.0, 0.0, -9.81], floor_plane(), 0.002));
    let particles: Vec<_> =
        (0..20).map(|k| sphere(Vec3::new(0.02 * k as f32 - 0.04, 0.0, 0.005), 0.005, Vec3::ZERO)).collect();
    let stop = |stepper: &mut dyn Stepper| {
        let mut totals = Totals::default();
        for _ in 0..100_000 {
            if let Err(blowup) = stepper.step(&mut totals) {
                return blowup;
            }
        }
        panic!("no blow-up in 100,000 steps");
    };
    let mut cpu = granflow::cpu::CpuStepper::new(world.clone(), initial(&world, &particles), 1);
    let on_cpu = stop(&mut cpu);
    let mut gpu = GpuStepper::new(ctx, world.clone(), initial(&world, &particles)).unwrap();
    let on_gpu = stop(&mut gpu);
    println!(
        "blow-up found at step {} on the CPU, {} on the GPU ({} steps between outputs)\n{on_gpu}",
        on_cpu.step,
        on_gpu.step,
        (world.case.time.output_interval / world.params.dt as f64) as u64
    );
    assert_eq!((on_cpu.kind, on_gpu.kind), (granflow::stepper::StopKind::BlewUp, granflow::stepper::StopKind::BlewUp));
    assert!(on_gpu.step >= on_cpu.step && on_gpu.step <= on_cpu.step + 10, "{} vs {}", on_gpu.step, on_cpu.step);
    assert!(on_gpu.to_string().contains("overlaps wall `floor`"), "{on_gpu}");
}
