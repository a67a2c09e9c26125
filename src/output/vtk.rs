//! VTK XML files for ParaView: particle point clouds and triangle meshes as PolyData (`.vtp`), and
//! `.pvd` collections that give a series of files its simulation times.
//!
//! Arrays are stored inline as base64 ("binary" format, no compression): each array is one base64
//! stream of a UInt32 little-endian byte count followed by the little-endian values, which is what VTK
//! reads for `header_type="UInt32"`. Values are converted to little endian explicitly, so the files are
//! the same whatever the host's byte order.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use super::atomic::{write_atomic, write_atomic_with};
use super::csv::push_number;

/// Point coordinates: f32 as the simulation holds them, or f64 where the writer has moved them
/// back to case coordinates far from the origin (`World::origin`), which f32 would round.
#[derive(Debug, Clone, Copy)]
pub enum Points<'a> {
    Single(&'a [[f32; 3]]),
    Double(&'a [[f64; 3]]),
}

impl Default for Points<'_> {
    fn default() -> Self {
        Points::Single(&[])
    }
}

impl<'a> Points<'a> {
    pub fn len(&self) -> usize {
        match self {
            Points::Single(p) => p.len(),
            Points::Double(p) => p.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn values(&self) -> Values<'a> {
        match *self {
            Points::Single(p) => Values::Float32(p.as_flattened()),
            Points::Double(p) => Values::Float64(p.as_flattened()),
        }
    }
}

/// Particles as points, with per-point data arrays; every array has one entry per position.
#[derive(Debug, Clone, Default)]
pub struct PointCloud<'a> {
    pub positions: Points<'a>,
    pub scalars: Vec<(&'a str, &'a [f32])>,
    pub vectors: Vec<(&'a str, &'a [[f32; 3]])>,
    pub integers: Vec<(&'a str, &'a [u32])>,
}

impl<'a> PointCloud<'a> {
    /// A cloud without data arrays; push onto the public fields to add some.
    pub fn new(positions: Points<'a>) -> Self {
        Self { positions, ..Self::default() }
    }
}

/// Writes `cloud` as PolyData with one vertex cell per point, so ParaView renders the points without a
/// Glyph filter and the point arrays are available for coloring and glyph scaling.
pub fn write_points_vtp(path: &Path, cloud: &PointCloud) -> io::Result<()> {
    let point_count = cloud.positions.len();
    let mut point_data = Vec::new();
    for &(name, values) in &cloud.scalars {
        point_data.push(DataArray { name, components: 1, values: Values::Float32(values) });
    }
    for &(name, values) in &cloud.vectors {
        point_data.push(DataArray { name, components: 3, values: Values::Float32(values.as_flattened()) });
    }
    for &(name, values) in &cloud.integers {
        point_data.push(DataArray { name, components: 1, values: Values::UInt32(values) });
    }
    check_tuple_counts(path, "point", point_count, &point_data)?;

    let last_index = int32_cell_value(path, point_count)?;
    let cells =
        Cells { kind: CellKind::Verts, connectivity: (0..last_index).collect(), offsets: (1..=last_index).collect() };
    write_polydata(path, &PolyData { points: cloud.positions, cells, point_data, cell_data: Vec::new() })
}

/// Writes a triangle surface (e.g. walls) as PolyData, with optional per-triangle scalars.
///
/// Every vertex index must be below `vertices.len()` and every scalar array must have one value per
/// triangle.
pub fn write_mesh_vtp(
    path: &Path,
    vertices: Points,
    triangles: &[[u32; 3]],
    cell_scalars: Vec<(&str, &[f32])>,
) -> io::Result<()> {
    let cell_data: Vec<DataArray> = cell_scalars
        .into_iter()
        .map(|(name, values)| DataArray { name, components: 1, values: Values::Float32(values) })
        .collect();
    check_tuple_counts(path, "triangle", triangles.len(), &cell_data)?;

    let vertex_count = int32_cell_value(path, vertices.len())?;
    // The last offset is 3 × the triangle count, so that must fit Int32 as well.
    let offset_end = int32_cell_value(path, triangles.len().saturating_mul(3))?;
    let mut connectivity = Vec::with_capacity(triangles.len() * 3);
    for (triangle_index, triangle) in triangles.iter().enumerate() {
        for &vertex in triangle {
            match i32::try_from(vertex) {
                Ok(vertex) if vertex < vertex_count => connectivity.push(vertex),
                _ => {
                    return Err(invalid_input(
                        path,
                        format!(
                            "triangle {triangle_index} refers to vertex {vertex}, but there are only {} \
                             vertices",
                            vertices.len()
                        ),
                    ));
                }
            }
        }
    }
    let cells = Cells { kind: CellKind::Polys, connectivity, offsets: (3..=offset_end).step_by(3).collect() };
    write_polydata(path, &PolyData { points: vertices, cells, point_data: Vec::new(), cell_data })
}

/// The files of a time series with their simulation times, written as a ParaView `.pvd` collection.
#[derive(Debug, Clone, Default)]
pub struct PvdSeries {
    entries: Vec<(f64, String)>,
}

impl PvdSeries {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a data file at simulation time `time` (seconds). `file` is relative to the `.pvd` file's
    /// directory, with `/` separators.
    pub fn push(&mut self, time: f64, file: impl Into<String>) {
        self.entries.push((time, file.into()));
    }

    /// Writes the whole collection atomically; call it after each push so the series on disk always
    /// lists exactly the data files written so far.
    pub fn write(&self, path: &Path) -> io::Result<()> {
        let mut xml = String::from(
            "<?xml version=\"1.0\"?>\n\
             <VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for (time, file) in &self.entries {
            xml.push_str("    <DataSet timestep=\"");
            push_number(&mut xml, *time);
            xml.push_str("\" group=\"\" part=\"0\" file=\"");
            xml.push_str(&escape_xml_attribute(file));
            xml.push_str("\"/>\n");
        }
        xml.push_str("  </Collection>\n</VTKFile>\n");
        write_atomic(path, xml.as_bytes())
    }
}

enum Values<'a> {
    Float32(&'a [f32]),
    Float64(&'a [f64]),
    UInt32(&'a [u32]),
    Int32(&'a [i32]),
}

impl Values<'_> {
    fn vtk_type(&self) -> &'static str {
        match self {
            Values::Float32(_) => "Float32",
            Values::Float64(_) => "Float64",
            Values::UInt32(_) => "UInt32",
            Values::Int32(_) => "Int32",
        }
    }

    fn len(&self) -> usize {
        match self {
            Values::Float32(values) => values.len(),
            Values::Float64(values) => values.len(),
            Values::UInt32(values) => values.len(),
            Values::Int32(values) => values.len(),
        }
    }

    fn extend_little_endian(&self, bytes: &mut Vec<u8>) {
        match self {
            Values::Float32(values) => bytes.extend(values.iter().flat_map(|value| value.to_le_bytes())),
            Values::Float64(values) => bytes.extend(values.iter().flat_map(|value| value.to_le_bytes())),
            Values::UInt32(values) => bytes.extend(values.iter().flat_map(|value| value.to_le_bytes())),
            Values::Int32(values) => bytes.extend(values.iter().flat_map(|value| value.to_le_bytes())),
        }
    }
}

struct DataArray<'a> {
    name: &'a str,
    components: usize,
    values: Values<'a>,
}

enum CellKind {
    Verts,
    Polys,
}

/// A VTK cell array: `offsets[i]` is the end of cell `i` in `connectivity`.
struct Cells {
    kind: CellKind,
    connectivity: Vec<i32>,
    offsets: Vec<i32>,
}

struct PolyData<'a> {
    points: Points<'a>,
    cells: Cells,
    point_data: Vec<DataArray<'a>>,
    cell_data: Vec<DataArray<'a>>,
}

fn write_polydata(path: &Path, poly_data: &PolyData) -> io::Result<()> {
    write_atomic_with(path, |writer| {
        let cell_count = poly_data.cells.offsets.len();
        let (vert_count, poly_count, cell_element) = match poly_data.cells.kind {
            CellKind::Verts => (cell_count, 0, "Verts"),
            CellKind::Polys => (0, cell_count, "Polys"),
        };
        writeln!(writer, "<?xml version=\"1.0\"?>")?;
        writeln!(
            writer,
            "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">"
        )?;
        writeln!(writer, "  <PolyData>")?;
        writeln!(
            writer,
            "    <Piece NumberOfPoints=\"{}\" NumberOfVerts=\"{vert_count}\" NumberOfLines=\"0\" \
             NumberOfStrips=\"0\" NumberOfPolys=\"{poly_count}\">",
            poly_data.points.len()
        )?;
        write_data_section(writer, "PointData", &poly_data.point_data)?;
        write_data_section(writer, "CellData", &poly_data.cell_data)?;
        write_data_section(
            writer,
            "Points",
            &[DataArray { name: "Points", components: 3, values: poly_data.points.values() }],
        )?;
        write_data_section(
            writer,
            cell_element,
            &[
                DataArray { name: "connectivity", components: 1, values: Values::Int32(&poly_data.cells.connectivity) },
                DataArray { name: "offsets", components: 1, values: Values::Int32(&poly_data.cells.offsets) },
            ],
        )?;
        writeln!(writer, "    </Piece>")?;
        writeln!(writer, "  </PolyData>")?;
        writeln!(writer, "</VTKFile>")
    })
}

fn write_data_section(writer: &mut BufWriter<File>, element: &str, arrays: &[DataArray]) -> io::Result<()> {
    writeln!(writer, "      <{element}>")?;
    for array in arrays {
        writeln!(
            writer,
            "        <DataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"binary\">",
            array.values.vtk_type(),
            escape_xml_attribute(array.name),
            array.components
        )?;
        writer.write_all(b"          ")?;
        writer.write_all(encode_array_payload(&array.values)?.as_bytes())?;
        writeln!(writer, "\n        </DataArray>")?;
    }
    writeln!(writer, "      </{element}>")
}

/// Base64 of the UInt32 byte count followed by the values, encoded as a single stream.
fn encode_array_payload(values: &Values) -> io::Result<String> {
    let byte_count = values.len() * if matches!(values, Values::Float64(_)) { 8 } else { 4 };
    let header = u32::try_from(byte_count).map_err(|_| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("a data array of {byte_count} bytes exceeds the 4 GiB limit of a UInt32 header"),
        )
    })?;
    let mut bytes = Vec::with_capacity(4 + byte_count);
    bytes.extend_from_slice(&header.to_le_bytes());
    values.extend_little_endian(&mut bytes);
    let mut encoded = String::new();
    push_base64(&mut encoded, &bytes);
    Ok(encoded)
}

fn check_tuple_counts(path: &Path, entity: &str, expected: usize, arrays: &[DataArray]) -> io::Result<()> {
    for array in arrays {
        let tuple_count = array.values.len() / array.components;
        if tuple_count != expected {
            return Err(invalid_input(
                path,
                format!("array {:?} has {tuple_count} values for {expected} {entity}s", array.name),
            ));
        }
    }
    Ok(())
}

/// Cell arrays are written as Int32, the type every VTK reader version accepts.
fn int32_cell_value(path: &Path, value: usize) -> io::Result<i32> {
    i32::try_from(value).map_err(|_| invalid_input(path, format!("{value} exceeds the Int32 range of VTK cell arrays")))
}

fn invalid_input(path: &Path, message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, format!("writing {}: {message}", path.display()))
}

fn escape_xml_attribute(text: &str) -> String {
    let mut escaped = String::with_capacity(text.len());
    for character in text.chars() {
        match character {
            '&' => escaped.push_str("&amp;"),
            '<' => escaped.push_str("&lt;"),
            '>' => escaped.push_str("&gt;"),
            '"' => escaped.push_str("&quot;"),
            '\'' => escaped.push_str("&apos;"),
            _ => escaped.push(character),
        }
    }
    escaped
}

const BASE64_ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 (RFC 4648, with `=` padding).
fn push_base64(encoded: &mut String, bytes: &[u8]) {
    encoded.reserve(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let byte_at = |index: usize| u32::from(chunk.get(index).copied().unwrap_or(0));
        let group = (byte_at(0) << 16) | (byte_at(1) << 8) | byte_at(2);
        let sextet = |shift: u32| char::from(BASE64_ALPHABET[((group >> shift) & 0x3f) as usize]);
        encoded.push(sextet(18));
        encoded.push(sextet(12));
        encoded.push(if chunk.len() > 1 { sextet(6) } else { '=' });
        encoded.push(if chunk.len() > 2 { sextet(0) } else { '=' });
    }
}

/// Decodes base64 (RFC 4648, padded), as `push_base64` writes it.
fn decode_base64(text: &str) -> io::Result<Vec<u8>> {
    let bad = |what: String| io::Error::new(io::ErrorKind::InvalidData, what);
    if !text.len().is_multiple_of(4) {
        return Err(bad(format!("base64 length {} is not a multiple of 4", text.len())));
    }
    let mut bytes = Vec::with_capacity(text.len() / 4 * 3);
    for quad in text.as_bytes().chunks(4) {
        let padding = quad.iter().rev().take_while(|&&character| character == b'=').count();
        let mut group = 0u32;
        for &character in &quad[..4 - padding] {
            let sextet = BASE64_ALPHABET
                .iter()
                .position(|&letter| letter == character)
                .ok_or_else(|| bad(format!("invalid base64 character {:?}", char::from(character))))?;
            group = (group << 6) | sextet as u32;
        }
        group <<= 6 * padding;
        bytes.extend_from_slice(&group.to_be_bytes()[1..4 - padding]);
    }
    Ok(bytes)
}

/// The point coordinates of a PolyData file this module wrote (Float32 or Float64), in f64: for
/// checks of what a run wrote.
pub fn read_points(path: &Path) -> io::Result<Vec<[f64; 3]>> {
    let xml = std::fs::read_to_string(path)?;
    let bad = |what: &str| invalid_input(path, what.to_string());
    let marker = xml.find("Name=\"Points\"").ok_or_else(|| bad("no Points array"))?;
    let tag_start = xml[..marker].rfind('<').ok_or_else(|| bad("no Points tag"))?;
    let content_start = marker + xml[marker..].find('>').ok_or_else(|| bad("an unclosed Points tag"))? + 1;
    let content_end =
        content_start + xml[content_start..].find("</DataArray>").ok_or_else(|| bad("an unclosed Points array"))?;
    let decoded = decode_base64(xml[content_start..content_end].trim())?;
    let payload = decoded.get(4..).ok_or_else(|| bad("a Points array without its header"))?;
    let values: Vec<f64> = if xml[tag_start..content_start].contains("type=\"Float64\"") {
        payload.chunks_exact(8).map(|w| f64::from_le_bytes(w.try_into().unwrap())).collect()
    } else {
        payload.chunks_exact(4).map(|w| f32::from_le_bytes(w.try_into().unwrap()) as f64).collect()
    };
    Ok(values.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::fresh_test_dir;
    use std::fs;

    struct WrittenArray {
        opening_tag: String,
        header: u32,
        payload: Vec<u8>,
    }

    /// The first DataArray whose opening tag contains `tag_marker`, with its base64 content decoded.
    fn find_array(xml: &str, tag_marker: &str) -> WrittenArray {
        let marker_at = xml.find(tag_marker).unwrap_or_else(|| panic!("{tag_marker} not found"));
        let tag_start = xml[..=marker_at].rfind('<').unwrap();
        let content_start = marker_at + xml[marker_at..].find('>').unwrap() + 1;
        let content_end = content_start + xml[content_start..].find("</DataArray>").unwrap();
        let decoded = decode_base64(xml[content_start..content_end].trim()).unwrap();
        let header = u32::from_le_bytes(decoded[..4].try_into().unwrap());
        WrittenArray { opening_tag: xml[tag_start..content_start].to_string(), header, payload: decoded[4..].to_vec() }
    }

    fn words(payload: &[u8]) -> impl Iterator<Item = [u8; 4]> + '_ {
        payload.chunks_exact(4).map(|word| word.try_into().unwrap())
    }

    fn as_f32(payload: &[u8]) -> Vec<f32> {
        words(payload).map(f32::from_le_bytes).collect()
    }

    fn as_u32(payload: &[u8]) -> Vec<u32> {
        words(payload).map(u32::from_le_bytes).collect()
    }

    fn as_i32(payload: &[u8]) -> Vec<i32> {
        words(payload).map(i32::from_le_bytes).collect()
    }

    #[test]
    fn base64_matches_rfc_4648_vectors() {
        let vectors = [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ];
        for (input, expected) in vectors {
            let mut encoded = String::new();
            push_base64(&mut encoded, input.as_bytes());
            assert_eq!(encoded, expected, "base64 of {input:?}");
            assert_eq!(decode_base64(&encoded).unwrap(), input.as_bytes());
        }
        let all_bytes: Vec<u8> = (0..=255).collect();
        let mut encoded = String::new();
        push_base64(&mut encoded, &all_bytes);
        assert_eq!(decode_base64(&encoded).unwrap(), all_bytes);
    }

    #[test]
    fn point_cloud_arrays_decode_back_exactly() {
        let dir = fresh_test_dir("vtk_point_cloud");
        let path = dir.join("particles_000001.vtp");
        let positions = [[0.0, -1.5, 2.25], [1e-6, 3.4028235e38, -0.0], [0.1, 0.2, 0.3]];
        let radii = [0.001, 0.0015, 0.002];
        let velocities = [[1.0, 2.0, 3.0], [-4.0, 5.5, f32::MIN_POSITIVE], [7.0, 8.0, 9.0]];
        let ids = [7, u32::MAX, 0];
        let mut cloud = PointCloud::new(Points::Single(&positions));
        cloud.scalars.push(("radius_m", &radii));
        cloud.vectors.push(("velocity_m_per_s", &velocities));
        cloud.integers.push(("id", &ids));

        write_points_vtp(&path, &cloud).unwrap();
        let xml = fs::read_to_string(&path).unwrap();

        assert!(xml.starts_with(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" \
                                 byte_order=\"LittleEndian\" header_type=\"UInt32\">"
        ));
        assert!(xml.contains(
            "<Piece NumberOfPoints=\"3\" NumberOfVerts=\"3\" NumberOfLines=\"0\" \
                              NumberOfStrips=\"0\" NumberOfPolys=\"0\">"
        ));

        let points = find_array(&xml[xml.find("<Points>").unwrap()..], "<DataArray");
        assert!(points.opening_tag.contains("type=\"Float32\""), "{}", points.opening_tag);
        assert!(points.opening_tag.contains("NumberOfComponents=\"3\""), "{}", points.opening_tag);
        assert!(points.opening_tag.contains("format=\"binary\""), "{}", points.opening_tag);
        assert_eq!(points.header, 36);
        assert_eq!(points.payload.len(), 36);
        let expected_bits: Vec<u32> = positions.as_flattened().iter().map(|value| value.to_bits()).collect();
        let written_bits: Vec<u32> = as_f32(&points.payload).iter().map(|value| value.to_bits()).collect();
        assert_eq!(written_bits, expected_bits);

        let radius = find_array(&xml, "Name=\"radius_m\"");
        assert!(radius.opening_tag.contains("type=\"Float32\" Name=\"radius_m\" NumberOfComponents=\"1\""));
        assert_eq!(radius.header, 12);
        assert_eq!(as_f32(&radius.payload), radii);

        let velocity = find_array(&xml, "Name=\"velocity_m_per_s\"");
        assert!(velocity.opening_tag.contains("NumberOfComponents=\"3\""));
        assert_eq!(velocity.header, 36);
        assert_eq!(as_f32(&velocity.payload), velocities.as_flattened());

        let id = find_array(&xml, "Name=\"id\"");
        assert!(id.opening_tag.contains("type=\"UInt32\""));
        assert_eq!(id.header, 12);
        assert_eq!(as_u32(&id.payload), ids);

        let verts = &xml[xml.find("<Verts>").unwrap()..];
        assert_eq!(as_i32(&find_array(verts, "Name=\"connectivity\"").payload), [0, 1, 2]);
        assert_eq!(as_i32(&find_array(verts, "Name=\"offsets\"").payload), [1, 2, 3]);

        // The point arrays sit inside PointData, before the Points section.
        let point_data = &xml[xml.find("<PointData>").unwrap()..xml.find("</PointData>").unwrap()];
        assert_eq!(point_data.matches("<DataArray").count(), 3);
        assert_eq!(file_names_in(&dir), ["particles_000001.vtp"]);
    }

    #[test]
    fn empty_point_cloud_has_zero_length_arrays() {
        let dir = fresh_test_dir("vtk_empty_cloud");
        let path = dir.join("empty.vtp");

        write_points_vtp(&path, &PointCloud::new(Points::Single(&[]))).unwrap();

        let xml = fs::read_to_string(&path).unwrap();
        assert!(xml.contains("NumberOfPoints=\"0\""));
        let points = find_array(&xml[xml.find("<Points>").unwrap()..], "<DataArray");
        assert_eq!((points.header, points.payload.len()), (0, 0));
    }

    #[test]
    fn point_array_of_wrong_length_is_rejected_before_writing() {
        let dir = fresh_test_dir("vtk_wrong_length");
        let path = dir.join("particles.vtp");
        let positions = [[0.0; 3]; 2];
        let mut cloud = PointCloud::new(Points::Single(&positions));
        cloud.scalars.push(("radius_m", &[0.001]));

        let error = write_points_vtp(&path, &cloud).unwrap_err();

        assert_eq!(error.kind(), io::ErrorKind::InvalidInput);
        let message = error.to_string();
        assert!(message.contains("radius_m") && message.contains("particles.vtp"), "{message}");
        assert!(file_names_in(&dir).is_empty());
    }

    #[test]
    fn mesh_writes_triangles_and_cell_scalars() {
        let dir = fresh_test_dir("vtk_mesh");
        let path = dir.join("walls.vtp");
        let vertices = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
        let triangles = [[0, 1, 2], [0, 2, 3]];
        let wear = [0.5, 1.25];

        write_mesh_vtp(&path, Points::Single(&vertices), &triangles, vec![("wear_m", &wear)]).unwrap();
        let xml = fs::read_to_string(&path).unwrap();

        assert!(xml.contains(
            "NumberOfPoints=\"4\" NumberOfVerts=\"0\" NumberOfLines=\"0\" \
                              NumberOfStrips=\"0\" NumberOfPolys=\"2\""
        ));
        let points = find_array(&xml[xml.find("<Points>").unwrap()..], "<DataArray");
        assert_eq!(points.header, 48);
        assert_eq!(as_f32(&points.payload), vertices.as_flattened());
        let polys = &xml[xml.find("<Polys>").unwrap()..];
        let connectivity = find_array(polys, "Name=\"connectivity\"");
        assert_eq!(connectivity.header, 24);
        assert_eq!(as_i32(&connectivity.payload), [0, 1, 2, 0, 2, 3]);
        assert_eq!(as_i32(&find_array(polys, "Name=\"offsets\"").payload), [3, 6]);
        let cell_data = &xml[xml.find("<CellData>").unwrap()..xml.find("</CellData>").unwrap()];
        assert_eq!(as_f32(&find_array(cell_data, "Name=\"wear_m\"").payload), wear);
    }

    #[test]
    fn mesh_with_bad_index_or_scalar_count_is_rejected() {
        let dir = fresh_test_dir("vtk_bad_mesh");
        let path = dir.join("walls.vtp");
        let vertices = [[0.0; 3]; 3];

        let error = write_mesh_vtp(&path, Points::Single(&vertices), &[[0, 1, 3]], Vec::new()).unwrap_err();
        assert_eq!(error.kind(), io::ErrorKind::InvalidInput);
        assert!(error.to_string().contains("vertex 3"), "{error}");

        let error =
            write_mesh_vtp(&path, Points::Single(&vertices), &[[0, 1, 2]], vec![("wear_m", &[1.0, 2.0])]).unwrap_err();
        assert_eq!(error.kind(), io::ErrorKind::InvalidInput);
        assert!(file_names_in(&dir).is_empty());
    }

    #[test]
    fn pvd_lists_entries_in_push_order_with_times() {
        let dir = fresh_test_dir("vtk_pvd");
        let path = dir.join("particles.pvd");
        let entries = [(0.0, "particles_0.vtp"), (2.5e-4, "particles_1.vtp"), (0.1, "a&b/particles_2.vtp")];
        let mut series = PvdSeries::new();
        for (time, file) in entries {
            series.push(time, file);
        }

        series.write(&path).unwrap();
        let xml = fs::read_to_string(&path).unwrap();

        assert!(xml.contains("<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">"));
        let datasets: Vec<&str> = xml.lines().filter(|line| line.trim_start().starts_with("<DataSet")).collect();
        assert_eq!(datasets.len(), entries.len());
        for (line, (time, file)) in datasets.iter().zip(entries) {
            let attribute = |name: &str| {
                let start = line.find(&format!(" {name}=\"")).unwrap() + name.len() + 3;
                &line[start..start + line[start..].find('"').unwrap()]
            };
            assert_eq!(attribute("timestep").parse::<f64>().unwrap(), time, "{line}");
            assert_eq!(attribute("file").replace("&amp;", "&"), file, "{line}");
        }
        assert!(xml.trim_end().ends_with("</Collection>\n</VTKFile>"));
    }

    fn file_names_in(dir: &Path) -> Vec<String> {
        fs::read_dir(dir).unwrap().map(|entry| entry.unwrap().file_name().into_string().unwrap()).collect()
    }
}
