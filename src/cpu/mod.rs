//! The reference stepper: f32, the algorithm and order the shaders use, parallel over particles
//! with rayon. One step is velocity Verlet around one contact pass:
//! half kick + drift → outflow → inflow → neighbour list (rebuilt, binning included, only when
//! it no longer holds) → contacts → half kick.

pub mod contacts;

use crate::grid::neighbours::VerletList;
use crate::grid::{CellLists, counting_sort};
use crate::layout::{ContactSlot, ContactSummary, MAX_WALL_CANDIDATES, WALL_NEW_CONTACT};
use crate::record::{Recorder, WallImpact};
use crate::stepper::{Blowup, PassTotals, SimState, Stepper, TOTALS_CHUNK, check_blowup, inside_domain};
use crate::world::World;
use crate::world::inflow::InflowProgress;
use crate::world::particles::{occupied, sphere_inertia};
use contacts::{ContactInputs, ContactOutputs, ContactScratch, particle_contacts};
use glam::{Vec3, Vec3A, Vec4};
use rayon::prelude::*;
use std::sync::Arc;

pub struct CpuStepper {
    world: Arc<World>,
    state: SimState,
    pool: Arc<rayon::ThreadPool>,
    neighbours: VerletList,
    /// Whether the contact pass updates the particle-contact rows in place: no pair of
    /// materials has a bridge law, so no particle reads its partner's row (`contacts`).
    rows_in_place: bool,
    /// The rows the contact pass writes when it does not update them in place.
    next_contacts: Vec<ContactSlot>,
    summaries: Vec<ContactSummary>,
    /// The summaries of the pass before, which hold the lengths of the history rows it wrote.
    previous_summaries: Vec<ContactSummary>,
    /// Whether the particles are those (in the order) the last contact pass wrote rows for.
    row_lengths_known: bool,
    warnings: Vec<String>,
    timings: PhaseTimes,
}

/// Wall-clock time spent in each phase of the step, for the benchmark's breakdown.
#[derive(Clone, Copy, Debug, Default)]
pub struct PhaseTimes {
    pub integrate: f64,
    pub inflow_outflow: f64,
    /// Neighbour-list checks and rebuilds (their binning included) and the periodic reorder.
    pub neighbours: f64,
    pub contacts: f64,
    pub recording: f64,
}

impl PhaseTimes {
    pub fn total(&self) -> f64 {
        self.integrate + self.inflow_outflow + self.neighbours + self.contacts + self.recording
    }
}

/// Half a velocity-Verlet kick of one particle (velocity `v` with its `v_residual`, angular
/// velocity `w`, force `f`, torque `t`, radius); the closing kick (after the contact pass) also
/// adopts the free liquid the contact pass left in `f.w`. The velocity is compensated as the
/// centre is (`compensated_add`): a half kick of gravity, g dt/2, is a few units in the last
/// place of a chute's speed at short steps, and rounding it the same way every kick made a bead
/// fall 1.3 % slow after 0.1 s at dt = 0.2 µs. The angular velocity is not: in free flight no
/// torque acts on it, and in contact the contact's spring ties it to the motion.
#[allow(clippy::too_many_arguments)]
fn half_kick(
    v: &mut Vec4,
    v_residual: &mut Vec4,
    w: &mut Vec4,
    f: &Vec4,
    t: &Vec4,
    radius: f32,
    g: Vec3A,
    dt: f32,
    closing: bool,
) {
    let mass = v.w;
    let accel = Vec3A::from_vec4(*f) / mass + g;
    compensated_add(v, v_residual, accel * (0.5 * dt), dt.signum());
    let alpha = Vec3A::from_vec4(*t) / sphere_inertia(mass, radius);
    *w = (Vec3A::from_vec4(*w) + alpha * (0.5 * dt)).extend(if closing { f.w } else { w.w });
}

/// The drift x ← x + v dt of one centre `x` (w: the radius, kept), compensated, so a step
/// smaller than half a unit in x's last place still moves the particle (it had stood still: a
/// sphere at 4 m at 5 mm/s, 2.5e-8 m a step).
fn drift(x: &mut Vec4, residual: &mut Vec4, v: Vec4, dt: f32) {
    compensated_add(x, residual, Vec3A::from_vec4(v) * dt, dt.signum());
}

/// `value` ← `value` + `step` (xyz; w kept) with compensated summation: the `residual` carries
/// what rounding `value` loses, so the exact value is value + residual. Knuth's TwoSum of
/// `value` and the step plus the residual, exact for any two f32 (Knuth 1969, TAOCP vol. 2,
/// 4.2.2). `one` is 1.0 that a compiler cannot see through (the sign of dt): multiplied in, it
/// keeps a shader compiler from folding (a + b) - a into b, which would make every residual zero
/// (Mesa's NIR does for inexact floats). In `Vec3A`, whose lane-wise operations round as the
/// scalar ones do, in a quarter of the instructions (`cpu::contacts::xyz`).
fn compensated_add(value: &mut Vec4, residual: &mut Vec4, step: Vec3A, one: f32) {
    let a = Vec3A::from_vec4(*value);
    let b = step + Vec3A::from_vec4(*residual);
    let sum = a + b;
    let b_kept = sum - a * one;
    let a_kept = sum - b_kept * one;
    *residual = ((a - a_kept) + (b - b_kept)).extend(0.0);
    *value = sum.extend(value.w);
}

/// The state at t = 0: the fills, nothing inserted yet.
pub fn initial_state(world: &World) -> SimState {
    SimState {
        particles: world.initial.clone(),
        next_id: world.initial.len() as u32,
        inflow: world.inflows.iter().map(InflowProgress::new).collect(),
        ..Default::default()
    }
}

impl CpuStepper {
    /// `threads` = 0 uses every core.
    pub fn new(world: Arc<World>, state: SimState, threads: usize) -> Self {
        assert!(world.wall_slots() <= MAX_WALL_CANDIDATES as usize, "wall slots are bounded by the wall candidates");
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a rayon thread pool");
        let p = &world.params;
        let neighbours = VerletList::new(
            p.domain_min.into(),
            p.domain_max.into(),
            world.max_radius,
            world.bridge_reach,
            world.neighbour_skin,
        );
        let rows_in_place = !world.contacts.particles_can_bridge();
        CpuStepper {
            world,
            state,
            pool: Arc::new(pool),
            neighbours,
            rows_in_place,
            next_contacts: Vec::new(),
            summaries: Vec::new(),
            previous_summaries: Vec::new(),
            row_lengths_known: false,
            warnings: Vec::new(),
            timings: PhaseTimes::default(),
        }
    }

    pub fn timings(&self) -> PhaseTimes {
        self.timings
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// Mutable access for tests that set up a state by hand (the neighbour list is rebuilt).
    pub fn state_mut(&mut self) -> &mut SimState {
        self.particles_changed();
        &mut self.state
    }

    /// The particle arrays changed (order, insertion, removal, or by hand): the neighbour list
    /// and the row lengths of the last contact pass no longer apply.
    fn particles_changed(&mut self) {
        self.neighbours.invalidate();
        self.row_lengths_known = false;
    }

    /// The opening half kick and the drift of velocity Verlet, in one sweep; returns whether
    /// every particle is still inside the domain (`SimState::remove_outflow` has nothing to do).
    fn kick_and_drift(&mut self) -> bool {
        let (dt, g) = (self.world.params.dt, Vec3A::from(self.world.params.gravity));
        let world = &*self.world;
        let p = &mut self.state.particles;
        p.velocity
            .par_iter_mut()
            .zip(p.velocity_residual.par_iter_mut().zip(p.angular_velocity.par_iter_mut()))
            .zip(p.force.par_iter().zip(p.torque.par_iter()))
            .zip(p.position.par_iter_mut().zip(p.position_residual.par_iter_mut()))
            .with_min_len(1024)
            .map(|(((v, (v_residual, w)), (f, t)), (x, residual))| {
                half_kick(v, v_residual, w, f, t, x.w, g, dt, false);
                drift(x, residual, *v, dt);
                inside_domain(world, *x)
            })
            .reduce(|| true, |a, b| a && b)
    }

    /// The closing half kick, after the contact pass, in one sweep with the totals of the pass's
    /// summaries (`PassTotals::of`, summed in its chunks and order).
    fn closing_kick(&mut self) -> PassTotals {
        let (dt, g) = (self.world.params.dt, Vec3A::from(self.world.params.gravity));
        let summaries = &self.summaries;
        let p = &mut self.state.particles;
        const C: usize = TOTALS_CHUNK;
        let chunks = p
            .velocity
            .par_chunks_mut(C)
            .zip(p.velocity_residual.par_chunks_mut(C).zip(p.angular_velocity.par_chunks_mut(C)))
            .zip(p.force.par_chunks(C).zip(p.torque.par_chunks(C)).zip(p.position.par_chunks(C)))
            .enumerate()
            .map(|(c, ((v, (v_residual, w)), ((f, t), x)))| {
                let mut totals = PassTotals::default();
                for k in 0..v.len() {
                    half_kick(&mut v[k], &mut v_residual[k], &mut w[k], &f[k], &t[k], x[k].w, g, dt, true);
                    totals.add(c * C + k, &summaries[c * C + k], x[k], v[k]);
                }
                totals
            })
            .collect();
        PassTotals::sum(chunks)
    }

    /// How many times the neighbour list was built.
    pub fn neighbour_builds(&self) -> u64 {
        self.neighbours.builds()
    }

    /// Physically reorders every particle array by the binning grid's cells (each cell in index
    /// order, as the GPU stepper does), for memory locality. An order that stands (no particle
    /// changed cell out of order, as in a settled bed) keeps the neighbour list and row lengths.
    fn reorder(&mut self) {
        let grid = &self.world.grid;
        let p = &self.state.particles;
        let cell_of: Vec<u32> = p.position.iter().map(|x| grid.cell_index(x.truncate())).collect();
        let mut cells = CellLists::default();
        counting_sort(&cell_of, grid.num_cells(), &mut cells);
        if cells.items.iter().enumerate().all(|(k, &i)| i as usize == k) {
            return;
        }
        let (s, w) = (self.world.contact_slots(), self.world.wall_slots());
        self.state.particles.permute(&cells.items, s, w);
        self.particles_changed();
    }

    fn contact_pass(&mut self) {
        let world = &*self.world;
        let n = self.state.particles.len();
        let (s, w) = (world.contact_slots(), world.wall_slots());
        std::mem::swap(&mut self.summaries, &mut self.previous_summaries);
        self.summaries.resize(n, ContactSummary::default());
        let p = &mut self.state.particles;
        let mut params = world.params;
        params.num_particles = n as u32;
        // The pass reads the particles and writes only their force and torque: hold those apart.
        let mut force = std::mem::take(&mut p.force);
        let mut torque = std::mem::take(&mut p.torque);
        // The rows updated in place: hold them apart too.
        let mut wall_contacts = std::mem::take(&mut p.wall_contacts);
        let mut contacts = if self.rows_in_place {
            std::mem::take(&mut p.contacts)
        } else {
            self.next_contacts.resize(n * s, ContactSlot::default());
            std::mem::take(&mut self.next_contacts)
        };
        let mut inputs = ContactInputs::new(world, &params, p, self.neighbours.list(), self.neighbours.cells());
        if self.rows_in_place {
            inputs.contacts = None;
        }
        if self.row_lengths_known {
            inputs.row_lengths = Some(&self.previous_summaries);
        }
        force
            .par_iter_mut()
            .zip(torque.par_iter_mut())
            .zip(contacts.par_chunks_mut(s).zip(wall_contacts.par_chunks_mut(w)))
            .zip(self.summaries.par_iter_mut())
            .enumerate()
            .with_min_len(128)
            .for_each_init(
                ContactScratch::default,
                |scratch, (i, (((force, torque), (contacts, wall_contacts)), summary))| {
                    let out = ContactOutputs { force, torque, contacts, wall_contacts, summary };
                    particle_contacts(&inputs, i, out, scratch);
                },
            );
        p.force = force;
        p.torque = torque;
        p.wall_contacts = wall_contacts;
        if self.rows_in_place {
            p.contacts = contacts;
        } else {
            self.next_contacts = std::mem::replace(&mut p.contacts, contacts);
        }
        self.row_lengths_known = true;
    }

    fn report(&mut self, recorder: &mut dyn Recorder, totals: &PassTotals) {
        let world = &*self.world;
        let p = &self.state.particles;
        let w = world.wall_slots();
        // Only the rows the contact pass counted new contacts in.
        let new_contacts = totals.impact_rows.iter().flat_map(|&i| {
            occupied(&p.wall_contacts[i * w..(i + 1) * w], |s| s.primitive)
                .iter()
                .filter(|s| s.flags & WALL_NEW_CONTACT != 0)
                .map(move |s| (i, s))
        });
        for (i, slot) in new_contacts {
            let prim = &world.walls.primitives[slot.primitive as usize];
            let point = Vec3::from(slot.point);
            let x = p.position[i].truncate();
            let surface =
                Vec3::from(prim.surface_velocity) + Vec3::from(prim.angular_velocity).cross(point - Vec3::from(prim.a));
            let impact = WallImpact {
                particle_id: p.id[i],
                mass: p.velocity[i].w,
                velocity: p.velocity[i].truncate() - surface,
                point,
                normal: (point - x).normalize_or_zero(),
                primitive: slot.primitive,
                wall: prim.wall,
            };
            recorder.wall_impact(self.state.time, &impact);
        }
        recorder.step_work(self.state.time, &totals.work);
    }

    fn step_in_pool(&mut self, recorder: &mut dyn Recorder) -> Result<(), Blowup> {
        let mut clock = std::time::Instant::now();
        let mut lap = |slot: &mut f64| {
            let now = std::time::Instant::now();
            *slot += (now - clock).as_secs_f64();
            clock = now;
        };
        // Reorder at the same steps as the GPU stepper does on the device, so both sum in one order.
        let interval = self.world.case.numerics.reorder_interval as u64;
        if interval > 0 && self.state.step.is_multiple_of(interval) {
            self.reorder();
        }
        lap(&mut self.timings.neighbours);
        let all_inside = self.kick_and_drift();
        lap(&mut self.timings.integrate);
        self.state.time += self.world.params.dt as f64;
        self.state.step += 1;
        let before = self.state.particles.len();
        if !all_inside {
            self.state.remove_outflow(&self.world);
        }
        let kept = self.state.particles.len();
        self.state.insert_inflow(&self.world, &mut self.warnings);
        if kept != before || self.state.particles.len() != kept {
            self.particles_changed();
        }
        lap(&mut self.timings.inflow_outflow);
        self.neighbours.update(&self.state.particles.position, &self.world.grid);
        lap(&mut self.timings.neighbours);
        self.contact_pass();
        lap(&mut self.timings.contacts);
        let totals = self.closing_kick();
        lap(&mut self.timings.integrate);
        self.report(recorder, &totals);
        self.state.absorb(&totals);
        let result = check_blowup(&self.world, &self.state, &self.summaries, &totals);
        lap(&mut self.timings.recording);
        result
    }
}

impl Stepper for CpuStepper {
    fn describe(&self) -> String {
        format!("cpu ({} threads)", self.pool.current_num_threads())
    }

    fn step(&mut self, recorder: &mut dyn Recorder) -> Result<(), Blowup> {
        // One hand-over to the pool per step: each `install` wakes its threads.
        let pool = self.pool.clone();
        pool.install(|| self.step_in_pool(recorder))
    }

    fn state(&mut self) -> &SimState {
        &self.state
    }

    fn report_pending(&mut self, _recorder: &mut dyn Recorder) {}

    fn wall_forces(&mut self) -> Vec<Vec3> {
        self.state.wall_forces(&self.world)
    }

    fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }
}
