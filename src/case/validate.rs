//! Range checks on a parsed case. Each error names the field path and how to fix it.

use super::*;
use crate::output::csv::number_text as number;

/// The smallest of a box's three extents.
fn narrowest_extent(min: &Vec3, max: &Vec3) -> f64 {
    (0..3).map(|k| max[k] - min[k]).fold(f64::MAX, f64::min)
}

/// Longest name of a wall or particle set: a wall's mesh file is `wall_NN_<name>.vtp`, and file
/// systems allow 255 bytes a file name.
const MAX_NAME_CHARS: usize = 100;

struct Checker<'a> {
    file: &'a str,
}

impl Checker<'_> {
    fn fail(&self, field: &str, problem: impl Into<String>, fix: impl Into<String>) -> InputError {
        InputError::new(format!("{}: field `{field}`", self.file), problem, fix)
    }

    /// A finite positive `value` outside the `range` of f32 a field allows: a unit slip.
    fn beyond_single_precision(&self, field: &str, value: f64, range: &str, unit: &str) -> InputError {
        self.fail(
            field,
            format!("{} is beyond single precision ({range}), which the simulation computes in", number(value)),
            format!("give the value in {unit}: check its unit"),
        )
    }

    /// A positive value the simulation can hold: it computes in f32, where a value beyond f32's
    /// normal range becomes 0 or infinite (and its products worse).
    fn positive(&self, field: &str, value: f64, unit: &str) -> Result<(), InputError> {
        let single_precision = f32::MIN_POSITIVE as f64..=f32::MAX as f64;
        if single_precision.contains(&value) {
            Ok(())
        } else if value.is_finite() && value > 0.0 {
            Err(self.beyond_single_precision(field, value, "1.2e-38 to 3.4e38", unit))
        } else {
            Err(self.fail(
                field,
                format!("must be positive and finite, got {}", number(value)),
                format!("give a value > 0 in {unit}"),
            ))
        }
    }

    /// A count that must be at least 1.
    fn at_least_one(&self, field: &str, value: u32, fix: &str) -> Result<(), InputError> {
        if value >= 1 { Ok(()) } else { Err(self.fail(field, "is 0", fix)) }
    }

    fn non_negative(&self, field: &str, value: f64) -> Result<(), InputError> {
        if (0.0..=f32::MAX as f64).contains(&value) {
            Ok(())
        } else if value.is_finite() && value > 0.0 {
            Err(self.beyond_single_precision(field, value, "at most 3.4e38", "SI units"))
        } else {
            Err(self.fail(field, format!("must be zero or positive, got {}", number(value)), "give a value >= 0"))
        }
    }

    /// A signed value the simulation can hold in f32 (a speed, a rate of turn).
    fn finite(&self, field: &str, value: f64, unit: &str) -> Result<(), InputError> {
        if value.abs() <= f32::MAX as f64 {
            Ok(())
        } else {
            Err(self.beyond_single_precision(field, value.abs(), "magnitudes up to 3.4e38", unit))
        }
    }

    fn finite_vec(&self, field: &str, v: &Vec3) -> Result<(), InputError> {
        // Finite in f32, which the simulation computes in.
        if v.iter().all(|x| x.abs() <= f32::MAX as f64) {
            Ok(())
        } else {
            let shown: Vec<String> = v.iter().map(|&x| number(x)).collect();
            Err(self.fail(
                field,
                format!("has a component beyond single precision: [{}]", shown.join(", ")),
                "give three finite numbers, in SI units",
            ))
        }
    }

    /// A direction: finite and not zero once normalised in f32 (the simulation's precision).
    fn direction(&self, field: &str, v: &Vec3, fix: &str) -> Result<(), InputError> {
        self.finite_vec(field, v)?;
        let length = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let unit = v.map(|x| (x / length) as f32);
        if length > 0.0 && unit.iter().map(|x| x * x).sum::<f32>() > 0.5 {
            Ok(())
        } else {
            Err(self.fail(field, "is the zero vector", fix))
        }
    }

    /// A name: not empty, and distinct from the `earlier` ones also as it appears in file and
    /// column names (`file_safe`).
    fn name<'n>(
        &self,
        field: &str,
        name: &str,
        mut earlier: impl Iterator<Item = &'n String>,
        fix: &str,
    ) -> Result<(), InputError> {
        if name.is_empty() {
            return Err(self.fail(field, "is empty", fix));
        }
        let length = name.chars().count();
        if length > MAX_NAME_CHARS {
            return Err(self.fail(
                field,
                format!("is {length} characters long; names end up in file names and columns"),
                format!("give a name of at most {MAX_NAME_CHARS} characters"),
            ));
        }
        if let Some(other) = earlier.find(|other| file_safe(other) == file_safe(name)) {
            let problem = if other == name {
                format!("`{name}` is used twice")
            } else {
                format!("`{name}` and `{other}` are the same name in files and columns (`{}`)", file_safe(name))
            };
            return Err(self.fail(field, problem, fix));
        }
        Ok(())
    }

    fn restitution(&self, field: &str, e: f64) -> Result<(), InputError> {
        if e > 0.0 && e <= 1.0 {
            Ok(())
        } else {
            Err(self.fail(
                field,
                format!("restitution {} is outside (0, 1]", number(e)),
                "give a coefficient of restitution with 0 < e <= 1",
            ))
        }
    }

    fn box_ok(&self, field: &str, min: &Vec3, max: &Vec3) -> Result<(), InputError> {
        self.finite_vec(&format!("{field}.min"), min)?;
        self.finite_vec(&format!("{field}.max"), max)?;
        if (0..3).all(|i| max[i] > min[i]) {
            Ok(())
        } else {
            Err(self.fail(
                field,
                format!("max {max:?} is not above min {min:?} on every axis"),
                "make each max component larger than min",
            ))
        }
    }

    /// A box that particles are placed in must be wider than the largest of them in every direction
    /// (a centre is kept a radius from its faces; in a narrower box a sphere would stick out).
    fn holds_particles(&self, field: &str, min: &Vec3, max: &Vec3, diameter: f64) -> Result<(), InputError> {
        let narrowest = narrowest_extent(min, max);
        if narrowest >= diameter {
            return Ok(());
        }
        Err(self.fail(
            field,
            format!("is {narrowest:.3e} m wide, narrower than its largest particle ({diameter:.3e} m)"),
            "make the box at least one largest diameter wide in x, y and z",
        ))
    }

    fn inside_domain(&self, field: &str, min: &Vec3, max: &Vec3, domain: &Domain) -> Result<(), InputError> {
        if (0..3).all(|i| min[i] >= domain.min[i] && max[i] <= domain.max[i]) {
            Ok(())
        } else {
            Err(self.fail(
                field,
                format!("box {min:?}..{max:?} is not inside the domain {:?}..{:?}", domain.min, domain.max),
                "move the box inside the domain or enlarge the domain",
            ))
        }
    }

    fn transform(&self, field: &str, t: &Transform) -> Result<(), InputError> {
        if !(t.scale.is_finite() && t.scale > 0.0) {
            return Err(self.fail(
                &format!("{field}.scale"),
                format!("must be positive and finite, got {}", t.scale),
                "give the factor from file units to metres: 1 for metres, 0.001 for millimetres",
            ));
        }
        self.finite_vec(&format!("{field}.rotation_deg"), &t.rotation_deg)?;
        self.finite_vec(&format!("{field}.translation"), &t.translation)
    }

    fn material(&self, field: &str, m: &Material, particle: bool) -> Result<(), InputError> {
        match m.density {
            // A wall material ignores its density, but a nonsensical one is still an error.
            Some(rho) => self.positive(&format!("{field}.density"), rho, "kg/m^3")?,
            None if particle => {
                return Err(self.fail(
                    &format!("{field}.density"),
                    "is missing",
                    "give the particle density in kg/m^3",
                ));
            }
            None => {}
        }
        match m.normal_model {
            NormalModel::Linear { stiffness } => {
                self.positive(&format!("{field}.normal_model.stiffness"), stiffness, "N/m")?
            }
            NormalModel::Hertz { youngs_modulus, poisson_ratio } => {
                self.positive(&format!("{field}.normal_model.youngs_modulus"), youngs_modulus, "Pa")?;
                if !(poisson_ratio > -1.0 && poisson_ratio < 0.5) {
                    return Err(self.fail(
                        &format!("{field}.normal_model.poisson_ratio"),
                        format!("{poisson_ratio} is outside (-1, 0.5)"),
                        "give a Poisson ratio such as 0.25 or 0.3",
                    ));
                }
            }
        }
        if let Some(r) = m.tangential_stiffness_ratio {
            self.positive(&format!("{field}.tangential_stiffness_ratio"), r, "k_t/k_n")?;
        }
        self.restitution(&format!("{field}.restitution"), m.restitution)?;
        self.non_negative(&format!("{field}.friction"), m.friction)?;
        self.non_negative(&format!("{field}.rolling_friction"), m.rolling_friction)?;
        self.non_negative(&format!("{field}.rolling_damping"), m.rolling_damping)?;
        if let Some(w) = &m.moisture {
            let f = format!("{field}.moisture");
            match (w.water_content_wt_pct, particle) {
                (None, true) => {
                    return Err(self.fail(
                        &format!("{f}.water_content_wt_pct"),
                        "is missing",
                        "give the water content in mass percent of the particle, e.g. 5",
                    ));
                }
                (Some(_), false) => {
                    return Err(self.fail(
                        &format!("{f}.water_content_wt_pct"),
                        "is given for a wall material",
                        "walls carry no liquid: leave it out and give only contact_angle_deg (the wall's wettability)",
                    ));
                }
                (Some(wt), true) if !(0.0..=50.0).contains(&wt) => {
                    return Err(self.fail(
                        &format!("{f}.water_content_wt_pct"),
                        format!("{wt} is outside 0..50 %"),
                        "give the water content in mass percent",
                    ));
                }
                _ => {}
            }
            if !particle {
                // The liquid is the particles': a wall's moisture is its wettability only.
                let liquid_fields = [
                    ("surface_tension", w.surface_tension != default_surface_tension()),
                    ("viscosity", w.viscosity != 0.0),
                    ("bridge_force_law", w.bridge_force_law != BridgeForceLaw::default()),
                ];
                if let Some((name, _)) = liquid_fields.iter().find(|(_, given)| *given) {
                    return Err(self.fail(
                        &format!("{f}.{name}"),
                        "is given for a wall material",
                        "the liquid of a bridge is the particles': give it in the particle material's moisture, and on \
                         a wall only contact_angle_deg and asperity_height",
                    ));
                }
            }
            self.positive(&format!("{f}.surface_tension"), w.surface_tension, "N/m")?;
            self.non_negative(&format!("{f}.viscosity"), w.viscosity)?;
            self.non_negative(&format!("{f}.asperity_height"), w.asperity_height)?;
            let limit = if particle { 90.0 } else { 180.0 };
            if !(0.0..limit).contains(&w.contact_angle_deg) {
                return Err(self.fail(
                    &format!("{f}.contact_angle_deg"),
                    format!("{} is outside 0..{limit} degrees", w.contact_angle_deg),
                    if particle {
                        "a wetting liquid has a contact angle below 90 degrees"
                    } else {
                        "give the wall's contact angle in degrees (90 or more: the wall is not wetted, no bridges)"
                    },
                ));
            }
        }
        Ok(())
    }

    fn size(&self, field: &str, size: &SizeDistribution) -> Result<(), InputError> {
        let radius_fix = "a diameter must be a positive length in metres";
        match size {
            SizeDistribution::Constant { diameter } => self
                .positive(&format!("{field}.diameter"), *diameter, "m")
                .map_err(|e| InputError { fix: radius_fix.into(), ..e }),
            SizeDistribution::Uniform { min, max } | SizeDistribution::Normal { min, max, .. } => {
                self.positive(&format!("{field}.min"), *min, "m")?;
                self.positive(&format!("{field}.max"), *max, "m")?;
                if max < min {
                    return Err(self.fail(field, format!("max {max} is below min {min}"), "swap min and max"));
                }
                if let SizeDistribution::Normal { mean, std_dev, .. } = size {
                    self.positive(&format!("{field}.mean"), *mean, "m")?;
                    self.non_negative(&format!("{field}.std_dev"), *std_dev)?;
                    // A mean outside [min, max] is a sieved cut of a wider distribution; one so far
                    // outside that draws almost never land inside is a unit slip.
                    let outside = (min - mean).max(mean - max).max(0.0);
                    if outside > 3.0 * std_dev {
                        return Err(self.fail(
                            &format!("{field}.mean"),
                            format!(
                                "{} m lies more than 3 standard deviations ({} m) outside [min, max] = [{}, {}] m: \
                                 almost no draw lands in the range",
                                number(*mean),
                                number(*std_dev),
                                number(*min),
                                number(*max)
                            ),
                            "give the mean and std_dev of the distribution that is cut to [min, max], in metres",
                        ));
                    }
                }
                Ok(())
            }
            SizeDistribution::Discrete { sizes } => {
                if sizes.is_empty() {
                    return Err(self.fail(
                        &format!("{field}.sizes"),
                        "is empty",
                        "list at least one diameter with its mass fraction",
                    ));
                }
                for (i, s) in sizes.iter().enumerate() {
                    self.positive(&format!("{field}.sizes[{i}].diameter"), s.diameter, "m")?;
                    self.non_negative(&format!("{field}.sizes[{i}].mass_fraction"), s.mass_fraction)?;
                }
                if sizes.iter().map(|s| s.mass_fraction).sum::<f64>() <= 0.0 {
                    return Err(self.fail(
                        &format!("{field}.sizes"),
                        "mass fractions sum to zero",
                        "give positive mass fractions",
                    ));
                }
                Ok(())
            }
        }
    }
}

/// Names for a fix hint: "`a`, `b`", or "none defined".
fn names<'a>(names: impl Iterator<Item = &'a String>) -> String {
    let list: Vec<String> = names.map(|n| format!("`{n}`")).collect();
    if list.is_empty() { "none defined".into() } else { list.join(", ") }
}

/// An asperity height is roughness, a small fraction of a particle's radius: one as tall as the
/// smallest particle it touches (of the material's sets; a wall's: of any set) is a slip, usually
/// of units.
fn asperity_heights(c: &Checker, case: &Case) -> Result<(), InputError> {
    let smallest_radius = |material: Option<&String>| {
        let sets = case.particle_sets.iter().filter(|s| material.is_none_or(|m| &s.material == m));
        sets.map(|s| 0.5 * s.size.min_diameter()).reduce(f64::min)
    };
    let materials = case.materials.iter().map(|(name, m)| ("materials", name, m, smallest_radius(Some(name))));
    let walls = case.wall_materials.iter().map(|(name, m)| ("wall_materials", name, m, smallest_radius(None)));
    for (kind, name, m, radius) in materials.chain(walls) {
        let (Some(w), Some(radius)) = (&m.moisture, radius) else {
            continue;
        };
        if w.asperity_height >= radius {
            return Err(c.fail(
                &format!("{kind}.{name}.moisture.asperity_height"),
                format!(
                    "{} m is not below the radius of the smallest particle it touches, {} m",
                    number(w.asperity_height),
                    number(radius)
                ),
                "give the surface roughness in metres, a small fraction of the radius (e.g. 1e-5), or 0 for smooth",
            ));
        }
    }
    Ok(())
}

/// The binning grid has cells one largest diameter wide over the whole domain, two u32 per cell.
/// Estimated in f64 here, before any integer cell count can overflow (the world's exact check
/// follows in `world::build`).
fn grid_memory(c: &Checker, case: &Case) -> Result<(), InputError> {
    let diameter = case.particle_sets.iter().map(|s| s.size.max_diameter()).fold(0.0, f64::max);
    let dims: Vec<f64> =
        (0..3).map(|k| ((case.domain.max[k] - case.domain.min[k]) / diameter).floor().max(1.0)).collect();
    let cells: f64 = dims.iter().product();
    let bytes = (cells + 1.0) * 8.0;
    let limit = case.numerics.max_grid_memory as f64;
    if bytes <= limit {
        return Ok(());
    }
    // In GiB, in plain notation while it is short, or in MiB and bytes when it is small.
    let gib = |bytes: f64| {
        let g = bytes / (1u64 << 30) as f64;
        if g >= 1e6 {
            format!("{g:.3e} GiB")
        } else if g >= 0.1 {
            format!("{g:.1} GiB")
        } else if bytes >= (1u64 << 20) as f64 {
            format!("{:.1} MiB", bytes / (1u64 << 20) as f64)
        } else {
            format!("{bytes:.0} bytes")
        }
    };
    Err(c.fail(
        "domain",
        format!(
            "the binning grid would need {} x {} x {} = {cells:.3e} cells of {diameter:.3e} m (the largest particle \
             diameter), {} of memory, above numerics.max_grid_memory = {}",
            number(dims[0]),
            number(dims[1]),
            number(dims[2]),
            gib(bytes),
            gib(limit)
        ),
        format!(
            "shrink the domain to the region the particles can reach (a domain of {:.3e} m³ fits at this particle size), \
             or raise numerics.max_grid_memory (in bytes) if the machine has {} to spare",
            limit / 8.0 * diameter.powi(3),
            gib(bytes)
        ),
    ))
}

/// Checks ranges and cross-references of a parsed case.
pub fn validate(case: &Case, file: &str) -> Result<(), InputError> {
    let c = Checker { file };
    c.box_ok("domain", &case.domain.min, &case.domain.max)?;
    let t = &case.time;
    c.finite_vec("time.gravity", &t.gravity)?;
    c.positive("time.end_time", t.end_time, "s")?;
    c.positive("time.output_interval", t.output_interval, "s")?;
    if let TimeStep::Fixed(dt) = t.time_step {
        c.positive("time.time_step", dt, "s (or \"auto\")")?;
    }
    if !(t.time_step_fraction > 0.0 && t.time_step_fraction <= 0.2) {
        return Err(c.fail(
            "time.time_step_fraction",
            format!("{} is outside (0, 0.2]", t.time_step_fraction),
            "use a fraction such as 0.02 (1/50)",
        ));
    }
    if let Some(ci) = t.checkpoint_interval {
        c.positive("time.checkpoint_interval", ci, "s")?;
    }
    if case.materials.is_empty() {
        return Err(c.fail("materials", "is empty", "define at least one particle material"));
    }
    for (name, m) in &case.materials {
        c.name(&format!("materials.{name}"), name, std::iter::empty(), "give the material a name")?;
        c.material(&format!("materials.{name}"), m, true)?;
    }
    for (name, m) in &case.wall_materials {
        c.name(&format!("wall_materials.{name}"), name, std::iter::empty(), "give the wall material a name")?;
        if case.materials.contains_key(name) {
            return Err(c.fail(
                &format!("wall_materials.{name}"),
                format!("`{name}` is also the name of a particle material"),
                "interactions match materials by name: give the wall material a name of its own",
            ));
        }
        c.material(&format!("wall_materials.{name}"), m, false)?;
    }
    for (i, inter) in case.interactions.iter().enumerate() {
        let f = format!("interactions[{i}]");
        let [a, b] = &inter.materials;
        if !case.materials.contains_key(a) {
            return Err(c.fail(
                &format!("{f}.materials"),
                format!("`{a}` is not a particle material"),
                format!("the first name must be one of `materials`: {}", names(case.materials.keys())),
            ));
        }
        if !case.materials.contains_key(b) && !case.wall_materials.contains_key(b) {
            return Err(c.fail(
                &format!("{f}.materials"),
                format!("`{b}` is neither a particle nor a wall material"),
                format!(
                    "use a name from `materials` ({}) or `wall_materials` ({})",
                    names(case.materials.keys()),
                    names(case.wall_materials.keys())
                ),
            ));
        }
        if let Some(e) = inter.restitution {
            c.restitution(&format!("{f}.restitution"), e)?;
        }
        if let Some(mu) = inter.friction {
            c.non_negative(&format!("{f}.friction"), mu)?;
        }
        if let Some(mu) = inter.rolling_friction {
            c.non_negative(&format!("{f}.rolling_friction"), mu)?;
        }
    }
    if case.particle_sets.is_empty() {
        return Err(c.fail("particle_sets", "is empty", "define at least one particle set"));
    }
    for (i, set) in case.particle_sets.iter().enumerate() {
        let f = format!("particle_sets[{i}]");
        if !case.materials.contains_key(&set.material) {
            return Err(c.fail(
                &format!("{f}.material"),
                format!("`{}` is not defined in `materials`", set.material),
                format!("use one of the names under `materials`: {}", names(case.materials.keys())),
            ));
        }
        c.name(
            &format!("{f}.name"),
            &set.name,
            case.particle_sets[..i].iter().map(|s| &s.name),
            "give each particle set its own name",
        )?;
        c.size(&format!("{f}.size"), &set.size)?;
        if set.size.max_diameter() > narrowest_extent(&case.domain.min, &case.domain.max) {
            return Err(c.fail(
                &format!("{f}.size"),
                format!("its largest diameter, {:.3e} m, is wider than the domain", set.size.max_diameter()),
                "check the unit of the sizes (m) and the domain's extent",
            ));
        }
        if let Some(fill) = &set.fill {
            c.box_ok(&format!("{f}.fill"), &fill.min, &fill.max)?;
            c.inside_domain(&format!("{f}.fill"), &fill.min, &fill.max, &case.domain)?;
            if let Some(s) = fill.spacing {
                c.positive(&format!("{f}.fill.spacing"), s, "m")?;
            }
            if let Some(velocity) = &fill.velocity {
                c.finite_vec(&format!("{f}.fill.velocity"), velocity)?;
            }
            c.holds_particles(&format!("{f}.fill"), &fill.min, &fill.max, set.size.max_diameter())?;
            if fill.arrangement == Arrangement::Random && fill.count.is_none() {
                return Err(c.fail(
                    &format!("{f}.fill.count"),
                    "is missing for a random fill",
                    "give the number of particles to place",
                ));
            }
            // Spheres of the smallest diameter at the densest packing.
            let volume: f64 = (0..3).map(|k| fill.max[k] - fill.min[k]).product();
            let most = crate::world::inflow::densest_sphere_count(volume, set.size.min_diameter()).floor();
            if let Some(count) = fill.count.filter(|&n| n as f64 > most) {
                return Err(c.fail(
                    &format!("{f}.fill.count"),
                    format!("asks for {count} particles; the box holds at most {most:.0} of them, even packed as densely as spheres go"),
                    "lower the count (a random fill reaches about half that) or enlarge the box",
                ));
            }
        }
    }
    asperity_heights(&c, case)?;
    if case.numerics.max_grid_memory == 0 {
        return Err(c.fail("numerics.max_grid_memory", "is 0", "give the memory the binning grid may take, in bytes"));
    }
    grid_memory(&c, case)?;
    for (i, inflow) in case.inflows.iter().enumerate() {
        let f = format!("inflows[{i}]");
        if !case.particle_sets.iter().any(|s| s.name == inflow.particle_set) {
            return Err(c.fail(
                &format!("{f}.particle_set"),
                format!("`{}` is not a particle set", inflow.particle_set),
                format!("use a `name` from `particle_sets`: {}", names(case.particle_sets.iter().map(|s| &s.name))),
            ));
        }
        match &inflow.region {
            InflowRegion::Box { min, max } => {
                c.box_ok(&format!("{f}.region"), min, max)?;
                c.inside_domain(&format!("{f}.region"), min, max, &case.domain)?;
                let set = case.particle_sets.iter().find(|s| s.name == inflow.particle_set).expect("checked above");
                c.holds_particles(&format!("{f}.region"), min, max, set.size.max_diameter())?;
            }
            InflowRegion::StlFace { transform, .. } => c.transform(&format!("{f}.region.transform"), transform)?,
        }
        match (inflow.mass_rate, inflow.count_rate) {
            (Some(r), None) => c.positive(&format!("{f}.mass_rate"), r, "kg/s")?,
            (None, Some(r)) => c.positive(&format!("{f}.count_rate"), r, "particles/s")?,
            _ => {
                return Err(c.fail(
                    &f,
                    "needs exactly one of `mass_rate` and `count_rate`",
                    "give the feed rate in kg/s or particles/s",
                ));
            }
        }
        c.non_negative(&format!("{f}.start"), inflow.start)?;
        match (inflow.stop, inflow.total_mass) {
            (None, None) => {
                return Err(c.fail(
                    &f,
                    "has neither `stop` nor `total_mass`",
                    "say when insertion ends: a time in s or a mass in kg",
                ));
            }
            (Some(stop), _) if stop <= inflow.start => {
                return Err(c.fail(
                    &format!("{f}.stop"),
                    format!("{stop} is not after start {}", inflow.start),
                    "make stop later than start",
                ));
            }
            (_, Some(m)) => c.positive(&format!("{f}.total_mass"), m, "kg")?,
            _ => {}
        }
        c.finite_vec(&format!("{f}.velocity"), &inflow.velocity)?;
        c.non_negative(&format!("{f}.velocity_spread"), inflow.velocity_spread)?;
    }
    if let Some(slots) = case.numerics.contact_slots
        && !(1..=1024).contains(&slots)
    {
        return Err(c.fail(
            "numerics.contact_slots",
            format!("{slots} is outside 1..=1024"),
            "leave it out for the default from the size ratio, or give the most contacts one particle can have",
        ));
    }
    c.at_least_one(
        "numerics.reorder_interval",
        case.numerics.reorder_interval,
        "give the steps between reorders (100 is the default)",
    )?;
    c.at_least_one(
        "numerics.insert_interval",
        case.numerics.insert_interval,
        "give the steps between inflow insertions (100 is the default; 1 inserts every step)",
    )?;
    c.at_least_one(
        "numerics.gpu_impact_log",
        case.numerics.gpu_impact_log,
        "give the wall impacts the GPU may log between outputs (262144 is the default, 64 bytes each)",
    )?;
    if case.numerics.max_particles == Some(0) {
        return Err(c.fail(
            "numerics.max_particles",
            "is 0",
            "give the most particles alive at once, or leave it out for the estimate",
        ));
    }
    if let Some(skin) = case.numerics.neighbour_skin {
        c.non_negative("numerics.neighbour_skin", skin)?;
    }
    for (i, wall) in case.walls.iter().enumerate() {
        let f = format!("walls[{i}]");
        c.name(
            &format!("{f}.name"),
            &wall.name,
            case.walls[..i].iter().map(|w| &w.name),
            "give each wall its own name (it names the wall's force columns and mesh file)",
        )?;
        if !case.wall_materials.contains_key(&wall.material) {
            return Err(c.fail(
                &format!("{f}.material"),
                format!("`{}` is not defined in `wall_materials`", wall.material),
                format!("use one of the names under `wall_materials`: {}", names(case.wall_materials.keys())),
            ));
        }
        match &wall.shape {
            WallShape::Stl { transform, surface_velocity, .. } => {
                c.transform(&format!("{f}.shape.transform"), transform)?;
                c.finite_vec(&format!("{f}.shape.surface_velocity"), surface_velocity)?;
            }
            WallShape::Plane { point, normal, size, length_direction, surface_velocity } => {
                c.finite_vec(&format!("{f}.shape.point"), point)?;
                c.direction(
                    &format!("{f}.shape.normal"),
                    normal,
                    "give the direction the plane faces, e.g. [0, 0, 1]",
                )?;
                if let Some(direction) = length_direction {
                    c.finite_vec(&format!("{f}.shape.length_direction"), direction)?;
                }
                c.finite_vec(&format!("{f}.shape.surface_velocity"), surface_velocity)?;
                if length_direction.is_some() && size.is_none() {
                    return Err(c.fail(
                        &format!("{f}.shape.length_direction"),
                        "is given for an infinite plane (no `size`)",
                        "it orients a bounded rectangle: give `size` as well, or leave it out",
                    ));
                }
                if let Some([l, w]) = size {
                    c.positive(&format!("{f}.shape.size[0]"), *l, "m")?;
                    c.positive(&format!("{f}.shape.size[1]"), *w, "m")?;
                }
            }
            WallShape::Cylinder { axis_start, axis_end, radius, rpm, surface_speed, .. } => {
                c.positive(&format!("{f}.shape.radius"), *radius, "m")?;
                c.finite_vec(&format!("{f}.shape.axis_start"), axis_start)?;
                c.finite_vec(&format!("{f}.shape.axis_end"), axis_end)?;
                // The axis as the simulation holds it: between the f32 end points, about its origin.
                let origin = crate::world::internal_origin(&case.domain);
                let internal = |p: &Vec3, k: usize| (p[k] - origin[k]) as f32;
                let axis = (0..3).map(|k| internal(axis_end, k) - internal(axis_start, k));
                if axis.map(|d| d * d).sum::<f32>() < f32::MIN_POSITIVE {
                    return Err(c.fail(
                        &format!("{f}.shape.axis_end"),
                        "equals axis_start (in single precision, which the simulation computes in)",
                        "give the two end points of the cylinder axis",
                    ));
                }
                if rpm.is_some() && surface_speed.is_some() {
                    return Err(c.fail(&f, "gives both `rpm` and `surface_speed`", "give one of them"));
                }
                if let Some(rpm) = rpm {
                    c.finite(&format!("{f}.shape.rpm"), *rpm, "revolutions per minute")?;
                }
                if let Some(speed) = surface_speed {
                    c.finite(&format!("{f}.shape.surface_speed"), *speed, "m/s")?;
                    // The rate of turn it gives, which the simulation holds.
                    c.finite(&format!("{f}.shape.surface_speed"), *speed / *radius, "m/s (over the radius: rad/s)")?;
                }
            }
        }
    }
    Ok(())
}
