//! `granflow bench`: particle-steps per second on the dense pour-and-settle case
//! (cases/bench-settle), side by side with LIGGGHTS 3.8 running the same case, on 1 and 2
//! threads or ranks, with where granflow's time goes; and the GPU stepper on the same case when
//! an adapter exists. `--sizes` adds the same settle scaled to other particle counts (the lattice
//! 25 spheres deep as in the case, the box widened to hold N), so the cost per particle-step can
//! be followed as N grows.

use crate::cpu::{CpuStepper, initial_state};
use crate::gpu::context::GpuContext;
use crate::gpu::stepper::GpuStepper;
use crate::record::Totals;
use crate::stepper::Stepper;
use crate::world::World;
use crate::world::particles::Particles;
use anyhow::{Context, Result, bail};
use glam::Vec3;
use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::time::Instant;

const CASE: &str = include_str!("../cases/bench-settle/case.json");
const LIGGGHTS_INPUT: &str = include_str!("../cases/bench-settle/liggghts_settle.in");

/// Lattice pitch of the settle [m], spheres per lattice column, and the box's margin beyond the
/// last lattice point (the case: 45 × 4.4 mm + 2 mm = 0.2 m).
const PITCH: f64 = 0.0044;
const LAYERS: u64 = 25;
const MARGIN: f64 = 0.002;

/// Which settle to run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BenchSize {
    /// cases/bench-settle as it is: 45 × 45 × 25 = 50,625 spheres in a 0.2 m box.
    Settle,
    /// The settle with about this many spheres: n × n × 25 with n = round(sqrt(N / 25)).
    Scaled(u64),
}

impl std::str::FromStr for BenchSize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "settle" {
            return Ok(BenchSize::Settle);
        }
        match s.parse::<f64>() {
            Ok(n) if n >= LAYERS as f64 && n <= 1e9 && n.fract() == 0.0 => Ok(BenchSize::Scaled(n as u64)),
            _ => Err(format!("`{s}`: give `settle` or a particle count from {LAYERS} to 1e9 (such as 1e5)")),
        }
    }
}

impl BenchSize {
    /// Lattice points per side of the square box.
    fn side_points(&self) -> u64 {
        match *self {
            BenchSize::Settle => 45,
            BenchSize::Scaled(n) => ((n as f64 / LAYERS as f64).sqrt().round() as u64).max(1),
        }
    }

    /// Side of the square box [m] (from tenths of millimetres, so that 45 points give 0.2 exactly).
    fn side(&self) -> f64 {
        (self.side_points() as f64 * (PITCH * 1e4).round() + (MARGIN * 1e4).round()) / 1e4
    }

    fn particles(&self) -> u64 {
        self.side_points().pow(2) * LAYERS
    }
}

pub struct BenchOptions {
    pub steps: u64,
    pub threads: Vec<usize>,
    /// Run LIGGGHTS (`liggghts` on PATH, `mpirun` for several ranks) for the ratio.
    pub liggghts: bool,
    /// Run the GPU stepper too, when an adapter exists.
    pub gpu: bool,
    pub sizes: Vec<BenchSize>,
    /// Rounds of every row, alternating the codes; each row reports its fastest round.
    pub repeat: usize,
}

struct Row {
    code: String,
    workers: String,
    /// Threads or ranks, to pair granflow with LIGGGHTS; 0 for the GPU.
    worker_count: usize,
    particle_steps_per_second: f64,
    seconds: f64,
    detail: String,
    /// The state the run started and ended in: the codes time the same work only if they agree.
    start: BulkState,
    end: BulkState,
}

/// The bulk state of a run that both codes report (LIGGGHTS' thermo `atoms`, `ke`, `c_rotation` and
/// `c_centre[3]`, see cases/bench-settle/liggghts_settle.in).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BulkState {
    pub step: u64,
    /// Particles in the domain (LIGGGHTS' `atoms`: those not lost through its boundary).
    pub particles: u64,
    /// Translational and rotational kinetic energy [J]: the rotation comes from the tangential
    /// forces alone.
    pub kinetic_energy: f64,
    pub rotational_energy: f64,
    /// Height of the centre of mass [m].
    pub centre_z: f64,
}

impl BulkState {
    pub fn of(particles: &Particles, step: u64) -> BulkState {
        let (mass, moment) = particles
            .velocity
            .iter()
            .zip(&particles.position)
            .fold((0.0, 0.0), |(m, mz), (v, x)| (m + v.w as f64, mz + v.w as f64 * x.z as f64));
        let (kinetic_energy, rotational_energy) = particles.kinetic_energies();
        BulkState {
            step,
            particles: particles.len() as u64,
            kinetic_energy,
            rotational_energy,
            centre_z: moment / mass,
        }
    }
}

/// The rows of the last thermo table in LIGGGHTS' output, whose columns are those of the settle's
/// `thermo_style custom step atoms ke c_rotation c_centre[3]`. LIGGGHTS' `compute com` divides by
/// the group's mass at the start of the run, not updated as atoms leave the box (an orifice's
/// discharge: after 20,000 steps 16.16 mm where its own dump of the 2,226 atoms left averages
/// 18.41 mm), so the centre is scaled by the atoms at the start over those left: exact for
/// spheres of one mass, as in the settles.
pub fn liggghts_thermo(stdout: &str) -> Result<Vec<BulkState>> {
    let lines: Vec<&str> = stdout.lines().collect();
    let header = lines
        .iter()
        .rposition(|l| l.split_whitespace().next() == Some("Step"))
        .context("LIGGGHTS printed no thermo table (a line starting with `Step`)")?;
    let columns: Vec<&str> = lines[header].split_whitespace().collect();
    if columns.len() != 5 || columns[2] != "KinEng" || columns[3] != "rotation" || !columns[4].starts_with("centre") {
        bail!("LIGGGHTS' thermo columns are `{}`, not `Step Atoms KinEng rotation centre[3]`", lines[header].trim());
    }
    let mut rows: Vec<BulkState> = Vec::new();
    for line in &lines[header + 1..] {
        let words: Vec<&str> = line.split_whitespace().collect();
        let Ok(numbers) = words.iter().map(|w| w.parse::<f64>()).collect::<Result<Vec<f64>, _>>() else {
            break;
        };
        if numbers.len() != 5 {
            break;
        }
        let atoms = numbers[1] as u64;
        let at_start = rows.first().map_or(atoms, |r| r.particles);
        rows.push(BulkState {
            step: numbers[0] as u64,
            particles: atoms,
            kinetic_energy: numbers[2],
            rotational_energy: numbers[3],
            centre_z: numbers[4] * at_start as f64 / atoms as f64,
        });
    }
    if rows.is_empty() {
        bail!("LIGGGHTS' thermo table has no rows");
    }
    Ok(rows)
}

impl Row {
    fn ns_per_particle_step(&self) -> f64 {
        1e9 / self.particle_steps_per_second
    }
}

/// The settle's case text at `size`: the case itself, or the box widened (walls x1, y1 moved).
pub fn case_text(size: BenchSize) -> Result<String> {
    if size == BenchSize::Settle {
        return Ok(CASE.to_string());
    }
    let mut case: serde_json::Value = serde_json::from_str(CASE)?;
    let side = size.side();
    case["name"] =
        format!("Dense pour-and-settle scaled to {} spheres of 4 mm in a {side} m square box", size.particles()).into();
    case["domain"]["max"][0] = side.into();
    case["domain"]["max"][1] = side.into();
    case["particle_sets"][0]["fill"]["max"][0] = side.into();
    case["particle_sets"][0]["fill"]["max"][1] = side.into();
    for wall in case["walls"].as_array_mut().context("walls")? {
        match wall["name"].as_str() {
            Some("x1") => wall["shape"]["point"][0] = side.into(),
            Some("y1") => wall["shape"]["point"][1] = side.into(),
            _ => {}
        }
    }
    Ok(serde_json::to_string_pretty(&case)?)
}

pub fn bench_world(size: BenchSize) -> Result<Arc<World>> {
    let world = settle_world(&case_text(size)?)?;
    let n = world.initial.len() as u64;
    if n != size.particles() {
        bail!("the settle of {} spheres placed {n}", size.particles());
    }
    Ok(world)
}

/// The world of a settle's case `text` (`case_text`, perhaps edited), validated as a case file is.
pub fn settle_world(text: &str) -> Result<Arc<World>> {
    let file = "cases/bench-settle/case.json";
    let case = crate::case::parse(text, file)?;
    crate::case::validate(&case, file)?;
    Ok(Arc::new(crate::world::build(case, Path::new("."), file)?))
}

fn granflow_row(world: &Arc<World>, steps: u64, threads: usize) -> Result<Row> {
    let state = initial_state(world);
    let n = state.particles.len() as f64;
    let start = BulkState::of(&state.particles, 0);
    let mut stepper = CpuStepper::new(world.clone(), state, threads);
    let mut totals = Totals::default();
    let started = Instant::now();
    for _ in 0..steps {
        stepper.step(&mut totals)?;
    }
    let seconds = started.elapsed().as_secs_f64();
    let end = BulkState::of(&stepper.state().particles, steps);
    let t = stepper.timings();
    let share = |x: f64| 100.0 * x / t.total();
    Ok(Row {
        code: "granflow cpu".into(),
        workers: threads.to_string(),
        worker_count: threads,
        particle_steps_per_second: n * steps as f64 / seconds,
        seconds,
        detail: format!(
            "contacts {:.0} %, neighbour list {:.0} % ({} builds), integration {:.0} %, in/outflow {:.0} %, recording {:.0} %",
            share(t.contacts),
            share(t.neighbours),
            stepper.neighbour_builds(),
            share(t.integrate),
            share(t.inflow_outflow),
            share(t.recording),
        ),
        start,
        end,
    })
}

/// The GPU stepper on `ctx`: one step first (upload, first dispatches; not timed), then `steps`
/// steps and the read-back that ends them, the reorders on the device every `reorder_interval` steps included.
fn gpu_row(ctx: GpuContext, world: &Arc<World>, steps: u64) -> Result<Row> {
    let adapter = ctx.describe();
    let interval = world.case.numerics.reorder_interval;
    let state = initial_state(world);
    let n = state.particles.len() as f64;
    let start = BulkState::of(&state.particles, 0);
    let mut stepper = GpuStepper::new(ctx, world.clone(), state)?;
    let mut totals = Totals::default();
    stepper.step(&mut totals)?;
    stepper.state();
    let started = Instant::now();
    for _ in 0..steps {
        stepper.step(&mut totals)?;
    }
    let particles = &stepper.state().particles;
    let seconds = started.elapsed().as_secs_f64();
    let end = BulkState::of(particles, steps + 1);
    if let Some(stop) = stepper.take_stop() {
        return Err(stop.into());
    }
    Ok(Row {
        code: "granflow gpu".into(),
        workers: "gpu".into(),
        worker_count: 0,
        particle_steps_per_second: n * steps as f64 / seconds,
        seconds,
        detail: format!("{adapter}; reorder on the device every {interval} steps included"),
        start,
        end,
    })
}

/// LIGGGHTS' input for the settle at `size`, `steps` steps on `ranks` MPI ranks, a thermo row
/// every `thermo_every` steps: the case's input; for a scaled settle with the box's side (domain,
/// walls x2 and y2, fill region) set; with the spheres at `centres` instead of the lattice when
/// given; on several ranks with the domain split along x (`processors N 1 1`). LIGGGHTS' own choice for
/// the cubic box splits it along z, where the bed fills only the lowest 0.11 m: on 2 ranks one
/// held 46,575 of the 50,625 spheres, and 3,000 steps took 7.19 s against 7.11 s on one rank;
/// split along x, 4.39 s.
pub fn liggghts_input(
    size: BenchSize,
    steps: u64,
    ranks: usize,
    thermo_every: u64,
    centres: Option<&[Vec3]>,
) -> Result<String> {
    let side = size.side();
    let mut text = LIGGGHTS_INPUT.to_string();
    // The fill region ends half a pitch past the last lattice point, so rounding cannot drop a row.
    let fill_end = side - MARGIN + 0.5 * PITCH;
    let mut replacements = if size == BenchSize::Settle {
        Vec::new()
    } else {
        vec![
            (
                "region        domain block 0 0.2 0 0.2 0 0.2 units box",
                format!("region        domain block 0 {side} 0 {side} 0 0.2 units box"),
            ),
            ("primitive type 1 xplane 0.2", format!("primitive type 1 xplane {side}")),
            ("primitive type 1 yplane 0.2", format!("primitive type 1 yplane {side}")),
            (
                "region fill block 0.002 0.198 0.002 0.198 0.002 0.112 units box",
                format!("region fill block 0.002 {fill_end} 0.002 {fill_end} 0.002 0.112 units box"),
            ),
        ]
    };
    if ranks > 1 {
        replacements.push(("newton        off", format!("newton        off\nprocessors    {ranks} 1 1")));
    }
    if let Some(centres) = centres {
        replacements.push(("create_atoms 1 region fill", liggghts_atoms(centres)));
    }
    for (from, to) in replacements {
        if !text.contains(from) {
            bail!("cases/bench-settle/liggghts_settle.in no longer contains `{from}`");
        }
        text = text.replace(from, &to);
    }
    Ok(text
        .lines()
        .map(|l| match l.split_whitespace().next() {
            Some("run") => format!("run {steps}"),
            Some("thermo") => format!("thermo {thermo_every}"),
            _ => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n"))
}

/// LIGGGHTS' input lines that create one sphere (atom type 1) at each of `centres`, each f32
/// coordinate printed as the shortest f64 that is exactly it, so both codes start from the same
/// positions.
pub fn liggghts_atoms(centres: &[Vec3]) -> String {
    let lines: Vec<String> = centres
        .iter()
        .map(|c| format!("create_atoms 1 single {} {} {} units box", c.x as f64, c.y as f64, c.z as f64))
        .collect();
    lines.join("\n")
}

/// Runs LIGGGHTS on the same case for `steps` steps and reads its loop time.
fn liggghts_row(size: BenchSize, steps: u64, ranks: usize) -> Result<Row> {
    let dir = std::env::temp_dir().join(format!("granflow-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let input = dir.join("settle.in");
    std::fs::write(&input, liggghts_input(size, steps, ranks, steps.div_ceil(10), None)?)?;
    let mut cmd = if ranks == 1 {
        Command::new("liggghts")
    } else {
        let mut c = Command::new("mpirun");
        c.args(["--allow-run-as-root", "--oversubscribe", "-np", &ranks.to_string(), "liggghts"]);
        c
    };
    let out = cmd
        .args(["-in", input.to_str().unwrap(), "-log", "none", "-echo", "none"])
        .current_dir(&dir)
        .output()
        .context("cannot start liggghts (apt-get install liggghts)")?;
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&out.stdout);
    // "Loop time of 2.16921 on 1 procs for 1000 steps with 50625 atoms"
    let line = stdout
        .lines()
        .find(|l| l.starts_with("Loop time of"))
        .with_context(|| format!("liggghts printed no loop time:\n{stdout}"))?;
    let words: Vec<&str> = line.split_whitespace().collect();
    let seconds: f64 = words[3].parse()?;
    let atoms: f64 = words[words.iter().position(|w| *w == "with").unwrap() + 1].parse()?;
    let thermo = liggghts_thermo(&stdout)?;
    Ok(Row {
        code: "LIGGGHTS 3.8".into(),
        workers: ranks.to_string(),
        worker_count: ranks,
        particle_steps_per_second: atoms * steps as f64 / seconds,
        seconds,
        detail: format!("{atoms} atoms, loop time {seconds:.2} s"),
        start: thermo[0],
        end: thermo[thermo.len() - 1],
    })
}

/// Each row's fastest round, in the order the rows first appear, its detail noting how many
/// rounds measured it and the slowest when there were several (this machine's cores are shared:
/// rounds of the same row have differed by up to half).
fn fastest_rounds(rounds: Vec<Vec<Row>>) -> Vec<Row> {
    // Per row: the fastest round, the slowest time, the rounds that measured it.
    let mut best: Vec<(Row, f64, usize)> = Vec::new();
    for row in rounds.into_iter().flatten() {
        match best.iter_mut().find(|(b, ..)| b.code == row.code && b.workers == row.workers) {
            Some((b, slowest, count)) => {
                *slowest = slowest.max(row.seconds);
                *count += 1;
                if row.seconds < b.seconds {
                    *b = row;
                }
            }
            None => {
                let seconds = row.seconds;
                best.push((row, seconds, 1));
            }
        }
    }
    best.into_iter()
        .map(|(mut row, slowest, count)| {
            if count > 1 {
                row.detail = format!("{}; fastest of {count} rounds, slowest {slowest:.2} s", row.detail);
            }
            row
        })
        .collect()
}

fn print_rows(rows: &[Row]) {
    println!(
        "{:<14} {:>8} {:>16} {:>12} {:>10} {:>9}  detail",
        "code", "threads", "particle-steps/s", "ns/p-step", "seconds", "ratio"
    );
    let fastest_liggghts = rows
        .iter()
        .filter(|p| p.code.starts_with("LIGGGHTS"))
        .max_by(|a, b| a.particle_steps_per_second.total_cmp(&b.particle_steps_per_second));
    for r in rows {
        // CPU rows against LIGGGHTS on as many ranks as threads; the GPU against the fastest LIGGGHTS.
        let peer = if r.worker_count == 0 {
            fastest_liggghts
        } else {
            rows.iter().find(|p| p.worker_count == r.worker_count && p.code.starts_with("LIGGGHTS"))
        };
        let ratio = peer
            .filter(|p| !std::ptr::eq(*p, r))
            .map_or("-".to_string(), |p| format!("{:.2}x", r.particle_steps_per_second / p.particle_steps_per_second));
        println!(
            "{:<14} {:>8} {:>16.3e} {:>12.1} {:>10.2} {:>9}  {}",
            r.code,
            r.workers,
            r.particle_steps_per_second,
            r.ns_per_particle_step(),
            r.seconds,
            ratio,
            r.detail
        );
    }
}

/// How far each run's centre of mass fell and the kinetic energy it ended with, against LIGGGHTS
/// on as many ranks (the GPU: against LIGGGHTS' first row). The codes time the same work only
/// where these agree: the same lattice must compact by the same height.
fn print_end_states(rows: &[Row]) {
    println!("\nend states (the codes time the same work only if the centre of mass falls as far in both)");
    println!(
        "{:<14} {:>8} {:>8} {:>15} {:>12} {:>13} {:>20} {:>20}",
        "code",
        "threads",
        "step",
        "centre z [mm]",
        "fell [mm]",
        "vs LIGGGHTS",
        "translational KE [J]",
        "rotational KE [J]"
    );
    for r in rows {
        let versus = fall_against_peer(rows, r).map_or("-".to_string(), |(d, _)| format!("{:+.2} %", 100.0 * d));
        println!(
            "{:<14} {:>8} {:>8} {:>15.4} {:>12.4} {:>13} {:>20.4e} {:>20.4e}",
            r.code,
            r.workers,
            r.end.step,
            1e3 * r.end.centre_z,
            1e3 * r.fall(),
            versus,
            r.end.kinetic_energy,
            r.end.rotational_energy
        );
    }
    for warning in different_work(rows) {
        println!("warning: {warning}");
    }
}

/// How far the falls of granflow and LIGGGHTS may differ before the bench warns that they did not
/// run the same physics: the settle's agree within 0.05 %, the jittered collapses' within 0.8 %
/// (docs/validation.md).
const SAME_WORK_TOLERANCE: f64 = 0.02;

impl Row {
    /// How far the centre of mass fell from the start [m].
    fn fall(&self) -> f64 {
        self.start.centre_z - self.end.centre_z
    }

    /// The code and, but for the GPU, its threads or ranks.
    fn describe(&self) -> String {
        if self.worker_count == 0 { self.code.clone() } else { format!("{} on {}", self.code, self.workers) }
    }
}

/// A granflow row's fall relative to LIGGGHTS' (`fall / peer's − 1`) and that peer: LIGGGHTS on as
/// many ranks, for the GPU its first row; `None` for LIGGGHTS' rows and where nothing fell.
fn fall_against_peer<'a>(rows: &'a [Row], r: &Row) -> Option<(f64, &'a Row)> {
    let liggghts = |p: &Row| p.code.starts_with("LIGGGHTS");
    if liggghts(r) {
        return None;
    }
    let peer = rows
        .iter()
        .find(|p| liggghts(p) && p.worker_count == r.worker_count)
        .or_else(|| rows.iter().find(|p| liggghts(p)))?;
    (peer.fall().abs() > 1e-9).then(|| (r.fall() / peer.fall() - 1.0, peer))
}

/// The granflow rows whose fall differs from LIGGGHTS' by more than `SAME_WORK_TOLERANCE`.
fn different_work(rows: &[Row]) -> Vec<String> {
    rows.iter()
        .filter_map(|r| {
            let (difference, peer) = fall_against_peer(rows, r)?;
            (difference.abs() > SAME_WORK_TOLERANCE).then(|| {
                format!(
                    "{} fell {:+.1} % against {}: the codes did not run the same physics, so their ratio \
                     compares different work (check both inputs)",
                    r.describe(),
                    100.0 * difference,
                    peer.describe()
                )
            })
        })
        .collect()
}

pub fn run(opts: &BenchOptions) -> Result<()> {
    if opts.steps == 0 {
        bail!("--steps must be at least 1");
    }
    if opts.sizes.is_empty() {
        bail!("--sizes needs at least one size");
    }
    if opts.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    let adapter = if opts.gpu {
        match GpuContext::new() {
            Ok(Some(ctx)) => {
                println!("GPU adapter: {}", ctx.describe());
                drop(ctx);
                true
            }
            Ok(None) => {
                println!("no GPU adapter found: CPU (and LIGGGHTS) only");
                false
            }
            Err(e) => {
                println!("the GPU failed to open ({e:#}): CPU (and LIGGGHTS) only");
                false
            }
        }
    } else {
        false
    };
    // Cost per particle-step by size: (particles, [best CPU, GPU, best LIGGGHTS] ns).
    let mut summary: Vec<(u64, [Option<f64>; 3])> = Vec::new();
    for &size in &opts.sizes {
        let world = bench_world(size)?;
        let n = world.initial.len() as u64;
        match size {
            BenchSize::Settle => {
                println!("\ndense pour-and-settle, 50,625 spheres of 4 mm, dt = 1e-5 s, {} steps", opts.steps)
            }
            BenchSize::Scaled(_) => println!(
                "\ndense pour-and-settle scaled to {n} spheres of 4 mm ({0} x {0} x {LAYERS} lattice, {1:.4} m square box), \
                 dt = 1e-5 s, {2} steps",
                size.side_points(),
                size.side(),
                opts.steps
            ),
        }
        let mut rounds = Vec::new();
        for _ in 0..opts.repeat {
            let mut rows = Vec::new();
            for &t in &opts.threads {
                rows.push(granflow_row(&world, opts.steps, t)?);
                if opts.liggghts {
                    match liggghts_row(size, opts.steps, t) {
                        Ok(r) => rows.push(r),
                        Err(e) => eprintln!("LIGGGHTS on {t} rank(s) not measured: {e:#}"),
                    }
                }
            }
            if adapter {
                match GpuContext::new() {
                    Ok(Some(ctx)) => match gpu_row(ctx, &world, opts.steps) {
                        Ok(r) => rows.push(r),
                        Err(e) => eprintln!("GPU on {n} spheres not measured: {e:#}"),
                    },
                    _ => eprintln!("GPU on {n} spheres not measured: the adapter did not open again"),
                }
            }
            rounds.push(rows);
        }
        let rows = fastest_rounds(rounds);
        print_rows(&rows);
        print_end_states(&rows);
        let best = |prefix: &str| {
            rows.iter()
                .filter(|r| r.code.starts_with(prefix))
                .map(|r| r.ns_per_particle_step())
                .min_by(|a, b| a.total_cmp(b))
        };
        summary.push((n, [best("granflow cpu"), best("granflow gpu"), best("LIGGGHTS")]));
    }
    if summary.len() > 1 {
        println!("\ncost per particle-step as N grows (ns; CPU and LIGGGHTS: the fastest thread/rank count)");
        println!("{:>12} {:>12} {:>12} {:>12}", "particles", "granflow cpu", "granflow gpu", "LIGGGHTS");
        let cell = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
        for (n, [cpu, gpu, liggghts]) in summary {
            println!("{n:>12} {:>12} {:>12} {:>12}", cell(cpu), cell(gpu), cell(liggghts));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_settles_hold_the_particles_asked_for() {
        assert_eq!("settle".parse::<BenchSize>(), Ok(BenchSize::Settle));
        assert_eq!("1e5".parse::<BenchSize>(), Ok(BenchSize::Scaled(100_000)));
        assert!("ten".parse::<BenchSize>().is_err() && "1.5".parse::<BenchSize>().is_err());
        assert_eq!(BenchSize::Settle.side(), 0.2);
        assert_eq!(BenchSize::Settle.particles(), 50_625);
        assert_eq!(BenchSize::Scaled(10_000).particles(), 10_000);
        assert_eq!(BenchSize::Scaled(1_000_000).particles(), 1_000_000);
        assert_eq!(BenchSize::Scaled(100_000).particles(), 63 * 63 * 25);
        // The fill places exactly those (world::build's lattice), and the case is the bench case.
        assert_eq!(bench_world(BenchSize::Scaled(10_000)).unwrap().initial.len(), 10_000);
        // The last rows touch the walls x1 and y1 at 0.2792 m, where the f32 centres overlap
        // the f32 walls by 1.3×10⁻⁵ of their radius (`walls::TOUCHING_TOLERANCE`).
        assert_eq!(bench_world(BenchSize::Scaled(100_000)).unwrap().initial.len(), 99_225);
        assert_eq!(case_text(BenchSize::Settle).unwrap(), CASE);
        // LIGGGHTS' input for the case itself is the case's input, but for the run length and
        // the thermo interval.
        let same = liggghts_input(BenchSize::Settle, 30_000, 1, 5000, None).unwrap();
        assert_eq!(same.lines().collect::<Vec<_>>(), LIGGGHTS_INPUT.lines().collect::<Vec<_>>());
        // On two ranks, one line more: the split along x, before the box is created.
        let split = liggghts_input(BenchSize::Settle, 30_000, 2, 5000, None).unwrap();
        let mut expected: Vec<&str> = LIGGGHTS_INPUT.lines().collect();
        let newton = expected.iter().position(|l| l.starts_with("newton")).unwrap();
        expected.insert(newton + 1, "processors    2 1 1");
        assert!(newton < expected.iter().position(|l| l.starts_with("create_box")).unwrap());
        assert_eq!(split.lines().collect::<Vec<_>>(), expected);
        let wide = liggghts_input(BenchSize::Scaled(10_000), 500, 1, 50, None).unwrap();
        assert!(wide.contains("region        domain block 0 0.09 0 0.09 0 0.2") && wide.contains("run 500"), "{wide}");
        assert!(wide.contains("\nthermo 50\n") && wide.contains("thermo_modify"), "{wide}");
    }

    #[test]
    fn liggghts_thermo_rows_are_read_from_its_last_table() {
        // As LIGGGHTS 3.8 prints it (a setup run first, then the run).
        let stdout = "Memory usage per processor = 9.04772 Mbytes
    Step    Atoms         KinEng       rotation       centre[3 
       0    10000              0              0         0.0572 
Loop time of 0.01 on 1 procs for 0 steps with 10000 atoms
Memory usage per processor = 9.04772 Mbytes
    Step    Atoms         KinEng       rotation       centre[3 
       0    10000              0              0         0.0572 
     100    10000  4.0311283e-05  1.5e-07    0.057195095 
Loop time of 0.0555362 on 1 procs for 100 steps with 10000 atoms, finish time Wed Dec 16 20:10:50 2026
";
        let rows = liggghts_thermo(stdout).unwrap();
        assert_eq!(rows.len(), 2);
        let start =
            BulkState { step: 0, particles: 10000, kinetic_energy: 0.0, rotational_energy: 0.0, centre_z: 0.0572 };
        assert_eq!(rows[0], start);
        assert_eq!(rows[1].step, 100);
        assert_eq!((rows[1].kinetic_energy, rows[1].rotational_energy), (4.0311283e-05, 1.5e-07));
        assert_eq!(rows[1].centre_z, 0.057195095);
        // Atoms lost: the centre rescaled by the atoms at the start over those left.
        let lost = stdout.replace("     100    10000  4.0311283e-05", "     100     8000  4.0311283e-05");
        let rows = liggghts_thermo(&lost).unwrap();
        assert_eq!((rows[1].particles, rows[1].centre_z), (8000, 0.057195095 * 10000.0 / 8000.0));
        let other = liggghts_thermo("Step Atoms KinEng\n0 10 0\n").unwrap_err().to_string();
        assert!(other.contains("not `Step Atoms KinEng rotation centre[3]`"), "{other}");
        assert!(liggghts_thermo("ERROR: Unknown command").is_err());
    }

    #[test]
    fn falls_unlike_liggghts_are_warned() {
        let row = |code: &str, workers: usize, fell: f64| Row {
            code: code.into(),
            workers: workers.to_string(),
            worker_count: workers,
            particle_steps_per_second: 1e6,
            seconds: 1.0,
            detail: String::new(),
            start: BulkState { step: 0, particles: 10, kinetic_energy: 0.0, rotational_energy: 0.0, centre_z: 0.05 },
            end: BulkState {
                step: 9,
                particles: 10,
                kinetic_energy: 0.0,
                rotational_energy: 0.0,
                centre_z: 0.05 - fell,
            },
        };
        let rows = [
            row("granflow cpu", 1, 0.00101),
            row("LIGGGHTS 3.8", 1, 0.001),
            row("granflow cpu", 2, 0.00103),
            row("LIGGGHTS 3.8", 2, 0.001),
            row("granflow gpu", 0, 0.00097),
        ];
        let (d, peer) = fall_against_peer(&rows, &rows[2]).unwrap();
        assert!((d - 0.03).abs() < 1e-9 && peer.workers == "2");
        assert!(fall_against_peer(&rows, &rows[1]).is_none(), "LIGGGHTS is the reference");
        let warnings = different_work(&rows);
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        assert!(warnings[0].starts_with("granflow cpu on 2 fell +3.0 % against LIGGGHTS 3.8 on 2"), "{}", warnings[0]);
        assert!(warnings[1].starts_with("granflow gpu fell -3.0 % against LIGGGHTS 3.8 on 1"), "{}", warnings[1]);
        // Nothing fell (a run of a step or two from rest): no ratio, no warning.
        let still = [row("granflow cpu", 1, 1e-12), row("LIGGGHTS 3.8", 1, 0.0)];
        assert!(fall_against_peer(&still, &still[0]).is_none() && different_work(&still).is_empty());
    }

    #[test]
    fn each_row_reports_its_fastest_round() {
        let row = |code: &str, workers: usize, seconds: f64| Row {
            code: code.into(),
            workers: workers.to_string(),
            worker_count: workers,
            particle_steps_per_second: 1e6 / seconds,
            seconds,
            detail: format!("{seconds}"),
            start: BulkState { step: 0, particles: 10, kinetic_energy: 0.0, rotational_energy: 0.0, centre_z: 0.0572 },
            end: BulkState {
                step: 1000,
                particles: 10,
                kinetic_energy: 1e-6,
                rotational_energy: 1e-7,
                centre_z: 0.0499,
            },
        };
        // LIGGGHTS on 2 ranks failed in the first round and ran in the second and third.
        let rounds = vec![
            vec![row("granflow cpu", 1, 3.0), row("LIGGGHTS 3.8", 1, 2.0), row("granflow cpu", 2, 1.5)],
            vec![row("granflow cpu", 1, 2.5), row("LIGGGHTS 3.8", 1, 4.0), row("LIGGGHTS 3.8", 2, 1.25)],
            vec![row("granflow cpu", 1, 2.75), row("LIGGGHTS 3.8", 2, 1.0)],
        ];
        let best = fastest_rounds(rounds);
        let got: Vec<(&str, &str, f64)> = best.iter().map(|r| (&r.code[..], &r.workers[..], r.seconds)).collect();
        let expected = [
            ("granflow cpu", "1", 2.5),
            ("LIGGGHTS 3.8", "1", 2.0),
            ("granflow cpu", "2", 1.5),
            ("LIGGGHTS 3.8", "2", 1.0),
        ];
        assert_eq!(got, expected);
        assert_eq!(best[0].detail, "2.5; fastest of 3 rounds, slowest 3.00 s");
        assert_eq!(best[1].detail, "2; fastest of 2 rounds, slowest 4.00 s");
        assert_eq!(best[2].detail, "1.5", "measured once: its detail as it was");
        assert_eq!(best[3].detail, "1; fastest of 2 rounds, slowest 1.25 s");
        // One round: the rows as they were.
        let once = fastest_rounds(vec![vec![row("granflow cpu", 1, 3.0)]]);
        assert_eq!((once[0].seconds, &once[0].detail[..]), (3.0, "3"));
    }
}
