//! Recorders: what the steppers report while they run. Both steppers feed the same interface: a
//! new particle-wall contact (an impact) and the work done in contacts each step. Energy maps,
//! microphones and sensors build on this seam.

use crate::layout::{ContactSummary, ImpactEvent};
use glam::Vec3;

/// A particle's first touch of a wall primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallImpact {
    pub particle_id: u32,
    pub mass: f32,
    /// Particle velocity relative to the wall surface at the contact [m/s].
    pub velocity: Vec3,
    /// Contact point [m].
    pub point: Vec3,
    /// Unit normal from the particle to the wall.
    pub normal: Vec3,
    pub primitive: u32,
    pub wall: u32,
}

impl WallImpact {
    /// An impact the GPU logged, on a primitive of `wall`.
    pub fn from_event(e: &ImpactEvent, wall: u32) -> Self {
        WallImpact {
            particle_id: e.particle_id,
            mass: e.mass,
            velocity: e.velocity.into(),
            point: e.point.into(),
            normal: e.normal.into(),
            primitive: e.primitive,
            wall,
        }
    }

    /// Kinetic energy of the impact, ½ m |v|² [J].
    pub fn kinetic_energy(&self) -> f32 {
        0.5 * self.mass * self.velocity.length_squared()
    }

    /// Normal approach speed [m/s].
    pub fn normal_speed(&self) -> f32 {
        self.velocity.dot(self.normal).max(0.0)
    }
}

/// Work done in all contacts in one step, summed over particles [J].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepWork {
    pub particle_damping: f64,
    pub particle_sliding: f64,
    pub wall_damping: f64,
    pub wall_sliding: f64,
}

impl StepWork {
    /// One particle's share of the work, from its contact summary.
    pub fn of(s: &ContactSummary) -> StepWork {
        StepWork {
            particle_damping: s.particle_damping as f64,
            particle_sliding: s.particle_sliding as f64,
            wall_damping: s.wall_damping as f64,
            wall_sliding: s.wall_sliding as f64,
        }
    }

    pub fn total(&self) -> f64 {
        self.particle_damping + self.particle_sliding + self.wall_damping + self.wall_sliding
    }
}

impl std::ops::AddAssign for StepWork {
    fn add_assign(&mut self, other: StepWork) {
        self.particle_damping += other.particle_damping;
        self.particle_sliding += other.particle_sliding;
        self.wall_damping += other.wall_damping;
        self.wall_sliding += other.wall_sliding;
    }
}

/// `Send` so a stepper can call it from its worker threads.
pub trait Recorder: Send {
    /// One new wall contact (both steppers report each; the GPU at its read-backs, in the order
    /// of step, particle id and primitive).
    fn wall_impact(&mut self, time: f64, impact: &WallImpact);
    /// Impacts the GPU counted but could not log one by one (its log was full): their number and
    /// kinetic energy [J].
    fn wall_impacts_accumulated(&mut self, time: f64, count: u64, kinetic_energy: f64);
    /// Contact work since the last report (one step on the CPU, several on the GPU).
    fn step_work(&mut self, time: f64, work: &StepWork);
}

/// Running totals for the time series: impacts and dissipated work since the start.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Totals {
    pub impacts: u64,
    pub impact_energy: f64,
    pub particle_damping: f64,
    pub particle_sliding: f64,
    pub wall_damping: f64,
    pub wall_sliding: f64,
}

impl Totals {
    pub fn dissipated(&self) -> f64 {
        self.particle_damping + self.particle_sliding + self.wall_damping + self.wall_sliding
    }
}

impl Recorder for Totals {
    fn wall_impact(&mut self, _time: f64, impact: &WallImpact) {
        self.impacts += 1;
        self.impact_energy += impact.kinetic_energy() as f64;
    }

    fn wall_impacts_accumulated(&mut self, _time: f64, count: u64, kinetic_energy: f64) {
        self.impacts += count;
        self.impact_energy += kinetic_energy;
    }

    fn step_work(&mut self, _time: f64, work: &StepWork) {
        self.particle_damping += work.particle_damping;
        self.particle_sliding += work.particle_sliding;
        self.wall_damping += work.wall_damping;
        self.wall_sliding += work.wall_sliding;
    }
}

/// Feeds several recorders.
pub struct Fanout<'a>(pub Vec<&'a mut dyn Recorder>);

impl Recorder for Fanout<'_> {
    fn wall_impact(&mut self, time: f64, impact: &WallImpact) {
        for r in self.0.iter_mut() {
            r.wall_impact(time, impact);
        }
    }

    fn wall_impacts_accumulated(&mut self, time: f64, count: u64, kinetic_energy: f64) {
        for r in self.0.iter_mut() {
            r.wall_impacts_accumulated(time, count, kinetic_energy);
        }
    }

    fn step_work(&mut self, time: f64, work: &StepWork) {
        for r in self.0.iter_mut() {
            r.step_work(time, work);
        }
    }
}

/// Keeps every impact a stepper reports one by one (tests and short runs).
#[derive(Default, Debug)]
pub struct ImpactLog(pub Vec<(f64, WallImpact)>);

impl Recorder for ImpactLog {
    fn wall_impact(&mut self, time: f64, impact: &WallImpact) {
        self.0.push((time, *impact));
    }
    fn wall_impacts_accumulated(&mut self, _time: f64, _count: u64, _kinetic_energy: f64) {}
    fn step_work(&mut self, _time: f64, _work: &StepWork) {}
}
