//! The liquid-bridge force laws of `granflow::physics::capillary` against an independent f64
//! Young–Laplace solver (`tests/support/young_laplace.rs`), their exact properties, and their WGSL
//! twins (`shaders/capillary.wgsl`) against the CPU.
//!
//! The solver is validated before it is trusted: it reproduces exact catenoid bridges (ΔP = 0,
//! F = 2πσa, built analytically) to 2e-13 (asserted 1e-9); at contact its force tends to the
//! Derjaguin limit 2πR_Dσ cos θ as the volume vanishes, the error falling linearly with the filling
//! angle (-0.39 β for equal spheres at θ = 0); its force is the same at both contact lines and at
//! the neck (the first integral of the equation) to ~1e-12, does not move when the step is halved
//! (~1e-13) or when the profile is shot from the other sphere (~1e-13), all asserted at 1e-10, and
//! a sphere of radius 10⁴ r gives the plane's force to 1.0e-4 (asserted 2e-4).
//!
//! Grid: radius ratios 1, 2, 5 and a plane; V/r³ = 1e-4, 1e-3, 1e-2 (r the smaller radius);
//! θ = 0 and 30°; S/S_c = 0, 0.05, 0.25, 0.5, 0.75, 0.85, S_c = (1 + θ/2) V^{1/3} (the solver has a
//! bridge at every point; most ruptures lie between 0.85 and 0.95 S_c). Measured (release build):
//! - Willett: |F/F_YL - 1| <= 2.95 % where V* = V/R_D³ >= 1e-4 and S <= 0.75 S_c (-2.95 % to
//!   +2.8 %; at contact it is low by 1.1-3.0 %); 44.0 % on the whole grid: the fit drifts high at
//!   V* < 1e-4 away from contact (+34 % for the plane, V/r³ = 1e-4, θ = 30°, 0.75 S_c) and near
//!   rupture (+0.7 % to +8.9 % at 0.85 S_c where V* >= 1e-4, up to +44 % below).
//! - Toroidal: |F/F_YL - 1| <= 2.45 % at contact (S = 0) and <= 6.78 % on the whole grid; it is
//!   always low except one point (+0.75 %, plane, θ = 30°, V/r³ = 1e-2, 0.85 S_c), most at
//!   0.5-0.75 S_c (-5.2 % to -6.8 %), least at contact for small volumes (-0.4 % to -2.5 %).

mod support;
#[path = "support/young_laplace.rs"]
mod young_laplace;

use granflow::physics::capillary::*;
use std::f64::consts::PI;
use std::sync::OnceLock;
use support::gpu_or_skip;
use young_laplace::{Bridge, Partner, Setup, Solver};

/// Water on glass [N/m].
const SIGMA: f64 = 0.072;
/// The smaller radius of every pair [m].
const RADIUS: f64 = 1e-3;

// ---------------------------------------------------------------------------------------------
// The Young–Laplace solver against exact results.

/// An exact ΔP = 0 bridge between equal spheres of radius 1 at gap `separation`: the catenoid
/// y = a cosh((x - x_m)/a) about the mid-plane x_m = 1 + S/2. Returns (θ, V, β1): its contact
/// angle (from its slope where it meets the sphere), its liquid volume and its filling angle.
fn catenoid(a: f64, separation: f64) -> (f64, f64, f64) {
    let xm = 1.0 + 0.5 * separation;
    let f = |x: f64| x * x + (a * ((x - xm) / a).cosh()).powi(2) - 1.0;
    let mut lo = 1.0;
    while f(lo) > 0.0 {
        lo -= 1e-3;
    }
    let x1 = young_laplace::brent(&f, lo, lo + 1e-3, 1e-16).unwrap();
    let u1 = x1 - xm;
    let y1 = a * (u1 / a).cosh();
    let beta1 = y1.atan2(x1);
    let theta = (u1 / a).sinh().atan() + 0.5 * PI - beta1;
    // ∫ π a² cosh²(u/a) du over (u1, -u1), less the two caps of height 1 - x1.
    let h = 1.0 - x1;
    let volume = PI * a * a * (-u1 + 0.5 * a * (-2.0 * u1 / a).sinh()) - 2.0 * PI * h * h * (3.0 - h) / 3.0;
    (theta, volume, beta1)
}

#[test]
fn young_laplace_solver_reproduces_exact_catenoids() {
    for (a, s) in [(0.2, 0.2), (0.15, 0.1), (0.3, 0.3)] {
        let (theta, volume, beta1) = catenoid(a, s);
        let solver =
            Solver::new(Setup { radius: 1.0, partner: Partner::Sphere(1.0), separation: s, contact_angle: theta });
        let b = solver.solve(volume, None).expect("catenoid bridge");
        println!(
            "catenoid a {a} S {s}: θ {:.2}°, V {volume:.3e}: β1 {:+.1e}, P a {:+.1e}, F/(2πa) - 1 {:+.1e}",
            theta.to_degrees(),
            b.filling_angle - beta1,
            b.suction * a,
            b.force() / (2.0 * PI * a) - 1.0
        );
        assert!((b.filling_angle - beta1).abs() < 1e-9, "filling angle {} vs {beta1}", b.filling_angle);
        assert!((b.suction * a).abs() < 1e-9, "ΔP a/σ = {} should vanish", b.suction * a);
        assert!((b.force() / (2.0 * PI * a) - 1.0).abs() < 1e-9, "F {} vs 2πa {}", b.force(), 2.0 * PI * a);
        assert!(b.force_spread() < 1e-10);
    }
}

#[test]
fn young_laplace_solver_tends_to_the_derjaguin_limit_and_is_converged() {
    // At contact and vanishing volume F -> 2π R_D σ cos θ (R_D = 2 r1 r2/(r1 + r2), 2 r1 for a plane),
    // with a first-order correction in the filling angle β: (F/F_D - 1)/β tends to a constant.
    for (partner, rd) in [(Partner::Sphere(1.0), 1.0), (Partner::Sphere(3.0), 1.5), (Partner::Plane, 2.0)] {
        for theta in [0.0, 30f64.to_radians()] {
            let solver = Solver::new(Setup { radius: 1.0, partner, separation: 0.0, contact_angle: theta });
            let limit = 2.0 * PI * rd * theta.cos();
            let slopes: Vec<(f64, f64)> = [1e-6, 1e-7, 1e-8]
                .iter()
                .map(|&v| {
                    let b = solver.solve(v, None).unwrap();
                    ((b.force() / limit - 1.0), b.filling_angle)
                })
                .collect();
            println!("Derjaguin limit {partner:?} θ {:.0}°: (F/F_D - 1, β) {slopes:.5?}", theta.to_degrees());
            let (e7, b7) = slopes[1];
            let (e8, b8) = slopes[2];
            assert!(e8.abs() < 0.005, "{partner:?}: F/F_D - 1 = {e8} at V = 1e-8");
            assert!(((e8 / b8) / (e7 / b7) - 1.0).abs() < 0.02, "error not first order in β: {slopes:?}");
        }
    }
    for theta in [0.0, 0.5] {
        for s in [0.0, 0.05] {
            let setup = |radius, partner| Setup { radius, partner, separation: s, contact_angle: theta };
            let force = |solver: Solver| solver.solve(1e-3, None).unwrap();
            let plane = force(Solver::new(setup(1.0, Partner::Plane)));
            let huge = force(Solver::new(setup(1.0, Partner::Sphere(1e4))));
            let plane_fine = force(Solver::with_steps(setup(1.0, Partner::Plane), 1200.0));
            let pair = force(Solver::new(setup(1.0, Partner::Sphere(2.0))));
            let pair_fine = force(Solver::with_steps(setup(1.0, Partner::Sphere(2.0)), 1200.0));
            let pair_swapped = force(Solver::new(setup(2.0, Partner::Sphere(1.0))));
            let rel = |a: &Bridge, b: &Bridge| a.force() / b.force() - 1.0;
            assert!(rel(&plane, &huge).abs() < 2e-4, "plane vs r2 = 1e4: {}", rel(&plane, &huge));
            assert!(rel(&plane, &plane_fine).abs() < 1e-10, "step halving (plane): {}", rel(&plane, &plane_fine));
            assert!(rel(&pair, &pair_fine).abs() < 1e-10, "step halving (spheres): {}", rel(&pair, &pair_fine));
            assert!(
                rel(&pair, &pair_swapped).abs() < 1e-10,
                "shot from the other sphere: {}",
                rel(&pair, &pair_swapped)
            );
            for b in [&plane, &huge, &pair, &pair_swapped] {
                assert!(b.force_spread() < 1e-10, "contact-line and gorge forces differ by {}", b.force_spread());
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The laws against the solver.

struct Row {
    /// Partner radius in units of RADIUS, 0 for a plane.
    ratio: f64,
    theta_deg: f64,
    /// V / RADIUS³.
    v: f64,
    /// S / S_c.
    frac: f64,
    young_laplace: f64,
    willett: f64,
    toroidal: f64,
}

impl Row {
    /// Willett's dimensionless volume V/R_D³, R_D the Derjaguin radius.
    fn willett_volume(&self) -> f64 {
        let rd = if self.ratio > 0.0 { 2.0 * self.ratio / (1.0 + self.ratio) } else { 2.0 };
        self.v / (rd * rd * rd)
    }
}

/// The Young–Laplace force and the two laws over the grid, solved once for the tests that use it.
fn grid() -> &'static [Row] {
    static GRID: OnceLock<Vec<Row>> = OnceLock::new();
    GRID.get_or_init(|| {
        let start = std::time::Instant::now();
        let mut rows = Vec::new();
        for ratio in [1.0, 2.0, 5.0, 0.0] {
            let partner = if ratio > 0.0 { Partner::Sphere(ratio) } else { Partner::Plane };
            for theta_deg in [0.0f64, 30.0] {
                let theta = theta_deg.to_radians();
                for v in [1e-4f64, 1e-3, 1e-2] {
                    let rupture = (1.0 + 0.5 * theta) * v.cbrt();
                    let mut guess = None;
                    for frac in [0.0, 0.05, 0.25, 0.5, 0.75, 0.85] {
                        let s = frac * rupture;
                        let solver = Solver::new(Setup { radius: 1.0, partner, separation: s, contact_angle: theta });
                        let bridge = solver.solve(v, guess).unwrap_or_else(|| {
                            panic!("no Young–Laplace bridge: ratio {ratio} θ {theta_deg} V {v} S/Sc {frac}")
                        });
                        guess = Some(bridge.filling_angle);
                        let law = |f: fn(f32, f32, f32, f32, f32, f32) -> f32| {
                            f(
                                (v * RADIUS.powi(3)) as f32,
                                (s * RADIUS) as f32,
                                RADIUS as f32,
                                (ratio * RADIUS) as f32,
                                SIGMA as f32,
                                theta as f32,
                            ) as f64
                        };
                        rows.push(Row {
                            ratio,
                            theta_deg,
                            v,
                            frac,
                            young_laplace: bridge.force() * SIGMA * RADIUS,
                            willett: law(willett_force),
                            toroidal: law(toroidal_force),
                        });
                    }
                }
            }
        }
        println!("Young–Laplace grid: {} bridges in {:.1?}", rows.len(), start.elapsed());
        rows
    })
}

/// Prints F_law/F_YL - 1 over the grid, one line per (pair, θ, V), and returns the largest
/// |deviation| over the rows that `keep` selects.
fn deviation_table(name: &str, law: fn(&Row) -> f64, keep: fn(&Row) -> bool) -> f64 {
    println!("{name}: F/F_YL - 1 at S/S_c = 0, 0.05, 0.25, 0.5, 0.75, 0.85 ([] not asserted)");
    let mut worst: f64 = 0.0;
    for chunk in grid().chunks(6) {
        let r = &chunk[0];
        let partner = if r.ratio > 0.0 { format!("r2/r1 {}", r.ratio) } else { "plane".to_string() };
        let mut line =
            format!("  {partner:>9} θ {:>2}° V/r³ {:.0e} (V* {:.1e}):", r.theta_deg, r.v, r.willett_volume());
        for row in chunk {
            let dev = law(row) / row.young_laplace - 1.0;
            if keep(row) {
                worst = worst.max(dev.abs());
                line += &format!(" {:+7.2}%", 100.0 * dev);
            } else {
                line += &format!(" [{:+6.1}%]", 100.0 * dev);
            }
        }
        println!("{line}");
    }
    worst
}

/// Willett et al. (2000) fitted eq. A1 to their Young–Laplace solutions for equal spheres and
/// recommend the Derjaguin radius for unequal ones; their abstract (the part of the paper I could
/// read) finds that recipe "relatively accurate for small bridge volumes and for separation
/// distances excluding those at close-contact and near-rupture". The error figure the paper
/// states could not be found in any source available here. The asserted tolerance, 5 %, is
/// therefore my choice of "a few percent" for a fit in its working range, V* = V/R_D³ >= 1e-4 (the
/// fit degrades below) and S <= 0.75 S_c (away from rupture); measured there: 2.95 %. The whole grid
/// is bounded by its measured 44.0 % (printed in brackets), so a change to the law shows up.
#[test]
fn willett_force_against_young_laplace() {
    let in_range = |r: &Row| r.willett_volume() >= 1e-4 && r.frac <= 0.75;
    let worst = deviation_table("willett_force", |r| r.willett, in_range);
    let everywhere = deviation_table("willett_force, whole grid", |r| r.willett, |_| true);
    println!(
        "willett_force: max |F/F_YL - 1| = {:.2} % (V* >= 1e-4, S <= 0.75 S_c), {:.1} % (whole grid)",
        100.0 * worst,
        100.0 * everywhere
    );
    assert!(worst <= 0.05, "Willett off the Young–Laplace force by {:.2} % in its range", 100.0 * worst);
    assert!(everywhere <= 0.45, "Willett off by {:.1} % somewhere on the grid (measured 44.0 %)", 100.0 * everywhere);
}

/// The toroidal approximation's error is measured, not published: 2.45 % at contact and 6.78 % on
/// the whole grid (0 to 0.85 S_c); asserted with a small margin, 2.6 % and 7.2 %.
#[test]
fn toroidal_force_against_young_laplace() {
    let at_contact = deviation_table("toroidal_force at contact", |r| r.toroidal, |r| r.frac == 0.0);
    let everywhere = deviation_table("toroidal_force", |r| r.toroidal, |_| true);
    println!(
        "toroidal_force: max |F/F_YL - 1| = {:.2} % at contact, {:.2} % on the grid",
        100.0 * at_contact,
        100.0 * everywhere
    );
    assert!(at_contact <= 0.026, "toroidal off by {:.2} % at contact", 100.0 * at_contact);
    assert!(everywhere <= 0.072, "toroidal off by {:.2} % on the grid", 100.0 * everywhere);
}

// ---------------------------------------------------------------------------------------------
// Exact properties.

type Law = fn(f32, f32, f32, f32, f32, f32) -> f32;
const LAWS: [(&str, Law); 2] = [("willett_force", willett_force), ("toroidal_force", toroidal_force)];

#[test]
fn capillary_forces_are_capped_at_overlap_and_vanish_beyond_rupture() {
    let r = RADIUS as f32;
    let sigma = SIGMA as f32;
    for (name, law) in LAWS {
        for partner in [r, 2.0 * r, 5.0 * r, 0.0] {
            for theta in [0.0f32, std::f32::consts::FRAC_PI_6] {
                for v in [1e-4 * r * r * r, 1e-2 * r * r * r] {
                    let contact = law(v, 0.0, r, partner, sigma, theta);
                    assert!(contact > 0.0, "{name}: no force at contact");
                    for overlap in [1e-12, 1e-6 * r, 0.01 * r, 0.2 * r] {
                        // Exactly the contact value, not just close to it.
                        assert_eq!(law(v, -overlap, r, partner, sigma, theta), contact, "{name} at overlap {overlap}");
                    }
                    let rupture = rupture_distance(v, theta);
                    assert!(law(v, 0.999 * rupture, r, partner, sigma, theta) > 0.0, "{name}: lost before rupture");
                    for s in [rupture, 1.0001 * rupture, 2.0 * rupture] {
                        assert_eq!(
                            law(v, s, r, partner, sigma, theta),
                            0.0,
                            "{name} at S = {s} beyond S_c = {rupture}"
                        );
                    }
                    // Monotone: the attraction decays with the gap.
                    let mut last = contact;
                    for k in 1..40 {
                        let f = law(v, 0.025 * k as f32 * rupture, r, partner, sigma, theta);
                        assert!(
                            f <= last * (1.0 + 1e-6),
                            "{name}: force grows with the gap at S/S_c = {}",
                            0.025 * k as f32
                        );
                        last = f;
                    }
                }
                for v in [0.0, -1e-12] {
                    assert_eq!(law(v, 0.0, r, partner, sigma, theta), 0.0, "{name} without liquid");
                    assert_eq!(law(v, -0.1 * r, r, partner, sigma, theta), 0.0, "{name} without liquid");
                }
            }
        }
    }
}

#[test]
fn rupture_distance_is_lians_formula() {
    // S_c = (1 + θ/2) V^{1/3}: 1 mm³ gives 1 mm at θ = 0 and (1 + π/12) mm at 30°.
    let cases = [
        (1e-9f32, 0.0f32, 1e-3f64),
        (1e-9, std::f32::consts::FRAC_PI_6, 1e-3 * (1.0 + PI / 12.0)),
        (8e-12, 0.0, 2e-4),
        (2.7e-14, 1.0, 1.5 * 3e-5),
    ];
    for (v, theta, expected) in cases {
        let got = rupture_distance(v, theta) as f64;
        assert!((got / expected - 1.0).abs() < 1e-6, "S_c({v}, {theta}) = {got}, expected {expected}");
    }
    assert_eq!(rupture_distance(0.0, 0.3), 0.0);
    assert_eq!(rupture_distance(-1e-12, 0.3), 0.0);
}

#[test]
fn bridge_share_values() {
    // The cap of sphere i inside the cone tangent to the partner: (1 - sqrt(1 - (r_j/(r_i + r_j))²))/2.
    let exact = |ri: f64, rj: f64| (1.0 - (1.0 - (rj / (ri + rj)).powi(2)).sqrt()) / 2.0;
    let equal = bridge_share(1e-3, 1e-3) as f64;
    assert!((equal - (1.0 - 3f64.sqrt() / 2.0) / 2.0).abs() < 1e-8, "equal spheres: {equal}");
    assert!((equal - 0.0669873).abs() < 1e-7, "equal spheres: {equal}");
    assert_eq!(bridge_share(1e-3, 0.0), 0.5, "a wall takes half the film");
    for (ri, rj) in [(1.0, 2.0), (2.0, 1.0), (1.0, 0.2), (1.0, 1e-3), (1.0, 1e3), (1.0, 1e6)] {
        let got = bridge_share(ri as f32 * 1e-3, rj as f32 * 1e-3) as f64;
        let want = exact(ri, rj);
        assert!((got / want - 1.0).abs() < 1e-6, "share({ri}, {rj}) = {got}, expected {want}");
    }
    // (1 - sqrt(5)/3)/2 for a partner twice as large.
    assert!((bridge_share(1.0, 2.0) as f64 - (1.0 - 5f64.sqrt() / 3.0) / 2.0).abs() < 1e-7);
    // The wall is the limit of a growing partner.
    assert!((bridge_share(1e-3, 1e3) as f64 - 0.5).abs() < 1e-3);
}

#[test]
fn laws_are_symmetric_in_the_pair_and_continuous_at_the_wall_limit() {
    let r = RADIUS as f32;
    let sigma = SIGMA as f32;
    for theta in [0.0f32, std::f32::consts::FRAC_PI_6] {
        for v in [1e-4 * r * r * r, 1e-2 * r * r * r] {
            let rupture = rupture_distance(v, theta);
            for frac in [0.0f32, 0.3, 0.8] {
                let s = frac * rupture;
                for (name, law) in LAWS {
                    // Both particles of a pair compute the same number (Newton's third law, bitwise).
                    assert_eq!(law(v, s, r, 3.0 * r, sigma, theta), law(v, s, 3.0 * r, r, sigma, theta), "{name}");
                    let wall = law(v, s, r, 0.0, sigma, theta);
                    let huge = law(v, s, r, 1e6 * r, sigma, theta);
                    assert!((huge / wall - 1.0).abs() < 1e-4, "{name}: wall {wall} vs r_j = 1e6 r {huge}");
                }
                let visc = |ri, rj| viscous_bridge_force(v, s, ri, rj, 1e-3, 0.01, 1e-6 * r);
                assert_eq!(visc(r, 3.0 * r), visc(3.0 * r, r));
                assert!((visc(r, 1e6 * r) / visc(r, 0.0) - 1.0).abs() < 1e-4);
            }
        }
    }
}

#[test]
fn laws_stay_finite_and_attractive_on_extreme_inputs() {
    // No infinity or NaN anywhere (the GPU may not have them): tiny and huge bridges, contact angles
    // up to and past 90°, size ratios of 1e-3 to 1e3, deep overlap to far beyond rupture.
    let r = RADIUS as f32;
    for partner in [0.0, 1e-3 * r, 0.5 * r, r, 7.0 * r, 1e3 * r] {
        for theta in [0.0f32, 0.3, 0.8, 1.2, 1.5, std::f32::consts::FRAC_PI_2 - 1e-4, 1.6, 2.5] {
            for v in [1e-15f32, 1e-9, 1e-5, 1e-2, 0.3, 3.0] {
                let volume = v * r * r * r;
                for frac in [-10.0f32, -0.5, 0.0, 1e-6, 0.01, 0.5, 0.99, 1.0, 5.0] {
                    let s = frac * rupture_distance(volume, theta);
                    for (name, law) in LAWS {
                        let f = law(volume, s, r, partner, SIGMA as f32, theta);
                        assert!(f.is_finite() && f >= 0.0, "{name}({volume}, {s}, {r}, {partner}, θ {theta}) = {f}");
                    }
                    let visc = viscous_bridge_force(volume, s, r, partner, 1e-3, -0.3, 1e-6 * r);
                    assert!(visc.is_finite() && visc <= 0.0, "viscous = {visc}");
                }
            }
            assert!(bridge_share(r, partner).is_finite());
        }
    }
}

#[test]
fn toroidal_force_tends_to_the_derjaguin_limit_at_contact() {
    // F -> 2π R_D σ cos θ as V -> 0 at contact, with an error first order in the filling angle
    // β ≈ (2 R_D V/π)^{1/4}/r: bounded by β here.
    let r = RADIUS as f32;
    for (partner, rd) in [(r, RADIUS), (3.0 * r, 1.5 * RADIUS), (0.0, 2.0 * RADIUS)] {
        for theta in [0.0f64, 30f64.to_radians()] {
            for v in [1e-6, 1e-8, 1e-10] {
                let volume = v * RADIUS.powi(3);
                let f = toroidal_force(volume as f32, 0.0, r, partner, SIGMA as f32, theta as f32) as f64;
                let limit = 2.0 * PI * rd * SIGMA * theta.cos();
                let beta = (2.0 * rd * volume / PI).powf(0.25) / RADIUS;
                assert!(
                    (f / limit - 1.0).abs() < beta,
                    "r_j {partner} θ {theta} V {v}: F/F_D - 1 = {}, β {beta}",
                    f / limit - 1.0
                );
            }
        }
    }
}

/// Independent check of the viscous force: the lubrication pressure between the surfaces,
/// dp/dr = -6ηv r/h³ with the gap h(r) = S + r²/(2R*), vanishing at the wetted radius a whose film
/// ∫ 2π r h dr holds the volume, integrated numerically: F = ∫ 2πr p dr = ∫ π r² (6ηv r/h³) dr.
fn reynolds_force(volume: f64, separation: f64, r_eff: f64, viscosity: f64, speed: f64) -> f64 {
    let gap = |r: f64| separation + r * r / (2.0 * r_eff);
    let simpson = |f: &dyn Fn(f64) -> f64, b: f64| {
        let n = 2000;
        let h = b / n as f64;
        (0..=n)
            .map(|k| {
                f(k as f64 * h)
                    * if k == 0 || k == n {
                        1.0
                    } else if k % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    }
            })
            .sum::<f64>()
            * h
            / 3.0
    };
    let film = |a: f64| simpson(&|r| 2.0 * PI * r * gap(r), a) - volume;
    let mut hi = (volume / (PI * separation)).sqrt().min((4.0 * r_eff * volume / PI).powf(0.25)) * 2.0;
    while film(hi) < 0.0 {
        hi *= 2.0;
    }
    let a = young_laplace::brent(&film, 0.0, hi, 1e-15 * hi).unwrap();
    simpson(&|r| PI * r * r * 6.0 * viscosity * speed * r / gap(r).powi(3), a)
}

#[test]
fn viscous_force_is_truncated_reynolds_lubrication() {
    let eta = 1e-3; // water [Pa s]
    let r = RADIUS;
    for (partner, r_eff) in [(r, 0.5 * r), (3.0 * r, 0.75 * r), (0.0, r)] {
        for v in [1e-4, 1e-2] {
            let volume = v * r * r * r;
            for s in [1e-4 * r, 1e-2 * r, 0.1 * r] {
                for speed in [0.01, -0.2] {
                    let f = viscous_bridge_force(
                        volume as f32,
                        s as f32,
                        r as f32,
                        partner as f32,
                        eta as f32,
                        speed as f32,
                        1e-6 * r as f32,
                    ) as f64;
                    let want = reynolds_force(volume, s, r_eff, eta, speed);
                    assert!((f / want - 1.0).abs() < 1e-5, "r_j {partner} V {v} S {s} v {speed}: {f} vs {want}");
                    assert_eq!(f.signum(), speed.signum(), "repulsive approaching, attractive separating");
                }
            }
        }
    }
    // Equal spheres: Pitois et al.'s (3/2)π η R² v/S (1 - 1/sqrt(1 + 2V/(π R S²)))².
    let (volume, s, speed) = (1e-12, 2e-5, 0.05);
    let pitois =
        1.5 * PI * eta * r * r * speed / s * (1.0 - 1.0 / (1.0 + 2.0 * volume / (PI * r * s * s)).sqrt()).powi(2);
    let f = viscous_bridge_force(volume as f32, s as f32, r as f32, r as f32, eta as f32, speed as f32, 1e-9) as f64;
    assert!((f / pitois - 1.0).abs() < 1e-5, "{f} vs Pitois {pitois}");
    // The floor: closer or overlapping, the force is the value at min_separation, exactly.
    let (vol, floor) = (1e-13f32, 1e-6f32);
    let at_floor = viscous_bridge_force(vol, floor, 1e-3, 1e-3, 1e-3, 0.1, floor);
    for s in [0.5 * floor, 0.0, -1e-4] {
        assert_eq!(viscous_bridge_force(vol, s, 1e-3, 1e-3, 1e-3, 0.1, floor), at_floor);
    }
    // Opposes the motion: the sign flips exactly with the speed; no liquid, no force.
    assert_eq!(
        viscous_bridge_force(vol, 1e-5, 1e-3, 2e-3, 1e-3, -0.1, floor),
        -viscous_bridge_force(vol, 1e-5, 1e-3, 2e-3, 1e-3, 0.1, floor)
    );
    assert_eq!(viscous_bridge_force(0.0, 1e-5, 1e-3, 2e-3, 1e-3, 0.1, floor), 0.0);
    // Full Reynolds (6π η R*² v/S) when the bridge is much wider than the gap.
    let wide = viscous_bridge_force(1e-7, 1e-6, 1e-3, 0.0, 1e-3, 0.1, 1e-7) as f64;
    assert!((wide / (6.0 * PI * 1e-3 * 1e-6 * 0.1 / 1e-6) - 1.0).abs() < 1e-3);
}

// ---------------------------------------------------------------------------------------------
// The WGSL twins.

const CHECK_KERNEL: &str = r#"
struct CapillaryCase {
    volume: f32,
    separation: f32,
    radius: f32,
    partner_radius: f32,
    surface_tension: f32,
    contact_angle: f32,
    viscosity: f32,
    approach_speed: f32,
}

@group(0) @binding(0) var<storage, read> cases: array<CapillaryCase>;
@group(0) @binding(1) var<storage, read_write> results: array<f32>;

@compute @workgroup_size(64)
fn check(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&cases) {
        return;
    }
    let c = cases[i];
    let o = 6u * i;
    results[o] = rupture_distance(c.volume, c.contact_angle);
    results[o + 1u] = bridge_share(c.radius, c.partner_radius);
    results[o + 2u] = willett_force(c.volume, c.separation, c.radius, c.partner_radius, c.surface_tension, c.contact_angle);
    results[o + 3u] = toroidal_force(c.volume, c.separation, c.radius, c.partner_radius, c.surface_tension, c.contact_angle);
    results[o + 4u] = viscous_bridge_force(c.volume, c.separation, c.radius, c.partner_radius, c.viscosity,
                                           c.approach_speed, 1e-6 * c.radius);
    results[o + 5u] = derjaguin_radius(c.radius, c.partner_radius);
}
"#;

/// The WGSL functions against their CPU twins on 2,000 random bridges (pairs, walls, overlaps,
/// gaps up to 1.2 S_c). The two sides do the same operations; differences come from the GPU's
/// transcendental functions (pow, log, exp, atan, sin, cos) and fused multiply-adds. Measured on
/// lavapipe (llvmpipe, LLVM 15), largest relative differences: rupture_distance 9.4e-7,
/// willett_force 4.1e-6, toroidal_force 1.4e-5 below 0.8 S_c and 3.2e-5 above, bridge_share,
/// viscous_bridge_force and derjaguin_radius bitwise equal. Asserted: 4e-6, 2e-5, 2e-5 / 1e-4,
/// 1e-6.
#[test]
fn wgsl_twins_match_the_cpu() {
    let Some(ctx) = gpu_or_skip() else { return };
    println!("{}", ctx.describe());
    let mut rng = granflow::world::sizes::Rng::new(7);
    let mut cases: Vec<[f32; 8]> = Vec::new();
    while cases.len() < 2000 {
        let radius = rng.range(2e-4, 5e-3) as f32;
        let partner = match cases.len() % 4 {
            0 => 0.0,
            1 => radius,
            _ => radius * rng.range(0.2, 5.0) as f32,
        };
        let volume = (10f64.powf(rng.range(-5.0, -1.5)) * (radius as f64).powi(3)) as f32;
        let theta = rng.range(0.0, 0.8) as f32;
        let rupture = rupture_distance(volume, theta);
        let s = rng.range(-0.3, 1.2) as f32 * rupture;
        // Keep clear of the rupture cut, where one ulp of pow decides between F and 0.
        if ((s - rupture) / rupture).abs() < 1e-3 {
            continue;
        }
        let speed = rng.range(-0.5, 0.5) as f32;
        cases.push([volume, s, radius, partner, 0.072, theta, 1e-3, speed]);
    }
    let input = ctx.storage("cases", &cases);
    let output = ctx.storage("results", &vec![0f32; 6 * cases.len()]);
    let source = format!("{}\n{CHECK_KERNEL}", granflow::gpu::shaders::CAPILLARY);
    let pipeline = ctx.pipeline("capillary_check", &source, "check");
    let bind = ctx.bind(&pipeline, &[&input, &output]);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    granflow::gpu::context::dispatch(&mut encoder, &pipeline, &bind, cases.len() as u32);
    ctx.queue.submit([encoder.finish()]);
    let gpu: Vec<f32> = ctx.read(&output, 6 * cases.len()).expect("read-back");
    let names = [
        "rupture_distance",
        "bridge_share",
        "willett_force",
        "toroidal_force",
        "viscous_bridge_force",
        "derjaguin_radius",
    ];
    let tolerance = [4e-6, 1e-6, 2e-5, 2e-5, 1e-6, 1e-6];
    let mut worst = [0f64; 7];
    for (i, c) in cases.iter().enumerate() {
        let [volume, s, radius, partner, sigma, theta, eta, speed] = *c;
        let cpu = [
            rupture_distance(volume, theta),
            bridge_share(radius, partner),
            willett_force(volume, s, radius, partner, sigma, theta),
            toroidal_force(volume, s, radius, partner, sigma, theta),
            viscous_bridge_force(volume, s, radius, partner, eta, speed, 1e-6 * radius),
            derjaguin_radius(radius, partner),
        ];
        for k in 0..6 {
            let (a, b) = (cpu[k] as f64, gpu[6 * i + k] as f64);
            let rel = if a == b { 0.0 } else { (a - b).abs() / a.abs().max(b.abs()) };
            // Near rupture the toroidal solution nears the fold of its volume curve (dV/dβ -> 0),
            // which magnifies last-bit differences in V.
            let near_rupture = k == 3 && s > 0.8 * rupture_distance(volume, theta);
            let k_worst = if near_rupture { 6 } else { k };
            worst[k_worst] = worst[k_worst].max(rel);
            let tolerance = if near_rupture { 1e-4 } else { tolerance[k] };
            assert!(rel <= tolerance, "{}: CPU {a} vs GPU {b} for {c:?}", names[k]);
        }
    }
    let names_printed = names.iter().copied().chain(["toroidal_force beyond 0.8 S_c"]);
    println!(
        "largest CPU-GPU relative differences: {}",
        names_printed.zip(worst).map(|(n, w)| format!("{n} {w:.1e}")).collect::<Vec<_>>().join(", ")
    );
}
