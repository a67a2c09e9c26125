//! The GPU stepper: every step on the device (kick + drift, binning, contacts, kick, recording),
//! with the CPU stepper's case, parameters and state. The host touches the particle arrays only
//! at synchronisations — every `numerics.reorder_interval` steps and whenever the state is asked
//! for (output intervals) — where it removes particles that left the domain, inserts inflow,
//! reorders the arrays by cell and hands the accumulated work and impacts to the recorders.

use super::binning::{BinningBindGroups, BinningBuffers, BinningTotals, GpuBinning, RANK_MAX, SORT_MAX, TOTAL_LEN};
use super::contact_pass::{ContactBindings, GpuContactPass};
use super::context::{GpuContext, dispatch};
use super::shaders::{INTEGRATE, RECORD};
use crate::grid::{CellLists, counting_sort};
use crate::layout::{ContactSlot, ContactSummary, SimParams, WallContactSlot};
use crate::record::{Recorder, StepWork};
use crate::stepper::{Blowup, Clock, SimState, Stepper, StopKind, check_blowup};
use crate::world::World;
use anyhow::{Result, bail};
use glam::{Vec3, Vec4};
use std::sync::Arc;

/// The device copy of the state, sized for the particles present at the last synchronisation.
struct DeviceState {
    n: u32,
    position: wgpu::Buffer,
    velocity: wgpu::Buffer,
    angular_velocity: wgpu::Buffer,
    force: wgpu::Buffer,
    torque: wgpu::Buffer,
    /// Ping-pong contact history: step k reads `[k % 2]` and writes the other.
    contacts: [wgpu::Buffer; 2],
    wall_contacts: [wgpu::Buffer; 2],
    summaries: wgpu::Buffer,
    work: wgpu::Buffer,
    impacts: wgpu::Buffer,
    /// Slot overflows and the deepest overlap per particle since the last synchronisation.
    extremes: wgpu::Buffer,
    binning: BinningBuffers,
    binning_binds: BinningBindGroups,
    contact_binds: [wgpu::BindGroup; 2],
    kick_drift: wgpu::BindGroup,
    kick: wgpu::BindGroup,
    record_binds: [wgpu::BindGroup; 2],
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
    kick_drift: wgpu::ComputePipeline,
    kick: wgpu::ComputePipeline,
    accumulate: wgpu::ComputePipeline,
    warnings: Vec<String>,
    /// Work and impacts read back from the device, not yet handed to a recorder.
    unreported: (StepWork, u64, f64),
    /// A blow-up found at a synchronisation without a step to return it from.
    pending_blowup: Option<Blowup>,
    /// What the binnings of every step so far found (read back at synchronisations).
    binning_totals: BinningTotals,
    /// Whether the warning about cells sorted by rank was given.
    warned_ranked: bool,
}

impl GpuStepper {
    pub fn new(ctx: GpuContext, world: Arc<World>, state: SimState) -> Result<Self> {
        let limits = ctx.device.limits();
        let max_binding = limits.max_storage_buffer_binding_size as u64;
        let slot_bytes = world.particle_estimate.max(state.particles.len()) as u64
            * world.contact_slots() as u64
            * size_of::<ContactSlot>() as u64;
        if slot_bytes > max_binding {
            bail!(
                "the case needs {:.0} MiB for one contact-history buffer but {} binds at most {:.0} MiB: use fewer particles or numerics.contact_slots, or run on the CPU",
                slot_bytes as f64 / 1048576.0,
                ctx.info.name,
                max_binding as f64 / 1048576.0
            );
        }
        super::loop_budget::check(&ctx.info.name, &world)?;
        Ok(GpuStepper {
            binning: GpuBinning::new(&ctx),
            contact_pass: GpuContactPass::new(&ctx, &world),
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
            unreported: (StepWork::default(), 0, 0.0),
            pending_blowup: None,
            binning_totals: BinningTotals::default(),
            warned_ranked: false,
        })
    }

    fn upload(&mut self) {
        let ctx = &self.ctx;
        let world = &*self.world;
        let p = &self.state.particles;
        let n = p.len() as u32;
        let (s, w) = (world.contact_slots(), world.wall_slots());
        let mut params: SimParams = world.params;
        params.num_particles = n;
        let params = ctx.uniform("params", &params);
        let position = ctx.storage("position", &p.position);
        let velocity = ctx.storage("velocity", &p.velocity);
        let angular_velocity = ctx.storage("angular velocity", &p.angular_velocity);
        let force = ctx.storage("force", &p.force);
        let torque = ctx.storage("torque", &p.torque);
        let material = ctx.storage("material", &p.material);
        let id = ctx.storage("id", &p.id);
        let contacts = [
            ctx.storage("contacts a", &p.contacts),
            ctx.storage("contacts b", &vec![ContactSlot::default(); n as usize * s]),
        ];
        let wall_contacts = [
            ctx.storage("wall contacts a", &p.wall_contacts),
            ctx.storage("wall contacts b", &vec![WallContactSlot::default(); n as usize * w]),
        ];
        let summaries = ctx.storage("summaries", &vec![ContactSummary::default(); n as usize]);
        let work = ctx.storage("work", &vec![Vec4::ZERO; n as usize]);
        let impacts = ctx.storage("impacts", &vec![Vec4::ZERO; n as usize]);
        let extremes = ctx.storage("extremes", &vec![[0u32; 4]; n as usize]);
        let binning = self.binning.buffers(ctx, n.max(1), world.grid.num_cells() as u32);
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
                },
            )
        };
        let contact_binds = [contact_bind(0), contact_bind(1)];
        let integrate = [&params, &position, &velocity, &angular_velocity, &force, &torque];
        let kick_drift = ctx.bind(&self.kick_drift, &integrate);
        let kick = ctx.bind(&self.kick, &integrate);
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
                    &impacts,
                    &extremes,
                ],
            )
        };
        let record_binds = [record_bind(0), record_bind(1)];
        // The uniform, materials and ids live on in the bind groups that hold them.
        self.device = Some(DeviceState {
            n,
            position,
            velocity,
            angular_velocity,
            force,
            torque,
            contacts,
            wall_contacts,
            summaries,
            work,
            impacts,
            extremes,
            binning,
            binning_binds,
            contact_binds,
            kick_drift,
            kick,
            record_binds,
        });
        self.parity = 0;
    }

    /// Brings the device's particles back to the host, hands accumulated work to the recorder,
    /// removes outflow, inserts inflow, reorders by cell and uploads again.
    fn synchronise(&mut self) -> Result<(), Blowup> {
        if self.device_ahead {
            let d = self.device.as_ref().expect("device state while ahead");
            let n = d.n as usize;
            let (s, w) = (self.world.contact_slots(), self.world.wall_slots());
            let read = |e: anyhow::Error| Blowup {
                kind: StopKind::Gpu,
                time: self.state.time,
                step: self.state.step,
                what: format!("the GPU read-back failed: {e:#}"),
                advice: "run again with --backend cpu".into(),
                particle_id: 0,
                position: Vec3::ZERO,
            };
            let ctx = &self.ctx;
            let p = &mut self.state.particles;
            p.position = ctx.read(&d.position, n).map_err(read)?;
            p.velocity = ctx.read(&d.velocity, n).map_err(read)?;
            p.angular_velocity = ctx.read(&d.angular_velocity, n).map_err(read)?;
            p.force = ctx.read(&d.force, n).map_err(read)?;
            p.torque = ctx.read(&d.torque, n).map_err(read)?;
            p.contacts = ctx.read(&d.contacts[self.parity], n * s).map_err(read)?;
            p.wall_contacts = ctx.read(&d.wall_contacts[self.parity], n * w).map_err(read)?;
            let mut summaries: Vec<ContactSummary> = ctx.read(&d.summaries, n).map_err(read)?;
            // The last step's summaries, with the overflows and deepest overlaps of every step
            // since the last synchronisation, as the CPU sees them step by step.
            let extremes: Vec<[u32; 4]> = ctx.read(&d.extremes, n).map_err(read)?;
            for (s, e) in summaries.iter_mut().zip(&extremes) {
                s.contact_overflow = e[0];
                s.wall_overflow = e[1];
                s.max_overlap_ratio = f32::from_bits(e[2]);
                s.max_overlap_partner = e[3];
            }
            let work: Vec<Vec4> = ctx.read(&d.work, n).map_err(read)?;
            let impacts: Vec<Vec4> = ctx.read(&d.impacts, n).map_err(read)?;
            let binning =
                BinningTotals::from_words(&ctx.read::<u32>(&d.binning.status_total, TOTAL_LEN).map_err(read)?);
            let (step_work, count, energy) = &mut self.unreported;
            for w in &work {
                step_work.particle_damping += w.x as f64;
                step_work.particle_sliding += w.y as f64;
                step_work.wall_damping += w.z as f64;
                step_work.wall_sliding += w.w as f64;
            }
            *count += impacts.iter().map(|v| v.x as f64).sum::<f64>().round() as u64;
            *energy += impacts.iter().map(|v| v.y as f64).sum::<f64>();
            // Parked particles keep their radius negated; restore it before they are counted.
            for x in p.position.iter_mut() {
                x.w = x.w.abs();
            }
            // The host holds the device's state now, also when a check below stops the run (a
            // second `state()` must not read and count the same steps again).
            self.device_ahead = false;
            self.state.absorb_summaries(&summaries);
            self.absorb_binning(&binning, self.steps_since_sync)?;
            check_blowup(&self.world, &self.state, &summaries)?;
        }
        self.state.remove_outflow(&self.world);
        self.state.insert_inflow(&self.world, &mut self.warnings);
        self.reorder_by_cell();
        self.upload();
        self.steps_since_sync = 0;
        Ok(())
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
                 that left the domain waiting for removal",
                binning.max_count
            ));
        }
        if binning.unsorted_cells == 0 {
            return Ok(());
        }
        let grid = &self.world.grid;
        let (cell, position) = match binning.unsorted_cell {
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
                 {:.3e} m. Narrow the size distribution, or run this case with --backend cpu; if the crowded cell is at \
                 the domain's edge (particles that left wait there until the next removal), lower \
                 numerics.reorder_interval (now {}).",
                grid.cell_size, self.world.min_radius, self.world.case.numerics.reorder_interval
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
        if self.unreported.1 > 0 || self.unreported.0.total() != 0.0 {
            let (work, count, energy) = std::mem::replace(&mut self.unreported, (StepWork::default(), 0, 0.0));
            recorder.step_work(self.state.time, &work);
            recorder.wall_impacts_accumulated(self.state.time, count, energy);
        }
    }

    /// Physical reorder of every particle array, history included, by grid cell (locality).
    fn reorder_by_cell(&mut self) {
        let grid = &self.world.grid;
        let p = &mut self.state.particles;
        let cells: Vec<u32> = p.position.iter().map(|x| grid.cell_index(x.truncate())).collect();
        let mut lists = CellLists::default();
        counting_sort(&cells, grid.num_cells(), &mut lists);
        p.permute(&lists.items, self.world.contact_slots(), self.world.wall_slots());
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
        let interval = self.world.case.numerics.reorder_interval.max(1);
        if self.device.is_none() || self.steps_since_sync >= interval {
            self.synchronise()?;
        }
        self.flush(recorder);
        let d = self.device.as_ref().expect("uploaded");
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        dispatch(&mut encoder, &self.kick_drift, &d.kick_drift, d.n);
        self.binning.record_bound(&mut encoder, &d.binning, &d.binning_binds, d.n);
        self.contact_pass.encode(&mut encoder, &d.contact_binds[self.parity], d.n);
        dispatch(&mut encoder, &self.kick, &d.kick, d.n);
        dispatch(&mut encoder, &self.accumulate, &d.record_binds[self.parity], d.n);
        self.ctx.queue.submit([encoder.finish()]);
        self.parity = 1 - self.parity;
        self.device_ahead = true;
        self.steps_since_sync += 1;
        self.state.time += self.world.params.dt as f64;
        self.state.step += 1;
        Ok(())
    }

    fn state(&mut self) -> &SimState {
        if self.device_ahead {
            if let Err(blowup) = self.synchronise() {
                self.pending_blowup = Some(blowup);
            }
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
