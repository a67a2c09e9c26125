//! Closest points on wall primitives (exact sphere-triangle contact, Ericson 2004, "Real-Time
//! Collision Detection", sec. 5.1.5), and the rule that keeps a flat mesh from counting one
//! contact twice at shared edges and vertices.

use crate::layout::{
    CellSurface, FEATURE_DISC, FEATURE_EDGE, FEATURE_FACE, FEATURE_INNER_EDGE, FEATURE_INNER_FACE, FEATURE_VERTEX,
    PRIMITIVE_CYLINDER, PRIMITIVE_TRIANGLE, WallPrimitive,
};
use glam::Vec3A;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    pub point: Vec3A,
    /// `FEATURE_FACE`, `FEATURE_EDGE` or `FEATURE_VERTEX`.
    pub feature: u32,
    /// Which edge of a triangle holds an edge point: 0 ab, 1 bc, 2 ca (0 otherwise).
    pub edge: u32,
}

/// Triangle abc relabelled, keeping its cycle, from the vertex opposite its longest edge: the
/// two edges from it meet at the largest angle, so what is built on them (the normal, Ericson's
/// face point) rounds relative to the result even for a sliver, whose two long edges are nearly
/// parallel. On half a 100 mm × 0.87 mm strip of a CAD cylinder (0.5° between its long edges),
/// built on those edges, the face point of a point 5 mm above it came out up to 10 µm along the
/// strip. With the relabelled triangle's first edge, as an edge of abc (0 ab, 1 bc, 2 ca): its
/// second edge, from its first vertex, is the one after that, and its third the one before.
fn from_largest_angle(a: Vec3A, b: Vec3A, c: Vec3A) -> (Vec3A, Vec3A, Vec3A, u32) {
    let (ab2, bc2, ca2) = ((b - a).length_squared(), (c - b).length_squared(), (a - c).length_squared());
    if ab2 >= bc2 && ab2 >= ca2 {
        (c, a, b, 2)
    } else if bc2 >= ca2 {
        (a, b, c, 0)
    } else {
        (b, c, a, 1)
    }
}

/// Closest point of triangle abc to p, by Voronoi regions (Ericson 5.1.5), with the feature
/// (face interior, edge, vertex) that holds it; the vertices taken `from_largest_angle`.
pub fn closest_point_on_triangle(p: Vec3A, a: Vec3A, b: Vec3A, c: Vec3A) -> ClosestPoint {
    let (a, b, c, first_edge) = from_largest_angle(a, b, c);
    let point = |point, feature| ClosestPoint { point, feature, edge: 0 };
    let on_edge = |point, k: u32| ClosestPoint { point, feature: FEATURE_EDGE, edge: (first_edge + k) % 3 };
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return point(a, FEATURE_VERTEX);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return point(b, FEATURE_VERTEX);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return on_edge(a + ab * v, 0);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return point(c, FEATURE_VERTEX);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return on_edge(a + ac * w, 2);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return on_edge(b + (c - b) * w, 1);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    point(a + ab * v + ac * w, FEATURE_FACE)
}

/// Signed distance of a sphere's full centre (f32 `x` plus `residual`) from a face or plane along
/// its unit `normal`, from its `surface` about the sphere's cell: n·((x − anchor) + residual) −
/// offset. The anchor is the cell's centre, so x − anchor is exact (Sterbenz 1974) or of the
/// cell's size, and the distance is resolved to the rounding of lengths of that size.
pub fn distance_from_plane(normal: Vec3A, surface: &CellSurface, x: Vec3A, residual: Vec3A) -> f32 {
    normal.dot((x - Vec3A::from(surface.anchor)) + residual) - surface.offset
}

/// The unit normal, within the face's plane, out of a triangle across its `edge` (0 ab, 1 bc,
/// 2 ca): (q1 − q0) × n normalised, from the f32 vertices and the stored normal, as the GPU
/// computes it (its cell's `CellSurface::edge_offsets` are measured along the exact one, in f64).
pub fn edge_normal(prim: &WallPrimitive, edge: u32) -> Vec3A {
    let outwards = edge_vector(prim, edge).cross(Vec3A::from(prim.normal));
    outwards / outwards.length()
}

/// A triangle's `edge` (0 ab, 1 bc, 2 ca) as the vector q1 − q0 of its f32 vertices.
fn edge_vector(prim: &WallPrimitive, edge: u32) -> Vec3A {
    let vertices = [prim.a, prim.b, prim.c].map(Vec3A::from);
    vertices[(edge as usize + 1) % 3] - vertices[edge as usize]
}

/// Signed distance of the full centre, within the face's plane, outside a triangle's `edge` line
/// (along its `edge_normal` m, `outwards`): m·((x − anchor) + residual) − edge_offsets[edge],
/// resolved as in `distance_from_plane`, where from the edge's ends moved to the centre it would carry the
/// rounding of the far end's distance.
pub fn distance_from_edge(outwards: Vec3A, edge: u32, surface: &CellSurface, x: Vec3A, residual: Vec3A) -> f32 {
    outwards.dot((x - Vec3A::from(surface.anchor)) + residual) - surface.edge_offsets[edge as usize]
}

/// The direction of the full centre's offset ρ from a cylinder's axis (unit `axis`, `radius` R),
/// and its distance ρ − R from the curved surface, from the cylinder's `surface` about the
/// sphere's cell: with d⊥ the part of (x − anchor) + residual across the axis and
/// w = `from_axis`, ρ = w + d⊥ and
/// ρ² − R² = (|w|² − R²) + (2w + d⊥)·d⊥, whose first term is computed once in f64; then
/// ρ − R = (ρ² − R²)/(ρ + R). Each term is a product of R and a length of the cell's size, so the
/// distance is resolved as in `distance_from_plane`, where the lengths of R's size themselves
/// would round to R's ulp (3.7e-9 m within 5 cm of the axis, 3e-8 m within 0.5 m, 6e-8 m beyond).
pub fn offset_from_axis(axis: Vec3A, radius: f32, surface: &CellSurface, x: Vec3A, residual: Vec3A) -> (Vec3A, f32) {
    let d = (x - Vec3A::from(surface.anchor)) + residual;
    let across = d - axis * d.dot(axis);
    let w = Vec3A::from(surface.from_axis);
    let rho = w + across;
    let power = surface.offset + (w * 2.0 + across).dot(across);
    let length = rho.length();
    (rho / length, power / (length + radius))
}

/// The full centre's distance along a cylinder's unit `axis` from the plane of its nearer end,
/// u·(x − end), from the cylinder's `surface` about the sphere's cell: from_start + u·d or
/// from_end + u·d (d as in `offset_from_axis`), whichever is smaller in size; beyond an end that
/// end's (beyond a both are negative and a's is the smaller, beyond b both positive). Resolved as
/// in `distance_from_plane`, where moved from the end, whose centre may lie a radius away, it
/// would round to the unit of that distance.
pub fn offset_from_end(axis: Vec3A, surface: &CellSurface, x: Vec3A, residual: Vec3A) -> f32 {
    let along = axis.dot((x - Vec3A::from(surface.anchor)) + residual);
    let (from_start, from_end) = (surface.from_start + along, surface.from_end + along);
    if from_start + from_end < 0.0 { from_start } else { from_end }
}

/// Closest point to p of a finite cylinder (axis a→b, radius): a solid roll (`inside` false) or a
/// drum (`inside` true), an open shell of no thickness that acts from both sides, like a mesh.
/// Where p projects within the axis span, the curved surface: a roll's from outside its radius
/// (`FEATURE_FACE`; `None` within, in its body), a drum's from outside (`FEATURE_FACE`) or within
/// it (`FEATURE_INNER_FACE`). Beyond an end: within a roll's radius its flat end disc
/// (`FEATURE_DISC`, the foot of p on the end plane), else the rim, the nearest point of the end's
/// circle (`FEATURE_EDGE` from outside the radius, `FEATURE_INNER_EDGE` from within a drum's).
/// `None` on the axis line of a drum (every point of the shell is as near).
pub fn closest_point_on_cylinder(p: Vec3A, a: Vec3A, b: Vec3A, radius: f32, inside: bool) -> Option<ClosestPoint> {
    let axis = b - a;
    let t = (p - a).dot(axis) / axis.length_squared();
    let on_axis = a + axis * t;
    let radial = p - on_axis;
    let distance = radial.length();
    let within = distance < radius;
    let in_span = (0.0..=1.0).contains(&t);
    let end = if t < 0.0 { a } else { b };
    if within && !inside {
        return (!in_span).then_some(ClosestPoint { point: end + radial, feature: FEATURE_DISC, edge: 0 });
    }
    if distance == 0.0 {
        return None;
    }
    let (surface, rim) = if within { (FEATURE_INNER_FACE, FEATURE_INNER_EDGE) } else { (FEATURE_FACE, FEATURE_EDGE) };
    if in_span {
        // Stepped from p by the gap R - |ρ|, not out from the axis by R, which would add the
        // rounding of R itself. The gap still rounds to R's ulp; the contact pass measures it
        // from the cylinder's surface about the cell instead (`offset_from_axis`).
        return Some(ClosestPoint { point: p + radial * ((radius - distance) / distance), feature: surface, edge: 0 });
    }
    Some(ClosestPoint { point: end + radial * (radius / distance), feature: rim, edge: 0 })
}

/// Distance under which two contact points count as one: relative to the particle radius, plus
/// the f32 resolution of the coordinates (plant meshes sit metres from the origin).
pub fn same_point_tolerance(point: Vec3A, radius: f32) -> f32 {
    1e-4 * radius + 4.0 * f32::EPSILON * point.abs().max_element()
}

/// Whether `point` lies on `triangle`, to within `same_point_tolerance`.
pub fn lies_on_triangle(point: Vec3A, triangle: [Vec3A; 3], radius: f32) -> bool {
    let tolerance = same_point_tolerance(point, radius);
    let [a, b, c] = triangle;
    closest_point_on_triangle(point, a, b, c).point.distance_squared(point) <= tolerance * tolerance
}

/// Whether a candidate triangle contact is none of its own because its point lies on `other`'s
/// triangle (`lies_on_triangle`), accepted or itself dropped (`cpu::contacts::select_wall_contacts`):
/// the distance to a triangle is convex over it, so from that point it falls towards the other's
/// closest point, which is nearer, and the point is no local minimum of the distance to the mesh.
/// That is a shared edge or vertex of a flat or convex mesh, which every triangle around it
/// reports, and an edge seen through a neighbour that was itself dropped: at a fold, the flat
/// face's triangle that touches the fold line only at a vertex, or the diagonal of a CAD strip
/// whose other half reports the fold line. Decided from the points, whichever of the two the
/// order by distance puts first: over a shallow ridge a face contact and the neighbour's edge
/// contact on it lie a few units in the last place apart in distance, and taken as the nearer,
/// the edge once dropped the face, whose plane and wedges differ (validation.md, Known defects). Where
/// each point lies on the other's triangle (both report one shared edge or vertex) they are one
/// contact, kept once: the face before the edge before the vertex, then the one first in the
/// order (`other_first`).
pub fn lies_on_other_contact(
    candidate: &TriangleContact,
    other: &TriangleContact,
    other_first: bool,
    radius: f32,
) -> bool {
    lies_on_triangle(candidate.point, other.triangle, radius)
        && (!lies_on_triangle(other.point, candidate.triangle, radius)
            || other.feature < candidate.feature
            || (other.feature == candidate.feature && other_first))
}

/// A triangle's contact with a sphere: the closest point, its offset from the sphere's centre,
/// and its feature.
#[derive(Clone, Copy, Debug)]
pub struct TriangleContact {
    pub point: Vec3A,
    pub offset: Vec3A,
    pub feature: u32,
    pub triangle: [Vec3A; 3],
}

impl TriangleContact {
    /// Whether the contact's point is the foot of the centre on the triangle's plane (a face
    /// contact, or an edge or vertex contact where the mesh is flat), to within
    /// `same_point_tolerance`.
    fn is_flat(&self, radius: f32) -> bool {
        self.offset.cross(unit_normal(self.triangle)).length() <= same_point_tolerance(self.point, radius)
    }
}

/// The unit normal of `triangle`, oriented as (b - a) × (c - a), from its best-conditioned edges.
fn unit_normal(triangle: [Vec3A; 3]) -> Vec3A {
    let [a, b, c] = triangle;
    let (a, b, c, _) = from_largest_angle(a, b, c);
    (b - a).cross(c - a).normalize()
}

/// Whether `point` lies in the plane of `triangle`, to within `same_point_tolerance`.
fn lies_in_plane_of(point: Vec3A, triangle: [Vec3A; 3], radius: f32) -> bool {
    (point - triangle[0]).dot(unit_normal(triangle)).abs() <= same_point_tolerance(point, radius)
}

/// Whether a candidate triangle contact duplicates an accepted one, besides lying on another
/// candidate's triangle (`lies_on_other_contact`, which also settles an accepted point on the
/// candidate's triangle). Candidates are visited nearest first, faces before edges before
/// vertices, so each real contact is taken once. A candidate is the same contact when
/// - it is an edge or vertex contact whose point lies in the plane of an accepted face contact (a
///   neighbour's edge seen through the face of a flat mesh);
/// - the two triangles are coplanar where they touch, each point in the other's plane, and one
///   contact is flat, its point the foot of the centre (near a vertex of a flat mesh, a triangle
///   whose closest point is on an edge a few tolerances from the accepted edge contact's; a
///   particle in the corner of a hole touches two coplanar triangles' edges, neither flat, and
///   both act).
pub fn is_duplicate_contact(candidate: &TriangleContact, accepted: &TriangleContact, radius: f32) -> bool {
    let in_accepted_plane = lies_in_plane_of(candidate.point, accepted.triangle, radius);
    (in_accepted_plane && candidate.feature != FEATURE_FACE && accepted.feature == FEATURE_FACE)
        || (in_accepted_plane
            && lies_in_plane_of(accepted.point, candidate.triangle, radius)
            && (accepted.is_flat(radius) || candidate.is_flat(radius)))
}

/// Where two wall contacts' tangent half-spaces overlap, the closest point of that overlap to the
/// sphere's centre, as an offset from it, when it lies within `radius`; `None` otherwise.
///
/// Each contact stands for the half-space behind its tangent plane: the plane through its point
/// normal to the offset o from the centre, y·o ≥ |o|². A sphere pressed into two of them is
/// pressed into their union, and the contact laws summed over both count the part the half-spaces
/// share twice; that part is a wedge whose overlap with the sphere is taken back
/// (inclusion–exclusion, `resolve_wall_contacts`, where it counts only if the point lies in both
/// contacts' solids). The wedge's closest point is the second contact's point when that lies
/// behind the first plane, o₁·(o₁ − o₂) ≤ 0 (coincident planes: the shared part is the whole
/// contact), the first's when o₂·(o₂ − o₁) ≤ 0, else on the planes' line of intersection,
/// reached from o₂ along the second plane: y = o₂ + (o₁·(o₁ − o₂) / |u|²) u with u the part of
/// o₁ − o₂ across o₂, u = (o₁ − o₂) + (o₂·(o₂ − o₁) / |o₂|²) o₂, so |y|² = |o₂|² + (o₁·(o₁ − o₂))² / |u|²
/// is never less than |o₂|² (a wedge is never deeper than the second contact). Written with the
/// difference o₁ − o₂, which f32 holds to its last bits where the two contacts nearly coincide,
/// the tests and the step stay accurate where unit normals, or the line's coefficients in o₁
/// and o₂, would round to noise; antiparallel planes (u = 0) share nothing. Two faces meeting in a
/// valley at a few degrees both touch a sphere above the wedge between their normals, and the
/// wedge term is what makes their sum one contact: it equals the second face's contact where that
/// contact begins (the edge), so the force is continuous, and over a flat join it is the whole of
/// it. In a steep corner the line lies beyond the sphere (at r √2 in a right angle) and both
/// contacts act in full.
pub fn shared_wedge_point(first: Vec3A, second: Vec3A, radius: f32) -> Option<WedgePoint> {
    let apart = first - second;
    let first_behind = first.dot(apart);
    let second_behind = -second.dot(apart);
    let (point, shares) = if first_behind <= 0.0 {
        (second, [0.0, 1.0])
    } else if second_behind <= 0.0 {
        (first, [1.0, 0.0])
    } else {
        // From the second contact's point along its plane, towards the first plane: u is the
        // part of o₁ − o₂ across o₂, and the line is reached at o₂ + (o₁·(o₁ − o₂) / |u|²) u.
        let along = apart + second * (second_behind / second.length_squared());
        let along2 = along.length_squared();
        if along2 <= 0.0 {
            return None;
        }
        // The first share is the step along u; the second, by symmetry, the step from o₁ along
        // the first plane, each free of the cancellation that 1 - μ₁ o₁·o₂ / |o₂|² would bring
        // where the planes nearly coincide.
        let back = first * (first_behind / first.length_squared()) - apart;
        let back2 = back.length_squared();
        if back2 <= 0.0 {
            return None;
        }
        let share_first = first_behind / along2;
        (second + along * share_first, [share_first, second_behind / back2])
    };
    (point.length_squared() < radius * radius).then_some(WedgePoint { point, shares })
}

/// The closest point of a wedge two contacts share (`shared_wedge_point`), an offset from the
/// centre, and its shares: y = μ₁ o₁ + μ₂ o₂, the Lagrange multipliers of the two planes over
/// their distances (0 for a plane the point does not lie on).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WedgePoint {
    pub point: Vec3A,
    pub shares: [f32; 2],
}

/// How a wall contact's normal turns as the sphere's centre moves, from how its closest point
/// follows the centre: the part of a tangential motion w that the point does not follow,
/// (I − ∂q/∂x) w = `across` w + (`along` − `across`) (d·w) d for the unit tangent d =
/// `direction`, so that ∂n/∂x w = −(I − ∂q/∂x) w / ρ at distance ρ. A face's point follows every
/// motion (0, 0; so do a plane's and an end disc's); an edge's follows along the edge, d, and
/// none across it (0, 1); a vertex's none (1, 1); a cylinder's curved surface along the axis, d,
/// and around it by R / (R ± ρ), from outside or within (0, 1 − R / (R ± ρ)); a rim along its
/// circle, d, by R / (R ± ρ⊥), ρ⊥ the offset's part across the axis (1 − R / (R ± ρ⊥), 1).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NormalTurning {
    pub direction: Vec3A,
    pub along: f32,
    pub across: f32,
}

impl NormalTurning {
    /// A face, a plane, an end disc: the normal does not turn.
    pub const NONE: NormalTurning = NormalTurning { direction: Vec3A::ZERO, along: 0.0, across: 0.0 };
    /// A vertex: the normal turns with every tangential motion.
    pub const VERTEX: NormalTurning = NormalTurning { direction: Vec3A::ZERO, along: 1.0, across: 1.0 };

    /// (I − ∂q/∂x) w, for w in the contact's tangent plane.
    fn unfollowed(&self, w: Vec3A) -> Vec3A {
        w * self.across + self.direction * ((self.along - self.across) * self.direction.dot(w))
    }
}

/// The `NormalTurning` of a contact on `feature` of `prim` (a triangle's edge `edge`), whose
/// closest point `point` (world) lies `offset` from the centre.
pub fn normal_turning(prim: &WallPrimitive, feature: u32, edge: u32, point: Vec3A, offset: Vec3A) -> NormalTurning {
    match (prim.kind, feature) {
        (PRIMITIVE_TRIANGLE, FEATURE_EDGE) => {
            let line = edge_vector(prim, edge);
            NormalTurning { direction: line / line.length(), along: 0.0, across: 1.0 }
        }
        (PRIMITIVE_TRIANGLE, FEATURE_VERTEX) => NormalTurning::VERTEX,
        (PRIMITIVE_CYLINDER, FEATURE_FACE | FEATURE_INNER_FACE | FEATURE_EDGE | FEATURE_INNER_EDGE) => {
            let axis = Vec3A::from(prim.normal);
            let radius = prim.c[0];
            let off_axis = (offset - axis * axis.dot(offset)).length();
            let outer = feature == FEATURE_FACE || feature == FEATURE_EDGE;
            let from_axis = if outer { radius + off_axis } else { radius - off_axis };
            if from_axis <= 0.0 {
                return NormalTurning::VERTEX;
            }
            let unfollowed = 1.0 - radius / from_axis;
            if feature == FEATURE_FACE || feature == FEATURE_INNER_FACE {
                NormalTurning { direction: axis, along: 0.0, across: unfollowed }
            } else {
                let from_start = point - Vec3A::from(prim.a);
                let tangent = axis.cross(from_start - axis * axis.dot(from_start));
                NormalTurning { direction: tangent / tangent.length(), along: unfollowed, across: 1.0 }
            }
        }
        _ => NormalTurning::NONE,
    }
}

/// The direction of a shared wedge's force on the sphere (`shared_wedge_point`): the gradient of
/// the wedge's depth r − |y| with respect to the centre, so that its force is the gradient of its
/// potential. By the envelope theorem, with the planes' multipliers μᵢ (`WedgePoint::shares`),
/// ∇(r − |y|) = (y − Σᵢ μᵢ (I − ∂qᵢ/∂x)(y − oᵢ)) / |y|: ŷ where both planes stay put (faces), turned
/// where a plane turns with the centre (`NormalTurning`), as an edge's turns about the edge and a
/// vertex's about the vertex. Taken as ŷ there, the wedge's force was no gradient: in a bowl of
/// R_c = 1.5 r in 3° cells, whose diagonals make edge contacts, a frictionless sphere carried
/// round a loop of 25 µm took up to 1.6×10⁻³ of its elastic energy from the walls (validation.md,
/// Walls and Known defects).
pub fn wedge_direction(wedge: &WedgePoint, first: (Vec3A, &NormalTurning), second: (Vec3A, &NormalTurning)) -> Vec3A {
    let y = wedge.point;
    let [first_share, second_share] = wedge.shares;
    let turned = first.1.unfollowed(y - first.0) * first_share + second.1.unfollowed(y - second.0) * second_share;
    (y - turned) / y.length()
}

/// Distance from p to the solid of a cylinder (axis a→b, radius): a roll (`inside` false) is
/// solid, so 0 within its body and the distance to an end disc beyond one; a drum is its shell,
/// so the distance to the curved surface, or beyond an end to the rim's circle.
pub fn distance_to_cylinder_solid(p: Vec3A, a: Vec3A, b: Vec3A, radius: f32, inside: bool) -> f32 {
    let axis = b - a;
    let length = axis.length();
    let along = (p - a).dot(axis) / length;
    let radial = (p - a - axis * (along / length)).length();
    let beyond = along - along.clamp(0.0, length);
    if !inside && radial < radius {
        beyond.abs()
    } else {
        ((radial - radius) * (radial - radius) + beyond * beyond).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_regions() {
        let (a, b, c) = (Vec3A::ZERO, Vec3A::X, Vec3A::Y);
        let face = closest_point_on_triangle(Vec3A::new(0.2, 0.2, 1.0), a, b, c);
        assert!((face.point - Vec3A::new(0.2, 0.2, 0.0)).length() < 1e-7 && face.feature == FEATURE_FACE);
        let edge = closest_point_on_triangle(Vec3A::new(0.5, -1.0, 0.3), a, b, c);
        assert_eq!(edge, ClosestPoint { point: Vec3A::new(0.5, 0.0, 0.0), feature: FEATURE_EDGE, edge: 0 });
        let hyp = closest_point_on_triangle(Vec3A::new(1.0, 1.0, 0.0), a, b, c);
        assert!((hyp.point - Vec3A::new(0.5, 0.5, 0.0)).length() < 1e-7 && hyp.feature == FEATURE_EDGE);
        let vertex = closest_point_on_triangle(Vec3A::new(-1.0, -1.0, 2.0), a, b, c);
        assert_eq!(vertex, ClosestPoint { point: a, feature: FEATURE_VERTEX, edge: 0 });
    }

    /// Beside each edge of a scalene triangle, in each of its three labellings (so that each
    /// relabelling of `from_largest_angle` is taken), the edge point names its edge in the
    /// caller's labels: 0 for the first vertex to the second, 1 the second to the third, 2 back.
    #[test]
    fn edge_points_name_their_edge() {
        let corners = [Vec3A::ZERO, Vec3A::new(2.0, 0.0, 0.0), Vec3A::new(0.3, 1.0, 0.0)];
        let centroid = (corners[0] + corners[1] + corners[2]) / 3.0;
        for turn in 0..3 {
            let v = [0, 1, 2].map(|k| corners[(k + turn) % 3]);
            for k in 0..3 {
                let middle = (v[k] + v[(k + 1) % 3]) * 0.5;
                let beside = middle + (middle - centroid) + Vec3A::Z * 0.3;
                let cp = closest_point_on_triangle(beside, v[0], v[1], v[2]);
                assert_eq!((cp.feature, cp.edge), (FEATURE_EDGE, k as u32), "edge {k} of labelling {turn}");
            }
        }
    }

    /// Both halves of a 100 mm × 0.87 mm strip of a CAD cylinder (1° of a 50 mm radius), a point
    /// 5 mm inside it over each half, 0.5 mm from the strip's middle, in every vertex order: the
    /// face point is the f64 foot of the point on the plane within 10⁻⁹ m (built on the two long
    /// edges: up to 1.0×10⁻⁵ m off, by the vertex order).
    #[test]
    fn face_points_of_slivers_are_exact_to_rounding() {
        use glam::DVec3;
        let (rc, t0, t1) = (0.05f64, 10f64.to_radians(), 11f64.to_radians());
        let on = |t: f64, y: f64| DVec3::new(rc * t.sin(), y, -rc * t.cos());
        let halves = [[on(t0, -0.05), on(t1, -0.05), on(t1, 0.05)], [on(t0, -0.05), on(t1, 0.05), on(t0, 0.05)]];
        for (half, shift) in halves.iter().zip([0.25, -0.25]) {
            let normal = (half[1] - half[0]).cross(half[2] - half[0]).normalize();
            let t = 0.5 * (t0 + t1) + shift * (t1 - t0);
            let p = DVec3::new(0.045 * t.sin(), 0.0005, -0.045 * t.cos());
            let foot = p - normal * (p - half[0]).dot(normal);
            for [i, j, k] in [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1]] {
                let about_p = |v: DVec3| (v - p).as_vec3a();
                let cp = closest_point_on_triangle(Vec3A::ZERO, about_p(half[i]), about_p(half[j]), about_p(half[k]));
                let error = (cp.point.as_dvec3() - (foot - p)).length();
                assert!(
                    cp.feature == FEATURE_FACE && error < 1e-9,
                    "{half:?} in order {i}{j}{k}: {cp:?}, {error:.3e} m off"
                );
            }
        }
    }

    /// The force of a wedge a face shares with a contact whose normal turns with the centre (a
    /// triangle's edges and vertex, a roll's curved surface, a drum's from within and outside, a
    /// roll's rim and a drum's from within) is the gradient of the wedge's depth:
    /// `wedge_direction` within 5×10⁻⁵ of central differences (10⁻¹⁰ m) of the depth in f64, over
    /// random centres of a 5 mm sphere 5 µm into the feature, moved by up to 0.1 mm across, and a
    /// plane within 2 µm of its point tilted by 1–3°, wherever the wedge's point lies on the two
    /// planes' line. The wedge's point as the direction (the planes held still) is off by up to 10⁻².
    #[test]
    fn wedge_forces_are_the_gradient_of_the_wedge_depth() {
        use glam::DVec3;
        fn wedge(first: DVec3, second: DVec3) -> DVec3 {
            let apart = first - second;
            let (first_behind, second_behind) = (first.dot(apart), -second.dot(apart));
            if first_behind <= 0.0 {
                return second;
            }
            if second_behind <= 0.0 {
                return first;
            }
            let along = apart + second * (second_behind / second.length_squared());
            second + along * (first_behind / along.length_squared())
        }
        let r = 5e-3;
        let mut seed = 7u64;
        let mut uniform = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let triangle = |a: DVec3, b: DVec3, c: DVec3| WallPrimitive {
            a: a.as_vec3().into(),
            b: b.as_vec3().into(),
            c: c.as_vec3().into(),
            kind: PRIMITIVE_TRIANGLE,
            ..Default::default()
        };
        let cylinder = |radius: f64, inside: bool| WallPrimitive {
            a: [0.0, -0.1, 0.0],
            b: [0.0, 0.1, 0.0],
            c: [radius as f32, if inside { 1.0 } else { 0.0 }, 0.0],
            kind: PRIMITIVE_CYLINDER,
            normal: [0.0, 1.0, 0.0],
            ..Default::default()
        };
        // Each feature: its primitive and feature, and its closest point to a centre x (f64).
        let (edge_start, edge_along) = (DVec3::new(-0.01, 0.0, 0.0), DVec3::new(0.02, 0.0, 0.0));
        let vertex = DVec3::ZERO;
        let (roll, drum) = (0.02, 0.03);
        let radial = |x: DVec3| DVec3::new(x.x, 0.0, x.z).normalize();
        type Closest = Box<dyn Fn(DVec3) -> DVec3>;
        let on_edge =
            move |x: DVec3| edge_start + edge_along * ((x - edge_start).dot(edge_along) / edge_along.length_squared());
        let below = DVec3::new(0.0, -0.01, -1e-3);
        // A cylinder's curved surface at the centre's place along the axis (`end` None), or its
        // rim at the end y = `end`.
        let around = move |radius: f64, end: Option<f64>| -> Closest {
            Box::new(move |x: DVec3| DVec3::new(0.0, end.unwrap_or(x.y), 0.0) + radial(x) * radius)
        };
        let beyond_end = |from_axis: f64| DVec3::new(0.0, 0.1 + 0.6 * r, from_axis);
        let features: [(&str, WallPrimitive, u32, u32, Closest, DVec3); 8] = [
            (
                "edge ab",
                triangle(edge_start, edge_start + edge_along, below),
                FEATURE_EDGE,
                0,
                Box::new(on_edge),
                DVec3::Z * r,
            ),
            (
                "edge bc",
                triangle(below, edge_start, edge_start + edge_along),
                FEATURE_EDGE,
                1,
                Box::new(on_edge),
                DVec3::Z * r,
            ),
            (
                "vertex",
                triangle(vertex, DVec3::X * 0.01 - DVec3::Z * 1e-3, below * -1.0 - DVec3::Z * 2e-3),
                FEATURE_VERTEX,
                0,
                Box::new(move |_| vertex),
                DVec3::Z * r,
            ),
            ("roll", cylinder(roll, false), FEATURE_FACE, 0, around(roll, None), DVec3::Z * (roll + r)),
            (
                "drum from within",
                cylinder(drum, true),
                FEATURE_INNER_FACE,
                0,
                around(drum, None),
                DVec3::Z * -(drum - r),
            ),
            ("drum from outside", cylinder(drum, true), FEATURE_FACE, 0, around(drum, None), DVec3::Z * (drum + r)),
            ("rim", cylinder(roll, false), FEATURE_EDGE, 0, around(roll, Some(0.1)), beyond_end(roll + 0.8 * r)),
            (
                "drum's rim from within",
                cylinder(drum, true),
                FEATURE_INNER_EDGE,
                0,
                around(drum, Some(0.1)),
                beyond_end(drum - 0.8 * r),
            ),
        ];
        for (name, prim, feature, edge, closest, touching) in features {
            let (mut worst, mut held_still, mut lines) = (0.0f64, 0.0f64, 0);
            for _ in 0..2000 {
                // The centre 5 µm deeper than touching and moved by up to 0.1 mm across, and a
                // plane through the feature's point, tilted by 1-3° about a random tangent.
                let q0 = closest(touching);
                let n = (q0 - touching).normalize();
                let shift = DVec3::new(uniform() - 0.5, uniform() - 0.5, uniform() - 0.5) * 2e-4;
                let x = touching + n * 5e-6 + (shift - n * shift.dot(n));
                let tangent = n.any_orthonormal_vector();
                let tangent =
                    (tangent * (uniform() * 6.3).cos() + n.cross(tangent) * (uniform() * 6.3).sin()).normalize();
                let tilt = (1.0 + 2.0 * uniform()).to_radians() * if uniform() < 0.5 { -1.0 } else { 1.0 };
                let plane = n * tilt.cos() + n.cross(tangent) * tilt.sin();
                let plane_point = q0 + n * ((uniform() - 0.5) * 4e-6);
                let offsets = |x: DVec3| (plane * (plane_point - x).dot(plane), closest(x) - x);
                let depth = |x: DVec3| {
                    let (first, second) = offsets(x);
                    r - wedge(first, second).length()
                };
                let (first, second) = offsets(x);
                let Some(shared) = shared_wedge_point(first.as_vec3a(), second.as_vec3a(), r as f32) else { continue };
                if shared.shares[0] == 0.0 || shared.shares[1] == 0.0 {
                    continue;
                }
                lines += 1;
                let h = 1e-10;
                let gradient = DVec3::new(
                    depth(x + DVec3::X * h) - depth(x - DVec3::X * h),
                    depth(x + DVec3::Y * h) - depth(x - DVec3::Y * h),
                    depth(x + DVec3::Z * h) - depth(x - DVec3::Z * h),
                ) / (2.0 * h);
                let point = (x + second).as_vec3a();
                let turning = normal_turning(&prim, feature, edge, point, second.as_vec3a());
                let direction =
                    wedge_direction(&shared, (first.as_vec3a(), &NormalTurning::NONE), (second.as_vec3a(), &turning));
                worst = worst.max((direction.as_dvec3() - gradient).length());
                held_still =
                    held_still.max((shared.point.as_dvec3() / shared.point.as_dvec3().length() - gradient).length());
            }
            println!("{name}: {worst:.3e} from the gradient over {lines} wedges, held still {held_still:.3e}");
            assert!(lines > 50, "{name}: only {lines} wedges on the planes' line");
            assert!(worst < 5e-5, "{name}: {worst:.3e} from the gradient over {lines} wedges");
            assert!(
                held_still > 1e-3,
                "{name}: the still planes' direction was already the gradient ({held_still:.3e})"
            );
        }
    }

    /// Over a shallow ridge (a flat triangle and one falling away by 1° beyond their shared edge)
    /// a sphere's face contact 3 µm from the edge and the other triangle's edge contact on it lie
    /// within a few units in the last place of each other in distance: the edge is the duplicate
    /// whichever of the two is put first. Where both report the shared edge (or a face point within
    /// the tolerance of it) they are one contact, kept once: the face, else the one put first.
    #[test]
    fn a_face_contact_is_kept_over_the_neighbours_edge_on_it_in_either_order() {
        let r = 5e-3f32;
        let flat = [Vec3A::new(0.0, -1e-3, 0.0), Vec3A::new(0.0, 1e-3, 0.0), Vec3A::new(-1e-3, 0.0, 0.0)];
        let falling = [Vec3A::new(0.0, -1e-3, 0.0), Vec3A::new(1e-3, 0.0, -1.745e-5), Vec3A::new(0.0, 1e-3, 0.0)];
        let contact = |triangle: [Vec3A; 3], x: Vec3A| {
            let cp = closest_point_on_triangle(x, triangle[0], triangle[1], triangle[2]);
            TriangleContact { point: cp.point, offset: cp.point - x, feature: cp.feature, triangle }
        };
        let x = Vec3A::new(-3e-6, 0.0, r - 5e-6);
        let (face, edge) = (contact(flat, x), contact(falling, x));
        assert_eq!((face.feature, edge.feature), (FEATURE_FACE, FEATURE_EDGE));
        assert!((face.offset.length() - edge.offset.length()).abs() < 2e-9, "{face:?} {edge:?}");
        for other_first in [false, true] {
            assert!(lies_on_other_contact(&edge, &face, other_first, r), "the edge is on the face's triangle");
            assert!(!lies_on_other_contact(&face, &edge, other_first, r), "the face is kept");
        }
        // Over the edge itself both report it: one contact, the one first; a face point within
        // the tolerance of the edge is kept over the edge in either order.
        let over = Vec3A::new(1e-9, 0.0, r - 5e-6);
        let (first, second) = (contact(flat, over), contact(falling, over));
        assert!(lies_on_other_contact(&second, &first, true, r) && !lies_on_other_contact(&first, &second, false, r));
        let near = Vec3A::new(-2e-7, 0.0, r - 5e-6);
        let (face, edge) = (contact(flat, near), contact(falling, near));
        for other_first in [false, true] {
            assert!(
                lies_on_other_contact(&edge, &face, other_first, r)
                    && !lies_on_other_contact(&face, &edge, other_first, r)
            );
        }
    }

    #[test]
    fn shared_wedges_of_folds_corners_and_coincident_contacts() {
        let r = 1.0e-3f32;
        // A 1° valley, the sphere over its bisector: both faces at 0.99 r, one tilted by 1°; the
        // wedge's closest point is on the planes' line, farther than either contact.
        let tilt = 1f32.to_radians();
        let first = Vec3A::new(0.0, 0.0, -0.99 * r);
        let second = Vec3A::new(tilt.sin(), 0.0, -tilt.cos()) * (0.99 * r);
        let shared = shared_wedge_point(first, second, r).expect("a shallow fold shares overlap");
        let wedge = shared.point;
        assert!(wedge.length() >= second.length() && wedge.length() < r);
        // The shares rebuild the point from the two contacts (y = μ₁ o₁ + μ₂ o₂).
        let [first_share, second_share] = shared.shares;
        assert!((first * first_share + second * second_share - wedge).length() < 1e-6 * r, "{shared:?}");
        assert!((wedge.dot(first) / first.length() - first.length()).abs() < 1e-9, "on the first plane");
        assert!((wedge.dot(second) / second.length() - second.length()).abs() < 1e-9, "on the second plane");
        // Coincident contacts in any direction share the whole of the second; one a unit in the
        // last place from the other never shares more than it holds.
        let slant = Vec3A::new(-4.869056e-4, -6.0953305e-4, -6.095017e-4);
        assert_eq!(shared_wedge_point(slant, slant, r).map(|w| w.point), Some(slant));
        let nudged = slant + Vec3A::new(f32::EPSILON * 4.869056e-4, 0.0, 0.0);
        let shared = shared_wedge_point(slant, nudged, r).expect("nearly coincident").point;
        assert!(shared.length() >= nudged.length().min(slant.length()), "{shared} against {nudged}");
        // A right-angled corner and opposite walls share nothing within the sphere.
        assert!(shared_wedge_point(Vec3A::new(0.0, 0.0, -0.99 * r), Vec3A::new(-0.99 * r, 0.0, 0.0), r).is_none());
        assert!(shared_wedge_point(Vec3A::new(0.0, 0.0, -0.99 * r), Vec3A::new(0.0, 0.0, 0.995 * r), r).is_none());
    }

    #[test]
    fn cylinder_surface_rim_and_disc_points() {
        let on = |p: Vec3A, inside: bool| closest_point_on_cylinder(p, Vec3A::ZERO, Vec3A::Z, 0.5, inside);
        let at = |q: Option<ClosestPoint>, point: Vec3A, feature: u32| {
            let q = q.unwrap();
            assert!((q.point - point).length() < 1e-7 && q.feature == feature, "{q:?}, not {point} ({feature})");
        };
        // Outside the radius, roll or drum: the convex surface, and beyond an end that end's rim.
        for inside in [false, true] {
            at(on(Vec3A::new(2.0, 0.0, 0.5), inside), Vec3A::new(0.5, 0.0, 0.5), FEATURE_FACE);
            at(on(Vec3A::new(2.0, 0.0, 1.5), inside), Vec3A::new(0.5, 0.0, 1.0), FEATURE_EDGE);
        }
        // Within it: a drum's shell from inside, concave (its rim too, beyond an open end); a roll's
        // body (none) and end disc (solid), on the axis too.
        at(on(Vec3A::new(0.2, 0.0, 0.5), true), Vec3A::new(0.5, 0.0, 0.5), FEATURE_INNER_FACE);
        at(on(Vec3A::new(0.0, 0.2, -0.3), true), Vec3A::new(0.0, 0.5, 0.0), FEATURE_INNER_EDGE);
        assert!(on(Vec3A::new(0.2, 0.0, 0.5), false).is_none());
        at(on(Vec3A::new(0.0, 0.2, -0.3), false), Vec3A::new(0.0, 0.2, 0.0), FEATURE_DISC);
        at(on(Vec3A::new(0.0, 0.0, 1.5), false), Vec3A::Z, FEATURE_DISC);
        assert!(on(Vec3A::new(0.0, 0.0, 1.5), true).is_none() && on(Vec3A::new(0.0, 0.0, 0.5), true).is_none());
        // The solid: a roll's body and discs; a drum's shell, from both sides.
        let solid = |p: Vec3A, inside: bool| distance_to_cylinder_solid(p, Vec3A::ZERO, Vec3A::Z, 0.5, inside);
        assert_eq!((solid(Vec3A::new(0.2, 0.0, 0.5), false), solid(Vec3A::new(0.2, 0.0, 1.5), false)), (0.0, 0.5));
        for (p, distance) in
            [(Vec3A::new(0.2, 0.0, 0.5), 0.3), (Vec3A::new(0.9, 0.0, 0.5), 0.4), (Vec3A::new(0.8, 0.0, 1.4), 0.5)]
        {
            assert!((solid(p, true) - distance).abs() < 1e-6, "{p}: {} against {distance}", solid(p, true));
        }
    }
}
