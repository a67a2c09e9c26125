// Closest points on wall primitives and the de-duplication rule, twins of
// src/physics/wall_geometry.rs (Ericson 2004, "Real-Time Collision Detection", 5.1.5).

struct ClosestPoint {
    point: vec3<f32>,
    feature: u32,
    // Which edge holds an edge point: 0 ab, 1 bc, 2 ca (0 otherwise).
    edge: u32,
}

// Triangle abc relabelled, keeping its cycle, from the vertex opposite its longest edge, whose two
// edges meet at the largest angle (physics::wall_geometry::from_largest_angle).
struct Triangle {
    a: vec3<f32>,
    b: vec3<f32>,
    c: vec3<f32>,
    // The relabelled triangle's first edge, as an edge of the caller's abc.
    first_edge: u32,
}

fn from_largest_angle(a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> Triangle {
    let ab = b - a;
    let bc = c - b;
    let ca = a - c;
    let ab2 = dot(ab, ab);
    let bc2 = dot(bc, bc);
    let ca2 = dot(ca, ca);
    if ab2 >= bc2 && ab2 >= ca2 {
        return Triangle(c, a, b, 2u);
    }
    if bc2 >= ca2 {
        return Triangle(a, b, c, 0u);
    }
    return Triangle(b, c, a, 1u);
}

fn closest_point_on_triangle(p: vec3<f32>, a_in: vec3<f32>, b_in: vec3<f32>, c_in: vec3<f32>) -> ClosestPoint {
    let t = from_largest_angle(a_in, b_in, c_in);
    let a = t.a;
    let b = t.b;
    let c = t.c;
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ClosestPoint(a, FEATURE_VERTEX, 0u);
    }
    let bp = p - b;
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return ClosestPoint(b, FEATURE_VERTEX, 0u);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return ClosestPoint(a + ab * v, FEATURE_EDGE, t.first_edge);
    }
    let cp = p - c;
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return ClosestPoint(c, FEATURE_VERTEX, 0u);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return ClosestPoint(a + ac * w, FEATURE_EDGE, (t.first_edge + 2u) % 3u);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return ClosestPoint(b + (c - b) * w, FEATURE_EDGE, (t.first_edge + 1u) % 3u);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    return ClosestPoint(a + ab * v + ac * w, FEATURE_FACE, 0u);
}

// Signed distance of the full centre (x plus residual) from a face or plane along its unit normal,
// from its plane about the sphere's cell (the CPU's physics::wall_geometry::distance_from_plane).
fn distance_from_plane(normal: vec3<f32>, surface: CellSurface, x: vec3<f32>, residual: vec3<f32>) -> f32 {
    return dot(normal, (x - surface.anchor) + residual) - surface.offset;
}

// A triangle's `edge` (0 ab, 1 bc, 2 ca) as q1 - q0 (the CPU's edge_vector).
fn edge_vector(prim: WallPrimitive, edge: u32) -> vec3<f32> {
    if edge == 1u {
        return prim.c - prim.b;
    } else if edge == 2u {
        return prim.a - prim.c;
    }
    return prim.b - prim.a;
}

// The unit normal, in the face's plane, out of a triangle across its edge (0 ab, 1 bc, 2 ca)
// (the CPU's physics::wall_geometry::edge_normal).
fn edge_normal(prim: WallPrimitive, edge: u32) -> vec3<f32> {
    let outwards = cross(edge_vector(prim, edge), prim.normal);
    return outwards / sqrt(dot(outwards, outwards));
}

// Signed distance of the full centre, within the face's plane, outside a triangle's edge line, from
// the edge's line about the sphere's cell (the CPU's physics::wall_geometry::distance_from_edge).
fn distance_from_edge(outwards: vec3<f32>, edge: u32, surface: CellSurface, x: vec3<f32>, residual: vec3<f32>) -> f32 {
    var offsets = surface.edge_offsets;
    return dot(outwards, (x - surface.anchor) + residual) - offsets[edge];
}

struct AxisOffset {
    outwards: vec3<f32>,
    gap: f32,
}

// The direction of the full centre's offset from a cylinder's axis and its distance ρ − R from the
// curved surface, from the cylinder's surface about the sphere's cell
// (the CPU's physics::wall_geometry::offset_from_axis).
fn offset_from_axis(axis: vec3<f32>, radius: f32, surface: CellSurface, x: vec3<f32>, residual: vec3<f32>) -> AxisOffset {
    let d = (x - surface.anchor) + residual;
    let across = d - axis * dot(d, axis);
    let w = surface.from_axis;
    let rho = w + across;
    let power = surface.offset + dot(w * 2.0 + across, across);
    let length = sqrt(dot(rho, rho));
    return AxisOffset(rho / length, power / (length + radius));
}

// The full centre's distance along a cylinder's unit axis from the plane of its nearer end, from
// the cylinder's surface about the sphere's cell (the CPU's physics::wall_geometry::offset_from_end).
fn offset_from_end(axis: vec3<f32>, surface: CellSurface, x: vec3<f32>, residual: vec3<f32>) -> f32 {
    let along = dot(axis, (x - surface.anchor) + residual);
    let from_start = surface.from_start + along;
    let from_end = surface.from_end + along;
    if from_start + from_end < 0.0 {
        return from_start;
    }
    return from_end;
}

// The closest point to p of a finite cylinder: a solid roll (`inside` false) or a drum, an open
// shell acting from both sides. Within the axis span the curved surface (FEATURE_FACE from outside
// the radius, FEATURE_INNER_FACE from within a drum's; none within a roll's); beyond an end a
// roll's end disc within its radius (FEATURE_DISC), else the rim (FEATURE_EDGE from outside,
// FEATURE_INNER_EDGE from within); `found` false otherwise
// (physics::wall_geometry::closest_point_on_cylinder).
struct CylinderPoint {
    point: vec3<f32>,
    feature: u32,
    found: bool,
}

fn closest_point_on_cylinder(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>, radius: f32, inside: bool) -> CylinderPoint {
    let axis = b - a;
    let t = dot(p - a, axis) / dot(axis, axis);
    let on_axis = a + axis * t;
    let radial = p - on_axis;
    let distance = sqrt(dot(radial, radial));
    let within = distance < radius;
    let in_span = t >= 0.0 && t <= 1.0;
    var end = b;
    if t < 0.0 {
        end = a;
    }
    if within && !inside {
        return CylinderPoint(end + radial, FEATURE_DISC, !in_span);
    }
    if distance == 0.0 {
        return CylinderPoint(vec3<f32>(0.0), FEATURE_FACE, false);
    }
    var face = FEATURE_FACE;
    var edge = FEATURE_EDGE;
    if within {
        face = FEATURE_INNER_FACE;
        edge = FEATURE_INNER_EDGE;
    }
    if in_span {
        // From p, not from the axis (the CPU's closest_point_on_cylinder says why); the contact
        // pass measures the gap from the surface about the cell (offset_from_axis).
        return CylinderPoint(p + radial * ((radius - distance) / distance), face, true);
    }
    return CylinderPoint(end + radial * (radius / distance), edge, true);
}

const F32_EPSILON: f32 = 1.1920929e-7;

fn same_point_tolerance(point: vec3<f32>, radius: f32) -> f32 {
    let a = abs(point);
    return 1e-4 * radius + 4.0 * F32_EPSILON * max(max(a.x, a.y), a.z);
}

fn lies_on_triangle(point: vec3<f32>, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, radius: f32) -> bool {
    let tolerance = same_point_tolerance(point, radius);
    let gap = closest_point_on_triangle(point, a, b, c).point - point;
    return dot(gap, gap) <= tolerance * tolerance;
}

fn unit_normal(a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> vec3<f32> {
    let t = from_largest_angle(a, b, c);
    let n = cross(t.b - t.a, t.c - t.a);
    return n * (1.0 / sqrt(dot(n, n)));
}

fn lies_in_plane_of(point: vec3<f32>, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, radius: f32) -> bool {
    return abs(dot(point - a, unit_normal(a, b, c))) <= same_point_tolerance(point, radius);
}

// A triangle's contact with a sphere: the closest point, its offset from the centre, its
// feature, the triangle.
struct TriangleContact {
    point: vec3<f32>,
    offset: vec3<f32>,
    feature: u32,
    a: vec3<f32>,
    b: vec3<f32>,
    c: vec3<f32>,
}

// Whether the contact's point is the foot of the centre on the triangle's plane.
fn is_flat(contact: TriangleContact, radius: f32) -> bool {
    let lateral = cross(contact.offset, unit_normal(contact.a, contact.b, contact.c));
    return sqrt(dot(lateral, lateral)) <= same_point_tolerance(contact.point, radius);
}

// Whether a candidate triangle contact is none of its own because its point lies on `other`'s
// triangle, decided from the points whichever the order puts first; of two each on the other's
// triangle, the face before the edge before the vertex, then the first in the order
// (physics::wall_geometry::lies_on_other_contact).
fn lies_on_other_contact(candidate: TriangleContact, other: TriangleContact, other_first: bool, radius: f32) -> bool {
    return lies_on_triangle(candidate.point, other.a, other.b, other.c, radius)
        && (!lies_on_triangle(other.point, candidate.a, candidate.b, candidate.c, radius)
            || other.feature < candidate.feature || (other.feature == candidate.feature && other_first));
}

// Whether a candidate triangle contact duplicates an accepted one (the rules of the CPU's
// physics::wall_geometry::is_duplicate_contact).
fn is_duplicate_contact(candidate: TriangleContact, accepted: TriangleContact, radius: f32) -> bool {
    let in_accepted_plane = lies_in_plane_of(candidate.point, accepted.a, accepted.b, accepted.c, radius);
    return (in_accepted_plane && candidate.feature != FEATURE_FACE && accepted.feature == FEATURE_FACE)
        || (in_accepted_plane && lies_in_plane_of(accepted.point, candidate.a, candidate.b, candidate.c, radius)
            && (is_flat(accepted, radius) || is_flat(candidate, radius)));
}

struct WedgePoint {
    point: vec3<f32>,
    // y = shares.x o1 + shares.y o2 (physics::wall_geometry::WedgePoint).
    shares: vec2<f32>,
    found: bool,
}

// Where two wall contacts' tangent half-spaces overlap, the closest point of that overlap to the
// sphere's centre (offsets from it), when within the radius, and its shares
// (physics::wall_geometry::shared_wedge_point).
fn shared_wedge_point(first: vec3<f32>, second: vec3<f32>, radius: f32) -> WedgePoint {
    let apart = first - second;
    let first_behind = dot(first, apart);
    let second_behind = -dot(second, apart);
    var point: vec3<f32>;
    var shares: vec2<f32>;
    if first_behind <= 0.0 {
        point = second;
        shares = vec2<f32>(0.0, 1.0);
    } else if second_behind <= 0.0 {
        point = first;
        shares = vec2<f32>(1.0, 0.0);
    } else {
        let along = apart + second * (second_behind / dot(second, second));
        let along2 = dot(along, along);
        if along2 <= 0.0 {
            return WedgePoint(vec3<f32>(0.0), vec2<f32>(0.0), false);
        }
        let back = first * (first_behind / dot(first, first)) - apart;
        let back2 = dot(back, back);
        if back2 <= 0.0 {
            return WedgePoint(vec3<f32>(0.0), vec2<f32>(0.0), false);
        }
        let share_first = first_behind / along2;
        point = second + along * share_first;
        shares = vec2<f32>(share_first, second_behind / back2);
    }
    return WedgePoint(point, shares, dot(point, point) < radius * radius);
}

// How a wall contact's normal turns as the centre moves (physics::wall_geometry::NormalTurning).
struct NormalTurning {
    direction: vec3<f32>,
    along: f32,
    across: f32,
}

// (I - dq/dx) w for w in the contact's tangent plane (NormalTurning::unfollowed).
fn unfollowed(turning: NormalTurning, w: vec3<f32>) -> vec3<f32> {
    return w * turning.across + turning.direction * ((turning.along - turning.across) * dot(turning.direction, w));
}

// The turning of a contact on `feature` of `prim` (physics::wall_geometry::normal_turning).
fn normal_turning(prim: WallPrimitive, feature: u32, edge: u32, point: vec3<f32>, offset: vec3<f32>) -> NormalTurning {
    if prim.kind == PRIMITIVE_TRIANGLE && feature == FEATURE_EDGE {
        let line = edge_vector(prim, edge);
        return NormalTurning(line / sqrt(dot(line, line)), 0.0, 1.0);
    }
    if prim.kind == PRIMITIVE_TRIANGLE && feature == FEATURE_VERTEX {
        return NormalTurning(vec3<f32>(0.0), 1.0, 1.0);
    }
    if prim.kind == PRIMITIVE_CYLINDER && feature != FEATURE_DISC {
        let axis = prim.normal;
        let radius = prim.c.x;
        let across_axis = offset - axis * dot(axis, offset);
        let off_axis = sqrt(dot(across_axis, across_axis));
        let outer = feature == FEATURE_FACE || feature == FEATURE_EDGE;
        var from_axis = radius - off_axis;
        if outer {
            from_axis = radius + off_axis;
        }
        if from_axis <= 0.0 {
            return NormalTurning(vec3<f32>(0.0), 1.0, 1.0);
        }
        let rate = 1.0 - radius / from_axis;
        if feature == FEATURE_FACE || feature == FEATURE_INNER_FACE {
            return NormalTurning(axis, 0.0, rate);
        }
        let from_start = point - prim.a;
        let tangent = cross(axis, from_start - axis * dot(axis, from_start));
        return NormalTurning(tangent / sqrt(dot(tangent, tangent)), rate, 1.0);
    }
    return NormalTurning(vec3<f32>(0.0), 0.0, 0.0);
}

// The direction of a shared wedge's force on the sphere, the gradient of its depth
// (physics::wall_geometry::wedge_direction).
fn wedge_direction(wedge: WedgePoint, first: vec3<f32>, first_turning: NormalTurning, second: vec3<f32>,
                   second_turning: NormalTurning) -> vec3<f32> {
    let y = wedge.point;
    let turned = unfollowed(first_turning, y - first) * wedge.shares.x + unfollowed(second_turning, y - second) * wedge.shares.y;
    return (y - turned) / sqrt(dot(y, y));
}

// Distance from p to the solid of a cylinder: a roll's body and end discs, a drum's shell
// (physics::wall_geometry::distance_to_cylinder_solid).
fn distance_to_cylinder_solid(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>, radius: f32, inside: bool) -> f32 {
    let axis = b - a;
    let length = sqrt(dot(axis, axis));
    let along = dot(p - a, axis) / length;
    let off_axis = p - a - axis * (along / length);
    let radial = sqrt(dot(off_axis, off_axis));
    let beyond = along - clamp(along, 0.0, length);
    if !inside && radial < radius {
        return abs(beyond);
    }
    return sqrt((radial - radius) * (radial - radius) + beyond * beyond);
}
