// Shared definitions: the WGSL mirror of src/layout.rs. Every struct here has the same name, field
// order, sizes and offsets as its Rust twin; tests/layout_mirror.rs checks them through naga.

const EMPTY_SLOT: u32 = 0xffffffffu;
const MODEL_LINEAR: u32 = 0u;
const MODEL_HERTZ: u32 = 1u;
const PRIMITIVE_TRIANGLE: u32 = 0u;
const PRIMITIVE_PLANE: u32 = 1u;
const PRIMITIVE_CYLINDER: u32 = 2u;
const BRIDGE_NONE: u32 = 0u;
const BRIDGE_WILLETT: u32 = 1u;
const BRIDGE_TOROIDAL: u32 = 2u;
const FEATURE_FACE: u32 = 0u;
const FEATURE_EDGE: u32 = 1u;
const FEATURE_VERTEX: u32 = 2u;
const FEATURE_DISC: u32 = 3u;
const FEATURE_INNER_FACE: u32 = 4u;
const FEATURE_INNER_EDGE: u32 = 5u;
const WALL_PARTNER: u32 = 0x80000000u;
const WALL_NEW_CONTACT: u32 = 1u;
const WALL_TOUCHING: u32 = 2u;
const WALL_SHARES_BRIDGE: u32 = 4u;
// Overlap / smaller radius beyond which a run is stopped as blown up (`stepper::BLOWUP_OVERLAP`).
const BLOWUP_OVERLAP: f32 = 0.05;
// Threads per workgroup of every 1D kernel (`gpu::context::WORKGROUP_SIZE`).
const WORKGROUP_SIZE: u32 = 64u;

struct SimParams {
    gravity: vec3<f32>,
    dt: f32,
    domain_min: vec3<f32>,
    cell_size: f32,
    domain_max: vec3<f32>,
    num_particles: u32,
    grid_origin: vec3<f32>,
    num_materials: u32,
    grid_dims: vec3<u32>,
    num_wall_materials: u32,
    num_primitives: u32,
    contact_slots: u32,
    wall_slots: u32,
    step: u32,
    listing_reach: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

struct ContactParams {
    model: u32,
    normal_stiffness: f32,
    tangential_ratio: f32,
    damping_ratio: f32,
    friction: f32,
    rolling_friction: f32,
    rolling_damping: f32,
    restitution: f32,
    bridge_law: u32,
    surface_tension: f32,
    contact_angle: f32,
    liquid_viscosity: f32,
    asperity_height: f32,
}

struct WallPrimitive {
    a: vec3<f32>,
    kind: u32,
    b: vec3<f32>,
    wall: u32,
    c: vec3<f32>,
    material: u32,
    surface_velocity: vec3<f32>,
    _pad0: u32,
    angular_velocity: vec3<f32>,
    _pad1: u32,
    normal: vec3<f32>,
    _pad2: u32,
}

struct CellSurface {
    anchor: vec3<f32>,
    offset: f32,
    from_axis: vec3<f32>,
    from_start: f32,
    from_end: f32,
    edge_offsets: array<f32, 3>,
}

// Words a CellSurface takes where `wall_cells` packs them.
const SURFACE_WORDS: u32 = 12u;

struct ContactSlot {
    tangential_spring: vec3<f32>,
    partner: u32,
    rolling_torque: vec3<f32>,
    liquid_given: f32,
}

struct WallContactSlot {
    tangential_spring: vec3<f32>,
    primitive: u32,
    rolling_torque: vec3<f32>,
    bridge_volume: f32,
    force: vec3<f32>,
    flags: u32,
    point: vec3<f32>,
    feature: u32,
}

struct ContactSummary {
    particle_damping: f32,
    particle_sliding: f32,
    wall_damping: f32,
    wall_sliding: f32,
    elastic_energy: f32,
    max_overlap_ratio: f32,
    max_overlap_partner: u32,
    contact_overflow: u32,
    wall_overflow: u32,
    new_wall_contacts: u32,
    contacts_held: u32,
    wall_contacts_held: u32,
}

struct ImpactEvent {
    velocity: vec3<f32>,
    particle_id: u32,
    point: vec3<f32>,
    primitive: u32,
    normal: vec3<f32>,
    mass: f32,
    step: u32,
    _pad: array<u32, 3>,
}

struct InflowRegion {
    lo: vec3<f32>,
    _pad0: u32,
    hi: vec3<f32>,
    _pad1: u32,
}

// Linear thread index of a 1D kernel dispatched in 2D beyond 65,535 workgroups
// (`gpu::context::dispatch_size`).
fn thread_index(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * WORKGROUP_SIZE;
}
