//! The compute device, headless, and the small helpers every GPU stage uses: buffers from slices,
//! read-backs, pipelines from WGSL with the shared definitions prepended, 2D dispatch.

use anyhow::{Context as _, Result, anyhow};
use bytemuck::Pod;
use std::borrow::Cow;

/// WGSL mirror of the shared Rust layouts (`crate::layout`), prepended to every stage.
pub const COMMON_WGSL: &str = include_str!("../../shaders/common.wgsl");

/// Threads per workgroup of every 1D kernel (matches `@workgroup_size` in the shaders).
pub const WORKGROUP_SIZE: u32 = 64;

/// Storage buffers the contact stage binds (wgpu's default allows 8, lavapipe's GL path 16).
pub const STORAGE_BUFFERS_NEEDED: u32 = 18;

pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
}

impl GpuContext {
    /// A hardware adapter if there is one, else a software one (lavapipe); `None` when no adapter
    /// can bind `STORAGE_BUFFERS_NEEDED` storage buffers per stage (llvmpipe's GL path has 16).
    pub fn new() -> Result<Option<GpuContext>> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::all(),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        // Hardware first; among software adapters Vulkan (more storage buffers) before GL.
        adapters.sort_by_key(|a| {
            let info = a.get_info();
            (info.device_type == wgpu::DeviceType::Cpu, info.backend != wgpu::Backend::Vulkan)
        });
        // Adapters that cannot bind the contact stage's buffers are passed over.
        let Some(adapter) =
            adapters.into_iter().find(|a| a.limits().max_storage_buffers_per_shader_stage >= STORAGE_BUFFERS_NEEDED)
        else {
            return Ok(None);
        };
        let info = adapter.get_info();
        let limits = adapter.limits();
        let required_limits = wgpu::Limits {
            max_storage_buffers_per_shader_stage: STORAGE_BUFFERS_NEEDED
                .max(limits.max_storage_buffers_per_shader_stage.min(32)),
            max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
            max_buffer_size: limits.max_buffer_size,
            max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
            ..wgpu::Limits::downlevel_defaults()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("granflow"),
            required_features: wgpu::Features::empty(),
            required_limits,
            experimental_features: wgpu::ExperimentalFeatures::default(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .with_context(|| format!("cannot open the device of adapter {}", info.name))?;
        Ok(Some(GpuContext { device, queue, info }))
    }

    /// The adapter in words for the backend line of a run.
    pub fn describe(&self) -> String {
        let kind = if self.info.device_type == wgpu::DeviceType::Cpu { "software" } else { "hardware" };
        format!("gpu: {} ({:?}, {kind})", self.info.name, self.info.backend)
    }

    pub fn storage<T: Pod>(&self, label: &str, data: &[T]) -> wgpu::Buffer {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        // wgpu rejects bindings smaller than one element: keep at least one.
        let size = (bytes.len() as u64).max(size_of::<T>() as u64).max(16);
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.next_multiple_of(4),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if !bytes.is_empty() {
            self.queue.write_buffer(&buffer, 0, bytes);
        }
        buffer
    }

    pub fn uniform<T: Pod>(&self, label: &str, value: &T) -> wgpu::Buffer {
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size_of::<T>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&buffer, 0, bytemuck::bytes_of(value));
        buffer
    }

    /// Copies `count` elements of a buffer back to the host (waits for the GPU).
    pub fn read<T: Pod>(&self, buffer: &wgpu::Buffer, count: usize) -> Result<Vec<T>> {
        let size = (count * size_of::<T>()) as u64;
        if size == 0 {
            return Ok(Vec::new());
        }
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, size);
        self.queue.submit([encoder.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| anyhow!("GPU poll failed: {e}"))?;
        rx.recv()?.map_err(|e| anyhow!("GPU read-back failed: {e}"))?;
        let data = slice.get_mapped_range().map_err(|e| anyhow!("GPU read-back failed: {e:?}"))?;
        Ok(bytemuck::pod_collect_to_vec(&data))
    }

    /// A compute pipeline for `entry` of a stage, with the shared definitions prepended and
    /// bindings laid out automatically from the shader.
    pub fn pipeline(&self, stage_name: &str, source: &str, entry: &str) -> wgpu::ComputePipeline {
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(stage_name),
            source: wgpu::ShaderSource::Wgsl(Cow::Owned(with_common(source))),
        });
        self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    }

    /// A bind group for group 0 of `pipeline` from buffers in binding order.
    pub fn bind(&self, pipeline: &wgpu::ComputePipeline, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }
}

/// A stage's WGSL source with the shared definitions in front (WGSL has no include).
pub fn with_common(source: &str) -> String {
    format!("{COMMON_WGSL}\n{source}")
}

/// Workgroup counts for `items` threads: 2D beyond the 65,535 per-dimension limit. Shaders
/// recover the linear index as `gid.x + gid.y * num_workgroups.x * WORKGROUP_SIZE`.
pub fn dispatch_size(items: u32) -> (u32, u32) {
    let groups = items.div_ceil(WORKGROUP_SIZE).max(1);
    if groups <= 65_535 { (groups, 1) } else { (65_535, groups.div_ceil(65_535)) }
}

/// Records one dispatch of `pipeline` over `items` threads.
pub fn dispatch(
    encoder: &mut wgpu::CommandEncoder,
    pipeline: &wgpu::ComputePipeline,
    bind: &wgpu::BindGroup,
    items: u32,
) {
    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind, &[]);
    let (x, y) = dispatch_size(items);
    pass.dispatch_workgroups(x, y, 1);
}
