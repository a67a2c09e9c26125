//! Energy conservation with elastic frictionless contacts, the energy ledger with dissipation,
//! the grid search against brute force, determinism across thread counts, and exact resume.

mod support;

use glam::Vec3;
use granflow::record::Totals;
use granflow::stepper::Stepper;
use granflow::world::sizes::Rng;
use serde_json::json;
use support::*;

fn box_walls(size: f64) -> serde_json::Value {
    let plane = |name: &str, point: [f64; 3], normal: [f64; 3]| json!({"name": name, "material": "w", "shape": {"type": "plane", "point": point, "normal": normal}});
    json!([
        plane("x0", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        plane("x1", [size, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        plane("y0", [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        plane("y1", [0.0, size, 0.0], [0.0, -1.0, 0.0]),
        plane("z0", [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        plane("z1", [0.0, 0.0, size], [0.0, 0.0, -1.0]),
    ])
}

/// `n` non-overlapping spheres of radius 2-3 mm with random velocities in a box of `size`.
fn gas(n: usize, size: f32, speed: f32, seed: u64) -> Vec<granflow::world::particles::NewParticle> {
    let mut rng = Rng::new(seed);
    let mut out: Vec<granflow::world::particles::NewParticle> = Vec::new();
    while out.len() < n {
        let r = rng.range(0.002, 0.003) as f32;
        let p = Vec3::new(rng.range(0.0, 1.0) as f32, rng.range(0.0, 1.0) as f32, rng.range(0.0, 1.0) as f32)
            * (size - 2.0 * r)
            + Vec3::splat(r);
        if out.iter().any(|q| q.position.distance(p) < q.radius + r) {
            continue;
        }
        let v = Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * speed;
        out.push(sphere(p, r, v));
    }
    out
}

fn gas_case(size: f64, material: serde_json::Value) -> serde_json::Value {
    let mut case = base_case(material, [0.0; 3], box_walls(size), 0.02);
    case["domain"] = json!({"min": [-0.01, -0.01, -0.01], "max": [size + 0.01, size + 0.01, size + 0.01]});
    case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 0.004, "max": 0.006});
    case
}

fn total_energy(s: &mut granflow::cpu::CpuStepper) -> f64 {
    let st = s.state();
    st.particles.kinetic_energy() + st.elastic_energy
}

#[test]
fn elastic_frictionless_gas_conserves_energy() {
    let world = world(&gas_case(0.08, linear_material(2e5, 1.0, 0.0, 0.0)));
    let mut s = stepper(&world, &gas(1000, 0.08, 0.5, 5), 2);
    step(&mut s, 1);
    let e0 = total_energy(&mut s);
    let mut worst = 0.0f64;
    let mut totals = Totals::default();
    for _ in 0..10_000 {
        s.step(&mut totals).unwrap();
        worst = worst.max(rel(total_energy(&mut s), e0));
    }
    println!("largest relative energy change over 10,000 steps: {worst:.3e}; {} wall impacts", totals.impacts);
    assert!(totals.impacts > 100, "the gas must actually collide");
    assert!(worst < 1e-3);
}

/// Energy lost by a damped frictional gas in 0.03 s, and what the ledger counted as dissipated.
fn ledger(time_step_fraction: f64) -> (f64, f64, f64) {
    let mut case = gas_case(0.08, linear_material(2e5, 0.5, 0.3, 0.05));
    case["time"]["time_step_fraction"] = json!(time_step_fraction);
    let world = world(&case);
    let mut s = stepper(&world, &gas(1000, 0.08, 0.5, 9), 2);
    step(&mut s, 1);
    let e0 = total_energy(&mut s);
    let mut totals = Totals::default();
    for _ in 0..(0.03 / world.timing.dt) as usize {
        s.step(&mut totals).unwrap();
    }
    (e0, e0 - total_energy(&mut s), totals.dissipated())
}

/// The ledger sums damping and friction work from the half-step velocities of velocity Verlet, a
/// first-order estimate: its mismatch with the energy actually lost shrinks in proportion to dt.
#[test]
fn dissipated_work_closes_the_energy_ledger() {
    let (e0, lost, counted) = ledger(0.02);
    let (_, lost_fine, counted_fine) = ledger(0.005);
    let (err, err_fine) = (rel(counted, lost), rel(counted_fine, lost_fine));
    println!("dt = t_c/50: lost {lost:.5e} of {e0:.5e} J, counted {counted:.5e} J ({:.3} %)", err * 100.0);
    println!("dt = t_c/200: lost {lost_fine:.5e} J, counted {counted_fine:.5e} J ({:.3} %)", err_fine * 100.0);
    assert!(lost > 0.2 * e0, "most energy must be dissipated for the check to mean something");
    assert!(err < 0.02);
    assert!(err_fine < 0.35 * err, "first-order convergence: a quarter of the step, a quarter of the error");
}

#[test]
fn grid_search_finds_exactly_the_brute_force_pairs() {
    for (seed, ratio) in [(1u64, 1.0f64), (2, 2.5), (3, 5.0)] {
        let r_min = 0.001;
        let r_max = r_min * ratio;
        let mut case = base_case(linear_material(1e4, 0.5, 0.3, 0.0), [0.0; 3], json!([]), 0.02);
        case["domain"] = json!({"min": [0, 0, 0], "max": [0.05, 0.04, 0.03]});
        case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 2.0 * r_min, "max": 2.0 * r_max});
        case["numerics"] = json!({"contact_slots": 128});
        let world = world(&case);
        let mut rng = Rng::new(seed);
        let particles: Vec<_> = (0..3000)
            .map(|_| {
                // Sizes biased small so large spheres have many small neighbours.
                let r = (r_min * (ratio.powf(rng.uniform().powi(3)))) as f32;
                let p =
                    Vec3::new(rng.range(0.0, 0.05) as f32, rng.range(0.0, 0.04) as f32, rng.range(0.0, 0.03) as f32);
                sphere(p, r, Vec3::ZERO)
            })
            .collect();
        let mut s = stepper(&world, &particles, 2);
        // Random positions overlap deeply: the step reports a blow-up, after its contact pass.
        let _ = s.step(&mut Totals::default());
        let st = s.state();
        assert_eq!(st.overflow.contact, 0);
        let slots = world.contact_slots();
        let mut found = 0;
        for i in 0..st.particles.len() {
            let mut grid: Vec<u32> = st.particles.contacts[i * slots..(i + 1) * slots]
                .iter()
                .map(|c| c.partner)
                .filter(|&p| p != u32::MAX)
                .collect();
            let xi = st.particles.position[i];
            let mut brute: Vec<u32> = (0..st.particles.len())
                .filter(|&j| j != i)
                .filter(|&j| {
                    let xj = st.particles.position[j];
                    (xj.truncate() - xi.truncate()).length_squared() < (xi.w + xj.w) * (xi.w + xj.w)
                })
                .map(|j| st.particles.id[j])
                .collect();
            grid.sort();
            brute.sort();
            assert_eq!(grid, brute, "particle {} (size ratio {ratio})", st.particles.id[i]);
            found += brute.len();
        }
        println!("size ratio {ratio}: {} contacts, all found", found / 2);
        assert!(found > 1000);
    }
}

/// A box of `side` lattice points of 2 mm spheres 1 % closer than touching, jittered: every sphere
/// starts in about six contacts and the pack expands against the walls (`box_walls(side × pitch)`).
fn compressed_pack(side: usize, seed: u64) -> (f64, Vec<granflow::world::particles::NewParticle>) {
    let (r, pitch) = (0.002f32, 0.00396f32);
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    for k in 0..side * side * side {
        let (x, y, z) = (k % side, (k / side) % side, k / (side * side));
        let jitter = Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * 1e-5;
        let p = (Vec3::new(x as f32, y as f32, z as f32) + 0.5) * pitch + jitter;
        out.push(sphere(p, r, Vec3::ZERO));
    }
    (side as f64 * pitch as f64, out)
}

/// The compressed pack under gravity in a box twice as tall, with a neighbour-list `skin` and
/// no reorders (the list is rebuilt by the half-skin rule alone).
fn settling_pack(
    side: usize,
    seed: u64,
    skin: f64,
) -> (serde_json::Value, Vec<granflow::world::particles::NewParticle>) {
    let (size, particles) = compressed_pack(side, seed);
    let mut case = gas_case(size, linear_material(2e4, 0.5, 0.3, 0.05));
    case["walls"][5]["shape"]["point"][2] = json!(2.0 * size);
    case["time"]["gravity"] = json!([0.0, 0.0, -9.81]);
    case["particle_sets"][0]["size"] = json!({"type": "constant", "diameter": 0.004});
    case["numerics"] = json!({"reorder_interval": 100000, "neighbour_skin": skin});
    (case, particles)
}

/// Partner ids of every touching pair of particle i, by brute force (the contact pass's test,
/// squared distances), sorted.
fn touching_partners(p: &granflow::world::particles::Particles, i: usize) -> Vec<u32> {
    let xi = p.position[i];
    let centres_apart = |j: usize| {
        (p.position[j].truncate() - xi.truncate())
            + (p.position_residual[j].truncate() - p.position_residual[i].truncate())
    };
    let mut ids: Vec<u32> = (0..p.len())
        .filter(|&j| {
            let reach = xi.w + p.position[j].w;
            j != i && centres_apart(j).length_squared() < reach * reach
        })
        .map(|j| p.id[j])
        .collect();
    ids.sort();
    ids
}

#[test]
fn neighbour_list_finds_every_contact_between_rebuilds() {
    // Polydisperse spheres (size ratio 5, most of them small) in a gas under gravity, and a
    // compressed pack springing up and settling: after every step, the contact rows (pairs found
    // through a list built steps ago) are exactly the brute-force touching pairs.
    let mut gas = gas_case(0.05, linear_material(5e4, 0.5, 0.3, 0.05));
    gas["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 0.002, "max": 0.01});
    gas["time"]["gravity"] = json!([0.0, 0.0, -9.81]);
    // Thin skins and no reorders: the list is rebuilt by the half-skin rule alone, every few steps.
    gas["numerics"] = json!({"contact_slots": 128, "reorder_interval": 100000, "neighbour_skin": 1e-4});
    let mut rng = Rng::new(8);
    let mut spheres: Vec<granflow::world::particles::NewParticle> = Vec::new();
    while spheres.len() < 600 {
        let r = (0.001 * 5f64.powf(rng.uniform().powi(3))) as f32;
        let p = Vec3::new(rng.uniform() as f32, rng.uniform() as f32, rng.uniform() as f32) * (0.05 - 2.0 * r) + r;
        if spheres.iter().all(|q| q.position.distance(p) >= q.radius + r) {
            let v = Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * 0.5;
            spheres.push(sphere(p, r, v));
        }
    }
    let (settle, pack) = settling_pack(8, 4, 5e-5);
    for (name, case, particles) in [("gas", gas, spheres), ("pack", settle, pack)] {
        let world = world(&case);
        let mut s = stepper(&world, &particles, 2);
        let steps = 400;
        let slots = world.contact_slots();
        let mut contacts = 0;
        for n in 1..=steps {
            step(&mut s, 1);
            let p = &s.state().particles;
            for i in 0..p.len() {
                let mut found: Vec<u32> = p.contacts[i * slots..(i + 1) * slots]
                    .iter()
                    .map(|c| c.partner)
                    .take_while(|&id| id != u32::MAX)
                    .collect();
                found.sort();
                assert_eq!(found, touching_partners(p, i), "{name}: particle {} at step {n}", p.id[i]);
                contacts += found.len();
            }
        }
        let builds = s.neighbour_builds();
        println!("{name}: {} contacts over {steps} steps, all found; {builds} list builds", contacts / 2);
        assert!(contacts > 2 * steps, "{name}: contacts to find");
        assert!(builds > 4 && builds < steps as u64 / 4, "{name}: the list is rebuilt, and reused ({builds} builds)");
    }
}

#[test]
fn a_reorder_that_moves_nothing_keeps_the_neighbour_list() {
    // Spheres at rest and apart, without gravity: the reorder at step 0 sorts them by cell, and
    // each later one (every 100 steps) finds them in that order and leaves the arrays, the list and
    // the row lengths alone, so the list is built once, and the run equals one without reorders.
    let mut case = gas_case(0.06, linear_material(2e4, 0.5, 0.3, 0.05));
    let particles = gas(600, 0.06, 0.0, 21);
    let mut runs = [100, 100_000].map(|interval| {
        case["numerics"] = json!({ "reorder_interval": interval });
        let mut s = stepper(&world(&case), &particles, 1);
        step(&mut s, 500);
        s
    });
    assert_eq!(runs[0].neighbour_builds(), 1, "a reorder that moves nothing rebuilt the list");
    let [a, b] = &mut runs;
    assert!(a.state() == b.state(), "the reorders changed the state");
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let case = gas_case(0.06, linear_material(2e4, 0.5, 0.3, 0.05));
    let world = world(&case);
    let particles = gas(600, 0.06, 0.5, 21);
    let mut one = stepper(&world, &particles, 1);
    let mut two = stepper(&world, &particles, 2);
    step(&mut one, 500);
    step(&mut two, 500);
    assert!(one.state() == two.state(), "1 and 2 threads must give bit-identical states");
}

#[test]
fn resumed_run_is_bit_identical() {
    use granflow::output::checkpoint;
    // A compressed pack springing up and settling under gravity: about six lasting contacts per
    // sphere, whose partners cross cells between builds of the neighbour list (a wide skin, no
    // reorder). The checkpoint (step 700) falls between builds, so the resumed run starts from a
    // fresh list where the straight run uses an old one: in build order about 5 % of the spheres
    // would list their pairs differently, so this holds only because every step puts the pairs in
    // the cell-search order of the current positions.
    let (case, particles) = settling_pack(10, 33, 2e-3);
    let world = world(&case);
    let mut straight = stepper(&world, &particles, 2);
    step(&mut straight, 1200);
    let mut first = stepper(&world, &particles, 2);
    step(&mut first, 700);
    let dir = std::env::temp_dir().join(format!("granflow-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("checkpoint.bin");
    checkpoint::write(&path, first.state(), world.contact_slots(), world.wall_slots(), &Default::default()).unwrap();
    let (state, _) = checkpoint::read(&path, world.contact_slots(), world.wall_slots()).unwrap();
    let mut resumed = granflow::cpu::CpuStepper::new(world.clone(), state, 2);
    step(&mut resumed, 500);
    std::fs::remove_dir_all(&dir).unwrap();
    let (a, b) = (straight.state().clone(), resumed.state().clone());
    assert_eq!(a.step, b.step);
    assert!(a.particles == b.particles, "resumed particles differ");
}
