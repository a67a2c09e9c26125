//! Finding compute adapters, headless: no window, no display.

/// One adapter in words, for `granflow info` and the backend line of a run.
#[derive(Clone, Debug)]
pub struct AdapterReport {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub is_software: bool,
    pub max_storage_buffer_binding: u64,
    pub max_buffer_size: u64,
    pub max_storage_buffers_per_stage: u32,
    pub max_workgroups_per_dimension: u32,
    pub max_invocations_per_workgroup: u32,
    pub features: Vec<String>,
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::all(),
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    })
}

/// Every adapter wgpu can see, hardware first.
pub fn list_adapters() -> Vec<AdapterReport> {
    let instance = instance();
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let mut reports: Vec<AdapterReport> = adapters
        .iter()
        .map(|a| {
            let info = a.get_info();
            let limits = a.limits();
            let features = a.features();
            let optional = [
                (wgpu::Features::SUBGROUP, "subgroups"),
                (wgpu::Features::SHADER_FLOAT32_ATOMIC, "f32 atomics"),
                (wgpu::Features::SHADER_INT64, "i64"),
                (wgpu::Features::SHADER_F64, "f64"),
                (wgpu::Features::TIMESTAMP_QUERY, "timestamps"),
            ];
            AdapterReport {
                name: info.name.clone(),
                backend: format!("{:?}", info.backend),
                device_type: format!("{:?}", info.device_type),
                driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
                is_software: info.device_type == wgpu::DeviceType::Cpu,
                max_storage_buffer_binding: limits.max_storage_buffer_binding_size,
                max_buffer_size: limits.max_buffer_size,
                max_storage_buffers_per_stage: limits.max_storage_buffers_per_shader_stage,
                max_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
                max_invocations_per_workgroup: limits.max_compute_invocations_per_workgroup,
                features: optional.iter().filter(|(f, _)| features.contains(*f)).map(|(_, n)| n.to_string()).collect(),
            }
        })
        .collect();
    reports.sort_by_key(|r| r.is_software);
    reports
}
