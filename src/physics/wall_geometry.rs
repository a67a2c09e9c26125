//! Closest points on wall primitives (exact sphere-triangle contact, Ericson 2004, "Real-Time
//! Collision Detection", sec. 5.1.5), and the rule that keeps a flat mesh from counting one
//! contact twice at shared edges and vertices.

use crate::layout::{FEATURE_EDGE, FEATURE_FACE, FEATURE_VERTEX};
use glam::Vec3A;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    pub point: Vec3A,
    /// `FEATURE_FACE`, `FEATURE_EDGE` or `FEATURE_VERTEX`.
    pub feature: u32,
}

/// Closest point of triangle abc to p, by Voronoi regions (Ericson 5.1.5), with the feature
/// (face interior, edge, vertex) that holds it.
pub fn closest_point_on_triangle(p: Vec3A, a: Vec3A, b: Vec3A, c: Vec3A) -> ClosestPoint {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ClosestPoint { point: a, feature: FEATURE_VERTEX };
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return ClosestPoint { point: b, feature: FEATURE_VERTEX };
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return ClosestPoint { point: a + ab * v, feature: FEATURE_EDGE };
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return ClosestPoint { point: c, feature: FEATURE_VERTEX };
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return ClosestPoint { point: a + ac * w, feature: FEATURE_EDGE };
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return ClosestPoint { point: b + (c - b) * w, feature: FEATURE_EDGE };
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    ClosestPoint { point: a + ab * v + ac * w, feature: FEATURE_FACE }
}

/// Closest point of an infinite plane through `point` with unit `normal`.
pub fn closest_point_on_plane(p: Vec3A, point: Vec3A, normal: Vec3A) -> Vec3A {
    p - normal * (p - point).dot(normal)
}

/// Closest point of a finite cylinder (axis a→b, radius) to p: on its curved surface
/// (`FEATURE_FACE`) where p projects within the axis span, else on the rim of the nearer end
/// (`FEATURE_EDGE`); None when p lies on the axis line. The end discs are open: a roll feeder's
/// end plates, where present, are separate walls.
pub fn closest_point_on_cylinder(p: Vec3A, a: Vec3A, b: Vec3A, radius: f32) -> Option<ClosestPoint> {
    let axis = b - a;
    let t = (p - a).dot(axis) / axis.length_squared();
    let on_axis = a + axis * t;
    let radial = p - on_axis;
    let distance = radial.length();
    if distance == 0.0 {
        return None;
    }
    let (centre, feature) = if t < 0.0 {
        (a, FEATURE_EDGE)
    } else if t > 1.0 {
        (b, FEATURE_EDGE)
    } else {
        (on_axis, FEATURE_FACE)
    };
    Some(ClosestPoint { point: centre + radial * (radius / distance), feature })
}

/// Distance under which two contact points count as one: relative to the particle radius, plus
/// the f32 resolution of the coordinates (plant meshes sit metres from the origin).
pub fn same_point_tolerance(point: Vec3A, radius: f32) -> f32 {
    1e-4 * radius + 4.0 * f32::EPSILON * point.abs().max_element()
}

/// Whether a candidate triangle contact duplicates an accepted one. Candidates are visited nearest
/// first, faces before edges before vertices, so each real contact is taken once. A candidate is
/// the same contact when its closest point lies on the accepted triangle (a shared edge or vertex
/// of a flat or convex mesh), or when it is an edge or vertex contact whose point lies in the plane
/// of an accepted face contact (a neighbour's edge seen through the face of a flat mesh).
pub fn is_duplicate_contact(
    candidate_point: Vec3A,
    candidate_feature: u32,
    accepted: [Vec3A; 3],
    accepted_feature: u32,
    radius: f32,
) -> bool {
    let tolerance = same_point_tolerance(candidate_point, radius);
    let on_accepted = closest_point_on_triangle(candidate_point, accepted[0], accepted[1], accepted[2]).point;
    if on_accepted.distance_squared(candidate_point) <= tolerance * tolerance {
        return true;
    }
    if candidate_feature == FEATURE_FACE || accepted_feature != FEATURE_FACE {
        return false;
    }
    let normal = (accepted[1] - accepted[0]).cross(accepted[2] - accepted[0]).normalize();
    (candidate_point - accepted[0]).dot(normal).abs() <= tolerance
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
        assert_eq!(edge, ClosestPoint { point: Vec3A::new(0.5, 0.0, 0.0), feature: FEATURE_EDGE });
        let hyp = closest_point_on_triangle(Vec3A::new(1.0, 1.0, 0.0), a, b, c);
        assert!((hyp.point - Vec3A::new(0.5, 0.5, 0.0)).length() < 1e-7 && hyp.feature == FEATURE_EDGE);
        let vertex = closest_point_on_triangle(Vec3A::new(-1.0, -1.0, 2.0), a, b, c);
        assert_eq!(vertex, ClosestPoint { point: a, feature: FEATURE_VERTEX });
    }

    #[test]
    fn cylinder_surface_and_rim_points() {
        let side = closest_point_on_cylinder(Vec3A::new(2.0, 0.0, 0.5), Vec3A::ZERO, Vec3A::Z, 0.5).unwrap();
        assert!((side.point - Vec3A::new(0.5, 0.0, 0.5)).length() < 1e-7 && side.feature == FEATURE_FACE);
        // Beyond an end, inside or outside the radius: the nearest point of that end's rim.
        for (p, rim) in [
            (Vec3A::new(2.0, 0.0, 1.5), Vec3A::new(0.5, 0.0, 1.0)),
            (Vec3A::new(0.0, 0.2, -0.3), Vec3A::new(0.0, 0.5, 0.0)),
        ] {
            let q = closest_point_on_cylinder(p, Vec3A::ZERO, Vec3A::Z, 0.5).unwrap();
            assert!((q.point - rim).length() < 1e-7 && q.feature == FEATURE_EDGE, "{p}: {q:?}");
        }
        assert!(closest_point_on_cylinder(Vec3A::new(0.0, 0.0, 1.5), Vec3A::ZERO, Vec3A::Z, 0.5).is_none());
    }
}
