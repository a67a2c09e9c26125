//! Per-particle state as structure of arrays (each field one GPU buffer), plus its contact history.

use crate::layout::{ContactSlot, EMPTY_SLOT, WallContactSlot};
use glam::{Vec3, Vec4};

/// Moment of inertia of a solid sphere, I = 2/5 m r².
pub fn sphere_inertia(mass: f32, radius: f32) -> f32 {
    0.4 * mass * radius * radius
}

/// The occupied front of a packed history row (`key` is the slot's partner or primitive).
pub fn occupied<T>(row: &[T], key: impl Fn(&T) -> u32) -> &[T] {
    let end = row.iter().position(|s| key(s) == EMPTY_SLOT).unwrap_or(row.len());
    &row[..end]
}

/// The liquid that the particle owning history `row` gave its bridge with particle `partner`
/// [m^3] (0 when the row holds no such contact). A bridge holds both sides' shares.
pub fn liquid_given_to(row: &[ContactSlot], partner: u32) -> f32 {
    occupied(row, |s| s.partner).iter().find(|s| s.partner == partner).map_or(0.0, |s| s.liquid_given)
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    /// xyz: centre [m]; w: radius [m].
    pub position: Vec<Vec4>,
    /// xyz: what the f32 centre cannot hold of the exact one [m], below half a unit in the last
    /// place of `position` (compensated drift, `cpu::drift`); w: 0. The contacts see
    /// `position + position_residual`, so slow drift and small overlaps are not rounded away.
    pub position_residual: Vec<Vec4>,
    /// xyz: velocity [m/s]; w: mass [kg].
    pub velocity: Vec<Vec4>,
    /// xyz: what the f32 velocity cannot hold of the exact one [m/s], below half a unit in the
    /// last place of `velocity` (compensated kicks, `cpu::half_kick`); w: 0.
    pub velocity_residual: Vec<Vec4>,
    /// xyz: angular velocity [rad/s]; w: free liquid carried, not in bridges [m^3] (moisture).
    pub angular_velocity: Vec<Vec4>,
    /// xyz: contact force of the last step [N]; w: the free liquid the contact pass left after
    /// bridges formed and ruptured [m^3], adopted by the closing half kick.
    pub force: Vec<Vec4>,
    /// xyz: contact torque of the last step [N m] (w unused).
    pub torque: Vec<Vec4>,
    pub material: Vec<u32>,
    /// Persistent id, unique over the run; keys the contact history.
    pub id: Vec<u32>,
    /// `contact_slots` per particle, row-major.
    pub contacts: Vec<ContactSlot>,
    /// `wall_slots` per particle, row-major.
    pub wall_contacts: Vec<WallContactSlot>,
}

/// One particle to add.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewParticle {
    pub position: Vec3,
    pub radius: f32,
    pub velocity: Vec3,
    pub mass: f32,
    pub material: u32,
    /// Free liquid volume [m^3].
    pub liquid: f32,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.position.len()
    }

    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    pub fn push(&mut self, p: NewParticle, id: u32, contact_slots: usize, wall_slots: usize) {
        self.position.push(p.position.extend(p.radius));
        self.position_residual.push(Vec4::ZERO);
        self.velocity.push(p.velocity.extend(p.mass));
        self.velocity_residual.push(Vec4::ZERO);
        self.angular_velocity.push(Vec3::ZERO.extend(p.liquid));
        self.force.push(Vec3::ZERO.extend(p.liquid));
        self.torque.push(Vec4::ZERO);
        self.material.push(p.material);
        self.id.push(id);
        self.contacts.extend(std::iter::repeat_n(ContactSlot::default(), contact_slots));
        self.wall_contacts.extend(std::iter::repeat_n(WallContactSlot::default(), wall_slots));
    }

    /// Keeps the particles for which `keep` is true, in order, with their history rows.
    pub fn retain(&mut self, keep: &[bool], contact_slots: usize, wall_slots: usize) {
        fn retain_rows<T: Copy>(v: &mut Vec<T>, keep: &[bool], row: usize) {
            let mut write = 0;
            for (i, &k) in keep.iter().enumerate() {
                if k {
                    v.copy_within(i * row..(i + 1) * row, write * row);
                    write += 1;
                }
            }
            v.truncate(write * row);
        }
        retain_rows(&mut self.position, keep, 1);
        retain_rows(&mut self.position_residual, keep, 1);
        retain_rows(&mut self.velocity, keep, 1);
        retain_rows(&mut self.velocity_residual, keep, 1);
        retain_rows(&mut self.angular_velocity, keep, 1);
        retain_rows(&mut self.force, keep, 1);
        retain_rows(&mut self.torque, keep, 1);
        retain_rows(&mut self.material, keep, 1);
        retain_rows(&mut self.id, keep, 1);
        retain_rows(&mut self.contacts, keep, contact_slots);
        retain_rows(&mut self.wall_contacts, keep, wall_slots);
    }

    /// Reorders every array (history rows included) so that new index k holds old `order[k]`.
    /// In place, cycle by cycle: a copy of the arrays (1.3 kB a particle with the history rows)
    /// cost fresh pages every reorder, 27-36 ms for the 50,625 spheres of the settle, where a
    /// settled bed's order barely changes and most particles stay where they are.
    pub fn permute(&mut self, order: &[u32], contact_slots: usize, wall_slots: usize) {
        let mut placed = vec![false; order.len()];
        permute_rows(&mut self.position, order, 1, &mut placed);
        permute_rows(&mut self.position_residual, order, 1, &mut placed);
        permute_rows(&mut self.velocity, order, 1, &mut placed);
        permute_rows(&mut self.velocity_residual, order, 1, &mut placed);
        permute_rows(&mut self.angular_velocity, order, 1, &mut placed);
        permute_rows(&mut self.force, order, 1, &mut placed);
        permute_rows(&mut self.torque, order, 1, &mut placed);
        permute_rows(&mut self.material, order, 1, &mut placed);
        permute_rows(&mut self.id, order, 1, &mut placed);
        permute_rows(&mut self.contacts, order, contact_slots, &mut placed);
        permute_rows(&mut self.wall_contacts, order, wall_slots, &mut placed);
    }

    /// Translational plus rotational kinetic energy [J].
    pub fn kinetic_energy(&self) -> f64 {
        let (translational, rotational) = self.kinetic_energies();
        translational + rotational
    }

    /// Translational and rotational kinetic energy, ½ m v² and ½ I ω² summed [J].
    pub fn kinetic_energies(&self) -> (f64, f64) {
        self.velocity.iter().zip(&self.angular_velocity).zip(&self.position).fold(
            // From +0: `sum` starts at −0, which an empty domain would print as "-0".
            (0.0, 0.0),
            |(translational, rotational), ((v, w), p)| {
                let inertia = sphere_inertia(v.w, p.w) as f64;
                (
                    translational + 0.5 * v.w as f64 * v.truncate().as_dvec3().length_squared(),
                    rotational + 0.5 * inertia * w.truncate().as_dvec3().length_squared(),
                )
            },
        )
    }

    /// All the liquid [m^3]: free on the particles, and in bridges (each side holds what it gave).
    pub fn liquid_total(&self) -> f64 {
        let free = self.angular_velocity.iter().fold(0.0, |total, w| total + w.w as f64);
        let given = |rows: &mut dyn Iterator<Item = f32>| rows.fold(0.0, |total, v| total + v as f64);
        let particle_bridges = given(&mut self.contacts_in_use().map(|c| c.liquid_given));
        let wall_bridges = given(&mut self.wall_contacts_in_use().map(|c| c.bridge_volume));
        free + particle_bridges + wall_bridges
    }

    /// Liquid volume of particle `i`'s bridge with the particle of id `partner` [m^3]: its share
    /// plus the partner's, summed in the order the contact pass sums them.
    pub fn bridge_volume(&self, i: usize, partner: u32) -> f32 {
        let slots = self.contacts.len() / self.len().max(1);
        let row = |k: usize| &self.contacts[k * slots..(k + 1) * slots];
        let partner_share =
            self.id.iter().position(|&id| id == partner).map_or(0.0, |j| liquid_given_to(row(j), self.id[i]));
        liquid_given_to(row(i), partner) + partner_share
    }

    /// The occupied slots of every particle-particle history row.
    pub fn contacts_in_use(&self) -> impl Iterator<Item = &ContactSlot> {
        let slots = self.contacts.len() / self.len().max(1);
        self.contacts.chunks(slots.max(1)).flat_map(|row| occupied(row, |c| c.partner))
    }

    /// The occupied slots of every wall history row.
    pub fn wall_contacts_in_use(&self) -> impl Iterator<Item = &WallContactSlot> {
        let slots = self.wall_contacts.len() / self.len().max(1);
        self.wall_contacts.chunks(slots.max(1)).flat_map(|row| occupied(row, |c| c.primitive))
    }

    pub fn total_mass(&self) -> f64 {
        self.velocity.iter().map(|v| v.w as f64).fold(0.0, |total, m| total + m)
    }
}

/// Moves row `order[k]` of `v` (rows of `row` elements) to row k, in place: each cycle of the
/// permutation is followed from its first row, which waits in a temporary. `placed` is scratch.
fn permute_rows<T: Copy>(v: &mut [T], order: &[u32], row: usize, placed: &mut [bool]) {
    placed.fill(false);
    let mut waiting = Vec::with_capacity(row);
    for start in 0..order.len() {
        if placed[start] {
            continue;
        }
        waiting.clear();
        waiting.extend_from_slice(&v[start * row..(start + 1) * row]);
        let mut k = start;
        loop {
            placed[k] = true;
            let from = order[k] as usize;
            if from == start {
                v[k * row..(k + 1) * row].copy_from_slice(&waiting);
                break;
            }
            v.copy_within(from * row..(from + 1) * row, k * row);
            k = from;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::sizes::Rng;

    #[test]
    fn rows_permuted_in_place_equal_the_gathered_rows() {
        let mut rng = Rng::new(11);
        for (n, row) in [(1, 1), (2, 3), (1000, 1), (1000, 16)] {
            // Mostly in place with some long cycles, as after a reorder of a moving bed.
            let mut order: Vec<u32> = (0..n as u32).collect();
            for k in 0..n {
                if rng.uniform() < 0.3 {
                    order.swap(k, (rng.uniform() * n as f64) as usize % n);
                }
            }
            let v: Vec<u32> = (0..(n * row) as u32).collect();
            let gathered: Vec<u32> =
                order.iter().flat_map(|&k| v[k as usize * row..(k as usize + 1) * row].iter().copied()).collect();
            let mut in_place = v.clone();
            permute_rows(&mut in_place, &order, row, &mut vec![false; n]);
            assert_eq!(in_place, gathered, "{n} rows of {row}");
        }
    }
}
