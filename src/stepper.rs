//! The one interface of the CPU and GPU steppers, and the simulation state they advance.

use crate::layout::{ContactSummary, WALL_PARTNER};
use crate::record::{Recorder, StepWork};
use crate::world::World;
use crate::world::inflow::{InflowProgress, feed, owing};
use crate::world::particles::{NewParticle, Particles, occupied};
use glam::{DVec3, Vec3, Vec4};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Particles that left the domain, by exit face (x-, x+, y-, y+, z-, z+).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Outflow {
    pub count: [u64; 6],
    pub mass: [f64; 6],
}

impl Outflow {
    /// The faces' names, in the order of `count` and `mass` (the time series' column names).
    pub const FACES: [&str; 6] = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"];

    /// The faces something left through: `zmin 38 (1.800e0 kg), xmin 2 (1.140e-1 kg)`; `none`.
    pub fn by_face(&self) -> String {
        let faces: Vec<String> = Outflow::FACES
            .iter()
            .enumerate()
            .filter(|&(f, _)| self.count[f] > 0)
            .map(|(f, face)| format!("{face} {} ({:.3e} kg)", self.count[f], self.mass[f]))
            .collect();
        if faces.is_empty() { "none".into() } else { faces.join(", ") }
    }

    pub fn total_count(&self) -> u64 {
        self.count.iter().sum()
    }
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }
}

/// Counters of contacts that found no history slot (reported, never silent).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Overflow {
    pub contact: u64,
    pub wall: u64,
}

impl std::ops::AddAssign for Overflow {
    fn add_assign(&mut self, other: Overflow) {
        self.contact += other.contact;
        self.wall += other.wall;
    }
}

/// Everything that changes during a run; a checkpoint stores exactly this.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimState {
    pub time: f64,
    pub step: u64,
    pub particles: Particles,
    pub next_id: u32,
    pub inflow: Vec<InflowProgress>,
    pub inserted_mass: f64,
    pub inserted_count: u64,
    pub outflow: Outflow,
    pub overflow: Overflow,
    /// Largest overlap / radius of the last step (on the GPU: of the steps since it last synchronised).
    pub max_overlap_ratio: f32,
    /// Elastic energy stored in all contacts after the last step [J].
    pub elastic_energy: f64,
}

impl SimState {
    /// Removes particles whose centre left the domain, counting them by exit face. A centre that
    /// is not finite has not left through a face: it stays for `check_blowup` to diagnose.
    pub fn remove_outflow(&mut self, world: &World) {
        let lo = Vec3::from(world.params.domain_min);
        let hi = Vec3::from(world.params.domain_max);
        let p = &self.particles;
        let inside = |x: &Vec4| inside_domain(world, *x) || !x.truncate().is_finite();
        if p.position.par_iter().with_min_len(4096).all(inside) {
            return;
        }
        let keep: Vec<bool> = p.position.iter().map(inside).collect();
        for (i, &k) in keep.iter().enumerate() {
            if !k {
                let x = p.position[i].truncate();
                // The face crossed furthest.
                let face = (0..3)
                    .flat_map(|a| [(2 * a, lo[a] - x[a]), (2 * a + 1, x[a] - hi[a])])
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|f| f.0)
                    .unwrap();
                self.outflow.count[face] += 1;
                self.outflow.mass[face] += p.velocity[i].w as f64;
            }
        }
        self.particles.retain(&keep, world.contact_slots(), world.wall_slots());
    }

    /// Inserts what the inflows owe at the current time, at the steps that insert.
    pub fn insert_inflow(&mut self, world: &World, warnings: &mut Vec<String>) {
        if !self.inserts_now(world) {
            return;
        }
        let present = std::mem::take(&mut self.particles.position);
        let new = self.take_inflow(world, &present, warnings);
        self.particles.position = present;
        for (particle, id) in new {
            self.particles.push(particle, id, world.contact_slots(), world.wall_slots());
        }
    }

    /// Whether this step inserts inflow: every `numerics.insert_interval` steps, when an inflow
    /// owes particles. Inserting in batches (LIGGGHTS' `insert_every`) bounds how often the GPU
    /// stepper reads back the particles near the inflows.
    pub fn inserts_now(&self, world: &World) -> bool {
        !world.inflows.is_empty()
            && self.step.is_multiple_of(world.case.numerics.insert_interval as u64)
            && owing(&world.inflows, &self.inflow, self.time)
    }

    /// What the inflows owe at the current time, with the ids the new particles get, given the
    /// centres and radii of the particles present (at least of those near the owing inflows, see
    /// `inflow::owing_region`); counts them as inserted. The GPU stepper appends them on the device.
    pub fn take_inflow(
        &mut self,
        world: &World,
        present: &[Vec4],
        warnings: &mut Vec<String>,
    ) -> Vec<(NewParticle, u32)> {
        let max_diameter = 2.0 * world.max_radius as f64;
        let overlaps_wall =
            |p: DVec3, radius: f64| world.walls.overlapped_by(&world.grid, p.as_vec3(), radius as f32).is_some();
        let new = feed(
            &world.inflows,
            &mut self.inflow,
            &world.kinds,
            present,
            self.time,
            max_diameter,
            &overlaps_wall,
            warnings,
        );
        new.into_iter()
            .map(|particle| {
                self.inserted_mass += particle.mass as f64;
                self.inserted_count += 1;
                self.next_id += 1;
                (particle, self.next_id - 1)
            })
            .collect()
    }

    /// Net force of the particles on each wall [N], from the last step's wall contacts.
    pub fn wall_forces(&self, world: &World) -> Vec<Vec3> {
        let mut totals = vec![Vec3::ZERO; world.case.walls.len()];
        for row in self.particles.wall_contacts.chunks(world.wall_slots()) {
            for slot in occupied(row, |s| s.primitive) {
                // The wall feels the opposite of what it does to the particle.
                totals[world.walls.primitives[slot.primitive as usize].wall as usize] -= Vec3::from(slot.force);
            }
        }
        totals
    }
}

/// Whether a particle centred at `x` is inside the domain (the lower faces included, the upper
/// not); one outside it has left.
pub fn inside_domain(world: &World, x: Vec4) -> bool {
    let (lo, hi) = (Vec3::from(world.params.domain_min), Vec3::from(world.params.domain_max));
    x.truncate().cmpge(lo).all() && x.truncate().cmplt(hi).all()
}

/// Particles a chunk of `PassTotals`: fixed, so that the sums do not depend on the threads.
pub const TOTALS_CHUNK: usize = 4096;

/// What a contact pass's per-particle summaries add up to, with the checks of the state after it:
/// one pass over the particles in fixed chunks, each summed in order and the chunks summed in
/// order, parallel yet the same at any thread count.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PassTotals {
    pub work: StepWork,
    pub overflow: Overflow,
    /// Elastic energy in all contacts [J].
    pub elastic_energy: f64,
    /// Largest overlap / radius, and the first particle (index) that has it.
    pub max_overlap_ratio: f32,
    pub deepest: usize,
    /// The first particle (index) with a non-finite position or velocity.
    pub non_finite: Option<usize>,
    /// The particles whose wall rows hold new contacts (impacts), ascending.
    pub impact_rows: Vec<usize>,
}

impl PassTotals {
    pub fn of(particles: &Particles, summaries: &[ContactSummary]) -> PassTotals {
        let chunks: Vec<PassTotals> = summaries
            .par_chunks(TOTALS_CHUNK)
            .enumerate()
            .map(|(c, chunk)| {
                let mut t = PassTotals::default();
                for (k, s) in chunk.iter().enumerate() {
                    let i = c * TOTALS_CHUNK + k;
                    t.add(i, s, particles.position[i], particles.velocity[i]);
                }
                t
            })
            .collect();
        PassTotals::sum(chunks)
    }

    /// Adds particle `i`, its summary and its position and velocity after the step; the
    /// particles of a chunk come in ascending order.
    #[inline]
    pub fn add(&mut self, i: usize, s: &ContactSummary, position: Vec4, velocity: Vec4) {
        self.work += StepWork::of(s);
        self.overflow += Overflow { contact: s.contact_overflow as u64, wall: s.wall_overflow as u64 };
        self.elastic_energy += s.elastic_energy as f64;
        self.deepen(s.max_overlap_ratio, i);
        if self.non_finite.is_none() && !(position.is_finite() && velocity.is_finite()) {
            self.non_finite = Some(i);
        }
        if s.new_wall_contacts > 0 {
            self.impact_rows.push(i);
        }
    }

    /// The totals of consecutive chunks of `TOTALS_CHUNK` particles, in order.
    pub fn sum(chunks: Vec<PassTotals>) -> PassTotals {
        chunks.into_iter().fold(PassTotals::default(), |mut total, t| {
            total.merge(t);
            total
        })
    }

    /// Adds the totals of the particles that follow these.
    fn merge(&mut self, later: PassTotals) {
        self.work += later.work;
        self.overflow += later.overflow;
        self.elastic_energy += later.elastic_energy;
        self.deepen(later.max_overlap_ratio, later.deepest);
        self.non_finite = self.non_finite.or(later.non_finite);
        self.impact_rows.extend(later.impact_rows);
    }

    /// Takes a deeper overlap; of equal ones the first stays.
    fn deepen(&mut self, ratio: f32, particle: usize) {
        if ratio > self.max_overlap_ratio {
            self.max_overlap_ratio = ratio;
            self.deepest = particle;
        }
    }
}

impl SimState {
    /// Takes in a pass's totals: overflows, deepest overlap, elastic energy.
    pub fn absorb(&mut self, totals: &PassTotals) {
        self.overflow += totals.overflow;
        self.max_overlap_ratio = totals.max_overlap_ratio;
        self.elastic_energy = totals.elastic_energy;
    }
}

/// Overlap beyond which a run is stopped as blown up (fraction of the smaller radius).
pub const BLOWUP_OVERLAP: f32 = 0.05;

/// Stops a run whose state is no longer physical, saying where and what to change.
pub fn check_blowup(
    world: &World,
    state: &SimState,
    summaries: &[ContactSummary],
    totals: &PassTotals,
) -> Result<(), Blowup> {
    let p = &state.particles;
    let dt = world.params.dt;
    // A contact partner as the summaries name it: a particle id, or WALL_PARTNER | primitive.
    let partner_name = |partner: u32| {
        if partner & WALL_PARTNER != 0 {
            let prim = &world.walls.primitives[(partner & !WALL_PARTNER) as usize];
            format!("wall `{}` (primitive {})", world.case.walls[prim.wall as usize].name, partner & !WALL_PARTNER)
        } else {
            format!("particle {partner}")
        }
    };
    if let Some(i) = totals.non_finite {
        let x = p.position[i].truncate();
        // In the case's coordinates.
        let shown = x.as_dvec3() + world.origin;
        let place = if x.is_finite() {
            format!("at ({:.4}, {:.4}, {:.4}) m", shown.x, shown.y, shown.z)
        } else {
            "(its position non-finite too)".to_string()
        };
        let s = &summaries[i];
        let contacts = if s.max_overlap_ratio > 0.0 {
            format!(
                "its deepest contact this step: {} at {:.1} % of its radius",
                partner_name(s.max_overlap_partner),
                100.0 * s.max_overlap_ratio
            )
        } else if s.contacts_held + s.wall_contacts_held > 0 {
            format!("it held {} contacts, none overlapping", s.contacts_held + s.wall_contacts_held)
        } else {
            "it touched nothing".to_string()
        };
        // The `auto` default fraction of the critical time resolves every contact; a run already
        // there gets half its step.
        let critical = world.timing.critical_time;
        let suggested = (critical * crate::case::DEFAULT_TIME_STEP_FRACTION).min(0.5 * dt as f64);
        return Err(Blowup {
            kind: StopKind::BlewUp,
            time: state.time,
            step: state.step,
            what: format!("particle {} {place} has a non-finite position or velocity; {contacts}", p.id[i]),
            advice: format!(
                "dt = {dt:.3e} s is 1/{:.1} of the critical time {critical:.3e} s (`granflow check` gives its \
                 source); try dt = {suggested:.3e} s, and check the stiffness and masses.",
                critical / dt as f64,
            ),
            particle_id: p.id[i],
            position: x,
        });
    }
    if totals.max_overlap_ratio > BLOWUP_OVERLAP {
        let i = totals.deepest;
        let s = &summaries[i];
        let partner = partner_name(s.max_overlap_partner);
        let x = p.position[i].truncate();
        // In the case's coordinates.
        let shown = x.as_dvec3() + world.origin;
        // The partner's velocity, mass and radius (a wall: at rest, infinite mass and radius).
        let (table, normal, v_partner, m_eff, r_eff, r_min) = if s.max_overlap_partner & WALL_PARTNER != 0 {
            let prim = &world.walls.primitives[(s.max_overlap_partner & !WALL_PARTNER) as usize];
            let table =
                world.contacts.wall[p.material[i] as usize * world.wall_material_names.len() + prim.material as usize];
            let row = &p.wall_contacts[i * world.wall_slots()..(i + 1) * world.wall_slots()];
            let slot = row.iter().find(|c| c.primitive == s.max_overlap_partner & !WALL_PARTNER);
            let normal = slot.map_or(Vec3::ZERO, |c| (Vec3::from(c.point) - x).normalize_or_zero());
            (table, normal, Vec3::from(prim.surface_velocity), p.velocity[i].w, p.position[i].w, p.position[i].w)
        } else {
            let j = p.id.iter().position(|&id| id == s.max_overlap_partner).unwrap_or(i);
            let table =
                world.contacts.particle[p.material[i] as usize * world.material_names.len() + p.material[j] as usize];
            let (mi, mj, ri, rj) = (p.velocity[i].w, p.velocity[j].w, p.position[i].w, p.position[j].w);
            let normal = (p.position[j].truncate() - x).normalize_or_zero();
            (table, normal, p.velocity[j].truncate(), mi * mj / (mi + mj), ri * rj / (ri + rj), ri.min(rj))
        };
        // Energy bound on the peak overlap: the approach energy ½ m* v_n² still to be stored plus
        // what the spring holds now must fit within 5 % of the radius: k = 2 E / δ² (linear) or
        // E* = 15 E / (8 sqrt(R*) δ^{5/2}) (Hertz), with a 20 % margin for the damping ignored.
        let overlap = (s.max_overlap_ratio * r_min) as f64;
        let approach = ((p.velocity[i].truncate() - v_partner).dot(normal)).max(0.0) as f64;
        let kinetic = 0.5 * m_eff as f64 * approach * approach;
        let limit = (BLOWUP_OVERLAP * r_min) as f64;
        let k = table.normal_stiffness as f64;
        let (needed, unit) = if table.model == crate::layout::MODEL_HERTZ {
            let sqrt_r = (r_eff as f64).sqrt();
            let energy = kinetic + 8.0 / 15.0 * k * sqrt_r * overlap.powf(2.5);
            (1.2 * 15.0 * energy / (8.0 * sqrt_r * limit.powf(2.5)), "Pa effective Young's modulus")
        } else {
            let energy = kinetic + 0.5 * k * overlap * overlap;
            (1.2 * 2.0 * energy / (limit * limit), "N/m stiffness")
        };
        return Err(Blowup {
            kind: StopKind::BlewUp,
            time: state.time,
            step: state.step,
            what: format!(
                "particle {} at ({:.4}, {:.4}, {:.4}) m overlaps {partner} by {:.1} % of its radius (limit {:.0} %)",
                p.id[i],
                shown.x,
                shown.y,
                shown.z,
                s.max_overlap_ratio * 100.0,
                BLOWUP_OVERLAP * 100.0
            ),
            advice: format!(
                "The contact is too soft for its impact speed: {:.3e} {unit} now; this impact needs at least {needed:.3e} to stay \
                 under 5 % (faster impacts elsewhere need more). \
                 If the stiffness is right, the time step may be too large (dt = {dt:.3e} s; try {:.3e} s).",
                table.normal_stiffness,
                dt * 0.5
            ),
            particle_id: p.id[i],
            position: x,
        });
    }
    Ok(())
}

/// Why a run had to stop: what broke, where, and what to change.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{} at t = {time:.6} s (step {step}): {what}. {advice}", kind.headline())]
pub struct Blowup {
    pub kind: StopKind,
    pub time: f64,
    pub step: u64,
    pub what: String,
    pub advice: String,
    pub particle_id: u32,
    /// Where the particle was, relative to `World::origin`.
    pub position: Vec3,
}

/// What stopped a run: the physics (a blow-up), or the GPU path that can no longer be trusted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopKind {
    /// The state is no longer physical (non-finite values, overlaps beyond `BLOWUP_OVERLAP`).
    BlewUp,
    /// The GPU stepper found its own results wrong or unreadable (binning, read-back).
    Gpu,
}

impl StopKind {
    pub fn headline(&self) -> &'static str {
        match self {
            StopKind::BlewUp => "the simulation blew up",
            StopKind::Gpu => "the GPU run had to stop",
        }
    }
}

/// Where a run is, as `Stepper::clock` tells it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clock {
    pub time: f64,
    pub step: u64,
    pub particles: usize,
}

pub trait Stepper {
    /// The backend in words ("cpu (2 threads)", "gpu: llvmpipe (Vulkan)").
    fn describe(&self) -> String;
    /// Advances one time step.
    fn step(&mut self, recorder: &mut dyn Recorder) -> Result<(), Blowup>;
    /// The current state (a GPU stepper reads it back first).
    fn state(&mut self) -> &SimState;
    /// Hands the recorder what the stepper accumulated and has not reported yet (the GPU stepper
    /// reports what it read back with the state; the CPU stepper reports every step and has nothing
    /// pending).
    fn report_pending(&mut self, recorder: &mut dyn Recorder);
    /// Net force of the particles on each wall [N], from the last step's contacts.
    fn wall_forces(&mut self) -> Vec<Vec3>;
    /// Warnings raised since the last call (inflow shortfalls...).
    fn take_warnings(&mut self) -> Vec<String>;
    /// Time, step and particles present, without synchronising (a GPU stepper answers from what
    /// it tracks on the host; its count includes the particles that left since its last read-back).
    fn clock(&mut self) -> Clock {
        let s = self.state();
        Clock { time: s.time, step: s.step, particles: s.particles.len() }
    }
    /// An error found while synchronising outside `step` (by `state` or `report_pending`), which
    /// the next `step` would return; the driver asks for it after the last step.
    fn take_stop(&mut self) -> Option<Blowup> {
        None
    }
    /// Lines for the log at the end of a run on how the backend fared (the GPU binning's
    /// largest cell...); none for the CPU stepper.
    fn run_notes(&mut self) -> Vec<String> {
        Vec::new()
    }
}
