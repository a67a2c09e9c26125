//! The WGSL stages, one file a stage, each named after its CPU twin, and the libraries they call
//! (WGSL has no include: a stage is compiled with its libraries prepended).

pub const INTEGRATE: &str = include_str!("../../shaders/integrate.wgsl");
pub const RECORD: &str = include_str!("../../shaders/record.wgsl");
pub const SCAN: &str = include_str!("../../shaders/scan.wgsl");
pub const SCATTER: &str = include_str!("../../shaders/scatter.wgsl");
pub const REORDER: &str = include_str!("../../shaders/reorder.wgsl");
pub const INFLOW: &str = include_str!("../../shaders/inflow.wgsl");
const BIN_COUNT_STAGE: &str = include_str!("../../shaders/bin_count.wgsl");
const CONTACTS_STAGE: &str = include_str!("../../shaders/contacts.wgsl");

pub const CONTACT_LAWS: &str = include_str!("../../shaders/contact_laws.wgsl");
pub const WALL_GEOMETRY: &str = include_str!("../../shaders/wall_geometry.wgsl");
/// The liquid-bridge force laws, twins of `src/physics/capillary.rs`.
pub const CAPILLARY: &str = include_str!("../../shaders/capillary.wgsl");
/// Exact cell coordinates, twin of `GridSpec::cell_coords`.
pub const GRID_CELLS: &str = include_str!("../../shaders/grid_cells.wgsl");

/// The cell-counting stage of the binning with its library.
pub fn bin_count() -> String {
    format!("{GRID_CELLS}\n{BIN_COUNT_STAGE}")
}

/// The contact stage with its libraries.
pub fn contacts() -> String {
    format!("{CONTACT_LAWS}\n{WALL_GEOMETRY}\n{CAPILLARY}\n{GRID_CELLS}\n{CONTACTS_STAGE}")
}

/// Every stage with its libraries, for validation.
pub fn stages() -> Vec<(&'static str, String)> {
    vec![
        ("integrate.wgsl", INTEGRATE.to_string()),
        ("record.wgsl", RECORD.to_string()),
        ("bin_count.wgsl", bin_count()),
        ("scan.wgsl", SCAN.to_string()),
        ("scatter.wgsl", SCATTER.to_string()),
        ("reorder.wgsl", REORDER.to_string()),
        ("inflow.wgsl", INFLOW.to_string()),
        ("contacts.wgsl", contacts()),
    ]
}
