//! Materials resolved to the contact constants of every pair: particle-particle
//! (`materials × materials`) and particle-wall (`materials × wall_materials`).

use crate::case::{BridgeForceLaw, Case, InputError, Interaction, Material, NormalModel};
use crate::layout::{BRIDGE_NONE, BRIDGE_TOROIDAL, BRIDGE_WILLETT, ContactParams, MODEL_HERTZ, MODEL_LINEAR};
use crate::physics::restitution::{self, damping_ratio_for_restitution};

/// The effective elastic constants of a pair (Johnson 1985, "Contact Mechanics"):
/// 1/E* = (1-ν1²)/E1 + (1-ν2²)/E2 and 1/G* = (2-ν1)/G1 + (2-ν2)/G2 with G = E / (2(1+ν)).
fn hertz_pair(e1: f64, nu1: f64, e2: f64, nu2: f64) -> (f64, f64) {
    let e_star = 1.0 / ((1.0 - nu1 * nu1) / e1 + (1.0 - nu2 * nu2) / e2);
    let g1 = e1 / (2.0 * (1.0 + nu1));
    let g2 = e2 / (2.0 * (1.0 + nu2));
    let g_star = 1.0 / ((2.0 - nu1) / g1 + (2.0 - nu2) / g2);
    (e_star, g_star)
}

/// The liquid-bridge constants of a pair.
struct Bridge {
    law: u32,
    surface_tension: f32,
    contact_angle: f32,
    viscosity: f32,
    asperity_height: f32,
}

const DRY: Bridge =
    Bridge { law: BRIDGE_NONE, surface_tension: 0.0, contact_angle: 0.0, viscosity: 0.0, asperity_height: 0.0 };

/// A pair is wet when either particle material has `moisture`; a wall (`b_is_wall`) takes part
/// through its wettability and asperities only. The pair's contact angle is the one whose cosine
/// is the mean of the two solids' (the Laplace pressure averages the two contact-line
/// conditions, as Willett et al. 2000 do for unlike solids); a solid without `moisture` takes the
/// other's angle. A mean angle of 90° or more wets nothing: no bridge. The asperities of both
/// surfaces hold them apart: their heights add.
fn resolve_bridge(a: &Material, b: &Material, b_is_wall: bool, location: &str) -> Result<Bridge, InputError> {
    let liquid = match (&a.moisture, if b_is_wall { None } else { b.moisture.as_ref() }) {
        (None, None) => return Ok(DRY),
        (Some(x), Some(y)) if x.bridge_force_law != y.bridge_force_law => {
            return Err(InputError::new(
                location,
                "the two materials ask for different bridge_force_law values",
                "give both materials the same moisture.bridge_force_law",
            ));
        }
        (Some(x), Some(y)) => {
            (x.bridge_force_law, 0.5 * (x.surface_tension + y.surface_tension), 0.5 * (x.viscosity + y.viscosity))
        }
        (Some(x), None) | (None, Some(x)) => (x.bridge_force_law, x.surface_tension, x.viscosity),
    };
    let angle_of = |m: &Material| m.moisture.as_ref().map(|w| w.contact_angle_deg.to_radians());
    let (theta_a, theta_b) = match (angle_of(a), angle_of(b)) {
        (Some(ta), Some(tb)) => (ta, tb),
        (Some(t), None) | (None, Some(t)) => (t, t),
        (None, None) => unreachable!("a wet pair has a moisture entry"),
    };
    let cos_mean = 0.5 * (theta_a.cos() + theta_b.cos());
    if cos_mean <= 1e-6 {
        return Ok(DRY);
    }
    let asperity = |m: &Material| m.moisture.as_ref().map_or(0.0, |w| w.asperity_height);
    Ok(Bridge {
        law: match liquid.0 {
            BridgeForceLaw::Willett => BRIDGE_WILLETT,
            BridgeForceLaw::Toroidal => BRIDGE_TOROIDAL,
        },
        surface_tension: liquid.1 as f32,
        contact_angle: cos_mean.acos() as f32,
        viscosity: liquid.2 as f32,
        asperity_height: (asperity(a) + asperity(b)) as f32,
    })
}

/// Resolves one pair. Values not given in an `interactions` entry are mixed: restitution and
/// friction coefficients by arithmetic mean, linear stiffness by harmonic mean (equal materials
/// keep their k), Hertz constants by the standard E*/G* sums.
fn resolve_pair(
    a: &Material,
    b: &Material,
    explicit: Option<&Interaction>,
    b_is_wall: bool,
    location: &str,
) -> Result<ContactParams, InputError> {
    let bridge = resolve_bridge(a, b, b_is_wall, location)?;
    let mean = |x: f64, y: f64| 0.5 * (x + y);
    let restitution = explicit.and_then(|i| i.restitution).unwrap_or(mean(a.restitution, b.restitution));
    let friction = explicit.and_then(|i| i.friction).unwrap_or(mean(a.friction, b.friction));
    let rolling_friction =
        explicit.and_then(|i| i.rolling_friction).unwrap_or(mean(a.rolling_friction, b.rolling_friction));
    let ratio = |m: &Material, default: f64| m.tangential_stiffness_ratio.unwrap_or(default);
    let (model, normal_stiffness, tangential_ratio, solver_model) = match (&a.normal_model, &b.normal_model) {
        (NormalModel::Linear { stiffness: k1 }, NormalModel::Linear { stiffness: k2 }) => {
            let k = 2.0 * k1 * k2 / (k1 + k2);
            (MODEL_LINEAR, k, mean(ratio(a, 2.0 / 7.0), ratio(b, 2.0 / 7.0)), restitution::NormalModel::Linear)
        }
        (
            NormalModel::Hertz { youngs_modulus: e1, poisson_ratio: n1 },
            NormalModel::Hertz { youngs_modulus: e2, poisson_ratio: n2 },
        ) => {
            let (e_star, g_star) = hertz_pair(*e1, *n1, *e2, *n2);
            // Mindlin: S_t / S_n = 8 G* sqrt(R* δ) / (2 E* sqrt(R* δ)).
            let mindlin = 4.0 * g_star / e_star;
            (MODEL_HERTZ, e_star, mean(ratio(a, mindlin), ratio(b, mindlin)), restitution::NormalModel::Hertz)
        }
        _ => {
            return Err(InputError::new(
                location,
                "pairs a linear material with a Hertz material",
                "give both materials the same normal_model type",
            ));
        }
    };
    let damping_ratio = damping_ratio_for_restitution(solver_model, restitution).map_err(|e| {
        let shown = crate::output::csv::number_text(restitution);
        InputError::new(location, format!("restitution {shown}: {e}"), "choose a larger restitution")
    })?;
    Ok(ContactParams {
        model,
        normal_stiffness: normal_stiffness as f32,
        tangential_ratio: tangential_ratio as f32,
        damping_ratio: damping_ratio as f32,
        friction: friction as f32,
        rolling_friction: rolling_friction as f32,
        rolling_damping: mean(a.rolling_damping, b.rolling_damping) as f32,
        restitution: restitution as f32,
        bridge_law: bridge.law,
        surface_tension: bridge.surface_tension,
        contact_angle: bridge.contact_angle,
        liquid_viscosity: bridge.viscosity,
        asperity_height: bridge.asperity_height,
    })
}

fn interaction<'a>(case: &'a Case, a: &str, b: &str) -> Option<&'a Interaction> {
    case.interactions
        .iter()
        .find(|i| (i.materials[0] == a && i.materials[1] == b) || (i.materials[0] == b && i.materials[1] == a))
}

/// The contact tables: `particle[i * n + j]` and `wall[i * n_wall + w]`.
pub struct ContactTables {
    pub particle: Vec<ContactParams>,
    pub wall: Vec<ContactParams>,
}

impl ContactTables {
    /// Whether some pair of particle materials has a bridge law (a pair apart can interact).
    pub fn particles_can_bridge(&self) -> bool {
        self.particle.iter().any(|t| t.bridge_law != BRIDGE_NONE)
    }
}

pub fn resolve(case: &Case, file: &str) -> Result<ContactTables, InputError> {
    let mut particle = Vec::new();
    for (na, a) in &case.materials {
        for (nb, b) in &case.materials {
            let location = format!("{file}: materials `{na}` and `{nb}`");
            particle.push(resolve_pair(a, b, interaction(case, na, nb), false, &location)?);
        }
    }
    let mut wall = Vec::new();
    for (na, a) in &case.materials {
        for (nw, w) in &case.wall_materials {
            let location = format!("{file}: material `{na}` on wall material `{nw}`");
            wall.push(resolve_pair(a, w, interaction(case, na, nw), true, &location)?);
        }
    }
    Ok(ContactTables { particle, wall })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_hertz_materials_give_textbook_effective_modulus() {
        let (e_star, g_star) = hertz_pair(1e7, 0.3, 1e7, 0.3);
        assert!((e_star - 1e7 / (2.0 * (1.0 - 0.09))).abs() < 1e-3);
        let g = 1e7 / 2.6;
        assert!((g_star - g / (2.0 * 1.7)).abs() < 1e-3);
    }
}
