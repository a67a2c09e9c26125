//! Particle inflow: regions that feed particles at a mass or count rate, inserted without overlaps,
//! and the fills that place the initial bed.

use super::ParticleKind;
use super::particles::NewParticle;
use super::sizes::Rng;
use glam::{DVec3, IVec3, Vec3, Vec4};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

#[derive(Clone, Debug)]
pub enum InflowShape {
    Box {
        min: DVec3,
        max: DVec3,
    },
    /// A planar face: triangles with cumulative areas for area-weighted sampling; particles appear
    /// one radius off the face on the side of `normal`.
    Face {
        triangles: Vec<[DVec3; 3]>,
        cumulative_area: Vec<f64>,
        normal: DVec3,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FeedRate {
    MassPerSecond(f64),
    CountPerSecond(f64),
}

#[derive(Clone, Debug)]
pub struct InflowSource {
    pub kind: usize,
    pub shape: InflowShape,
    pub rate: FeedRate,
    pub start: f64,
    pub stop: Option<f64>,
    pub total_mass: Option<f64>,
    pub velocity: DVec3,
    pub velocity_spread: f64,
    pub seed: u64,
}

/// The most spheres of `diameter` a volume holds, packed as densely as spheres go: π/√18 = 74 % of
/// it (Kepler's conjecture, proved by Hales 2005).
pub fn densest_sphere_count(volume: f64, diameter: f64) -> f64 {
    std::f64::consts::PI / 18f64.sqrt() * volume / (std::f64::consts::PI / 6.0 * diameter.powi(3))
}

/// What an inflow has done so far (part of a checkpoint).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InflowProgress {
    pub inserted_mass: f64,
    pub inserted_count: u64,
    pub rng: Rng,
    pub shortfall_reported: bool,
    /// The diameter of a particle no position was found for: the next insertion tries the same
    /// size (passing over sizes that are hard to place would bias the distribution towards the
    /// small ones) at fresh positions (retrying the same ones, a region partly blocked by a wall
    /// could stall for good). Absent from checkpoints before it: none.
    #[serde(default)]
    pub pending_diameter: Option<f64>,
}

impl InflowProgress {
    pub fn new(source: &InflowSource) -> Self {
        InflowProgress {
            inserted_mass: 0.0,
            inserted_count: 0,
            rng: Rng::new(source.seed),
            shortfall_reported: false,
            pending_diameter: None,
        }
    }
}

impl InflowSource {
    fn feeding_time(&self, time: f64) -> f64 {
        let end = self.stop.map_or(time, |s| time.min(s));
        (end - self.start).max(0.0)
    }

    /// Whether the inflow has started and has more to insert at `time`.
    fn owes(&self, progress: &InflowProgress, time: f64) -> bool {
        time >= self.start && self.behind(progress, time)
    }

    /// Whether the inflow has more to insert at `time` (in mass or count, as its rate is given).
    fn behind(&self, progress: &InflowProgress, time: f64) -> bool {
        if self.total_mass.is_some_and(|m| progress.inserted_mass >= m) {
            return false;
        }
        match self.rate {
            FeedRate::MassPerSecond(r) => progress.inserted_mass < r * self.feeding_time(time),
            FeedRate::CountPerSecond(r) => (progress.inserted_count as f64) < (r * self.feeding_time(time)).floor(),
        }
    }

    /// The shortfall as a fraction of what should have been inserted by `time`.
    fn shortfall(&self, progress: &InflowProgress, time: f64) -> f64 {
        let (done, due) = match self.rate {
            FeedRate::MassPerSecond(r) => (progress.inserted_mass, r * self.feeding_time(time)),
            FeedRate::CountPerSecond(r) => (progress.inserted_count as f64, r * self.feeding_time(time)),
        };
        let due = self.total_mass.map_or(due, |m| match self.rate {
            FeedRate::MassPerSecond(_) => due.min(m),
            FeedRate::CountPerSecond(_) => due,
        });
        if due > 0.0 { (due - done) / due } else { 0.0 }
    }

    /// Particles a second the rate asks for (a mass rate by the kind's mean particle mass).
    pub fn count_rate(&self, kind: &ParticleKind) -> f64 {
        match self.rate {
            FeedRate::MassPerSecond(r) => r / kind.size.mean_mass(kind.density),
            FeedRate::CountPerSecond(r) => r,
        }
    }

    /// The most spheres of `radius` the region holds at once: in a box as `densest_sphere_count`
    /// says; on a face one layer, centres on the face, at most as many discs of that radius as
    /// cover the face grown by a radius (its area plus perimeter × r plus π r², triangle by
    /// triangle).
    pub fn capacity(&self, radius: f64) -> f64 {
        match &self.shape {
            InflowShape::Box { min, max } => densest_sphere_count((*max - *min).element_product(), 2.0 * radius),
            InflowShape::Face { triangles, .. } => triangles
                .iter()
                .map(|[a, b, c]| {
                    let area = 0.5 * (*b - *a).cross(*c - *a).length();
                    let perimeter = a.distance(*b) + b.distance(*c) + c.distance(*a);
                    (area + perimeter * radius) / (std::f64::consts::PI * radius * radius) + 1.0
                })
                .sum(),
        }
    }

    fn sample_position(&self, rng: &mut Rng, radius: f64) -> DVec3 {
        match &self.shape {
            InflowShape::Box { min, max } => {
                let lo = *min + DVec3::splat(radius);
                let hi = (*max - DVec3::splat(radius)).max(lo);
                DVec3::new(rng.range(lo.x, hi.x), rng.range(lo.y, hi.y), rng.range(lo.z, hi.z))
            }
            InflowShape::Face { triangles, cumulative_area, normal } => {
                let pick = rng.uniform() * cumulative_area.last().copied().unwrap_or(0.0);
                let k = cumulative_area.partition_point(|&a| a < pick).min(triangles.len() - 1);
                let [a, b, c] = triangles[k];
                let (mut u, mut v) = (rng.uniform(), rng.uniform());
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                a + (b - a) * u + (c - a) * v + *normal * radius
            }
        }
    }

    fn aabb(&self, margin: f64) -> (DVec3, DVec3) {
        let (lo, hi) = match &self.shape {
            InflowShape::Box { min, max } => (*min, *max),
            InflowShape::Face { triangles, normal, .. } => {
                let pts = triangles.iter().flatten();
                let lo = pts.clone().fold(DVec3::splat(f64::MAX), |a, p| a.min(*p));
                let hi = pts.fold(DVec3::splat(f64::MIN), |a, p| a.max(*p));
                (lo.min(lo + *normal * margin), hi.max(hi + *normal * margin))
            }
        };
        (lo - DVec3::splat(margin), hi + DVec3::splat(margin))
    }
}

/// A hash of particle spheres for overlap tests during insertion.
pub struct OverlapIndex {
    cell: f64,
    spheres: HashMap<IVec3, Vec<(DVec3, f64)>>,
}

impl OverlapIndex {
    pub fn new(cell: f64) -> Self {
        OverlapIndex { cell, spheres: HashMap::new() }
    }

    fn key(&self, p: DVec3) -> IVec3 {
        (p / self.cell).floor().as_ivec3()
    }

    pub fn insert(&mut self, p: DVec3, r: f64) {
        self.spheres.entry(self.key(p)).or_default().push((p, r));
    }

    /// Whether a sphere overlaps any stored one (cell at least the largest diameter).
    pub fn overlaps(&self, p: DVec3, r: f64) -> bool {
        let k = self.key(p);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(list) = self.spheres.get(&(k + IVec3::new(dx, dy, dz)))
                        && list.iter().any(|(q, rq)| q.distance_squared(p) < (r + rq) * (r + rq))
                    {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Indexes the particles (centre and radius) whose centre lies inside a box.
    pub fn from_positions(positions: &[Vec4], cell: f64, lo: DVec3, hi: DVec3) -> Self {
        let mut index = OverlapIndex::new(cell);
        for p in positions {
            let c = p.truncate().as_dvec3();
            if c.cmpge(lo).all() && c.cmple(hi).all() {
                index.insert(c, p.w as f64);
            }
        }
        index
    }
}

/// Attempts per particle before an inflow gives up for this step.
const PLACEMENT_ATTEMPTS: usize = 30;

/// Whether any inflow owes particles at `time` (what `feed` would try to place).
pub fn owing(sources: &[InflowSource], progress: &[InflowProgress], time: f64) -> bool {
    sources.iter().zip(progress).any(|(source, prog)| source.owes(prog, time))
}

/// The box around which `feed` looks for particles at `time`: the union of the regions, grown by
/// `max_diameter`, of the inflows that owe particles (`None` when none does).
pub fn owing_region(
    sources: &[InflowSource],
    progress: &[InflowProgress],
    time: f64,
    max_diameter: f64,
) -> Option<(DVec3, DVec3)> {
    sources
        .iter()
        .zip(progress)
        .filter(|(source, prog)| source.owes(prog, time))
        .map(|(source, _)| source.aabb(max_diameter))
        .reduce(|(lo, hi), (l, h)| (lo.min(l), hi.max(h)))
}

/// Inserts what each inflow owes at `time` and returns the new particles; pushes a warning the
/// first time an inflow falls more than 10 % behind its rate. `existing` holds the centres and
/// radii of the particles present, at least of those in `owing_region`.
#[allow(clippy::too_many_arguments)]
pub fn feed(
    sources: &[InflowSource],
    progress: &mut [InflowProgress],
    kinds: &[ParticleKind],
    existing: &[Vec4],
    time: f64,
    max_diameter: f64,
    overlaps_wall: &dyn Fn(DVec3, f64) -> bool,
    warnings: &mut Vec<String>,
) -> Vec<NewParticle> {
    let mut out = Vec::new();
    for (index, (source, prog)) in sources.iter().zip(progress.iter_mut()).enumerate() {
        if !source.owes(prog, time) {
            continue;
        }
        let (lo, hi) = source.aabb(max_diameter);
        let mut overlap = OverlapIndex::from_positions(existing, max_diameter, lo, hi);
        let kind = &kinds[source.kind];
        while source.behind(prog, time) {
            let rng = &mut prog.rng;
            let diameter = prog.pending_diameter.take().unwrap_or_else(|| kind.size.sample(rng));
            let radius = 0.5 * diameter;
            let placed = (0..PLACEMENT_ATTEMPTS)
                .map(|_| source.sample_position(rng, radius))
                .find(|p| !overlap.overlaps(*p, radius) && !overlaps_wall(*p, radius));
            let Some(position) = placed else {
                prog.pending_diameter = Some(diameter);
                break;
            };
            let spread = source.velocity_spread;
            let jitter = DVec3::new(rng.range(-spread, spread), rng.range(-spread, spread), rng.range(-spread, spread));
            overlap.insert(position, radius);
            let particle = kind.particle(position.as_vec3(), radius as f32, (source.velocity + jitter).as_vec3());
            prog.inserted_mass += particle.mass as f64;
            prog.inserted_count += 1;
            out.push(particle);
        }
        let shortfall = source.shortfall(prog, time);
        if !prog.shortfall_reported && time - source.start > 0.05 && shortfall > 0.1 {
            prog.shortfall_reported = true;
            warnings.push(format!(
                "inflows[{index}] cannot reach its rate: at t = {time:.3} s it has inserted {:.1} % less than asked; \
                 enlarge the region (or move it clear of walls, where no particle is placed), raise the inflow \
                 velocity so particles clear it faster, or lower the rate",
                shortfall * 100.0
            ));
        }
    }
    out
}

/// Places `count` non-overlapping particles at random in a box (or as many as fit), none
/// overlapping a wall.
#[allow(clippy::too_many_arguments)]
pub fn random_fill(
    kind: &ParticleKind,
    min: DVec3,
    max: DVec3,
    count: usize,
    velocity: Vec3,
    seed: u64,
    overlaps_wall: &dyn Fn(DVec3, f64) -> bool,
) -> Vec<NewParticle> {
    let mut rng = Rng::new(seed);
    let max_d = kind.size.max_diameter();
    let mut overlap = OverlapIndex::new(max_d);
    let mut out = Vec::with_capacity(count);
    let mut failures = 0;
    // The radius of the next particle, kept until it is placed: a size drawn again after each
    // rejection favours the small sizes, which are rejected less (2 and 8 mm spheres at half the
    // mass each filled a box with 3 % of the mass in 8 mm ones).
    let mut next_radius = None;
    while out.len() < count && failures < 1000 {
        let r = *next_radius.get_or_insert_with(|| 0.5 * kind.size.sample(&mut rng));
        let lo = min + DVec3::splat(r);
        let hi = (max - DVec3::splat(r)).max(lo);
        let p = DVec3::new(rng.range(lo.x, hi.x), rng.range(lo.y, hi.y), rng.range(lo.z, hi.z));
        if overlap.overlaps(p, r) || overlaps_wall(p, r) {
            failures += 1;
            continue;
        }
        failures = 0;
        next_radius = None;
        overlap.insert(p, r);
        out.push(kind.particle(p.as_vec3(), r as f32, velocity));
    }
    out
}

/// Simple cubic lattice at `spacing` starting half a spacing inside `min`; `spacing` is at least
/// the largest diameter (checked by the world set-up), so lattice particles never overlap. Sites
/// whose sphere would overlap a wall stay empty (their sizes are drawn all the same, so the other
/// sites' sizes do not depend on the walls); `cap` counts the particles placed.
#[allow(clippy::too_many_arguments)]
pub fn lattice_fill(
    kind: &ParticleKind,
    min: DVec3,
    max: DVec3,
    spacing: f64,
    cap: Option<usize>,
    velocity: Vec3,
    seed: u64,
    overlaps_wall: &dyn Fn(DVec3, f64) -> bool,
) -> Vec<NewParticle> {
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    // Points min + (i + ½) s whose largest sphere stays inside the box (1e-9 forgives rounding).
    let r_max = 0.5 * kind.size.max_diameter();
    let n = ((max - min - DVec3::splat(r_max)) / spacing - DVec3::splat(0.5 - 1e-9)).floor().as_ivec3() + IVec3::ONE;
    let n = n.max(IVec3::ZERO);
    'fill: for k in 0..n.z {
        for j in 0..n.y {
            for i in 0..n.x {
                if cap.is_some_and(|c| out.len() >= c) {
                    break 'fill;
                }
                let p = min + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * spacing;
                let r = 0.5 * kind.size.sample(&mut rng);
                if !overlaps_wall(p, r) {
                    out.push(kind.particle(p.as_vec3(), r as f32, velocity));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::case::{DiscreteSize, SizeDistribution};

    fn kind(size: SizeDistribution) -> ParticleKind {
        ParticleKind { name: "ore".into(), material: 0, size, density: 2500.0, liquid_fraction: 0.0 }
    }

    /// 2 and 8 mm spheres at half the mass each: by count, one sphere in 65 is an 8 mm one
    /// ((0.5/8³) / (0.5/8³ + 0.5/2³)). Forty random fills of 5,000 spheres in a 0.1 m box (3 % of
    /// its volume) hold 200,000 of them, 3,077 ± 55 large ones (binomial σ); asserted within 4σ.
    /// Drawing a new size after each rejection, they held a third fewer.
    #[test]
    fn random_fills_keep_the_size_distribution() {
        let sizes = [0.002, 0.008].map(|diameter| DiscreteSize { diameter, mass_fraction: 0.5 });
        let kind = kind(SizeDistribution::Discrete { sizes: sizes.to_vec() });
        let (fills, count) = (40u64, 5000usize);
        let mut large = 0;
        for seed in 0..fills {
            let placed = random_fill(&kind, DVec3::ZERO, DVec3::splat(0.1), count, Vec3::ZERO, seed, &|_, _| false);
            assert_eq!(placed.len(), count, "seed {seed}");
            large += placed.iter().filter(|p| p.radius > 0.003).count();
        }
        let (n, p) = ((fills as usize * count) as f64, 1.0 / 65.0);
        let (expected, sigma) = (n * p, (n * p * (1.0 - p)).sqrt());
        assert!(
            (large as f64 - expected).abs() < 4.0 * sigma,
            "{large} large spheres, expected {expected:.0} ± {sigma:.0}"
        );
    }

    /// An inflow box whose lower 95 % a wall blocks: 30 positions all fail with probability
    /// 0.95³⁰ = 21 %, and each insertion that fails tries fresh ones the next time (the region is
    /// emptied between insertions, as particles that fall away leave it). At 100 particles a
    /// second fed every 10 ms for 2 s, one owed an insertion, it keeps within a few particles of
    /// its rate: 200 owed, fewer than 10 behind at the end. Retrying the same 30 positions, it
    /// stalled at its first failure.
    #[test]
    fn an_inflow_partly_blocked_by_a_wall_keeps_feeding() {
        let kinds = [kind(SizeDistribution::Constant { diameter: 0.002 })];
        let source = InflowSource {
            kind: 0,
            shape: InflowShape::Box { min: DVec3::ZERO, max: DVec3::splat(0.1) },
            rate: FeedRate::CountPerSecond(100.0),
            start: 0.0,
            stop: None,
            total_mass: None,
            velocity: DVec3::ZERO,
            velocity_spread: 0.0,
            seed: 3,
        };
        // Centres lie in z from 0.001 to 0.099 m.
        let blocked = |p: DVec3, _: f64| p.z < 0.001 + 0.95 * 0.098;
        let mut progress = [InflowProgress::new(&source)];
        let mut warnings = Vec::new();
        for step in 1..=200 {
            let time = step as f64 * 0.01;
            feed(std::slice::from_ref(&source), &mut progress, &kinds, &[], time, 0.002, &blocked, &mut warnings);
        }
        let inserted = progress[0].inserted_count;
        assert!((190..=200).contains(&inserted), "inserted {inserted} of 200");
    }
}
