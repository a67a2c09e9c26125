//! Helpers shared by the integration tests: cases built in code, single-particle set-ups.
#![allow(dead_code)]

use glam::Vec3;
use granflow::cpu::CpuStepper;
use granflow::record::Totals;
use granflow::stepper::{SimState, Stepper};
use granflow::world::World;
use granflow::world::particles::NewParticle;
use serde_json::{Value, json};
use std::sync::Arc;

/// A material as JSON: linear (stiffness [N/m]) or Hertz (E [Pa], ν 0.3).
pub fn linear_material(stiffness: f64, restitution: f64, friction: f64, rolling: f64) -> Value {
    json!({"density": 2500.0, "normal_model": {"type": "linear", "stiffness": stiffness},
           "restitution": restitution, "friction": friction, "rolling_friction": rolling})
}

pub fn hertz_material(youngs: f64, restitution: f64, friction: f64, rolling: f64) -> Value {
    json!({"density": 2500.0, "normal_model": {"type": "hertz", "youngs_modulus": youngs, "poisson_ratio": 0.3},
           "restitution": restitution, "friction": friction, "rolling_friction": rolling})
}

/// The normal laws the tests run with: linear, k_n = `LAW_STIFFNESS`, and Hertz, E = `LAW_YOUNGS`,
/// ν = 0.3 (for a 5 mm sphere at 3 % of r a tangent stiffness of 9.5×10⁴ N/m, the linear one's
/// scale).
#[derive(Clone, Copy, Debug)]
pub enum Law {
    Linear,
    Hertz,
}

pub const LAWS: [Law; 2] = [Law::Linear, Law::Hertz];
pub const LAW_STIFFNESS: f64 = 1e5;
pub const LAW_YOUNGS: f64 = 1e8;

impl Law {
    /// A material of density 2500 kg/m³ with this law.
    pub fn material(self, restitution: f64, friction: f64, rolling: f64) -> Value {
        match self {
            Law::Linear => linear_material(LAW_STIFFNESS, restitution, friction, rolling),
            Law::Hertz => hertz_material(LAW_YOUNGS, restitution, friction, rolling),
        }
    }
}

/// A sphere of `radius` pressed on the wall material of `world` (its first particle-wall pair)
/// by a normal force `force` [N].
#[derive(Clone, Copy, Debug)]
pub struct Resting {
    /// The overlap at which the normal law's elastic part carries the force [m].
    pub overlap: f64,
    /// The tangent stiffness S_n there [N/m].
    pub stiffness: f64,
    /// The elastic energy stored there [J].
    pub elastic_energy: f64,
}

pub fn resting_on_wall(world: &World, force: f64, radius: f64) -> Resting {
    let params = &world.contacts.wall[0];
    let overlap = granflow::physics::overlap_at_force(params, force, radius);
    let n = granflow::physics::normal_force(params, overlap as f32, 0.0, 1.0, radius as f32);
    Resting { overlap, stiffness: n.stiffness as f64, elastic_energy: n.elastic_energy as f64 }
}

/// The full centre of particle `i`: its f32 centre plus the residual the steppers carry, in f64.
pub fn centre(s: &SimState, i: usize) -> glam::DVec3 {
    let p = &s.particles;
    p.position[i].truncate().as_dvec3() + p.position_residual[i].truncate().as_dvec3()
}

/// A case with one particle material `m` and one wall material `w` (same values), no fill.
pub fn base_case(material: Value, gravity: [f64; 3], walls: Value, time_step_fraction: f64) -> Value {
    json!({
        "domain": {"min": [-0.06, -0.06, -0.06], "max": [0.3, 0.06, 0.06]},
        "time": {"gravity": gravity, "end_time": 1.0, "output_interval": 0.1, "time_step_fraction": time_step_fraction},
        "materials": {"m": material.clone()},
        "wall_materials": {"w": material},
        "particle_sets": [{"name": "p", "material": "m", "size": {"type": "constant", "diameter": 0.01}}],
        "walls": walls,
    })
}

pub fn floor_plane() -> Value {
    json!([{"name": "floor", "material": "w", "shape": {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}}])
}

pub fn world(case: &Value) -> Arc<World> {
    let text = serde_json::to_string(case).unwrap();
    let case = granflow::case::parse(&text, "test case").expect("test case parses");
    granflow::case::validate(&case, "test case").expect("test case is valid");
    Arc::new(granflow::world::build(case, std::path::Path::new("."), "test case").expect("test case resolves"))
}

/// A sphere of material 0 and density 2500.
pub fn sphere(position: Vec3, radius: f32, velocity: Vec3) -> NewParticle {
    let mass = (2500.0 * 4.0 / 3.0 * std::f64::consts::PI * (radius as f64).powi(3)) as f32;
    NewParticle { position, radius, velocity, mass, material: 0, liquid: 0.0 }
}

pub fn stepper(world: &Arc<World>, particles: &[NewParticle], threads: usize) -> CpuStepper {
    let mut state = SimState::default();
    for (i, p) in particles.iter().enumerate() {
        state.particles.push(*p, i as u32, world.contact_slots(), world.wall_slots());
    }
    state.next_id = particles.len() as u32;
    CpuStepper::new(world.clone(), state, threads)
}

pub fn step(s: &mut CpuStepper, n: usize) {
    let mut totals = Totals::default();
    for _ in 0..n {
        s.step(&mut totals).expect("no blow-up");
    }
}

/// The GPU adapter, or None (skip the test, saying so) when there is none; with
/// GRANFLOW_REQUIRE_GPU=1 (set by CI) a missing adapter fails the test instead.
pub fn gpu_or_skip() -> Option<granflow::gpu::context::GpuContext> {
    match granflow::gpu::context::GpuContext::new().expect("adapter query") {
        Some(ctx) => {
            eprintln!("{}", ctx.describe());
            Some(ctx)
        }
        None if std::env::var("GRANFLOW_REQUIRE_GPU").as_deref() == Ok("1") => {
            panic!("GRANFLOW_REQUIRE_GPU=1 but no GPU adapter")
        }
        None => {
            eprintln!("no GPU adapter: skipping the GPU check (set GRANFLOW_REQUIRE_GPU=1 to fail instead)");
            None
        }
    }
}

/// Steps `s` (time step `dt`) until the overlap that `overlap_of` measures has come and gone:
/// the contact's duration, its zero crossings interpolated linearly between steps, and its peak.
pub fn contact_span(s: &mut CpuStepper, dt: f64, mut overlap_of: impl FnMut(&mut CpuStepper) -> f64) -> (f64, f64) {
    let (mut previous, mut t) = (overlap_of(s), 0.0);
    let (mut t_in, mut max_overlap) = (None, 0.0f64);
    for _ in 0..1_000_000 {
        step(s, 1);
        t += dt;
        let overlap = overlap_of(s);
        max_overlap = max_overlap.max(overlap);
        if t_in.is_none() && overlap > 0.0 {
            t_in = Some(t - dt * overlap / (overlap - previous));
        }
        if let Some(t_in) = t_in.filter(|_| overlap < 0.0) {
            return (t - dt * overlap / (overlap - previous) - t_in, max_overlap);
        }
        previous = overlap;
    }
    panic!("the contact did not end in 1,000,000 steps");
}

/// Relative difference |a/b - 1|.
pub fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

/// Mean and sample standard deviation of draws of a statistical quantity.
pub fn mean_and_deviation(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    (mean, (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt())
}

/// Triangles as an ASCII STL; returns the file path (in a fresh temporary directory named after
/// `tag`, one per call: tests running in parallel threads of one process must not rewrite each
/// other's file).
pub fn mesh_stl(tag: &str, triangles: &[[[f64; 3]; 3]]) -> std::path::PathBuf {
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("granflow-{tag}-{}-{call}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mesh.stl");
    let mut text = String::from("solid mesh\n");
    for triangle in triangles {
        let [a, b, c] = triangle.map(glam::DVec3::from);
        let n = (b - a).cross(c - a).normalize_or_zero();
        text.push_str(&format!("facet normal {} {} {}\n outer loop\n", n.x, n.y, n.z));
        for v in triangle {
            text.push_str(&format!("  vertex {} {} {}\n", v[0], v[1], v[2]));
        }
        text.push_str(" endloop\nendfacet\n");
    }
    text.push_str("endsolid mesh\n");
    std::fs::write(&path, text).unwrap();
    path
}

/// The parallelogram `origin` + s `u` + t `v` (s, t in [0, 1]) as n × n × 2 triangles, facing
/// `u` × `v`.
pub fn parallelogram_triangles(origin: [f64; 3], u: [f64; 3], v: [f64; 3], n: usize) -> Vec<[[f64; 3]; 3]> {
    let (du, dv) = (u.map(|c| c / n as f64), v.map(|c| c / n as f64));
    let at = |i: usize, j: usize| [0, 1, 2].map(|k| origin[k] + i as f64 * du[k] + j as f64 * dv[k]);
    let mut triangles = Vec::with_capacity(2 * n * n);
    for i in 0..n {
        for j in 0..n {
            triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    triangles
}

/// A flat square [x0, x0 + size] × [y0, y0 + size] at height z as an ASCII STL of n × n × 2
/// triangles facing +z (`mesh_stl`).
pub fn flat_mesh_stl(tag: &str, x0: f64, y0: f64, size: f64, z: f64, n: usize) -> std::path::PathBuf {
    mesh_stl(tag, &parallelogram_triangles([x0, y0, z], [size, 0.0, 0.0], [0.0, size, 0.0], n))
}

/// A floor mesh of a flat face (x < 0) and one rising at `degrees` beyond a fold along y at x = 0,
/// each face 2 × 2 quads of 25 × 50 mm split along a diagonal (a row of edges along y = 0 meets
/// the fold at a vertex).
pub fn concave_fold_triangles(degrees: f64) -> Vec<[[f64; 3]; 3]> {
    let rise = 0.05 * degrees.to_radians().tan();
    let mut fold = parallelogram_triangles([-0.05, -0.05, 0.0], [0.05, 0.0, 0.0], [0.0, 0.1, 0.0], 2);
    fold.extend(parallelogram_triangles([0.0, -0.05, 0.0], [0.05, 0.0, rise], [0.0, 0.1, 0.0], 2));
    fold
}
