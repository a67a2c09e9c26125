//! What the user wrote: the case file as serde structs, with defaults and validation.
//! Every field is documented in docs/case-format.md. All quantities are SI.
//! Validation errors carry the field path (`materials.ore.restitution`) so a user can find it.

mod validate;

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use validate::validate;

/// A user-facing input error: which file or field, what is wrong, how to fix it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{location}: {problem}{}", fix_suffix(.fix))]
pub struct InputError {
    /// The file, or the file and field path (`case.json: materials.ore.density`).
    pub location: String,
    pub problem: String,
    pub fix: String,
}

fn fix_suffix(fix: &str) -> String {
    if fix.is_empty() { String::new() } else { format!(" ({fix})") }
}

impl InputError {
    pub fn new(location: impl Into<String>, problem: impl Into<String>, fix: impl Into<String>) -> Self {
        InputError { location: location.into(), problem: problem.into(), fix: fix.into() }
    }
}

pub type Vec3 = [f64; 3];

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Free text, printed by `granflow check` and at the head of the run log.
    #[serde(default)]
    pub name: String,
    pub domain: Domain,
    pub time: Time,
    /// Particle materials by name.
    #[serde(deserialize_with = "named_once")]
    pub materials: BTreeMap<String, Material>,
    /// Wall materials by name.
    #[serde(default, deserialize_with = "named_once")]
    pub wall_materials: BTreeMap<String, Material>,
    /// Explicit values for material pairs (particle-particle or particle-wall), overriding mixing.
    #[serde(default)]
    pub interactions: Vec<Interaction>,
    pub particle_sets: Vec<ParticleSet>,
    #[serde(default)]
    pub inflows: Vec<Inflow>,
    #[serde(default)]
    pub walls: Vec<Wall>,
    #[serde(default)]
    pub output: Output,
    /// Numerical settings with sensible defaults.
    #[serde(default)]
    pub numerics: Numerics,
}

impl Case {
    /// The same case with every place in it (the domain, fills, inflow regions, wall positions and
    /// STL translations) moved by `by` [m]; directions, sizes and velocities are unchanged.
    pub fn translated(&self, by: Vec3) -> Case {
        let shift = |p: &mut Vec3| {
            for k in 0..3 {
                p[k] += by[k];
            }
        };
        let mut case = self.clone();
        shift(&mut case.domain.min);
        shift(&mut case.domain.max);
        for fill in case.particle_sets.iter_mut().filter_map(|s| s.fill.as_mut()) {
            shift(&mut fill.min);
            shift(&mut fill.max);
        }
        for inflow in &mut case.inflows {
            match &mut inflow.region {
                InflowRegion::Box { min, max } => {
                    shift(min);
                    shift(max);
                }
                InflowRegion::StlFace { transform, .. } => shift(&mut transform.translation),
            }
        }
        for wall in &mut case.walls {
            match &mut wall.shape {
                WallShape::Stl { transform, .. } => shift(&mut transform.translation),
                WallShape::Plane { point, .. } => shift(point),
                WallShape::Cylinder { axis_start, axis_end, .. } => {
                    shift(axis_start);
                    shift(axis_end);
                }
            }
        }
        case
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    pub min: Vec3,
    pub max: Vec3,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum TimeStep {
    Fixed(f64),
    Auto(AutoKeyword),
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum AutoKeyword {
    Auto,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Time {
    #[serde(default = "default_gravity")]
    pub gravity: Vec3,
    /// Seconds, or "auto".
    #[serde(default = "default_time_step")]
    pub time_step: TimeStep,
    /// With "auto": dt as a fraction of the critical time (linear: contact duration; Hertz: Rayleigh
    /// time).
    #[serde(default = "default_time_step_fraction")]
    pub time_step_fraction: f64,
    pub end_time: f64,
    pub output_interval: f64,
    /// Simulated seconds between checkpoints; default: ten output intervals.
    #[serde(default)]
    pub checkpoint_interval: Option<f64>,
}

fn default_gravity() -> Vec3 {
    [0.0, 0.0, -9.81]
}
fn default_time_step() -> TimeStep {
    TimeStep::Auto(AutoKeyword::Auto)
}
/// The `auto` time step's default fraction of the critical time.
pub const DEFAULT_TIME_STEP_FRACTION: f64 = 0.02;

fn default_time_step_fraction() -> f64 {
    DEFAULT_TIME_STEP_FRACTION
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum NormalModel {
    /// Linear spring k_n [N/m].
    Linear { stiffness: f64 },
    /// Hertz: Young's modulus [Pa] and Poisson ratio.
    Hertz { youngs_modulus: f64, poisson_ratio: f64 },
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// kg/m^3 (particle materials only; ignored for walls).
    #[serde(default)]
    pub density: Option<f64>,
    pub normal_model: NormalModel,
    /// k_t / k_n (Hertz: S_t / S_n). Default: 2/7 (linear), Mindlin's 4 G*/E* of the pair (Hertz).
    #[serde(default)]
    pub tangential_stiffness_ratio: Option<f64>,
    pub restitution: f64,
    pub friction: f64,
    #[serde(default)]
    pub rolling_friction: f64,
    /// Rolling viscous damping ratio of the EPSD rolling model.
    #[serde(default = "default_rolling_damping")]
    pub rolling_damping: f64,
    #[serde(default)]
    pub moisture: Option<Moisture>,
}

fn default_rolling_damping() -> f64 {
    0.3
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Moisture {
    /// Water as a mass fraction of the particle, in percent (particle materials; walls carry none).
    #[serde(default)]
    pub water_content_wt_pct: Option<f64>,
    #[serde(default = "default_surface_tension")]
    pub surface_tension: f64,
    /// Contact angle of the liquid on this solid (on a wall material: its wettability).
    #[serde(default)]
    pub contact_angle_deg: f64,
    #[serde(default)]
    pub bridge_force_law: BridgeForceLaw,
    /// Liquid viscosity for the viscous bridge force [Pa s]; 0 (the default) leaves it out.
    #[serde(default)]
    pub viscosity: f64,
    /// Height of the surface asperities [m]: the smooth surfaces of touching particles stay this
    /// far apart under their bridge (Halsey & Levine 1998). 0 (the default): smooth spheres.
    #[serde(default)]
    pub asperity_height: f64,
}

fn default_surface_tension() -> f64 {
    0.072
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum BridgeForceLaw {
    #[default]
    Willett,
    Toroidal,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Interaction {
    /// Two names: two particle materials, or a particle material and a wall material.
    pub materials: [String; 2],
    #[serde(default)]
    pub restitution: Option<f64>,
    #[serde(default)]
    pub friction: Option<f64>,
    #[serde(default)]
    pub rolling_friction: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum SizeDistribution {
    Constant {
        diameter: f64,
    },
    /// Diameter uniform in [min, max].
    Uniform {
        min: f64,
        max: f64,
    },
    /// Normal in diameter, clipped to [min, max] by rejection.
    Normal {
        mean: f64,
        std_dev: f64,
        min: f64,
        max: f64,
    },
    /// Discrete diameters with mass fractions (normalised if they do not sum to 1).
    Discrete {
        sizes: Vec<DiscreteSize>,
    },
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DiscreteSize {
    pub diameter: f64,
    pub mass_fraction: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ParticleSet {
    pub name: String,
    pub material: String,
    pub size: SizeDistribution,
    #[serde(default)]
    pub fill: Option<Fill>,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum Arrangement {
    /// Simple cubic lattice with the given spacing (default: 1.1 × largest diameter).
    #[default]
    Lattice,
    /// Random non-overlapping positions.
    Random,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Fill {
    pub min: Vec3,
    pub max: Vec3,
    #[serde(default)]
    pub arrangement: Arrangement,
    /// Lattice spacing [m].
    #[serde(default)]
    pub spacing: Option<f64>,
    /// Number of particles (random: required; lattice: optional cap).
    #[serde(default)]
    pub count: Option<usize>,
    #[serde(default)]
    pub velocity: Option<Vec3>,
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_seed() -> u64 {
    1
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum InflowRegion {
    Box {
        min: Vec3,
        max: Vec3,
    },
    /// A planar face from an STL file: particles appear just on its normal side.
    StlFace {
        file: PathBuf,
        #[serde(default)]
        transform: Transform,
    },
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Inflow {
    pub particle_set: String,
    pub region: InflowRegion,
    /// kg/s (give this or `count_rate`).
    #[serde(default)]
    pub mass_rate: Option<f64>,
    /// particles/s.
    #[serde(default)]
    pub count_rate: Option<f64>,
    #[serde(default)]
    pub start: f64,
    /// End of insertion [s] (give this and/or `total_mass`).
    #[serde(default)]
    pub stop: Option<f64>,
    /// kg; insertion stops when reached.
    #[serde(default)]
    pub total_mass: Option<f64>,
    #[serde(default)]
    pub velocity: Vec3,
    /// Each velocity component gets a uniform random addition in [-spread, spread] [m/s].
    #[serde(default)]
    pub velocity_spread: f64,
    #[serde(default = "default_seed")]
    pub seed: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Transform {
    /// Applied first: CAD exports are often in millimetres (scale 0.001).
    #[serde(default = "default_scale")]
    pub scale: f64,
    /// Degrees about x, then y, then z (extrinsic).
    #[serde(default)]
    pub rotation_deg: Vec3,
    /// Applied last [m].
    #[serde(default)]
    pub translation: Vec3,
}

fn default_scale() -> f64 {
    1.0
}

/// An omitted `transform` is the identity (a derived Default would give scale 0).
impl Default for Transform {
    fn default() -> Self {
        Transform { scale: default_scale(), rotation_deg: [0.0; 3], translation: [0.0; 3] }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum WallShape {
    /// A triangle mesh from an ASCII or binary STL file (path relative to the case file).
    Stl {
        file: PathBuf,
        #[serde(default)]
        transform: Transform,
        /// Surface velocity of a belt [m/s]; the mesh stays put.
        #[serde(default)]
        surface_velocity: Vec3,
    },
    /// A plane through `point` with unit `normal` pointing to the particles' side; infinite, or a
    /// rectangle of `size` [length along `length_direction`, width] centred on `point`.
    Plane {
        point: Vec3,
        normal: Vec3,
        #[serde(default)]
        size: Option<[f64; 2]>,
        #[serde(default)]
        length_direction: Option<Vec3>,
        #[serde(default)]
        surface_velocity: Vec3,
    },
    /// A rotating cylinder (roll feeder, belt drum).
    Cylinder {
        axis_start: Vec3,
        axis_end: Vec3,
        radius: f64,
        /// Revolutions per minute, positive counter-clockwise about axis_start → axis_end.
        #[serde(default)]
        rpm: Option<f64>,
        /// Surface speed [m/s], alternative to rpm, same sign convention.
        #[serde(default)]
        surface_speed: Option<f64>,
        #[serde(default)]
        contact: CylinderContact,
    },
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum CylinderContact {
    #[default]
    Outside,
    Inside,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    pub name: String,
    /// A name from `wall_materials`.
    pub material: String,
    pub shape: WallShape,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Output {
    #[serde(default = "default_true")]
    pub vtk: bool,
}

impl Default for Output {
    fn default() -> Self {
        Output { vtk: true }
    }
}

fn default_true() -> bool {
    true
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Numerics {
    /// Steps between physical reorders of the particle arrays by grid cell.
    #[serde(default = "default_reorder_interval")]
    pub reorder_interval: u32,
    /// Steps between inflow insertions (each inserts what the inflows owe by then).
    #[serde(default = "default_insert_interval")]
    pub insert_interval: u32,
    /// Particle-particle history slots per particle; default from the size ratio.
    #[serde(default)]
    pub contact_slots: Option<u32>,
    /// Upper bound on particles alive at once (sizes GPU buffers); default from fills and inflows.
    #[serde(default)]
    pub max_particles: Option<usize>,
    /// Memory the binning grid may take [bytes].
    #[serde(default = "default_grid_memory")]
    pub max_grid_memory: u64,
    /// Skin of the CPU stepper's Verlet neighbour list [m]; default 0.2 × the smallest diameter.
    #[serde(default)]
    pub neighbour_skin: Option<f64>,
    /// Wall impacts the GPU stepper logs one by one between outputs.
    #[serde(default = "default_gpu_impact_log")]
    pub gpu_impact_log: u32,
}

fn default_reorder_interval() -> u32 {
    100
}
fn default_insert_interval() -> u32 {
    100
}
fn default_grid_memory() -> u64 {
    2 << 30
}
fn default_gpu_impact_log() -> u32 {
    1 << 18
}

impl Default for Numerics {
    fn default() -> Self {
        Numerics {
            reorder_interval: default_reorder_interval(),
            insert_interval: default_insert_interval(),
            contact_slots: None,
            max_particles: None,
            max_grid_memory: default_grid_memory(),
            neighbour_skin: None,
            gpu_impact_log: default_gpu_impact_log(),
        }
    }
}

/// Prefix of the error `named_once` gives for a name defined twice.
const DEFINED_TWICE: &str = "defined twice: ";

/// An object of named entries (materials) whose names must differ: a JSON object may repeat a
/// key, and serde's maps would keep the last entry without a word.
fn named_once<'de, D, V>(deserializer: D) -> Result<BTreeMap<String, V>, D::Error>
where
    D: serde::Deserializer<'de>,
    V: Deserialize<'de>,
{
    struct Entries<V>(std::marker::PhantomData<V>);
    impl<'de, V: Deserialize<'de>> serde::de::Visitor<'de> for Entries<V> {
        type Value = BTreeMap<String, V>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an object of named entries")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
            let mut entries = BTreeMap::new();
            while let Some(name) = map.next_key::<String>()? {
                if entries.contains_key(&name) {
                    return Err(serde::de::Error::custom(format!("{DEFINED_TWICE}`{name}`")));
                }
                let value = map.next_value()?;
                entries.insert(name, value);
            }
            Ok(entries)
        }
    }
    deserializer.deserialize_map(Entries(std::marker::PhantomData))
}

/// Reads and validates a case file. Errors name the file and the field.
pub fn load(path: &Path) -> Result<Case, InputError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path)
        .map_err(|e| InputError::new(&file, format!("cannot read the case file: {e}"), "check the path"))?;
    let text = String::from_utf8(bytes).map_err(|e| {
        InputError::new(
            &file,
            format!("is not UTF-8 text: byte {} is no UTF-8 character", e.utf8_error().valid_up_to()),
            "save the case file as UTF-8 (JSON is UTF-8; an editor's \"ANSI\" or Latin-1 encoding is not)",
        )
    })?;
    let case = parse(&text, &file)?;
    validate(&case, &file)?;
    Ok(case)
}

/// `name` as it appears in file and column names (`wall_00_NAME.vtp`, `force_NAME_x_N`): every
/// character but ASCII letters and digits becomes `_`.
pub fn file_safe(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect()
}

/// Parses case JSON; `file` names the source in errors.
pub fn parse(text: &str, file: &str) -> Result<Case, InputError> {
    if let Ok(value) = serde_json::from_str::<serde_json::Value>(text)
        && !value.is_object()
    {
        return Err(InputError::new(
            file.to_string(),
            "is valid JSON but not a JSON object",
            format!("a case file is one object {{ \"domain\": ..., \"time\": ..., ... }}; {SCHEMA_HINT}"),
        ));
    }
    // A byte-order mark, as Windows editors write it, is no JSON but harmless.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| parse_error(text, file, e))
}

/// serde's Rust type names in words.
fn plain_type(expected: &str) -> String {
    let words = [
        ("f64", "a number"),
        ("f32", "a number"),
        ("u64", "a whole number >= 0"),
        ("u32", "a whole number >= 0"),
        ("usize", "a whole number >= 0"),
    ];
    words.iter().fold(expected.to_string(), |text, (rust, plain)| text.replace(rust, plain))
}

const SCHEMA_HINT: &str = "see docs/case-format.md for every field, its type and units";

/// One step of a field path: an object key or an array index.
#[derive(Clone, Debug, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

fn path_text(path: &[Step]) -> String {
    let mut s = String::new();
    for step in path {
        match step {
            Step::Key(k) if s.is_empty() => s.push_str(k),
            Step::Key(k) => {
                s.push('.');
                s.push_str(k);
            }
            Step::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// The names quoted in backticks in a serde message, in order.
fn backticked(text: &str) -> Vec<String> {
    text.split('`').skip(1).step_by(2).map(String::from).collect()
}

/// Edit distance, for "did you mean" hints.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (diagonal + usize::from(ca != *cb)).min(row[j] + 1).min(above + 1);
            diagonal = above;
        }
    }
    row[b.len()]
}

/// The closest of `names` to `given`, if it is close enough to be a typo.
fn closest<'a>(given: &str, names: &'a [String]) -> Option<&'a str> {
    names
        .iter()
        .map(|n| (edit_distance(&given.to_lowercase(), &n.to_lowercase()), n))
        .filter(|(d, n)| *d <= (n.chars().count() / 3).max(1))
        .min_by_key(|(d, _)| *d)
        .map(|(_, n)| n.as_str())
}

/// Whether a JSON value is the one serde describes as `unexpected` ("string \"0.01\"",
/// "floating point `1.5`", "integer `3`", "boolean `true`", "map", "sequence", "null").
fn matches_unexpected(value: &serde_json::Value, unexpected: &str) -> bool {
    use serde_json::Value;
    let number = || backticked(unexpected).first().and_then(|n| n.parse::<f64>().ok());
    match value {
        Value::String(s) => unexpected == format!("string {s:?}"),
        Value::Bool(b) => unexpected == format!("boolean `{b}`"),
        Value::Number(n) => {
            (unexpected.starts_with("integer") || unexpected.starts_with("floating point")) && number() == n.as_f64()
        }
        Value::Null => unexpected == "null" || unexpected == "unit value",
        Value::Array(_) => unexpected == "sequence",
        Value::Object(_) => unexpected == "map",
    }
}

/// Every place below `value` (itself included, at path `at`) that `is_match` accepts, given its
/// path and its value.
fn find_places(
    value: &serde_json::Value,
    is_match: &dyn Fn(&[Step], &serde_json::Value) -> bool,
    at: &mut Vec<Step>,
    found: &mut Vec<Vec<Step>>,
) {
    if is_match(at, value) {
        found.push(at.clone());
    }
    let children: Vec<(Step, &serde_json::Value)> = match value {
        serde_json::Value::Object(map) => map.iter().map(|(k, v)| (Step::Key(k.clone()), v)).collect(),
        serde_json::Value::Array(items) => items.iter().enumerate().map(|(i, v)| (Step::Index(i), v)).collect(),
        _ => Vec::new(),
    };
    for (step, child) in children {
        at.push(step);
        find_places(child, is_match, at, found);
        at.pop();
    }
}

/// Serde loses the path inside internally tagged enums (`size`, `normal_model`, `shape`,
/// `region`): it reports the enum's path, and the position of the enum's end. Finds the one
/// place strictly below `path` that `is_match` accepts (`find_places`).
fn locate_below(
    text: &str,
    path: &[Step],
    is_match: &dyn Fn(&[Step], &serde_json::Value) -> bool,
) -> Option<Vec<Step>> {
    let root: serde_json::Value = serde_json::from_str(text).ok()?;
    let mut node = &root;
    for step in path {
        node = match step {
            Step::Key(k) => node.get(k)?,
            Step::Index(i) => node.get(*i)?,
        };
    }
    let mut found = Vec::new();
    find_places(node, is_match, &mut Vec::new(), &mut found);
    match found.as_slice() {
        [one] if !one.is_empty() => Some(path.iter().chain(one).cloned().collect()),
        _ => None,
    }
}

/// The field below `path` holding the offending value (`locate_below`).
fn locate_unexpected(text: &str, path: &[Step], unexpected: &str) -> Option<Vec<Step>> {
    locate_below(text, path, &|_, value| matches_unexpected(value, unexpected))
}

/// The position of `"key":` in `text` when the case holds it once (" at line L column C", as
/// serde words it), else nothing: where serde's own position is the enclosing enum's end.
fn key_position(text: &str, key: &str) -> String {
    let quoted = format!("\"{key}\"");
    let mut places =
        text.match_indices(&quoted).filter(|(at, _)| text[at + quoted.len()..].trim_start().starts_with(':'));
    match (places.next(), places.next()) {
        (Some((at, _)), None) => {
            let before = &text[..at];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |n| n + 1) + 1;
            format!(" at line {line} column {column}")
        }
        _ => String::new(),
    }
}

/// `key_position` of the field a path ends at (nothing for an array element).
fn last_key_position(text: &str, path: &[Step]) -> String {
    match path.last() {
        Some(Step::Key(key)) => key_position(text, key),
        _ => String::new(),
    }
}

/// Turns a serde error into a message naming the field, the problem and the fix.
fn parse_error(text: &str, file: &str, e: serde_path_to_error::Error<serde_json::Error>) -> InputError {
    use serde_path_to_error::Segment;
    let mut path = Vec::new();
    let mut known = true;
    for segment in e.path().iter() {
        match segment {
            Segment::Seq { index } => path.push(Step::Index(*index)),
            Segment::Map { key } => path.push(Step::Key(key.clone())),
            Segment::Enum { variant } => path.push(Step::Key(variant.clone())),
            Segment::Unknown => {
                known = false;
                path.push(Step::Key("?".into()));
            }
        }
    }
    let inner = e.into_inner();
    let full = inner.to_string();
    let position =
        if inner.line() > 0 { format!(" at line {} column {}", inner.line(), inner.column()) } else { String::new() };
    let message = full.strip_suffix(&position).unwrap_or(&full).to_string();
    let located = |path: &[Step]| {
        if path.is_empty() { file.to_string() } else { format!("{file}: field `{}`", path_text(path)) }
    };
    match inner.classify() {
        // serde_json reports an array longer than its field allows (a 4th coordinate) as a
        // syntax error, but at the field's path.
        serde_json::error::Category::Syntax if message == "trailing characters" && !path.is_empty() => {
            return InputError::new(
                located(&path),
                format!("has more elements than it allows{position}"),
                format!("give as many numbers as the field takes (three for a point or vector); {SCHEMA_HINT}"),
            );
        }
        serde_json::error::Category::Syntax | serde_json::error::Category::Eof => {
            return InputError::new(
                file,
                format!("is not valid JSON: {message}{position}"),
                "fix the syntax there (a missing comma, quote or bracket is the usual cause)",
            );
        }
        serde_json::error::Category::Io => {
            return InputError::new(file, format!("cannot be read: {message}"), "check the file");
        }
        serde_json::error::Category::Data => {}
    }

    if let Some(rest) = message.strip_prefix("unknown field ") {
        let names = backticked(rest);
        let given = names.first().cloned().unwrap_or_default();
        let expected = &names[names.len().min(1)..];
        // Serde's path ends at the unknown key in plain structs, at the enclosing tagged enum
        // (the key in it or in an object below it) in tagged enums.
        let (at, position) = if path.last() == Some(&Step::Key(given.clone())) {
            (path.clone(), position.clone())
        } else {
            let below = if known {
                locate_below(text, &path, &|at, _| at.last() == Some(&Step::Key(given.clone())))
            } else {
                None
            };
            let at = below.unwrap_or_else(|| path.iter().cloned().chain([Step::Key(given.clone())]).collect());
            let position = last_key_position(text, &at);
            (at, position)
        };
        let allowed = if expected.is_empty() {
            "no fields are allowed here".to_string()
        } else {
            format!("the fields here are {}", expected.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", "))
        };
        let fix = match closest(&given, expected) {
            Some(name) => format!("did you mean `{name}`? Field names are case-sensitive; {SCHEMA_HINT}"),
            None => format!("remove it or correct its name; {SCHEMA_HINT}"),
        };
        return InputError::new(located(&at), format!("unknown field ({allowed}){position}"), fix);
    }
    if let Some(rest) = message.strip_prefix("missing field ") {
        let name = backticked(rest).first().cloned().unwrap_or_default();
        let mut at = path.clone();
        at.push(Step::Key(name.clone()));
        let parent =
            if path.is_empty() { "the top level of the case".to_string() } else { format!("`{}`", path_text(&path)) };
        return InputError::new(
            located(&at),
            format!("is missing: this field is required{position}"),
            format!("add `{name}` to {parent}; {SCHEMA_HINT}"),
        );
    }
    if let Some(rest) = message.strip_prefix("unknown variant ") {
        let names = backticked(rest);
        let given = names.first().cloned().unwrap_or_default();
        let expected = &names[names.len().min(1)..];
        let list = expected.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ");
        let fix = match closest(&given, expected) {
            Some(name) => format!("did you mean `{name}`? The choices are {list}"),
            None => format!("use one of {list}"),
        };
        // A tag (`type`) is at the path; a plain enum field inside a tagged enum is below it.
        let exact = if known { locate_unexpected(text, &path, &format!("string {given:?}")) } else { None };
        let (at, position) = match exact {
            Some(at) => {
                let position = last_key_position(text, &at);
                (at, position)
            }
            None => (path.clone(), position.clone()),
        };
        return InputError::new(located(&at), format!("`{given}` is not one of the choices{position}"), fix);
    }
    for prefix in ["invalid type: ", "invalid value: "] {
        let Some(rest) = message.strip_prefix(prefix) else {
            continue;
        };
        let Some((unexpected, expected)) = rest.rsplit_once(", expected ") else {
            continue;
        };
        let exact = if known { locate_unexpected(text, &path, unexpected) } else { None };
        let (at, position) = match exact {
            Some(at) => {
                let position = last_key_position(text, &at);
                (at, position)
            }
            None => (path.clone(), position.clone()),
        };
        let numeric = ["f64", "f32", "u64", "u32", "usize", "integer", "number"].iter().any(|t| expected.contains(t));
        let quoted_number = unexpected
            .strip_prefix("string \"")
            .and_then(|s| s.strip_suffix('"'))
            .and_then(|s| s.trim().parse::<f64>().ok().map(|value| (s.trim(), value)));
        let fix = match quoted_number {
            Some((n, value)) if numeric && value.is_finite() => format!("write the number without quotes: {n}"),
            Some(_) if numeric => "give a finite number: JSON has no NaN or infinity".to_string(),
            _ => format!("give {}; {SCHEMA_HINT}", plain_type(expected)),
        };
        let problem = if prefix == "invalid type: " {
            format!("has the wrong type: expected {}, got {unexpected}{position}", plain_type(expected))
        } else {
            format!("has an invalid value: expected {expected}, got {unexpected}{position}")
        };
        return InputError::new(located(&at), problem, fix);
    }
    if let Some(name) = message.strip_prefix(DEFINED_TWICE) {
        return InputError::new(
            located(&path),
            format!("{name} is defined twice{position}"),
            "give each entry its own name (only one of the two definitions would be used)",
        );
    }
    if message.contains("untagged enum TimeStep") {
        return InputError::new(
            located(&path),
            format!("is neither a number of seconds nor \"auto\"{position}"),
            "give the time step in seconds, e.g. 1e-5, or \"auto\"",
        );
    }
    InputError::new(located(&path), format!("{message}{position}"), SCHEMA_HINT)
}
