//! The GPU stepper: every step on the device (reorder, kick + drift, inflow, binning, contacts,
//! kick, recording), with the CPU stepper's case, parameters and state, in the CPU's order. The
//! host reads the particle arrays back only when the state is asked for (output intervals and
//! checkpoints): there it removes the particles that left the domain (parked on the device since),
//! hands the accumulated work and impacts to the recorders and uploads the arrays again, in the same
//! order. Between, the device reorders its arrays by cell every `numerics.reorder_interval` steps
//! as the CPU does, and the host appends what the inflows owe at the steps the CPU would, placed
//! against the particles near the inflows, which it alone reads back.
use super::binning::{BinningBindGroups, BinningBuffers, BinningTotals, GpuBinning, RANK_MAX, SORT_MAX, TOTAL_LEN};
use super::contact_pass::{ContactBindings, GpuContactPass};
use super::context::{GpuContext, dispatch};
use super::reorder::{GpuReorder, RowGather};
use super::shaders::{INFLOW, INTEGRATE, RECORD};
use crate::layout::{CellSurface, ContactSlot, ContactSummary, ImpactEvent, InflowRegion, SimParams, WallContactSlot};
use crate::record::{Recorder, StepWork, WallImpact};
use crate::stepper::{Blowup, Clock, PassTotals, SimState, Stepper, StopKind, check_blowup};
use crate::world::World;
use crate::world::inflow::owing_region;
use crate::world::particles::Particles;
use anyhow::{Result, bail};
use bytemuck::Pod;
use glam::{DVec3, Vec3, Vec4};
use std::sync::Arc;

/// Particles the inflow search returns without falling back to reading every position.
const INFLOW_FOUND_CAPACITY: u32 = 16_384;

/// What was read back from the device and not yet handed to a recorder.
#[derive(Default)]
struct Unreported {
    work: StepWork,
    /// The logged impacts with the time of their step, in (step, particle id, primitive) order.
    impacts: Vec<(f64, WallImpact)>,
    /// Impacts beyond the log's capacity: their number and kinetic energy [J].
    unlogged: (u64, f64),
}

/// The device copy of the state: `n` rows in use (particles parked since the last synchronisation
/// included) of buffers for `capacity`.
struct DeviceState {
    n: u32,
    capacity: u32,
    params: wgpu::Buffer,
    position: wgpu::Buffer,
    position_residual: wgpu::Buffer,
    velocity: wgpu::Buffer,
    velocity_residual: wgpu::Buffer,
    angular_velocity: wgpu::Buffer,
    force: wgpu::Buffer,
    torque: wgpu::Buffer,
    material: wgpu::Buffer,
    id: wgpu::Buffer,
    /// Ping-pong contact history: step k reads `[k % 2]` and writes the other.
    contacts: [wgpu::Buffer; 2],
    wall_contacts: [wgpu::Buffer; 2],
    summaries: wgpu::Buffer,
    work: wgpu::Buffer,
    /// ½ m |v_rel|² of each particle's wall impacts since the last read-back [J].
    impact_energy: wgpu::Buffer,
    /// Slot overflows and the deepest overlap per particle since the last synchronisation.
    extremes: wgpu::Buffer,
    impact_count: wgpu::Buffer,
    impact_log: wgpu::Buffer,
    /// Non-zero once a particle is no longer physical (record.wgsl), and its host-mapped copy.
    alarm: wgpu::Buffer,
    alarm_copy: wgpu::Buffer,
    binning: BinningBuffers,
    binning_binds: BinningBindGroups,
    contact_binds: [wgpu::BindGroup; 2],
    kick_drift: wgpu::BindGroup,
    kick: wgpu::BindGroup,
    record_binds: [wgpu::BindGroup; 2],
    /// The reorder of every array, by the parity of the history the next step reads.
    reorder: [Vec<RowGather>; 2],
    inflow_region: wgpu::Buffer,
    inflow_found_count: wgpu::Buffer,
    inflow_found: wgpu::Buffer,
    inflow_bind: wgpu::BindGroup,
}

pub struct GpuStepper {
    ctx: GpuContext,
    world: Arc<World>,
    /// Authoritative between synchronisations for everything but the particle arrays.
    state: SimState,
    device: Option<DeviceState>,
    /// The device holds newer particle data than `state`.
    device_ahead: bool,
    /// Which history buffer the next step reads.
    parity: usize,
    steps_since_sync: u32,
    binning: GpuBinning,
    contact_pass: GpuContactPass,
    reorder: GpuReorder,
    particles_in_region: wgpu::ComputePipeline,
    /// The fewest rows the next upload allocates (doubled when the inflows outgrow the buffers).
    min_capacity: usize,
    kick_drift: wgpu::ComputePipeline,
    kick: wgpu::ComputePipeline,
    accumulate: wgpu::ComputePipeline,
    warnings: Vec<String>,
    unreported: Unreported,
    /// The time of each step since the upload (`SimParams::step` - 1 indexes it).
    step_times: Vec<f64>,
    /// Whether the warning about a full impact log was given.
    warned_log_full: bool,
    /// The pending read of the alarm's copy, if one is under way.
    alarm_watch: Option<std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>>,
    /// A blow-up found at a synchronisation without a step to return it from.
    pending_blowup: Option<Blowup>,
    /// What the binnings of every step so far found (read back at synchronisations).
    binning_totals: BinningTotals,
    /// Whether the warning about cells sorted by rank was given.
    warned_ranked: bool,
}

/// The largest storage buffers of a GPU run with room for `capacity` particles: what each holds
/// and its size in bytes. Each is bound whole, so each must fit one storage binding.
pub fn largest_buffers(world: &World, capacity: u64) -> [(&'static str, u64); 5] {
    let cells = &world.walls.wall_cells;
    [
        ("one contact-history buffer", capacity * world.contact_slots() as u64 * size_of::<ContactSlot>() as u64),
        ("one wall-contact-history buffer", capacity * world.wall_slots() as u64 * size_of::<WallContactSlot>() as u64),
        ("the binning grid's cell offsets", (world.grid.num_cells() as u64 + 2) * 4),
        (
            "the walls binned to cells",
            ((cells.offsets.len() + cells.items.len()) * 4 + cells.items.len() * size_of::<CellSurface>()) as u64,
        ),
        ("the impact log", world.case.numerics.gpu_impact_log as u64 * size_of::<ImpactEvent>() as u64),
    ]
}

/// Why a run with room for `capacity` particles cannot run on a device whose storage bindings
/// hold at most `max_binding` bytes; `None` if it can.
pub fn too_large_for(world: &World, capacity: u64, max_binding: u64, adapter: &str) -> Option<String> {
    let mib = |bytes: u64| bytes as f64 / 1048576.0;
    let (what, bytes) = largest_buffers(world, capacity).into_iter().find(|&(_, bytes)| bytes > max_binding)?;
    Some(format!(
        "{capacity} particles need {:.1} MiB for {what} but {adapter} binds at most {:.1} MiB: use fewer particles, \
         numerics.contact_slots or a coarser mesh, or run on the CPU (--backend cpu)",
        mib(bytes),
        mib(max_binding)
    ))
}

impl GpuStepper {
    pub fn new(ctx: GpuContext, world: Arc<World>, state: SimState) -> Result<Self> {
        let max_binding = ctx.device.limits().max_storage_buffer_binding_size;
        let capacity = world.particle_estimate.max(state.particles.len()).max(1) as u64;
        if let Some(why) = too_large_for(&world, capacity, max_binding, &ctx.info.name) {
            bail!("{why}");
        }
        super::loop_budget::check(&ctx.info.name, &world)?;
        Ok(GpuStepper {
            binning: GpuBinning::new(&ctx),
            contact_pass: GpuContactPass::new(&ctx, &world),
            reorder: GpuReorder::new(&ctx),
            particles_in_region: ctx.pipeline("inflow.wgsl", INFLOW, "particles_in_region"),
            min_capacity: world.particle_estimate,
            kick_drift: ctx.pipeline("integrate.wgsl", INTEGRATE, "kick_drift"),
            kick: ctx.pipeline("integrate.wgsl", INTEGRATE, "kick"),
            accumulate: ctx.pipeline("record.wgsl", RECORD, "accumulate"),
            ctx,
            world,
            state,
            device: None,
            device_ahead: false,
            parity: 0,
            steps_since_sync: 0,
            warnings: Vec::new(),
            unreported: Unreported::default(),
            step_times: Vec::new(),
            warned_log_full: false,
            alarm_watch: None,
            pending_blowup: None,
            binning_totals: BinningTotals::default(),
            warned_ranked: false,
        })
    }

    /// Uploads the host's state into buffers for at least `min_capacity` particles.
    fn upload(&mut self) {
        let ctx = &self.ctx;
        let world = &*self.world;
        let p = &self.state.particles;
        let n = p.len() as u32;
        let capacity = p.len().max(self.min_capacity).max(1);
        let (s, w) = (world.contact_slots(), world.wall_slots());
        let mut params: SimParams = world.params;
        params.num_particles = n;
        let params = ctx.uniform("params", &params);
        let rows = |label: &str, data: &[Vec4]| ctx.storage(label, &padded(data, capacity, Vec4::ZERO));
        let position = rows("position", &p.position);
        let position_residual = rows("position residual", &p.position_residual);
        let velocity = rows("velocity", &p.velocity);
        let velocity_residual = rows("velocity residual", &p.velocity_residual);
        let angular_velocity = rows("angular velocity", &p.angular_velocity);
        let force = rows("force", &p.force);
        let torque = rows("torque", &p.torque);
        let material = ctx.storage("material", &padded(&p.material, capacity, 0));
        let id = ctx.storage("id", &padded(&p.id, capacity, 0));
        let empty = vec![ContactSlot::default(); capacity * s];
        let contacts = [
            ctx.storage("contacts a", &padded(&p.contacts, capacity * s, ContactSlot::default())),
            ctx.storage("contacts b", &empty),
        ];
        let empty = vec![WallContactSlot::default(); capacity * w];
        let wall_contacts = [
            ctx.storage("wall contacts a", &padded(&p.wall_contacts, capacity * w, WallContactSlot::default())),
            ctx.storage("wall contacts b", &empty),
        ];
        let summaries = ctx.storage("summaries", &vec![ContactSummary::default(); capacity]);
        let work = rows("work", &[]);
        let impact_energy = ctx.storage("impact energy", &vec![0f32; capacity]);
        let extremes = ctx.storage("extremes", &vec![[0u32; 4]; capacity]);
        let impact_count = ctx.storage("impact count", &[0u32]);
        let impact_log =
            ctx.storage("impact log", &vec![ImpactEvent::default(); world.case.numerics.gpu_impact_log as usize]);
        let alarm = ctx.storage("alarm", &[0u32]);
        let alarm_copy = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("alarm copy"),
            size: 4,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let binning = self.binning.buffers(ctx, capacity as u32, world.grid.num_cells() as u32);
        let binning_binds = self.binning.bind(ctx, &binning, &params, &position);
        let contact_bind = |k: usize| {
            self.contact_pass.bind(
                ctx,
                &ContactBindings {
                    params: &params,
                    position: &position,
                    velocity: &velocity,
                    angular_velocity: &angular_velocity,
                    material: &material,
                    id: &id,
                    cell_offsets: &binning.offsets,
                    cell_items: &binning.items,
                    contacts_old: &contacts[k],
                    wall_contacts_old: &wall_contacts[k],
                    contacts_new: &contacts[1 - k],
                    wall_contacts_new: &wall_contacts[1 - k],
                    force: &force,
                    torque: &torque,
                    summaries: &summaries,
                    position_residual: &position_residual,
                },
            )
        };
        let contact_binds = [contact_bind(0), contact_bind(1)];
        let kick_bindings = [&params, &position, &velocity, &angular_velocity, &force, &torque, &velocity_residual];
        let kick = ctx.bind(&self.kick, &kick_bindings);
        // The drift also carries the position residuals.
        let kick_drift = ctx.bind(&self.kick_drift, &[&kick_bindings[..], &[&position_residual]].concat());
        // The recorder reads the history just written: buffer 1 - k after a step that read k.
        let record_bind = |k: usize| {
            ctx.bind(
                &self.accumulate,
                &[
                    &params,
                    &summaries,
                    &wall_contacts[1 - k],
                    &velocity,
                    &self.contact_pass.primitives,
                    &work,
                    &impact_energy,
                    &extremes,
                    &position,
                    &id,
                    &impact_count,
                    &impact_log,
                    &alarm,
                ],
            )
        };
        let record_binds = [record_bind(0), record_bind(1)];
        // Every array a particle carries, the accumulators included: vec4 rows through one
        // scratch buffer, the history from the half the next step reads into the other half.
        let scratch = rows("reorder scratch", &[]);
        let words = |bytes: usize| (bytes / 4) as u32;
        let reorder_from = |k: usize| -> Vec<RowGather> {
            // (array, gathered into, words per row, copied back)
            let vec4 = |b| (b, &scratch, 4, true);
            let word = |b| (b, &scratch, 1, true);
            [
                vec4(&position),
                vec4(&position_residual),
                vec4(&velocity),
                vec4(&velocity_residual),
                vec4(&angular_velocity),
                vec4(&force),
                vec4(&torque),
                vec4(&work),
                vec4(&extremes),
                word(&impact_energy),
                word(&material),
                word(&id),
                (&contacts[k], &contacts[1 - k], words(s * size_of::<ContactSlot>()), false),
                (&wall_contacts[k], &wall_contacts[1 - k], words(w * size_of::<WallContactSlot>()), false),
            ]
            .into_iter()
            .map(|(source, gathered, row, back)| {
                self.reorder.gather(ctx, &params, &binning.items, source, gathered, row, back)
            })
            .collect()
        };
        let reorder = [reorder_from(0), reorder_from(1)];
        let inflow_region = ctx.uniform("inflow region", &InflowRegion::default());
        let inflow_found_count = ctx.storage("inflow found count", &[0u32]);
        let inflow_found = ctx.storage("inflow found", &vec![Vec4::ZERO; INFLOW_FOUND_CAPACITY as usize]);
        let inflow_bind = ctx
            .bind(&self.particles_in_region, &[&params, &inflow_region, &position, &inflow_found_count, &inflow_found]);
        // The materials and ids also live on in the bind groups that hold them.
        self.device = Some(DeviceState {
            n,
            capacity: capacity as u32,
            params,
            position,
            position_residual,
            velocity,
            velocity_residual,
            angular_velocity,
            force,
            torque,
            material,
            id,
            contacts,
            wall_contacts,
            summaries,
            work,
            impact_energy,
            extremes,
            impact_count,
            impact_log,
            alarm,
            alarm_copy,
            binning,
            binning_binds,
            contact_binds,
            kick_drift,
            kick,
            record_binds,
            reorder,
            inflow_region,
            inflow_found_count,
            inflow_found,
            inflow_bind,
        });
        self.parity = 0;
        self.steps_since_sync = 0;
        self.step_times.clear();
        self.alarm_watch = None;
    }

    /// Looks, without waiting, at the alarm the device raises when a particle is no longer
    /// physical; once it is raised the state is read back and checked, so a run that blew up stops
    /// a few steps after the CPU would (while the copy is in flight), not at the next output.
    /// `copied`: the step just submitted copied the alarm for a new look.
    fn watch_alarm(&mut self, copied: bool) -> Result<(), Blowup> {
        let d = self.device.as_ref().expect("uploaded");
        let Some(watch) = &self.alarm_watch else {
            if copied {
                let (tx, rx) = std::sync::mpsc::channel();
                d.alarm_copy.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                    let _ = tx.send(r);
                });
                self.alarm_watch = Some(rx);
            }
            return Ok(());
        };
        let _ = self.ctx.device.poll(wgpu::PollType::Poll);
        let raised = match watch.try_recv() {
            Err(std::sync::mpsc::TryRecvError::Empty) => return Ok(()),
            Ok(Ok(())) => {
                let raised = d
                    .alarm_copy
                    .slice(..)
                    .get_mapped_range()
                    .map(|bytes| bytes.iter().any(|&b| b != 0))
                    .map_err(|e| read_failed(self.state.time, self.state.step, anyhow::anyhow!("{e:?}")))?;
                d.alarm_copy.unmap();
                raised
            }
            Ok(Err(e)) => return Err(read_failed(self.state.time, self.state.step, e.into())),
            Err(std::sync::mpsc::TryRecvError::Disconnected) => false,
        };
        self.alarm_watch = None;
        if raised { self.synchronise() } else { Ok(()) }
    }

    /// Makes the host's state current and uploads it again in the same order, without the
    /// particles that left the domain.
    fn synchronise(&mut self) -> Result<(), Blowup> {
        self.pull()?;
        self.upload();
        Ok(())
    }

    /// Brings the device's particles back to the host (when it is ahead), keeps the accumulated
    /// work for the recorder, checks the state and removes (counting them) the particles that left
    /// the domain.
    fn pull(&mut self) -> Result<(), Blowup> {
        if self.device_ahead {
            let d = self.device.as_ref().expect("device state while ahead");
            let n = d.n as usize;
            let (s, w) = (self.world.contact_slots(), self.world.wall_slots());
            let (time, step) = (self.state.time, self.state.step);
            let read = |e: anyhow::Error| read_failed(time, step, e);
            let ctx = &self.ctx;
            let p = &mut self.state.particles;
            p.position = ctx.read(&d.position, n).map_err(read)?;
            p.position_residual = ctx.read(&d.position_residual, n).map_err(read)?;
            p.velocity = ctx.read(&d.velocity, n).map_err(read)?;
            p.velocity_residual = ctx.read(&d.velocity_residual, n).map_err(read)?;
            p.angular_velocity = ctx.read(&d.angular_velocity, n).map_err(read)?;
            p.force = ctx.read(&d.force, n).map_err(read)?;
            p.torque = ctx.read(&d.torque, n).map_err(read)?;
            p.material = ctx.read(&d.material, n).map_err(read)?;
            p.id = ctx.read(&d.id, n).map_err(read)?;
            p.contacts = ctx.read(&d.contacts[self.parity], n * s).map_err(read)?;
            p.wall_contacts = ctx.read(&d.wall_contacts[self.parity], n * w).map_err(read)?;
            let mut summaries: Vec<ContactSummary> = ctx.read(&d.summaries, n).map_err(read)?;
            // The last step's summaries, with the overflows and deepest overlaps of every step
            // since the last synchronisation, as the CPU sees them step by step.
            let extremes: Vec<[u32; 4]> = ctx.read(&d.extremes, n).map_err(read)?;
            // The state, as the CPU's, holds the last step's deepest overlap; the deepest since the
            // last synchronisation is for the blow-up check.
            let last_step_deepest = summaries.iter().map(|s| s.max_overlap_ratio).fold(0.0f32, f32::max);
            for (s, e) in summaries.iter_mut().zip(&extremes) {
                s.contact_overflow = e[0];
                s.wall_overflow = e[1];
                s.max_overlap_ratio = f32::from_bits(e[2]);
                s.max_overlap_partner = e[3];
            }
            let work: Vec<Vec4> = ctx.read(&d.work, n).map_err(read)?;
            let impact_energy: Vec<f32> = ctx.read(&d.impact_energy, n).map_err(read)?;
            let binning =
                BinningTotals::from_words(&ctx.read::<u32>(&d.binning.status_total, TOTAL_LEN).map_err(read)?);
            // Every impact is counted, the first `capacity` of them logged.
            let count = ctx.read::<u32>(&d.impact_count, 1).map_err(read)?[0] as u64;
            let capacity = self.world.case.numerics.gpu_impact_log as u64;
            let mut events: Vec<ImpactEvent> = ctx.read(&d.impact_log, count.min(capacity) as usize).map_err(read)?;
            events.sort_unstable_by_key(|e| (e.step, e.particle_id, e.primitive));
            let u = &mut self.unreported;
            for w in &work {
                u.work.particle_damping += w.x as f64;
                u.work.particle_sliding += w.y as f64;
                u.work.wall_damping += w.z as f64;
                u.work.wall_sliding += w.w as f64;
            }
            let primitives = &self.world.walls.primitives;
            let logged_energy: f64 = events
                .iter()
                .map(|e| {
                    let impact = WallImpact::from_event(e, primitives[e.primitive as usize].wall);
                    u.impacts.push((self.step_times[e.step as usize - 1], impact));
                    impact.kinetic_energy() as f64
                })
                .sum();
            if count > events.len() as u64 {
                let energy = impact_energy.iter().map(|&e| e as f64).sum::<f64>();
                u.unlogged.0 += count - events.len() as u64;
                u.unlogged.1 += energy - logged_energy;
                if !self.warned_log_full {
                    self.warned_log_full = true;
                    self.warnings.push(format!(
                        "the GPU logs at most {capacity} wall impacts between outputs and {count} happened by \
                         t = {time:.4} s: the totals hold all of them, but the impacts beyond the log reach no \
                         recorder one by one; write outputs more often (time.output_interval) or raise \
                         numerics.gpu_impact_log"
                    ));
                }
            }
            // Parked particles keep their radius negated; restore it before they are counted.
            for x in p.position.iter_mut() {
                x.w = x.w.abs();
            }
            // The host holds the device's state now, also when a check below stops the run (a
            // second `state()` must not read and count the same steps again).
            self.device_ahead = false;
            let totals = PassTotals::of(&self.state.particles, &summaries);
            self.state.absorb(&totals);
            self.state.max_overlap_ratio = last_step_deepest;
            self.absorb_binning(&binning, self.steps_since_sync)?;
            check_blowup(&self.world, &self.state, &summaries, &totals)?;
        }
        self.state.remove_outflow(&self.world);
        Ok(())
    }

    /// Appends what the inflows owe now, placed as the CPU places them: against the particles near
    /// the owing inflows, which alone are read back. Buffers too small for the new particles make
    /// a synchronisation into buffers twice the size.
    fn insert_inflow(&mut self) -> Result<(), Blowup> {
        let world = self.world.clone();
        let time = self.state.time;
        let Some((lo, hi)) = owing_region(&world.inflows, &self.state.inflow, time, 2.0 * world.max_radius as f64)
        else {
            return Ok(());
        };
        let present = self.particles_in_region(lo, hi).map_err(|e| read_failed(time, self.state.step, e))?;
        let new = self.state.take_inflow(&world, &present, &mut self.warnings);
        if new.is_empty() {
            return Ok(());
        }
        let (s, w) = (world.contact_slots(), world.wall_slots());
        let d = self.device.as_ref().expect("uploaded");
        if d.n as usize + new.len() > d.capacity as usize {
            // Twice the room, or just enough where twice would not fit the device's bindings.
            let needed = d.n as u64 + new.len() as u64;
            let max_binding = self.ctx.device.limits().max_storage_buffer_binding_size;
            if let Some(why) = too_large_for(&world, needed, max_binding, &self.ctx.info.name) {
                return Err(Blowup {
                    kind: StopKind::Gpu,
                    time,
                    step: self.state.step,
                    what: format!("the inflows have brought more particles than estimated: {why}"),
                    advice: "set numerics.max_particles to the most the run will hold, or run with --backend cpu"
                        .into(),
                    particle_id: 0,
                    position: Vec3::ZERO,
                });
            }
            let fits = |c: u64| largest_buffers(&world, c).iter().all(|&(_, bytes)| bytes <= max_binding);
            let doubled = 2 * needed;
            self.pull()?;
            for (particle, id) in new {
                self.state.particles.push(particle, id, s, w);
            }
            self.min_capacity = if fits(doubled) { doubled } else { needed } as usize;
            self.upload();
            return Ok(());
        }
        let mut rows = Particles::default();
        for (particle, id) in &new {
            rows.push(*particle, *id, s, w);
        }
        let d = self.device.as_mut().expect("uploaded");
        let n = d.n as usize;
        let queue = &self.ctx.queue;
        write_rows(queue, &d.position, n, &rows.position);
        write_rows(queue, &d.position_residual, n, &rows.position_residual);
        write_rows(queue, &d.velocity, n, &rows.velocity);
        write_rows(queue, &d.velocity_residual, n, &rows.velocity_residual);
        write_rows(queue, &d.angular_velocity, n, &rows.angular_velocity);
        write_rows(queue, &d.force, n, &rows.force);
        write_rows(queue, &d.torque, n, &rows.torque);
        write_rows(queue, &d.material, n, &rows.material);
        write_rows(queue, &d.id, n, &rows.id);
        write_rows(queue, &d.contacts[self.parity], n * s, &rows.contacts);
        write_rows(queue, &d.wall_contacts[self.parity], n * w, &rows.wall_contacts);
        let zeros = vec![Vec4::ZERO; new.len()];
        for accumulator in [&d.work, &d.extremes] {
            write_rows(queue, accumulator, n, &zeros);
        }
        write_rows(queue, &d.impact_energy, n, &vec![0f32; new.len()]);
        // The step writes the parameters with the new count before its binning.
        d.n += new.len() as u32;
        Ok(())
    }

    /// The centres and radii of the particles in the domain whose centre lies in the box, and
    /// perhaps a few more (the box is widened for f32 rounding; the inflow filters exactly).
    fn particles_in_region(&self, lo: DVec3, hi: DVec3) -> Result<Vec<Vec4>> {
        let d = self.device.as_ref().expect("uploaded");
        let widen = |v: DVec3, sign: f64| (v + (v.abs() * 1e-6 + DVec3::splat(1e-9)) * sign).as_vec3().to_array();
        let region = InflowRegion { lo: widen(lo, -1.0), _pad0: 0, hi: widen(hi, 1.0), _pad1: 0 };
        self.ctx.queue.write_buffer(&d.inflow_region, 0, bytemuck::bytes_of(&region));
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        encoder.clear_buffer(&d.inflow_found_count, 0, None);
        dispatch(&mut encoder, &self.particles_in_region, &d.inflow_bind, d.n);
        self.ctx.queue.submit([encoder.finish()]);
        let found = self.ctx.read::<u32>(&d.inflow_found_count, 1)?[0];
        if found <= INFLOW_FOUND_CAPACITY {
            return self.ctx.read(&d.inflow_found, found as usize);
        }
        // More than the buffer holds: every particle still in the domain.
        let all: Vec<Vec4> = self.ctx.read(&d.position, d.n as usize)?;
        Ok(all.into_iter().filter(|p| p.w > 0.0).collect())
    }

    /// Takes in the binning status of the `steps` steps since the last synchronisation: cells
    /// sorted by rank are worth a warning (once), a cell left unsorted stops the run.
    fn absorb_binning(&mut self, binning: &BinningTotals, steps: u32) -> Result<(), Blowup> {
        self.binning_totals.add(binning);
        debug_assert_eq!(binning.binnings, steps as u64, "one binning a step");
        if binning.ranked_cells > 0 && !self.warned_ranked {
            self.warned_ranked = true;
            self.warnings.push(format!(
                "GPU binning: cells of more than {SORT_MAX} particles (largest {}) were sorted by rank, which is correct \
                 but slower; such crowded cells mean many small particles next to large ones, or many particles \
                 that left the domain since the last output, which wait in one list for their removal there",
                binning.max_count
            ));
        }
        if binning.unsorted_cells == 0 {
            return Ok(());
        }
        let grid = &self.world.grid;
        let parking = grid.num_cells() as u32;
        let (cell, position) = match binning.unsorted_cell {
            Some(c) if c == parking => (
                " (the list of particles that left the domain since the last output, which the host removes \
                 at outputs)"
                    .to_string(),
                Vec3::ZERO,
            ),
            Some(c) => {
                let x = c % grid.dims[0];
                let y = (c / grid.dims[0]) % grid.dims[1];
                let z = c / (grid.dims[0] * grid.dims[1]);
                (
                    format!(" (e.g. cell ({x}, {y}, {z}), centred at {:.4?} m)", grid.cell_center(c).to_array()),
                    grid.cell_center(c),
                )
            }
            None => (String::new(), Vec3::ZERO),
        };
        Err(Blowup {
            kind: StopKind::Gpu,
            time: self.state.time,
            step: self.state.step,
            what: format!(
                "in the last {steps} steps the GPU binning left {} cell-binning(s) unsorted: a cell held more than \
                 {RANK_MAX} particles, the most the in-cell sort orders (largest cell: {} particles){cell}, so the order \
                 in which contacts were summed was not fixed and the run no longer repeats bit for bit nor follows the \
                 CPU reference",
                binning.unsorted_cells, binning.max_count
            ),
            advice: format!(
                "The grid's cells are one largest diameter wide ({:.3e} m) and the smallest particles have a radius of \
                 {:.3e} m. Narrow the size distribution, or run this case with --backend cpu; if the particles that \
                 left the domain crowd their list, write outputs more often (time.output_interval, now {} s).",
                grid.cell_size, self.world.min_radius, self.world.case.time.output_interval
            ),
            particle_id: 0,
            position,
        })
    }

    /// What the GPU binning found over the steps run so far (synchronised up to the last read-back).
    pub fn binning_totals(&self) -> BinningTotals {
        self.binning_totals
    }

    /// Hands the work and impacts read back so far to the recorder.
    fn flush(&mut self, recorder: &mut dyn Recorder) {
        let u = std::mem::take(&mut self.unreported);
        for (time, impact) in &u.impacts {
            recorder.wall_impact(*time, impact);
        }
        if u.unlogged.0 > 0 {
            recorder.wall_impacts_accumulated(self.state.time, u.unlogged.0, u.unlogged.1);
        }
        if u.work.total() != 0.0 {
            recorder.step_work(self.state.time, &u.work);
        }
    }
}

impl Stepper for GpuStepper {
    fn describe(&self) -> String {
        self.ctx.describe()
    }

    fn step(&mut self, recorder: &mut dyn Recorder) -> Result<(), Blowup> {
        if let Some(blowup) = self.pending_blowup.take() {
            return Err(blowup);
        }
        if self.device.is_none() {
            self.upload();
        }
        self.flush(recorder);
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        // The CPU's order: reorder at the same steps, kick + drift, outflow (parking, here),
        // inflow, binning, contacts, kick.
        let interval = self.world.case.numerics.reorder_interval as u64;
        if interval > 0 && self.state.step.is_multiple_of(interval) {
            let d = self.device.as_ref().expect("uploaded");
            self.binning.record_cells(&mut encoder, &d.binning, &d.binning_binds, d.n);
            self.reorder.record(&mut encoder, &d.reorder[self.parity], d.n);
            self.parity = 1 - self.parity;
        }
        let d = self.device.as_ref().expect("uploaded");
        dispatch(&mut encoder, &self.kick_drift, &d.kick_drift, d.n);
        self.state.time += self.world.params.dt as f64;
        self.state.step += 1;
        if self.state.inserts_now(&self.world) {
            self.ctx.queue.submit([encoder.finish()]);
            self.insert_inflow()?;
            encoder = self.ctx.device.create_command_encoder(&Default::default());
        }
        self.step_times.push(self.state.time);
        let d = self.device.as_ref().expect("uploaded");
        let mut params = self.world.params;
        params.num_particles = d.n;
        params.step = self.step_times.len() as u32;
        self.ctx.queue.write_buffer(&d.params, 0, bytemuck::bytes_of(&params));
        self.binning.record_bound(&mut encoder, &d.binning, &d.binning_binds, d.n);
        self.contact_pass.encode(&mut encoder, &d.contact_binds[self.parity], d.n);
        dispatch(&mut encoder, &self.kick, &d.kick, d.n);
        dispatch(&mut encoder, &self.accumulate, &d.record_binds[self.parity], d.n);
        // A new look at the alarm when the last one is done.
        let copy_alarm = self.alarm_watch.is_none();
        if copy_alarm {
            encoder.copy_buffer_to_buffer(&d.alarm, 0, &d.alarm_copy, 0, 4);
        }
        self.ctx.queue.submit([encoder.finish()]);
        self.parity = 1 - self.parity;
        self.device_ahead = true;
        self.steps_since_sync += 1;
        self.watch_alarm(copy_alarm)?;
        Ok(())
    }

    fn state(&mut self) -> &SimState {
        if self.device_ahead
            && let Err(blowup) = self.synchronise()
        {
            self.pending_blowup = Some(blowup);
        }
        &self.state
    }

    fn report_pending(&mut self, recorder: &mut dyn Recorder) {
        self.state();
        self.flush(recorder);
    }

    fn wall_forces(&mut self) -> Vec<Vec3> {
        let world = self.world.clone();
        self.state().wall_forces(&world)
    }

    fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    fn clock(&mut self) -> Clock {
        let particles = self.device.as_ref().map_or(self.state.particles.len(), |d| d.n as usize);
        Clock { time: self.state.time, step: self.state.step, particles }
    }

    fn take_stop(&mut self) -> Option<Blowup> {
        self.pending_blowup.take()
    }

    fn run_notes(&mut self) -> Vec<String> {
        self.state();
        let b = &self.binning_totals;
        vec![format!(
            "GPU binning over {} steps: largest cell {} particles; {} cell-steps above {SORT_MAX} particles sorted by rank; \
             {} cell-steps above {RANK_MAX} particles left unsorted",
            b.binnings, b.max_count, b.ranked_cells, b.unsorted_cells
        )]
    }
}

/// `data` followed by `fill` up to `len` elements (buffers sized for more particles than present).
fn padded<T: Pod>(data: &[T], len: usize, fill: T) -> Vec<T> {
    let mut v = Vec::with_capacity(len.max(data.len()));
    v.extend_from_slice(data);
    v.resize(len.max(data.len()), fill);
    v
}

/// Writes `rows` into a buffer of `T` from element `first` on (queued before the next submission).
fn write_rows<T: Pod>(queue: &wgpu::Queue, buffer: &wgpu::Buffer, first: usize, rows: &[T]) {
    queue.write_buffer(buffer, (first * size_of::<T>()) as u64, bytemuck::cast_slice(rows));
}

/// The stop of a run whose read-back from the device failed.
fn read_failed(time: f64, step: u64, e: anyhow::Error) -> Blowup {
    Blowup {
        kind: StopKind::Gpu,
        time,
        step,
        what: format!("the GPU read-back failed: {e:#}"),
        advice: "run again with --backend cpu".into(),
        particle_id: 0,
        position: Vec3::ZERO,
    }
}
