//! The WGSL mirrors in shaders/common.wgsl have the sizes and field offsets of the Rust layouts,
//! and every shader stage validates with naga (no device needed, so this runs everywhere).

use granflow::layout::*;
use std::mem::{offset_of, size_of};
use wgpu::naga;

fn module() -> naga::Module {
    let source = granflow::gpu::context::COMMON_WGSL;
    naga::front::wgsl::parse_str(source).expect("common.wgsl parses")
}

/// (size, [(field, offset)]) of a WGSL struct.
fn wgsl_layout(module: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    let (_, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("struct {name} in common.wgsl"));
    match &ty.inner {
        naga::TypeInner::Struct { members, span } => {
            (*span, members.iter().map(|m| (m.name.clone().unwrap(), m.offset)).collect())
        }
        other => panic!("{name} is not a struct: {other:?}"),
    }
}

macro_rules! check_mirror {
    ($module:expr, $ty:ty, [$($field:ident),* $(,)?]) => {{
        let name = stringify!($ty);
        let (size, members) = wgsl_layout(&$module, name);
        assert_eq!(size as usize, size_of::<$ty>(), "size of {name}");
        let rust: Vec<(String, u32)> = vec![$((stringify!($field).to_string(), offset_of!($ty, $field) as u32)),*];
        assert_eq!(members, rust, "fields and offsets of {name}");
    }};
}

#[test]
fn wgsl_structs_mirror_the_rust_layouts() {
    let m = module();
    check_mirror!(
        m,
        SimParams,
        [
            gravity,
            dt,
            domain_min,
            cell_size,
            domain_max,
            num_particles,
            grid_origin,
            num_materials,
            grid_dims,
            num_wall_materials,
            num_primitives,
            contact_slots,
            wall_slots,
            step,
            listing_reach,
            _pad0,
            _pad1,
            _pad2
        ]
    );
    check_mirror!(
        m,
        ContactParams,
        [
            model,
            normal_stiffness,
            tangential_ratio,
            damping_ratio,
            friction,
            rolling_friction,
            rolling_damping,
            restitution,
            bridge_law,
            surface_tension,
            contact_angle,
            liquid_viscosity,
            asperity_height
        ]
    );
    check_mirror!(
        m,
        WallPrimitive,
        [a, kind, b, wall, c, material, surface_velocity, _pad0, angular_velocity, _pad1, normal, _pad2]
    );
    check_mirror!(m, CellSurface, [anchor, offset, from_axis, from_start, from_end, edge_offsets]);
    check_mirror!(m, ContactSlot, [tangential_spring, partner, rolling_torque, liquid_given]);
    check_mirror!(
        m,
        WallContactSlot,
        [tangential_spring, primitive, rolling_torque, bridge_volume, force, flags, point, feature]
    );
    check_mirror!(
        m,
        ContactSummary,
        [
            particle_damping,
            particle_sliding,
            wall_damping,
            wall_sliding,
            elastic_energy,
            max_overlap_ratio,
            max_overlap_partner,
            contact_overflow,
            wall_overflow,
            new_wall_contacts,
            contacts_held,
            wall_contacts_held
        ]
    );
    check_mirror!(m, InflowRegion, [lo, _pad0, hi, _pad1]);
    check_mirror!(m, ImpactEvent, [velocity, particle_id, point, primitive, normal, mass, step, _pad]);
}

/// The value of the WGSL `const name: u32` in `module`.
fn u32_constant(module: &naga::Module, name: &str) -> u32 {
    let (_, c) = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("const {name}"));
    match module.global_expressions[c.init] {
        naga::Expression::Literal(naga::Literal::U32(v)) => v,
        ref e => panic!("{name}: {e:?}"),
    }
}

#[test]
fn wgsl_constants_match() {
    let m = module();
    let value = |name: &str| u32_constant(&m, name);
    assert_eq!(value("EMPTY_SLOT"), EMPTY_SLOT);
    assert_eq!(value("MODEL_HERTZ"), MODEL_HERTZ);
    assert_eq!(value("PRIMITIVE_CYLINDER"), PRIMITIVE_CYLINDER);
    assert_eq!(value("FEATURE_FACE"), FEATURE_FACE);
    assert_eq!(value("FEATURE_EDGE"), FEATURE_EDGE);
    assert_eq!(value("FEATURE_VERTEX"), FEATURE_VERTEX);
    assert_eq!(value("FEATURE_DISC"), FEATURE_DISC);
    assert_eq!(value("FEATURE_INNER_FACE"), FEATURE_INNER_FACE);
    assert_eq!(value("FEATURE_INNER_EDGE"), FEATURE_INNER_EDGE);
    assert_eq!(value("SURFACE_WORDS") as usize * 4, size_of::<CellSurface>());
    assert_eq!(value("WALL_PARTNER"), WALL_PARTNER);
    assert_eq!(value("WALL_NEW_CONTACT"), WALL_NEW_CONTACT);
    assert_eq!(value("WALL_TOUCHING"), WALL_TOUCHING);
    assert_eq!(value("WALL_SHARES_BRIDGE"), WALL_SHARES_BRIDGE);
    assert_eq!(value("WORKGROUP_SIZE"), granflow::gpu::context::WORKGROUP_SIZE);
    let (_, c) = m.constants.iter().find(|(_, c)| c.name.as_deref() == Some("BLOWUP_OVERLAP")).unwrap();
    assert!(matches!(
        m.global_expressions[c.init],
        naga::Expression::Literal(naga::Literal::F32(v)) if v == granflow::stepper::BLOWUP_OVERLAP
    ));
}

/// The contact pass's array sizes, which the loop-budget check counts passes with.
#[test]
fn contact_pass_constants_match_the_loop_budget() {
    use granflow::gpu::loop_budget::LISTED_NEIGHBOURS;
    let source = granflow::gpu::context::with_common(&granflow::gpu::shaders::contacts());
    let m = naga::front::wgsl::parse_str(&source).expect("contacts.wgsl parses");
    let value = |name: &str| u32_constant(&m, name) as u64;
    assert_eq!(value("LISTED_NEIGHBOURS"), LISTED_NEIGHBOURS);
    assert_eq!(value("MAX_WALL_CANDIDATES"), MAX_WALL_CANDIDATES as u64);
}

#[test]
fn every_shader_stage_validates() {
    for (name, source) in granflow::gpu::shaders::stages() {
        let full = granflow::gpu::context::with_common(&source);
        let module =
            naga::front::wgsl::parse_str(&full).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&full)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }
}
