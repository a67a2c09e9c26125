//! The granflow command line.

use anyhow::Result;
use clap::{Parser, Subcommand};
use granflow::run::{Backend, RunOptions};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Parser)]
#[command(name = "granflow", version, about = "GPU discrete element simulation of industrial granular flow")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

fn parse_until(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(t) if t.is_finite() && t >= 0.0 => Ok(t),
        _ => Err(format!("`{text}` is not a simulated time: give seconds >= 0, e.g. 0.5")),
    }
}

/// Threads beyond this only slow a run down (each waits for a core); far beyond, their stacks
/// alone exhaust the memory.
const MAX_THREADS: usize = 1024;

fn parse_threads(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(n) if n <= MAX_THREADS => Ok(n),
        _ => Err(format!("`{text}`: give a thread count from 1 to {MAX_THREADS}, or 0 for one a core")),
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a case (or continue one with --resume DIR).
    Run {
        /// The case file (JSON).
        #[arg(required_unless_present = "resume")]
        case: Option<PathBuf>,
        /// Output directory.
        #[arg(long, required_unless_present = "resume")]
        out: Option<PathBuf>,
        /// Continue the run in this directory from its last checkpoint.
        #[arg(long, conflicts_with_all = ["case", "out"])]
        resume: Option<PathBuf>,
        #[arg(long, value_enum, default_value = "auto")]
        backend: Backend,
        /// Stop at this simulated time [s] (default: the case's end time).
        #[arg(long, allow_hyphen_values = true, value_parser = parse_until)]
        until: Option<f64>,
        /// CPU threads (default: all cores).
        #[arg(long, default_value_t = 0, value_parser = parse_threads)]
        threads: usize,
        /// Replace the outputs of an earlier run in --out.
        #[arg(long)]
        overwrite: bool,
    },
    /// Validate a case and print the derived values.
    Check { case: PathBuf },
    /// List the compute adapters found.
    Info,
    /// Benchmark: particle-steps per second on the dense settle, beside LIGGGHTS, on the CPU and
    /// (when an adapter exists) the GPU.
    Bench {
        /// Steps to run (LIGGGHTS' input runs 30,000).
        #[arg(long, default_value_t = 30_000)]
        steps: u64,
        /// Thread (and LIGGGHTS rank) counts to measure.
        #[arg(long, value_delimiter = ',', default_value = "1,2")]
        threads: Vec<usize>,
        /// Skip the LIGGGHTS runs.
        #[arg(long)]
        no_liggghts: bool,
        /// Skip the GPU runs.
        #[arg(long)]
        no_gpu: bool,
        /// Settles to measure: `settle` (cases/bench-settle, 50,625 spheres) and particle counts,
        /// the settle scaled to about N spheres (25 deep, a wider box), e.g. `settle,1e4,1e5,1e6`.
        #[arg(long, value_delimiter = ',', default_value = "settle")]
        sizes: Vec<granflow::bench::BenchSize>,
        /// Rounds of every row, the codes alternating; each row reports its fastest round.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
    },
}

fn check(case: &Path) -> Result<()> {
    let world = granflow::world::load(case)?;
    let t = &world.timing;
    println!("case {} is valid", case.display());
    if !world.case.name.is_empty() {
        println!("name             {}", world.case.name);
    }
    println!("time step        {:.4e} s ({})", t.dt, t.dt_reason);
    println!("critical time    {:.4e} s ({:.1} steps per critical time)", t.critical_time, t.critical_time / t.dt);
    println!("steps            {} to t = {} s", t.steps_between(0.0, t.end_time), t.end_time);
    let g = &world.grid;
    println!(
        "grid             {} x {} x {} cells of {:.4e} m ({} cells, {:.1} MiB)",
        g.dims[0],
        g.dims[1],
        g.dims[2],
        g.cell_size,
        g.num_cells(),
        world.grid_bytes() as f64 / 1048576.0
    );
    println!(
        "wall primitives  {} ({} planes or cylinders), {} wall-cell entries",
        world.walls.primitives.len(),
        world.walls.primitives.iter().filter(|p| p.kind != granflow::layout::PRIMITIVE_TRIANGLE).count(),
        world.walls.wall_cells.items.len()
    );
    println!("particles        {} at t = 0, up to about {} (estimate)", world.initial.len(), world.particle_estimate);
    println!("contact slots    {} per particle, {} wall slots", world.contact_slots(), world.wall_slots());
    println!(
        "neighbour list   skin {:.3e} m (CPU stepper: rebuilt when a particle has moved {:.3e} m)",
        world.neighbour_skin,
        0.5 * world.neighbour_skin
    );
    if world.bridge_reach > 0.0 {
        println!("liquid bridges   rupture at most {:.3e} m apart (cells cover this reach too)", world.bridge_reach);
    }
    println!(
        "memory estimate  {:.1} MiB",
        (world.particle_estimate * world.bytes_per_particle() + world.grid_bytes()) as f64 / 1048576.0
    );
    let bound = granflow::gpu::loop_budget::contact_pass_bound(&world, 8);
    println!(
        "GPU loop bound   {} loop passes per batch of 8 contact-pass invocations (a software adapter, llvmpipe, allows {})",
        bound.total(),
        granflow::gpu::loop_budget::LLVMPIPE_LOOP_PASSES
    );
    // Every resolved pair, particle-particle and particle-wall, as the steppers use it.
    let describe = |p: &granflow::layout::ContactParams| {
        let bridges = match p.bridge_law {
            granflow::layout::BRIDGE_WILLETT => format!(", Willett bridges (θ = {:.1}°)", p.contact_angle.to_degrees()),
            granflow::layout::BRIDGE_TOROIDAL => {
                format!(", toroidal bridges (θ = {:.1}°)", p.contact_angle.to_degrees())
            }
            _ => String::new(),
        };
        let stiffness = if p.model == granflow::layout::MODEL_HERTZ { "E*" } else { "k_n" };
        format!(
            "{stiffness} = {:.4e}, e = {}, damping ratio {:.4}, μ = {}, μ_r = {}{bridges}",
            p.normal_stiffness, p.restitution, p.damping_ratio, p.friction, p.rolling_friction
        )
    };
    let (n, n_wall) = (world.material_names.len(), world.wall_material_names.len());
    for (i, a) in world.material_names.iter().enumerate() {
        for (j, b) in world.material_names.iter().enumerate().skip(i) {
            println!("pair {a}-{b}: {}", describe(&world.contacts.particle[i * n + j]));
        }
        for (j, wall) in world.wall_material_names.iter().enumerate() {
            println!("pair {a}-{wall} (wall): {}", describe(&world.contacts.wall[i * n_wall + j]));
        }
    }
    // Centres are f32 plus a residual, and contacts are measured from the centre (physics.md,
    // section 8): an overlap resolves a unit in the last place of the centre-to-contact distance,
    // r + r between two of the smallest spheres, r to a wall, wherever in the domain they are.
    // Against that, the overlap of the smallest spheres resting under their weight.
    let ulp = |distance: f64| {
        let d = distance as f32;
        (d.next_up() - d) as f64
    };
    let smallest = world.kinds.iter().map(|k| k.min_radius()).fold(f64::INFINITY, f64::min);
    // A domain far from the origin is simulated about its centre (`world::internal_origin`).
    let o = world.origin;
    if o == glam::DVec3::ZERO {
        println!("origin           the case's (the domain's centre lies within its diagonal of it)");
    } else {
        println!(
            "origin           ({}, {}, {}) m: the domain's centre, rounded to whole metres (it lies farther from the \
             case's origin than the domain's diagonal)",
            o.x, o.y, o.z
        );
    }
    println!(
        "positions        f32 centres with their rounding carried (compensated drift): overlaps resolve {:.3e} m \
         between two of the smallest spheres, {:.3e} m against a wall",
        ulp(2.0 * smallest),
        ulp(smallest)
    );
    let gravity = glam::Vec3::from(world.params.gravity).length() as f64;
    // The contact duration of the linear model does not depend on the speed; Hertz's does, and
    // 1 m/s is LIGGGHTS' and EDEM's usual characteristic velocity. A peak overlap beyond the 5 %
    // at which a run stops is warned about, for the sphere-sphere and the sphere-wall pairs.
    let mut warnings = world.warnings.clone();
    for kind in &world.kinds {
        use granflow::physics::restitution::{NormalModel, impact_profile};
        let m = kind.material as usize;
        let r = kind.min_radius();
        let mass = kind.mass(r);
        let impact = |p: &granflow::layout::ContactParams, m_eff: f64, r_eff: f64| {
            let model = if p.model == granflow::layout::MODEL_HERTZ { NormalModel::Hertz } else { NormalModel::Linear };
            impact_profile(model, p.damping_ratio as f64, m_eff, p.normal_stiffness as f64, r_eff, 1.0)
        };
        let pair = impact(&world.contacts.particle[m * n + m], 0.5 * mass, 0.5 * r);
        println!(
            "contact `{}`: two of the smallest spheres meeting at 1 m/s touch for {:.4e} s ({:.1} steps), peak overlap {:.2} % of the radius",
            kind.name,
            pair.contact_time,
            pair.contact_time / t.dt,
            100.0 * pair.max_overlap / r
        );
        // Each partner of the smallest spheres: (how they meet it, its contact, m*, R*, the
        // centre-to-contact distance): another such sphere, then each wall material.
        let partners = std::iter::once((None, &world.contacts.particle[m * n + m], 0.5 * mass, 0.5 * r, 2.0 * r))
            .chain(
                world
                    .wall_material_names
                    .iter()
                    .enumerate()
                    .map(|(j, wall)| (Some(wall), &world.contacts.wall[m * n_wall + j], mass, r, r)),
            );
        let mut unresolved = Vec::new();
        for (wall, params, m_eff, r_eff, reach) in partners {
            let on = wall.map_or("on each other".to_string(), |w| format!("on wall material `{w}`"));
            let resting = granflow::physics::contact::overlap_at_force(params, mass * gravity, r_eff);
            if gravity > 0.0 && resting < ulp(reach) {
                unresolved.push(format!("{resting:.2e} m {on} (resolved: {:.2e} m)", ulp(reach)));
            }
            let percent = 100.0 * impact(params, m_eff, r_eff).max_overlap / r;
            if percent > 100.0 * granflow::stepper::BLOWUP_OVERLAP as f64 {
                let what = if wall.is_some() { on } else { "meeting each other".to_string() };
                warnings.push(format!(
                    "`{}`: the smallest spheres {what} at 1 m/s overlap {percent:.2} % of their radius, beyond the \
                     {:.0} % at which a run stops: raise the stiffness (or Young's modulus), unless impacts are \
                     much slower",
                    kind.name,
                    100.0 * granflow::stepper::BLOWUP_OVERLAP
                ));
            }
        }
        if !unresolved.is_empty() {
            warnings.push(format!(
                "`{}`: the smallest spheres resting under their weight overlap {}, less than f32 resolves at their \
                 size: resting contact forces jump in whole steps of that resolution (their time averages still \
                 carry the weight); a softer material (lower stiffness or Young's modulus) rests deeper",
                kind.name,
                unresolved.join(", ")
            ));
        }
    }
    for w in &warnings {
        println!("warning: {w}");
    }
    Ok(())
}

fn info() {
    let adapters = granflow::gpu::adapter::list_adapters();
    if adapters.is_empty() {
        println!("no GPU adapter found: runs use the CPU stepper");
    }
    for a in adapters {
        println!(
            "{} — {} backend, {}{}",
            a.name,
            a.backend,
            a.device_type,
            if a.is_software { " (software)" } else { "" }
        );
        println!("  driver: {}", a.driver);
        println!(
            "  limits: storage binding {} MiB, buffer {} MiB, {} storage buffers per stage, {} workgroups per dimension, {} invocations per workgroup",
            a.max_storage_buffer_binding >> 20,
            a.max_buffer_size >> 20,
            a.max_storage_buffers_per_stage,
            a.max_workgroups_per_dimension,
            a.max_invocations_per_workgroup
        );
        println!(
            "  optional features: {}",
            if a.features.is_empty() { "none".to_string() } else { a.features.join(", ") }
        );
    }
    println!("cpu: {} threads", std::thread::available_parallelism().map_or(1, |n| n.get()));
}

/// A flag Ctrl-C or SIGTERM sets, so that a run ends after its current step with a checkpoint; a
/// second signal ends the process at once.
fn stop_on_signal() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let set = flag.clone();
    let installed = ctrlc::set_handler(move || {
        if set.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
        eprintln!("\nstopping after this step with a checkpoint (press Ctrl-C again to quit at once)");
    });
    if let Err(e) = installed {
        eprintln!("warning: Ctrl-C will end the run without a checkpoint: {e}");
    }
    flag
}

fn main() -> ExitCode {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // Mesa's drivers complain on stderr without it on headless machines; nothing reads it.
        // SAFETY: set before any other thread starts.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run { case, out, resume, backend, until, threads, overwrite } => {
            let opts = RunOptions {
                backend,
                until,
                threads,
                progress: std::io::stderr().is_terminal(),
                overwrite,
                stop_request: Some(stop_on_signal()),
            };
            let summary = match resume {
                Some(dir) => granflow::run::resume(&dir, &opts),
                None => granflow::run::run_case(&case.unwrap(), &out.unwrap(), &opts),
            };
            summary.map(|s| println!("{}", granflow::run::summary_text(&s)))
        }
        Command::Check { case } => check(&case),
        Command::Info => {
            info();
            Ok(())
        }
        Command::Bench { steps, threads, no_liggghts, no_gpu, sizes, repeat } => {
            granflow::bench::run(&granflow::bench::BenchOptions {
                steps,
                threads,
                liggghts: !no_liggghts,
                gpu: !no_gpu,
                sizes,
                repeat,
            })
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // 128 + SIGINT, as a shell reports a command Ctrl-C ended.
            if e.downcast_ref::<granflow::run::Interrupted>().is_some() {
                ExitCode::from(130)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
