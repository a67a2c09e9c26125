//! Walls resolved to primitives: STL meshes (loaded, transformed, checked), planes and rotating
//! cylinders; triangles binned into the particle grid so a particle tests only nearby ones.

use crate::case::{CylinderContact, InputError, Transform, Wall, WallShape};
use crate::grid::{CellLists, GridSpec, bin_pairs};
use crate::layout::{CellSurface, PRIMITIVE_CYLINDER, PRIMITIVE_PLANE, PRIMITIVE_TRIANGLE, WallPrimitive};
use crate::physics::wall_geometry::closest_point_on_triangle;
use glam::{DMat3, DVec3, Vec3, Vec3A};
use std::path::Path;

/// A triangle surface for display (VTK) and reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WallMesh {
    pub name: String,
    pub triangles: Vec<[Vec3; 3]>,
}

#[derive(Clone, Debug, Default)]
pub struct WallSet {
    pub primitives: Vec<WallPrimitive>,
    /// Primitives per grid cell, each listed in every cell whose particles it can touch: a
    /// particle tests only its home cell's list.
    pub wall_cells: CellLists,
    /// The surface of each item of `wall_cells` about its cell.
    pub cell_surfaces: Vec<CellSurface>,
    pub meshes: Vec<WallMesh>,
}

/// Relative overlap below which a placed sphere counts as touching a wall, not overlapping it: a
/// lattice laid out from a wall touches it to within the f32 rounding of its centres and of the
/// wall, up to 1.5×10⁻⁵ of a 2 mm radius at 0.28 m from the origin (the bench's 1.3×10⁻⁵) and
/// 6×10⁻⁵ at 1 m. An overlap this small (0.2 µm for a 2 mm sphere) is harmless.
pub const TOUCHING_TOLERANCE: f64 = 1e-4;

impl WallSet {
    /// The primitives binned to `cell` and their surfaces about it. Inlined: every particle of the
    /// contact pass asks (callgrind of the settled bed: out of line, 12 instructions a particle).
    #[inline]
    pub fn cell_entries(&self, cell: u32) -> (&[u32], &[CellSurface]) {
        let range =
            self.wall_cells.offsets[cell as usize] as usize..self.wall_cells.offsets[cell as usize + 1] as usize;
        (&self.wall_cells.items[range.clone()], &self.cell_surfaces[range])
    }

    /// The wall (index) of the first primitive that a sphere of `radius` at `p` overlaps (its
    /// centre nearer the surface than the radius), with `grid` the binning grid of `wall_cells`
    /// and `radius` within the reach it was binned for: fills and inflows place no particle there.
    /// Measured in f64 between the sphere and the walls as the simulation holds them (f32), so
    /// that only `TOUCHING_TOLERANCE` separates touching from overlapping (in f32 arithmetic the
    /// bench's settle of 99,225 spheres lost the rows touching its walls at 0.2792 m).
    pub fn overlapped_by(&self, grid: &GridSpec, p: Vec3, radius: f32) -> Option<u32> {
        let cell = grid.cell_index(p);
        self.wall_cells
            .cell(cell)
            .iter()
            .map(|&i| &self.primitives[i as usize])
            .find(|prim| surface_distance(prim, p.as_dvec3()) < radius as f64 * (1.0 - TOUCHING_TOLERANCE))
            .map(|prim| prim.wall)
    }
}

/// Triangles read from an STL file, after the transform, with degenerate ones dropped.
pub struct StlTriangles {
    pub triangles: Vec<[Vec3; 3]>,
    pub degenerate: usize,
    /// The largest coordinate magnitude the file stores, in its own units.
    pub file_reach: f32,
}

fn rotation(t: &Transform) -> DMat3 {
    let [rx, ry, rz] = t.rotation_deg.map(f64::to_radians);
    DMat3::from_rotation_z(rz) * DMat3::from_rotation_y(ry) * DMat3::from_rotation_x(rx)
}

pub fn apply_transform(t: &Transform, p: DVec3) -> DVec3 {
    rotation(t) * (p * t.scale) + DVec3::from(t.translation)
}

/// `load_stl` of the STL a case names in `field` (`walls[0].shape`, `inflows[0].region`: its
/// `file` and `transform`), with errors located there; an STL at scale 1 spanning more than 50
/// domain diagonals (`domain_size`) is refused as millimetres; skipped degenerate triangles, and
/// a file whose own f32 coordinates resolve less than 1 % of `min_radius` (a mesh exported in
/// plant coordinates), are warned about.
pub fn load_case_stl(
    path: &Path,
    transform: &Transform,
    field: &str,
    domain_size: f32,
    min_radius: f64,
    warnings: &mut Vec<String>,
) -> Result<StlTriangles, InputError> {
    let loaded = load_stl(path, transform)
        .map_err(|e| InputError { location: format!("{} ({field}.file)", e.location), ..e })?;
    let size = extent(&loaded.triangles);
    if size > 50.0 * domain_size && transform.scale == 1.0 {
        return Err(InputError::new(
            format!("{} ({field}.file)", path.display()),
            format!("spans {size:.1} m against a domain of {domain_size:.2} m: it looks like millimetres"),
            format!("set {field}.transform.scale to 0.001: CAD exports are often in mm"),
        ));
    }
    let reach = loaded.file_reach;
    let stored = (reach.next_up() - reach) as f64 * transform.scale;
    if stored > 0.01 * min_radius {
        warnings.push(format!(
            "{}: its vertices lie up to {reach} file units from the file's origin, where the f32 it stores them in \
             resolves {stored:.2e} m, {:.0} % of the smallest particle radius: the mesh is rounded in the file \
             itself; export it about a local origin and place it with {field}.transform.translation",
            path.display(),
            100.0 * stored / min_radius
        ));
    }
    if loaded.degenerate > 0 {
        warnings.push(format!(
            "{}: skipped {} degenerate (zero-area) triangles of {}",
            path.display(),
            loaded.degenerate,
            loaded.degenerate + loaded.triangles.len()
        ));
    }
    Ok(loaded)
}

/// Loads an ASCII or binary STL, checks it and applies `transform`.
pub fn load_stl(path: &Path, transform: &Transform) -> Result<StlTriangles, InputError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| {
        InputError::new(
            &file,
            format!("cannot read the STL file: {e}"),
            "check the path; it is relative to the case file's directory (on --resume: `case_dir` in the run's run.json)",
        )
    })?;
    if bytes.is_empty() {
        return Err(InputError::new(&file, "is empty (0 bytes)", "export the mesh again or copy the whole file"));
    }
    // ASCII STL as exporters write it: keywords in either case, after a byte-order mark or blank
    // lines, and a `solid` name of any length. A binary STL whose header starts with "solid" (many
    // CAD tools write one) has exactly the size its triangle count announces.
    let text = ascii_stl_text(&bytes);
    let binary_size_fits = binary_stl_announced(&bytes).is_some_and(|(_, size)| size == bytes.len() as u64);
    let is_ascii = text.starts_with(b"solid") && !binary_size_fits && text.windows(5).any(|w| w == b"facet");
    // Text without a facet is no STL of either kind (a binary STL's triangle count and floats
    // are bytes outside printable text); read as binary it would seem to announce a triangle
    // count made of four letters.
    let is_text = text.iter().take(512).all(|b| b.is_ascii_graphic() || b.is_ascii_whitespace());
    if !is_ascii && is_text {
        return Err(InputError::new(
            &file,
            "is a text file without a single `facet`: not an ASCII STL with triangles, nor a binary STL",
            "export the mesh again (ASCII STL: `solid NAME`, then `facet normal ...` blocks, then `endsolid`)",
        ));
    }
    let raw_triangles: Vec<[[f32; 3]; 3]> =
        if is_ascii { read_ascii_stl(text, &file)? } else { read_binary_stl(&bytes, &file)? };
    let mut triangles = Vec::new();
    let mut degenerate = 0;
    let file_reach = raw_triangles.iter().flatten().flatten().fold(0.0f32, |m, c| m.max(c.abs()));
    for (index, tri) in raw_triangles.iter().enumerate() {
        let raw = tri.map(|v| DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64));
        if raw.iter().any(|v| !v.is_finite()) {
            return Err(InputError::new(
                &file,
                format!("triangle {index} has a NaN or infinite coordinate"),
                "repair the mesh in the CAD tool and export again",
            ));
        }
        // Zero-area (or needle) triangles have no normal; they carry no contact of their own. The
        // file stores f32, so a vertex is only known to half an f32 ulp of the largest coordinate:
        // a triangle whose height (twice its area over its longest edge) is within a few of those
        // is degenerate, collinear vertices included. Judged before the transform, which scales
        // heights and edges alike.
        let area2 = (raw[1] - raw[0]).cross(raw[2] - raw[0]).length();
        let longest = (raw[1] - raw[0]).length().max((raw[2] - raw[1]).length()).max((raw[0] - raw[2]).length());
        let magnitude = raw.iter().map(|p| p.abs().max_element()).fold(0.0, f64::max);
        let noise = 4.0 * f32::EPSILON as f64 * magnitude;
        if longest == 0.0 || area2 <= longest * noise {
            degenerate += 1;
            continue;
        }
        let v = raw.map(|p| apply_transform(transform, p));
        triangles.push(v.map(|p| p.as_vec3()));
    }
    if triangles.is_empty() {
        return Err(InputError::new(
            &file,
            "has no usable triangles",
            "check the export: the mesh is empty or every triangle is degenerate",
        ));
    }
    Ok(StlTriangles { triangles, degenerate, file_reach })
}

/// Binary STL: 80-byte header, u32 triangle count, 50 bytes per triangle (normal, three vertices,
/// attribute). Read here rather than by `stl_io`, which takes any file starting with "solid " for
/// ASCII, and many CAD tools write binary files whose header starts with "solid".
fn read_binary_stl(bytes: &[u8], file: &str) -> Result<Vec<[[f32; 3]; 3]>, InputError> {
    let Some((count, expected)) = binary_stl_announced(bytes) else {
        return Err(InputError::new(
            file,
            format!("is truncated: {} bytes, less than a binary STL header", bytes.len()),
            "export the mesh again",
        ));
    };
    if (bytes.len() as u64) < expected {
        return Err(InputError::new(
            file,
            format!(
                "is truncated: its header announces {count} triangles ({expected} bytes) but the file has {} bytes",
                bytes.len()
            ),
            "export the mesh again or copy the whole file",
        ));
    }
    let f = |at: usize| f32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    Ok((0..count)
        .map(|t| {
            let base = 84 + 50 * t + 12;
            [0, 1, 2].map(|v| [0, 1, 2].map(|k| f(base + 12 * v + 4 * k)))
        })
        .collect())
}

/// A binary STL's announced triangle count and the file size it implies (the 80-byte header,
/// the u32 count, 50 bytes a triangle); `None` for a file shorter than header and count.
fn binary_stl_announced(bytes: &[u8]) -> Option<(usize, u64)> {
    let count = u32::from_le_bytes(bytes.get(80..84)?.try_into().expect("four bytes"));
    Some((count as usize, 84 + 50 * count as u64))
}

/// The file as `read_ascii_stl` reads it: without a UTF-8 byte-order mark and leading white
/// space, in lower case (keywords and exponents; a name's non-ASCII bytes are kept).
fn ascii_stl_text(bytes: &[u8]) -> Vec<u8> {
    let text = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let start = text.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(text.len());
    text[start..].to_ascii_lowercase()
}

/// ASCII STL (`ascii_stl_text`) through `stl_io`, which wants "solid " with a space on the first
/// line.
fn read_ascii_stl(mut bytes: Vec<u8>, file: &str) -> Result<Vec<[[f32; 3]; 3]>, InputError> {
    if !bytes.starts_with(b"solid ") {
        bytes.splice(5..5, *b" ");
    }
    let mut cursor = std::io::Cursor::new(bytes);
    let reader = stl_io::create_stl_reader(&mut cursor).map_err(|e| {
        InputError::new(file, format!("is not a valid STL file: {e}"), "export it as ASCII or binary STL")
    })?;
    reader
        .enumerate()
        .map(|(index, tri)| {
            let tri = tri.map_err(|e| {
                let fix = if e.to_string().contains("finite") {
                    "repair the mesh in the CAD tool and export again"
                } else {
                    "export the mesh again"
                };
                InputError::new(file, format!("triangle {index} cannot be read: {e}"), fix)
            })?;
            Ok(tri.vertices.map(|v| [v[0], v[1], v[2]]))
        })
        .collect()
}

/// Bounding box (lowest and highest corner) of a triangle list.
pub fn bounds(triangles: &[[Vec3; 3]]) -> (Vec3, Vec3) {
    triangles.iter().flatten().fold((Vec3::MAX, Vec3::MIN), |(lo, hi), v| (lo.min(*v), hi.max(*v)))
}

/// Bounding-box diagonal of a triangle list.
pub fn extent(triangles: &[[Vec3; 3]]) -> f32 {
    let (lo, hi) = bounds(triangles);
    (hi - lo).length()
}

/// Everything `build` needs to know of the rest of the world.
pub struct WallContext<'a> {
    pub case_dir: &'a Path,
    pub file: &'a str,
    pub domain_min: Vec3,
    pub domain_max: Vec3,
    /// The simulation's origin in case coordinates (`world::internal_origin`), for messages.
    pub origin: DVec3,
    /// The smallest particle radius [m], which wall meshes must resolve.
    pub min_radius: f64,
    pub wall_material_index: &'a dyn Fn(&str) -> u32,
}

fn triangle_primitive(tri: [Vec3; 3], wall: u32, material: u32, surface_velocity: Vec3) -> WallPrimitive {
    with_normal(WallPrimitive {
        a: tri[0].into(),
        kind: PRIMITIVE_TRIANGLE,
        b: tri[1].into(),
        wall,
        c: tri[2].into(),
        material,
        surface_velocity: surface_velocity.into(),
        ..Default::default()
    })
}

/// `prim` with its `normal` set (`primitive_normal`, rounded to f32).
fn with_normal(mut prim: WallPrimitive) -> WallPrimitive {
    prim.normal = primitive_normal(&prim).as_vec3().into();
    prim
}

/// The unit normal of a triangle, (b − a) × (c − a), or of a plane, or a cylinder's unit axis,
/// in f64 from their f32 points (exact to f64's rounding: the plane through the three f32
/// vertices, the line through the two axis points).
pub fn primitive_normal(prim: &WallPrimitive) -> DVec3 {
    let [a, b, c] = [prim.a, prim.b, prim.c].map(|q| Vec3::from(q).as_dvec3());
    match prim.kind {
        PRIMITIVE_TRIANGLE => (b - a).cross(c - a).normalize(),
        PRIMITIVE_PLANE => b.normalize(),
        _ => (b - a).normalize(),
    }
}

/// Two triangles of a rectangle centred on `center` with edge directions u, w and half sizes.
fn rectangle(center: Vec3, u: Vec3, w: Vec3) -> [[Vec3; 3]; 2] {
    let corners = [center - u - w, center + u - w, center + u + w, center - u + w];
    [[corners[0], corners[1], corners[2]], [corners[0], corners[2], corners[3]]]
}

/// A display mesh of a cylinder's curved surface.
fn cylinder_mesh(a: Vec3, b: Vec3, radius: f32) -> Vec<[Vec3; 3]> {
    let axis = (b - a).normalize();
    let u = axis.any_orthonormal_vector();
    let w = axis.cross(u);
    let n = 48;
    let ring = |k: usize| {
        let phi = k as f32 / n as f32 * std::f32::consts::TAU;
        (u * phi.cos() + w * phi.sin()) * radius
    };
    (0..n)
        .flat_map(|k| {
            let (r0, r1) = (ring(k), ring(k + 1));
            [[a + r0, a + r1, b + r1], [a + r0, b + r1, b + r0]]
        })
        .collect()
}

/// Resolves the case's walls into primitives; returns warnings (skipped triangles).
pub fn build(walls: &[Wall], ctx: &WallContext, warnings: &mut Vec<String>) -> Result<WallSet, InputError> {
    let mut set = WallSet::default();
    let domain_size = (ctx.domain_max - ctx.domain_min).length();
    for (index, wall) in walls.iter().enumerate() {
        let wall_id = index as u32;
        let material = (ctx.wall_material_index)(&wall.material);
        let mut display = Vec::new();
        match &wall.shape {
            WallShape::Stl { file, transform, surface_velocity } => {
                let path = ctx.case_dir.join(file);
                let field = format!("walls[{index}].shape");
                let loaded = load_case_stl(&path, transform, &field, domain_size, ctx.min_radius, warnings)?;
                let (lo, hi) = bounds(&loaded.triangles);
                if hi.cmplt(ctx.domain_min).any() || lo.cmpgt(ctx.domain_max).any() {
                    let (lo, hi) = ((lo.as_dvec3() + ctx.origin).as_vec3(), (hi.as_dvec3() + ctx.origin).as_vec3());
                    warnings.push(format!(
                        "walls[{index}] (`{}`) lies entirely outside the domain, from ({}, {}, {}) to ({}, {}, {}) m: no particle \
                         can touch it; check its transform",
                        wall.name,
                        lo.x,
                        lo.y,
                        lo.z,
                        hi.x,
                        hi.y,
                        hi.z
                    ));
                }
                let v = Vec3::from(surface_velocity.map(|x| x as f32));
                for tri in &loaded.triangles {
                    set.primitives.push(triangle_primitive(*tri, wall_id, material, v));
                }
                display = loaded.triangles;
            }
            WallShape::Plane { point, normal, size, length_direction, surface_velocity } => {
                let p = DVec3::from(*point).as_vec3();
                let n = DVec3::from(*normal).normalize().as_vec3();
                let v = DVec3::from(*surface_velocity).as_vec3();
                match size {
                    Some([length, width]) => {
                        let dir = length_direction
                            .map(|d| DVec3::from(d).as_vec3())
                            .unwrap_or_else(|| n.any_orthonormal_vector());
                        let u = (dir - n * dir.dot(n)).normalize_or_zero();
                        if u == Vec3::ZERO {
                            return Err(InputError::new(
                                format!("{}: field `walls[{index}].shape.length_direction`", ctx.file),
                                if dir == Vec3::ZERO { "is the zero vector" } else { "is parallel to the normal" },
                                "give a direction in the plane",
                            ));
                        }
                        let w = n.cross(u);
                        for tri in rectangle(p, u * (*length as f32 * 0.5), w * (*width as f32 * 0.5)) {
                            set.primitives.push(triangle_primitive(tri, wall_id, material, v));
                            display.push(tri);
                        }
                    }
                    None => {
                        set.primitives.push(with_normal(WallPrimitive {
                            a: p.into(),
                            kind: PRIMITIVE_PLANE,
                            b: n.into(),
                            wall: wall_id,
                            material,
                            surface_velocity: v.into(),
                            ..Default::default()
                        }));
                        let u = n.any_orthonormal_vector() * domain_size;
                        display.extend(rectangle(p, u, n.cross(u)));
                    }
                }
            }
            WallShape::Cylinder { axis_start, axis_end, radius, rpm, surface_speed, contact } => {
                let a = DVec3::from(*axis_start);
                let b = DVec3::from(*axis_end);
                let omega = match (rpm, surface_speed) {
                    (Some(rpm), _) => rpm * std::f64::consts::TAU / 60.0,
                    (None, Some(speed)) => speed / radius,
                    (None, None) => 0.0,
                };
                set.primitives.push(with_normal(WallPrimitive {
                    a: a.as_vec3().into(),
                    kind: PRIMITIVE_CYLINDER,
                    b: b.as_vec3().into(),
                    wall: wall_id,
                    c: [*radius as f32, if *contact == CylinderContact::Inside { 1.0 } else { 0.0 }, 0.0],
                    material,
                    angular_velocity: ((b - a).normalize() * omega).as_vec3().into(),
                    ..Default::default()
                }));
                display = cylinder_mesh(a.as_vec3(), b.as_vec3(), *radius as f32);
            }
        }
        set.meshes.push(WallMesh { name: wall.name.clone(), triangles: display });
    }
    Ok(set)
}

/// Lists each primitive in every cell whose particles (radius up to `max_radius`) it can touch:
/// those whose centre lies within half a cell diagonal plus `max_radius` of its surface. A point's
/// distance to a surface changes no faster than the point moves (triangle inequality), so no
/// particle of the cell is missed; the small relative margin covers f32 rounding. With each item
/// its primitive's surface about the cell (`CellSurface`: anchored at the cell's centre).
pub fn bin_walls(primitives: &[WallPrimitive], grid: &GridSpec, max_radius: f32) -> (CellLists, Vec<CellSurface>) {
    let reach = (grid.cell_size * 0.5 * 3f32.sqrt() + max_radius) * (1.0 + 1e-4);
    let mut pairs = Vec::new();
    for (index, prim) in primitives.iter().enumerate() {
        let (a, b) = (Vec3::from(prim.a), Vec3::from(prim.b));
        // The cells worth testing: around the primitive's bounding box; all for a plane.
        let (lo, hi) = match prim.kind {
            PRIMITIVE_TRIANGLE => {
                let c = Vec3::from(prim.c);
                (a.min(b).min(c), a.max(b).max(c))
            }
            PRIMITIVE_PLANE => (grid.origin, grid.origin + grid.cell_size * Vec3::from(grid.dims.map(|d| d as f32))),
            _ => (a.min(b) - Vec3::splat(prim.c[0]), a.max(b) + Vec3::splat(prim.c[0])),
        };
        let lo = grid.cell_coords(lo - Vec3::splat(reach));
        let hi = grid.cell_coords(hi + Vec3::splat(reach));
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let cell = grid.linear_index([x, y, z]);
                    if surface_distance(prim, grid.cell_center(cell).as_dvec3()) <= reach as f64 {
                        pairs.push((cell, index as u32));
                    }
                }
            }
        }
    }
    let lists = bin_pairs(&pairs, grid.num_cells());
    let mut surfaces = Vec::with_capacity(lists.items.len());
    for cell in 0..grid.num_cells() as u32 {
        let anchor = grid.cell_center(cell);
        surfaces.extend(lists.cell(cell).iter().map(|&p| cell_surface(&primitives[p as usize], anchor)));
    }
    (lists, surfaces)
}

/// The surface of a primitive about `anchor` (`CellSurface`), in f64 from its f32 points.
fn cell_surface(prim: &WallPrimitive, anchor: Vec3) -> CellSurface {
    let (n, a, o) = (primitive_normal(prim), Vec3::from(prim.a).as_dvec3(), anchor.as_dvec3());
    if prim.kind == PRIMITIVE_CYLINDER {
        // From the exact offset, not the f32 one: the latter's rounding (a unit of R's) would
        // enter ρ² − R² as 2 δw·w, where the runtime's 2 w·d⊥ only brings 2 δw·d⊥.
        let across = (o - a) - n * (o - a).dot(n);
        let offset = across.length_squared() - (prim.c[0] as f64).powi(2);
        let b = Vec3::from(prim.b).as_dvec3();
        return CellSurface {
            anchor: anchor.into(),
            offset: offset as f32,
            from_axis: across.as_vec3().into(),
            from_start: n.dot(o - a) as f32,
            from_end: n.dot(o - b) as f32,
            ..Default::default()
        };
    }
    // Along the exact edge normals: the contact pass's f32 ones (`edge_normal`) differ by their
    // rounding, which about the anchor turns lengths of the cell's size only, where about the
    // edge's first vertex it would turn the line by that rounding over the edge's length.
    let edge_offsets = if prim.kind == PRIMITIVE_TRIANGLE {
        let q = [prim.a, prim.b, prim.c].map(|q| Vec3::from(q).as_dvec3());
        [0, 1, 2].map(|k| (q[(k + 1) % 3] - q[k]).cross(n).normalize().dot(q[k] - o) as f32)
    } else {
        [0.0; 3]
    };
    CellSurface { anchor: anchor.into(), offset: n.dot(a - o) as f32, edge_offsets, ..Default::default() }
}

/// Distance from a point to a primitive's surface: the triangle; the whole plane, both sides; a
/// drum's lateral surface between its end circles, inside and out; a roll's solid body (zero
/// within it, to an end disc beyond one). In f64 from the
/// primitive's f32 points; a triangle's closest point in f32 about `p` (errors of its size).
fn surface_distance(prim: &WallPrimitive, p: DVec3) -> f64 {
    let point = |q: [f32; 3]| Vec3::from(q).as_dvec3();
    let (a, b) = (point(prim.a), point(prim.b));
    match prim.kind {
        PRIMITIVE_TRIANGLE => {
            let about_p = |q: DVec3| (q - p).as_vec3a();
            let q = closest_point_on_triangle(Vec3A::ZERO, about_p(a), about_p(b), about_p(point(prim.c)));
            q.point.length() as f64
        }
        PRIMITIVE_PLANE => (p - a).dot(b).abs(),
        _ => {
            let axis = b - a;
            let length = axis.length();
            let along = (p - a).dot(axis) / length;
            let radial = (p - a - axis * (along / length)).length();
            let beyond_ends = along - along.clamp(0.0, length);
            let (radius, inside) = (prim.c[0] as f64, prim.c[1] > 0.5);
            // A roll is solid: within its radius, its body (no distance) or an end disc.
            if !inside && radial < radius { beyond_ends.abs() } else { (radial - radius).hypot(beyond_ends) }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::sizes::Rng;

    /// Distance from p to a primitive's surface, in f64 and independently of `surface_distance`
    /// for planes and finite cylinders (triangles use the closest point that `walls.rs` and the
    /// contact tests verify).
    fn reference_distance(prim: &WallPrimitive, p: DVec3) -> f64 {
        let (a, b) = (Vec3::from(prim.a).as_dvec3(), Vec3::from(prim.b).as_dvec3());
        match prim.kind {
            PRIMITIVE_TRIANGLE => {
                let q = closest_point_on_triangle(p.as_vec3a(), a.as_vec3a(), b.as_vec3a(), prim.c.into());
                q.point.as_dvec3().distance(p)
            }
            PRIMITIVE_PLANE => (p - a).dot(b.normalize()).abs(),
            _ => {
                let axis = b - a;
                let t = ((p - a).dot(axis) / axis.length_squared()).clamp(0.0, 1.0);
                let foot = a + axis * t;
                let radial = p - a - axis * ((p - a).dot(axis) / axis.length_squared());
                let rim = foot + radial.normalize_or_zero() * prim.c[0] as f64;
                // A roll (outside) is solid: within its radius, its body or an end disc.
                if prim.c[1] < 0.5 && radial.length() < prim.c[0] as f64 {
                    return (p.distance_squared(foot) - radial.length_squared()).max(0.0).sqrt();
                }
                // Within the ends the nearest point is radial; beyond them, on the end circle.
                rim.distance(p)
            }
        }
    }

    /// A sphere touching a wall to within `TOUCHING_TOLERANCE` is placed, one overlapping it by
    /// more is not, whatever the coordinates: the bench's wall at 0.2792 m (f32: 1.2e-8 m inside)
    /// with the lattice centre 0.2772 m (f32: 1.3e-8 m outside), overlapping by 1.3e-5 of the
    /// radius in f32; and a floor anchored 5000 m away along it, whose anchor's size must not
    /// widen the tolerance (10 % overlap, and 2e-4 of the radius, are overlaps).
    #[test]
    fn touching_spheres_are_placed_and_overlapping_ones_are_not() {
        let grid = GridSpec::covering(Vec3::ZERO, Vec3::splat(0.3), 0.0044);
        let plane = |point: [f32; 3], normal: [f32; 3]| WallPrimitive {
            kind: PRIMITIVE_PLANE,
            a: point,
            b: normal,
            ..Default::default()
        };
        let primitives =
            vec![plane([0.2792, 0.0, 0.0], [-1.0, 0.0, 0.0]), plane([5000.0, 5000.0, 0.0], [0.0, 0.0, 1.0])];
        let (wall_cells, cell_surfaces) = bin_walls(&primitives, &grid, 0.002);
        let walls = WallSet { wall_cells, cell_surfaces, primitives, meshes: Vec::new() };
        let (r, x) = (0.002f32, (0.0022 + 62.5 * 0.0044) as f32);
        assert_eq!(walls.overlapped_by(&grid, Vec3::new(x, 0.1, 0.1), r), None, "touching x1");
        assert_eq!(walls.overlapped_by(&grid, Vec3::new(x + 4e-7, 0.1, 0.1), r), Some(0), "2e-4 into x1");
        assert_eq!(walls.overlapped_by(&grid, Vec3::new(0.1, 0.1, r), r), None, "touching the floor");
        assert_eq!(walls.overlapped_by(&grid, Vec3::new(0.1, 0.1, 0.9 * r), r), Some(0), "10 % into the floor");
        assert_eq!(walls.overlapped_by(&grid, Vec3::new(0.1, 0.1, r - 4e-7), r), Some(0), "2e-4 into the floor");
    }

    /// Every primitive within reach of a point is listed in the point's cell: random points, a
    /// tilted plane, an inside and an outside cylinder and a triangle, reach 1.5 mm in 4 mm cells.
    #[test]
    fn every_primitive_within_reach_is_listed_in_the_cell() {
        let grid = GridSpec::covering(Vec3::ZERO, Vec3::splat(0.2), 0.004);
        let prim = |kind, a: [f32; 3], b: [f32; 3], c: [f32; 3]| WallPrimitive { kind, a, b, c, ..Default::default() };
        let tilt = Vec3::new(0.3, -0.2, 1.0).normalize();
        let primitives = [
            prim(PRIMITIVE_PLANE, [0.1, 0.1, 0.05], tilt.into(), [0.0; 3]),
            prim(PRIMITIVE_CYLINDER, [0.02, 0.1, 0.1], [0.18, 0.1, 0.1], [0.07, 1.0, 0.0]),
            prim(PRIMITIVE_CYLINDER, [0.1, 0.03, 0.05], [0.1, 0.15, 0.12], [0.02, 0.0, 0.0]),
            prim(PRIMITIVE_TRIANGLE, [0.01, 0.02, 0.15], [0.19, 0.05, 0.17], [0.07, 0.18, 0.12]),
        ];
        let reach = 0.0015f32;
        let (cells, _) = bin_walls(&primitives, &grid, reach);
        let mut rng = Rng::new(7);
        let mut near = [0usize; 4];
        for _ in 0..200_000 {
            let p = DVec3::new(rng.range(0.0, 0.2), rng.range(0.0, 0.2), rng.range(0.0, 0.2));
            let listed = cells.cell(grid.cell_index(p.as_vec3()));
            for (k, prim) in primitives.iter().enumerate() {
                if reference_distance(prim, p) < reach as f64 {
                    near[k] += 1;
                    assert!(listed.contains(&(k as u32)), "primitive {k} within reach of {p} is not in its cell");
                }
            }
        }
        assert!(near.iter().all(|&n| n > 100), "too few points near the walls to mean anything: {near:?}");
        // Binning keeps only cells near the surfaces: a plane lists a slab, not the whole grid.
        let plane_cells = cells.items.iter().filter(|&&k| k == 0).count();
        assert!(plane_cells < grid.num_cells() / 10, "{plane_cells} of {} cells list the plane", grid.num_cells());
    }

    /// The surface each cell holds of a triangle a metre wide, of a tilted plane through a point
    /// a metre away and of a drum of R = 0.5 m on a tilted axis gives the distance of points in
    /// the cell (up to half a cell from its centre along each axis), computed in f32 as the
    /// contact pass does (`distance_from_plane`, `offset_from_axis`, `distance_from_edge`,
    /// `offset_from_end`), within four units in the last place of the cell size (1.5e-8 m here)
    /// of the exact distance from the plane through the f32 points or from the cylinder about the
    /// f32 axis (f64): the point's offset from the anchor is exact, and the products, sums, the
    /// offset's rounding and the subtraction each round by at most half a unit of lengths of the
    /// cell's size (the drum's terms by R times that, divided by about 2R). Measured 1.8, 1.8 and
    /// 3.0 units; from the points moved to x, as before, 1.3e-7, 9.6e-8 and 1.0e-7 m. Within a cell
    /// size of the drum's ends, the distance along the axis from the nearer end's plane
    /// (`offset_from_end`, an end disc's or a rim's part along the axis) likewise, against the
    /// axial part of the rim's point solved from the moved axis before: measured 1.1 units
    /// (4.1e-9 m, at 2,715 points) against 2.6e-7 m. Where the triangle's closest point is an
    /// edge, the distance from the edge's line (the face's distance and `distance_from_edge`):
    /// 2.6 units (9.5e-9 m, at 2,080 points) against 7.5e-8 m from the moved vertices.
    #[test]
    fn cell_surfaces_give_distances_to_the_rounding_of_the_cell_size() {
        use crate::layout::FEATURE_EDGE;
        use crate::physics::wall_geometry::{
            closest_point_on_cylinder, distance_from_edge, distance_from_plane, edge_normal, offset_from_axis,
            offset_from_end,
        };
        let grid = GridSpec::covering(Vec3::ZERO, Vec3::splat(1.2), 0.04);
        let prim = |kind, a: [f32; 3], b: [f32; 3], c: [f32; 3]| {
            with_normal(WallPrimitive { kind, a, b, c, ..Default::default() })
        };
        let tilt = DVec3::new(0.3, -0.5, 0.8).normalize().as_vec3();
        let primitives = [
            prim(PRIMITIVE_TRIANGLE, [0.05, 0.05, 0.1], [1.15, 0.1, 0.6], [0.3, 1.15, 1.1]),
            prim(PRIMITIVE_PLANE, [0.02, 0.03, 0.05], tilt.into(), [0.0; 3]),
            prim(PRIMITIVE_CYLINDER, [0.6, 0.05, 0.61], [0.63, 1.15, 0.58], [0.5, 1.0, 0.0]),
        ];
        let reach = 0.01f32;
        let (cells, surfaces) = bin_walls(&primitives, &grid, reach);
        let ulp = |d: f32| (d.next_up() - d) as f64;
        let bound = 4.0 * ulp(grid.cell_size);
        let mut rng = Rng::new(11);
        // Triangle, plane, drum, the drum's ends, the triangle's edges.
        let (mut worst, mut worst_before, mut tested) = ([0.0f64; 5], [0.0f64; 5], [0usize; 5]);
        for cell in 0..grid.num_cells() as u32 {
            let range = cells.offsets[cell as usize] as usize..cells.offsets[cell as usize + 1] as usize;
            for (&k, surface) in cells.items[range.clone()].iter().zip(&surfaces[range]) {
                let p = &primitives[k as usize];
                let (normal, a, n32) = (primitive_normal(p), Vec3::from(p.a), Vec3A::from(p.normal));
                let centre = grid.cell_center(cell).as_dvec3();
                for _ in 0..10 {
                    let jitter = DVec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
                    let x = (centre + jitter * 0.5 * grid.cell_size as f64).as_vec3();
                    let from_a = x.as_dvec3() - a.as_dvec3();
                    let (exact, got, before) = if p.kind == PRIMITIVE_CYLINDER {
                        let exact = (from_a - normal * from_a.dot(normal)).length() - p.c[0] as f64;
                        let got = offset_from_axis(n32, p.c[0], surface, x.into(), Vec3A::ZERO).1;
                        let d = Vec3A::from(x) - Vec3A::from(a);
                        (exact, got, (d - n32 * d.dot(n32)).length() - p.c[0])
                    } else {
                        let got = distance_from_plane(n32, surface, x.into(), Vec3A::ZERO);
                        (normal.dot(from_a), got, -n32.dot(Vec3A::from(a) - Vec3A::from(x)))
                    };
                    let mut record = |kind: usize, exact: f64, got: f32, before: f32| {
                        worst[kind] = worst[kind].max((got as f64 - exact).abs());
                        worst_before[kind] = worst_before[kind].max((before as f64 - exact).abs());
                        tested[kind] += 1;
                    };
                    record(k as usize, exact, got, before);
                    // Beside an edge, the distance from its line (an edge contact's length).
                    let moved = |q: [f32; 3]| Vec3A::from(q) - Vec3A::from(x);
                    let on_triangle = (p.kind == PRIMITIVE_TRIANGLE)
                        .then(|| closest_point_on_triangle(Vec3A::ZERO, moved(p.a), moved(p.b), moved(p.c)))
                        .filter(|q| q.feature == FEATURE_EDGE);
                    if let Some(on_triangle) = on_triangle {
                        let k = on_triangle.edge as usize;
                        let vertices = [p.a, p.b, p.c].map(|q| Vec3::from(q).as_dvec3());
                        let (q0, along) = (vertices[k], (vertices[(k + 1) % 3] - vertices[k]).normalize());
                        let from_q0 = x.as_dvec3() - q0;
                        let exact = (from_q0 - along * from_q0.dot(along)).length();
                        let outwards = edge_normal(p, on_triangle.edge);
                        let outside = distance_from_edge(outwards, on_triangle.edge, surface, x.into(), Vec3A::ZERO);
                        let to_line =
                            n32 * -distance_from_plane(n32, surface, x.into(), Vec3A::ZERO) - outwards * outside;
                        record(4, exact, to_line.length(), on_triangle.point.length());
                    }
                    // Beyond an end, within a cell size of its plane: the rim's and disc's part.
                    let beyond = [a, Vec3::from(p.b)].map(|end| normal.dot(x.as_dvec3() - end.as_dvec3()));
                    let beyond = if beyond[0] < 0.0 { beyond[0] } else { beyond[1].max(0.0) };
                    if p.kind == PRIMITIVE_CYLINDER && beyond != 0.0 && beyond.abs() < grid.cell_size as f64 {
                        let got = offset_from_end(n32, surface, x.into(), Vec3A::ZERO);
                        // The rim's point lies on the end's plane: minus its axial part is x's distance.
                        if let Some(rim) = closest_point_on_cylinder(Vec3A::ZERO, moved(p.a), moved(p.b), p.c[0], true)
                        {
                            record(3, beyond, got, -n32.dot(rim.point));
                        }
                    }
                }
            }
        }
        println!(
            "triangle, plane, drum, drum's ends, triangle's edges: largest error {:.2e}, {:.2e}, {:.2e}, {:.2e}, {:.2e} m \
             (bound {bound:.2e}); from the moved points {:.2e}, {:.2e}, {:.2e}, {:.2e}, {:.2e} m; {tested:?} points",
            worst[0],
            worst[1],
            worst[2],
            worst[3],
            worst[4],
            worst_before[0],
            worst_before[1],
            worst_before[2],
            worst_before[3],
            worst_before[4]
        );
        assert!(
            tested[..3].iter().all(|&n| n > 10_000) && tested[3..].iter().all(|&n| n > 1_000),
            "too few points: {tested:?}"
        );
        assert!(worst.iter().all(|&e| e <= bound), "errors {worst:?} beyond {bound:e} m");
    }
}
