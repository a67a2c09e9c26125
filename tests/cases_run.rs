//! End-to-end runs through the command line: inflow at its rate, outflow counted by face with mass
//! conserved, the output files complete, an unreachable rate warned about, and `--resume`
//! continuing to the same state as an uninterrupted run.

use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("granflow-cases-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn granflow(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_granflow")).args(args).env("XDG_RUNTIME_DIR", "/tmp").output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

/// A chute-like flow: an inflow box feeding 6 mm beads onto an inclined plate they slide off,
/// leaving through the domain's -z face.
fn flow_case(mass_rate: f64, region_half: f64) -> Value {
    json!({
        "domain": {"min": [-0.1, -0.1, 0.0], "max": [0.3, 0.1, 0.3]},
        "time": {"end_time": 0.5, "output_interval": 0.05, "checkpoint_interval": 0.1, "time_step_fraction": 0.05},
        "materials": {"ore": {"density": 3000, "normal_model": {"type": "linear", "stiffness": 5e4}, "restitution": 0.4, "friction": 0.3}},
        "wall_materials": {"steel": {"normal_model": {"type": "linear", "stiffness": 5e4}, "restitution": 0.4, "friction": 0.3}},
        "particle_sets": [{"name": "beads", "material": "ore", "size": {"type": "constant", "diameter": 0.006}}],
        "inflows": [{"particle_set": "beads", "region": {"type": "box", "min": [-0.05 - region_half, -region_half, 0.25 - region_half],
                      "max": [-0.05 + region_half, region_half, 0.25 + region_half]},
                     "mass_rate": mass_rate, "stop": 0.2, "velocity": [0.5, 0.0, -0.5], "velocity_spread": 0.05}],
        "walls": [{"name": "plate", "material": "steel", "shape": {"type": "plane", "point": [0.05, 0.0, 0.12], "normal": [0.5, 0.0, 0.866],
                   "size": [0.25, 0.15], "length_direction": [0.866, 0.0, -0.5]}}]
    })
}

fn write_case(dir: &Path, case: &Value) -> PathBuf {
    let path = dir.join("case.json");
    std::fs::write(&path, serde_json::to_string_pretty(case).unwrap()).unwrap();
    path
}

fn last_row(csv: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(csv).unwrap();
    text.lines().last().unwrap().split(',').map(|v| v.parse().unwrap()).collect()
}

#[test]
fn inflow_rate_outflow_and_outputs() {
    let dir = scratch("flow");
    let case = write_case(&dir, &flow_case(0.2, 0.03));
    let out = dir.join("out");
    let (ok, stdout, stderr) =
        granflow(&["run", case.to_str().unwrap(), "--out", out.to_str().unwrap(), "--backend", "cpu"]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("done:"));
    // Columns: time, present, inserted, out, mass_out.
    let row = last_row(&out.join("timeseries.csv"));
    let mass = 3000.0 * std::f64::consts::PI / 6.0 * 0.006f64.powi(3);
    let inserted_mass = row[2] * mass;
    // 0.2 kg/s for 0.2 s: within one particle of 0.04 kg.
    assert!((inserted_mass - 0.04).abs() <= mass * 1.0001, "inserted {inserted_mass} kg");
    assert_eq!(row[1] + row[3], row[2], "present + out = inserted");
    assert!((row[4] - row[3] * mass).abs() < 1e-9 * row[2].max(1.0), "mass out = count out × particle mass");
    assert!(row[3] > 0.5 * row[2], "most beads leave the domain by t = 0.5 s: {} of {}", row[3], row[2]);
    let log = std::fs::read_to_string(out.join("log.txt")).unwrap();
    assert!(log.contains("done:"));
    let pvd = std::fs::read_to_string(out.join("particles.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 11, "frames at t = 0, 0.05, ..., 0.5");
    for f in 0..11 {
        assert!(out.join(format!("vtk/particles_{f:06}.vtp")).exists());
    }
    assert!(out.join("vtk/wall_00_plate.vtp").exists());
    assert!(std::fs::read(out.join("checkpoint.bin")).unwrap().starts_with(b"GFCKPT2\n"));
    // A second run into the same directory must not overwrite it silently.
    let (ok, _, stderr) = granflow(&["run", case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!ok && stderr.contains("already holds a run"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn unreachable_rate_is_reported() {
    let dir = scratch("shortfall");
    // 5 kg/s through a 2 cm box cannot be placed without overlaps.
    let case = write_case(&dir, &flow_case(5.0, 0.01));
    let (ok, _, stderr) =
        granflow(&["run", case.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap(), "--until", "0.1"]);
    assert!(ok, "{stderr}");
    assert!(stderr.contains("inflows[0] cannot reach its rate"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn resume_continues_to_the_same_state() {
    let dir = scratch("resume");
    let case = write_case(&dir, &flow_case(0.2, 0.03));
    let (straight, split) = (dir.join("straight"), dir.join("split"));
    let (ok, _, e) = granflow(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        straight.to_str().unwrap(),
        "--until",
        "0.3",
        "--backend",
        "cpu",
    ]);
    assert!(ok, "{e}");
    let (ok, _, e) = granflow(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        split.to_str().unwrap(),
        "--until",
        "0.15",
        "--backend",
        "cpu",
    ]);
    assert!(ok, "{e}");
    let (ok, _, e) = granflow(&["run", "--resume", split.to_str().unwrap(), "--until", "0.3", "--backend", "cpu"]);
    assert!(ok, "{e}");
    let a = std::fs::read_to_string(straight.join("timeseries.csv")).unwrap();
    let b = std::fs::read_to_string(split.join("timeseries.csv")).unwrap();
    assert!(a == b, "the resumed time series differs from the uninterrupted one:\n{a}\n{b}");
    // The last frame holds every particle's position, velocity and spin: bit for bit the same.
    let frame = "vtk/particles_000006.vtp";
    assert!(
        std::fs::read(straight.join(frame)).unwrap() == std::fs::read(split.join(frame)).unwrap(),
        "{frame} differs"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
