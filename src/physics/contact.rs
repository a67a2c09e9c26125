//! Soft-sphere contact laws shared by particle-particle and particle-wall contacts.
//! Sign convention: `normal` points from the particle to its partner (or to the wall), overlap δ > 0,
//! `overlap_rate` = dδ/dt (positive while approaching); returned forces act on the particle.

use crate::layout::{ContactParams, MODEL_HERTZ};
use glam::Vec3A;

/// The normal part of a contact.
#[derive(Clone, Copy, Debug)]
pub struct NormalContact {
    /// Normal force magnitude pushing the particle away from its partner, never negative [N].
    pub force: f32,
    /// Tangent stiffness S_n = dF_elastic/dδ [N/m] (sets the tangential and rolling springs).
    pub stiffness: f32,
    /// Energy rate dissipated by the normal dashpot [W] (zero while clipped).
    pub damping_power: f32,
    /// Elastic energy stored in the normal spring [J].
    pub elastic_energy: f32,
}

/// Normal force: linear spring-dashpot F = k δ + c δ̇ (thesis eqs 2.14-2.15) or Hertz
/// F = 4/3 E* sqrt(R*) δ^{3/2} + c δ̇ (Hertz 1882; damping as LIGGGHTS/EDEM hertz), with
/// c = 2 ζ sqrt(m* S_n) and the total clipped at zero so a contact never pulls.
#[inline(always)]
pub fn normal_force(params: &ContactParams, overlap: f32, overlap_rate: f32, m_eff: f32, r_eff: f32) -> NormalContact {
    let (elastic, stiffness, elastic_energy) = if params.model == MODEL_HERTZ {
        let contact_radius = (r_eff * overlap).sqrt();
        let s = 2.0 * params.normal_stiffness * contact_radius;
        // F = 2/3 S δ, energy = 2/5 F δ
        let f = s * overlap * (2.0 / 3.0);
        (f, s, 0.4 * f * overlap)
    } else {
        let f = params.normal_stiffness * overlap;
        (f, params.normal_stiffness, 0.5 * f * overlap)
    };
    let damping = 2.0 * params.damping_ratio * (m_eff * stiffness).sqrt();
    let force = (elastic + damping * overlap_rate).max(0.0);
    // The dashpot's share is what the total adds to the spring; while clipped it cancels the
    // spring, so the spring energy released on the way out counts as dissipated.
    NormalContact { force, stiffness, damping_power: (force - elastic) * overlap_rate, elastic_energy }
}

/// The overlap at which the elastic part of `normal_force` carries `force` [m]: δ = F / k_n
/// (linear), δ = (3 F / (4 E* sqrt(R*)))^{2/3} (Hertz). In f64: `granflow check` reports with it.
pub fn overlap_at_force(params: &ContactParams, force: f64, r_eff: f64) -> f64 {
    let stiffness = params.normal_stiffness as f64;
    if params.model == MODEL_HERTZ {
        (3.0 * force / (4.0 * stiffness * r_eff.sqrt())).powf(2.0 / 3.0)
    } else {
        force / stiffness
    }
}

/// The tangential part of a contact.
#[derive(Clone, Copy, Debug)]
pub struct TangentialContact {
    pub force: Vec3A,
    /// Updated spring displacement ξ to store in the contact history.
    pub spring: Vec3A,
    /// Energy dissipated this step by the dashpot [J].
    pub damping_work: f32,
    /// Frictional work of sliding this step [J].
    pub sliding_work: f32,
    /// Elastic energy in the tangential spring [J].
    pub elastic_energy: f32,
}

/// Rotates the stored spring into the current tangent plane keeping its length, as contacts roll
/// (Cundall & Strack 1979; the rescaling as in LIGGGHTS' tangential history).
pub fn project_onto_tangent_plane(spring: Vec3A, normal: Vec3A) -> Vec3A {
    let length2 = spring.length_squared();
    let projected = spring - normal * spring.dot(normal);
    let projected2 = projected.length_squared();
    if projected2 > 0.0 { projected * (length2 / projected2).sqrt() } else { Vec3A::ZERO }
}

/// Cundall-Strack tangential force: incremental spring ξ += v_t dt with per-contact history,
/// dashpot c_t = 2 ζ sqrt(m* k_t), Coulomb cap |F_t| <= μ F_n; on slip the spring is reset so that
/// it alone carries the capped force, ξ = -F_t / k_t (as in Luding 2008, without the dashpot term).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn tangential_force(
    params: &ContactParams,
    spring: Vec3A,
    normal: Vec3A,
    tangential_velocity: Vec3A,
    normal_force: f32,
    normal_stiffness: f32,
    m_eff: f32,
    dt: f32,
) -> TangentialContact {
    let stiffness = params.tangential_ratio * normal_stiffness;
    let damping = 2.0 * params.damping_ratio * (m_eff * stiffness).sqrt();
    let carried = project_onto_tangent_plane(spring, normal);
    let spring = carried + tangential_velocity * dt;
    let trial = -stiffness * spring - damping * tangential_velocity;
    let cap = params.friction * normal_force;
    let trial_magnitude = trial.length();
    if trial_magnitude <= cap || trial_magnitude == 0.0 {
        let damping_work = damping * tangential_velocity.length_squared() * dt;
        let elastic_energy = 0.5 * stiffness * spring.length_squared();
        TangentialContact { force: trial, spring, damping_work, sliding_work: 0.0, elastic_energy }
    } else {
        let force = trial * (cap / trial_magnitude);
        let new_spring = if stiffness > 0.0 { -force / stiffness } else { Vec3A::ZERO };
        // Work the contact absorbs, less what its spring now stores, is lost to friction.
        let elastic_energy = 0.5 * stiffness * new_spring.length_squared();
        let absorbed = -force.dot(tangential_velocity) * dt;
        let sliding_work = absorbed - (elastic_energy - 0.5 * stiffness * carried.length_squared());
        TangentialContact { force, spring: new_spring, damping_work: 0.0, sliding_work, elastic_energy }
    }
}

/// The rolling resistance of a contact.
#[derive(Clone, Copy, Debug)]
pub struct RollingContact {
    pub torque: Vec3A,
    /// Updated elastic rolling torque to store in the contact history.
    pub spring_torque: Vec3A,
    /// Energy dissipated this step by the rolling dashpot [J].
    pub damping_work: f32,
    /// Plastic work of rolling at the torque cap this step [J].
    pub plastic_work: f32,
    /// Elastic energy in the rolling spring, |M|² / (2 k_r) [J].
    pub elastic_energy: f32,
}

/// Elastic-plastic spring-dashpot rolling resistance (EPSD, Ai, Chen, Rotter & Ooi 2011, model C):
/// an incremental spring M_k += -k_r ω_roll dt with k_r = 2.25 S_n μ_r² R_r² (Iwashita & Oda 1998),
/// capped at μ_r R_r F_n (a constant torque opposing rolling while it is mobilised), plus a
/// viscous part C_r = 2 η_r sqrt(I_r k_r) below the cap. Because the torque is elastic below the
/// cap it holds a sphere at rest, and a sphere it stops recoils only by the spring's stored
/// angle, at most M_max / k_r, damped by C_r, where a constant opposing torque would flip the
/// spin's sign every step.
/// `rolling_inertia` gives I_r, called only for that viscous part (most contacts have no rolling
/// friction: its two sphere inertias and a division were 3 % of a dry contact's instructions).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn rolling_torque(
    params: &ContactParams,
    spring_torque: Vec3A,
    normal: Vec3A,
    relative_angular_velocity: Vec3A,
    normal_force: f32,
    normal_stiffness: f32,
    rolling_radius: f32,
    rolling_inertia: impl FnOnce() -> f32,
    dt: f32,
) -> RollingContact {
    if params.rolling_friction <= 0.0 || normal_force <= 0.0 {
        return RollingContact {
            torque: Vec3A::ZERO,
            spring_torque: Vec3A::ZERO,
            damping_work: 0.0,
            plastic_work: 0.0,
            elastic_energy: 0.0,
        };
    }
    let rolling_velocity = relative_angular_velocity - normal * relative_angular_velocity.dot(normal);
    let mu_r_radius = params.rolling_friction * rolling_radius;
    let stiffness = 2.25 * normal_stiffness * mu_r_radius * mu_r_radius;
    let carried = project_onto_tangent_plane(spring_torque, normal);
    let spring = carried - stiffness * dt * rolling_velocity;
    let cap = mu_r_radius * normal_force;
    let spring_magnitude = spring.length();
    if spring_magnitude >= cap {
        let capped = spring * (cap / spring_magnitude);
        RollingContact {
            torque: capped,
            spring_torque: capped,
            damping_work: 0.0,
            // Work absorbed less the change of stored energy.
            plastic_work: -capped.dot(rolling_velocity) * dt - 0.5 * (cap * cap - carried.length_squared()) / stiffness,
            elastic_energy: 0.5 * cap * cap / stiffness,
        }
    } else {
        let damping = 2.0 * params.rolling_damping * (rolling_inertia() * stiffness).sqrt();
        RollingContact {
            torque: spring - damping * rolling_velocity,
            spring_torque: spring,
            damping_work: damping * rolling_velocity.length_squared() * dt,
            plastic_work: 0.0,
            elastic_energy: 0.5 * spring_magnitude * spring_magnitude / stiffness,
        }
    }
}
