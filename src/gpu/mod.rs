//! GPU side: adapter discovery (Vulkan, Metal, DX12, GL; hardware or Mesa lavapipe/llvmpipe), the
//! device context and the WGSL stages.

pub mod adapter;
pub mod binning;
pub mod contact_pass;
pub mod context;
pub mod loop_budget;
pub mod reorder;
pub mod shaders;
pub mod stepper;
