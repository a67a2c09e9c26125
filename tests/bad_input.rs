//! Bad input through the real binary: every malformed case must stop with a non-zero status, a
//! message that names the field or file, says what is wrong and how to fix it, and must not
//! create the output directory. Each case is a small valid base case with one thing changed.
//! STL fixtures are written by the tests themselves into a per-test temporary directory.

use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::{Command, Output};

mod support;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// A fresh directory under the system temp dir, unique by test name and process id, removed on
/// drop (also when the test fails).
struct Scratch {
    dir: PathBuf,
}

impl Scratch {
    fn new(test: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("granflow-bad-input-{test}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create the scratch directory");
        Scratch { dir }
    }

    /// The `--out` directory of a run; never created by the test.
    fn out(&self) -> PathBuf {
        self.dir.join("out")
    }

    fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let path = self.dir.join(name);
        std::fs::write(&path, bytes).expect("write a fixture");
        path
    }

    fn case(&self, case: &Value) -> PathBuf {
        self.write("case.json", serde_json::to_string_pretty(case).unwrap().as_bytes())
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn granflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_granflow")).args(args).output().expect("start the granflow binary")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn run_args<'a>(case: &'a str, out: &'a str) -> [&'a str; 8] {
    ["run", case, "--out", out, "--backend", "cpu", "--threads", "1"]
}

/// Runs `case` (with any fixtures already written to `s`) and expects a clean rejection:
/// non-zero status, no panic, no output directory. Returns stderr.
fn rejected_in(s: &Scratch, case: &Value) -> String {
    let case_path = s.case(case);
    let out = s.out();
    let o = granflow(&run_args(case_path.to_str().unwrap(), out.to_str().unwrap()));
    let (stdout, stderr) = (text(&o.stdout), text(&o.stderr));
    assert!(!o.status.success(), "granflow accepted a bad case.\nstdout:\n{stdout}\nstderr:\n{stderr}");
    assert_eq!(o.status.code(), Some(1), "expected exit status 1; stderr:\n{stderr}");
    assert!(!stderr.contains("panicked"), "granflow panicked:\n{stderr}");
    assert!(stderr.starts_with("error: "), "stderr should start with `error: `:\n{stderr}");
    assert!(!out.exists(), "the output directory {} was created for a rejected case; stderr:\n{stderr}", out.display());
    stderr
}

/// The message names `location` (field path or file), says `problem`, and gives `fix`.
fn assert_message(stderr: &str, location: &str, problem: &str, fix: &str) {
    for (what, part) in [("location", location), ("problem", problem), ("fix hint", fix)] {
        assert!(stderr.contains(part), "the error message lacks the {what} {part:?}:\n{stderr}");
    }
}

/// One mutated case in its own scratch directory, rejected with the given message parts.
fn expect_rejected(test: &str, case: Value, location: &str, problem: &str, fix: &str) {
    let s = Scratch::new(test);
    let stderr = rejected_in(&s, &case);
    assert_message(&stderr, location, problem, fix);
}

/// `granflow check` on a case in `s`: must succeed; returns stdout.
fn accepted_in(s: &Scratch, case: &Value) -> String {
    let case_path = s.case(case);
    let o = granflow(&["check", case_path.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "granflow check rejected a valid case:\nstdout:\n{}\nstderr:\n{}",
        text(&o.stdout),
        text(&o.stderr)
    );
    text(&o.stdout)
}

fn expect_accepted(test: &str, case: Value) -> String {
    let s = Scratch::new(test);
    accepted_in(&s, &case)
}

/// Sets the value at a JSON pointer, creating the last key if needed.
fn set(case: &mut Value, pointer: &str, value: Value) {
    let (parent, key) = pointer.rsplit_once('/').expect("a JSON pointer");
    let parent = case.pointer_mut(parent).unwrap_or_else(|| panic!("no {parent} in the case"));
    match parent {
        Value::Object(map) => {
            map.insert(key.to_string(), value);
        }
        Value::Array(items) => items[key.parse::<usize>().unwrap()] = value,
        _ => panic!("{pointer}: the parent is neither an object nor an array"),
    }
}

fn with(mut case: Value, pointer: &str, value: Value) -> Value {
    set(&mut case, pointer, value);
    case
}

fn without(mut case: Value, pointer: &str) -> Value {
    let (parent, key) = pointer.rsplit_once('/').unwrap();
    let removed = case.pointer_mut(parent).and_then(Value::as_object_mut).and_then(|m| m.remove(key));
    assert!(removed.is_some(), "{pointer} is not in the case");
    case
}

/// The number written right after `prefix` in `text` ("use at most 1.607e-4 s" → 1.607e-4).
fn number_after(text: &str, prefix: &str) -> f64 {
    let at = text.find(prefix).unwrap_or_else(|| panic!("{prefix:?} is not in:\n{text}"));
    let rest = &text[at + prefix.len()..];
    let token: String = rest
        .trim_start()
        .chars()
        .take_while(|c| c.is_ascii_digit() || matches!(c, '.' | 'e' | 'E' | '-' | '+'))
        .collect();
    token.trim_end_matches('.').parse().unwrap_or_else(|_| panic!("no number after {prefix:?} in:\n{text}"))
}

const GLASS_DENSITY: f64 = 2500.0;
const GLASS_STIFFNESS: f64 = 1e4;
const DIAMETER: f64 = 0.01;

/// The valid base: a 0.1 m box, glass beads (linear contacts) in a lattice fill, a steel floor.
fn base_case() -> Value {
    json!({
        "name": "bad input base",
        "domain": { "min": [0.0, 0.0, 0.0], "max": [0.1, 0.1, 0.1] },
        "time": { "end_time": 0.002, "output_interval": 0.001 },
        "materials": {
            "glass": {
                "density": GLASS_DENSITY,
                "normal_model": { "type": "linear", "stiffness": GLASS_STIFFNESS },
                "restitution": 0.5,
                "friction": 0.3
            }
        },
        "wall_materials": {
            "steel": {
                "normal_model": { "type": "linear", "stiffness": GLASS_STIFFNESS },
                "restitution": 0.5,
                "friction": 0.3
            }
        },
        "particle_sets": [{
            "name": "beads",
            "material": "glass",
            "size": { "type": "constant", "diameter": DIAMETER },
            "fill": { "min": [0.03, 0.03, 0.03], "max": [0.07, 0.07, 0.07] }
        }],
        "walls": [{
            "name": "floor",
            "material": "steel",
            "shape": { "type": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0] }
        }]
    })
}

/// The base case with a second wall: an STL mesh named `file`.
fn with_stl_wall(case: Value, file: &str, scale: f64) -> Value {
    let mut case = case;
    case["walls"].as_array_mut().unwrap().push(json!({
        "name": "chute",
        "material": "steel",
        "shape": { "type": "stl", "file": file, "transform": { "scale": scale } }
    }));
    case
}

type Triangle = [[f32; 3]; 3];

/// A binary STL: 80-byte header, the announced triangle count, 50 bytes per triangle.
fn binary_stl(header: &[u8], announced: u32, triangles: &[Triangle]) -> Vec<u8> {
    let mut bytes = vec![0u8; 80];
    bytes[..header.len()].copy_from_slice(header);
    bytes.extend_from_slice(&announced.to_le_bytes());
    for tri in triangles {
        for _ in 0..3 {
            bytes.extend_from_slice(&0f32.to_le_bytes()); // the normal, which readers recompute
        }
        for v in tri {
            for x in v {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
        }
        bytes.extend_from_slice(&[0, 0]);
    }
    bytes
}

fn ascii_stl(first_line: &str, triangles: &[Triangle]) -> Vec<u8> {
    let mut s = format!("{first_line}\n");
    for tri in triangles {
        s.push_str("  facet normal 0 0 1\n    outer loop\n");
        for v in tri {
            s.push_str(&format!("      vertex {} {} {}\n", v[0], v[1], v[2]));
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s.push_str("endsolid plate\n");
    s.into_bytes()
}

/// Two triangles of the horizontal square [lo, hi]² at height z.
fn square(lo: f32, hi: f32, z: f32) -> [Triangle; 2] {
    [[[lo, lo, z], [hi, lo, z], [hi, hi, z]], [[lo, lo, z], [hi, hi, z], [lo, hi, z]]]
}

// ---------------------------------------------------------------------------------------------
// The base case itself
// ---------------------------------------------------------------------------------------------

/// Every other test relies on the base case being valid: it must check and run.
#[test]
fn base_case_checks_and_runs() {
    let s = Scratch::new("base_case_checks_and_runs");
    let stdout = accepted_in(&s, &base_case());
    assert!(stdout.contains("is valid\nname             bad input base\n"), "{stdout}");
    let case_path = s.case(&base_case());
    let out = s.out();
    let o = granflow(&run_args(case_path.to_str().unwrap(), out.to_str().unwrap()));
    assert!(o.status.success(), "the base case failed to run:\n{}", text(&o.stderr));
    assert!(out.join("checkpoint.bin").exists());
    assert!(out.join("timeseries.csv").exists());
    let log = std::fs::read_to_string(out.join("log.txt")).unwrap();
    assert!(log.contains("\nname: bad input base\n"), "{log}");
}

/// A particle whose velocity turns non-finite stops the step with its id, where it is, what it
/// touched, and a time step from the critical time: the `auto` step, 1/50 of it, already is, so
/// half of it. Its centre, non-finite after the drift, fails every test of the domain's faces:
/// it must not be taken for outflow (it once was, and vanished without a word).
#[test]
fn non_finite_state_is_diagnosed() {
    use granflow::stepper::Stepper;
    let s = Scratch::new("non_finite_state_is_diagnosed");
    let world = std::sync::Arc::new(granflow::world::load(&s.case(&base_case())).unwrap());
    let mut stepper = granflow::cpu::CpuStepper::new(world.clone(), granflow::cpu::initial_state(&world), 1);
    let id = {
        let particles = &mut stepper.state_mut().particles;
        particles.velocity[3].x = f32::NAN;
        particles.id[3]
    };
    let stop = stepper.step(&mut granflow::record::Totals::default()).unwrap_err();
    assert_eq!(stop.particle_id, id);
    let expected = format!(
        "particle {id} (its position non-finite too) has a non-finite position or velocity; it touched nothing"
    );
    assert_eq!(stop.what, expected);
    let critical = world.timing.critical_time;
    assert!((critical / world.timing.dt - 50.0).abs() < 1e-6, "the auto step is 1/50 of the critical time");
    let advice = format!("is 1/50.0 of the critical time {critical:.3e} s");
    let dt = format!("try dt = {:.3e} s", 0.5 * world.params.dt as f64);
    assert!(stop.advice.contains(&advice) && stop.advice.contains(&dt), "{}", stop.advice);
}

/// A case too large for a device's storage bindings is refused before anything is uploaded, with
/// the buffer and the size it needs: each of the largest buffers in turn, at one byte too few.
#[test]
fn gpu_refuses_buffers_beyond_its_bindings() {
    use granflow::gpu::stepper::{largest_buffers, too_large_for};
    let s = Scratch::new("gpu_refuses_buffers_beyond_its_bindings");
    let world = granflow::world::load(&s.case(&base_case())).unwrap();
    let buffers = largest_buffers(&world, 1000);
    let contact_rows = 1000 * world.contact_slots() as u64 * 32;
    assert_eq!(buffers[0], ("one contact-history buffer", contact_rows));
    assert_eq!(too_large_for(&world, 1000, 1 << 40, "big"), None);
    let why = too_large_for(&world, 1000, contact_rows - 1, "small").unwrap();
    let needed = format!(
        "1000 particles need {:.1} MiB for one contact-history buffer but small binds",
        contact_rows as f64 / 1048576.0
    );
    assert!(why.starts_with(&needed), "{why}");
    // With room for one particle the per-particle rows are small: the cell offsets are (cells + 2)
    // × 4 bytes, the walls binned to the same cells one offset a cell and one entry a primitive
    // in a cell with its surface about the cell (4 bytes and a `CellSurface`), the impact log its events. At one
    // byte below the largest, that one is refused.
    let offsets = (world.grid.num_cells() as u64 + 2) * 4;
    let cells = &world.walls.wall_cells;
    let walls_binned = cells.offsets.len() as u64 * 4
        + cells.items.len() as u64 * (4 + size_of::<granflow::layout::CellSurface>() as u64);
    let one = largest_buffers(&world, 1);
    assert_eq!(one[2], ("the binning grid's cell offsets", offsets));
    assert_eq!(one[3], ("the walls binned to cells", walls_binned));
    assert_eq!(one[4], ("the impact log", world.case.numerics.gpu_impact_log as u64 * 64));
    let (what, largest) = one.into_iter().max_by_key(|&(_, bytes)| bytes).unwrap();
    let why = too_large_for(&world, 1, largest - 1, "small").unwrap();
    assert!(why.contains(&format!("for {what} but small binds")), "{why}");
    assert_eq!(too_large_for(&world, 1, largest, "small"), None);
}

/// `granflow check` gives each particle set's contact duration at 1 m/s; without damping (e = 1)
/// it is π sqrt(m*/k) for the linear model and 2.94328 δ_max/v0 with
/// δ_max = (15 m* v0² / (16 E* sqrt(R*)))^(2/5) for Hertz (two equal spheres: m* = m/2, R* = r/2,
/// E* = E / (2 (1 - ν²))). Printed to 5 significant digits: within 1e-4.
#[test]
fn check_gives_the_contact_duration() {
    let duration = |stdout: &str| -> f64 {
        let line = stdout.lines().find(|l| l.starts_with("contact `beads`")).unwrap_or_else(|| panic!("{stdout}"));
        let after = line.split("touch for ").nth(1).unwrap();
        after.split(' ').next().unwrap().parse().unwrap()
    };
    let r = 0.5 * DIAMETER;
    let m_eff = 0.5 * GLASS_DENSITY * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let linear =
        expect_accepted("check_linear_duration", with(base_case(), "/materials/glass/restitution", json!(1.0)));
    let expected = std::f64::consts::PI * (m_eff / GLASS_STIFFNESS).sqrt();
    assert!((duration(&linear) / expected - 1.0).abs() < 1e-4, "{linear}\nexpected {expected:.5e} s");
    let (youngs, poisson) = (1e7, 0.3);
    let mut hertz = with(base_case(), "/materials/glass/restitution", json!(1.0));
    let model = json!({"type": "hertz", "youngs_modulus": youngs, "poisson_ratio": poisson});
    set(&mut hertz, "/materials/glass/normal_model", model.clone());
    set(&mut hertz, "/wall_materials/steel/normal_model", model);
    let hertz = expect_accepted("check_hertz_duration", hertz);
    let e_star = youngs / (2.0 * (1.0 - poisson * poisson));
    let peak = (15.0 * m_eff / (16.0 * e_star * (0.5 * r).sqrt())).powf(0.4);
    let expected = 2.9432751843247047 * peak;
    assert!((duration(&hertz) / expected - 1.0).abs() < 1e-4, "{hertz}\nexpected {expected:.5e} s");
}

/// `granflow check` lists every resolved pair, particle-particle and particle-wall, and warns where
/// the smallest spheres meeting at 1 m/s would overlap beyond the 5 % at which a run stops. Without
/// damping (e = 1) the linear model's peak overlap is v sqrt(m*/k): a stiffness giving two spheres
/// (m* = m/2) 4 % of the radius gives a sphere on a wall (m* = m) 4 √2 = 5.66 %, warned about there
/// only.
#[test]
fn check_lists_pairs_and_warns_of_deep_overlaps() {
    let r = 0.5 * DIAMETER;
    let mass = GLASS_DENSITY * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let stiffness = 0.5 * mass / (0.04 * r).powi(2);
    let mut case = base_case();
    for material in ["/materials/glass", "/wall_materials/steel"] {
        set(&mut case, &format!("{material}/restitution"), json!(1.0));
        set(&mut case, &format!("{material}/normal_model/stiffness"), json!(stiffness));
    }
    let stdout = expect_accepted("check_lists_pairs", case);
    assert!(stdout.contains("pair glass-glass: k_n = "), "{stdout}");
    assert!(stdout.contains("pair glass-steel (wall): k_n = "), "{stdout}");
    assert!(stdout.contains("peak overlap 4.00 % of the radius"), "{stdout}");
    assert!(!stdout.contains("meeting each other at 1 m/s overlap"), "{stdout}");
    assert!(
        stdout.contains("warning: `beads`: the smallest spheres on wall material `steel` at 1 m/s overlap 5.66 % of their radius, beyond the 5 %"),
        "{stdout}"
    );
}

/// `check` prints what overlaps resolve (a unit in the last place of the centre-to-contact
/// distance: 2r between two of the smallest spheres, r against a wall; for r = 5 mm, 2^-30 m
/// and 2^-31 m) and warns when the smallest spheres resting under their weight overlap less, m g /
/// k_n for the linear model: at 0.9 of the pair's resolution on each other only (against a wall
/// that is 1.8 of its resolution), at 0.9 of the wall's on both, at 1.1 of the pair's on neither.
#[test]
fn check_warns_where_positions_cannot_resolve_resting_overlaps() {
    let r = 0.5 * DIAMETER;
    let weight = GLASS_DENSITY * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3) * 9.81;
    let ulp = |d: f64| (d as f32).next_up() as f64 - (d as f32) as f64;
    let (pair, wall) = (ulp(2.0 * r), ulp(r));
    assert_eq!((pair, wall), (2f64.powi(-30), 2f64.powi(-31)));
    let with_overlap = |overlap: f64| {
        let mut case = base_case();
        for material in ["/materials/glass", "/wall_materials/steel"] {
            set(&mut case, &format!("{material}/normal_model/stiffness"), json!(weight / overlap));
        }
        case
    };
    let stdout = expect_accepted("resting_overlap_unresolved_pair", with_overlap(0.9 * pair));
    assert!(
        stdout.contains(
            "positions        f32 centres with their rounding carried (compensated drift): overlaps resolve \
             9.313e-10 m between two of the smallest spheres, 4.657e-10 m against a wall"
        ),
        "{stdout}"
    );
    assert!(
        stdout.contains(
            "warning: `beads`: the smallest spheres resting under their weight overlap 8.38e-10 m on each other \
             (resolved: 9.31e-10 m), less than f32 resolves at their size"
        ),
        "{stdout}"
    );
    let stdout = expect_accepted("resting_overlap_unresolved_both", with_overlap(0.9 * wall));
    assert!(
        stdout.contains(
            "overlap 4.19e-10 m on each other (resolved: 9.31e-10 m), 4.19e-10 m on wall material `steel` \
             (resolved: 4.66e-10 m), less than"
        ),
        "{stdout}"
    );
    let stdout = expect_accepted("resting_overlap_resolved", with_overlap(1.1 * pair));
    assert!(!stdout.contains("resting under their weight"), "{stdout}");
}

// ---------------------------------------------------------------------------------------------
// Schema errors (parsing)
// ---------------------------------------------------------------------------------------------

#[test]
fn unknown_top_level_field() {
    let mut case = base_case();
    let walls = case.as_object_mut().unwrap().remove("walls").unwrap();
    set(&mut case, "/wall", walls);
    expect_rejected("unknown_top_level_field", case, "field `wall`", "unknown field", "did you mean `walls`?");
}

#[test]
fn unknown_nested_field() {
    expect_rejected(
        "unknown_nested_field",
        with(base_case(), "/materials/glass/restitutoin", json!(0.5)),
        "field `materials.glass.restitutoin`",
        "unknown field",
        "did you mean `restitution`?",
    );
    // Inside an internally tagged enum (`size` has a `type`).
    expect_rejected(
        "unknown_nested_field_tagged",
        with(base_case(), "/particle_sets/0/size/radius", json!(0.005)),
        "field `particle_sets[0].size.radius`",
        "unknown field (the fields here are `diameter`)",
        "remove it or correct its name",
    );
}

#[test]
fn unknown_field_deep_in_a_tagged_enum_names_its_path_and_line() {
    // Serde reports these at the tagged enum (`size`, `shape`) and at its closing brace; the
    // message must name the entry and the line of the key itself.
    let sizes = json!({"type": "discrete", "sizes": [
        {"diameter": DIAMETER, "mass_fraction": 0.5}, {"diameter": 1.2 * DIAMETER, "massfraction": 0.5}]});
    let stl_transform =
        with(with_stl_wall(base_case(), "chute.stl", 1.0), "/walls/1/shape/transform/scal", json!(0.001));
    for (test, case, field, key, fix) in [
        (
            "deep_size",
            with(base_case(), "/particle_sets/0/size", sizes),
            "particle_sets[0].size.sizes[1].massfraction",
            "massfraction",
            "did you mean `mass_fraction`?",
        ),
        ("deep_shape", stl_transform, "walls[1].shape.transform.scal", "scal", "did you mean `scale`?"),
    ] {
        let s = Scratch::new(&format!("unknown_field_{test}"));
        let stderr = rejected_in(&s, &case);
        let written = std::fs::read_to_string(s.dir.join("case.json")).unwrap();
        let line = written.lines().position(|l| l.contains(&format!("\"{key}\":"))).unwrap() + 1;
        assert_message(&stderr, &format!("field `{field}`"), "unknown field (the fields here are", fix);
        assert!(stderr.contains(&format!(") at line {line} column ")), "the key is on line {line}:\n{stderr}");
    }
}

#[test]
fn string_where_a_number_is_expected() {
    expect_rejected(
        "string_where_a_number_is_expected",
        with(base_case(), "/materials/glass/restitution", json!("0.5")),
        "field `materials.glass.restitution`",
        "has the wrong type: expected a number, got string \"0.5\"",
        "write the number without quotes: 0.5",
    );
    // Serde reports only the enclosing tagged enum here; the message must still name the field.
    expect_rejected(
        "string_where_a_number_is_expected_tagged",
        with(base_case(), "/particle_sets/0/size/diameter", json!("0.01")),
        "field `particle_sets[0].size.diameter`",
        "has the wrong type",
        "without quotes: 0.01",
    );
    expect_rejected(
        "string_where_a_number_is_expected_array",
        with(base_case(), "/walls/0/shape/point/1", json!("0")),
        "field `walls[0].shape.point[1]`",
        "has the wrong type",
        "without quotes: 0",
    );
}

#[test]
fn missing_required_field() {
    expect_rejected(
        "missing_required_field",
        without(base_case(), "/time/end_time"),
        "field `time.end_time`",
        "is missing",
        "add `end_time` to `time`",
    );
    expect_rejected(
        "missing_required_field_tagged",
        without(base_case(), "/materials/glass/normal_model/stiffness"),
        "field `materials.glass.normal_model.stiffness`",
        "is missing",
        "add `stiffness` to `materials.glass.normal_model`",
    );
}

/// A choice that is none of an enum's: named at the field that holds it, whether that is the tag
/// of a tagged enum (`type`) or a plain choice inside one (a cylinder's `contact`).
#[test]
fn unknown_choice_names_its_field() {
    expect_rejected(
        "unknown_choice_tag",
        with(base_case(), "/walls/0/shape/type", json!("cylindre")),
        "field `walls[0].shape.type`",
        "`cylindre` is not one of the choices",
        "did you mean `cylinder`?",
    );
    let cylinder = json!({
        "type": "cylinder", "axis_start": [0.0, 0.05, 0.05], "axis_end": [0.1, 0.05, 0.05],
        "radius": 0.02, "rpm": 10.0, "contact": "outer"
    });
    expect_rejected(
        "unknown_choice_inside_tagged",
        with(base_case(), "/walls/0/shape", cylinder),
        "field `walls[0].shape.contact`",
        "`outer` is not one of the choices",
        "`outside`",
    );
}

#[test]
fn invalid_json_names_the_line() {
    let s = Scratch::new("invalid_json_names_the_line");
    let case_path =
        s.write("case.json", b"{\n  \"name\": \"x\",\n  \"domain\": {\"min\": [0, 0, 0] \"max\": [1, 1, 1]}\n}\n");
    let o = granflow(&run_args(case_path.to_str().unwrap(), s.out().to_str().unwrap()));
    let stderr = text(&o.stderr);
    assert!(!o.status.success());
    assert!(!s.out().exists());
    assert_message(&stderr, "case.json", "is not valid JSON", "at line 3");
    assert!(stderr.contains("missing comma"), "{stderr}");
}

#[test]
fn time_step_neither_number_nor_auto() {
    expect_rejected(
        "time_step_neither_number_nor_auto",
        with(base_case(), "/time/time_step", json!("automatic")),
        "field `time.time_step`",
        "is neither a number of seconds nor \"auto\"",
        "or \"auto\"",
    );
}

// ---------------------------------------------------------------------------------------------
// Range checks
// ---------------------------------------------------------------------------------------------

#[test]
fn zero_or_negative_diameter() {
    let constant_fix = "a diameter must be a positive length in metres";
    let range_fix = "give a value > 0 in m";
    let cases = [
        (
            "constant_negative",
            json!({ "type": "constant", "diameter": -0.01 }),
            "size.diameter",
            "got -0.01",
            constant_fix,
        ),
        ("constant_zero", json!({ "type": "constant", "diameter": 0.0 }), "size.diameter", "got 0", constant_fix),
        ("uniform_min_zero", json!({ "type": "uniform", "min": 0.0, "max": 0.01 }), "size.min", "got 0", range_fix),
        (
            "uniform_min_negative",
            json!({ "type": "uniform", "min": -0.002, "max": 0.01 }),
            "size.min",
            "got -0.002",
            range_fix,
        ),
        (
            "discrete_negative",
            json!({ "type": "discrete", "sizes": [
                { "diameter": 0.01, "mass_fraction": 0.5 },
                { "diameter": -0.005, "mass_fraction": 0.5 }
            ] }),
            "size.sizes[1].diameter",
            "got -0.005",
            range_fix,
        ),
        (
            "discrete_zero",
            json!({ "type": "discrete", "sizes": [
                { "diameter": 0.0, "mass_fraction": 0.5 },
                { "diameter": 0.01, "mass_fraction": 0.5 }
            ] }),
            "size.sizes[0].diameter",
            "got 0",
            range_fix,
        ),
    ];
    for (name, size, field, got, fix) in cases {
        let s = Scratch::new(&format!("zero_or_negative_diameter_{name}"));
        let stderr = rejected_in(&s, &with(base_case(), "/particle_sets/0/size", size));
        assert_message(
            &stderr,
            &format!("field `particle_sets[0].{field}`"),
            &format!("must be positive and finite, {got}"),
            fix,
        );
    }
    // The same distributions with positive sizes are fine.
    expect_accepted(
        "zero_or_negative_diameter_control",
        with(base_case(), "/particle_sets/0/size", json!({ "type": "uniform", "min": 0.008, "max": 0.01 })),
    );
}

#[test]
fn restitution_outside_zero_one() {
    for (place, pointer, field) in [
        ("material", "/materials/glass/restitution", "materials.glass.restitution"),
        ("wall_material", "/wall_materials/steel/restitution", "wall_materials.steel.restitution"),
    ] {
        for e in [0.0, 1.5] {
            expect_rejected(
                &format!("restitution_{place}_{e}"),
                with(base_case(), pointer, json!(e)),
                &format!("field `{field}`"),
                &format!("restitution {e} is outside (0, 1]"),
                "give a coefficient of restitution with 0 < e <= 1",
            );
        }
    }
    for e in [0.0, 1.5] {
        expect_rejected(
            &format!("restitution_interaction_{e}"),
            with(base_case(), "/interactions", json!([{ "materials": ["glass", "steel"], "restitution": e }])),
            "field `interactions[0].restitution`",
            &format!("restitution {e} is outside (0, 1]"),
            "0 < e <= 1",
        );
    }
    // 1 itself is allowed: the interval is (0, 1].
    expect_accepted(
        "restitution_one_is_fine",
        with(base_case(), "/interactions", json!([{ "materials": ["glass", "steel"], "restitution": 1.0 }])),
    );
}

#[test]
fn negative_friction() {
    expect_rejected(
        "negative_friction_material",
        with(base_case(), "/materials/glass/friction", json!(-0.1)),
        "field `materials.glass.friction`",
        "must be zero or positive, got -0.1",
        "give a value >= 0",
    );
    expect_rejected(
        "negative_friction_interaction",
        with(base_case(), "/interactions", json!([{ "materials": ["glass", "glass"], "friction": -0.2 }])),
        "field `interactions[0].friction`",
        "must be zero or positive, got -0.2",
        "give a value >= 0",
    );
    expect_accepted("zero_friction_is_fine", with(base_case(), "/materials/glass/friction", json!(0.0)));
}

#[test]
fn moisture_fields_are_checked() {
    let wet = |m: Value| with(base_case(), "/materials/glass/moisture", m);
    expect_rejected(
        "moisture_without_water_content",
        wet(json!({ "contact_angle_deg": 10.0 })),
        "field `materials.glass.moisture.water_content_wt_pct`",
        "is missing",
        "give the water content in mass percent of the particle",
    );
    expect_rejected(
        "moisture_water_content_too_high",
        wet(json!({ "water_content_wt_pct": 60.0 })),
        "field `materials.glass.moisture.water_content_wt_pct`",
        "60 is outside 0..50 %",
        "give the water content in mass percent",
    );
    expect_rejected(
        "moisture_on_a_wall",
        with(base_case(), "/wall_materials/steel/moisture", json!({ "water_content_wt_pct": 5.0 })),
        "field `wall_materials.steel.moisture.water_content_wt_pct`",
        "is given for a wall material",
        "walls carry no liquid",
    );
    for (field, value) in
        [("surface_tension", json!(0.05)), ("viscosity", json!(1e-3)), ("bridge_force_law", json!("toroidal"))]
    {
        let mut moisture = json!({ "contact_angle_deg": 30.0 });
        moisture[field] = value;
        expect_rejected(
            &format!("liquid_{field}_on_a_wall"),
            with(base_case(), "/wall_materials/steel/moisture", moisture),
            &format!("field `wall_materials.steel.moisture.{field}`"),
            "is given for a wall material",
            "give it in the particle material's moisture",
        );
    }
    expect_accepted(
        "wall_wettability",
        with(
            base_case(),
            "/wall_materials/steel/moisture",
            json!({ "contact_angle_deg": 30.0, "asperity_height": 1e-5 }),
        ),
    );
    expect_rejected(
        "particle_contact_angle_not_wetting",
        wet(json!({ "water_content_wt_pct": 5.0, "contact_angle_deg": 95.0 })),
        "field `materials.glass.moisture.contact_angle_deg`",
        "95 is outside 0..90 degrees",
        "a wetting liquid has a contact angle below 90 degrees",
    );
    expect_rejected(
        "negative_asperity_height",
        wet(json!({ "water_content_wt_pct": 5.0, "asperity_height": -1e-5 })),
        "field `materials.glass.moisture.asperity_height`",
        "must be zero or positive",
        "give a value >= 0",
    );
    // Roughness as tall as the radius (DIAMETER / 2) is refused, just below it accepted: on the
    // particle material and on the wall material, which touches every set.
    let radius = 0.5 * DIAMETER;
    expect_rejected(
        "asperity_as_tall_as_the_particle",
        wet(json!({ "water_content_wt_pct": 5.0, "asperity_height": radius })),
        "field `materials.glass.moisture.asperity_height`",
        &format!("m is not below the radius of the smallest particle it touches, {radius} m"),
        "a small fraction of the radius",
    );
    expect_rejected(
        "wall_asperity_as_tall_as_the_particle",
        with(
            base_case(),
            "/wall_materials/steel/moisture",
            json!({ "contact_angle_deg": 30.0, "asperity_height": 10.0 }),
        ),
        "field `wall_materials.steel.moisture.asperity_height`",
        "10 m is not below the radius of the smallest particle it touches",
        "a small fraction of the radius",
    );
    expect_accepted(
        "asperity_below_the_radius",
        wet(json!({ "water_content_wt_pct": 5.0, "asperity_height": 0.99 * radius })),
    );
    // Two wet materials of one pair with different force laws.
    let mut case = wet(json!({ "water_content_wt_pct": 5.0, "bridge_force_law": "willett" }));
    let mut other = case["materials"]["glass"].clone();
    other["moisture"]["bridge_force_law"] = json!("toroidal");
    set(&mut case, "/materials/clay", other);
    expect_rejected(
        "bridge_laws_disagree",
        case,
        "materials `clay` and `glass`",
        "the two materials ask for different bridge_force_law values",
        "give both materials the same moisture.bridge_force_law",
    );
    // A non-wetted wall (90° or more) is valid: its pairs form no bridges.
    let mut case = wet(json!({ "water_content_wt_pct": 5.0 }));
    set(&mut case, "/wall_materials/steel/moisture", json!({ "contact_angle_deg": 120.0 }));
    expect_accepted("non_wetted_wall", case);
}

#[test]
fn poisson_ratio_out_of_range() {
    let hertz = |nu: f64| json!({ "type": "hertz", "youngs_modulus": 1e7, "poisson_ratio": nu });
    let hertz_case = |nu: f64| {
        let case = with(base_case(), "/materials/glass/normal_model", hertz(nu));
        with(case, "/wall_materials/steel/normal_model", hertz(0.3))
    };
    for nu in [0.5, 0.7, -1.0, -1.5] {
        expect_rejected(
            &format!("poisson_ratio_{nu}"),
            hertz_case(nu),
            "field `materials.glass.normal_model.poisson_ratio`",
            &format!("{nu} is outside (-1, 0.5)"),
            "give a Poisson ratio such as 0.25 or 0.3",
        );
    }
    expect_accepted("poisson_ratio_control", hertz_case(0.3));
}

#[test]
fn fixed_time_step_above_the_stability_limit() {
    let s = Scratch::new("fixed_time_step_above_the_stability_limit");
    let stderr = rejected_in(&s, &with(base_case(), "/time/time_step", json!(1e-3)));
    assert_message(&stderr, "field `time.time_step`", "is above the stability limit", "use at most");
    // The limit: 0.2 × the contact duration π sqrt(m*/k) of two beads (m* = m/2).
    let mass = GLASS_DENSITY * std::f64::consts::PI / 6.0 * DIAMETER.powi(3);
    let limit = 0.2 * std::f64::consts::PI * (0.5 * mass / GLASS_STIFFNESS).sqrt();
    let advised = number_after(&stderr, "use at most");
    // Rounded down to three significant digits: within 1 % below the limit, never above it.
    assert!(advised <= limit && advised > 0.99 * limit, "advised dt {advised:e} s, limit {limit:e} s:\n{stderr}");
    // The advice works.
    accepted_in(&s, &with(base_case(), "/time/time_step", json!(advised)));
}

#[test]
fn inflow_region_outside_the_domain() {
    let inflow = |max_z: f64| {
        json!([{
            "particle_set": "beads",
            "region": { "type": "box", "min": [0.02, 0.02, 0.08], "max": [0.08, 0.08, max_z] },
            "count_rate": 100.0,
            "stop": 0.001
        }])
    };
    expect_rejected(
        "inflow_region_outside_the_domain",
        with(base_case(), "/inflows", inflow(0.12)),
        "field `inflows[0].region`",
        "is not inside the domain",
        "move the box inside the domain or enlarge the domain",
    );
    expect_accepted("inflow_region_inside_the_domain", with(base_case(), "/inflows", inflow(0.1)));
}

#[test]
fn inflow_face_in_millimetres_or_outside_the_domain() {
    // A 40 mm square face at z = 50 mm, written in mm or in m.
    let face = |unit: f32, z: f32| -> Vec<Triangle> {
        let [a, b] = [0.03 / unit, 0.07 / unit];
        let z = z / unit;
        vec![[[a, a, z], [b, a, z], [b, b, z]], [[a, a, z], [b, b, z], [a, b, z]]]
    };
    let inflow = |scale: f64| {
        json!([{"particle_set": "beads", "region": {"type": "stl_face", "file": "face.stl", "transform": {"scale": scale}},
                "count_rate": 100.0, "stop": 0.001}])
    };
    let s = Scratch::new("inflow_face_in_millimetres");
    s.write("face.stl", &ascii_stl("solid face", &face(0.001, 0.05)));
    let stderr = rejected_in(&s, &with(base_case(), "/inflows", inflow(1.0)));
    assert_message(
        &stderr,
        "face.stl (inflows[0].region.file)",
        "it looks like millimetres",
        "set inflows[0].region.transform.scale to 0.001",
    );
    accepted_in(&s, &with(base_case(), "/inflows", inflow(0.001)));
    let s = Scratch::new("inflow_face_outside_the_domain");
    s.write("face.stl", &ascii_stl("solid face", &face(1.0, 0.15)));
    let stderr = rejected_in(&s, &with(base_case(), "/inflows", inflow(1.0)));
    assert_message(
        &stderr,
        "face.stl (inflows[0].region.file)",
        "the face, from (0.03, 0.03, 0.15) to (0.07, 0.07, 0.15) m, is not inside the domain, (0, 0, 0) to (0.1, 0.1, 0.1) m",
        "move the face with inflows[0].region.transform.translation",
    );
    // A face 2 mm below the domain's top whose normal (counter-clockwise seen from +z) points up:
    // the beads would start 3 mm above the domain, and used to be counted inserted and gone at
    // once. Reversed, it faces down and is accepted.
    let s = Scratch::new("inflow_face_facing_out_of_the_domain");
    let up = face(1.0, 0.098);
    s.write("face.stl", &ascii_stl("solid face", &up));
    let stderr = rejected_in(&s, &with(base_case(), "/inflows", inflow(1.0)));
    assert_message(
        &stderr,
        "face.stl (inflows[0].region.file)",
        "particles start one radius off the face along its normal (0.000, 0.000, 1.000)",
        "reverse the face's vertex order",
    );
    let down: Vec<Triangle> = up.iter().map(|&[a, b, c]| [a, c, b]).collect();
    s.write("face.stl", &ascii_stl("solid face", &down));
    accepted_in(&s, &with(base_case(), "/inflows", inflow(1.0)));
}

/// An STL exported in plant coordinates is rounded in the file (f32): at 10 km from its origin a
/// coordinate resolves 9.8e-4 m, 20 % of the beads' 5 mm radius. Brought into the domain by its
/// translation it loads, with a warning; the same mesh stored about its own origin gets none.
#[test]
fn an_stl_in_plant_coordinates_is_warned_about() {
    let square = |x0: f32| -> Vec<Triangle> {
        let [a, b] = [x0 + 0.03, x0 + 0.07];
        vec![[[a, 0.03, 0.02], [b, 0.03, 0.02], [b, 0.07, 0.02]], [[a, 0.03, 0.02], [b, 0.07, 0.02], [a, 0.07, 0.02]]]
    };
    let wall = |translation: f64| {
        let case = with_stl_wall(base_case(), "ledge.stl", 1.0);
        with(case, "/walls/1/shape/transform/translation", json!([translation, 0.0, 0.0]))
    };
    let s = Scratch::new("stl_in_plant_coordinates");
    s.write("ledge.stl", &ascii_stl("solid ledge", &square(10_000.0)));
    let stdout = accepted_in(&s, &wall(-10_000.0));
    assert!(
        stdout.contains(
            "ledge.stl: its vertices lie up to 10000.07 file units from the file's origin, where the f32 it stores \
             them in resolves 9.77e-4 m, 20 % of the smallest particle radius"
        ) && stdout.contains("place it with walls[1].shape.transform.translation"),
        "{stdout}"
    );
    s.write("ledge.stl", &ascii_stl("solid ledge", &square(0.0)));
    let stdout = accepted_in(&s, &wall(0.0));
    assert!(!stdout.contains("file's origin"), "{stdout}");
}

#[test]
fn grid_that_would_not_fit_in_memory() {
    let huge = |size: f64| {
        let case = with(base_case(), "/domain/max", json!([size, size, size]));
        with(case, "/particle_sets/0/size/diameter", json!(0.001))
    };
    let s = Scratch::new("grid_that_would_not_fit_in_memory");
    let stderr = rejected_in(&s, &huge(100.0));
    assert_message(
        &stderr,
        "field `domain`",
        "the binning grid would need 100000 x 100000 x 100000 = 1.000e15 cells",
        "shrink the domain to the region the particles can reach",
    );
    // How much memory: 1e15 cells × 8 bytes = 7.451e6 GiB (exponent notation from 1e6 GiB on).
    assert!(stderr.contains("7.451e6 GiB"), "{stderr}");
    assert!(stderr.contains("numerics.max_grid_memory"), "{stderr}");
    // A small limit is given in MiB or bytes, not as "0.0 GiB".
    let s = Scratch::new("grid_above_a_small_limit");
    let stderr = rejected_in(&s, &with(base_case(), "/numerics", json!({ "max_grid_memory": 100 })));
    assert!(stderr.contains("of memory, above numerics.max_grid_memory = 100 bytes"), "{stderr}");
    // A domain whose cell count overflows 64-bit integers is still reported with the true count.
    let s = Scratch::new("grid_that_would_not_fit_in_memory_overflow");
    let stderr = rejected_in(&s, &huge(3e6));
    assert_message(&stderr, "field `domain`", "= 2.700e28 cells", "raise numerics.max_grid_memory");
}

#[test]
fn interaction_naming_an_unknown_material() {
    expect_rejected(
        "interaction_unknown_second_material",
        with(base_case(), "/interactions", json!([{ "materials": ["glass", "rubber"], "restitution": 0.5 }])),
        "field `interactions[0].materials`",
        "`rubber` is neither a particle nor a wall material",
        "use a name from `materials` (`glass`) or `wall_materials` (`steel`)",
    );
    expect_rejected(
        "interaction_unknown_first_material",
        with(base_case(), "/interactions", json!([{ "materials": ["sand", "steel"], "restitution": 0.5 }])),
        "field `interactions[0].materials`",
        "`sand` is not a particle material",
        "the first name must be one of `materials`: `glass`",
    );
}

#[test]
fn wall_naming_an_unknown_wall_material() {
    expect_rejected(
        "wall_naming_an_unknown_wall_material",
        with(base_case(), "/walls/0/material", json!("glass")),
        "field `walls[0].material`",
        "`glass` is not defined in `wall_materials`",
        "use one of the names under `wall_materials`: `steel`",
    );
}

/// Values no unit slip explains, and names that would collide: refused before any step.
#[test]
fn implausible_values_and_clashing_names_are_refused() {
    expect_rejected(
        "stiffness_beyond_single_precision",
        with(base_case(), "/materials/glass/normal_model/stiffness", json!(1e155)),
        "field `materials.glass.normal_model.stiffness`",
        "1e155 is beyond single precision",
        "check its unit",
    );
    // dt = 0.02 × π sqrt(m*/k) = 1.6e-18 s: 1.25e15 steps to 2 ms.
    expect_rejected(
        "steps_beyond_reason",
        with(base_case(), "/materials/glass/normal_model/stiffness", json!(1e30)),
        "field `time.end_time`",
        "more than 1e10",
        "check the units of the stiffnesses",
    );
    expect_rejected(
        "end_before_one_step",
        with(base_case(), "/time/end_time", json!(1e-6)),
        "field `time.end_time`",
        "is shorter than one time step",
        "give a longer end_time",
    );
    expect_rejected(
        "output_every_fraction_of_a_step",
        with(base_case(), "/time/output_interval", json!(1e-6)),
        "field `time.output_interval`",
        "is shorter than the time step",
        "give an interval of at least",
    );
    let mut two_floors = base_case();
    let floor = two_floors["walls"][0].clone();
    two_floors["walls"].as_array_mut().unwrap().push(floor);
    expect_rejected(
        "two_walls_of_one_name",
        two_floors,
        "field `walls[1].name`",
        "`floor` is used twice",
        "give each wall its own name",
    );
    let glass = base_case()["wall_materials"]["steel"].clone();
    expect_rejected(
        "wall_material_named_as_a_particle_material",
        with(base_case(), "/wall_materials/glass", glass),
        "field `wall_materials.glass`",
        "`glass` is also the name of a particle material",
        "give the wall material a name of its own",
    );
    expect_rejected(
        "negative_wall_density",
        with(base_case(), "/wall_materials/steel/density", json!(-7800.0)),
        "field `wall_materials.steel.density`",
        "must be positive and finite, got -7800",
        "give a value > 0 in kg/m^3",
    );
    expect_rejected(
        "friction_beyond_single_precision",
        with(base_case(), "/materials/glass/friction", json!(1e300)),
        "field `materials.glass.friction`",
        "1e300 is beyond single precision (at most 3.4e38)",
        "check its unit",
    );
    expect_rejected(
        "gravity_beyond_single_precision",
        with(base_case(), "/time/gravity", json!([0.0, 0.0, -1e300])),
        "field `time.gravity`",
        "has a component beyond single precision: [0, 0, -1e300]",
        "give three finite numbers",
    );
    expect_rejected(
        "wall_without_a_name",
        with(base_case(), "/walls/0/name", json!("")),
        "field `walls[0].name`",
        "is empty",
        "give each wall its own name",
    );
    let mut alike = base_case();
    let mut belt = alike["walls"][0].clone();
    belt["name"] = json!("belt a");
    alike["walls"][0]["name"] = json!("belt_a");
    alike["walls"].as_array_mut().unwrap().push(belt);
    expect_rejected(
        "walls_named_alike",
        alike,
        "field `walls[1].name`",
        "`belt a` and `belt_a` are the same name in files and columns (`belt_a`)",
        "give each wall its own name",
    );
    expect_rejected(
        "particle_wider_than_the_domain",
        with(base_case(), "/particle_sets/0/size/diameter", json!(10.0)),
        "field `particle_sets[0].size`",
        "its largest diameter, 1.000e1 m, is wider than the domain",
        "check the unit of the sizes",
    );
    expect_rejected(
        "no_particles_allowed",
        with(base_case(), "/numerics", json!({ "max_particles": 0 })),
        "field `numerics.max_particles`",
        "is 0",
        "leave it out for the estimate",
    );
    expect_rejected(
        "not_an_object",
        json!([1, 2]),
        "case.json",
        "is valid JSON but not a JSON object",
        "a case file is one object",
    );
    expect_rejected(
        "quoted_nan",
        with(base_case(), "/time/gravity", json!([0.0, 0.0, "nan"])),
        "field `time.gravity[2]`",
        "has the wrong type: expected a number, got string \"nan\"",
        "give a finite number: JSON has no NaN or infinity",
    );
}

/// Particles must fit the boxes they are placed in, and a random fill cannot ask for more than
/// its box can hold (it would reserve memory for them all).
#[test]
fn boxes_too_small_for_their_particles() {
    expect_rejected(
        "fill_narrower_than_a_particle",
        with(base_case(), "/particle_sets/0/fill/max", json!([0.035, 0.07, 0.07])),
        "field `particle_sets[0].fill`",
        "is 5.000e-3 m wide, narrower than its largest particle (1.000e-2 m)",
        "make the box at least one largest diameter wide",
    );
    let inflow = json!([{ "particle_set": "beads", "mass_rate": 0.01,
                          "region": { "type": "box", "min": [0.01, 0.01, 0.08], "max": [0.015, 0.05, 0.09] } }]);
    expect_rejected(
        "inflow_narrower_than_a_particle",
        with(base_case(), "/inflows", inflow),
        "field `inflows[0].region`",
        "is 5.000e-3 m wide, narrower than its largest particle (1.000e-2 m)",
        "make the box at least one largest diameter wide",
    );
    // 0.04³ m³ at 74 % holds 90 spheres of 10 mm.
    let random = json!({ "min": [0.03, 0.03, 0.03], "max": [0.07, 0.07, 0.07], "arrangement": "random", "count": 1_000_000_000_000u64 });
    expect_rejected(
        "random_fill_beyond_the_densest_packing",
        with(base_case(), "/particle_sets/0/fill", random),
        "field `particle_sets[0].fill.count`",
        "asks for 1000000000000 particles; the box holds at most 90 of them",
        "lower the count",
    );
    // Accepted, but said: a fill that places nothing, an inflow that starts after the end.
    let stdout = expect_accepted("fill_of_no_particle", with(base_case(), "/particle_sets/0/fill/count", json!(0)));
    assert!(stdout.contains("particle set `beads`: the fill places no particle"), "{stdout}");
    let late = json!([{ "particle_set": "beads", "mass_rate": 0.01, "start": 1.0, "stop": 2.0,
                        "region": { "type": "box", "min": [0.01, 0.01, 0.08], "max": [0.05, 0.05, 0.095] } }]);
    let stdout = expect_accepted("inflow_after_the_end", with(base_case(), "/inflows", late));
    assert!(
        stdout.contains("inflows[0] starts at t = 1 s, not before time.end_time = 0.002 s: it inserts nothing"),
        "{stdout}"
    );
    // An inflow asking for more in one insertion than its box holds: the box of 0.04 × 0.04 ×
    // 0.015 m holds at most π/√18 × 2.4e-5 m³ / (4/3 π (5 mm)³) = 33.9 spheres; an insertion every
    // 10 steps of 1e-6 s asks for rate × 1e-5 s of them.
    let inflow = |rate: f64| {
        let feed = json!([{ "particle_set": "beads", "count_rate": rate, "start": 0.0, "stop": 0.002,
                            "region": { "type": "box", "min": [0.01, 0.01, 0.08], "max": [0.05, 0.05, 0.095] } }]);
        let case = with(with(base_case(), "/inflows", feed), "/time/time_step", json!(1e-6));
        with(case, "/numerics", json!({ "insert_interval": 10 }))
    };
    let stdout = expect_accepted("inflow_beyond_its_region", inflow(3.4e6));
    assert!(
        stdout.contains(
            "inflows[0] asks for 34 particles an insertion (every 10 steps), more than its region holds at \
                         once even packed as densely as spheres go (33)"
        ),
        "{stdout}"
    );
    let stdout = expect_accepted("inflow_within_its_region", inflow(3.3e6));
    assert!(!stdout.contains("asks for"), "{stdout}");
}

#[test]
fn a_density_in_grams_per_cubic_centimetre_is_warned_about() {
    let stdout = expect_accepted("density_g_cm3", with(base_case(), "/materials/glass/density", json!(2.5)));
    assert!(
        stdout.contains(
            "materials.glass.density = 2.5 kg/m³ is lighter than any solid particle (expanded polystyrene beads are \
             about 15): densities are in kg/m³, so 2.5 g/cm³ is 2500 kg/m³"
        ),
        "{stdout}"
    );
    // Expanded polystyrene itself is no slip.
    let stdout = expect_accepted("density_eps", with(base_case(), "/materials/glass/density", json!(15.0)));
    assert!(!stdout.contains("lighter than any solid"), "{stdout}");
}

/// A run whose stepper cannot be made (here: the GPU's, refused for the loop budget on llvmpipe,
/// or for want of an adapter) stops before it writes anything.
#[test]
fn a_refused_stepper_writes_nothing() {
    let s = Scratch::new("a_refused_stepper_writes_nothing");
    let case = with(base_case(), "/particle_sets/0/size", json!({ "type": "uniform", "min": 0.0002, "max": 0.01 }));
    let case_path = s.case(&case);
    let out = s.out();
    let o = granflow(&["run", case_path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--backend", "gpu"]);
    let stderr = text(&o.stderr);
    assert!(!o.status.success(), "{stderr}");
    assert!(stderr.contains("loop passes") || stderr.contains("no GPU adapter found"), "{stderr}");
    assert!(!out.exists(), "{} was created for a run that could not start:\n{stderr}", out.display());
}

/// `--until` and `--threads` are checked by the command line.
#[test]
fn command_line_limits() {
    let s = Scratch::new("command_line_limits");
    let case_path = s.case(&base_case());
    let out = s.out();
    for (flag, value, problem) in [
        ("--until", "-1", "`-1` is not a simulated time: give seconds >= 0"),
        ("--until", "NaN", "`NaN` is not a simulated time"),
        ("--threads", "100000", "give a thread count from 1 to 1024"),
    ] {
        let o = granflow(&["run", case_path.to_str().unwrap(), "--out", out.to_str().unwrap(), flag, value]);
        let stderr = text(&o.stderr);
        assert!(!o.status.success() && stderr.contains(problem), "{flag} {value}:\n{stderr}");
        assert!(!out.exists(), "{flag} {value} created {}", out.display());
    }
    // --out naming a file.
    std::fs::write(&out, "a file").unwrap();
    let o = granflow(&["run", case_path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--backend", "cpu"]);
    let stderr = text(&o.stderr);
    assert!(!o.status.success() && stderr.contains("cannot create the output directory there"), "{stderr}");
    assert!(stderr.contains(&format!("--out {}", out.display())), "{stderr}");
    // --out naming a directory of other files: nothing of the user's is overwritten.
    std::fs::remove_file(&out).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("log.txt"), "the user's own notes").unwrap();
    let o = granflow(&["run", case_path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--backend", "cpu"]);
    let stderr = text(&o.stderr);
    assert!(!o.status.success() && stderr.contains("the directory holds files but no granflow run"), "{stderr}");
    assert_eq!(std::fs::read_to_string(out.join("log.txt")).unwrap(), "the user's own notes");
    std::fs::remove_dir_all(&out).unwrap();
    // A damaged run record.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("run.json"), "{").unwrap();
    let o = granflow(&["run", "--resume", out.to_str().unwrap()]);
    let stderr = text(&o.stderr);
    assert!(
        !o.status.success() && stderr.contains("run.json is damaged (start the case again with --overwrite)"),
        "{stderr}"
    );
}

#[test]
fn plane_orientation_fields() {
    expect_rejected(
        "length_direction_of_an_infinite_plane",
        with(base_case(), "/walls/0/shape/length_direction", json!([1.0, 0.0, 0.0])),
        "field `walls[0].shape.length_direction`",
        "is given for an infinite plane (no `size`)",
        "give `size` as well, or leave it out",
    );
    let mut bounded = with(base_case(), "/walls/0/shape/size", json!([0.1, 0.1]));
    set(&mut bounded, "/walls/0/shape/length_direction", json!([0.0, 0.0, 1.0]));
    expect_rejected(
        "length_direction_along_the_normal",
        bounded.clone(),
        "field `walls[0].shape.length_direction`",
        "is parallel to the normal",
        "give a direction in the plane",
    );
    set(&mut bounded, "/walls/0/shape/length_direction", json!([0.0, 0.0, 0.0]));
    expect_rejected(
        "length_direction_zero",
        bounded.clone(),
        "field `walls[0].shape.length_direction`",
        "is the zero vector",
        "give a direction in the plane",
    );
    set(&mut bounded, "/walls/0/shape/length_direction", json!([1.0, 0.0, 0.0]));
    expect_accepted("bounded_plane_with_a_length_direction", bounded);
}

// ---------------------------------------------------------------------------------------------
// STL files
// ---------------------------------------------------------------------------------------------

#[test]
fn missing_stl_file() {
    expect_rejected(
        "missing_stl_file",
        with_stl_wall(base_case(), "no_such_chute.stl", 1.0),
        "no_such_chute.stl (walls[1].shape.file)",
        "cannot read the STL file",
        "check the path; it is relative to the case file",
    );
}

#[test]
fn truncated_binary_stl() {
    let s = Scratch::new("truncated_binary_stl");
    let [a, b] = square(0.01, 0.09, 0.01);
    s.write("chute.stl", &binary_stl(b"chute", 10, &[a, b]));
    let stderr = rejected_in(&s, &with_stl_wall(base_case(), "chute.stl", 1.0));
    assert_message(
        &stderr,
        "chute.stl (walls[1].shape.file)",
        "is truncated: its header announces 10 triangles (584 bytes) but the file has 184 bytes",
        "export the mesh again",
    );
}

#[test]
fn truncated_ascii_stl() {
    // Cut in the middle of the second triangle's last vertex, as an interrupted copy leaves it.
    let s = Scratch::new("truncated_ascii_stl");
    let [a, b] = square(0.01, 0.09, 0.01);
    let whole = String::from_utf8(ascii_stl("solid chute", &[a, b])).unwrap();
    let last_vertex = whole.rfind("vertex").unwrap();
    s.write("chute.stl", &whole.as_bytes()[..last_vertex + "vertex 0.0".len()]);
    let stderr = rejected_in(&s, &with_stl_wall(base_case(), "chute.stl", 1.0));
    assert_message(&stderr, "chute.stl (walls[1].shape.file)", "triangle 1 cannot be read", "export the mesh again");
}

#[test]
fn text_that_is_no_stl() {
    // An ASCII STL without facets, and a text file of another kind, long enough to pass for a
    // binary header: read as binary they used to "announce" 1.7e9 triangles.
    for (name, text) in [
        ("empty_ascii_stl", format!("solid {}\nendsolid chute\n", "chute ".repeat(20))),
        ("text_file_as_stl", "this is a readme, not a mesh; ".repeat(10)),
        ("zero_byte_stl", String::new()),
    ] {
        let s = Scratch::new(name);
        s.write("chute.stl", text.as_bytes());
        let stderr = rejected_in(&s, &with_stl_wall(base_case(), "chute.stl", 1.0));
        assert_message(
            &stderr,
            "chute.stl (walls[1].shape.file)",
            if text.is_empty() { "is empty (0 bytes)" } else { "is a text file without a single `facet`" },
            "export the mesh again",
        );
    }
    // A mesh moved out of the domain is accepted, with a warning.
    let s = Scratch::new("stl_outside_the_domain");
    let [a, b] = square(0.01, 0.09, 0.01);
    s.write("chute.stl", &binary_stl(b"chute", 2, &[a, b]));
    let case = with(
        with_stl_wall(base_case(), "chute.stl", 1.0),
        "/walls/1/shape/transform/translation",
        json!([1000.0, 0.0, 0.0]),
    );
    let stdout = accepted_in(&s, &case);
    assert!(stdout.contains("walls[1] (`chute`) lies entirely outside the domain, from (1000"), "{stdout}");
}

#[test]
fn stl_with_a_nan_coordinate() {
    let [a, mut b] = square(0.01, 0.09, 0.01);
    b[2][1] = f32::NAN;
    let s = Scratch::new("stl_with_a_nan_coordinate");
    s.write("chute.stl", &binary_stl(b"chute", 2, &[a, b]));
    let stderr = rejected_in(&s, &with_stl_wall(base_case(), "chute.stl", 1.0));
    assert_message(
        &stderr,
        "chute.stl (walls[1].shape.file)",
        "triangle 1 has a NaN or infinite coordinate",
        "repair the mesh",
    );
    // The same in an ASCII file.
    let s = Scratch::new("stl_with_a_nan_coordinate_ascii");
    s.write("chute.stl", &ascii_stl("solid chute", &[b, a]));
    let stderr = rejected_in(&s, &with_stl_wall(base_case(), "chute.stl", 1.0));
    assert_message(
        &stderr,
        "chute.stl (walls[1].shape.file)",
        "triangle 0 cannot be read: expected finite f32, got NaN",
        "repair the mesh",
    );
}

#[test]
fn degenerate_stl_triangles_are_skipped_with_a_warning() {
    let [a, b] = square(0.01, 0.09, 0.01);
    let p = [0.02f32, 0.02, 0.01];
    let q = [0.06f32, 0.04, 0.01];
    let degenerate = [
        [p, p, q],                 // a repeated vertex
        [p, q, [0.1, 0.06, 0.01]], // collinear
        [p, p, p],                 // a point
    ];
    let s = Scratch::new("degenerate_stl_triangles_are_skipped_with_a_warning");
    s.write("chute.stl", &binary_stl(b"chute", 5, &[a, degenerate[0], b, degenerate[1], degenerate[2]]));
    let stdout = accepted_in(&s, &with_stl_wall(base_case(), "chute.stl", 1.0));
    assert!(
        stdout.contains("chute.stl: skipped 3 degenerate (zero-area) triangles of 5"),
        "no warning about the skipped triangles:\n{stdout}"
    );
    assert!(stdout.contains("warning: "), "{stdout}");
    // The floor plane and the two good triangles.
    assert!(stdout.contains("wall primitives  3 (1 planes or cylinders)"), "{stdout}");
}

#[test]
fn stl_in_millimetres_suggests_scale() {
    // A 100 × 100 mm plate written in mm numbers, read with scale 1 into a 0.1 m domain.
    let [a, b] = square(0.0, 100.0, 10.0);
    let s = Scratch::new("stl_in_millimetres_suggests_scale");
    s.write("plate_mm.stl", &ascii_stl("solid plate", &[a, b]));
    let stderr = rejected_in(&s, &with_stl_wall(base_case(), "plate_mm.stl", 1.0));
    assert_message(
        &stderr,
        "plate_mm.stl (walls[1].shape.file)",
        "it looks like millimetres",
        "set walls[1].shape.transform.scale to 0.001",
    );
    // With the suggested scale it loads.
    accepted_in(&s, &with_stl_wall(base_case(), "plate_mm.stl", 0.001));
}

/// Many CAD tools write binary STL whose 80-byte header starts with "solid"; and some ASCII files
/// start with a bare "solid" line. Both must load.
#[test]
fn stl_headers_that_fool_format_detection() {
    let [a, b] = square(0.01, 0.09, 0.01);
    let s = Scratch::new("stl_headers_that_fool_format_detection");
    s.write("binary.stl", &binary_stl(b"solid chute exported by CAD", 2, &[a, b]));
    let stdout = accepted_in(&s, &with_stl_wall(base_case(), "binary.stl", 1.0));
    assert!(stdout.contains("wall primitives  3"), "{stdout}");
    s.write("ascii.stl", &ascii_stl("solid", &[a, b]));
    let stdout = accepted_in(&s, &with_stl_wall(base_case(), "ascii.stl", 1.0));
    assert!(stdout.contains("wall primitives  3"), "{stdout}");
}

// ---------------------------------------------------------------------------------------------
// Blow-up during a run
// ---------------------------------------------------------------------------------------------

/// Beads dropped onto the floor with k = 5 N/m: gravity alone presses them in by half a radius.
fn soft_case(checkpoint_interval: f64) -> Value {
    let mut case = base_case();
    set(&mut case, "/materials/glass/normal_model/stiffness", json!(5.0));
    set(&mut case, "/wall_materials/steel/normal_model/stiffness", json!(5.0));
    set(
        &mut case,
        "/time",
        json!({ "end_time": 0.5, "output_interval": 0.01, "checkpoint_interval": checkpoint_interval }),
    );
    case
}

/// Runs a case expected to blow up; returns stderr and the blow-up time.
fn blow_up(s: &Scratch, case: &Value) -> (String, f64) {
    let case_path = s.case(case);
    let out = s.out();
    let o = granflow(&run_args(case_path.to_str().unwrap(), out.to_str().unwrap()));
    let stderr = text(&o.stderr);
    assert!(!o.status.success(), "the soft case did not fail:\n{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains("the simulation blew up at t = "), "{stderr}");
    // Which particle, by how much, and what to change.
    let particle = number_after(&stderr, ": particle ");
    assert!(particle >= 0.0 && particle.fract() == 0.0, "{stderr}");
    assert!(stderr.contains("overlaps wall `floor`"), "{stderr}");
    let percent = number_after(&stderr, ") by ");
    assert!(stderr.contains(&format!("by {percent:.1} % of its radius")), "{stderr}");
    assert!(percent > 5.0, "overlap {percent} % is below the 5 % limit:\n{stderr}");
    assert!(stderr.contains("5.000e0 N/m stiffness now"), "{stderr}");
    let needed = number_after(&stderr, "at least");
    assert!(needed > 5.0, "the advised stiffness {needed} is not stiffer:\n{stderr}");
    assert!(stderr.contains("dt = ") && stderr.contains("try "), "{stderr}");
    let time = number_after(&stderr, "blew up at t = ");
    assert!(time > 0.0 && time < 0.5, "{stderr}");
    let log = std::fs::read_to_string(out.join("log.txt")).expect("the log is written");
    assert!(log.contains("error: the simulation blew up"), "{log}");
    (stderr, time)
}

#[test]
fn blow_up_keeps_the_earlier_checkpoint() {
    let s = Scratch::new("blow_up_keeps_the_earlier_checkpoint");
    let (stderr, time) = blow_up(&s, &soft_case(0.01));
    let saved = checkpoint_time(&s, &stderr);
    assert!(
        saved > 0.0 && saved < time,
        "the checkpoint (t = {saved} s) is not from before the blow-up (t = {time} s)"
    );
    // A resume reads the run's copy of the case: the advice says which file to fix.
    let copy = s.out().join("case.json");
    assert!(stderr.contains(&format!("fix the run's copy of the case, {}", copy.display())), "{stderr}");
}

/// On the GPU a blow-up is found when the state is read back, for an output or for a checkpoint. One
/// found by a checkpoint's read-back must not be written as that checkpoint: the one kept is from
/// before the blow-up. Outputs every 0.03 s and checkpoints every 0.0035 s put the blow-up, at step
/// 112 (t = 0.0805 s, dt = 7.19e-4 s) on the CPU, on a checkpoint's read-back; the checkpoint
/// used to be written with the broken state, at the time of the blow-up.
#[test]
fn gpu_blow_up_keeps_the_earlier_checkpoint() {
    if support::gpu_or_skip().is_none() {
        return;
    }
    let s = Scratch::new("gpu_blow_up_keeps_the_earlier_checkpoint");
    let case_path = s.case(&with(soft_case(0.0035), "/time/output_interval", json!(0.03)));
    let out = s.out();
    let o = granflow(&["run", case_path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--backend", "gpu"]);
    let stderr = text(&o.stderr);
    assert!(!o.status.success() && stderr.contains("the simulation blew up at t = "), "{stderr}");
    let time = number_after(&stderr, "blew up at t = ");
    let saved = checkpoint_time(&s, &stderr);
    assert!(
        saved > 0.0 && saved < time,
        "the checkpoint (t = {saved} s) is not from before the blow-up (t = {time} s)"
    );
}

/// The simulated time of the checkpoint in `s`'s run directory (`stderr`: the run's, for failures).
fn checkpoint_time(s: &Scratch, stderr: &str) -> f64 {
    let bytes = std::fs::read(s.out().join("checkpoint.bin"))
        .unwrap_or_else(|e| panic!("no checkpoint.bin after the blow-up: {e}\n{stderr}"));
    assert!(bytes.len() > 16);
    assert_eq!(&bytes[..8], b"GFCKPT4\n", "not a granflow checkpoint");
    let header_len = u64::from_le_bytes(bytes[8..16].try_into().unwrap()) as usize;
    let header: Value = serde_json::from_slice(&bytes[16..16 + header_len]).expect("the checkpoint header is JSON");
    header["time"].as_f64().expect("a time in the checkpoint header")
}

/// A checkpoint of an older state layout (format 1 had 48-byte contact slots) is refused by name,
/// with what to do, and left as it was.
#[test]
fn resume_refuses_a_checkpoint_of_another_format() {
    let s = Scratch::new("resume_refuses_a_checkpoint_of_another_format");
    blow_up(&s, &soft_case(0.01));
    let checkpoint = s.out().join("checkpoint.bin");
    let mut bytes = std::fs::read(&checkpoint).expect("a checkpoint before the blow-up");
    bytes[6] = b'1';
    std::fs::write(&checkpoint, &bytes).unwrap();
    let o = granflow(&["run", "--resume", s.out().to_str().unwrap(), "--backend", "cpu"]);
    let stderr = text(&o.stderr);
    assert!(!o.status.success(), "an old checkpoint was resumed:\n{stderr}");
    assert!(stderr.contains("checkpoint.bin") && stderr.contains("checkpoint format 1"), "{stderr}");
    assert!(stderr.contains("reads formats 2 to 4") && stderr.contains("rerun the case"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(std::fs::read(&checkpoint).unwrap(), bytes, "the refused checkpoint was changed");
}

#[test]
fn blow_up_before_the_first_interval_keeps_the_start() {
    let s = Scratch::new("blow_up_before_the_first_interval_keeps_the_start");
    let (stderr, time) = blow_up(&s, &soft_case(10.0));
    assert!(time > 0.0);
    assert_eq!(checkpoint_time(&s, &stderr), 0.0, "only the checkpoint of the start was due before the blow-up");
}

/// The advised dt is printed rounded: rounded to nearest it could land just above the limit and
/// be rejected itself (k = 9998 N/m: limit 1.60755e-4 s would print "1.608e-4 s"), so it is
/// rounded down.
#[test]
fn advised_time_step_is_accepted_whatever_the_rounding() {
    let s = Scratch::new("advised_time_step_is_accepted_whatever_the_rounding");
    let mut case = with(base_case(), "/time/time_step", json!(1e-3));
    set(&mut case, "/materials/glass/normal_model/stiffness", json!(9998.0));
    set(&mut case, "/wall_materials/steel/normal_model/stiffness", json!(9998.0));
    let stderr = rejected_in(&s, &case);
    let advised = number_after(&stderr, "use at most");
    accepted_in(&s, &with(case, "/time/time_step", json!(advised)));
}

/// Following the blow-up's stiffness advice avoids the blow-up: the advice bounds the peak
/// overlap from the approach energy still to be stored, not from the overlap at the first step
/// past the limit (which fell short: 5 N/m → "at least 41 N/m" blew up again).
#[test]
fn blow_up_stiffness_advice_is_enough() {
    let s = Scratch::new("blow_up_stiffness_advice_is_enough");
    let (stderr, _) = blow_up(&s, &soft_case(10.0));
    let needed = number_after(&stderr, "at least");
    let mut case = soft_case(10.0);
    set(&mut case, "/materials/glass/normal_model/stiffness", json!(needed));
    set(&mut case, "/wall_materials/steel/normal_model/stiffness", json!(needed));
    set(&mut case, "/time/end_time", json!(0.15));
    let s = Scratch::new("blow_up_stiffness_advice_is_enough_rerun");
    let case_path = s.case(&case);
    let out = s.out();
    let o = granflow(&run_args(case_path.to_str().unwrap(), out.to_str().unwrap()));
    assert!(o.status.success(), "the advised stiffness {needed} N/m still blows up:\n{}", text(&o.stderr));
}

/// An inflow through the planar STL face `file` (a face inside the domain, in metres).
fn with_face_inflow(case: Value, file: &str, transform: Option<Value>) -> Value {
    let mut region = json!({ "type": "stl_face", "file": file });
    if let Some(t) = transform {
        region["transform"] = t;
    }
    with(case, "/inflows", json!([{ "particle_set": "beads", "region": region, "count_rate": 100.0, "stop": 0.001 }]))
}

/// `transform` may be left out: it is the identity, not scale 0.
#[test]
fn stl_without_transform_is_read_in_metres() {
    let s = Scratch::new("stl_without_transform_is_read_in_metres");
    let [a, b] = square(0.01, 0.09, 0.01);
    s.write("chute.stl", &binary_stl(b"chute", 2, &[a, b]));
    let [c, d] = square(0.02, 0.08, 0.09);
    s.write("face.stl", &ascii_stl("solid face", &[d, c]));
    let mut case = with_stl_wall(base_case(), "chute.stl", 1.0);
    let shape = case["walls"][1]["shape"].as_object_mut().unwrap();
    shape.remove("transform");
    let stdout = accepted_in(&s, &with_face_inflow(case, "face.stl", None));
    assert!(stdout.contains("wall primitives  3"), "{stdout}");
}

#[test]
fn stl_scale_zero_or_negative() {
    for scale in [0.0, -0.001] {
        expect_rejected(
            &format!("stl_scale_{scale}_wall"),
            with_stl_wall(base_case(), "chute.stl", scale),
            "field `walls[1].shape.transform.scale`",
            &format!("must be positive and finite, got {scale}"),
            "1 for metres, 0.001 for millimetres",
        );
        expect_rejected(
            &format!("stl_scale_{scale}_inflow"),
            with_face_inflow(base_case(), "face.stl", Some(json!({ "scale": scale }))),
            "field `inflows[0].region.transform.scale`",
            &format!("must be positive and finite, got {scale}"),
            "1 for metres, 0.001 for millimetres",
        );
    }
}

#[test]
fn numerics_fields_are_checked() {
    expect_rejected(
        "contact_slots_zero",
        with(base_case(), "/numerics", json!({ "contact_slots": 0 })),
        "field `numerics.contact_slots`",
        "0 is outside 1..=1024",
        "leave it out for the default from the size ratio",
    );
    expect_rejected(
        "reorder_interval_zero",
        with(base_case(), "/numerics", json!({ "reorder_interval": 0 })),
        "field `numerics.reorder_interval`",
        "is 0",
        "give the steps between reorders",
    );
    expect_rejected(
        "neighbour_skin_negative",
        with(base_case(), "/numerics", json!({ "neighbour_skin": -0.001 })),
        "field `numerics.neighbour_skin`",
        "must be zero or positive, got -0.001",
        "give a value >= 0",
    );
    expect_accepted("neighbour_skin_zero", with(base_case(), "/numerics", json!({ "neighbour_skin": 0.0 })));
    expect_rejected(
        "insert_interval_zero",
        with(base_case(), "/numerics", json!({ "insert_interval": 0 })),
        "field `numerics.insert_interval`",
        "is 0",
        "give the steps between inflow insertions",
    );
    expect_rejected(
        "gpu_impact_log_zero",
        with(base_case(), "/numerics", json!({ "gpu_impact_log": 0 })),
        "field `numerics.gpu_impact_log`",
        "is 0",
        "give the wall impacts the GPU may log between outputs",
    );
}

/// Every number of a wall or fill is held in f32 by the simulation: values beyond it, a normal
/// that vanishes when normalised and an axis whose ends coincide in f32 are refused by field, as
/// are names too long for a file name and a normal distribution's mean outside its clipping.
#[test]
fn wall_and_fill_numbers_beyond_single_precision_are_refused() {
    let beyond = |test: &str, pointer: &str, value: Value, field: &str| {
        let (problem, fix) = ("has a component beyond single precision", "give three finite numbers, in SI units");
        expect_rejected(test, with(base_case(), pointer, value), field, problem, fix);
    };
    beyond(
        "fill_velocity",
        "/particle_sets/0/fill/velocity",
        json!([1e39, 0.0, 0.0]),
        "field `particle_sets[0].fill.velocity`",
    );
    beyond("plane_point", "/walls/0/shape/point", json!([1e39, 0.0, 0.0]), "field `walls[0].shape.point`");
    beyond("plane_normal", "/walls/0/shape/normal", json!([0.0, 0.0, 1e200]), "field `walls[0].shape.normal`");
    beyond(
        "plane_surface_velocity",
        "/walls/0/shape/surface_velocity",
        json!([1e39, 0.0, 0.0]),
        "field `walls[0].shape.surface_velocity`",
    );
    expect_rejected(
        "plane_normal_vanishing",
        with(base_case(), "/walls/0/shape/normal", json!([0.0, 0.0, 1e-200])),
        "field `walls[0].shape.normal`",
        "is the zero vector",
        "give the direction the plane faces",
    );
    let cylinder = |axis_start: [f64; 3], axis_end: [f64; 3], speed: Value| {
        let mut shape = json!({ "type": "cylinder", "axis_start": axis_start, "axis_end": axis_end, "radius": 0.01 });
        if let Value::Object(speed) = speed {
            shape.as_object_mut().unwrap().extend(speed);
        }
        with(base_case(), "/walls/0/shape", shape)
    };
    let (start, end) = ([0.05, 0.0, 0.01], [0.05, 0.1, 0.01]);
    for (test, speed, field) in [
        ("cylinder_rpm", json!({ "rpm": 1e39 }), "field `walls[0].shape.rpm`"),
        ("cylinder_surface_speed", json!({ "surface_speed": -1e39 }), "field `walls[0].shape.surface_speed`"),
    ] {
        expect_rejected(test, cylinder(start, end, speed), field, "1e39 is beyond single precision", "check its unit");
    }
    expect_rejected(
        "cylinder_axis_start",
        cylinder([0.05, -1e39, 0.01], end, Value::Null),
        "field `walls[0].shape.axis_start`",
        "has a component beyond single precision",
        "give three finite numbers",
    );
    // 1e-12 m apart: distinct in f64, one point in f32.
    expect_rejected(
        "cylinder_axis_collapsing_in_f32",
        cylinder([0.05, 0.05, 0.01], [0.05, 0.05 + 1e-12, 0.01], Value::Null),
        "field `walls[0].shape.axis_end`",
        "equals axis_start (in single precision",
        "give the two end points of the cylinder axis",
    );
    // A drum no wider than the particles (here 0.005 m against particles of 0.005 m radius): its
    // concave contact radius r sqrt(R / (R - r)) has no value.
    let drum = |radius: f64| {
        let shape = json!({ "type": "cylinder", "axis_start": [0.05, 0.0, 0.05], "axis_end": [0.05, 0.1, 0.05],
            "radius": radius, "contact": "inside" });
        with(base_case(), "/walls/0/shape", shape)
    };
    expect_rejected(
        "drum_no_wider_than_the_particles",
        drum(0.5 * DIAMETER),
        "field `walls[0].shape.radius`",
        "the drum's radius, 0.005 m, is not larger than the largest particle radius, 0.005 m",
        "make the cylinder a roll",
    );
    expect_accepted("drum_wider_than_the_particles", drum(0.04));
    expect_rejected(
        "wall_name_too_long",
        with(base_case(), "/walls/0/name", json!("w".repeat(101))),
        "field `walls[0].name`",
        "is 101 characters long",
        "give a name of at most 100 characters",
    );
    expect_accepted("wall_name_of_100_characters", with(base_case(), "/walls/0/name", json!("w".repeat(100))));
    let normal = |mean: f64, std_dev: f64, min: f64, max: f64| {
        let size = json!({ "type": "normal", "mean": mean, "std_dev": std_dev, "min": min, "max": max });
        with(base_case(), "/particle_sets/0/size", size)
    };
    expect_rejected(
        "normal_mean_outside_its_clipping",
        normal(0.05, 0.001, 0.006, 0.01),
        "field `particle_sets[0].size.mean`",
        "0.05 m lies more than 3 standard deviations (0.001 m) outside [min, max] = [0.006, 0.01] m",
        "give the mean and std_dev of the distribution that is cut to [min, max]",
    );
    // A sieved cut of a wider distribution: the mean 0.4 standard deviations below the range.
    expect_accepted("normal_cut_above_its_mean", normal(0.008, 0.005, 0.01, 0.012));
    let roll = json!({ "type": "cylinder", "axis_start": [0.05, 0.0, 0.01], "axis_end": [0.05, 0.1, 0.01],
        "radius": 0.01, "surface_speed": 1e37 });
    expect_rejected(
        "cylinder_turning_beyond_single_precision",
        with(base_case(), "/walls/0/shape", roll),
        "field `walls[0].shape.surface_speed`",
        "1e39 is beyond single precision",
        "over the radius: rad/s",
    );
}

/// A resume refuses a case copy whose particle materials, walls or inflows no longer match the
/// checkpoint (its particles and contacts refer to them by index), and changes nothing; a value
/// edited in place (a friction) resumes.
#[test]
fn resume_refuses_a_case_whose_materials_or_inflows_changed() {
    let s = Scratch::new("resume_refuses_a_case_whose_materials_or_inflows_changed");
    let case_path = s.case(&with(base_case(), "/time/end_time", json!(0.004)));
    let out = s.out();
    let (case_arg, out_arg) = (case_path.to_str().unwrap(), out.to_str().unwrap());
    let o = granflow(&["run", case_arg, "--out", out_arg, "--backend", "cpu", "--threads", "1", "--until", "0.002"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let copy = out.join("case.json");
    let saved: Value = serde_json::from_slice(&std::fs::read(&copy).unwrap()).unwrap();
    let checkpoint = std::fs::read(out.join("checkpoint.bin")).unwrap();
    let resume_with = |case: &Value| {
        std::fs::write(&copy, serde_json::to_vec_pretty(case).unwrap()).unwrap();
        let o = granflow(&["run", "--resume", out_arg, "--backend", "cpu", "--threads", "1"]);
        (o.status.code(), text(&o.stderr))
    };
    // A material that sorts first would shift every particle's material index.
    let glass = saved["materials"]["glass"].clone();
    let (code, stderr) = resume_with(&with(saved.clone(), "/materials/amber", glass));
    assert_eq!(code, Some(1), "{stderr}");
    assert_message(
        &stderr,
        "cannot resume",
        "the run's particles are of the materials [glass], its case now defines [amber, glass]",
        "only values such as stiffness, friction or the time step may change",
    );
    let inflow = json!([{ "particle_set": "beads", "region": { "type": "box", "min": [0.03, 0.03, 0.08],
        "max": [0.07, 0.07, 0.095] }, "count_rate": 1000.0, "stop": 0.004 }]);
    let (code, stderr) = resume_with(&with(saved.clone(), "/inflows", inflow));
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("the checkpoint was written with 0 inflows, the case now has 1"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(
        std::fs::read(out.join("checkpoint.bin")).unwrap(),
        checkpoint,
        "a refused resume changed the checkpoint"
    );
    let (code, stderr) = resume_with(&with(saved, "/materials/glass/friction", json!(0.5)));
    assert_eq!(code, Some(0), "{stderr}");
    let log = std::fs::read_to_string(out.join("log.txt")).unwrap();
    assert!(log.contains("resumed from the checkpoint at t = 0.001993 s (step 124)"), "{log}");
}

/// A run that fails before its first checkpoint (here: a wall mesh file that cannot be written,
/// because a directory of that name stands in its place) leaves no half-written run behind: the
/// files it wrote are removed, the user's own stay.
#[test]
fn a_run_failing_before_its_first_checkpoint_leaves_no_run() {
    let s = Scratch::new("a_run_failing_before_its_first_checkpoint_leaves_no_run");
    let case_path = s.case(&base_case());
    let out = s.out();
    let (case_arg, out_arg) = (case_path.to_str().unwrap(), out.to_str().unwrap());
    let o = granflow(&["run", case_arg, "--out", out_arg, "--backend", "cpu", "--threads", "1"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let blocker = out.join("vtk").join("wall_00_floor.vtp");
    std::fs::remove_file(&blocker).unwrap();
    std::fs::create_dir(&blocker).unwrap();
    std::fs::write(out.join("notes.txt"), "the user's own notes").unwrap();
    let o = granflow(&["run", case_arg, "--out", out_arg, "--backend", "cpu", "--threads", "1", "--overwrite"]);
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("wall_00_floor.vtp"), "{stderr}");
    for file in ["case.json", "run.json", "timeseries.csv", "log.txt", "particles.pvd", "checkpoint.bin"] {
        assert!(!out.join(file).exists(), "{file} was left behind by a run that never started:\n{stderr}");
    }
    let frames = std::fs::read_dir(out.join("vtk")).unwrap().count();
    assert_eq!(frames, 1, "only the blocking directory should be left in vtk/");
    assert_eq!(std::fs::read_to_string(out.join("notes.txt")).unwrap(), "the user's own notes");
}

/// `granflow` under a file-size limit of 4 KiB (`ulimit -f 8`, SIGXFSZ ignored), which fails the
/// first write larger than that: the frame or the checkpoint at the start.
fn granflow_with_small_files(args: &[&str]) -> Output {
    Command::new("sh")
        .args(["-c", "trap '' XFSZ; ulimit -f 8; exec \"$0\" \"$@\"", env!("CARGO_BIN_EXE_granflow")])
        .args(args)
        .output()
        .expect("start the granflow binary under sh")
}

/// A run into a new directory that fails before its first checkpoint removes the directories it
/// made, `vtk/` and the parents of a nested `--out` included; one that fails after `--overwrite`
/// cleared an earlier run leaves the directory empty, so the same command runs there again. Both
/// used to leave an empty `vtk/`, which made every later run there refuse the directory.
#[test]
fn a_run_failing_before_its_first_checkpoint_removes_the_directories_it_made() {
    let s = Scratch::new("a_run_failing_before_its_first_checkpoint_removes_the_directories_it_made");
    let case_path = s.case(&base_case());
    let case_arg = case_path.to_str().unwrap();
    let nested = s.dir.join("nest").join("a").join("b");
    let o = granflow_with_small_files(&run_args(case_arg, nested.to_str().unwrap()));
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("File too large"), "{}", text(&o.stderr));
    assert!(!s.dir.join("nest").exists(), "the failed run left the directories it made");

    let out = s.out();
    let args = run_args(case_arg, out.to_str().unwrap());
    let o = granflow(&args);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let overwrite = [&args[..], &["--overwrite"]].concat();
    let o = granflow_with_small_files(&overwrite);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    let left: Vec<_> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "the failed --overwrite left {left:?}");
    let o = granflow(&args);
    assert!(o.status.success(), "the directory was refused after the failed run:\n{}", text(&o.stderr));
}

/// ASCII STL as exporters write it loads as the plain file does (the same primitives and
/// wall-cell entries in `check`): after a UTF-8 byte-order mark, after blank lines, in upper case,
/// with a `solid` name longer than the 4,096 bytes the format test once looked at; and the case
/// file itself may start with a byte-order mark. They used to be "truncated" (the mark) or "a
/// text file without a single `facet`".
#[test]
fn ascii_stl_and_case_as_editors_write_them_load() {
    let plain = String::from_utf8(ascii_stl("solid plate", &square(0.01, 0.09, 0.01))).unwrap();
    let grid_line = |stdout: &str| {
        stdout.lines().find(|l| l.starts_with("wall primitives")).map(String::from).expect("a wall primitives line")
    };
    let s = Scratch::new("ascii_stl_plain");
    s.write("chute.stl", plain.as_bytes());
    let expected = grid_line(&accepted_in(&s, &with_stl_wall(base_case(), "chute.stl", 1.0)));
    assert!(expected.starts_with("wall primitives  3 "), "{expected}");
    for (name, text) in [
        ("ascii_stl_after_a_byte_order_mark", format!("\u{feff}{plain}")),
        ("ascii_stl_after_blank_lines", format!("\n  \r\n{plain}")),
        ("ascii_stl_in_upper_case", plain.to_uppercase()),
        ("ascii_stl_with_a_long_name", plain.replacen("solid plate", &format!("solid {}", "p".repeat(5000)), 1)),
    ] {
        let s = Scratch::new(name);
        s.write("chute.stl", text.as_bytes());
        let stdout = accepted_in(&s, &with_stl_wall(base_case(), "chute.stl", 1.0));
        assert_eq!(grid_line(&stdout), expected, "{name}");
    }
    let s = Scratch::new("case_after_a_byte_order_mark");
    let case_path = s.write("case.json", format!("\u{feff}{}", base_case()).as_bytes());
    let o = granflow(&["check", case_path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
}

/// Parse errors that used to name no field or the wrong cause: an array longer than its field
/// ("trailing characters", as a syntax error), a material defined twice (serde kept the second
/// silently) and a case file in Latin-1.
#[test]
fn long_arrays_repeated_names_and_other_encodings_are_named() {
    expect_rejected(
        "point_of_four_numbers",
        with(base_case(), "/domain/min", json!([0.0, 0.0, 0.0, 0.0])),
        "field `domain.min`",
        "has more elements than it allows",
        "three for a point or vector",
    );
    let glass = serde_json::to_string(&base_case()["materials"]["glass"]).unwrap();
    let twice = base_case().to_string().replacen("\"glass\":", &format!("\"glass\":{glass},\"glass\":"), 1);
    let s = Scratch::new("material_defined_twice");
    s.write("case.json", twice.as_bytes());
    let out = s.out();
    let o = granflow(&["check", s.dir.join("case.json").to_str().unwrap()]);
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert_message(&stderr, "field `materials`", "`glass` is defined twice", "give each entry its own name");
    assert!(!out.exists());
    let s = Scratch::new("case_in_latin_1");
    let mut latin = base_case().to_string().replacen("bad input base", "b\u{e9}ton", 1).into_bytes();
    let e_acute = latin.iter().position(|&b| b == 0xC3).unwrap();
    latin.splice(e_acute..e_acute + 2, [0xE9]);
    let path = s.write("case.json", &latin);
    let o = granflow(&["check", path.to_str().unwrap()]);
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert_message(&stderr, "case.json", "is not UTF-8 text", "save the case file as UTF-8");
}

/// Dashpots faster than the time step are refused, with the largest value that passes: the
/// rolling dashpot and the viscous bridge force, which the time step (chosen from the contact
/// duration) does not cover. The largest value advised is accepted, 1.3 times it is not. A
/// rolling damping of 10 used to end a settling bed with 8 times the kinetic energy it ends with
/// at 0.3, a viscosity of 10⁴ Pa s "dissipated" 10⁷ times the energy there was, both with exit 0.
#[test]
fn dashpots_faster_than_the_time_step_are_refused() {
    // Far beyond the limit: refused with the message; the largest value advised (`lowest`
    // < it < `far`) is accepted, 1.3 times it refused.
    let limit_is_the_largest_accepted =
        |name: &str, case: &dyn Fn(f64) -> Value, far: f64, lowest: f64, message: [&str; 3]| {
            let [pair, problem, fix] = message;
            let s = Scratch::new(&format!("{name}_far_too_high"));
            let stderr = rejected_in(&s, &case(far));
            assert_message(&stderr, pair, problem, fix);
            let most = number_after(&stderr, fix);
            assert!(most > lowest && most < far, "{stderr}");
            expect_accepted(&format!("{name}_at_its_limit"), case(most));
            expect_rejected(&format!("{name}_beyond_its_limit"), case(1.3 * most), "the pair", name, "at most");
        };
    let rolling = |eta: f64| {
        let mut case = base_case();
        for material in ["/materials/glass", "/wall_materials/steel"] {
            set(&mut case, &format!("{material}/rolling_friction"), json!(0.5));
            set(&mut case, &format!("{material}/rolling_damping"), json!(eta));
        }
        case
    };
    limit_is_the_largest_accepted(
        "rolling_damping",
        &rolling,
        1000.0,
        0.3,
        [
            "the pair `glass`–`steel`",
            "its rolling_damping η_r = 1000 would stop the relative spin of the smallest `beads` particles within one step",
            "give a rolling_damping of at most",
        ],
    );
    let viscous = |viscosity: f64| {
        let moisture = json!({ "water_content_wt_pct": 1.0, "viscosity": viscosity });
        with(base_case(), "/materials/glass/moisture", moisture)
    };
    limit_is_the_largest_accepted(
        "viscosity",
        &viscous,
        1e4,
        1e-3,
        [
            "the pair `glass`–`glass`",
            "its liquid viscosity 10000 Pa s would stop the approach of the smallest `beads` particles within one step",
            "give moisture.viscosity at most",
        ],
    );
}

/// A discrete size of mass fraction 0 is never drawn, so it neither sizes the boxes nor the grid
/// (it was taken as the largest diameter, and a fill narrower than it refused); checkpoints closer
/// than 100 steps are warned about (each writes the whole state and waits for the disk).
#[test]
fn unused_sizes_and_frequent_checkpoints() {
    let sizes = json!({ "type": "discrete", "sizes": [{ "diameter": DIAMETER, "mass_fraction": 1.0 },
        { "diameter": 0.05, "mass_fraction": 0.0 }] });
    let stdout = expect_accepted("discrete_size_never_drawn", with(base_case(), "/particle_sets/0/size", sizes));
    let cells = |stdout: &str| stdout.lines().find(|l| l.starts_with("grid")).map(String::from).expect("a grid line");
    assert_eq!(cells(&stdout), cells(&expect_accepted("constant_size", base_case())));
    let stdout = expect_accepted("checkpoint_every_step", with(base_case(), "/time/checkpoint_interval", json!(1e-9)));
    assert!(stdout.contains("time.checkpoint_interval = 0.000000001 s is 1 steps"), "{stdout}");
    assert!(stdout.contains("checkpoint every 100 steps or more"), "{stdout}");
    assert!(!expect_accepted("checkpoint_default", base_case()).contains("checkpoint_interval"));
}
