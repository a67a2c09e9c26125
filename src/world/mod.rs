//! The case resolved to SI simulation inputs: contact constants per material pair, particle kinds,
//! walls, inflows, the binning grid and the time step.

pub mod inflow;
pub mod materials;
pub mod particles;
pub mod sizes;
pub mod walls;

use crate::case::{Arrangement, Case, CylinderContact, InflowRegion, InputError, NormalModel, TimeStep, WallShape};
use crate::grid::GridSpec;
use crate::layout::{
    BRIDGE_NONE, ContactParams, ContactSlot, FEATURE_DISC, FEATURE_FACE, FEATURE_INNER_FACE, MODEL_HERTZ,
    PRIMITIVE_CYLINDER, SimParams, WallContactSlot, WallPrimitive,
};
use crate::physics::capillary::rupture_distance;
use glam::{DVec3, Vec3};
use inflow::{FeedRate, InflowShape, InflowSource};
use materials::ContactTables;
use particles::{NewParticle, Particles};
use std::path::{Path, PathBuf};
use walls::WallSet;

/// Wall contacts one particle can hold at once (faces of a corner, a belt and a skirt...).
pub const WALL_SLOTS: u32 = 8;

/// A particle set resolved: material index, size distribution, density, moisture.
#[derive(Clone, Debug)]
pub struct ParticleKind {
    pub name: String,
    pub material: u32,
    pub size: crate::case::SizeDistribution,
    pub density: f64,
    /// Water mass per particle mass.
    pub liquid_fraction: f64,
}

/// Density of the bridge liquid, water [kg/m^3].
pub const WATER_DENSITY: f64 = 1000.0;

impl ParticleKind {
    /// Largest liquid volume one particle of this kind carries [m^3].
    pub fn max_liquid(&self) -> f64 {
        self.liquid_fraction * self.density / WATER_DENSITY * 4.0 / 3.0
            * std::f64::consts::PI
            * (0.5 * self.size.max_diameter()).powi(3)
    }
}

impl ParticleKind {
    /// Mass of a sphere of this kind of `radius` [kg].
    pub fn mass(&self, radius: f64) -> f64 {
        self.density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3)
    }

    /// Radius of the smallest spheres of this kind [m].
    pub fn min_radius(&self) -> f64 {
        0.5 * self.size.min_diameter()
    }

    pub fn particle(&self, position: Vec3, radius: f32, velocity: Vec3) -> NewParticle {
        let mass = self.mass(radius as f64) as f32;
        NewParticle {
            position,
            radius,
            velocity,
            mass,
            material: self.material,
            liquid: (mass as f64 * self.liquid_fraction / WATER_DENSITY) as f32,
        }
    }
}

/// How the time step was chosen, for `check` and the log.
#[derive(Clone, Debug)]
pub struct Timing {
    pub dt: f64,
    /// Linear: shortest contact duration π sqrt(m*/k); Hertz: Rayleigh time.
    pub critical_time: f64,
    pub dt_reason: String,
    pub end_time: f64,
    pub output_interval: f64,
    pub checkpoint_interval: f64,
}

impl Timing {
    /// Steps a run takes from time `from` to `to`: it stops at the step nearest to `to`, the first
    /// that reaches `to - dt / 2` (`run::drive`).
    pub fn steps_between(&self, from: f64, to: f64) -> u64 {
        ((to - from) / self.dt - 0.5).ceil().max(0.0) as u64
    }
}

pub struct World {
    /// The case as written (its coordinates the user's).
    pub case: Case,
    /// Where the simulation's origin lies in the case's coordinates (`internal_origin`): every
    /// position in the world and its states is relative to it; writers add it back.
    pub origin: DVec3,
    pub case_dir: PathBuf,
    pub file: String,
    pub params: SimParams,
    pub grid: GridSpec,
    pub contacts: ContactTables,
    pub walls: WallSet,
    pub material_names: Vec<String>,
    pub wall_material_names: Vec<String>,
    pub kinds: Vec<ParticleKind>,
    pub inflows: Vec<InflowSource>,
    /// Longest surface gap a liquid bridge can span before it ruptures [m] (0 when dry); the grid
    /// cells are at least the largest diameter plus this.
    pub bridge_reach: f32,
    /// Skin of the CPU stepper's Verlet neighbour list [m] (`grid::neighbours`).
    pub neighbour_skin: f32,
    pub timing: Timing,
    pub max_radius: f32,
    pub min_radius: f32,
    /// Particles placed by the fills at t = 0.
    pub initial: Particles,
    /// Estimated largest number of particles alive at once.
    pub particle_estimate: usize,
    pub warnings: Vec<String>,
}

impl World {
    pub fn contact_slots(&self) -> usize {
        self.params.contact_slots as usize
    }

    pub fn wall_slots(&self) -> usize {
        self.params.wall_slots as usize
    }

    /// Host memory of the state per particle [bytes].
    pub fn bytes_per_particle(&self) -> usize {
        5 * 16 + 8 + self.contact_slots() * size_of::<ContactSlot>() + self.wall_slots() * size_of::<WallContactSlot>()
    }

    pub fn grid_bytes(&self) -> usize {
        (self.grid.num_cells() + 1) * 4 * 2
            + self.walls.wall_cells.items.len() * (4 + size_of::<crate::layout::CellSurface>())
    }
}

/// Checkpoints closer than this many steps are warned about (each writes and syncs the state).
const CHECKPOINT_STEPS_WARNED: f64 = 100.0;

/// Most steps a case may ask for: 10¹⁰ steps of even a few particles run for weeks; more means a
/// unit is wrong somewhere (a stiffness in N/mm, a density in g/cm³, a time in ms).
const MAX_STEPS: f64 = 1e10;

/// Refuses dashpots faster than the time step: velocity Verlet integrates a dashpot of
/// coefficient c on a body of inertia m stably only while c dt / m < 2, and a dashpot that more
/// than stops in one step the motion it damps (c dt / m > 1) already makes it oscillate. The step
/// is chosen from the contact duration, which covers the normal and tangential dashpots but not
/// two others: the rolling dashpot c_r = 2 η_r sqrt(I_r k_r), which damps the relative spin
/// (inertia I_i I_j / (I_i + I_j) of the spins 2/5 m r², a particle's own against a wall), and the
/// viscous bridge force 6π η R*² v / S at its closest gap S = 0.01 R*
/// (`cpu::contacts::VISCOUS_MIN_SEPARATION`; at a wall the gap floor uses the wall contact's R*,
/// the force the sphere's radius). Checked for the smallest particles of every set against the
/// smallest and the largest of every set and against every wall primitive, with the R* of that
/// contact (a cylinder's curved surface, from both sides of a drum, and a roll's end disc,
/// `cpu::contacts::wall_contact_radius`) and the normal stiffness of a
/// linear pair, or of a Hertz pair at 5 % overlap (where a run stops).
fn check_dampers(
    kinds: &[ParticleKind],
    primitives: &[WallPrimitive],
    contacts: &ContactTables,
    names: (&[String], &[String]),
    dt: f64,
    file: &str,
) -> Result<(), InputError> {
    let (material_names, wall_material_names) = names;
    let (n_mat, n_wall) = (material_names.len(), wall_material_names.len());
    // The fastest of each dashpot: (c dt / inertia, the pair's value, particle set, pair).
    type Fastest = Option<(f64, f32, String, String)>;
    let (mut rolling, mut viscous): (Fastest, Fastest) = (None, None);
    let keep_fastest = |fastest: &mut Fastest, ratio: f64, value: f32, kind: &str, pair: &dyn Fn() -> String| {
        if ratio > 1.0 && fastest.as_ref().is_none_or(|f| ratio > f.0) {
            *fastest = Some((ratio, value, kind.to_string(), pair()));
        }
    };
    let harmonic = |a: f64, b: f64| a * b / (a + b);
    for kind in kinds {
        let r = kind.min_radius();
        let m = kind.mass(r);
        let mine = kind.material as usize;
        // A partner contact: its pair, name, R*, m*, rolling inertia I_r, spin inertia, and the radii
        // of the viscous force and of its gap floor.
        struct Partner<'p> {
            pair: &'p ContactParams,
            name: &'p str,
            r_eff: f64,
            m_eff: f64,
            rolling_inertia: f64,
            spin_inertia: f64,
            viscous_radius: f64,
            floor_radius: f64,
        }
        // Spin about the centre, and rolling about the contact point (`cpu::contacts`).
        let spin = |m: f64, r: f64| 0.4 * m * r * r;
        let lever = |m: f64, r: f64| spin(m, r) + m * r * r;
        let spheres = kinds.iter().flat_map(|other| {
            [other.min_radius(), 0.5 * other.size.max_diameter()].map(|r_j| {
                let m_j = other.mass(r_j);
                let r_eff = harmonic(r, r_j);
                Partner {
                    pair: &contacts.particle[mine * n_mat + other.material as usize],
                    name: &material_names[other.material as usize],
                    r_eff,
                    m_eff: harmonic(m, m_j),
                    rolling_inertia: harmonic(lever(m, r), lever(m_j, r_j)),
                    spin_inertia: harmonic(spin(m, r), spin(m_j, r_j)),
                    viscous_radius: r_eff,
                    floor_radius: r_eff,
                }
            })
        });
        // Every primitive's contact, and besides a cylinder's convex surface a roll's flat end
        // disc or a drum's concave inside.
        // A rim's R* lies between its curved surface's and r (`wall_contact_radius`), so the
        // surfaces and discs bound it.
        let walls = primitives.iter().flat_map(|prim| {
            let features: &[u32] = match (prim.kind, prim.c[1] > 0.5) {
                (PRIMITIVE_CYLINDER, false) => &[FEATURE_FACE, FEATURE_DISC],
                (PRIMITIVE_CYLINDER, true) => &[FEATURE_FACE, FEATURE_INNER_FACE],
                _ => &[FEATURE_FACE],
            };
            features.iter().map(move |&feature| (prim, feature))
        });
        let walls = walls.map(|(prim, feature)| {
            let w = prim.material as usize;
            // As a factor on r, which is exactly 1 for a plane or triangle (the offset matters
            // only on a rim).
            let factor =
                crate::cpu::contacts::wall_contact_radius(prim, feature, r as f32, glam::Vec3A::ZERO) / r as f32;
            let r_eff = r * factor as f64;
            Partner {
                pair: &contacts.wall[mine * n_wall + w],
                name: &wall_material_names[w],
                r_eff,
                m_eff: m,
                rolling_inertia: lever(m, r),
                spin_inertia: spin(m, r),
                viscous_radius: r,
                floor_radius: r_eff,
            }
        });
        for p in spheres.chain(walls) {
            let pair = || format!("`{}`–`{}`", material_names[mine], p.name);
            let stiffness = if p.pair.model == MODEL_HERTZ {
                2.0 * p.pair.normal_stiffness as f64 * (p.r_eff * 0.05 * r).sqrt()
            } else {
                p.pair.normal_stiffness as f64
            };
            let rolling_stiffness = 2.25 * stiffness * (p.pair.rolling_friction as f64 * p.r_eff).powi(2);
            let c_r = 2.0 * p.pair.rolling_damping as f64 * (p.rolling_inertia * rolling_stiffness).sqrt();
            keep_fastest(&mut rolling, c_r * dt / p.spin_inertia, p.pair.rolling_damping, &kind.name, &pair);
            if p.pair.bridge_law != BRIDGE_NONE {
                let closest = crate::cpu::contacts::VISCOUS_MIN_SEPARATION as f64 * p.floor_radius;
                let c =
                    6.0 * std::f64::consts::PI * p.pair.liquid_viscosity as f64 * p.viscous_radius.powi(2) / closest;
                keep_fastest(&mut viscous, c * dt / p.m_eff, p.pair.liquid_viscosity, &kind.name, &pair);
            }
        }
    }
    if let Some((ratio, eta_r, kind, pair)) = rolling {
        return Err(InputError::new(
            format!("{file}: the pair {pair}"),
            format!(
                "its rolling_damping η_r = {eta_r} would stop the relative spin of the smallest `{kind}` particles \
                 within one step (c_r dt / I = {ratio:.3e} > 1 at dt = {dt:.3e} s): explicit integration then adds \
                 energy"
            ),
            format!(
                "give a rolling_damping of at most {:.2e} for this pair, the tightest (1 is critical damping; 0.3 is \
                 usual), or a smaller time step",
                floor_significant(eta_r as f64 / ratio, 3)
            ),
        ));
    }
    if let Some((ratio, viscosity, kind, pair)) = viscous {
        return Err(InputError::new(
            format!("{file}: the pair {pair}"),
            format!(
                "its liquid viscosity {viscosity} Pa s would stop the approach of the smallest `{kind}` particles \
                 within one step at the closest gap of the viscous force, 1 % of R* (c dt / m* = {ratio:.3e} > 1 at \
                 dt = {dt:.3e} s): explicit integration then adds energy"
            ),
            format!(
                "give moisture.viscosity at most {:.2e} Pa s for this pair, the tightest (water: 1e-3), or a smaller \
                 time step",
                floor_significant(viscosity as f64 / ratio, 3)
            ),
        ));
    }
    Ok(())
}

/// The run must take at least one step and at most `MAX_STEPS`, and write at most a frame a step.
fn check_step_count(case: &Case, dt: f64, file: &str) -> Result<(), InputError> {
    let steps = case.time.end_time / dt;
    let field = |name: &str| format!("{file}: field `time.{name}`");
    // Not `steps > MAX_STEPS`: a NaN step count is refused too.
    if steps.is_nan() || steps > MAX_STEPS {
        return Err(InputError::new(
            field("end_time"),
            format!("{} s takes {steps:.3e} steps of dt = {dt:.3e} s, more than 1e10", case.time.end_time),
            "check the units of the stiffnesses or Young's moduli, densities, sizes and time_step (SI: N/m, Pa, kg/m^3, m, s)",
        ));
    }
    if steps < 1.0 {
        return Err(InputError::new(
            field("end_time"),
            format!("{} s is shorter than one time step, dt = {dt:.3e} s", case.time.end_time),
            "give a longer end_time, or check the units of the stiffnesses, densities and sizes",
        ));
    }
    if case.time.output_interval < dt {
        return Err(InputError::new(
            field("output_interval"),
            format!(
                "{} s is shorter than the time step, dt = {dt:.3e} s: every step would write a frame",
                case.time.output_interval
            ),
            format!("give an interval of at least {dt:.3e} s"),
        ));
    }
    Ok(())
}

/// `x` rounded down to `digits` significant digits, so an advised limit is never above the limit.
fn floor_significant(x: f64, digits: i32) -> f64 {
    let unit = 10f64.powi(x.log10().floor() as i32 - (digits - 1));
    (x / unit).floor() * unit
}

fn rayleigh_time(radius: f64, density: f64, youngs_modulus: f64, poisson: f64) -> f64 {
    // Rayleigh time Δt_R = π R sqrt(ρ/G) / (0.1631 ν + 0.8766) (Li, Xu & Thornton 2005).
    let shear_modulus = youngs_modulus / (2.0 * (1.0 + poisson));
    std::f64::consts::PI * radius * (density / shear_modulus).sqrt() / (0.1631 * poisson + 0.8766)
}

/// Particle densities below this [kg/m³] are warned about: likely a density in g/cm³.
pub const LIGHTEST_SOLID_DENSITY: f64 = 10.0;

/// Resolves a validated case. `case_dir` anchors relative file paths.
pub fn build(case: Case, case_dir: &Path, file: &str) -> Result<World, InputError> {
    let mut warnings = Vec::new();
    let material_names: Vec<String> = case.materials.keys().cloned().collect();
    let wall_material_names: Vec<String> = case.wall_materials.keys().cloned().collect();
    let contacts = materials::resolve(&case, file)?;
    for (name, m) in &case.materials {
        if let Some(density) = m.density.filter(|&rho| rho < LIGHTEST_SOLID_DENSITY) {
            warnings.push(format!(
                "materials.{name}.density = {density} kg/m³ is lighter than any solid particle (expanded polystyrene \
                 beads are about 15): densities are in kg/m³, so {density} g/cm³ is {} kg/m³",
                density * 1000.0
            ));
        }
    }
    let kinds: Vec<ParticleKind> = case
        .particle_sets
        .iter()
        .map(|s| {
            let m = &case.materials[&s.material];
            ParticleKind {
                name: s.name.clone(),
                material: material_names.iter().position(|n| *n == s.material).unwrap() as u32,
                size: s.size.clone(),
                density: m.density.unwrap_or(0.0),
                liquid_fraction: m.moisture.as_ref().and_then(|w| w.water_content_wt_pct).map_or(0.0, |w| w / 100.0),
            }
        })
        .collect();
    let max_radius = kinds.iter().map(|k| 0.5 * k.size.max_diameter()).fold(0.0, f64::max);
    let min_radius = kinds.iter().map(|k| 0.5 * k.size.min_diameter()).fold(f64::MAX, f64::min);
    // A drum's concave contact radius, r sqrt(R / (R - r)), exists for particles narrower than it.
    for (i, wall) in case.walls.iter().enumerate() {
        if let WallShape::Cylinder { radius, contact: CylinderContact::Inside, .. } = wall.shape
            && radius <= max_radius
        {
            return Err(InputError::new(
                format!("{file}: field `walls[{i}].shape.radius`"),
                format!(
                    "the drum's radius, {radius} m, is not larger than the largest particle radius, {max_radius} m"
                ),
                "check the radius's unit (m), or make the cylinder a roll (\"contact\": \"outside\")",
            ));
        }
    }
    // The farthest a liquid bridge holds two surfaces apart: a bridge takes at most half of each
    // particle's liquid (`physics::capillary::bridge_share`), so its volume is at most the largest
    // particle's liquid, and it ruptures at S_c(V, θ).
    let wet = contacts.particle.iter().chain(&contacts.wall).filter(|t| t.bridge_law != BRIDGE_NONE);
    let widest_angle = wet.map(|t| t.contact_angle).fold(None, |m: Option<f32>, t| Some(m.map_or(t, |m| m.max(t))));
    let max_liquid = kinds.iter().map(ParticleKind::max_liquid).fold(0.0, f64::max);
    let bridge_reach = widest_angle.map_or(0.0, |theta| rupture_distance(max_liquid as f32, theta)) as f64;

    // Time step: the shortest critical time over every particle kind and its partners.
    let mut critical = f64::MAX;
    let mut reason = String::new();
    let n_mat = material_names.len();
    let n_wall = wall_material_names.len();
    for kind in &kinds {
        let r = kind.min_radius();
        let m = kind.mass(r);
        match &case.materials[&material_names[kind.material as usize]].normal_model {
            NormalModel::Linear { .. } => {
                let pp = (0..n_mat)
                    .map(|j| (contacts.particle[kind.material as usize * n_mat + j].normal_stiffness as f64, 0.5 * m));
                let pw = (0..n_wall)
                    .map(|w| (contacts.wall[kind.material as usize * n_wall + w].normal_stiffness as f64, m));
                for (k, m_eff) in pp.chain(pw) {
                    let t = std::f64::consts::PI * (m_eff / k).sqrt();
                    if t < critical {
                        critical = t;
                        reason = format!(
                            "contact duration π sqrt(m*/k_n) = {t:.3e} s of the smallest `{}` particles",
                            kind.name
                        );
                    }
                }
            }
            NormalModel::Hertz { youngs_modulus, poisson_ratio } => {
                let t = rayleigh_time(r, kind.density, *youngs_modulus, *poisson_ratio);
                if t < critical {
                    critical = t;
                    reason = format!(
                        "Rayleigh time π R sqrt(ρ/G)/(0.1631ν + 0.8766) = {t:.3e} s of the smallest `{}` particles",
                        kind.name
                    );
                }
            }
        }
    }
    let dt = match case.time.time_step {
        TimeStep::Fixed(dt) => {
            if dt > 0.2 * critical {
                return Err(InputError::new(
                    format!("{file}: field `time.time_step`"),
                    format!("dt = {dt:.3e} s is above the stability limit 0.2 × {critical:.3e} s (from the {reason})"),
                    format!("use at most {:.2e} s, or \"auto\"", floor_significant(0.2 * critical, 3)),
                ));
            }
            reason = format!("fixed by the case ({:.1} steps per critical time: {reason})", critical / dt);
            dt
        }
        TimeStep::Auto(_) => {
            let f = case.time.time_step_fraction;
            reason = format!("auto: {f} × {reason}");
            f * critical
        }
    };
    check_step_count(&case, dt, file)?;
    for (i, inflow) in case.inflows.iter().enumerate() {
        if inflow.start >= case.time.end_time {
            warnings.push(format!(
                "inflows[{i}] starts at t = {} s, not before time.end_time = {} s: it inserts nothing",
                inflow.start, case.time.end_time
            ));
        }
    }

    // Positions are f32 (physics.md, section 8): a domain far from the origin is simulated about
    // `origin`, and everything placed is moved by -origin; names and messages keep the case's own.
    let origin = internal_origin(&case.domain);
    let geometry = case.translated((-origin).to_array());
    let domain_min = DVec3::from(geometry.domain.min);
    let domain_max = DVec3::from(geometry.domain.max);
    let grid = GridSpec::covering(domain_min.as_vec3(), domain_max.as_vec3(), (2.0 * max_radius + bridge_reach) as f32);
    let grid_bytes = (grid.num_cells() as u64 + 1) * 8;
    if grid_bytes > case.numerics.max_grid_memory {
        return Err(InputError::new(
            format!("{file}: field `domain`"),
            format!(
                "the binning grid would need {} cells ({:.1} GiB) for cells of {:.3e} m (the largest diameter, plus the longest liquid bridge)",
                grid.num_cells(),
                grid_bytes as f64 / (1u64 << 30) as f64,
                grid.cell_size
            ),
            "shrink the domain to the region the particles can reach, or raise numerics.max_grid_memory",
        ));
    }

    let wall_index = |name: &str| wall_material_names.iter().position(|n| n == name).unwrap() as u32;
    let ctx = walls::WallContext {
        case_dir,
        file,
        domain_min: domain_min.as_vec3(),
        domain_max: domain_max.as_vec3(),
        origin,
        min_radius,
        wall_material_index: &wall_index,
    };
    let mut wall_set = walls::build(&geometry.walls, &ctx, &mut warnings)?;
    (wall_set.wall_cells, wall_set.cell_surfaces) =
        walls::bin_walls(&wall_set.primitives, &grid, (max_radius + bridge_reach) as f32);
    check_dampers(&kinds, &wall_set.primitives, &contacts, (&material_names, &wall_material_names), dt, file)?;

    let mut inflows = Vec::new();
    for (i, inflow) in geometry.inflows.iter().enumerate() {
        let kind = case.particle_sets.iter().position(|s| s.name == inflow.particle_set).unwrap();
        let shape = match &inflow.region {
            InflowRegion::Box { min, max } => InflowShape::Box { min: DVec3::from(*min), max: DVec3::from(*max) },
            InflowRegion::StlFace { file: stl, transform } => {
                let field = format!("inflows[{i}].region");
                let domain_size = (domain_max - domain_min).length() as f32;
                let loaded = walls::load_case_stl(
                    &case_dir.join(stl),
                    transform,
                    &field,
                    domain_size,
                    min_radius,
                    &mut warnings,
                )?;
                let triangles: Vec<[DVec3; 3]> = loaded.triangles.iter().map(|t| t.map(|v| v.as_dvec3())).collect();
                let normal_sum: DVec3 = triangles.iter().map(|[a, b, c]| (*b - *a).cross(*c - *a)).sum();
                let normal = normal_sum.normalize_or_zero();
                let planar = triangles.iter().flatten().all(|p| {
                    (*p - triangles[0][0]).dot(normal).abs() < 1e-6 * (1.0 + walls::extent(&loaded.triangles) as f64)
                });
                if normal == DVec3::ZERO || !planar {
                    return Err(InputError::new(
                        format!("{file}: field `inflows[{i}].region.file`"),
                        "is not a planar face",
                        "export only the flat face the material enters through",
                    ));
                }
                let (lo, hi) = walls::bounds(&loaded.triangles);
                if lo.as_dvec3().cmplt(domain_min).any() || hi.as_dvec3().cmpgt(domain_max).any() {
                    // In the case's own precision: the face's in f32, the domain's as written.
                    let point = |p: [String; 3]| format!("({}, {}, {})", p[0], p[1], p[2]);
                    return Err(InputError::new(
                        format!("{} ({field}.file)", case_dir.join(stl).display()),
                        format!(
                            "the face, from {} to {} m, is not inside the domain, {} to {} m",
                            point((lo.as_dvec3() + origin).as_vec3().to_array().map(|c| c.to_string())),
                            point((hi.as_dvec3() + origin).as_vec3().to_array().map(|c| c.to_string())),
                            point(case.domain.min.map(|c| c.to_string())),
                            point(case.domain.max.map(|c| c.to_string()))
                        ),
                        format!(
                            "move the face with {field}.transform.translation (and set its scale to 0.001 if the STL \
                             is in mm), or enlarge the domain"
                        ),
                    ));
                }
                // Particles start one radius off the face along its normal: inside the domain.
                let offset = normal * 0.5 * kinds[kind].size.max_diameter();
                let (lo, hi) = (lo.as_dvec3() + offset, hi.as_dvec3() + offset);
                if lo.cmplt(domain_min).any() || hi.cmpgt(domain_max).any() {
                    return Err(InputError::new(
                        format!("{} ({field}.file)", case_dir.join(stl).display()),
                        format!(
                            "particles start one radius off the face along its normal ({:.3}, {:.3}, {:.3}), from \
                             the vertex order by the right-hand rule, and there they are outside the domain",
                            normal.x, normal.y, normal.z
                        ),
                        "reverse the face's vertex order if its normal points out of the domain, or move the face \
                         a particle radius inside the domain",
                    ));
                }
                let mut cumulative_area = Vec::with_capacity(triangles.len());
                let mut total = 0.0;
                for [a, b, c] in &triangles {
                    total += 0.5 * (*b - *a).cross(*c - *a).length();
                    cumulative_area.push(total);
                }
                InflowShape::Face { triangles, cumulative_area, normal }
            }
        };
        inflows.push(InflowSource {
            kind,
            shape,
            rate: match (inflow.mass_rate, inflow.count_rate) {
                (Some(r), _) => FeedRate::MassPerSecond(r),
                (_, Some(r)) => FeedRate::CountPerSecond(r),
                _ => unreachable!("validated: one rate is given"),
            },
            start: inflow.start,
            stop: inflow.stop,
            total_mass: inflow.total_mass,
            velocity: DVec3::from(inflow.velocity),
            velocity_spread: inflow.velocity_spread,
            seed: inflow.seed,
        });
    }

    let size_ratio = max_radius / min_radius;
    // Neighbours of radius r around a sphere of R: ~0.907 × 4 (1 + R/r)² (circle packing on the
    // sphere of radius R + r); 16 covers monodisperse beds (kissing number 12).
    let default_slots = ((3.63 * (1.0 + size_ratio).powi(2)).ceil() as u32).clamp(16, 128);
    let contact_slots = case.numerics.contact_slots.unwrap_or(default_slots);

    let mut initial = Particles::default();
    let mut next_id = 0u32;
    for (set_index, (set, kind)) in geometry.particle_sets.iter().zip(&kinds).enumerate() {
        if let Some(fill) = &set.fill {
            let (lo, hi) = (DVec3::from(fill.min), DVec3::from(fill.max));
            let v = fill.velocity.map_or(Vec3::ZERO, |v| DVec3::from(v).as_vec3());
            // A fill may enclose walls (a box around a bin): its sites that overlap one stay empty.
            let skipped = std::cell::Cell::new(0usize);
            let first_wall = std::cell::Cell::new(None);
            let overlaps_wall = |p: DVec3, r: f64| match wall_set.overlapped_by(&grid, p.as_vec3(), r as f32) {
                Some(wall) => {
                    skipped.set(skipped.get() + 1);
                    first_wall.set(first_wall.get().or(Some(wall)));
                    true
                }
                None => false,
            };
            let placed = match fill.arrangement {
                Arrangement::Lattice => {
                    let spacing = fill.spacing.unwrap_or(1.1 * kind.size.max_diameter());
                    if spacing < kind.size.max_diameter() {
                        return Err(InputError::new(
                            format!("{file}: field `particle_sets[{set_index}].fill.spacing`"),
                            format!(
                                "{spacing} m is below the largest diameter {} m: lattice particles would overlap",
                                kind.size.max_diameter()
                            ),
                            "use a spacing of at least the largest diameter (1.1 × is the default)",
                        ));
                    }
                    inflow::lattice_fill(kind, lo, hi, spacing, fill.count, v, fill.seed, &overlaps_wall)
                }
                Arrangement::Random => {
                    inflow::random_fill(kind, lo, hi, fill.count.unwrap_or(0), v, fill.seed, &overlaps_wall)
                }
            };
            if let Some(wall) = first_wall.get() {
                let what = match fill.arrangement {
                    Arrangement::Lattice => format!("{} lattice sites overlap walls and stay empty", skipped.get()),
                    Arrangement::Random => {
                        format!("{} random positions overlapped walls and were drawn again", skipped.get())
                    }
                };
                warnings.push(format!(
                    "particle set `{}`: {what} (the first wall `{}`)",
                    set.name, geometry.walls[wall as usize].name
                ));
            }
            if placed.is_empty() {
                warnings.push(format!(
                    "particle set `{}`: the fill places no particle (its count is 0, or its box is narrower \
                     than one lattice spacing plus a diameter)",
                    set.name
                ));
            } else if let Some(asked) = fill.count
                && placed.len() < asked
            {
                warnings.push(format!(
                    "particle set `{}`: the fill box holds only {} of the {asked} particles asked for",
                    set.name,
                    placed.len()
                ));
            }
            for p in placed {
                initial.push(p, next_id, contact_slots as usize, WALL_SLOTS as usize);
                next_id += 1;
            }
        }
    }
    // An inflow asking for more in one insertion than its region holds at once, even packed
    // densely, cannot keep up from the start (a slower shortfall is reported as the run finds it).
    let insertion = case.numerics.insert_interval as f64 * dt;
    for (i, s) in inflows.iter().enumerate() {
        let kind = &kinds[s.kind];
        let (asked, most) = (s.count_rate(kind) * insertion, s.capacity(kind.min_radius()));
        if asked > most {
            warnings.push(format!(
                "inflows[{i}] asks for {:.0} particles an insertion (every {} steps), more than its region \
                 holds at once even packed as densely as spheres go ({:.0}): it will insert far less than asked; \
                 lower the rate, enlarge the region or insert more often (numerics.insert_interval)",
                asked,
                case.numerics.insert_interval,
                most.floor(),
            ));
        }
    }
    let inflow_count: f64 = inflows
        .iter()
        .map(|s| {
            let kind = &kinds[s.kind];
            let duration = s.stop.unwrap_or(case.time.end_time).min(case.time.end_time) - s.start;
            let by_rate = s.count_rate(kind) * duration;
            let by_mass = s.total_mass.map_or(f64::MAX, |m| m / kind.size.mean_mass(kind.density));
            by_rate.min(by_mass).max(0.0)
        })
        .sum();
    let particle_estimate = case.numerics.max_particles.unwrap_or(initial.len() + inflow_count.ceil() as usize);

    let params = SimParams {
        gravity: DVec3::from(case.time.gravity).as_vec3().into(),
        dt: dt as f32,
        domain_min: domain_min.as_vec3().into(),
        cell_size: grid.cell_size,
        domain_max: domain_max.as_vec3().into(),
        num_particles: initial.len() as u32,
        grid_origin: grid.origin.into(),
        num_materials: n_mat as u32,
        grid_dims: grid.dims,
        num_wall_materials: n_wall as u32,
        num_primitives: wall_set.primitives.len() as u32,
        contact_slots,
        wall_slots: WALL_SLOTS,
        step: 0,
        listing_reach: listing_reach(bridge_reach, max_radius, domain_min.abs().max(domain_max.abs()).max_element()),
        ..SimParams::default()
    };
    let checkpoint_interval = case.time.checkpoint_interval.unwrap_or(10.0 * case.time.output_interval);
    if checkpoint_interval < CHECKPOINT_STEPS_WARNED * dt {
        warnings.push(format!(
            "time.checkpoint_interval = {checkpoint_interval} s{} is {:.0} steps: every checkpoint writes the whole state \
             and waits for the disk, which slows the run down; checkpoint every {CHECKPOINT_STEPS_WARNED} steps or \
             more ({:.3e} s)",
            if case.time.checkpoint_interval.is_none() { " (its default, 10 × output_interval)" } else { "" },
            (checkpoint_interval / dt).max(1.0),
            CHECKPOINT_STEPS_WARNED * dt
        ));
    }
    let timing = Timing {
        dt,
        critical_time: critical,
        dt_reason: reason,
        end_time: case.time.end_time,
        output_interval: case.time.output_interval,
        checkpoint_interval,
    };
    let neighbour_skin = case.numerics.neighbour_skin.unwrap_or(DEFAULT_SKIN_DIAMETERS * 2.0 * min_radius) as f32;
    Ok(World {
        case,
        origin,
        case_dir: case_dir.to_path_buf(),
        file: file.to_string(),
        params,
        grid,
        contacts,
        walls: wall_set,
        material_names,
        wall_material_names,
        kinds,
        inflows,
        timing,
        max_radius: max_radius as f32,
        bridge_reach: bridge_reach as f32,
        neighbour_skin,
        min_radius: min_radius as f32,
        initial,
        particle_estimate,
        warnings,
    })
}

/// `SimParams::listing_reach`: the longest liquid bridge with 0.1 % to spare, plus what the
/// centres' residuals can move a pair closer than their f32 centres say (the GPU's scan leaves
/// the residuals out): each residual is at most half a unit in the last place of a coordinate,
/// 2^-24 of the largest, `largest_coordinate` (internal), so a pair's at most 2^-23 of it per
/// axis; 2^-19 of it, and of the largest diameter for the roundings of the test, covers both
/// with room.
fn listing_reach(bridge_reach: f64, max_radius: f64, largest_coordinate: f64) -> f32 {
    (bridge_reach * (1.0 + 1e-3) + (largest_coordinate + 2.0 * max_radius) * 2f64.powi(-19)) as f32
}

/// Where the simulation puts its origin, in case coordinates: 0, unless the domain's centre is
/// farther from the origin than the domain's diagonal (CAD plant coordinates, say), then that
/// centre rounded to whole metres. Positions are f32 and resolve 2^-24 of their magnitude.
pub fn internal_origin(domain: &crate::case::Domain) -> DVec3 {
    let (min, max) = (DVec3::from(domain.min), DVec3::from(domain.max));
    let centre = 0.5 * (min + max);
    if centre.length() > (max - min).length() { centre.round() } else { DVec3::ZERO }
}

/// Default Verlet skin in smallest diameters: LIGGGHTS' benchmark input uses 0.2 d too. A wider
/// skin rebuilds less often but lists more pairs that do not touch.
pub const DEFAULT_SKIN_DIAMETERS: f64 = 0.2;

/// Loads, validates and resolves a case file.
pub fn load(path: &Path) -> Result<World, InputError> {
    let case = crate::case::load(path)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    build(case, dir, &path.display().to_string())
}
