//! A run from case to outputs: the step loop with output intervals, checkpoints, the log, the
//! progress bar and the final summary. The same loop drives any stepper.

use crate::cpu::{CpuStepper, initial_state};
use crate::gpu::stepper::GpuStepper;
use crate::layout::EMPTY_SLOT;
use crate::output::atomic::write_atomic;
use crate::output::checkpoint::{self, Progress};
use crate::output::csv::TimeSeriesCsv;
use crate::output::vtk::{PointCloud, Points, PvdSeries, write_mesh_vtp, write_points_vtp};
use crate::record::{Fanout, Recorder, Totals};
use crate::stepper::{Outflow, SimState, Stepper};
use crate::world::World;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
pub enum Backend {
    Cpu,
    Gpu,
    Auto,
}

#[derive(Clone, Debug)]
pub struct RunOptions {
    pub backend: Backend,
    /// Stop at this simulated time instead of the case's end time.
    pub until: Option<f64>,
    /// CPU threads (0: all cores).
    pub threads: usize,
    pub progress: bool,
    /// Replace the outputs of an earlier run in the same directory.
    pub overwrite: bool,
    /// Set (by Ctrl-C or SIGTERM) to end the run after its current step with a checkpoint.
    pub stop_request: Option<Arc<AtomicBool>>,
}

/// The error of a run stopped by `RunOptions::stop_request`; its checkpoint holds the last step.
#[derive(Debug, thiserror::Error)]
#[error(
    "interrupted at t = {time:.6} s (step {step}): the checkpoint holds this step; continue with `granflow run --resume {dir}`"
)]
pub struct Interrupted {
    pub time: f64,
    pub step: u64,
    pub dir: String,
}

/// Written once per output directory: where the case came from, so `--resume` finds its files.
#[derive(Serialize, Deserialize)]
struct RunRecord {
    case_dir: PathBuf,
    case_file: String,
    backend: Backend,
    version: String,
    /// The particle materials in index order, as the checkpoint's particles refer to them (empty
    /// in the records of earlier versions).
    #[serde(default)]
    materials: Vec<String>,
}

const RUN_RECORD: &str = "run.json";
const CASE_COPY: &str = "case.json";
const CHECKPOINT: &str = "checkpoint.bin";

#[derive(Clone, Debug)]
pub struct RunSummary {
    pub backend: String,
    pub steps: u64,
    pub time: f64,
    pub particles: usize,
    pub inserted: u64,
    pub outflow: Outflow,
    pub wall_seconds: f64,
    pub particle_steps_per_second: f64,
    pub totals: Totals,
}

/// The log: kept in memory and rewritten atomically, so it is always complete on disk.
struct Log {
    path: PathBuf,
    text: String,
}

impl Log {
    fn line(&mut self, line: &str) {
        self.text.push_str(line);
        self.text.push('\n');
    }
    /// A warning: on stderr and in the log.
    fn warn(&mut self, warning: &str) {
        eprintln!("warning: {warning}");
        self.line(&format!("warning: {warning}"));
    }
    fn flush(&self) -> Result<()> {
        write_atomic(&self.path, self.text.as_bytes()).map_err(Into::into)
    }
}

/// The stepper for `--backend`, and the one line that says which it is and why.
pub fn choose_stepper(world: Arc<World>, state: SimState, opts: &RunOptions) -> Result<(Box<dyn Stepper>, String)> {
    use crate::gpu::context::GpuContext;
    let cpu = |world, state, why: &str| -> (Box<dyn Stepper>, String) {
        let stepper = CpuStepper::new(world, state, opts.threads);
        let line = format!("{}: {why}", stepper.describe());
        (Box::new(stepper), line)
    };
    match opts.backend {
        Backend::Cpu => Ok(cpu(world, state, "chosen with --backend cpu")),
        Backend::Gpu => match GpuContext::new()? {
            Some(ctx) => {
                let stepper = GpuStepper::new(ctx, world, state)?;
                let line = format!("{}: chosen with --backend gpu", stepper.describe());
                Ok((Box::new(stepper), line))
            }
            None => bail!(
                "--backend gpu: no GPU adapter found (install mesa-vulkan-drivers for a software one), or use --backend cpu"
            ),
        },
        // A software adapter (lavapipe) runs on the same cores as the CPU stepper, and far slower:
        // auto takes a hardware GPU or the CPU; --backend gpu forces whatever adapter there is.
        Backend::Auto => match GpuContext::new() {
            Ok(Some(ctx)) if ctx.info.device_type != wgpu::DeviceType::Cpu => {
                let stepper = GpuStepper::new(ctx, world, state)?;
                let line = format!("{}: the hardware GPU found (--backend cpu runs on the CPU)", stepper.describe());
                Ok((Box::new(stepper), line))
            }
            Ok(Some(ctx)) => {
                let why = format!(
                    "no hardware GPU; the software adapter {} is slower than the CPU stepper on the same cores (--backend gpu uses it)",
                    ctx.info.name
                );
                Ok(cpu(world, state, &why))
            }
            _ => Ok(cpu(world, state, "no GPU adapter found, running on the CPU")),
        },
    }
}

fn time_series_header(world: &World) -> Vec<String> {
    let mut h: Vec<String> = [
        "time_s",
        "particles_present",
        "particles_inserted",
        "particles_out",
        "mass_out_kg",
        "mass_present_kg",
        "mass_inserted_kg",
    ]
    .map(String::from)
    .to_vec();
    for face in Outflow::FACES {
        h.push(format!("particles_out_{face}"));
        h.push(format!("mass_out_{face}_kg"));
    }
    h.extend(
        [
            "kinetic_energy_J",
            "elastic_energy_J",
            "dissipated_J",
            "wall_impacts",
            "max_overlap_per_radius",
            "contacts_without_slot",
            "wall_contacts_without_slot",
        ]
        .map(String::from),
    );
    for w in &world.case.walls {
        for axis in ["x", "y", "z"] {
            h.push(format!("force_{}_{axis}_N", crate::case::file_safe(&w.name)));
        }
    }
    h
}

/// Coordinates for the VTK files in the case's frame: as the simulation holds them where its
/// origin is the case's, else moved back by `World::origin` in f64 (f32 would round them there).
enum CasePoints {
    Single(Vec<[f32; 3]>),
    Double(Vec<[f64; 3]>),
}

impl CasePoints {
    fn new(points: impl Iterator<Item = glam::Vec3>, origin: glam::DVec3) -> CasePoints {
        if origin == glam::DVec3::ZERO {
            CasePoints::Single(points.map(Into::into).collect())
        } else {
            CasePoints::Double(points.map(|p| (p.as_dvec3() + origin).into()).collect())
        }
    }

    fn points(&self) -> Points<'_> {
        match self {
            CasePoints::Single(p) => Points::Single(p),
            CasePoints::Double(p) => Points::Double(p),
        }
    }
}

fn write_frame(dir: &Path, frame: u64, state: &SimState, origin: glam::DVec3) -> Result<String> {
    let p = &state.particles;
    let positions = CasePoints::new(p.position.iter().map(|x| x.truncate()), origin);
    let radius: Vec<f32> = p.position.iter().map(|x| x.w).collect();
    let velocity: Vec<[f32; 3]> = p.velocity.iter().map(|v| v.truncate().into()).collect();
    let omega: Vec<[f32; 3]> = p.angular_velocity.iter().map(|w| w.truncate().into()).collect();
    let free_liquid: Vec<f32> = p.angular_velocity.iter().map(|w| w.w).collect();
    let cloud = PointCloud {
        positions: positions.points(),
        scalars: vec![("radius", &radius), ("free_liquid_m3", &free_liquid)],
        vectors: vec![("velocity", &velocity), ("angular_velocity", &omega)],
        integers: vec![("material", &p.material), ("id", &p.id)],
    };
    let name = frame_name(frame);
    write_points_vtp(&dir.join(&name), &cloud)?;
    Ok(name)
}

/// Frame `frame`'s file, relative to the run directory.
fn frame_name(frame: u64) -> String {
    format!("vtk/particles_{frame:06}.vtp")
}

/// Removes what a run killed after its last checkpoint left in `out_dir` beyond it: the frames
/// from `frames` on (the resumed run writes its own) and the temporary files of interrupted
/// atomic writes.
fn remove_beyond_checkpoint(out_dir: &Path, frames: u64) -> Result<()> {
    for dir in [out_dir.to_path_buf(), out_dir.join("vtk")] {
        if dir.is_dir() {
            crate::output::atomic::remove_stale_temp_files(&dir)?;
        }
    }
    let mut frame = frames;
    while out_dir.join(frame_name(frame)).exists() {
        std::fs::remove_file(out_dir.join(frame_name(frame)))
            .with_context(|| format!("cannot remove the stale frame {}", frame_name(frame)))?;
        frame += 1;
    }
    Ok(())
}

/// Removes the files a run writes in `vtk` (particle frames, wall meshes, their temporary files),
/// and nothing else: a user's own files there (a ParaView state, notes) stay.
fn remove_vtk_outputs(vtk: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(vtk) else {
        return Ok(());
    };
    crate::output::atomic::remove_stale_temp_files(vtk)?;
    for entry in entries {
        let path = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let frame = name.strip_prefix("particles_").and_then(|n| n.strip_suffix(".vtp"));
        let is_frame = frame.is_some_and(|n| n.len() >= 6 && n.bytes().all(|b| b.is_ascii_digit()));
        let is_wall = name.starts_with("wall_") && name.ends_with(".vtp");
        if (is_frame || is_wall) && path.is_file() {
            std::fs::remove_file(&path).with_context(|| format!("cannot remove {}", path.display()))?;
        }
    }
    Ok(())
}

/// Writes the checkpoint of the stepper's state, with the totals recorded up to it (what a GPU
/// stepper read back with the state included). A state the read-back finds broken is not written:
/// the run stops with the checkpoint before it kept (`log` says why).
fn save_checkpoint(
    out_dir: &Path,
    world: &World,
    stepper: &mut dyn Stepper,
    progress: &mut Progress,
    totals: &mut Totals,
    log: &mut Log,
) -> Result<()> {
    stepper.report_pending(totals);
    if let Some(blowup) = stepper.take_stop() {
        return Err(stopped(log, out_dir, &blowup));
    }
    progress.totals = totals.clone();
    let state = stepper.state();
    checkpoint::write(&out_dir.join(CHECKPOINT), state, world.contact_slots(), world.wall_slots(), progress)?;
    Ok(())
}

fn write_walls(dir: &Path, world: &World) -> Result<()> {
    for (i, mesh) in world.walls.meshes.iter().enumerate() {
        let vertices = CasePoints::new(mesh.triangles.iter().flatten().copied(), world.origin);
        let triangles: Vec<[u32; 3]> =
            (0..mesh.triangles.len() as u32).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect();
        let path = dir.join("vtk").join(format!("wall_{i:02}_{}.vtp", crate::case::file_safe(&mesh.name)));
        write_mesh_vtp(&path, vertices.points(), &triangles, vec![])?;
    }
    Ok(())
}

/// Runs a case into `out_dir`.
pub fn run_case(case_path: &Path, out_dir: &Path, opts: &RunOptions) -> Result<RunSummary> {
    let world = Arc::new(crate::world::load(case_path)?);
    let holds_other_files = std::fs::read_dir(out_dir).is_ok_and(|mut entries| entries.next().is_some());
    if holds_other_files && !out_dir.join(RUN_RECORD).exists() {
        bail!(
            "--out {}: the directory holds files but no granflow run; choose a new or empty directory (nothing of yours \
             is overwritten)",
            out_dir.display()
        );
    }
    if out_dir.join(RUN_RECORD).exists() && !opts.overwrite {
        bail!(
            "{} already holds a run: choose another --out, continue it with --resume {}, or pass --overwrite",
            out_dir.display(),
            out_dir.display()
        );
    }
    // The stepper before any file: one it cannot make (no adapter, a case past the GPU's loop
    // budget) leaves the directory as it was.
    let stepper = choose_stepper(world.clone(), initial_state(&world), opts)?;
    if out_dir.join(RUN_RECORD).exists() {
        // --overwrite: clear what an earlier run wrote, so no stale frame or checkpoint survives.
        for file in [CHECKPOINT, "timeseries.csv", "log.txt", "particles.pvd", RUN_RECORD] {
            let _ = std::fs::remove_file(out_dir.join(file));
        }
        remove_vtk_outputs(&out_dir.join("vtk"))?;
        // Emptied, `vtk/` goes too: the new run makes it again, and removes it if it fails.
        let _ = std::fs::remove_dir(out_dir.join("vtk"));
        crate::output::atomic::remove_stale_temp_files(out_dir)?;
    }
    let made = missing_directories(&out_dir.join("vtk"));
    std::fs::create_dir_all(out_dir.join("vtk"))
        .with_context(|| format!("--out {}: cannot create the output directory there", out_dir.display()))?;
    let started = (|| {
        let text = std::fs::read(case_path)?;
        write_atomic(&out_dir.join(CASE_COPY), &text)?;
        let case_dir = std::fs::canonicalize(case_path.parent().unwrap_or(Path::new(".")).join("."))?;
        let record = RunRecord {
            case_dir,
            case_file: case_path.display().to_string(),
            backend: opts.backend,
            version: env!("CARGO_PKG_VERSION").into(),
            materials: world.material_names.clone(),
        };
        write_atomic(&out_dir.join(RUN_RECORD), &serde_json::to_vec_pretty(&record)?)?;
        drive(world, stepper, Progress::default(), out_dir, opts, Vec::new())
    })();
    if started.is_err() && !out_dir.join(CHECKPOINT).exists() {
        // Failed before its first checkpoint: nothing to resume, so leave no half-written run.
        remove_unstarted_run(out_dir, &made);
    }
    started
}

/// `path` and those of its ancestors that do not exist, deepest first.
fn missing_directories(path: &Path) -> Vec<PathBuf> {
    path.ancestors().take_while(|dir| !dir.as_os_str().is_empty() && !dir.exists()).map(Path::to_path_buf).collect()
}

/// Removes what a run that failed before its first checkpoint wrote in `out_dir`, and the
/// directories it `made` (deepest first) where nothing else is in them.
fn remove_unstarted_run(out_dir: &Path, made: &[PathBuf]) {
    for file in [CASE_COPY, "timeseries.csv", "log.txt", "particles.pvd", RUN_RECORD] {
        let _ = std::fs::remove_file(out_dir.join(file));
    }
    let _ = remove_vtk_outputs(&out_dir.join("vtk"));
    let _ = crate::output::atomic::remove_stale_temp_files(out_dir);
    for dir in made {
        // Only empty directories go: remove_dir refuses any other.
        let _ = std::fs::remove_dir(dir);
    }
}

/// Refuses a checkpoint whose particles, wall contacts or inflows do not fit the case it is
/// resumed with: the run's copy of the case may be edited (a stiffness, the time step), but its
/// materials, walls and inflows are what the saved state refers to by index.
fn check_resumable(world: &World, state: &SimState, record: &RunRecord, copy: &Path) -> Result<()> {
    let advice = format!(
        "restore them in {} (only values such as stiffness, friction or the time step may change), or run the \
         edited case again into a new directory",
        copy.display()
    );
    if !record.materials.is_empty() && record.materials != world.material_names {
        bail!(
            "cannot resume: the run's particles are of the materials [{}], its case now defines [{}]; {advice}",
            record.materials.join(", "),
            world.material_names.join(", ")
        );
    }
    if let Some(m) = state.particles.material.iter().find(|&&m| m as usize >= world.material_names.len()) {
        bail!(
            "cannot resume: the checkpoint's particles use material {} of {} the case now defines; {advice}",
            m + 1,
            world.material_names.len()
        );
    }
    let primitives = world.walls.primitives.len() as u32;
    if state.particles.wall_contacts.iter().any(|s| s.primitive != EMPTY_SLOT && s.primitive >= primitives) {
        bail!(
            "cannot resume: the checkpoint holds contacts with wall elements the case no longer has ({primitives} \
             now); {advice}"
        );
    }
    if state.inflow.len() != world.inflows.len() {
        bail!(
            "cannot resume: the checkpoint was written with {} inflows, the case now has {}; {advice}",
            state.inflow.len(),
            world.inflows.len()
        );
    }
    Ok(())
}

/// Continues the run in `out_dir` from its last checkpoint.
pub fn resume(out_dir: &Path, opts: &RunOptions) -> Result<RunSummary> {
    let record_path = out_dir.join(RUN_RECORD);
    let record: RunRecord = serde_json::from_slice(
        &std::fs::read(&record_path)
            .with_context(|| format!("{} holds no run to resume ({RUN_RECORD} is missing)", out_dir.display()))?,
    )
    .with_context(|| format!("{} is damaged (start the case again with --overwrite)", record_path.display()))?;
    let copy = out_dir.join(CASE_COPY);
    let text = std::fs::read_to_string(&copy).with_context(|| {
        format!("cannot resume {}: its copy of the case, {}, cannot be read", out_dir.display(), copy.display())
    })?;
    let file = copy.display().to_string();
    let case = crate::case::parse(&text, &file)?;
    crate::case::validate(&case, &file)?;
    let world = crate::world::build(case, &record.case_dir, &file)?;
    let (state, progress) = checkpoint::read(&out_dir.join(CHECKPOINT), world.contact_slots(), world.wall_slots())
        .with_context(|| format!("cannot resume {} (start the case again with --overwrite)", out_dir.display()))?;
    check_resumable(&world, &state, &record, &copy)?;
    if let Some(until) = opts.until.filter(|&until| until < state.time - 0.5 * world.timing.dt) {
        bail!(
            "{} is at t = {:.6} s (its last checkpoint), later than --until {until} s: a run cannot go back; give a \
             later --until, or run the case again into a new directory",
            out_dir.display(),
            state.time
        );
    }
    // Keep the time-series rows up to the checkpoint; later ones are recomputed.
    let rows = read_rows_until(&out_dir.join("timeseries.csv"), &time_series_header(&world), state.time)?;
    let world = Arc::new(world);
    let stepper = choose_stepper(world.clone(), state, opts)?;
    remove_beyond_checkpoint(out_dir, progress.frame_times.len() as u64)?;
    drive(world, stepper, progress, out_dir, opts, rows)
}

/// The rows of the time series at `path` up to `time`; an error if its columns are not `header`
/// (written by a granflow whose columns differ, its rows would land under the wrong names).
fn read_rows_until(path: &Path, header: &[String], time: f64) -> Result<Vec<Vec<f64>>> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(Vec::new());
    };
    let expected = header.join(",");
    let found = text.lines().next().unwrap_or_default();
    if found != expected {
        bail!(
            "{}: its columns are not those this granflow writes (another version wrote it?); resume with the \
             version that started the run, or start the case again into a new directory\n  found:    {found}\n  expected: {expected}",
            path.display()
        );
    }
    let mut rows = Vec::new();
    for line in text.lines().skip(1) {
        let row: Vec<f64> = line.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect();
        if row.first().is_some_and(|&t| t <= time + 1e-12) {
            rows.push(row);
        }
    }
    Ok(rows)
}

/// When a schedule k × `interval` (k = 1, 2, …) next falls due after `time`, a time of a step:
/// half a step before its next point, so that the step nearest the point takes it. Reckoned from
/// the time, not from a count, so a run resumed with another interval (outputs or checkpoints
/// edited in its case) keeps to the new schedule, and a run resumed from a checkpoint off the
/// schedule (`--until`, Ctrl-C) returns to it.
fn next_on_schedule(time: f64, interval: f64, dt: f64) -> f64 {
    let due_from = |k: f64| k * interval - 0.5 * dt;
    // An estimate, settled with the very comparison the run makes (`time >= due_from(k)`), so
    // that rounding at a point half a step from `time` can neither take it twice nor skip it.
    let mut k = ((time + 0.5 * dt) / interval).floor().max(0.0) + 1.0;
    while k > 1.0 && due_from(k - 1.0) > time {
        k -= 1.0;
    }
    while time >= due_from(k) {
        k += 1.0;
    }
    due_from(k)
}

/// Runs `stepper` (with the line saying why it was chosen) on `world` to the end time or
/// `--until`, writing the outputs into `out_dir`.
fn drive(
    world: Arc<World>,
    (mut stepper, backend_line): (Box<dyn Stepper>, String),
    mut progress: Progress,
    out_dir: &Path,
    opts: &RunOptions,
    rows: Vec<Vec<f64>>,
) -> Result<RunSummary> {
    let mut log = Log {
        path: out_dir.join("log.txt"),
        text: std::fs::read_to_string(out_dir.join("log.txt")).unwrap_or_default(),
    };
    eprintln!("{backend_line}");
    log.line(&format!("granflow {} — case {}", env!("CARGO_PKG_VERSION"), world.file));
    if !world.case.name.is_empty() {
        log.line(&format!("name: {}", world.case.name));
    }
    log.line(&format!("backend: {}", stepper.describe()));
    log.line(&format!("dt = {:.4e} s ({})", world.timing.dt, world.timing.dt_reason));
    let state = stepper.state();
    if state.step > 0 {
        log.line(&format!("resumed from the checkpoint at t = {:.6} s (step {})", state.time, state.step));
    }
    for w in &world.warnings {
        log.warn(w);
    }
    let header = time_series_header(&world);
    let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut series = TimeSeriesCsv::create(out_dir.join("timeseries.csv"), &header_refs, &rows)?;
    if world.case.output.vtk {
        write_walls(out_dir, &world)?;
    }
    let mut pvd = PvdSeries::new();
    for (f, t) in progress.frame_times.iter().enumerate() {
        pvd.push(*t, frame_name(f as u64));
    }

    let end = opts.until.unwrap_or(world.timing.end_time).min(world.timing.end_time);
    let dt = world.timing.dt;
    let total_steps = world.timing.steps_between(stepper.state().time, end);
    let bar = if opts.progress {
        let bar = indicatif::ProgressBar::new(total_steps);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} {msg} | {per_sec} | ETA {eta}")
                .expect("a valid progress template"),
        );
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    let started = Instant::now();
    let start_step = stepper.state().step;
    let mut particle_steps = 0u64;
    let mut totals = progress.totals.clone();
    let checkpoint_interval = world.timing.checkpoint_interval;
    let mut next_checkpoint = next_on_schedule(stepper.state().time, checkpoint_interval, dt);
    // Slot overflows already reported (on resume: those of the run before).
    let mut reported_overflow = stepper.state().overflow;
    let output = |stepper: &mut dyn Stepper,
                  totals: &mut Totals,
                  progress: &mut Progress,
                  series: &mut TimeSeriesCsv,
                  pvd: &mut PvdSeries|
     -> Result<()> {
        // The totals up to this step: a GPU stepper hands over what it reads back with the state.
        stepper.report_pending(totals);
        let forces = stepper.wall_forces();
        let s = stepper.state();
        let mut row = vec![
            s.time,
            s.particles.len() as f64,
            s.inserted_count as f64,
            s.outflow.total_count() as f64,
            s.outflow.total_mass(),
            s.particles.total_mass(),
            s.inserted_mass,
        ];
        for face in 0..6 {
            row.extend([s.outflow.count[face] as f64, s.outflow.mass[face]]);
        }
        row.extend([
            s.particles.kinetic_energy(),
            s.elastic_energy,
            totals.dissipated(),
            totals.impacts as f64,
            s.max_overlap_ratio as f64,
            s.overflow.contact as f64,
            s.overflow.wall as f64,
        ]);
        for f in forces {
            row.extend([f.x as f64, f.y as f64, f.z as f64]);
        }
        series.push_row(&row)?;
        series.flush()?;
        if world.case.output.vtk {
            let name = write_frame(out_dir, progress.frame_times.len() as u64, s, world.origin)?;
            pvd.push(s.time, name);
            pvd.write(&out_dir.join("particles.pvd"))?;
        }
        progress.frame_times.push(s.time);
        Ok(())
    };
    // Frames follow the schedule k × output_interval after the last one written.
    let next_output = |p: &Progress| match p.frame_times.last() {
        Some(&last) => next_on_schedule(last, world.timing.output_interval, dt),
        None => -0.5 * dt,
    };
    if progress.frame_times.is_empty() {
        output(stepper.as_mut(), &mut totals, &mut progress, &mut series, &mut pvd)?;
        // A checkpoint at the start too: a run stopped before its first interval can be resumed.
        save_checkpoint(out_dir, &world, stepper.as_mut(), &mut progress, &mut totals, &mut log)?;
    }
    log.flush()?;
    // In the loop the stepper is asked only for its clock: a GPU stepper synchronises with the
    // host just for outputs and checkpoints.
    while stepper.clock().time < end - 0.5 * dt {
        let result = {
            let mut fan = Fanout(vec![&mut totals as &mut dyn Recorder]);
            stepper.step(&mut fan)
        };
        let n = stepper.clock().particles as u64;
        particle_steps += n;
        for w in stepper.take_warnings() {
            bar.suspend(|| eprintln!("warning: {w}"));
            log.line(&format!("warning: {w}"));
        }
        if let Err(blowup) = result {
            bar.abandon();
            return Err(stopped(&mut log, out_dir, &blowup));
        }
        let time = stepper.clock().time;
        if time >= next_output(&progress) {
            output(stepper.as_mut(), &mut totals, &mut progress, &mut series, &mut pvd)?;
            let overflow = stepper.state().overflow;
            if overflow != reported_overflow {
                let (contact, wall) =
                    (overflow.contact - reported_overflow.contact, overflow.wall - reported_overflow.wall);
                bar.suspend(|| log.warn(&format!("t = {time:.4} s: {}", slot_overflow_text(&world, contact, wall))));
                reported_overflow = overflow;
            }
            log.flush()?;
            // The read-back for the output may have found the run broken: stop before a checkpoint.
            if let Some(blowup) = stepper.take_stop() {
                bar.abandon();
                return Err(stopped(&mut log, out_dir, &blowup));
            }
        }
        if time >= next_checkpoint {
            save_checkpoint(out_dir, &world, stepper.as_mut(), &mut progress, &mut totals, &mut log)?;
            next_checkpoint = next_on_schedule(time, checkpoint_interval, dt);
        }
        if opts.stop_request.as_ref().is_some_and(|r| r.load(Ordering::Relaxed)) {
            bar.abandon();
            save_checkpoint(out_dir, &world, stepper.as_mut(), &mut progress, &mut totals, &mut log)?;
            let clock = stepper.clock();
            let interrupted = Interrupted { time: clock.time, step: clock.step, dir: out_dir.display().to_string() };
            log.line(&format!("error: {interrupted}"));
            log.flush()?;
            return Err(interrupted.into());
        }
        bar.inc(1);
        if stepper.clock().step % 50 == 0 {
            bar.set_message(format!("t = {time:.4} / {end:.4} s | {n} particles"));
        }
    }
    bar.finish_and_clear();
    // A run that reached its end writes its last state, also where the end is off the schedule.
    let time = stepper.clock().time;
    let written = progress.frame_times.last().is_some_and(|&t| t >= time - 0.5 * dt);
    if time >= world.timing.end_time - 0.5 * dt && !written {
        output(stepper.as_mut(), &mut totals, &mut progress, &mut series, &mut pvd)?;
    }
    save_checkpoint(out_dir, &world, stepper.as_mut(), &mut progress, &mut totals, &mut log)?;
    let wall_seconds = started.elapsed().as_secs_f64();
    let backend = stepper.describe();
    let s = stepper.state();
    let summary = RunSummary {
        backend,
        steps: s.step - start_step,
        time: s.time,
        particles: s.particles.len(),
        inserted: s.inserted_count,
        outflow: s.outflow.clone(),
        wall_seconds,
        particle_steps_per_second: particle_steps as f64 / wall_seconds.max(1e-9),
        totals,
    };
    if s.overflow.contact + s.overflow.wall > 0 {
        log.warn(&format!("over the run: {}", slot_overflow_text(&world, s.overflow.contact, s.overflow.wall)));
    }
    for w in stepper.take_warnings() {
        log.warn(&w);
    }
    for note in stepper.run_notes() {
        log.line(&note);
    }
    log.line(&summary_text(&summary));
    log.flush()?;
    Ok(summary)
}

/// What `contact` particle and `wall` wall contacts without a history slot mean, and what to do.
fn slot_overflow_text(world: &World, contact: u64, wall: u64) -> String {
    let mut advice = Vec::new();
    if contact > 0 {
        advice.push(format!("raise numerics.contact_slots (now {})", world.contact_slots()));
    }
    if wall > 0 {
        advice.push(format!(
            "a particle touched more than {} wall primitives at once (after merging the contacts on one surface): coarsen the mesh where it did",
            world.wall_slots()
        ));
    }
    format!(
        "{contact} particle-contact and {wall} wall-contact steps found no free history slot (their tangential springs and liquid bridges were dropped); {}",
        advice.join("; ")
    )
}

/// Logs why a run stopped and makes the error it ends with.
fn stopped(log: &mut Log, out_dir: &Path, blowup: &crate::stepper::Blowup) -> anyhow::Error {
    log.line(&format!("error: {blowup}"));
    if let Err(e) = log.flush() {
        return e;
    }
    let kept = if out_dir.join(CHECKPOINT).exists() {
        format!(
            "The last checkpoint, {}, is kept: fix the run's copy of the case, {} (a resume reads it, not the \
             original), and continue with `granflow run --resume {}`; or fix the original and rerun it with \
             --overwrite.",
            out_dir.join(CHECKPOINT).display(),
            out_dir.join(CASE_COPY).display(),
            out_dir.display()
        )
    } else {
        "No checkpoint had been written yet.".to_string()
    };
    anyhow::anyhow!("{blowup}\n{kept}")
}

pub fn summary_text(s: &RunSummary) -> String {
    format!(
        "done: {} steps to t = {:.4} s on {} in {:.1} s ({:.3e} particle-steps/s); {} particles present, {} inserted, \
         {} left the domain ({:.3e} kg; by face: {}); {} wall impacts; {:.4e} J dissipated",
        s.steps,
        s.time,
        s.backend,
        s.wall_seconds,
        s.particle_steps_per_second,
        s.particles,
        s.inserted,
        s.outflow.total_count(),
        s.outflow.total_mass(),
        s.outflow.by_face(),
        s.totals.impacts,
        s.totals.dissipated()
    )
}

#[cfg(test)]
mod tests {
    use super::next_on_schedule;

    /// The steps a schedule of `interval` takes over `steps` steps of `dt` from `start`, as `drive`
    /// takes them: a step whose time reaches the point due takes it, and the next point is
    /// reckoned from that time.
    fn taken(start: f64, interval: f64, dt: f64, steps: u64) -> Vec<u64> {
        let mut due = next_on_schedule(start, interval, dt);
        let mut taken = Vec::new();
        for n in 1..=steps {
            let time = start + n as f64 * dt;
            if time >= due {
                taken.push(n);
                due = next_on_schedule(time, interval, dt);
            }
        }
        taken
    }

    #[test]
    fn a_schedule_takes_the_step_nearest_each_point_once() {
        // 10 steps an interval: steps 10, 20, 30.
        assert_eq!(taken(0.0, 0.01, 0.001, 35), [10, 20, 30]);
        // Points half a step from a step (10.5 steps an interval): each taken once, at one of
        // the two steps nearest it, never twice, however the comparison rounds.
        let steps = taken(0.0, 0.0105, 0.001, 100);
        assert_eq!(steps.len(), 9, "{steps:?}");
        for (k, &n) in steps.iter().enumerate() {
            let point = (k + 1) as f64 * 10.5;
            assert!((n as f64 - point).abs() <= 0.5, "step {n} for the point at {point} steps");
        }
    }

    #[test]
    fn a_resumed_schedule_keeps_to_its_points() {
        let dt = 1e-5;
        // Resumed at 0.077 s, off a checkpoint interval of 0.03 s: next at 0.09 s, not 0.107 s.
        assert!((next_on_schedule(0.077, 0.03, dt) - (0.09 - 0.5 * dt)).abs() < 1e-12);
        // The last frame at 0.05 s, the interval edited from 0.01 s to 0.005 s or 0.02 s:
        // the next frame at 0.055 s or 0.06 s.
        assert!((next_on_schedule(0.05, 0.005, dt) - (0.055 - 0.5 * dt)).abs() < 1e-12);
        assert!((next_on_schedule(0.05, 0.02, dt) - (0.06 - 0.5 * dt)).abs() < 1e-12);
        // A frame taken half a step early, at the step nearest the point, is that point's.
        assert!((next_on_schedule(0.05 - 0.4 * dt, 0.01, dt) - (0.06 - 0.5 * dt)).abs() < 1e-12);
    }
}
