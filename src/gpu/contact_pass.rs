//! The GPU contact pass (shaders/contacts.wgsl), twin of `cpu::contacts::particle_contacts`: the
//! world's constant buffers (contact tables, wall primitives, wall cell lists) and the pipeline.

use super::context::{GpuContext, dispatch};
use crate::grid::CellLists;
use crate::layout::{ContactSlot, ContactSummary, SimParams, WallContactSlot};
use crate::world::World;
use crate::world::particles::Particles;
use anyhow::Result;
use glam::Vec4;

/// Packs the wall lookup into one buffer: [cell offsets (num_cells + 1)..., primitives..., their
/// `CellSurface`s...] (one binding instead of three: lavapipe's GL path has 16).
pub fn pack_wall_cells(world: &World) -> Vec<u32> {
    let cells = &world.walls.wall_cells;
    let surfaces: &[u32] = bytemuck::cast_slice(&world.walls.cell_surfaces);
    let mut packed = Vec::with_capacity(cells.offsets.len() + cells.items.len() + surfaces.len());
    packed.extend_from_slice(&cells.offsets);
    packed.extend_from_slice(&cells.items);
    packed.extend_from_slice(surfaces);
    packed
}

pub struct GpuContactPass {
    pub pipeline: wgpu::ComputePipeline,
    pub contact_tables: wgpu::Buffer,
    pub primitives: wgpu::Buffer,
    pub wall_cells: wgpu::Buffer,
}

/// The per-particle buffers the contact pass reads and writes, in binding order.
pub struct ContactBindings<'a> {
    pub params: &'a wgpu::Buffer,
    pub position: &'a wgpu::Buffer,
    pub velocity: &'a wgpu::Buffer,
    pub angular_velocity: &'a wgpu::Buffer,
    pub material: &'a wgpu::Buffer,
    pub id: &'a wgpu::Buffer,
    pub cell_offsets: &'a wgpu::Buffer,
    pub cell_items: &'a wgpu::Buffer,
    pub contacts_old: &'a wgpu::Buffer,
    pub wall_contacts_old: &'a wgpu::Buffer,
    pub contacts_new: &'a wgpu::Buffer,
    pub wall_contacts_new: &'a wgpu::Buffer,
    pub force: &'a wgpu::Buffer,
    pub torque: &'a wgpu::Buffer,
    pub summaries: &'a wgpu::Buffer,
    /// Bound after the pass's own tables (binding 18).
    pub position_residual: &'a wgpu::Buffer,
}

/// What one contact pass wrote (read back for tests and output intervals).
pub struct ContactPassOutput {
    pub force: Vec<Vec4>,
    pub torque: Vec<Vec4>,
    pub contacts: Vec<ContactSlot>,
    pub wall_contacts: Vec<WallContactSlot>,
    pub summaries: Vec<ContactSummary>,
}

impl GpuContactPass {
    pub fn new(ctx: &GpuContext, world: &World) -> Self {
        let mut tables = world.contacts.particle.clone();
        tables.extend_from_slice(&world.contacts.wall);
        GpuContactPass {
            pipeline: ctx.pipeline("contacts.wgsl", &super::shaders::contacts(), "particle_contacts"),
            contact_tables: ctx.storage("contact tables", &tables),
            primitives: ctx.storage("wall primitives", &world.walls.primitives),
            wall_cells: ctx.storage("wall cells", &pack_wall_cells(world)),
        }
    }

    pub fn bind(&self, ctx: &GpuContext, b: &ContactBindings) -> wgpu::BindGroup {
        ctx.bind(
            &self.pipeline,
            &[
                b.params,
                b.position,
                b.velocity,
                b.angular_velocity,
                b.material,
                b.id,
                b.cell_offsets,
                b.cell_items,
                b.contacts_old,
                b.wall_contacts_old,
                b.contacts_new,
                b.wall_contacts_new,
                b.force,
                b.torque,
                b.summaries,
                &self.contact_tables,
                &self.primitives,
                &self.wall_cells,
                b.position_residual,
            ],
        )
    }

    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, bind: &wgpu::BindGroup, particles: u32) {
        dispatch(encoder, &self.pipeline, bind, particles);
    }

    /// One contact pass on uploaded copies of `particles` binned into `cells` (the GPU-vs-CPU
    /// check of this stage alone).
    pub fn run_once(
        &self,
        ctx: &GpuContext,
        params: &SimParams,
        particles: &Particles,
        cells: &CellLists,
    ) -> Result<ContactPassOutput> {
        let n = particles.len();
        let mut params = *params;
        params.num_particles = n as u32;
        let (s, w) = (params.contact_slots as usize, params.wall_slots as usize);
        let params_buffer = ctx.uniform("params", &params);
        let position = ctx.storage("position", &particles.position);
        let position_residual = ctx.storage("position residual", &particles.position_residual);
        let velocity = ctx.storage("velocity", &particles.velocity);
        let angular_velocity = ctx.storage("angular velocity", &particles.angular_velocity);
        let material = ctx.storage("material", &particles.material);
        let id = ctx.storage("id", &particles.id);
        let cell_offsets = ctx.storage("cell offsets", &cells.offsets);
        let cell_items = ctx.storage("cell items", &cells.items);
        let contacts_old = ctx.storage("contacts", &particles.contacts);
        let wall_contacts_old = ctx.storage("wall contacts", &particles.wall_contacts);
        let contacts_new = ctx.storage("contacts next", &vec![ContactSlot::default(); n * s]);
        let wall_contacts_new = ctx.storage("wall contacts next", &vec![WallContactSlot::default(); n * w]);
        let force = ctx.storage("force", &vec![Vec4::ZERO; n]);
        let torque = ctx.storage("torque", &vec![Vec4::ZERO; n]);
        let summaries = ctx.storage("summaries", &vec![ContactSummary::default(); n]);
        let bindings = ContactBindings {
            params: &params_buffer,
            position: &position,
            velocity: &velocity,
            angular_velocity: &angular_velocity,
            material: &material,
            id: &id,
            cell_offsets: &cell_offsets,
            cell_items: &cell_items,
            contacts_old: &contacts_old,
            wall_contacts_old: &wall_contacts_old,
            contacts_new: &contacts_new,
            wall_contacts_new: &wall_contacts_new,
            force: &force,
            torque: &torque,
            summaries: &summaries,
            position_residual: &position_residual,
        };
        let bind = self.bind(ctx, &bindings);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        self.encode(&mut encoder, &bind, n as u32);
        ctx.queue.submit([encoder.finish()]);
        Ok(ContactPassOutput {
            force: ctx.read(&force, n)?,
            torque: ctx.read(&torque, n)?,
            contacts: ctx.read(&contacts_new, n * s)?,
            wall_contacts: ctx.read(&wall_contacts_new, n * w)?,
            summaries: ctx.read(&summaries, n)?,
        })
    }
}
