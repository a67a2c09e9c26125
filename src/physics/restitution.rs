//! Damping ratio ↔ coefficient of restitution for the clipped normal contact of `contact.rs`.
//!
//! The contact pushes with F = max(0, F_e(δ) + c δ̇), c = 2 ζ sqrt(m* S), S = dF_e/dδ: linear
//! F_e = k δ (S = k, thesis eqs 2.14-2.15) or Hertz F_e = 4/3 E* sqrt(R*) δ^{3/2} (S = 2 E* sqrt(R* δ),
//! the LIGGGHTS/EDEM Hertz-Mindlin dashpot with ζ = sqrt(5/6) |β|). The clipping stops the dashpot
//! from pulling: on the way out the force reaches zero while δ > 0, the body then coasts and the contact
//! ends when δ is back to 0. The textbook ζ of [`textbook_damping_ratio`] assumes a dashpot that pulls,
//! so the simulator needs the ζ of [`damping_ratio_for_restitution`] instead.
//!
//! **Scaling.** With x = δ/δ₀, τ = t v0/δ₀ and δ₀ = v0 sqrt(m*/k) (linear) or the undamped Hertz peak
//! overlap δ₀ = (15 m* v0² / (16 E* sqrt(R*)))^{2/5}, the impact x'' = -F/m* from x = 0, x' = 1 reads
//! linear x'' = -max(0, x + 2ζ x'), Hertz x'' = -max(0, 5/4 x^{3/2} + 2ζ sqrt(15/8) x^{1/4} x'),
//! so e depends on ζ alone and contact time and peak overlap scale with δ₀/v0 and δ₀ (checked against
//! direct dimensional integrations in the tests).
//!
//! **Method and accuracy.** Adaptive Dormand–Prince 5(4), error per step ≤ 1e-12 of the largest |δ|,
//! |δ̇| of the current phase (compression, rebound), which also resolves the x^{1/4} singularity at first
//! touch. Peak and force-zero instants are located by bisecting the length of a step taken from the
//! start of the step that crossed them; the free flight after the force vanished is exact. Results
//! match the closed forms below to 1e-9 relative for ζ from 0.01 to 1000 (the unit tests), and
//! tightening the tolerance to 1e-14 changes none by more than 1e-10 relative.
//!
//! **Linear closed form** (Schwager & Pöschel 2007, Granular Matter 9:465, rewritten): with
//! τ_m = arccos ζ / sqrt(1-ζ²) (ζ < 1), 1 (ζ = 1), arccosh ζ / sqrt(ζ²-1) (ζ > 1), the time of peak
//! overlap in units of sqrt(m*/k), e = exp(-2 ζ τ_m), δ_max = sqrt(e) v0 sqrt(m*/k) and
//! t_c = (2 τ_m + 2 ζ) sqrt(m*/k). For small ζ this is the textbook exp(-π ζ / sqrt(1-ζ²)) times the
//! clipping factor exp(2 ζ arcsin ζ / sqrt(1-ζ²)) ≈ 1 + 2ζ²; the textbook ζ for e = 0.5 achieves
//! e = 0.550283.
//!
//! **Hertz maps onto linear** (Antypov & Elliott 2011, EPL 94:50004): u = x^{5/4} and ds = 5/4 x^{1/4} dτ
//! turn the Hertz impact into the linear one with ζ_linear = sqrt(6/5) ζ_Hertz, du/ds = dx/dτ, and
//! F_Hertz = 5/4 x^{1/4} F_linear, so the clipping instant maps too. Hence e_Hertz(ζ) =
//! e_linear(sqrt(6/5) ζ) exactly, the Hertz ζ for any e is sqrt(5/6) times the linear one (the origin of
//! LIGGGHTS' factor, whose ζ = sqrt(5/6) |β| also achieves 0.550283 for e = 0.5) and δ_max = e^{2/5} δ₀.
//! The contact time has no such closed form (the map stretches time) and is integrated.
//!
//! **Range.** e(ζ) decreases strictly for both models (closed form; checked on 500-point grids from ζ = 0
//! to e = 0.01) and has no floor: e → 0 as ζ → ∞, as e ≈ 1/(4ζ²) (linear), 5/(24ζ²) (Hertz). Below
//! e^{-2} = 0.1353 a linear contact must be overdamped (ζ > 1; critical damping gives exactly e^{-2});
//! e = 0.01 takes ζ = 4.806942 (linear) or 4.388117 (Hertz). The inversion searches ζ ≤ 1024 and
//! reports an error for e ∉ (0, 1] or e below e(1024) = 2.384e-7 (linear), 1.987e-7 (Hertz).
//!
//! | e   | ζ linear | ζ Hertz  | ζ textbook |
//! |-----|----------|----------|------------|
//! | 0.1 | 1.243188 | 1.134870 | 0.591155   |
//! | 0.3 | 0.497239 | 0.453915 | 0.357857   |
//! | 0.5 | 0.255276 | 0.233034 | 0.215454   |
//! | 0.7 | 0.122215 | 0.111566 | 0.112808   |
//! | 0.9 | 0.034265 | 0.031280 | 0.033518   |

use std::f64::consts::PI;

/// The normal spring of a contact.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NormalModel {
    /// F = k δ + c δ̇, tangent stiffness S = k.
    Linear,
    /// F = 4/3 E* sqrt(R*) δ^{3/2} + c δ̇, tangent stiffness S = 2 E* sqrt(R* δ).
    Hertz,
}

/// One head-on impact of the clipped contact, starting at first touch with approach speed v0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpactProfile {
    /// e = -δ̇_exit / v0.
    pub restitution: f64,
    /// From first touch until δ is back to 0 (the free flight after the force vanished included), in s.
    pub contact_time: f64,
    /// Peak overlap δ_max, in m.
    pub max_overlap: f64,
}

/// Dormand–Prince error allowed per step, relative to the largest |δ| and |δ̇| of the current phase.
const INTEGRATION_TOLERANCE: f64 = 1e-12;

/// Largest damping ratio the inversion searches; it bounds the smallest restitution it returns.
const MAX_DAMPING_RATIO: f64 = 1024.0;

/// ζ = -ln e / sqrt(π² + ln² e) (thesis eqs 2.14-2.15): exact for a linear dashpot that may pull,
/// i.e. without the clipping the simulator applies.
pub fn textbook_damping_ratio(restitution: f64) -> f64 {
    let log_restitution = restitution.ln();
    -log_restitution / (PI * PI + log_restitution * log_restitution).sqrt()
}

/// Restitution the clipped contact achieves with damping ratio ζ ≥ 0.
pub fn achieved_restitution(model: NormalModel, damping_ratio: f64) -> f64 {
    dimensionless_impact(model, damping_ratio, INTEGRATION_TOLERANCE).restitution
}

/// The damping ratio ζ for which the clipped contact achieves `restitution` e ∈ (0, 1], by bisection on
/// the monotonic e(ζ) (see the module doc); e = 1 gives exactly 0.
pub fn damping_ratio_for_restitution(model: NormalModel, restitution: f64) -> Result<f64, String> {
    if !(restitution > 0.0 && restitution <= 1.0) {
        return Err(format!("the coefficient of restitution must lie in (0, 1], got {restitution}"));
    }
    if restitution == 1.0 {
        return Ok(0.0);
    }
    let (mut lower, mut upper) = (0.0, 1.0);
    while achieved_restitution(model, upper) > restitution {
        if upper >= MAX_DAMPING_RATIO {
            return Err(format!(
                "{model:?} contacts reach restitution {restitution:e} only with a damping ratio above \
                 {MAX_DAMPING_RATIO} (which gives {:.3e})",
                achieved_restitution(model, upper)
            ));
        }
        lower = upper;
        upper *= 2.0;
    }
    while upper - lower > 1e-13 * upper {
        let middle = 0.5 * (lower + upper);
        if achieved_restitution(model, middle) > restitution {
            lower = middle;
        } else {
            upper = middle;
        }
    }
    Ok(0.5 * (lower + upper))
}

/// Restitution, contact duration and peak overlap of a head-on impact at speed `v0` of the clipped
/// contact with effective mass `m_eff`, `stiffness` (k for Linear, E* for Hertz) and `r_eff` (R*, Hertz
/// only), scaled from the dimensionless solution.
pub fn impact_profile(
    model: NormalModel,
    damping_ratio: f64,
    m_eff: f64,
    stiffness: f64,
    r_eff: f64,
    v0: f64,
) -> ImpactProfile {
    let positive = |x: f64| x.is_finite() && x > 0.0;
    assert!(positive(m_eff) && positive(stiffness) && positive(v0), "m_eff, stiffness and v0 must be > 0");
    let overlap_scale = match model {
        // δ = v0 sqrt(m*/k) x, t = sqrt(m*/k) τ
        NormalModel::Linear => v0 * (m_eff / stiffness).sqrt(),
        // Undamped peak overlap (energy balance 1/2 m* v0² = 8/15 E* sqrt(R*) δ^{5/2}), t = δ_max/v0 τ
        NormalModel::Hertz => {
            assert!(positive(r_eff), "r_eff must be > 0 for Hertz contacts");
            (15.0 * m_eff * v0 * v0 / (16.0 * stiffness * r_eff.sqrt())).powf(0.4)
        }
    };
    let unit = dimensionless_impact(model, damping_ratio, INTEGRATION_TOLERANCE);
    ImpactProfile {
        restitution: unit.restitution,
        contact_time: unit.contact_time * overlap_scale / v0,
        max_overlap: unit.max_overlap * overlap_scale,
    }
}

/// The impact in units where v0 = 1 and the overlap scale is that of `impact_profile`:
/// linear x'' = -max(0, x + 2ζ x'); Hertz x'' = -max(0, 5/4 x^{3/2} + 2ζ sqrt(15/8) x^{1/4} x').
fn dimensionless_impact(model: NormalModel, damping_ratio: f64, tolerance: f64) -> ImpactProfile {
    assert!(damping_ratio.is_finite() && damping_ratio >= 0.0, "damping ratio must be ≥ 0, got {damping_ratio}");
    match model {
        NormalModel::Linear => integrate_impact(|x, v| x + 2.0 * damping_ratio * v, 1.0, 1.0, tolerance),
        NormalModel::Hertz => {
            let damping = 2.0 * damping_ratio * (15.0f64 / 8.0).sqrt();
            let hertz = |x: f64, v: f64| {
                let root = x.sqrt();
                1.25 * x * root + damping * root.sqrt() * v
            };
            integrate_impact(hertz, 1.0, 1.0, tolerance)
        }
    }
}

/// [overlap δ, overlap rate δ̇]
type State = [f64; 2];

/// Integrates δ̈ = -max(0, F(δ, δ̇)/m*) from δ = 0, δ̇ = v0 with adaptive Dormand–Prince 5(4), where
/// `force_per_mass` is the unclipped F/m* for δ > 0 and `time_scale` only sets the first trial step.
/// Once the force has vanished on the way out it stays zero (F/m* is increasing in δ and δ̇ for δ̇ < 0:
/// the body coasts while both fall), so the exit speed is δ̇ at that instant and the remaining free
/// flight to δ = 0 is added exactly. Both events (δ̇ = 0 and F = 0) are located by bisecting the length of
/// a Dormand–Prince step taken from the start of the step that crossed them.
fn integrate_impact(
    force_per_mass: impl Fn(f64, f64) -> f64,
    v0: f64,
    time_scale: f64,
    tolerance: f64,
) -> ImpactProfile {
    let derivative = |[x, v]: State| {
        // Apart (δ ≤ 0) there is no contact. The clip only acts in bisection trials past the release,
        // where it keeps them physical: accepted steps end at the release.
        let force = if x > 0.0 { force_per_mass(x, v).max(0.0) } else { 0.0 };
        [v, -force]
    };
    // Positive while the contact pushes; continuous through δ = 0, where the undamped force vanishes.
    let release_indicator = |[x, v]: State| if x > 0.0 { force_per_mass(x, v) } else { x };
    let mut state = [0.0, v0];
    let mut time = 0.0;
    let mut step = 1e-6 * time_scale;
    let mut largest = [0.0, v0.abs()];
    let mut max_overlap = None;
    for _ in 0..1_000_000 {
        let (next, error) = dormand_prince_step(&derivative, state, step);
        let error_norm =
            (0..2).map(|i| error[i].abs() / (tolerance * largest[i].max(next[i].abs()))).fold(0.0, f64::max);
        // Standard step-size control for a 5th-order local error (Hairer, Nørsett & Wanner, II.4).
        let step_factor = (0.9 * error_norm.powf(-0.2)).clamp(0.2, 5.0);
        if error_norm > 1.0 {
            step *= step_factor;
            continue;
        }
        largest = [largest[0].max(next[0].abs()), largest[1].max(next[1].abs())];
        match max_overlap {
            None if next[1] <= 0.0 => {
                let (to_peak, peak) = locate_event(&derivative, state, step, |[_, v]| v);
                max_overlap = Some(peak[0]);
                // Rebound speeds are O(e): measure their error against the rebound, not against v0.
                largest = [peak[0], peak[1].abs()];
                (time, state) = (time + to_peak, peak);
                continue;
            }
            Some(peak_overlap) if release_indicator(next) <= 0.0 => {
                let (to_release, [x, v]) = locate_event(&derivative, state, step, release_indicator);
                return ImpactProfile {
                    restitution: -v / v0,
                    contact_time: time + to_release + x.max(0.0) / -v,
                    max_overlap: peak_overlap,
                };
            }
            _ => {}
        }
        (time, state) = (time + step, next);
        step *= step_factor;
    }
    panic!("impact integration did not reach separation in 10^6 steps");
}

/// Shortest sub-step from `state` after which `indicator` is no longer positive, given that it is
/// positive at `state` and not after `step`; returns its length and the state it reaches.
fn locate_event(
    derivative: &impl Fn(State) -> State,
    state: State,
    step: f64,
    indicator: impl Fn(State) -> f64,
) -> (f64, State) {
    let (mut before, mut after) = (0.0, step);
    while after - before > 1e-15 * step {
        let middle = 0.5 * (before + after);
        if indicator(dormand_prince_step(derivative, state, middle).0) > 0.0 {
            before = middle;
        } else {
            after = middle;
        }
    }
    (after, dormand_prince_step(derivative, state, after).0)
}

/// Dormand & Prince (1980) RK5(4)7M tableau, row i giving stage i + 2 from the slopes before it; the last
/// row is also the 5th-order solution (first same as last).
#[rustfmt::skip]
const DORMAND_PRINCE_STAGES: [&[f64]; 6] = [
    &[1.0 / 5.0],
    &[3.0 / 40.0, 9.0 / 40.0],
    &[44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0],
    &[19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0],
    &[9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0],
    &[35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
];

/// 5th- minus 4th-order weights.
#[rustfmt::skip]
const DORMAND_PRINCE_ERROR: [f64; 7] = [
    71.0 / 57600.0, 0.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0,
];

/// One step: the 5th-order state and its local error estimate.
fn dormand_prince_step(derivative: &impl Fn(State) -> State, state: State, step: f64) -> (State, State) {
    let advance = |base: State, weights: &[f64], slopes: &[State]| {
        weights
            .iter()
            .zip(slopes)
            .fold(base, |[x, v], (weight, [dx, dv])| [x + step * weight * dx, v + step * weight * dv])
    };
    let mut slopes = [[0.0; 2]; 7];
    slopes[0] = derivative(state);
    for (row, weights) in DORMAND_PRINCE_STAGES.iter().enumerate() {
        slopes[row + 1] = derivative(advance(state, weights, &slopes[..=row]));
    }
    let fifth_order = advance(state, DORMAND_PRINCE_STAGES[5], &slopes);
    (fifth_order, advance([0.0; 2], &DORMAND_PRINCE_ERROR, &slopes))
}

#[cfg(test)]
mod tests {
    use super::*;

    const MODELS: [NormalModel; 2] = [NormalModel::Linear, NormalModel::Hertz];

    fn assert_relative(actual: f64, expected: f64, tolerance: f64, what: &str) {
        let error = (actual / expected - 1.0).abs();
        assert!(error <= tolerance, "{what}: {actual} vs {expected} (relative error {error:.2e})");
    }

    /// Peak time τ_m of the linear contact in units of sqrt(m*/k) (see the module doc).
    fn linear_peak_time(damping_ratio: f64) -> f64 {
        let z = damping_ratio;
        if z < 1.0 {
            z.acos() / (1.0 - z * z).sqrt()
        } else if z == 1.0 {
            1.0
        } else {
            z.acosh() / (z * z - 1.0).sqrt()
        }
    }

    #[test]
    fn both_models_match_their_closed_forms_in_all_damping_regimes() {
        for linear_damping_ratio in [0.01, 0.1, 0.3, 0.7, 0.99, 1.0, 1.01, 2.0, 10.0, 1000.0] {
            let peak_time = linear_peak_time(linear_damping_ratio);
            let restitution = (-2.0 * linear_damping_ratio * peak_time).exp();
            let linear = dimensionless_impact(NormalModel::Linear, linear_damping_ratio, INTEGRATION_TOLERANCE);
            let what = format!("linear ζ = {linear_damping_ratio}");
            assert_relative(linear.restitution, restitution, 1e-9, &what);
            assert_relative(linear.max_overlap, restitution.sqrt(), 1e-9, &what);
            assert_relative(linear.contact_time, 2.0 * peak_time + 2.0 * linear_damping_ratio, 1e-9, &what);
            let hertz_damping_ratio = (5.0f64 / 6.0).sqrt() * linear_damping_ratio;
            let hertz = dimensionless_impact(NormalModel::Hertz, hertz_damping_ratio, INTEGRATION_TOLERANCE);
            let what = format!("Hertz ζ = {hertz_damping_ratio}");
            assert_relative(hertz.restitution, restitution, 1e-9, &what);
            assert_relative(hertz.max_overlap, restitution.powf(0.4), 1e-9, &what);
        }
    }

    #[test]
    fn integration_converges_with_tolerance() {
        for model in MODELS {
            for damping_ratio in [0.05, 0.5, 3.0, 300.0] {
                let coarse = dimensionless_impact(model, damping_ratio, INTEGRATION_TOLERANCE);
                let fine = dimensionless_impact(model, damping_ratio, 1e-14);
                let what = format!("{model:?} ζ = {damping_ratio}");
                assert_relative(coarse.restitution, fine.restitution, 1e-10, &what);
                assert_relative(coarse.contact_time, fine.contact_time, 1e-10, &what);
                assert_relative(coarse.max_overlap, fine.max_overlap, 1e-10, &what);
            }
        }
    }

    #[test]
    fn undamped_linear_is_half_a_harmonic_oscillation() {
        let (m_eff, k, v0) = (0.25, 4e5, 1.5);
        let impact = impact_profile(NormalModel::Linear, 0.0, m_eff, k, 0.0, v0);
        assert_relative(impact.restitution, 1.0, 1e-10, "e");
        assert_relative(impact.contact_time, PI * (m_eff / k).sqrt(), 1e-9, "t_c");
        assert_relative(impact.max_overlap, v0 * (m_eff / k).sqrt(), 1e-9, "δ_max");
    }

    #[test]
    fn undamped_hertz_matches_hertz_theory() {
        let (m_eff, e_star, r_eff, v0) = (2e-3, 5e7, 2.5e-3, 0.8);
        let impact = impact_profile(NormalModel::Hertz, 0.0, m_eff, e_star, r_eff, v0);
        let max_overlap = (15.0 * m_eff * v0 * v0 / (16.0 * e_star * r_eff.sqrt())).powf(0.4);
        assert_relative(impact.restitution, 1.0, 1e-10, "e");
        assert_relative(impact.max_overlap, max_overlap, 1e-9, "δ_max");
        assert_relative(impact.contact_time, 2.94328 * max_overlap / v0, 1e-5, "t_c");
        // 2 ∫₀¹ dx / sqrt(1 - x^{5/2}) = 4/5 Γ(2/5) Γ(1/2) / Γ(9/10)
        assert_relative(impact.contact_time, 2.9432751843247047 * max_overlap / v0, 1e-9, "t_c exact");
    }

    #[test]
    fn dimensional_impacts_scale_to_the_dimensionless_one() {
        let damping_ratio = 0.3;
        for (m_eff, e_star, r_eff, v0) in [(1e-3, 1e8, 1e-3, 1.0), (0.5, 2e10, 0.05, 0.1), (2e-6, 5e6, 2e-4, 7.0)] {
            let hertz = |overlap: f64, rate: f64| {
                let tangent_stiffness = 2.0 * e_star * (r_eff * overlap).sqrt();
                let elastic = 4.0 / 3.0 * e_star * r_eff.sqrt() * overlap.powf(1.5);
                (elastic + 2.0 * damping_ratio * (m_eff * tangent_stiffness).sqrt() * rate) / m_eff
            };
            let direct = integrate_impact(hertz, v0, 1e-3, INTEGRATION_TOLERANCE);
            let scaled = impact_profile(NormalModel::Hertz, damping_ratio, m_eff, e_star, r_eff, v0);
            let what = format!("Hertz m* = {m_eff}, E* = {e_star}, R* = {r_eff}, v0 = {v0}");
            assert_relative(direct.restitution, achieved_restitution(NormalModel::Hertz, damping_ratio), 1e-9, &what);
            assert_relative(direct.contact_time, scaled.contact_time, 1e-9, &what);
            assert_relative(direct.max_overlap, scaled.max_overlap, 1e-9, &what);
        }
        for (m_eff, k, v0) in [(1e-3, 1e4, 1.0), (0.5, 3e7, 0.1), (2e-6, 50.0, 7.0)] {
            let linear =
                |overlap: f64, rate: f64| (k * overlap + 2.0 * damping_ratio * (m_eff * k).sqrt() * rate) / m_eff;
            let direct = integrate_impact(linear, v0, 1e-3, INTEGRATION_TOLERANCE);
            let scaled = impact_profile(NormalModel::Linear, damping_ratio, m_eff, k, 0.0, v0);
            let what = format!("linear m* = {m_eff}, k = {k}, v0 = {v0}");
            assert_relative(direct.restitution, achieved_restitution(NormalModel::Linear, damping_ratio), 1e-9, &what);
            assert_relative(direct.contact_time, scaled.contact_time, 1e-9, &what);
            assert_relative(direct.max_overlap, scaled.max_overlap, 1e-9, &what);
        }
    }

    #[test]
    fn weak_linear_damping_approaches_the_undamped_oscillator_decay() {
        // Relative excess over exp(-πζ/sqrt(1-ζ²)) is exp(2ζ arcsin ζ / sqrt(1-ζ²)) - 1 ≈ 2ζ².
        for damping_ratio in [1e-3, 1e-2, 3e-2] {
            let oscillator = (-PI * damping_ratio / (1.0 - damping_ratio * damping_ratio).sqrt()).exp();
            let excess = achieved_restitution(NormalModel::Linear, damping_ratio) / oscillator - 1.0;
            let expected = 2.0 * damping_ratio * damping_ratio;
            assert!((excess / expected - 1.0).abs() < 0.05, "ζ = {damping_ratio}: excess {excess:.3e}");
        }
    }

    #[test]
    fn textbook_damping_ratio_overshoots_the_restitution_once_clipped() {
        let textbook = textbook_damping_ratio(0.5);
        assert_relative(textbook, 0.215453762, 1e-8, "textbook ζ");
        let linear = achieved_restitution(NormalModel::Linear, textbook);
        assert!((linear - 0.550283).abs() < 1e-6, "linear achieved {linear}");
        let liggghts = achieved_restitution(NormalModel::Hertz, (5.0f64 / 6.0).sqrt() * textbook);
        assert!((liggghts - 0.550283).abs() < 1e-6, "Hertz achieved {liggghts}");
    }

    #[test]
    fn restitution_decreases_strictly_down_to_one_percent() {
        for (model, damping_ratio_at_one_percent) in [(NormalModel::Linear, 4.806942), (NormalModel::Hertz, 4.388117)] {
            let mut previous = achieved_restitution(model, 0.0);
            for i in 1..=500 {
                let damping_ratio = damping_ratio_at_one_percent * i as f64 / 500.0;
                let restitution = achieved_restitution(model, damping_ratio);
                assert!(restitution < previous, "{model:?} e({damping_ratio}) = {restitution} ≥ {previous}");
                previous = restitution;
            }
            assert!((previous - 0.01).abs() < 1e-7, "{model:?} e at the end of the grid {previous}");
        }
        assert_relative(achieved_restitution(NormalModel::Linear, 1.0), (-2.0f64).exp(), 1e-10, "critical");
    }

    #[test]
    fn damping_ratio_round_trips() {
        for model in MODELS {
            for restitution in [0.05, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0] {
                let damping_ratio = damping_ratio_for_restitution(model, restitution).unwrap();
                let achieved = achieved_restitution(model, damping_ratio);
                assert!((achieved - restitution).abs() < 1e-9, "{model:?} e = {restitution}: {achieved}");
            }
        }
    }

    #[test]
    fn damping_ratio_table_of_the_module_doc() {
        let table = [
            (0.1, 1.243188, 1.134870, 0.591155),
            (0.3, 0.497239, 0.453915, 0.357857),
            (0.5, 0.255276, 0.233034, 0.215454),
            (0.7, 0.122215, 0.111566, 0.112808),
            (0.9, 0.034265, 0.031280, 0.033518),
        ];
        for (restitution, linear, hertz, textbook) in table {
            let linear_computed = damping_ratio_for_restitution(NormalModel::Linear, restitution).unwrap();
            let hertz_computed = damping_ratio_for_restitution(NormalModel::Hertz, restitution).unwrap();
            assert!((linear_computed - linear).abs() < 1e-6, "linear e = {restitution}: {linear_computed}");
            assert!((hertz_computed - hertz).abs() < 1e-6, "Hertz e = {restitution}: {hertz_computed}");
            assert!((textbook_damping_ratio(restitution) - textbook).abs() < 1e-6, "textbook e = {restitution}");
        }
    }

    #[test]
    fn unreachable_restitutions_are_errors() {
        for model in MODELS {
            assert_eq!(damping_ratio_for_restitution(model, 1.0), Ok(0.0));
            for restitution in [0.0, -0.5, 1.5, f64::NAN, 1e-7] {
                assert!(damping_ratio_for_restitution(model, restitution).is_err(), "{model:?} e = {restitution}");
            }
            // Just above the floor e(1024) = 2.384e-7 (linear), 1.987e-7 (Hertz).
            assert!(damping_ratio_for_restitution(model, 2.5e-7).unwrap() < MAX_DAMPING_RATIO);
        }
        assert_relative(achieved_restitution(NormalModel::Linear, MAX_DAMPING_RATIO), 2.384170e-7, 1e-5, "floor");
        assert_relative(achieved_restitution(NormalModel::Hertz, MAX_DAMPING_RATIO), 1.986810e-7, 1e-5, "floor");
    }
}
