//! Moist material stands steeper: a loose column of 5 mm spheres (random, not touching) between two
//! close side walls falls and spreads forward on a floor, dry and moist. Every moist heap (0.2, 1
//! and 5 wt %) stands steeper than the dry one, and the 5 wt % one steeper than the 0.2 wt % one,
//! by margins beyond the scatter of heaps under new draws of sizes and positions.

mod support;

use granflow::stepper::Stepper;
use serde_json::json;
use support::*;

/// Final slope tan α of the spread column with `wt` % water (None: dry) on spheres with 50 µm
/// asperities.
fn heap_slope(wt: Option<f64>, seed: u64) -> f64 {
    let plane = |name: &str, point: [f64; 3], normal: [f64; 3]| json!({"name": name, "material": "w", "shape": {"type": "plane", "point": point, "normal": normal}});
    let walls = json!([
        plane("floor", [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        plane("back", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        plane("side0", [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        plane("side1", [0.0, 0.0165, 0.0], [0.0, -1.0, 0.0]),
    ]);
    let mut case = base_case(linear_material(2e4, 0.3, 0.5, 0.1), [0.0, 0.0, -9.81], walls, 0.05);
    case["domain"] = json!({"min": [-0.01, -0.01, -0.01], "max": [0.3, 0.0265, 0.12]});
    case["particle_sets"][0]["size"] = json!({"type": "uniform", "min": 0.0045, "max": 0.0055});
    case["particle_sets"][0]["fill"] = json!({"min": [0.0, 0.0, 0.0], "max": [0.04, 0.0165, 0.11], "arrangement": "random", "count": 300, "seed": seed});
    if let Some(wt) = wt {
        case["materials"]["m"]["moisture"] =
            json!({"water_content_wt_pct": wt, "contact_angle_deg": 10.0, "asperity_height": 5e-5});
    }
    let world = world(&case);
    let mut s = granflow::cpu::CpuStepper::new(world.clone(), granflow::cpu::initial_state(&world), 2);
    let steps = (0.6 / world.params.dt) as usize;
    let mut totals = granflow::record::Totals::default();
    for _ in 0..steps {
        s.step(&mut totals).expect("no blow-up");
    }
    let p = &s.state().particles;
    let height = p.position.iter().map(|x| x.z + x.w).fold(0.0f32, f32::max);
    let runout = p.position.iter().map(|x| x.x + x.w).fold(0.0f32, f32::max);
    let ke = p.kinetic_energy();
    // A heap against the back wall is a right triangle of legs H and L, whose centroid lies at
    // (L/3, H/3): tan α = H/L = z̄/x̄, an estimate from every sphere, not from the farthest one.
    let n = p.len() as f64;
    let mean_x = p.position.iter().map(|x| x.x as f64).sum::<f64>() / n;
    let mean_z = p.position.iter().map(|x| x.z as f64).sum::<f64>() / n;
    println!(
        "{}: {} spheres, height {height:.4} m, run-out {runout:.4} m (H/L = {:.3}), centroid ({mean_x:.4}, {mean_z:.4}) m: tan α = {:.3}, KE left {ke:.2e} J",
        wt.map_or("dry".to_string(), |w| format!("{w} wt %")),
        p.len(),
        height / runout,
        mean_z / mean_x
    );
    mean_z / mean_x
}

/// Draws of sizes and positions (fill seeds) per moisture level.
const DRAWS: u64 = 3;

/// One heap is one draw (dry over six fills: σ = 0.024), so the levels are compared by their means
/// over three fills, by more than twice the standard error of a difference of two means, from the
/// scatter of single heaps about their level's mean pooled over the levels: every moist level
/// steeper than dry, and 5 wt % steeper than 0.2 wt %. The steps from 0.2 to 1 wt % and from 1 to
/// 5 wt % (measured 0.065 and 0.061 in the sixteenth sitting, 0.033 and 0.065 in the
/// twenty-second, after a change that moved only the last bits of wall distances) are at most
/// about that margin, so three fills cannot resolve them: they are printed, not asserted. The asperities
/// keep touching surfaces apart, so the force at contact grows with the bridge volume
/// (S⁺ = (h/2) sqrt(R/V) falls) and levels off once V ≫ R h² (Halsey & Levine 1998); on smooth
/// spheres Willett's force at contact, 2πRσ e^{f1(V*)}, changes little with the volume.
#[test]
fn moist_heap_stands_steeper_and_more_moisture_steeper_still() {
    let levels = [None, Some(0.2), Some(1.0), Some(5.0)];
    let slopes = levels.map(|wt| (1..=DRAWS).map(|seed| heap_slope(wt, seed)).collect::<Vec<f64>>());
    let stats = slopes.each_ref().map(|draws| mean_and_deviation(draws));
    let means = stats.map(|(mean, _)| mean);
    // Pooled over the levels, each of DRAWS heaps: the root of the mean variance.
    let scatter = (stats.iter().map(|(_, deviation)| deviation * deviation).sum::<f64>() / levels.len() as f64).sqrt();
    let margin = 2.0 * scatter * (2.0 / DRAWS as f64).sqrt();
    println!(
        "tan α over {DRAWS} fills: dry {:.3}, 0.2 / 1 / 5 wt % {:.3} / {:.3} / {:.3}; one heap's scatter {scatter:.3}, \
         margin {margin:.3}",
        means[0], means[1], means[2], means[3]
    );
    for (level, mean) in ["0.2 wt %", "1 wt %", "5 wt %"].iter().zip(&means[1..]) {
        assert!(*mean > means[0] + margin, "{level} stands steeper than dry by the margin");
    }
    assert!(means[3] > means[1] + margin, "5 wt % stands steeper than 0.2 wt % by the margin");
}
