//! The data shared by the CPU and GPU steppers: physics constants and per-particle state as
//! `#[repr(C)]` Pod structs. Each struct here has a mirror of the same name in
//! `shaders/common.wgsl`; `tests/layout_mirror.rs` checks sizes and field offsets through naga,
//! so the two paths cannot drift apart silently.

use bytemuck::{Pod, Zeroable};

/// Marks an unused contact slot (`ContactSlot::partner`, `WallContactSlot::primitive`).
pub const EMPTY_SLOT: u32 = u32::MAX;

/// Wall contacts one particle weighs before de-duplication, the nearest ones: the length of the
/// contact passes' fixed arrays (contacts.wgsl, `cpu::contacts`), which bounds `SimParams::wall_slots`.
pub const MAX_WALL_CANDIDATES: u32 = 16;

/// Normal contact law selector (`ContactParams::model`).
pub const MODEL_LINEAR: u32 = 0;
pub const MODEL_HERTZ: u32 = 1;

/// Liquid-bridge force law selector (`ContactParams::bridge_law`).
pub const BRIDGE_NONE: u32 = 0;
pub const BRIDGE_WILLETT: u32 = 1;
pub const BRIDGE_TOROIDAL: u32 = 2;

/// Wall primitive kinds (`WallPrimitive::kind`).
pub const PRIMITIVE_TRIANGLE: u32 = 0;
pub const PRIMITIVE_PLANE: u32 = 1;
pub const PRIMITIVE_CYLINDER: u32 = 2;

/// Which part of a primitive holds the closest point (`WallContactSlot::feature`); faces win over
/// edges and edges over vertices when one contact point is reported by several triangles. A
/// cylinder's curved surface is a face and its rim an edge, seen from outside its radius (convex);
/// a drum's shell seen from within its radius (concave) is `FEATURE_INNER_FACE` and its rim
/// `FEATURE_INNER_EDGE`; a roll's flat end disc is `FEATURE_DISC`. The feature sets a cylinder
/// contact's radius (`cpu::contacts::wall_contact_radius`).
pub const FEATURE_FACE: u32 = 0;
pub const FEATURE_EDGE: u32 = 1;
pub const FEATURE_VERTEX: u32 = 2;
pub const FEATURE_DISC: u32 = 3;
pub const FEATURE_INNER_FACE: u32 = 4;
pub const FEATURE_INNER_EDGE: u32 = 5;

/// Global constants of one simulation step. Mirrors `SimParams` in shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SimParams {
    pub gravity: [f32; 3],
    pub dt: f32,
    pub domain_min: [f32; 3],
    pub cell_size: f32,
    pub domain_max: [f32; 3],
    pub num_particles: u32,
    /// Lower corner of the binning grid (the domain's lower corner).
    pub grid_origin: [f32; 3],
    pub num_materials: u32,
    pub grid_dims: [u32; 3],
    pub num_wall_materials: u32,
    pub num_primitives: u32,
    /// Contact slots per particle for particle-particle history.
    pub contact_slots: u32,
    /// Contact slots per particle for wall history.
    pub wall_slots: u32,
    /// GPU: steps since the device state was uploaded, this one included (numbers the impact
    /// log's events); unused on the CPU.
    pub step: u32,
    /// GPU: how far beyond contact the contact pass's scan lists a neighbour for the contact laws
    /// (contacts.wgsl, `LISTED_NEIGHBOURS`), measuring from the f32 centres: the longest liquid
    /// bridge, `World::bridge_reach`, and a slack for the residuals it leaves out
    /// (`world::listing_reach`). The CPU's neighbour list covers the bridge and the skin.
    pub listing_reach: f32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// Constants of the contact law for one pair of materials (particle-particle, or particle and
/// wall material). Resolved once from the case by `world::materials`. Mirrors `ContactParams`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ContactParams {
    /// `MODEL_LINEAR` or `MODEL_HERTZ`.
    pub model: u32,
    /// Linear: k_n [N/m]. Hertz: effective Young's modulus E* [Pa].
    pub normal_stiffness: f32,
    /// Tangential stiffness as a fraction of the normal (tangent) stiffness, k_t / k_n.
    pub tangential_ratio: f32,
    /// Damping ratio ζ: c = 2 ζ sqrt(m* S), S the tangent stiffness of the spring it damps.
    /// Solved at set-up so that the achieved restitution, with the force clipped at zero,
    /// equals the input (`physics::restitution`).
    pub damping_ratio: f32,
    /// Sliding friction μ.
    pub friction: f32,
    /// Rolling friction μ_r (torque cap μ_r R_r F_n).
    pub rolling_friction: f32,
    /// Rolling viscous damping ratio η_r (EPSD model, active below the torque cap).
    pub rolling_damping: f32,
    /// Coefficient of restitution the damping was solved for (kept for reports).
    pub restitution: f32,
    /// `BRIDGE_NONE` (dry pair), `BRIDGE_WILLETT` or `BRIDGE_TOROIDAL` (`physics::capillary`).
    pub bridge_law: u32,
    /// Surface tension of the liquid σ [N/m].
    pub surface_tension: f32,
    /// Contact angle of the liquid on the pair's solids θ [rad].
    pub contact_angle: f32,
    /// Liquid viscosity η of the viscous bridge force [Pa s]; 0 leaves it out.
    pub liquid_viscosity: f32,
    /// Asperity height of the surfaces [m]: touching, their bridge acts as at this separation.
    pub asperity_height: f32,
}

/// One wall primitive: a triangle of an STL mesh or bounded plane, an infinite plane or a
/// rotating cylinder. Mirrors `WallPrimitive`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct WallPrimitive {
    /// Triangle: vertex a. Plane: a point on it. Cylinder: first axis end point.
    pub a: [f32; 3],
    pub kind: u32,
    /// Triangle: vertex b. Plane: unit normal (the side particles live on). Cylinder: second
    /// axis end point.
    pub b: [f32; 3],
    /// Index of the user's wall this primitive belongs to.
    pub wall: u32,
    /// Triangle: vertex c. Cylinder: x = radius, y = 1 for contact on the inside, 0 outside.
    pub c: [f32; 3],
    pub material: u32,
    /// Translational surface velocity (belts) [m/s].
    pub surface_velocity: [f32; 3],
    pub _pad0: u32,
    /// Angular velocity of a rotating cylinder about its axis [rad/s] (vector along the axis).
    pub angular_velocity: [f32; 3],
    pub _pad1: u32,
    /// Unit normal of a triangle, (b − a) × (c − a) normalised in f64, or of a plane (b); a
    /// cylinder's unit axis, (b − a) / |b − a| (`walls::primitive_normal`, rounded to f32): the
    /// direction its `CellSurface` is held along.
    pub normal: [f32; 3],
    pub _pad2: u32,
}

/// A triangle's, plane's or cylinder's surface as held about one grid cell, for the particles of
/// that cell (`walls::bin_walls`; one per item of the wall cell lists). Its lengths are measured
/// from the cell's centre and computed in f64 at set-up, so a sphere in the cell meets the surface
/// to the rounding of lengths of the cell's size, however far the primitive's vertices, point or
/// axis lie (physics.md, section 7). Face or plane: the signed distance of a point y is
/// n·(y − anchor) − offset. Cylinder: with d⊥ the part of y − anchor across the axis, y's
/// distance ρ from the axis has ρ² − R² = offset + (2 from_axis + d⊥)·d⊥, and y lies
/// from_start + u·(y − anchor) along the unit axis u from its start a, from_end + u·(y − anchor)
/// from its end b (an end disc's plane). Triangle edge k: y lies m_k·(y − anchor) −
/// edge_offsets[k] outside its line, within the face's plane. Mirrors `CellSurface`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct CellSurface {
    /// The cell's centre.
    pub anchor: [f32; 3],
    /// Face or plane: n·(a − anchor). Cylinder: |from_axis|² − R².
    pub offset: f32,
    /// Cylinder: the anchor's offset from the axis, across it (zero for faces and planes).
    pub from_axis: [f32; 3],
    /// Cylinder: u·(anchor − a), the anchor's distance along the axis from its start.
    pub from_start: f32,
    /// Cylinder: u·(anchor − b), from its end.
    pub from_end: f32,
    /// Triangle: m_k·(q_k − anchor) for its edges k = ab, bc, ca, from vertex q_k along the edge's
    /// outward normal in the face's plane (exact, in f64; the contact pass takes the f32
    /// `wall_geometry::edge_normal`).
    pub edge_offsets: [f32; 3],
}

/// Per-particle history of one particle-particle contact, keyed by the partner's persistent id.
/// Both sides of a pair hold exact mirror images (springs of opposite sign). A liquid bridge
/// lives here too and keeps the slot after the spheres separate, until it ruptures. Mirrors
/// `ContactSlot`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct ContactSlot {
    /// Cundall-Strack tangential spring displacement ξ [m].
    pub tangential_spring: [f32; 3],
    /// Persistent id of the partner, `EMPTY_SLOT` when unused.
    pub partner: u32,
    /// Elastic rolling torque of the EPSD model [N m].
    pub rolling_torque: [f32; 3],
    /// Liquid this particle gave the bridge [m^3]; it gets it back when the bridge ruptures. The
    /// bridge holds this plus the partner's share, read from the partner's row (32 bytes a slot:
    /// a dry bed's contact pass is bound by the history rows it moves).
    pub liquid_given: f32,
}

impl Default for ContactSlot {
    fn default() -> Self {
        ContactSlot { tangential_spring: [0.0; 3], partner: EMPTY_SLOT, rolling_torque: [0.0; 3], liquid_given: 0.0 }
    }
}

/// Per-particle history of one wall contact, keyed by the wall primitive. Mirrors
/// `WallContactSlot`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct WallContactSlot {
    pub tangential_spring: [f32; 3],
    /// Index into the primitive list, `EMPTY_SLOT` when unused.
    pub primitive: u32,
    pub rolling_torque: [f32; 3],
    /// Liquid volume of the bridge with the wall, all given by this particle [m^3].
    pub bridge_volume: f32,
    /// Total contact force on the particle from this contact in the last step [N].
    pub force: [f32; 3],
    /// `WALL_NEW_CONTACT` in the step the spheres first touched (an impact event for the
    /// recorders), `WALL_TOUCHING` while they touch (a bridge can hold a slot without touching),
    /// `WALL_SHARES_BRIDGE` while its meniscus is a nearer contact's (at a shallow fold).
    pub flags: u32,
    /// Contact point [m].
    pub point: [f32; 3],
    /// `FEATURE_FACE`, `FEATURE_EDGE` or `FEATURE_VERTEX` (always face for planes); a cylinder's
    /// also `FEATURE_INNER_FACE`, `FEATURE_INNER_EDGE` (a drum from within) or `FEATURE_DISC`.
    pub feature: u32,
}

impl Default for WallContactSlot {
    fn default() -> Self {
        WallContactSlot {
            tangential_spring: [0.0; 3],
            primitive: EMPTY_SLOT,
            rolling_torque: [0.0; 3],
            bridge_volume: 0.0,
            force: [0.0; 3],
            flags: 0,
            point: [0.0; 3],
            feature: FEATURE_FACE,
        }
    }
}

/// `WallContactSlot::flags`.
pub const WALL_NEW_CONTACT: u32 = 1;
pub const WALL_TOUCHING: u32 = 2;
pub const WALL_SHARES_BRIDGE: u32 = 4;

/// What one particle's contacts did in one step: work (particle-particle work split half to each
/// side), stored elastic energy, the deepest overlap and slot overflows. Mirrors `ContactSummary`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ContactSummary {
    /// Energy dissipated by normal and tangential dashpots at particle-particle contacts [J].
    pub particle_damping: f32,
    /// Frictional sliding work at particle-particle contacts [J].
    pub particle_sliding: f32,
    pub wall_damping: f32,
    pub wall_sliding: f32,
    /// Elastic energy in the springs of this particle's contacts (half of each pair) [J].
    pub elastic_energy: f32,
    /// Largest overlap divided by the smaller radius of the pair.
    pub max_overlap_ratio: f32,
    /// Partner of that overlap: a particle id, or `WALL_PARTNER | primitive`.
    pub max_overlap_partner: u32,
    /// Contacts that found no free history slot this step (particle-particle, wall).
    pub contact_overflow: u32,
    pub wall_overflow: u32,
    /// Wall contacts that are new this step (impacts): the recorders look only at these rows.
    pub new_wall_contacts: u32,
    /// Lengths of the history rows written this step (particle contacts, wall contacts): the
    /// next CPU pass reads this many slots without scanning for the terminator.
    pub contacts_held: u32,
    pub wall_contacts_held: u32,
}

/// A new particle-wall contact as the GPU logs it for the recorders (shaders/record.wgsl): what
/// `record::WallImpact` holds, but the wall, which the host looks up. Mirrors `ImpactEvent`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ImpactEvent {
    /// Particle velocity relative to the wall surface at the contact [m/s].
    pub velocity: [f32; 3],
    pub particle_id: u32,
    pub point: [f32; 3],
    pub primitive: u32,
    /// Unit normal from the particle centre to the contact point.
    pub normal: [f32; 3],
    pub mass: f32,
    /// `SimParams::step` of the step that found the contact.
    pub step: u32,
    pub _pad: [u32; 3],
}

/// The box in which the GPU looks for the particles an inflow must not overlap
/// (shaders/inflow.wgsl). Mirrors `InflowRegion`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct InflowRegion {
    pub lo: [f32; 3],
    pub _pad0: u32,
    pub hi: [f32; 3],
    pub _pad1: u32,
}

/// Flags `ContactSummary::max_overlap_partner` as a wall primitive.
pub const WALL_PARTNER: u32 = 1 << 31;
