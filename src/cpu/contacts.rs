//! The contact pass of one particle (CPU twin of `shaders/contacts.wgsl` and `walls.wgsl`): it
//! gathers every particle-particle contact from its Verlet neighbour list (the GPU searches the 27
//! neighbouring cells every step; the list is ordered as that search, `grid::neighbours`, so both
//! visit the same touching pairs in the same order) and every wall contact, and writes its own
//! force, torque and contact history. Each pair is computed from both sides
//! with antisymmetric inputs, so both sides hold exact mirror images and no atomics are needed.
//!
//! The pass is bound by the instructions it executes: on the settled bed of the benchmark
//! (callgrind) about 1,300 a particle, 376 for the particle itself, 310 for each of its 1.9
//! contacts and 28 for each of its 5.8 candidates, some 15 a nanosecond on one core. Of its
//! memory, only a particle's own history rows lie where the hardware prefetcher cannot foresee.
//! So the rows' lengths come from the summaries of the pass that wrote them (no scan for the
//! terminator), only their occupied front is prefetched, and a row that no other particle reads
//! is updated in place: the wall row always (a particle away from the walls touches no wall row
//! at all), the particle-contact row when no pair can hold a liquid bridge (only a bridge makes a
//! particle read its partner's row). A new row elsewhere costs a second cache miss per particle,
//! the store's, which stalled the pass on its store buffer. The GPU ping-pongs both kinds of
//! rows and writes the same lengths into its summaries.

use crate::grid::neighbours::NeighbourList;
use crate::layout::*;
use crate::physics::capillary::{bridge_share, capillary_force, rupture_distance, viscous_bridge_force};
use crate::physics::wall_geometry::{
    NormalTurning, TriangleContact, WedgePoint, closest_point_on_cylinder, closest_point_on_triangle,
    distance_from_edge, distance_from_plane, distance_to_cylinder_solid, edge_normal, is_duplicate_contact,
    lies_on_other_contact, normal_turning, offset_from_axis, offset_from_end, same_point_tolerance, shared_wedge_point,
    wedge_direction,
};
use crate::physics::{NormalContact, normal_force, rolling_torque, tangential_force};
use crate::world::World;
use crate::world::particles::{Particles, liquid_given_to, occupied, sphere_inertia};
use crate::world::walls::WallSet;
use glam::{Vec3A, Vec4};

/// The vector part of a `Vec4` (position, velocity, angular velocity) in a SIMD register: the
/// pass computes in `Vec3A`, whose lane-wise operations round as the scalar ones do (the results
/// are bit-identical) in fewer instructions (400 steps of the settled bed on one thread: fastest
/// of 4 runs 2.71 s against 2.88 s).
fn xyz(v: Vec4) -> Vec3A {
    Vec3A::from_vec4(v)
}

/// Read-only inputs of the contact pass.
pub struct ContactInputs<'a> {
    pub params: &'a SimParams,
    pub neighbours: &'a NeighbourList,
    /// Each particle's cell in the binning grid (the neighbour list computes them every step).
    pub home_cells: &'a [u32],
    pub position: &'a [Vec4],
    /// What the f32 centres cannot hold (`Particles::position_residual`): contacts are measured
    /// between the full centres.
    pub position_residual: &'a [Vec4],
    pub velocity: &'a [Vec4],
    pub angular_velocity: &'a [Vec4],
    pub material: &'a [u32],
    pub id: &'a [u32],
    /// The particle-contact rows the last pass wrote, which the partners of liquid bridges read
    /// each other's shares from; `None`: the pass updates its rows (`ContactOutputs::contacts`)
    /// in place, allowed only when no pair of materials has a bridge law.
    pub contacts: Option<&'a [ContactSlot]>,
    /// The summaries of the pass that wrote the history rows, whose `contacts_held` and
    /// `wall_contacts_held` are the rows' lengths; `None` (the particles changed since): the
    /// rows are scanned for their terminators.
    pub row_lengths: Option<&'a [ContactSummary]>,
    pub particle_table: &'a [ContactParams],
    /// Whether some pair of particle materials has a bridge law (pairs apart may interact).
    pub can_bridge: bool,
    pub wall_table: &'a [ContactParams],
    /// The walls: their primitives, binned to cells with their surfaces about each.
    pub walls: &'a WallSet,
}

impl<'a> ContactInputs<'a> {
    /// The inputs of one contact pass over `particles`, with their `neighbours` and `home_cells`
    /// (cells in `world.grid`), in `world`.
    pub fn new(
        world: &'a World,
        params: &'a SimParams,
        particles: &'a Particles,
        neighbours: &'a NeighbourList,
        home_cells: &'a [u32],
    ) -> Self {
        ContactInputs {
            params,
            neighbours,
            home_cells,
            position: &particles.position,
            position_residual: &particles.position_residual,
            velocity: &particles.velocity,
            angular_velocity: &particles.angular_velocity,
            material: &particles.material,
            id: &particles.id,
            contacts: Some(&particles.contacts),
            row_lengths: None,
            particle_table: &world.contacts.particle,
            can_bridge: world.contacts.particles_can_bridge(),
            wall_table: &world.contacts.wall,
            walls: &world.walls,
        }
    }

    /// The parameters of a contact between a particle of `material` and `prim`.
    fn wall_params(&self, material: usize, prim: &WallPrimitive) -> &'a ContactParams {
        &self.wall_table[material * self.params.num_wall_materials as usize + prim.material as usize]
    }
}

/// What the contact pass writes for one particle.
pub struct ContactOutputs<'a> {
    pub force: &'a mut Vec4,
    pub torque: &'a mut Vec4,
    /// The new particle-contact history row; the old one too when it is updated in place
    /// (`ContactInputs::contacts` is `None`).
    pub contacts: &'a mut [ContactSlot],
    /// The wall-contact history row, read and updated in place.
    pub wall_contacts: &'a mut [WallContactSlot],
    pub summary: &'a mut ContactSummary,
}

/// One contact's forces on the particle (all zero for surfaces apart, held by a bridge only).
#[derive(Default)]
struct ContactResult {
    force: Vec3A,
    torque: Vec3A,
    tangential_spring: Vec3A,
    rolling_torque: Vec3A,
}

/// Shared by particle and wall contacts: the tangential and rolling laws of one contact whose
/// normal law gave `n`, and the forces and work of all three. `pressing` is the normal force that
/// presses the contact for friction and rolling resistance (its own, less its part of each wedge
/// it shares with another wall contact), and `fold_pressing` that of the contacts it shares a
/// fold of a wall with, each weighted by how much of one contact they are (0: none;
/// `resolve_wall_contacts`): they share one friction, capped by their pressing together, each its
/// share of it (each contact holding a copy of the springs, the same spring where it began inside
/// a nearer one's wedge).
/// Inlined with the laws it calls: out of line, one call per contact with 16 arguments cost more
/// than the laws (500 dense-settle steps on one thread, with the prefetch: 5.4-6.8 s inlined,
/// 8.5-11 s not). Particle contacts pass `fold_pressing` 0, which folds their share to 1.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn resolve_contact(
    params: &ContactParams,
    normal: Vec3A,
    n: &NormalContact,
    contact_velocity: Vec3A,
    relative_angular_velocity: Vec3A,
    radius: f32,
    m_eff: f32,
    r_eff: f32,
    rolling_inertia: impl FnOnce() -> f32,
    pressing: f32,
    fold_pressing: f32,
    spring: Vec3A,
    spring_torque: Vec3A,
    dt: f32,
    work_share: f32,
    damping_work: &mut f32,
    sliding_work: &mut f32,
    elastic_energy: &mut f32,
) -> ContactResult {
    let tangential_velocity = contact_velocity - normal * contact_velocity.dot(normal);
    // (Branched, so that a particle contact's constant 0 leaves its laws as they were.)
    let (together, share) = if fold_pressing > 0.0 {
        let together = pressing + fold_pressing;
        (together, pressing / together)
    } else {
        (pressing, 1.0)
    };
    let t = tangential_force(params, spring, normal, tangential_velocity, together, n.stiffness, m_eff, dt);
    let r = rolling_torque(
        params,
        spring_torque,
        normal,
        relative_angular_velocity,
        together,
        n.stiffness,
        r_eff,
        rolling_inertia,
        dt,
    );
    // Each term scaled on its own: with share 1 the sums round as without it.
    *damping_work += work_share * (n.damping_power * dt + share * t.damping_work + share * r.damping_work);
    *sliding_work += work_share * (share * t.sliding_work + share * r.plastic_work);
    *elastic_energy += work_share * (n.elastic_energy + share * t.elastic_energy + share * r.elastic_energy);
    let friction = t.force * share;
    ContactResult {
        force: friction - normal * n.force,
        torque: (normal * radius).cross(friction) + r.torque * share,
        tangential_spring: t.spring,
        rolling_torque: r.spring_torque,
    }
}

/// Floor of the gap in the viscous bridge force, as a fraction of R*: the lubrication force grows
/// as 1/S and asperities keep real surfaces about this far apart (Pitois et al. 2000).
pub const VISCOUS_MIN_SEPARATION: f32 = 0.01;

/// Force of a liquid bridge on the particle: the capillary attraction along the centre line plus
/// the viscous force opposing the approach; adds the viscous work to `damping_work`.
/// `partner_radius` 0 is a wall, `gap` the surface separation (negative at overlap).
#[allow(clippy::too_many_arguments)]
fn bridge_force(
    params: &ContactParams,
    volume: f32,
    gap: f32,
    radius: f32,
    partner_radius: f32,
    r_eff: f32,
    normal: Vec3A,
    approach_speed: f32,
    dt: f32,
    work_share: f32,
    damping_work: &mut f32,
) -> Vec3A {
    if volume <= 0.0 {
        return Vec3A::ZERO;
    }
    let capillary = capillary_force(params, volume, gap, radius, partner_radius);
    let mut viscous = 0.0;
    if params.liquid_viscosity > 0.0 {
        let floor = VISCOUS_MIN_SEPARATION * r_eff;
        viscous =
            viscous_bridge_force(volume, gap, radius, partner_radius, params.liquid_viscosity, approach_speed, floor);
        *damping_work += work_share * viscous * approach_speed * dt;
    }
    normal * (capillary - viscous)
}

/// Velocity of a wall surface at point q (world coordinates; rounded there, as a lever arm).
fn wall_velocity(prim: &WallPrimitive, q: Vec3A) -> Vec3A {
    Vec3A::from(prim.surface_velocity) + Vec3A::from(prim.angular_velocity).cross(q - Vec3A::from(prim.a))
}

/// The closest point of a primitive to a sphere's full centre (f32 centre `x` plus `residual`)
/// when it lies within `radius` (the sphere's, or the reach of a bridge): its offset from the
/// centre, and the feature. The geometry is solved with the centre as origin, the points of the
/// primitive moved there first ((q - x) - residual, exact for a point near x by Sterbenz's
/// lemma): the feature is found there, and a vertex near the sphere is exact. A face, a plane, an
/// edge, and a cylinder's curved surface, rims and end discs are then met from its `surface` about the cell
/// (`CellSurface`), which resolves the distance wherever the vertices, point or axis lie: moved
/// from a metre away, a vertex brings the rounding of that distance, about 1e-7 m, into the overlap,
/// changing as x moves, and a cylinder's distance from its axis rounds to its radius's ulp.
fn touching_point(
    prim: &WallPrimitive,
    surface: &CellSurface,
    x: Vec3A,
    residual: Vec3A,
    radius: f32,
) -> Option<(Vec3A, u32, u32)> {
    let from_centre = |q: [f32; 3]| (Vec3A::from(q) - x) - residual;
    let normal = Vec3A::from(prim.normal);
    let (offset, feature, edge) = match prim.kind {
        PRIMITIVE_TRIANGLE => {
            let cp =
                closest_point_on_triangle(Vec3A::ZERO, from_centre(prim.a), from_centre(prim.b), from_centre(prim.c));
            let distance = || distance_from_plane(normal, surface, x, residual);
            match cp.feature {
                FEATURE_FACE => (normal * -distance(), FEATURE_FACE, 0),
                // An edge's point, interpolated towards an end perhaps a metre away, would carry
                // that end's rounding: it is the foot of the centre on the edge's line, stepped
                // back along the normal by the face's distance and within the plane by the
                // distance outside the line (a vertex, the near end itself, is exact).
                FEATURE_EDGE => {
                    let outwards = edge_normal(prim, cp.edge);
                    let outside = distance_from_edge(outwards, cp.edge, surface, x, residual);
                    (normal * -distance() - outwards * outside, FEATURE_EDGE, cp.edge)
                }
                _ => (cp.point, cp.feature, 0),
            }
        }
        PRIMITIVE_PLANE => {
            // One-sided: a centre behind the plane has gone through it.
            let distance = distance_from_plane(normal, surface, x, residual);
            if distance <= 0.0 {
                return None;
            }
            (normal * -distance, FEATURE_FACE, 0)
        }
        _ => {
            let inside = prim.c[1] > 0.5;
            let cp =
                closest_point_on_cylinder(Vec3A::ZERO, from_centre(prim.a), from_centre(prim.b), prim.c[0], inside)?;
            // Stepped from the centre by the gap ρ − R towards the axis (from outside) and, beyond
            // an end, back to its plane: the curved surface, the rim, or the disc alone.
            let to_surface = || {
                let (outwards, gap) = offset_from_axis(normal, prim.c[0], surface, x, residual);
                outwards * -gap
            };
            let to_end_plane = || normal * -offset_from_end(normal, surface, x, residual);
            let offset = match cp.feature {
                FEATURE_FACE | FEATURE_INNER_FACE => to_surface(),
                FEATURE_DISC => to_end_plane(),
                _ => to_surface() + to_end_plane(),
            };
            (offset, cp.feature, 0)
        }
    };
    if offset.length_squared() < radius * radius { Some((offset, feature, edge)) } else { None }
}

/// Whether `point` (an offset from the sphere's full centre, as in `touching_point`) lies in the
/// solid of `prim`, to within `same_point_tolerance`: on a triangle (a thin sheet), behind a
/// plane, in a roll's body or a drum's wall. Only a wedge whose closest point lies in both
/// contacts' walls is shared overlap (a fold's common edge, a joint); tangent half-spaces of two
/// bars a sphere rests on, or of the edges of a hole it sits in, meet in the gap between them.
fn lies_in_solid(prim: &WallPrimitive, x: Vec3A, residual: Vec3A, point: Vec3A, radius: f32) -> bool {
    let from_centre = |q: [f32; 3]| (Vec3A::from(q) - x) - residual;
    let a = from_centre(prim.a);
    let distance = match prim.kind {
        PRIMITIVE_TRIANGLE => {
            (closest_point_on_triangle(point, a, from_centre(prim.b), from_centre(prim.c)).point - point).length()
        }
        PRIMITIVE_PLANE => (point - a).dot(Vec3A::from(prim.b)).max(0.0),
        _ => distance_to_cylinder_solid(point, a, from_centre(prim.b), prim.c[0], prim.c[1] > 0.5),
    };
    distance <= same_point_tolerance(x + point, radius)
}

/// A wall contact found before de-duplication.
#[derive(Clone, Copy)]
struct WallCandidate {
    distance2: f32,
    feature: u32,
    /// A triangle's edge, 0 ab, 1 bc, 2 ca, where `feature` is an edge (0 otherwise).
    edge: u32,
    primitive: u32,
    /// The contact point, world coordinates (f32 centre plus `offset`).
    point: Vec3A,
    /// From the full centre to the contact point.
    offset: Vec3A,
}

impl WallCandidate {
    /// How its normal turns (`normal_turning`), for the force of a wedge it shares.
    fn turning(&self, inp: &ContactInputs) -> NormalTurning {
        let prim = &inp.walls.primitives[self.primitive as usize];
        normal_turning(prim, self.feature, self.edge, self.point, self.offset)
    }

    fn precedes(&self, other: &WallCandidate) -> bool {
        (self.distance2, self.feature, self.primitive) < (other.distance2, other.feature, other.primitive)
    }
}

/// `MAX_WALL_CANDIDATES`, as the length of the scratch arrays.
const CANDIDATES: usize = MAX_WALL_CANDIDATES as usize;

/// Effective radius of a wall contact on `feature` of `prim`, `offset` from the sphere's centre to
/// the contact point: the sphere's, or for a cylinder's curved surface and rims the equivalent
/// radius of the elliptical Hertz contact, the geometric mean of the two relative radii of
/// curvature (Johnson 1985, section 4.2). On the curved surface: across the axis r R_c / (R_c ± r)
/// (from outside the radius +, from within a drum's -, the concave surface conforms), along it r.
/// On a rim, an edge: along the end's circle 1 / (1/r ± cos φ / R_c), the circle's curvature seen
/// along the contact normal at φ to the radial direction (Meusnier's theorem), and across the
/// edge r. So R* = r sqrt(R_c / (R_c ± r cos φ)), the curved surface's where the normal is radial
/// (φ = 0) and the flat end disc's, r, where it is axial: continuous from the disc over the rim
/// onto the surface, and from one side of a drum's rim to the other.
pub(crate) fn wall_contact_radius(prim: &WallPrimitive, feature: u32, radius: f32, offset: Vec3A) -> f32 {
    if prim.kind != PRIMITIVE_CYLINDER || feature == FEATURE_DISC {
        return radius;
    }
    let cylinder = prim.c[0];
    let radial_share = if feature == FEATURE_EDGE || feature == FEATURE_INNER_EDGE {
        let axis = (Vec3A::from(prim.b) - Vec3A::from(prim.a)).normalize();
        (offset - axis * offset.dot(axis)).length() / offset.length()
    } else {
        1.0
    };
    let concave = feature == FEATURE_INNER_FACE || feature == FEATURE_INNER_EDGE;
    let curvature = if concave { -radial_share } else { radial_share };
    radius * (cylinder / (cylinder + curvature * radius)).sqrt()
}

/// Particles ahead whose particle-contact row is prefetched; when the row lengths are unknown, 8
/// slots of it, more than a dense bed's contacts per particle.
const PREFETCH_AHEAD: usize = 4;
const PREFETCH_UNKNOWN_SLOTS: usize = 8;

/// Asks the cache for the `count` elements from `first`, rows of a history array that will be
/// read or written soon. History rows are `contact_slots` slots apart and only their front is
/// used, a pattern the hardware prefetcher misses: profiles put a quarter of the step on the
/// first load of a row, and as much again on stores waiting for the lines of the new row. Every
/// line asked for holds a line-fill buffer until it arrives, so asking for more than is used
/// slows the pass down (the fill buffers, not arithmetic, bound it).
fn prefetch<T>(first: *const T, count: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let begin = first as *const i8;
        let end = begin.wrapping_add(count * size_of::<T>());
        let mut line = begin;
        while line < end {
            // SAFETY: a prefetch is a hint; it never faults (not even past an allocation's end)
            // and reads nothing into the program.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(line) };
            line = line.wrapping_add(64);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (first, count);
}

/// Working memory of the contact pass, reused from particle to particle: each particle clears
/// only the front it uses (fresh arrays per particle cost their memsets every time, a third of a
/// free-fall step for the candidates alone).
#[derive(Default)]
pub struct ContactScratch {
    walls: WallScratch,
    /// The particle-contact row as it was, when it is updated in place.
    old_contacts: Vec<ContactSlot>,
    /// Old particle-contact slots carried into the new row, one bit each (slots ≤ 1024,
    /// `case::validate`).
    carried: [u32; 32],
}

/// Working memory of the wall contacts (`select_wall_contacts`, `resolve_wall_contacts`).
struct WallScratch {
    candidates: [WallCandidate; CANDIDATES],
    /// How many of `candidates` were found (duplicates too).
    found: usize,
    /// The wall row as it was, before the pass overwrites it in place.
    old: [WallContactSlot; CANDIDATES],
    /// The candidates accepted after de-duplication, by index into `candidates`.
    accepted: [usize; CANDIDATES],
    /// Per accepted candidate: the old wall slot whose history it continues (`usize::MAX`: none),
    /// whether it stays in the row, whether it forms a bridge, the old slot whose bridge it takes
    /// over (`usize::MAX`: none), whether it shares overlap with a nearer contact that holds a
    /// bridge (its meniscus is that one's), and the deepest wedge it shares with a nearer
    /// contact with that contact's index in `accepted` (`deepest_shared_wedge`).
    history_of: [usize; CANDIDATES],
    keep: [bool; CANDIDATES],
    forms: [bool; CANDIDATES],
    bridge_from: [usize; CANDIDATES],
    defers_bridge: [bool; CANDIDATES],
    wedge: [Option<(WedgePoint, usize)>; CANDIDATES],
    /// Per old wall slot: continued by some accepted candidate.
    taken: [bool; CANDIDATES],
    /// Per accepted candidate: its normal part (`resolve_wall_contacts`' first pass), and the
    /// pressing of the contacts whose friction it shares, each weighted by its link to them.
    normals: [WallNormal; CANDIDATES],
    fold_pressing: [f32; CANDIDATES],
}

impl Default for WallScratch {
    fn default() -> Self {
        let none = WallCandidate {
            distance2: 0.0,
            feature: 0,
            edge: 0,
            primitive: 0,
            point: Vec3A::ZERO,
            offset: Vec3A::ZERO,
        };
        WallScratch {
            candidates: [none; CANDIDATES],
            found: 0,
            old: [WallContactSlot::default(); CANDIDATES],
            accepted: [0; CANDIDATES],
            history_of: [usize::MAX; CANDIDATES],
            keep: [false; CANDIDATES],
            forms: [false; CANDIDATES],
            bridge_from: [usize::MAX; CANDIDATES],
            defers_bridge: [false; CANDIDATES],
            wedge: [None; CANDIDATES],
            taken: [false; CANDIDATES],
            normals: [WallNormal::default(); CANDIDATES],
            fold_pressing: [0.0; CANDIDATES],
        }
    }
}

/// The particle's own state, as the contact laws read it.
#[derive(Clone, Copy)]
struct Body {
    x: Vec3A,
    residual: Vec3A,
    v: Vec3A,
    omega: Vec3A,
    radius: f32,
    mass: f32,
    material: usize,
}

/// Wall contacts, first half: the primitives binned to the particle's cell (`walls::bin_walls`),
/// within the sphere or a bridge's reach of it. The nearest MAX_WALL_CANDIDATES are kept, sorted
/// nearest first, faces before edges before vertices, then by primitive: a total order, so
/// neither the de-duplication nor the kept set depends on the order the cell lists them in.
/// Leaves in `w` the old row (`old_row`, which the second half overwrites), the accepted
/// candidates, the old slot each continues and whether it stays and forms a bridge; adds the
/// liquid shares of the bridges it forms to `new_bridge_shares`; returns how many it accepted.
/// Out of line, as is the second half: most particles of a bed have no wall near (in the dense
/// settle 9 in 10) and call neither; the settle's pass executes as many instructions as with both
/// inlined (callgrind: 1,270 a particle against 1,269).
#[inline(never)]
fn select_wall_contacts(
    inp: &ContactInputs,
    body: &Body,
    (wall_cell, wall_surfaces): (&[u32], &[CellSurface]),
    old_row: &[WallContactSlot],
    w: &mut WallScratch,
    new_bridge_shares: &mut f32,
    summary: &mut ContactSummary,
) -> usize {
    let (x, residual, radius) = (body.x, body.residual, body.radius);
    let wall_slots = inp.params.wall_slots as usize;
    let wall_held = old_row.len();
    let WallScratch {
        candidates,
        found: found_out,
        old,
        accepted,
        history_of,
        keep,
        forms,
        bridge_from,
        defers_bridge,
        wedge,
        taken,
        ..
    } = w;
    old[..wall_held].copy_from_slice(old_row);
    let old_wall = &old[..wall_held];
    let wall_table = |prim: &WallPrimitive| inp.wall_params(body.material, prim);
    let mut n_accepted = 0usize;
    let bridge_reach = old_wall
        .iter()
        .filter(|s| s.bridge_volume > 0.0)
        .map(|s| {
            rupture_distance(s.bridge_volume, wall_table(&inp.walls.primitives[s.primitive as usize]).contact_angle)
        })
        .fold(0.0f32, f32::max);
    let mut found = 0usize;
    for (&p, surface) in wall_cell.iter().zip(wall_surfaces) {
        let prim = &inp.walls.primitives[p as usize];
        if let Some((offset, feature, edge)) = touching_point(prim, surface, x, residual, radius + bridge_reach) {
            let point = x + offset;
            let cand = WallCandidate { distance2: offset.length_squared(), feature, edge, primitive: p, point, offset };
            if found == CANDIDATES {
                summary.wall_overflow += 1;
                if !cand.precedes(&candidates[found - 1]) {
                    continue;
                }
                found -= 1;
            }
            // Insertion into the sorted list.
            let mut k = found;
            while k > 0 && cand.precedes(&candidates[k - 1]) {
                candidates[k] = candidates[k - 1];
                k -= 1;
            }
            candidates[k] = cand;
            found += 1;
        }
    }
    *found_out = found;
    // De-duplicate: a triangle contact whose point lies on another candidate's triangle is none
    // of its own (`lies_on_other_contact`), and one that repeats an accepted contact is that
    // contact.
    let triangle_contact = |cand: &WallCandidate| {
        let prim = &inp.walls.primitives[cand.primitive as usize];
        (prim.kind == PRIMITIVE_TRIANGLE).then(|| TriangleContact {
            point: cand.point,
            offset: cand.offset,
            feature: cand.feature,
            triangle: [prim.a.into(), prim.b.into(), prim.c.into()],
        })
    };
    for k in 0..found {
        let duplicate = triangle_contact(&candidates[k]).is_some_and(|cand| {
            candidates[..found]
                .iter()
                .enumerate()
                .filter(|&(o, _)| o != k)
                .filter_map(|(o, other)| triangle_contact(other).map(|t| (o, t)))
                .any(|(o, other)| lies_on_other_contact(&cand, &other, o < k, radius))
                || accepted[..n_accepted]
                    .iter()
                    .filter_map(|&a| triangle_contact(&candidates[a]))
                    .any(|other| is_duplicate_contact(&cand, &other, radius))
        });
        if duplicate {
            continue;
        }
        if n_accepted == wall_slots {
            summary.wall_overflow += 1;
            continue;
        }
        accepted[n_accepted] = k;
        n_accepted += 1;
    }
    // History: the same primitive, else a contact of the same wall that has just ended (a particle
    // rolling from one triangle of a mesh to the next keeps its spring, its bridge and makes no new
    // impact).
    history_of[..n_accepted].fill(usize::MAX);
    taken[..wall_held].fill(false);
    for (a, &k) in accepted[..n_accepted].iter().enumerate() {
        if let Some(n) = old_wall.iter().position(|s| s.primitive == candidates[k].primitive) {
            history_of[a] = n;
            taken[n] = true;
        }
    }
    for (a, &k) in accepted[..n_accepted].iter().enumerate() {
        if history_of[a] != usize::MAX {
            continue;
        }
        let wall = inp.walls.primitives[candidates[k].primitive as usize].wall;
        let still_accepted =
            |primitive: u32| accepted[..n_accepted].iter().any(|&b| candidates[b].primitive == primitive);
        if let Some(n) = (0..old_wall.len()).find(|&n| {
            let s = &old_wall[n];
            !taken[n]
                && s.primitive != EMPTY_SLOT
                && inp.walls.primitives[s.primitive as usize].wall == wall
                && !still_accepted(s.primitive)
        }) {
            history_of[a] = n;
            taken[n] = true;
        }
    }
    // A candidate beyond the sphere stays only while its bridge holds; a new touching contact of
    // a wet pair forms a bridge, unless it shares overlap with a nearer contact that holds one:
    // at a shallow fold the two contacts are one contact (physics.md, section 7), and their
    // meniscus one meniscus, the nearer one's.
    keep[..n_accepted].fill(false);
    forms[..n_accepted].fill(false);
    bridge_from[..n_accepted].fill(usize::MAX);
    defers_bridge[..n_accepted].fill(false);
    wedge[..n_accepted].fill(None);
    let own_bridge = |history: usize| history != usize::MAX && old_wall[history].bridge_volume > 0.0;
    for (a, &k) in accepted[..n_accepted].iter().enumerate() {
        let cand = &candidates[k];
        let table = wall_table(&inp.walls.primitives[cand.primitive as usize]);
        let gap = cand.distance2.sqrt() - radius;
        if gap < 0.0 {
            keep[a] = true;
            let shared = deepest_shared_wedge(inp, body, &candidates[..found], &accepted[..a], cand);
            wedge[a] = shared;
            defers_bridge[a] = shared.is_some_and(|(_, b)| forms[b] || own_bridge(history_of[b]));
            forms[a] = history_of[a] == usize::MAX && table.bridge_law != BRIDGE_NONE && !defers_bridge[a];
            if forms[a] {
                *new_bridge_shares += bridge_share(radius, 0.0);
            }
        } else if history_of[a] != usize::MAX {
            let volume = old_wall[history_of[a]].bridge_volume;
            keep[a] = volume > 0.0 && gap < rupture_distance(volume, table.contact_angle);
        }
        if !keep[a] && history_of[a] != usize::MAX {
            taken[history_of[a]] = false;
        }
    }
    // A bridge whose contact ended or touches no longer passes to a touching contact of the same
    // wall whose meniscus was another's (`WALL_SHARES_BRIDGE`) and defers to none now (a sphere
    // that has crossed a shallow fold): the liquid joins the sphere to the wall where it touches,
    // rather than stretching from the face it has left until it ruptures.
    let touches = |a: usize| candidates[accepted[a]].distance2 < radius * radius;
    for n in 0..wall_held {
        if old_wall[n].bridge_volume <= 0.0 {
            continue;
        }
        let holder = (0..n_accepted).find(|&a| keep[a] && history_of[a] == n);
        if holder.is_some_and(touches) {
            continue;
        }
        let wall = inp.walls.primitives[old_wall[n].primitive as usize].wall;
        let heir = (0..n_accepted).find(|&a| {
            keep[a]
                && history_of[a] != usize::MAX
                && old_wall[history_of[a]].flags & WALL_SHARES_BRIDGE != 0
                && !defers_bridge[a]
                && !own_bridge(history_of[a])
                && bridge_from[a] == usize::MAX
                && touches(a)
                && inp.walls.primitives[candidates[accepted[a]].primitive as usize].wall == wall
        });
        if let Some(a) = heir {
            bridge_from[a] = n;
            taken[n] = true;
            if let Some(holder) = holder {
                keep[holder] = false;
            }
        }
    }
    n_accepted
}

/// The deepest wedge a touching contact `cand` shares with one of the nearer accepted contacts
/// `nearer` (`shared_wedge_point`), as its closest point (offset from the full centre), and that
/// contact's index in `nearer`. A wedge counts only where its point lies in both contacts'
/// walls, as far as the sphere reaches them: in one of each wall's primitives among the
/// `candidates`, duplicates too (near a vertex of a fold the accepted triangle may touch the fold
/// line only at the vertex, its neighbour along it).
fn deepest_shared_wedge(
    inp: &ContactInputs,
    body: &Body,
    candidates: &[WallCandidate],
    nearer: &[usize],
    cand: &WallCandidate,
) -> Option<(WedgePoint, usize)> {
    let (x, residual, radius) = (body.x, body.residual, body.radius);
    let in_wall = |wall: u32, point: Vec3A| {
        candidates.iter().any(|c| {
            let prim = &inp.walls.primitives[c.primitive as usize];
            prim.wall == wall && lies_in_solid(prim, x, residual, point, radius)
        })
    };
    let wall = inp.walls.primitives[cand.primitive as usize].wall;
    let mut deepest = None::<(WedgePoint, usize)>;
    for (b, &k) in nearer.iter().enumerate() {
        let other = &candidates[k];
        if let Some(shared) = shared_wedge_point(other.offset, cand.offset, radius)
            && deepest.is_none_or(|(d, _)| shared.point.length_squared() < d.point.length_squared())
            && in_wall(wall, shared.point)
            && in_wall(inp.walls.primitives[other.primitive as usize].wall, shared.point)
        {
            deepest = Some((shared, b));
        }
    }
    deepest
}

/// How much of one contact a wall contact `depth` deep and the nearer contact it shares a wedge
/// `wedge_depth` deep with are, for their shared friction: the wedge's part of its depth. 1 over
/// a shallow fold where the contact is the one at the fold line, whose overlap is all wedge, and
/// close to it where both are face contacts (1 - r a^2 / (8 δ) for two faces at a): one contact
/// patch; 0 where the wedge begins, as on a fold steeper than about sqrt(2 δ / r), where a
/// sphere meets the second face before the fold line and presses two patches, each with its own
/// friction. Between, the friction blends continuously: shared in full, a fold's friction would
/// step from two springs' worth to one as the wedge formed.
fn fold_link(wedge_depth: f32, depth: f32) -> f32 {
    if depth > 0.0 { (wedge_depth / depth).clamp(0.0, 1.0) } else { 0.0 }
}

/// The part of a wedge's normal force `wedge` taken from the pressing of the farther of the two
/// contacts sharing it, whose own forces are `farther` and `nearer`; the nearer loses the rest.
/// Of two contacts sharing only this wedge, each is left pressed in proportion to the force of
/// the overlap it does not share, the two together by `farther + nearer - wedge`: all of it the
/// nearer's where the farther's overlap lies within the wedge (a shallow fold's contact at the
/// fold line, a joint's rim), half each where the two are alike, and nothing steps where they
/// change places as the nearer (taken from the farther alone, the pressing of each would step by
/// the wedge's force there). A contact sharing several wedges loses its part of each.
fn wedge_part(farther: f32, nearer: f32, wedge: f32) -> f32 {
    let (own_farther, own_nearer) = ((farther - wedge).max(0.0), (nearer - wedge).max(0.0));
    let unshared = own_farther + own_nearer;
    if unshared > 0.0 { own_nearer / unshared } else { 0.5 }
}

/// The fold pressing of a fold's contacts (`resolve_wall_contacts`), first half: into `sums`
/// (zero on entry), each kept contact's pressing, clamped at 0, plus the sums of its children's
/// subtrees weighted by their links, farther contacts first (a parent is nearer, so earlier).
fn sum_fold_subtrees(normals: &mut [WallNormal], keep: &[bool], sums: &mut [f32]) {
    for a in (0..normals.len()).rev().filter(|&a| keep[a]) {
        let m = &mut normals[a];
        m.pressing = m.pressing.max(0.0);
        sums[a] += m.pressing;
        if m.parent != a {
            sums[m.parent] += m.link * sums[a];
        }
    }
}

/// The fold pressing of a fold's contacts, second half, from the nearest down: a contact's, from
/// its subtree's sum `subtree`, its link to its parent and the parent's fold pressing, the sum of
/// every contact's pressing weighted by the product of the links between.
fn fold_pressing_below(subtree: f32, link: f32, parent_fold_pressing: f32) -> f32 {
    subtree + link * (parent_fold_pressing - link * subtree)
}

/// The normal part of a kept wall contact (`resolve_wall_contacts`' first pass).
#[derive(Clone, Copy, Default)]
struct WallNormal {
    /// From the centre to the wall.
    normal: Vec3A,
    gap: f32,
    contact_velocity: Vec3A,
    r_eff: f32,
    /// The normal law (touching contacts only).
    law: Option<NormalContact>,
    /// The wedge shared with a nearer contact: the gradient of its depth (`wedge_direction`) and
    /// its normal law.
    wedge: Option<(Vec3A, NormalContact)>,
    /// The normal force pressing the contact for friction: its own, less its part of each wedge
    /// it shares with another (`wedge_part`).
    pressing: f32,
    /// The nearer contact it shares its wedge with (itself when none), by index into `accepted`,
    /// and how much of one contact the two are: the wedge's depth over its own (`fold_link`).
    parent: usize,
    link: f32,
}

/// Wall contacts, second half: resolves the contacts `select_wall_contacts` accepted and kept, in
/// its order, giving the bridges it formed their share (`liquid_scale`) of the free `liquid`;
/// writes them to the wall row `row` and returns how many it wrote.
///
/// A first pass takes each contact's normal law, and the wedge it shares with a nearer contact
/// back (`deepest_shared_wedge`): the normal law at that wedge with the opposite sign, whose force
/// then presses neither contact for friction and rolling resistance, taken from the two in
/// proportion to the parts they do not share (`wedge_part`). The deepest wedge
/// only: where three contacts overlap, each of the farther two would otherwise take the shared
/// part back once more (a wedge is never deeper than its contacts, so the elastic balance never
/// pulls; physics.md, section 7). Contacts linked by shared wedges lie on one fold, and as far as
/// the wedge is all of the shallower one's overlap they are one contact, so they share one
/// friction too: the second pass resolves each with the pressing of the fold's contacts together,
/// each weighted by the product of the links between (`fold_link`; about 1 over a shallow fold),
/// and each takes its share (`resolve_contact`); a contact that begins inside a nearer one's wedge
/// starts from that one's springs. Before, each held a spring of its own, and the one a sphere
/// rolled off slipped its spring away: a sphere rolling in a trough of 1° facets dissipated
/// 6.7×10⁻³ of its energy in 2 s (validation.md, Walls).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn resolve_wall_contacts(
    inp: &ContactInputs,
    body: &Body,
    n_accepted: usize,
    liquid_scale: f32,
    w: &mut WallScratch,
    row: &mut [WallContactSlot],
    force: &mut Vec3A,
    torque: &mut Vec3A,
    liquid: &mut f32,
    summary: &mut ContactSummary,
) -> usize {
    let Body { v, omega, radius, mass, material, .. } = *body;
    let dt = inp.params.dt;
    let WallScratch {
        candidates,
        old: old_wall,
        accepted,
        history_of,
        keep,
        forms,
        bridge_from,
        defers_bridge,
        wedge,
        normals,
        fold_pressing,
        ..
    } = w;
    // The kept contacts, by index into `accepted`, with their primitive and parameters.
    let kept_contacts = || {
        accepted[..n_accepted].iter().enumerate().filter(|&(a, _)| keep[a]).map(|(a, &k)| {
            let cand = candidates[k];
            let prim = &inp.walls.primitives[cand.primitive as usize];
            (a, cand, prim, inp.wall_params(material, prim))
        })
    };
    for (a, cand, prim, table) in kept_contacts() {
        let distance = cand.distance2.sqrt();
        let normal = cand.offset / distance;
        let gap = distance - radius;
        let surface = wall_velocity(prim, cand.point);
        let contact_velocity = v + (omega * radius).cross(normal) - surface;
        let r_eff = wall_contact_radius(prim, cand.feature, radius, cand.offset);
        let law = (gap < 0.0).then(|| normal_force(table, -gap, contact_velocity.dot(normal), mass, r_eff));
        let (mut shared, mut parent, mut link) = (None, a, 0.0);
        if let Some((wedge_point, b)) = wedge[a] {
            let depth = wedge_point.point.length();
            let nearer = &candidates[accepted[b]];
            let (nearer_turning, turning) = (nearer.turning(inp), cand.turning(inp));
            let direction = wedge_direction(&wedge_point, (nearer.offset, &nearer_turning), (cand.offset, &turning));
            // The wedge's depth changes with the centre's motion alone (the sphere's spin moves no
            // point of the wedge), at the rate of its gradient.
            let n = normal_force(table, radius - depth, (v - surface).dot(direction), mass, r_eff);
            (shared, parent, link) = (Some((direction, n)), b, fold_link(radius - depth, -gap));
        }
        let own = law.map_or(0.0, |n| n.force);
        let wedge_force = shared.map_or(0.0, |(_, s)| s.force);
        let mut farther_part = 0.0;
        if parent != a {
            let nearer = &mut normals[parent];
            farther_part = wedge_part(own, nearer.law.map_or(0.0, |n| n.force), wedge_force);
            nearer.pressing -= (1.0 - farther_part) * wedge_force;
        }
        let pressing = own - farther_part * wedge_force;
        fold_pressing[a] = 0.0;
        normals[a] = WallNormal { normal, gap, contact_velocity, r_eff, law, wedge: shared, pressing, parent, link };
    }
    // Each contact's fold pressing, the pressing of every contact of its fold weighted by the
    // product of the links between (`fold_link`): the subtrees' sums here, then from the nearest
    // contact down in the second pass.
    sum_fold_subtrees(&mut normals[..n_accepted], &keep[..n_accepted], &mut fold_pressing[..n_accepted]);
    let mut kept = 0usize;
    for (a, cand, prim, table) in kept_contacts() {
        let WallNormal { normal, gap, contact_velocity, r_eff, law, wedge: shared, pressing, parent, link } =
            normals[a];
        if parent != a {
            fold_pressing[a] = fold_pressing_below(fold_pressing[a], link, fold_pressing[parent]);
        }
        let history = if history_of[a] == usize::MAX { WallContactSlot::default() } else { old_wall[history_of[a]] };
        // A contact that begins inside a nearer one's wedge continues that one's springs.
        let springs = if parent != a && history_of[a] == usize::MAX && history_of[parent] != usize::MAX {
            old_wall[history_of[parent]]
        } else {
            history
        };
        let bridge_volume = if forms[a] {
            bridge_share(radius, 0.0) * liquid_scale
        } else if bridge_from[a] != usize::MAX {
            old_wall[bridge_from[a]].bridge_volume
        } else {
            history.bridge_volume
        };
        if forms[a] {
            *liquid -= bridge_volume;
        }
        let mut result = ContactResult::default();
        let mut wedge_force = Vec3A::ZERO;
        if let Some((wedge_gradient, n)) = shared {
            wedge_force = wedge_gradient * n.force;
            summary.wall_damping -= n.damping_power * dt;
            summary.elastic_energy -= n.elastic_energy;
        }
        if let Some(n) = law {
            let rolling_inertia = || sphere_inertia(mass, radius) + mass * radius * radius;
            result = resolve_contact(
                table,
                normal,
                &n,
                contact_velocity,
                omega - Vec3A::from(prim.angular_velocity),
                radius,
                mass,
                r_eff,
                rolling_inertia,
                pressing,
                fold_pressing[a] - pressing,
                Vec3A::from(springs.tangential_spring),
                Vec3A::from(springs.rolling_torque),
                dt,
                1.0,
                &mut summary.wall_damping,
                &mut summary.wall_sliding,
                &mut summary.elastic_energy,
            );
            let ratio = -gap / radius;
            if ratio > summary.max_overlap_ratio {
                summary.max_overlap_ratio = ratio;
                summary.max_overlap_partner = WALL_PARTNER | cand.primitive;
            }
        }
        let total = result.force
            + wedge_force
            + bridge_force(
                table,
                bridge_volume,
                gap,
                radius,
                0.0,
                r_eff,
                normal,
                contact_velocity.dot(normal),
                dt,
                1.0,
                &mut summary.wall_damping,
            );
        *force += total;
        *torque += result.torque;
        let touching = law.is_some();
        // An impact: touching now, and not touching (or not in contact at all) before; a contact
        // that begins inside a nearer one's wedge (crossing a shallow fold) continues that one.
        let was_touching = shared.is_some() || (history_of[a] != usize::MAX && history.flags & WALL_TOUCHING != 0);
        // A touching contact of a wet pair without a bridge of its own has its meniscus elsewhere
        // while it defers to a nearer one, and keeps it there once the two have changed places.
        let meniscus_elsewhere = touching
            && table.bridge_law != BRIDGE_NONE
            && bridge_volume <= 0.0
            && (defers_bridge[a] || history.flags & WALL_SHARES_BRIDGE != 0);
        let flags = if touching { WALL_TOUCHING | if was_touching { 0 } else { WALL_NEW_CONTACT } } else { 0 }
            | if meniscus_elsewhere { WALL_SHARES_BRIDGE } else { 0 };
        summary.new_wall_contacts += u32::from(flags & WALL_NEW_CONTACT != 0);
        row[kept] = WallContactSlot {
            tangential_spring: result.tangential_spring.into(),
            primitive: cand.primitive,
            rolling_torque: result.rolling_torque.into(),
            bridge_volume,
            force: total.into(),
            flags,
            point: cand.point.into(),
            feature: cand.feature,
        };
        kept += 1;
    }
    kept
}

/// The lengths of particle `i`'s history rows (particle contacts, wall contacts).
fn row_lengths(inp: &ContactInputs, i: usize, out: &ContactOutputs) -> (usize, usize) {
    match inp.row_lengths {
        Some(summaries) => (summaries[i].contacts_held as usize, summaries[i].wall_contacts_held as usize),
        None => {
            let slots = inp.params.contact_slots as usize;
            let row = inp.contacts.map_or(&*out.contacts, |rows| &rows[i * slots..(i + 1) * slots]);
            (occupied(row, |s| s.partner).len(), occupied(out.wall_contacts, |s| s.primitive).len())
        }
    }
}

pub fn particle_contacts(inp: &ContactInputs, i: usize, out: ContactOutputs, scratch: &mut ContactScratch) {
    let params = inp.params;
    let dt = params.dt;
    let slots = params.contact_slots as usize;
    let wall_slots = params.wall_slots as usize;
    let pi = inp.position[i];
    let x = xyz(pi);
    let residual = xyz(inp.position_residual[i]);
    let radius = pi.w;
    let v = xyz(inp.velocity[i]);
    let mass = inp.velocity[i].w;
    let omega = xyz(inp.angular_velocity[i]);
    let material = inp.material[i] as usize;
    // The particle-contact rows, old and new, of a particle a few ahead will be needed soon, and
    // this one's wall row after its particle contacts: ask for them now (see `prefetch`). The new
    // row lies beyond this particle's `out.contacts`, `slots` elements a particle.
    let ahead_held = match inp.row_lengths {
        Some(summaries) => summaries.get(i + PREFETCH_AHEAD).map_or(0, |s| s.contacts_held as usize),
        None => PREFETCH_UNKNOWN_SLOTS,
    };
    if let Some(rows) = inp.contacts {
        prefetch(rows.as_ptr().wrapping_add((i + PREFETCH_AHEAD) * slots), ahead_held);
    }
    prefetch(out.contacts.as_ptr().wrapping_add(PREFETCH_AHEAD * slots), ahead_held + 1);
    let (held, wall_held) = row_lengths(inp, i, &out);
    prefetch(out.wall_contacts.as_ptr(), wall_held);
    let ContactScratch { walls, old_contacts, carried } = scratch;
    // Rows are packed from the front.
    let old = match inp.contacts {
        Some(rows) => &rows[i * slots..i * slots + held],
        None => {
            old_contacts.clear();
            old_contacts.extend_from_slice(&out.contacts[..held]);
            &old_contacts[..]
        }
    };
    let mut summary = ContactSummary::default();
    let mut force = Vec3A::ZERO;
    let mut torque = Vec3A::ZERO;

    // Particle-particle contacts from the neighbour list: touching pairs, and pairs a liquid
    // bridge still holds (the list covers the rupture distance too, see `world::build`).
    let mut used = 0usize;
    // Sum of the liquid shares of the bridges formed this step.
    let mut new_bridge_shares = 0.0f32;
    // All of it: a fixed-size clear is a few stores, a slice's a call to memset.
    *carried = [0; 32];
    for &j in inp.neighbours.of(i) {
        let j = j as usize;
        let pj = inp.position[j];
        // The full centres' difference: the f32 centres' (exact for neighbours, Sterbenz) plus the
        // residuals'.
        let d = (xyz(pj) - x) + (xyz(inp.position_residual[j]) - residual);
        let reach = radius + pj.w;
        let distance2 = d.length_squared();
        let touching = distance2 < reach * reach;
        // Most candidates are apart, and where no pair can bridge that settles it.
        if (!touching && !inp.can_bridge) || distance2 == 0.0 {
            continue;
        }
        let table = &inp.particle_table[material * params.num_materials as usize + inp.material[j] as usize];
        if !touching && table.bridge_law == BRIDGE_NONE {
            continue;
        }
        let partner = inp.id[j];
        let found_at = old.iter().position(|s| s.partner == partner);
        let found = found_at.map(|n| old[n]);
        if !touching && found.is_none() {
            continue;
        }
        let history = found.unwrap_or_default();
        let distance = distance2.sqrt();
        let normal = d / distance;
        let gap = distance - reach;
        // A bridge holds both shares: this side's from its history, the partner's from the
        // partner's row (both sides add the same two numbers, so they agree exactly). It has
        // no volume in the step it forms, while the shares are fixed.
        let bridge_volume = if found.is_some() && table.bridge_law != BRIDGE_NONE {
            let rows = inp.contacts.expect("rows are updated in place only where no pair has a bridge law");
            history.liquid_given + liquid_given_to(&rows[j * slots..(j + 1) * slots], inp.id[i])
        } else {
            0.0
        };
        if !touching && gap >= rupture_distance(bridge_volume, table.contact_angle) {
            continue;
        }
        let mass_j = inp.velocity[j].w;
        let omega_j = xyz(inp.angular_velocity[j]);
        let m_eff = mass * mass_j / (mass + mass_j);
        let r_eff = radius * pj.w / (radius + pj.w);
        let contact_velocity = (v - xyz(inp.velocity[j])) + (omega * radius + omega_j * pj.w).cross(normal);
        let mut result = ContactResult::default();
        if touching {
            let overlap = -gap;
            let rolling_inertia = || {
                let lever_i = sphere_inertia(mass, radius) + mass * radius * radius;
                let lever_j = sphere_inertia(mass_j, pj.w) + mass_j * pj.w * pj.w;
                lever_i * lever_j / (lever_i + lever_j)
            };
            let n = normal_force(table, overlap, contact_velocity.dot(normal), m_eff, r_eff);
            result = resolve_contact(
                table,
                normal,
                &n,
                contact_velocity,
                omega - omega_j,
                radius,
                m_eff,
                r_eff,
                rolling_inertia,
                n.force,
                0.0,
                Vec3A::from(history.tangential_spring),
                Vec3A::from(history.rolling_torque),
                dt,
                0.5,
                &mut summary.particle_damping,
                &mut summary.particle_sliding,
                &mut summary.elastic_energy,
            );
            let ratio = overlap / radius.min(pj.w);
            if ratio > summary.max_overlap_ratio {
                summary.max_overlap_ratio = ratio;
                summary.max_overlap_partner = partner;
            }
        }
        force += result.force;
        force += bridge_force(
            table,
            bridge_volume,
            gap,
            radius,
            pj.w,
            r_eff,
            normal,
            contact_velocity.dot(normal),
            dt,
            0.5,
            &mut summary.particle_damping,
        );
        torque += result.torque;
        if used < slots {
            // A new contact of a wet pair forms a bridge: its share of this particle's
            // liquid is fixed below, once every bridge formed this step is known; until then
            // it is stored negated, which marks the slot (a share is never zero).
            let forms = found.is_none() && table.bridge_law != BRIDGE_NONE;
            let share = if forms { bridge_share(radius, pj.w) } else { 0.0 };
            new_bridge_shares += share;
            out.contacts[used] = ContactSlot {
                tangential_spring: result.tangential_spring.into(),
                partner,
                rolling_torque: result.rolling_torque.into(),
                liquid_given: if forms { -share } else { history.liquid_given },
            };
            if let Some(n) = found_at {
                carried[n / 32] |= 1 << (n % 32);
            }
            used += 1;
        } else {
            summary.contact_overflow += 1;
        }
    }

    // Wall contacts (`select_wall_contacts`), skipped where no primitive is binned to the cell and
    // no wall contact is held.
    let (wall_primitives, wall_surfaces) = inp.walls.cell_entries(inp.home_cells[i]);
    let body = Body { x, residual, v, omega, radius, mass, material };
    let n_accepted = if wall_held > 0 || !wall_primitives.is_empty() {
        let old_row = &out.wall_contacts[..wall_held];
        let cell = (wall_primitives, wall_surfaces);
        select_wall_contacts(inp, &body, cell, old_row, walls, &mut new_bridge_shares, &mut summary)
    } else {
        0
    };
    // Every bridge formed this step takes its share of the free liquid, scaled down together when
    // they would take more than there is.
    let free_liquid = inp.angular_velocity[i].w;
    let liquid_scale = free_liquid / new_bridge_shares.max(1.0);
    let mut liquid = free_liquid;
    for slot in &mut out.contacts[..used] {
        if slot.liquid_given < 0.0 {
            slot.liquid_given *= -liquid_scale;
            liquid -= slot.liquid_given;
        }
    }
    let kept = if n_accepted > 0 {
        let row = &mut *out.wall_contacts;
        resolve_wall_contacts(
            inp,
            &body,
            n_accepted,
            liquid_scale,
            walls,
            row,
            &mut force,
            &mut torque,
            &mut liquid,
            &mut summary,
        )
    } else {
        0
    };
    // Bridges that ruptured (or whose partner is gone) give their liquid back.
    for (n, s) in old.iter().enumerate() {
        if s.liquid_given > 0.0 && carried[n / 32] & (1 << (n % 32)) == 0 {
            liquid += s.liquid_given;
        }
    }
    for (n, s) in walls.old[..wall_held].iter().enumerate() {
        if s.bridge_volume > 0.0 && !walls.taken[n] {
            liquid += s.bridge_volume;
        }
    }

    // Terminate the packed rows (a full row needs no terminator; the wall row's old terminator
    // still stands when it holds as many contacts as before).
    if used < slots {
        out.contacts[used].partner = EMPTY_SLOT;
    }
    if kept < wall_slots && kept != wall_held {
        out.wall_contacts[kept].primitive = EMPTY_SLOT;
    }
    summary.contacts_held = used as u32;
    summary.wall_contacts_held = kept as u32;
    *out.force = force.extend(liquid);
    *out.torque = torque.extend(0.0);
    *out.summary = summary;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::sizes::Rng;

    /// The two sweeps of a fold's pressing against the definition, Σ_i W_ki P_i with W_ki the
    /// product of the links on the path between k and i, on random forests of up to 12 contacts
    /// (chains, stars, several folds, contacts not kept, pressings clamped at 0).
    #[test]
    fn fold_pressing_sweeps_sum_every_contact_weighted_by_the_links_between() {
        let mut rng = Rng::new(7);
        for _ in 0..2000 {
            let n = 1 + (rng.next_u64() % 12) as usize;
            let mut normals = vec![WallNormal::default(); n];
            for (a, m) in normals.iter_mut().enumerate() {
                m.pressing = rng.range(-0.2, 1.0) as f32;
                (m.parent, m.link) = (a, 0.0);
                if a > 0 && rng.uniform() < 0.7 {
                    m.parent = (rng.next_u64() % a as u64) as usize;
                    m.link = [0.0, 1.0, rng.uniform() as f32][(rng.next_u64() % 3) as usize];
                }
            }
            // A contact not kept is nobody's parent and has none.
            let keep: Vec<bool> = (0..n)
                .map(|a| {
                    let has_children = normals.iter().enumerate().any(|(c, m)| c != a && m.parent == a);
                    normals[a].parent != a || has_children || rng.uniform() < 0.8
                })
                .collect();
            let own: Vec<f32> = (0..n).map(|a| if keep[a] { normals[a].pressing.max(0.0) } else { 0.0 }).collect();
            let mut sums = vec![0.0f32; n];
            sum_fold_subtrees(&mut normals, &keep, &mut sums);
            for a in (0..n).filter(|&a| keep[a] && normals[a].parent != a) {
                sums[a] = fold_pressing_below(sums[a], normals[a].link, sums[normals[a].parent]);
            }
            // The path weights from each contact's chain of ancestors.
            let chain = |mut a: usize| {
                let mut up = vec![(a, 1.0f64)];
                while normals[a].parent != a {
                    let w = up.last().unwrap().1 * normals[a].link as f64;
                    a = normals[a].parent;
                    up.push((a, w));
                }
                up
            };
            for k in (0..n).filter(|&k| keep[k]) {
                let from_k = chain(k);
                let expected: f64 = (0..n)
                    .filter(|&i| keep[i])
                    .filter_map(|i| {
                        let from_i = chain(i);
                        // The lowest common ancestor, if the two lie on one fold.
                        let (meet, wk) = from_k.iter().find(|(c, _)| from_i.iter().any(|(d, _)| d == c))?;
                        let wi = from_i.iter().find(|(d, _)| d == meet).unwrap().1;
                        Some(wk * wi * own[i] as f64)
                    })
                    .sum();
                assert!(
                    (sums[k] as f64 - expected).abs() <= 1e-5 * (1.0 + expected),
                    "contact {k} of {n}: {} against {expected}",
                    sums[k]
                );
            }
        }
    }
}
