// The contact pass of one particle, twin of `particle_contacts` in src/cpu/contacts.rs: gather every
// particle-particle contact from the 27 neighbouring cells (9 runs of 3 consecutive cells, the
// neighbours within reach listed first) and every wall contact, and write this particle's force,
// torque, contact history and summary. Each pair is computed from both sides with antisymmetric
// inputs, so no float atomics are needed.
// Needs contact_laws.wgsl, capillary.wgsl, wall_geometry.wgsl and grid_cells.wgsl.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(1) var<storage, read> position: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> velocity: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> angular_velocity: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> material: array<u32>;
@group(0) @binding(5) var<storage, read> id: array<u32>;
@group(0) @binding(6) var<storage, read> cell_offsets: array<u32>;
@group(0) @binding(7) var<storage, read> cell_items: array<u32>;
@group(0) @binding(8) var<storage, read> contacts_old: array<ContactSlot>;
@group(0) @binding(9) var<storage, read> wall_contacts_old: array<WallContactSlot>;
@group(0) @binding(10) var<storage, read_write> contacts_new: array<ContactSlot>;
@group(0) @binding(11) var<storage, read_write> wall_contacts_new: array<WallContactSlot>;
@group(0) @binding(12) var<storage, read_write> force_out: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read_write> torque_out: array<vec4<f32>>;
@group(0) @binding(14) var<storage, read_write> summaries: array<ContactSummary>;
// Particle-particle tables (num_materials²) followed by particle-wall tables (num_materials × num_wall_materials).
@group(0) @binding(15) var<storage, read> contact_tables: array<ContactParams>;
@group(0) @binding(16) var<storage, read> primitives: array<WallPrimitive>;
// Packed by `gpu::contact_pass::pack_wall_cells`: [cell offsets (cells + 1)..., primitives...,
// their cell surfaces (12 words each)...].
@group(0) @binding(17) var<storage, read> wall_cells: array<u32>;

// The CellSurface packed at `word` of `wall_cells`.
fn cell_surface(word: u32) -> CellSurface {
    let anchor = vec3<f32>(wall_word(word), wall_word(word + 1u), wall_word(word + 2u));
    let from_axis = vec3<f32>(wall_word(word + 4u), wall_word(word + 5u), wall_word(word + 6u));
    let edge_offsets = array<f32, 3>(wall_word(word + 9u), wall_word(word + 10u), wall_word(word + 11u));
    return CellSurface(anchor, wall_word(word + 3u), from_axis, wall_word(word + 7u), wall_word(word + 8u), edge_offsets);
}

fn wall_word(word: u32) -> f32 {
    return bitcast<f32>(wall_cells[word]);
}
// What the f32 centres cannot hold (integrate.wgsl `drift`): contacts are measured between the full centres.
@group(0) @binding(18) var<storage, read> position_residual: array<vec4<f32>>;

const MAX_WALL_CANDIDATES: u32 = 16u;

// Neighbours listed at a time for the contact laws. The neighbour scan only measures distances
// and lists the neighbours within reach; the laws then run over the list. A vector of lanes runs
// a loop's body while any lane is still in it (llvmpipe executes the whole body on every pass, a
// GPU's warp the longest lane's path), so the laws take as many passes as the most listed
// neighbours of a lane (touching ones, ~6 in a bed), not its most candidates (~60): on lavapipe
// 389 steps of a settling bed of 3,700 beads took 6.5 s instead of 14.8-16.2 s (validation.md).
// loop_budget.rs counts the passes with this size (`LISTED_NEIGHBOURS` there; tests/layout_mirror.rs).
const LISTED_NEIGHBOURS: u32 = 64u;

struct ContactResult {
    force: vec3<f32>,
    torque: vec3<f32>,
    tangential_spring: vec3<f32>,
    rolling_torque: vec3<f32>,
    damping_work: f32,
    sliding_work: f32,
    elastic_energy: f32,
}

// The tangential and rolling laws of one contact whose normal law gave `n`, with the friction
// of a fold's contacts shared (`fold_pressing`: theirs, weighted; the CPU's resolve_contact).
fn resolve_contact(p: ContactParams, normal: vec3<f32>, n: NormalContact, contact_velocity: vec3<f32>,
                   relative_angular_velocity: vec3<f32>, radius: f32, m_eff: f32, r_eff: f32, rolling_inertia: f32,
                   pressing: f32, fold_pressing: f32, spring: vec3<f32>, spring_torque: vec3<f32>, dt: f32,
                   work_share: f32) -> ContactResult {
    let tangential_velocity = contact_velocity - normal * dot(contact_velocity, normal);
    var together = pressing;
    var share = 1.0;
    if fold_pressing > 0.0 {
        together = pressing + fold_pressing;
        share = pressing / together;
    }
    let t = tangential_force(p, spring, normal, tangential_velocity, together, n.stiffness, m_eff, dt);
    let r = rolling_torque(p, spring_torque, normal, relative_angular_velocity, together, n.stiffness, r_eff,
                           rolling_inertia, dt);
    let friction = t.force * share;
    return ContactResult(
        friction - normal * n.force,
        cross(normal * radius, friction) + r.torque * share,
        t.spring,
        r.spring_torque,
        work_share * (n.damping_power * dt + share * t.damping_work + share * r.damping_work),
        work_share * (share * t.sliding_work + share * r.plastic_work),
        work_share * (n.elastic_energy + share * t.elastic_energy + share * r.elastic_energy),
    );
}

// Floor of the gap in the viscous bridge force, a fraction of R* (cpu::contacts::VISCOUS_MIN_SEPARATION).
const VISCOUS_MIN_SEPARATION: f32 = 0.01;

struct BridgeResult {
    force: vec3<f32>,
    damping_work: f32,
}

// Capillary attraction along the centre line plus the viscous force opposing the approach.
fn bridge_force(p: ContactParams, volume: f32, gap: f32, radius: f32, partner_radius: f32, r_eff: f32,
                normal: vec3<f32>, approach_speed: f32, dt: f32, work_share: f32) -> BridgeResult {
    if volume <= 0.0 {
        return BridgeResult(vec3<f32>(0.0), 0.0);
    }
    let capillary = capillary_force(p, volume, gap, radius, partner_radius);
    var viscous = 0.0;
    var work = 0.0;
    if p.liquid_viscosity > 0.0 {
        let floor = VISCOUS_MIN_SEPARATION * r_eff;
        viscous = viscous_bridge_force(volume, gap, radius, partner_radius, p.liquid_viscosity, approach_speed, floor);
        work = work_share * viscous * approach_speed * dt;
    }
    return BridgeResult(normal * (capillary - viscous), work);
}

// The liquid share a bridge gave, from the partner's history row (0 if it could not store the contact).
fn partner_liquid_given(j: u32, id_i: u32) -> f32 {
    let row = j * params.contact_slots;
    for (var s = 0u; s < params.contact_slots; s += 1u) {
        let slot = contacts_old[row + s];
        if slot.partner == EMPTY_SLOT {
            break;
        }
        if slot.partner == id_i {
            return slot.liquid_given;
        }
    }
    return 0.0;
}

fn wall_velocity(prim: WallPrimitive, q: vec3<f32>) -> vec3<f32> {
    return prim.surface_velocity + cross(prim.angular_velocity, q - prim.a);
}

struct Touch {
    offset: vec3<f32>,
    feature: u32,
    // A triangle's edge where `feature` is an edge (0 otherwise).
    edge: u32,
    found: bool,
}

// The closest point of a primitive to the full centre (x plus residual) when it lies within `radius`
// (the sphere, or a bridge's reach): its offset from the centre, solved with the centre as origin;
// a face, plane, edge, curved surface, rim or end disc from its surface about the cell (the CPU's
// touching_point).
fn touching_point(prim: WallPrimitive, surface: CellSurface, x: vec3<f32>, residual: vec3<f32>, radius: f32) -> Touch {
    let a = (prim.a - x) - residual;
    let b = (prim.b - x) - residual;
    var offset: vec3<f32>;
    var feature = FEATURE_FACE;
    var edge = 0u;
    let origin = vec3<f32>(0.0);
    if prim.kind == PRIMITIVE_TRIANGLE {
        let cp = closest_point_on_triangle(origin, a, b, (prim.c - x) - residual);
        offset = cp.point;
        feature = cp.feature;
        if feature == FEATURE_FACE {
            offset = prim.normal * -distance_from_plane(prim.normal, surface, x, residual);
        } else if feature == FEATURE_EDGE {
            edge = cp.edge;
            let outwards = edge_normal(prim, cp.edge);
            let outside = distance_from_edge(outwards, cp.edge, surface, x, residual);
            offset = prim.normal * -distance_from_plane(prim.normal, surface, x, residual) - outwards * outside;
        }
    } else if prim.kind == PRIMITIVE_PLANE {
        let distance = distance_from_plane(prim.normal, surface, x, residual);
        if distance <= 0.0 {
            return Touch(vec3<f32>(0.0), 0u, 0u, false);
        }
        offset = prim.normal * -distance;
    } else {
        let cp = closest_point_on_cylinder(origin, a, b, prim.c.x, prim.c.y > 0.5);
        if !cp.found {
            return Touch(vec3<f32>(0.0), 0u, 0u, false);
        }
        feature = cp.feature;
        // The CPU's touching_point says why: to the curved surface, the rim, or the disc alone.
        if feature == FEATURE_DISC {
            offset = prim.normal * -offset_from_end(prim.normal, surface, x, residual);
        } else {
            let axis_offset = offset_from_axis(prim.normal, prim.c.x, surface, x, residual);
            offset = axis_offset.outwards * -axis_offset.gap;
            if feature != FEATURE_FACE && feature != FEATURE_INNER_FACE {
                offset = offset + prim.normal * -offset_from_end(prim.normal, surface, x, residual);
            }
        }
    }
    return Touch(offset, feature, edge, dot(offset, offset) < radius * radius);
}

// Whether `point` (an offset from the full centre) lies in the solid of `prim` (the CPU's
// cpu::contacts::lies_in_solid).
fn lies_in_solid(prim: WallPrimitive, x: vec3<f32>, residual: vec3<f32>, point: vec3<f32>, radius: f32) -> bool {
    let a = (prim.a - x) - residual;
    var distance: f32;
    if prim.kind == PRIMITIVE_TRIANGLE {
        let gap = closest_point_on_triangle(point, a, (prim.b - x) - residual, (prim.c - x) - residual).point - point;
        distance = sqrt(dot(gap, gap));
    } else if prim.kind == PRIMITIVE_PLANE {
        distance = max(dot(point - a, prim.b), 0.0);
    } else {
        distance = distance_to_cylinder_solid(point, a, (prim.b - x) - residual, prim.c.x, prim.c.y > 0.5);
    }
    return distance <= same_point_tolerance(x + point, radius);
}

// Whether old wall slot `history` (EMPTY_SLOT: none) of the row at `wall_row` holds a bridge.
fn holds_wall_bridge(wall_row: u32, history: u32) -> bool {
    return history != EMPTY_SLOT && wall_contacts_old[wall_row + history].bridge_volume > 0.0;
}

// Mirrors `cpu::contacts::wall_contact_radius`: R* = r sqrt(R_c / (R_c ± r cos φ)).
fn wall_contact_radius(prim: WallPrimitive, feature: u32, radius: f32, offset: vec3<f32>) -> f32 {
    if prim.kind != PRIMITIVE_CYLINDER || feature == FEATURE_DISC {
        return radius;
    }
    let cylinder = prim.c.x;
    var radial_share = 1.0;
    if feature == FEATURE_EDGE || feature == FEATURE_INNER_EDGE {
        let axis = normalize(prim.b - prim.a);
        radial_share = length(offset - axis * dot(offset, axis)) / length(offset);
    }
    var curvature = radial_share;
    if feature == FEATURE_INNER_FACE || feature == FEATURE_INNER_EDGE {
        curvature = -radial_share;
    }
    return radius * sqrt(cylinder / (cylinder + curvature * radius));
}

// The normal part of a kept wall contact (the CPU's WallNormal; `law` and `pressing` zero apart,
// `wedge_law` zero without a wedge).
struct WallNormal {
    normal: vec3<f32>,
    gap: f32,
    contact_velocity: vec3<f32>,
    r_eff: f32,
    law: NormalContact,
    wedge_gradient: vec3<f32>,
    wedge_law: NormalContact,
    pressing: f32,
    parent: u32,
    link: f32,
}

// How much of one contact a wall contact `depth` deep and the nearer contact it shares a wedge
// `wedge_depth` deep with are, for their shared friction (the CPU's fold_link says why).
fn fold_link(wedge_depth: f32, depth: f32) -> f32 {
    if depth > 0.0 {
        return clamp(wedge_depth / depth, 0.0, 1.0);
    }
    return 0.0;
}

// A contact's fold pressing from its subtree's sum, its link and its parent's fold pressing (the
// CPU's fold_pressing_below).
fn fold_pressing_below(subtree: f32, link: f32, parent_fold_pressing: f32) -> f32 {
    return subtree + link * (parent_fold_pressing - link * subtree);
}

// The part of a wedge's normal force taken from the pressing of the farther of the two contacts
// sharing it; the nearer loses the rest (the CPU's wedge_part says why).
fn wedge_part(farther: f32, nearer: f32, wedge: f32) -> f32 {
    let own_farther = max(farther - wedge, 0.0);
    let own_nearer = max(nearer - wedge, 0.0);
    let unshared = own_farther + own_nearer;
    if unshared > 0.0 {
        return own_nearer / unshared;
    }
    return 0.5;
}

struct WallCandidate {
    distance2: f32,
    feature: u32,
    edge: u32,
    primitive: u32,
    // The contact point (world), and its offset from the full centre.
    point: vec3<f32>,
    offset: vec3<f32>,
}

// Nearest first, faces before edges before vertices, then by primitive.
fn precedes(a: WallCandidate, b: WallCandidate) -> bool {
    if a.distance2 != b.distance2 {
        return a.distance2 < b.distance2;
    }
    if a.feature != b.feature {
        return a.feature < b.feature;
    }
    return a.primitive < b.primitive;
}

fn linear_index(c: vec3<i32>) -> u32 {
    return u32(c.x) + params.grid_dims.x * (u32(c.y) + params.grid_dims.y * u32(c.z));
}

// The home cell, exactly as the binning put the particle there (grid_cells.wgsl).
fn cell_coords(p: vec3<f32>) -> vec3<i32> {
    let d = p - params.grid_origin;
    let s = params.cell_size;
    let dims = params.grid_dims;
    return vec3<i32>(vec3<u32>(cell_coord(d.x, s, dims.x), cell_coord(d.y, s, dims.y), cell_coord(d.z, s, dims.z)));
}

@compute @workgroup_size(64)
fn particle_contacts(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = thread_index(gid, groups);
    if i >= params.num_particles {
        return;
    }
    let slots = params.contact_slots;
    let wall_slots = params.wall_slots;
    let row = i * slots;
    let wall_row = i * wall_slots;
    if position[i].w <= 0.0 {
        // Left the domain (see integrate.wgsl): no contacts until the host removes it.
        contacts_new[row].partner = EMPTY_SLOT;
        wall_contacts_new[wall_row].primitive = EMPTY_SLOT;
        force_out[i] = vec4<f32>(0.0);
        torque_out[i] = vec4<f32>(0.0);
        summaries[i] = ContactSummary(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0u, 0u, 0u, 0u, 0u, 0u);
        return;
    }
    let dt = params.dt;
    let x = position[i].xyz;
    let residual = position_residual[i].xyz;
    let radius = position[i].w;
    let v = velocity[i].xyz;
    let mass = velocity[i].w;
    let omega = angular_velocity[i].xyz;
    let mat = material[i];
    // Occupied lengths of the packed history rows (they end at the first empty slot).
    var old_count = 0u;
    while old_count < slots && contacts_old[row + old_count].partner != EMPTY_SLOT {
        old_count += 1u;
    }
    var old_wall_count = 0u;
    while old_wall_count < wall_slots && wall_contacts_old[wall_row + old_wall_count].primitive != EMPTY_SLOT {
        old_wall_count += 1u;
    }
    var summary = ContactSummary(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0u, 0u, 0u, 0u, 0u, 0u);
    var force = vec3<f32>(0.0);
    var torque = vec3<f32>(0.0);

    var used = 0u;
    // Sum of the liquid shares of the bridges formed this step.
    var new_bridge_shares = 0.0;
    // Old history slots carried into the new row, one bit each (contact_slots ≤ 1024).
    var carried: array<u32, 32>;
    let home = cell_coords(x);
    let dims = vec3<i32>(params.grid_dims);
    let x_lo = max(home.x - 1, 0);
    let x_hi = min(home.x + 1, dims.x - 1);
    let y_lo = max(home.y - 1, 0);
    let z_lo = max(home.z - 1, 0);
    let rows_y = u32(min(home.y + 1, dims.y - 1) - y_lo + 1);
    let rows = rows_y * u32(min(home.z + 1, dims.z - 1) - z_lo + 1);
    // The neighbour cells are scanned in runs of 3 consecutive cells (x), rows (y) inside layers
    // (z); the scan stops when `listed` is full and resumes after the contacts of what it listed.
    var next_row = 0u;
    var k = 0u;
    var k_end = 0u;
    var listed: array<u32, LISTED_NEIGHBOURS>;
    loop {
        // The next neighbours that touch or that a bridge may hold, in the scan's order: the
        // contact laws below run once per listed neighbour, not per candidate (see
        // LISTED_NEIGHBOURS).
        var n_listed = 0u;
        loop {
            if k == k_end {
                if next_row == rows {
                    break;
                }
                let y = y_lo + i32(next_row % rows_y);
                let z = z_lo + i32(next_row / rows_y);
                k = cell_offsets[linear_index(vec3<i32>(x_lo, y, z))];
                k_end = cell_offsets[linear_index(vec3<i32>(x_hi, y, z)) + 1u];
                next_row += 1u;
                continue;
            }
            if n_listed == LISTED_NEIGHBOURS {
                break;
            }
            let j = cell_items[k];
            k += 1u;
            let pj = position[j];
            if j == i || pj.w <= 0.0 {
                continue;
            }
            // From the f32 centres: `listing_reach` covers what the residuals can add, and
            // leaving out their loads made the bed's pass 15 % faster on lavapipe.
            let d = pj.xyz - x;
            let listing = radius + pj.w + params.listing_reach;
            if dot(d, d) < listing * listing {
                listed[n_listed] = j;
                n_listed += 1u;
            }
        }
        for (var c = 0u; c < n_listed; c += 1u) {
            let j = listed[c];
            let pj = position[j];
            let d = (pj.xyz - x) + (position_residual[j].xyz - residual);
            let reach = radius + pj.w;
            let distance2 = dot(d, d);
            let table = contact_tables[mat * params.num_materials + material[j]];
            let touching = distance2 < reach * reach;
            if (!touching && table.bridge_law == BRIDGE_NONE) || distance2 == 0.0 {
                continue;
            }
            let partner = id[j];
            var history = ContactSlot(vec3<f32>(0.0), EMPTY_SLOT, vec3<f32>(0.0), 0.0);
            var has_history = false;
            var found_at = 0u;
            for (var s = 0u; s < old_count; s += 1u) {
                if contacts_old[row + s].partner == partner {
                    history = contacts_old[row + s];
                    has_history = true;
                    found_at = s;
                    break;
                }
            }
            if !touching && !has_history {
                continue;
            }
            let distance = sqrt(distance2);
            let normal = d / distance;
            let gap = distance - reach;
            // Both shares: this side's and the partner's (none in the step the bridge forms).
            var bridge_volume = 0.0;
            if has_history && table.bridge_law != BRIDGE_NONE {
                bridge_volume = history.liquid_given + partner_liquid_given(j, id[i]);
            }
            if !touching && gap >= rupture_distance(bridge_volume, table.contact_angle) {
                continue;
            }
            let mass_j = velocity[j].w;
            let omega_j = angular_velocity[j].xyz;
            let m_eff = mass * mass_j / (mass + mass_j);
            let r_eff = radius * pj.w / (radius + pj.w);
            let contact_velocity = (v - velocity[j].xyz) + cross(omega * radius + omega_j * pj.w, normal);
            var r = ContactResult();
            if touching {
                let overlap = -gap;
                let lever_i = 0.4 * mass * radius * radius + mass * radius * radius;
                let lever_j = 0.4 * mass_j * pj.w * pj.w + mass_j * pj.w * pj.w;
                let rolling_inertia = lever_i * lever_j / (lever_i + lever_j);
                let n = normal_force(table, overlap, dot(contact_velocity, normal), m_eff, r_eff);
                r = resolve_contact(table, normal, n, contact_velocity, omega - omega_j, radius, m_eff, r_eff,
                                    rolling_inertia, n.force, 0.0, history.tangential_spring,
                                    history.rolling_torque, dt, 0.5);
                summary.particle_damping += r.damping_work;
                summary.particle_sliding += r.sliding_work;
                summary.elastic_energy += r.elastic_energy;
                let ratio = overlap / min(radius, pj.w);
                if ratio > summary.max_overlap_ratio {
                    summary.max_overlap_ratio = ratio;
                    summary.max_overlap_partner = partner;
                }
            }
            force += r.force;
            let bridge = bridge_force(table, bridge_volume, gap, radius, pj.w, r_eff, normal,
                                      dot(contact_velocity, normal), dt, 0.5);
            summary.particle_damping += bridge.damping_work;
            force += bridge.force;
            torque += r.torque;
            if used < slots {
                // A new contact of a wet pair forms a bridge; its share is scaled below and
                // stored negated until then.
                let forms = !has_history && table.bridge_law != BRIDGE_NONE;
                var share = 0.0;
                var given = history.liquid_given;
                if forms {
                    share = bridge_share(radius, pj.w);
                    given = -share;
                }
                new_bridge_shares += share;
                contacts_new[row + used] = ContactSlot(r.tangential_spring, partner, r.rolling_torque, given);
                if has_history {
                    carried[found_at / 32u] |= 1u << (found_at % 32u);
                }
                used += 1u;
            } else {
                summary.contact_overflow += 1u;
            }
        }
        if n_listed < LISTED_NEIGHBOURS {
            break;
        }
    }

    // Wall contacts: the primitives binned to this cell, within the sphere or a bridge's reach of
    // it; keep the nearest.
    let wall_tables = params.num_materials * params.num_materials + mat * params.num_wall_materials;
    var bridge_reach = 0.0;
    for (var n = 0u; n < old_wall_count; n += 1u) {
        let old_slot = wall_contacts_old[wall_row + n];
        if old_slot.bridge_volume > 0.0 {
            let theta = contact_tables[wall_tables + primitives[old_slot.primitive].material].contact_angle;
            bridge_reach = max(bridge_reach, rupture_distance(old_slot.bridge_volume, theta));
        }
    }
    var candidates: array<WallCandidate, 16>;
    var found = 0u;
    let home_cell = linear_index(home);
    let num_cells = params.grid_dims.x * params.grid_dims.y * params.grid_dims.z;
    let items_base = num_cells + 1u;
    let surfaces_base = items_base + wall_cells[num_cells];
    let first_here = wall_cells[home_cell];
    let n_here = wall_cells[home_cell + 1u] - first_here;
    for (var q = 0u; q < n_here; q += 1u) {
        let p = wall_cells[items_base + first_here + q];
        let touch = touching_point(primitives[p], cell_surface(surfaces_base + SURFACE_WORDS * (first_here + q)), x, residual, radius + bridge_reach);
        if !touch.found {
            continue;
        }
        let cand = WallCandidate(dot(touch.offset, touch.offset), touch.feature, touch.edge, p, x + touch.offset, touch.offset);
        if found == MAX_WALL_CANDIDATES {
            summary.wall_overflow += 1u;
            if !precedes(cand, candidates[found - 1u]) {
                continue;
            }
            found -= 1u;
        }
        var k = found;
        while k > 0u && precedes(cand, candidates[k - 1u]) {
            candidates[k] = candidates[k - 1u];
            k -= 1u;
        }
        candidates[k] = cand;
        found += 1u;
    }
    var accepted: array<u32, 16>;
    var n_accepted = 0u;
    for (var k = 0u; k < found; k += 1u) {
        let cand = candidates[k];
        var duplicate = false;
        let prim = primitives[cand.primitive];
        if prim.kind == PRIMITIVE_TRIANGLE {
            // On another candidate's triangle, the point is no contact of its own
            // (physics::wall_geometry::lies_on_other_contact); else the accepted contacts' rules.
            let contact = TriangleContact(cand.point, cand.offset, cand.feature, prim.a, prim.b, prim.c);
            for (var j = 0u; j < found; j += 1u) {
                let other_cand = candidates[j];
                let other = primitives[other_cand.primitive];
                if j != k && other.kind == PRIMITIVE_TRIANGLE && lies_on_other_contact(
                        contact, TriangleContact(other_cand.point, other_cand.offset, other_cand.feature, other.a, other.b,
                                         other.c),
                        j < k, radius) {
                    duplicate = true;
                    break;
                }
            }
            for (var a = 0u; a < n_accepted && !duplicate; a += 1u) {
                let other_cand = candidates[accepted[a]];
                let other = primitives[other_cand.primitive];
                if other.kind == PRIMITIVE_TRIANGLE && is_duplicate_contact(
                        contact, TriangleContact(other_cand.point, other_cand.offset, other_cand.feature, other.a, other.b,
                                         other.c),
                        radius) {
                    duplicate = true;
                    break;
                }
            }
        }
        if duplicate {
            continue;
        }
        if n_accepted == wall_slots {
            summary.wall_overflow += 1u;
            continue;
        }
        accepted[n_accepted] = k;
        n_accepted += 1u;
    }
    // History: the same primitive, else an ended contact of the same wall.
    var history_of: array<u32, 16>;
    var taken: array<bool, 16>;
    for (var a = 0u; a < n_accepted; a += 1u) {
        history_of[a] = EMPTY_SLOT;
        for (var n = 0u; n < old_wall_count; n += 1u) {
            if wall_contacts_old[wall_row + n].primitive == candidates[accepted[a]].primitive {
                history_of[a] = n;
                taken[n] = true;
                break;
            }
        }
    }
    for (var a = 0u; a < n_accepted; a += 1u) {
        if history_of[a] != EMPTY_SLOT {
            continue;
        }
        let wall = primitives[candidates[accepted[a]].primitive].wall;
        for (var n = 0u; n < old_wall_count; n += 1u) {
            let old_primitive = wall_contacts_old[wall_row + n].primitive;
            if taken[n] || primitives[old_primitive].wall != wall {
                continue;
            }
            var still_accepted = false;
            for (var b = 0u; b < n_accepted; b += 1u) {
                if candidates[accepted[b]].primitive == old_primitive {
                    still_accepted = true;
                }
            }
            if !still_accepted {
                history_of[a] = n;
                taken[n] = true;
                break;
            }
        }
    }
    // A candidate beyond the sphere stays only while its bridge holds; a new touching contact of a
    // wet pair forms a bridge, unless it shares overlap with a nearer contact that holds one (the
    // CPU's select_wall_contacts says why).
    var keep: array<bool, 16>;
    var forms: array<bool, 16>;
    var bridge_from: array<u32, 16>;
    var defers_bridge: array<bool, 16>;
    var wedges: array<WedgePoint, 16>;
    // The nearer contact each wedge is shared with, by index into `accepted`.
    var wedge_with_of: array<u32, 16>;
    for (var a = 0u; a < n_accepted; a += 1u) {
        let cand = candidates[accepted[a]];
        let prim = primitives[cand.primitive];
        let table = contact_tables[wall_tables + prim.material];
        let gap = sqrt(cand.distance2) - radius;
        keep[a] = false;
        forms[a] = false;
        bridge_from[a] = EMPTY_SLOT;
        defers_bridge[a] = false;
        wedges[a] = WedgePoint(vec3<f32>(0.0), vec2<f32>(0.0), false);
        if gap < 0.0 {
            keep[a] = true;
            // The deepest wedge this contact shares with a nearer one (the CPU's
            // deepest_shared_wedge): where its point lies in both contacts' walls, as far as the
            // sphere reaches them, in one of each wall's primitives among the candidates,
            // duplicates too.
            var wedge = WedgePoint(vec3<f32>(0.0), vec2<f32>(0.0), false);
            var wedge_with = 0u;
            for (var b = 0u; b < a; b += 1u) {
                let nearer = candidates[accepted[b]];
                let point = shared_wedge_point(nearer.offset, cand.offset, radius);
                if !point.found || (wedge.found && dot(point.point, point.point) >= dot(wedge.point, wedge.point)) {
                    continue;
                }
                let nearer_wall = primitives[nearer.primitive].wall;
                var in_this = false;
                var in_nearer = false;
                for (var q = 0u; q < found; q += 1u) {
                    let other = primitives[candidates[q].primitive];
                    if (other.wall == prim.wall && !in_this) || (other.wall == nearer_wall && !in_nearer) {
                        let inside = lies_in_solid(other, x, residual, point.point, radius);
                        in_this = in_this || (inside && other.wall == prim.wall);
                        in_nearer = in_nearer || (inside && other.wall == nearer_wall);
                    }
                }
                if in_this && in_nearer {
                    wedge = point;
                    wedge_with = b;
                }
            }
            wedges[a] = wedge;
            wedge_with_of[a] = wedge_with;
            defers_bridge[a] = wedge.found && (forms[wedge_with] || holds_wall_bridge(wall_row, history_of[wedge_with]));
            forms[a] = history_of[a] == EMPTY_SLOT && table.bridge_law != BRIDGE_NONE && !defers_bridge[a];
            if forms[a] {
                new_bridge_shares += bridge_share(radius, 0.0);
            }
        } else if history_of[a] != EMPTY_SLOT {
            let volume = wall_contacts_old[wall_row + history_of[a]].bridge_volume;
            keep[a] = volume > 0.0 && gap < rupture_distance(volume, table.contact_angle);
        }
        if !keep[a] && history_of[a] != EMPTY_SLOT {
            taken[history_of[a]] = false;
        }
    }
    // A bridge whose contact ended or touches no longer passes to a touching contact of the same
    // wall whose meniscus was another's and defers to none now.
    for (var n = 0u; n < old_wall_count; n += 1u) {
        let ended = wall_contacts_old[wall_row + n];
        if ended.bridge_volume <= 0.0 {
            continue;
        }
        var holder = EMPTY_SLOT;
        for (var a = 0u; a < n_accepted; a += 1u) {
            if keep[a] && history_of[a] == n {
                holder = a;
                break;
            }
        }
        if holder != EMPTY_SLOT && candidates[accepted[holder]].distance2 < radius * radius {
            continue;
        }
        for (var a = 0u; a < n_accepted; a += 1u) {
            let cand = candidates[accepted[a]];
            if keep[a] && history_of[a] != EMPTY_SLOT
                    && (wall_contacts_old[wall_row + history_of[a]].flags & WALL_SHARES_BRIDGE) != 0u
                    && !defers_bridge[a] && !holds_wall_bridge(wall_row, history_of[a]) && bridge_from[a] == EMPTY_SLOT
                    && cand.distance2 < radius * radius
                    && primitives[cand.primitive].wall == primitives[ended.primitive].wall {
                bridge_from[a] = n;
                taken[n] = true;
                if holder != EMPTY_SLOT {
                    keep[holder] = false;
                }
                break;
            }
        }
    }
    // Every bridge formed this step takes its share of the free liquid, scaled down together when
    // they would take more than there is.
    let free_liquid = angular_velocity[i].w;
    let liquid_scale = free_liquid / max(new_bridge_shares, 1.0);
    var liquid = free_liquid;
    for (var s = 0u; s < used; s += 1u) {
        if contacts_new[row + s].liquid_given < 0.0 {
            let given = contacts_new[row + s].liquid_given * -liquid_scale;
            contacts_new[row + s].liquid_given = given;
            liquid -= given;
        }
    }
    // First each kept contact's normal law and the wedge it gives back, then friction shared by
    // the contacts of one fold (the CPU's resolve_wall_contacts says why).
    var normals: array<WallNormal, 16>;
    var fold_pressing: array<f32, 16>;
    for (var a = 0u; a < n_accepted; a += 1u) {
        fold_pressing[a] = 0.0;
        if !keep[a] {
            continue;
        }
        let cand = candidates[accepted[a]];
        let prim = primitives[cand.primitive];
        let table = contact_tables[wall_tables + prim.material];
        let distance = sqrt(cand.distance2);
        let normal = cand.offset / distance;
        let gap = distance - radius;
        let surface = wall_velocity(prim, cand.point);
        let contact_velocity = v + cross(omega * radius, normal) - surface;
        let r_eff = wall_contact_radius(prim, cand.feature, radius, cand.offset);
        var m = WallNormal(normal, gap, contact_velocity, r_eff, NormalContact(0.0, 0.0, 0.0, 0.0), vec3<f32>(0.0),
                           NormalContact(0.0, 0.0, 0.0, 0.0), 0.0, a, 0.0);
        if gap < 0.0 {
            m.law = normal_force(table, -gap, dot(contact_velocity, normal), mass, r_eff);
            var farther_part = 0.0;
            let wedge = wedges[a];
            if wedge.found {
                let depth = sqrt(dot(wedge.point, wedge.point));
                let nearer = candidates[accepted[wedge_with_of[a]]];
                let nearer_turning = normal_turning(primitives[nearer.primitive], nearer.feature, nearer.edge, nearer.point,
                                                    nearer.offset);
                let turning = normal_turning(prim, cand.feature, cand.edge, cand.point, cand.offset);
                m.wedge_gradient = wedge_direction(wedge, nearer.offset, nearer_turning, cand.offset, turning);
                m.wedge_law = normal_force(table, radius - depth, dot(v - surface, m.wedge_gradient), mass, r_eff);
                m.parent = wedge_with_of[a];
                m.link = fold_link(radius - depth, -gap);
                farther_part = wedge_part(m.law.force, normals[m.parent].law.force, m.wedge_law.force);
                normals[m.parent].pressing -= (1.0 - farther_part) * m.wedge_law.force;
            }
            m.pressing = m.law.force - farther_part * m.wedge_law.force;
        }
        normals[a] = m;
    }
    // Each contact's fold pressing: the sums over each subtree, farther contacts first, then from
    // the nearest contact down (the CPU's sum_fold_subtrees and fold_pressing_below).
    for (var k = n_accepted; k > 0u; k -= 1u) {
        let a = k - 1u;
        if !keep[a] {
            continue;
        }
        normals[a].pressing = max(normals[a].pressing, 0.0);
        fold_pressing[a] += normals[a].pressing;
        if normals[a].parent != a {
            fold_pressing[normals[a].parent] += normals[a].link * fold_pressing[a];
        }
    }
    var kept = 0u;
    for (var a = 0u; a < n_accepted; a += 1u) {
        if !keep[a] {
            continue;
        }
        let cand = candidates[accepted[a]];
        let prim = primitives[cand.primitive];
        let table = contact_tables[wall_tables + prim.material];
        let m = normals[a];
        if m.parent != a {
            fold_pressing[a] = fold_pressing_below(fold_pressing[a], m.link, fold_pressing[m.parent]);
        }
        var history = WallContactSlot(vec3<f32>(0.0), EMPTY_SLOT, vec3<f32>(0.0), 0.0, vec3<f32>(0.0), 0u,
                                      vec3<f32>(0.0), FEATURE_FACE);
        if history_of[a] != EMPTY_SLOT {
            history = wall_contacts_old[wall_row + history_of[a]];
        }
        // A contact that begins inside a nearer one's wedge continues that one's springs.
        var springs = history;
        let wedge = wedges[a];
        if wedge.found && history_of[a] == EMPTY_SLOT && history_of[wedge_with_of[a]] != EMPTY_SLOT {
            springs = wall_contacts_old[wall_row + history_of[wedge_with_of[a]]];
        }
        var bridge_volume = history.bridge_volume;
        if forms[a] {
            bridge_volume = bridge_share(radius, 0.0) * liquid_scale;
            liquid -= bridge_volume;
        } else if bridge_from[a] != EMPTY_SLOT {
            bridge_volume = wall_contacts_old[wall_row + bridge_from[a]].bridge_volume;
        }
        let touching = m.gap < 0.0;
        var r = ContactResult();
        var wedge_force = vec3<f32>(0.0);
        if wedge.found {
            wedge_force = m.wedge_gradient * m.wedge_law.force;
            summary.wall_damping -= m.wedge_law.damping_power * dt;
            summary.elastic_energy -= m.wedge_law.elastic_energy;
        }
        if touching {
            let rolling_inertia = 0.4 * mass * radius * radius + mass * radius * radius;
            r = resolve_contact(table, m.normal, m.law, m.contact_velocity, omega - prim.angular_velocity, radius,
                                mass, m.r_eff, rolling_inertia, m.pressing, fold_pressing[a] - m.pressing,
                                springs.tangential_spring, springs.rolling_torque, dt, 1.0);
            summary.wall_damping += r.damping_work;
            summary.wall_sliding += r.sliding_work;
            summary.elastic_energy += r.elastic_energy;
            let ratio = -m.gap / radius;
            if ratio > summary.max_overlap_ratio {
                summary.max_overlap_ratio = ratio;
                summary.max_overlap_partner = WALL_PARTNER | cand.primitive;
            }
        }
        let bridge = bridge_force(table, bridge_volume, m.gap, radius, 0.0, m.r_eff, m.normal,
                                  dot(m.contact_velocity, m.normal), dt, 1.0);
        summary.wall_damping += bridge.damping_work;
        let total = (r.force + wedge_force) + bridge.force;
        force += total;
        torque += r.torque;
        // An impact: touching now, and not touching (or not in contact at all) before; a contact
        // that begins inside a nearer one's wedge continues that one.
        let was_touching = wedge.found || (history_of[a] != EMPTY_SLOT && (history.flags & WALL_TOUCHING) != 0u);
        var flags = 0u;
        if touching {
            // Its meniscus is elsewhere while it defers to a nearer contact, and stays there once
            // the two have changed places.
            let meniscus_elsewhere = table.bridge_law != BRIDGE_NONE && bridge_volume <= 0.0
                && (defers_bridge[a] || (history.flags & WALL_SHARES_BRIDGE) != 0u);
            flags = WALL_TOUCHING | select(WALL_NEW_CONTACT, 0u, was_touching)
                | select(0u, WALL_SHARES_BRIDGE, meniscus_elsewhere);
            summary.new_wall_contacts += select(1u, 0u, was_touching);
        }
        wall_contacts_new[wall_row + kept] = WallContactSlot(r.tangential_spring, cand.primitive, r.rolling_torque,
                                                             bridge_volume, total, flags, cand.point, cand.feature);
        kept += 1u;
    }
    // Bridges that ruptured (or whose partner is gone) give their liquid back.
    for (var n = 0u; n < old_count; n += 1u) {
        let old_slot = contacts_old[row + n];
        if old_slot.liquid_given > 0.0 && (carried[n / 32u] & (1u << (n % 32u))) == 0u {
            liquid += old_slot.liquid_given;
        }
    }
    for (var n = 0u; n < old_wall_count; n += 1u) {
        let old_slot = wall_contacts_old[wall_row + n];
        if old_slot.bridge_volume > 0.0 && !taken[n] {
            liquid += old_slot.bridge_volume;
        }
    }
    if used < slots {
        contacts_new[row + used].partner = EMPTY_SLOT;
    }
    if kept < wall_slots {
        wall_contacts_new[wall_row + kept].primitive = EMPTY_SLOT;
    }
    summary.contacts_held = used;
    summary.wall_contacts_held = kept;
    force_out[i] = vec4<f32>(force, liquid);
    torque_out[i] = vec4<f32>(torque, 0.0);
    summaries[i] = summary;
}
