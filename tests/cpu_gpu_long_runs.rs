//! The GPU stepper against the CPU stepper over whole runs, statistically: after thousands of steps
//! the two trajectories have parted (f32 rounding differs between them, and granular flow
//! amplifies it), so what must agree are the quantities a user reads off a run:
//!
//! - (a) the packing fraction of a settled bed, dry and moist: within three standard deviations of
//!   a difference of two fills (1.0 % dry, 1.6 % moist);
//! - (b) the kinetic-energy history of a pour from an inflow, sampled at the output intervals:
//!   within 2 % (the time integral, and 20 ms windows);
//! - (c) the outflow of a draining bin through its orifice: the mass drained and the discharge
//!   rate within 3 σ of the CPU's drains from eight fills (one drain is one draw of a jamming flow).
//!
//! Each test runs the same case on both steppers through the public API, as `granflow run` does
//! (steps, and the state read at output intervals), and prints the measured differences. Runs on
//! lavapipe in CI (GRANFLOW_REQUIRE_GPU=1); all four take about 5 minutes on 2 cores.

mod support;

use granflow::cpu::{CpuStepper, initial_state};
use granflow::gpu::context::GpuContext;
use granflow::gpu::stepper::GpuStepper;
use granflow::record::Totals;
use granflow::stepper::{SimState, Stepper};
use granflow::world::World;
use serde_json::{Value, json};
use std::sync::Arc;
use support::*;

/// Glass-like beads of 4–6 mm, linear contacts stiff enough for impacts at up to 1.4 m/s (overlaps
/// under 4 % of the radius), at the largest time step allowed (0.2 × the contact duration: about
/// 2e-5 s): a run's cost on lavapipe is mostly per step, so the tests keep to ~10,000 steps.
fn beads_case(domain: Value, walls: Value, end_time: f64, output_interval: f64) -> Value {
    let material = json!({"density": 2500.0, "normal_model": {"type": "linear", "stiffness": 4e4},
                          "restitution": 0.3, "friction": 0.5, "rolling_friction": 0.05});
    json!({
        "domain": domain,
        "time": {"gravity": [0.0, 0.0, -9.81], "end_time": end_time, "output_interval": output_interval,
                 "time_step_fraction": 0.2},
        "materials": {"glass": material.clone()},
        "wall_materials": {"steel": material},
        "particle_sets": [{"name": "beads", "material": "glass", "size": {"type": "uniform", "min": 0.004, "max": 0.006}}],
        "walls": walls,
        "output": {"vtk": false},
    })
}

fn plane(name: &str, point: [f64; 3], normal: [f64; 3]) -> Value {
    json!({"name": name, "material": "steel", "shape": {"type": "plane", "point": point, "normal": normal}})
}

/// Four side walls of an `x` × `y` box from the origin.
fn sides(x: f64, y: f64) -> Vec<Value> {
    vec![
        plane("x0", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        plane("x1", [x, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        plane("y0", [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        plane("y1", [0.0, y, 0.0], [0.0, -1.0, 0.0]),
    ]
}

/// Runs `stepper` to the world's end time, calling `sample` with the state at every output
/// interval (and at t = 0), as the run driver does; returns the wall-clock seconds.
fn run(stepper: &mut dyn Stepper, world: &World, mut sample: impl FnMut(&SimState)) -> f64 {
    let started = std::time::Instant::now();
    let dt = world.timing.dt;
    let every = (world.timing.output_interval / dt).round() as u64;
    let steps = (world.timing.end_time / dt).ceil() as u64;
    let mut totals = Totals::default();
    sample(stepper.state());
    for k in 1..=steps {
        stepper.step(&mut totals).expect("no blow-up");
        if k % every == 0 || k == steps {
            sample(stepper.state());
        }
    }
    stepper.report_pending(&mut totals);
    assert!(stepper.take_stop().is_none());
    started.elapsed().as_secs_f64()
}

fn both(world: &Arc<World>, ctx: GpuContext, mut sample: impl FnMut(bool, &SimState)) -> (f64, f64) {
    let mut cpu = CpuStepper::new(world.clone(), initial_state(world), 2);
    let cpu_seconds = run(&mut cpu, world, |s| sample(false, s));
    let mut gpu = GpuStepper::new(ctx, world.clone(), initial_state(world)).expect("the GPU takes the case");
    let gpu_seconds = run(&mut gpu, world, |s| sample(true, s));
    (cpu_seconds, gpu_seconds)
}

/// Volume of a sphere (centre height z, radius r) between heights lo and hi.
fn volume_in_slab(z: f64, r: f64, lo: f64, hi: f64) -> f64 {
    // Volume of the part below height h: the cap formula, clamped.
    let below = |h: f64| {
        let t = (h - (z - r)).clamp(0.0, 2.0 * r);
        std::f64::consts::PI * t * t * (3.0 * r - t) / 3.0
    };
    below(hi) - below(lo)
}

/// (a) 3,700 beads asked of a random loose fill (a quarter solid, up to 70 mm high; it places
/// 3,540, where 1,000 positions in a row no longer take the 6 mm bead drawn) poured into a
/// 120 mm square box settle for 0.2 s into a bed ~30 mm (six beads) deep. The packing fraction is
/// the exact volume of the beads inside the slab from the floor to 60 % of the bed's height at a
/// packing fraction of 0.6 (the total volume over the box's area), over the slab's volume. Wide
/// and shallow, so that many beads take part (the realisations differ by less) in few steps (what
/// lavapipe's time goes by). A settled bed is one draw: over 8 fills the CPU's packing fraction
/// scattered by σ = 0.23 % (dry) and 0.37 % (moist) (measured with fills that drew a new size
/// after each rejection), so two beds, the CPU's and the GPU's (whose
/// trajectories part by rounding), differ by σ √2, and the tolerance is three times that.
#[test]
fn settled_bed_packing_fraction_agrees_within_the_scatter_of_fills() {
    let Some(ctx) = gpu_or_skip() else { return };
    settled_bed(ctx, None, 0.12, 3700, three_sigma_of_two_draws(0.0023));
}

/// (a) again with moist beads (1 wt %, Willett bridges, 20 µm asperities) in a box of 105 mm
/// (2,830 beads, the same depth): the bridges hold the bed looser, and the two paths must agree
/// on how much. (Bridges widen the grid cells by their reach, so lavapipe takes longer per bead.)
#[test]
fn moist_settled_bed_packing_fraction_agrees_within_the_scatter_of_fills() {
    let Some(ctx) = gpu_or_skip() else { return };
    let moisture = json!({"water_content_wt_pct": 1.0, "contact_angle_deg": 10.0, "asperity_height": 2e-5});
    let fraction = settled_bed(ctx, Some(moisture), 0.105, 2830, three_sigma_of_two_draws(0.0037));
    println!("moist bed packing fraction (cpu) {fraction:.5}");
}

/// Three standard deviations of the difference of two independent draws each scattered by `sigma`.
fn three_sigma_of_two_draws(sigma: f64) -> f64 {
    3.0 * 2f64.sqrt() * sigma
}

/// Runs test (a) with the given bead moisture, `count` beads in a square box of `side`, the
/// packing fractions to agree within `tolerance` (relative); returns the CPU's packing fraction.
fn settled_bed(ctx: GpuContext, moisture: Option<Value>, side: f64, count: usize, tolerance: f64) -> f64 {
    let (x, y) = (side, side);
    let mut walls = sides(x, y);
    walls.push(plane("floor", [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]));
    let mut case = beads_case(json!({"min": [0.0, 0.0, -0.002], "max": [x, y, 0.08]}), json!(walls), 0.2, 0.05);
    case["materials"]["glass"]["normal_model"]["stiffness"] = json!(2.5e4);
    case["wall_materials"]["steel"]["normal_model"]["stiffness"] = json!(2.5e4);
    case["particle_sets"][0]["fill"] =
        json!({"min": [0.0, 0.0, 0.0], "max": [x, y, 0.07], "arrangement": "random", "count": count, "seed": 7});
    if let Some(m) = moisture {
        case["materials"]["glass"]["moisture"] = m;
    }
    let world = world(&case);
    let n = world.initial.len();
    let volume: f64 =
        world.initial.position.iter().map(|p| 4.0 / 3.0 * std::f64::consts::PI * (p.w as f64).powi(3)).sum();
    let top = 0.6 * volume / (0.6 * x * y);
    let fraction = |s: &SimState| {
        let inside: f64 = s.particles.position.iter().map(|p| volume_in_slab(p.z as f64, p.w as f64, 0.0, top)).sum();
        inside / (x * y * top)
    };
    let mut last = [(0.0, 0.0, 0usize); 2];
    let mut kinetic = [0.0; 2];
    let (cpu_s, gpu_s) = both(&world, ctx, |gpu, s| {
        last[gpu as usize] = (s.time, fraction(s), s.particles.len());
        kinetic[gpu as usize] = s.particles.kinetic_energy();
    });
    let (cpu, gpu) = (last[0].1, last[1].1);
    let difference = gpu / cpu - 1.0;
    println!(
        "{n} beads settled for {:.2} s ({} steps of {:.2e} s): packing fraction of the slab 0 to {:.1} mm: cpu {cpu:.5}, gpu {gpu:.5}, \
         difference {:+.3} % (tolerance {:.2} %); kinetic energy left cpu {:.2e} J, gpu {:.2e} J; cpu {cpu_s:.1} s, gpu {gpu_s:.1} s",
        last[0].0,
        (world.timing.end_time / world.timing.dt).ceil(),
        world.timing.dt,
        top * 1e3,
        100.0 * difference,
        100.0 * tolerance,
        kinetic[0],
        kinetic[1]
    );
    assert_eq!((last[0].2, last[1].2), (n, n), "no bead lost");
    assert!(cpu > 0.5 && cpu < 0.7, "a settled random bed: {cpu}");
    let weight_height = world.initial.total_mass() * 9.81 * top;
    assert!(
        kinetic[0] < 1e-3 * weight_height,
        "settled: kinetic energy {} J against m g h = {weight_height:.3e} J",
        kinetic[0]
    );
    assert!(difference.abs() < tolerance, "{difference}");
    cpu
}

/// (b) A pour: 3 kg/s of beads (about 1,400) for 0.08 s from an inflow 40–60 mm above the floor
/// of a 100 mm square box, run to 0.16 s, the kinetic energy sampled every 4 ms. Two measures:
/// the time integral of the kinetic energy over the run (trapezoid over the samples), and the
/// history in windows of 5 samples (20 ms): the largest difference of a window's integral relative
/// to the largest window's, max_w |E_gpu(w) - E_cpu(w)| / max_w E_cpu(w). Single samples are
/// printed too: the heap's impacts make them scatter by a few per cent of the peak. Over 10
/// inflow seeds the CPU's integral scattered by σ = 0.24 % and its windows by at most 0.58 % of
/// the largest (measured): 2 % is 5.9 and 2.4 σ of a difference of two unrelated pours, and the
/// GPU's, from the same seed and with the same beads inserted, parts from the CPU's by rounding
/// only (measured: −0.027 %, −0.142 %).
#[test]
fn pour_kinetic_energy_history_agrees_within_two_percent() {
    let Some(ctx) = gpu_or_skip() else { return };
    let (x, y) = (0.1, 0.1);
    let mut walls = sides(x, y);
    walls.push(plane("floor", [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]));
    let mut case = beads_case(json!({"min": [0.0, 0.0, -0.002], "max": [x, y, 0.07]}), json!(walls), 0.16, 0.004);
    case["materials"]["glass"]["normal_model"]["stiffness"] = json!(5e4);
    case["wall_materials"]["steel"]["normal_model"]["stiffness"] = json!(5e4);
    case["inflows"] = json!([{"particle_set": "beads", "region": {"type": "box", "min": [0.005, 0.005, 0.04], "max": [0.095, 0.095, 0.06]},
                              "mass_rate": 3.0, "stop": 0.08, "velocity": [0.0, 0.0, -1.0], "velocity_spread": 0.05, "seed": 3}]);
    let world = world(&case);
    let mut history: [Vec<(f64, f64, u64)>; 2] = [Vec::new(), Vec::new()];
    let (cpu_s, gpu_s) = both(&world, ctx, |gpu, s| {
        history[gpu as usize].push((s.time, s.particles.kinetic_energy(), s.inserted_count));
    });
    let [cpu, gpu] = &history;
    assert_eq!(cpu.len(), gpu.len());
    let integral =
        |h: &[(f64, f64, u64)]| h.windows(2).map(|w| 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0)).sum::<f64>();
    let (ic, ig) = (integral(cpu), integral(gpu));
    let peak = cpu.iter().map(|s| s.1).fold(0.0, f64::max);
    let (sample_time, sample_worst) = cpu
        .iter()
        .zip(gpu)
        .map(|(c, g)| (c.0, (g.1 - c.1) / peak))
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .unwrap();
    let windows = |h: &[(f64, f64, u64)]| h.windows(6).step_by(5).map(integral).collect::<Vec<f64>>();
    let (wc, wg) = (windows(cpu), windows(gpu));
    let largest = wc.iter().copied().fold(0.0, f64::max);
    let (window, worst) = wc
        .iter()
        .zip(&wg)
        .enumerate()
        .map(|(k, (c, g))| (k, (g - c) / largest))
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .unwrap();
    println!(
        "pour of {} (cpu) / {} (gpu) beads, {} samples: kinetic-energy integral cpu {ic:.4e} J s, gpu {ig:.4e} J s, \
         difference {:+.3} %; {} windows of 20 ms: largest difference {:+.3} % of the largest window (window {window}, \
         from t = {:.3} s); tolerances 2 %. Single samples: largest difference {:+.3} % of the peak ({peak:.3e} J) at \
         t = {sample_time:.3} s; cpu {cpu_s:.1} s, gpu {gpu_s:.1} s",
        cpu.last().unwrap().2,
        gpu.last().unwrap().2,
        cpu.len(),
        100.0 * (ig / ic - 1.0),
        wc.len(),
        100.0 * worst,
        cpu[5 * window].0,
        100.0 * sample_worst
    );
    assert!(cpu.last().unwrap().2 > 1000, "a pour of some size");
    assert!((ig / ic - 1.0).abs() < 0.02);
    assert!(worst.abs() < 0.02);
}

/// An ASCII STL of the floor z = 0 of [0, x] × [0, y] with a centred square hole of side `hole`.
fn floor_with_hole(x: f64, y: f64, hole: f64) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("granflow-drain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (x0, x1) = ((x - hole) / 2.0, (x + hole) / 2.0);
    let (y0, y1) = ((y - hole) / 2.0, (y + hole) / 2.0);
    // Four rectangles around the hole, two triangles each, facing +z.
    let rects = [[0.0, 0.0, x, y0], [0.0, y1, x, y], [0.0, y0, x0, y1], [x1, y0, x, y1]];
    let mut text = String::from("solid floor\n");
    for [a, b, c, d] in rects {
        for tri in [[[a, b], [c, b], [c, d]], [[a, b], [c, d], [a, d]]] {
            text.push_str("facet normal 0 0 1\n outer loop\n");
            for [u, v] in tri {
                text.push_str(&format!("  vertex {u} {v} 0\n"));
            }
            text.push_str(" endloop\nendfacet\n");
        }
    }
    text.push_str("endsolid floor\n");
    let path = dir.join("floor.stl");
    std::fs::write(&path, text).unwrap();
    path
}

/// The bin of test (c), its random loose fill drawn with `seed`.
fn draining_bin(seed: u64) -> Arc<World> {
    let (x, y) = (0.1, 0.1);
    let mut walls = sides(x, y);
    walls.push(
        json!({"name": "floor", "material": "steel", "shape": {"type": "stl", "file": floor_with_hole(x, y, 0.05)}}),
    );
    let mut case = beads_case(json!({"min": [0.0, 0.0, -0.01], "max": [x, y, 0.06]}), json!(walls), 0.2, 0.005);
    case["materials"]["glass"]["normal_model"]["stiffness"] = json!(2.5e4);
    case["wall_materials"]["steel"]["normal_model"]["stiffness"] = json!(2.5e4);
    case["particle_sets"][0]["fill"] =
        json!({"min": [0.0, 0.0, 0.005], "max": [x, y, 0.055], "arrangement": "random", "count": 1500, "seed": seed});
    world(&case)
}

/// What a drain gives: the mass out at the end and the discharge rate between a quarter and
/// three quarters of it, from the mass out at each output (time, kg).
fn drain_figures(out: &[(f64, f64)]) -> (f64, f64) {
    let drained = out.last().unwrap().1;
    let first = out.iter().find(|s| s.1 >= 0.25 * drained).unwrap();
    let last = out.iter().find(|s| s.1 >= 0.75 * drained).unwrap();
    (drained, (last.1 - first.1) / (last.0 - first.0))
}

/// Fills the CPU drains to set the scatter of test (c), and the fill of the GPU's drain.
const DRAIN_FILLS: u64 = 8;
const GPU_DRAIN_FILL: u64 = 5;

/// (c) A bin of 1,500 beads, poured from a random loose fill onto a floor (STL) with a 50 mm
/// square orifice in a 100 mm square, drains through it and out of the domain's −z face until
/// what is left rests around the orifice. How much drains before the rest jams depends on the
/// arches the beads happen to form, so one drain is one draw: over 12 fills the CPU's mass out
/// at the end scattered by σ = 2.6 % and its discharge rate by 5 % (measured), and the GPU's
/// drain, whose trajectory parts from the CPU's (rounding), is another draw. So the GPU's (fill 5) is
/// compared with the CPU's from fills 1–8: its mass out at the end and its discharge rate (from
/// a quarter to three quarters of that) each within 3 σ of the CPU's mean, σ the CPU's sample
/// scatter, itself bounded (end mass below 5 %, rate below 8 %) so that a wild flow on the CPU
/// cannot widen the tolerance.
#[test]
fn draining_bin_outflow_lies_within_the_scatter_of_drains() {
    let Some(ctx) = gpu_or_skip() else { return };
    let sampled = |stepper: &mut dyn Stepper, world: &World| {
        let mut out = Vec::new();
        let seconds = run(stepper, world, |s| out.push((s.time, s.outflow.total_mass())));
        (drain_figures(&out), seconds)
    };
    let (mut ends, mut rates, mut cpu_seconds) = (Vec::new(), Vec::new(), 0.0);
    for seed in 1..=DRAIN_FILLS {
        let world = draining_bin(seed);
        let ((end, rate), seconds) = sampled(&mut CpuStepper::new(world.clone(), initial_state(&world), 2), &world);
        println!("cpu, fill {seed}: {end:.5} kg out, {rate:.4} kg/s");
        ends.push(end);
        rates.push(rate);
        cpu_seconds += seconds;
    }
    let world = draining_bin(GPU_DRAIN_FILL);
    let total = world.initial.total_mass();
    let mut gpu = GpuStepper::new(ctx, world.clone(), initial_state(&world)).expect("the GPU takes the case");
    let ((gpu_end, gpu_rate), gpu_seconds) = sampled(&mut gpu, &world);
    let ((end_mean, end_sigma), (rate_mean, rate_sigma)) = (mean_and_deviation(&ends), mean_and_deviation(&rates));
    let sigmas = |gpu: f64, mean: f64, sigma: f64| (gpu - mean) / sigma;
    println!(
        "{} beads, {total:.4} kg; cpu over {DRAIN_FILLS} fills: {end_mean:.5} kg out (σ {:.2} %), {rate_mean:.4} kg/s (σ {:.2} %); \
         gpu, fill {GPU_DRAIN_FILL}: {gpu_end:.5} kg ({:+.2} σ), {gpu_rate:.4} kg/s ({:+.2} σ); cpu {cpu_seconds:.1} s, gpu {gpu_seconds:.1} s",
        world.initial.len(),
        100.0 * end_sigma / end_mean,
        100.0 * rate_sigma / rate_mean,
        sigmas(gpu_end, end_mean, end_sigma),
        sigmas(gpu_rate, rate_mean, rate_sigma)
    );
    assert!(end_mean > 0.3 * total, "a drain: {end_mean} of {total} kg out");
    assert!(end_sigma < 0.05 * end_mean && rate_sigma < 0.08 * rate_mean, "the CPU's drains scatter too much");
    assert!(sigmas(gpu_end, end_mean, end_sigma).abs() < 3.0, "outflow mass at the end");
    assert!(sigmas(gpu_rate, rate_mean, rate_sigma).abs() < 3.0, "discharge rate");
}
