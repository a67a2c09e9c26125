//! An independent f64 solution of the axisymmetric Young–Laplace equation for a pendular liquid
//! bridge between a sphere and a second sphere or a plane, at a given gap, contact angle and liquid
//! volume (no gravity). It shares nothing with `granflow::physics::capillary`.
//!
//! Geometry: the axis of symmetry is x; sphere 1 (radius r1) is centred at the origin, the partner
//! sphere (radius r2) at x = d = r1 + S + r2, or the plane is x = r1 + S. The meridian (x(s), y(s)) is
//! parametrised by arclength s with tangent angle ψ:
//!
//!   dx/ds = cos ψ,  dy/ds = sin ψ,  dψ/ds = cos ψ / y + P,
//!
//! the Young–Laplace equation σ(1/R1 + 1/R2) = p_liquid - p_gas with P = (p_gas - p_liquid)/σ
//! (suction, > 0 for a concave bridge). It starts at the contact line on sphere 1, filling angle β1:
//! (x, y) = r1 (cos β1, sin β1), ψ = β1 + θ - π/2 (the contact-angle condition), and is integrated
//! with classic RK4 until it meets the partner at the contact angle θ. That end condition is
//! written so that it stays smooth when the meniscus grazes the partner (θ = 0): at a profile point
//! with tangent ψ, the partner sphere the profile would meet there at angle θ has filling angle
//! β2 = π/2 - θ - ψ, so the profile ends where its height reaches r2 sin β2 = r2 cos(θ + ψ) (for a
//! plane, where ψ reaches π/2 - θ), and the residual is the distance between the true centre of
//! the partner (or the plane) and that sphere's (>= 0); a profile that crosses the partner's
//! surface first reports its contact-angle mismatch there (<= 0), which vanishes at the same root.
//! The liquid volume is ∫ π y² dx along the profile less the spherical caps of the solids inside
//! it. The two conditions (end residual, volume) are solved for (β1, P) by nested Brent root
//! finding: the largest root in P for a given β1 (`top_root_bracket`; below it lie unphysical
//! profiles), then β1 for the volume on the stable branch, reached by stepping down from a fat
//! bridge (a guess from the previous separation makes a continuation).
//!
//! The axial force F(s) = 2π σ y cos ψ + π σ y² P is a first integral of the equation; the solver
//! reports it at the first contact line, at the neck (ψ = 0, the gorge method) and at the second
//! contact line, whose agreement measures the integration error.

#![allow(dead_code)]

use std::f64::consts::{FRAC_PI_2, PI};

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Partner {
    Sphere(f64),
    Plane,
}

#[derive(Clone, Copy, Debug)]
pub struct Setup {
    /// Radius of the sphere the profile starts from [m].
    pub radius: f64,
    pub partner: Partner,
    /// Surface gap S >= 0 [m].
    pub separation: f64,
    /// Contact angle θ on both solids [rad].
    pub contact_angle: f64,
}

/// A converged bridge. Forces are per unit surface tension (F/σ, in metres).
#[derive(Clone, Copy, Debug)]
pub struct Bridge {
    pub filling_angle: f64,
    pub partner_filling_angle: f64,
    /// P = (p_gas - p_liquid)/σ [1/m].
    pub suction: f64,
    pub volume: f64,
    pub force_contact: f64,
    pub force_partner: f64,
    pub force_gorge: Option<f64>,
    pub neck_radius: Option<f64>,
    pub steps: usize,
}

impl Bridge {
    /// The gorge value (the contact-line value where the profile has no neck).
    pub fn force(&self) -> f64 {
        self.force_gorge.unwrap_or(self.force_contact)
    }

    /// Largest relative disagreement between the force evaluations.
    pub fn force_spread(&self) -> f64 {
        let f = [self.force_contact, self.force_partner, self.force_gorge.unwrap_or(self.force_contact)];
        let max = f.iter().cloned().fold(f64::MIN, f64::max);
        let min = f.iter().cloned().fold(f64::MAX, f64::min);
        (max - min) / max.abs()
    }
}

type State = [f64; 4]; // x, y, ψ, ∫ π y² dx

fn derivative(s: &State, p: f64) -> State {
    let (sin, cos) = s[2].sin_cos();
    [cos, sin, cos / s[1] + p, PI * s[1] * s[1] * cos]
}

fn rk4(s: &State, h: f64, p: f64) -> State {
    let add = |a: &State, k: &State, f: f64| [a[0] + f * k[0], a[1] + f * k[1], a[2] + f * k[2], a[3] + f * k[3]];
    let k1 = derivative(s, p);
    let k2 = derivative(&add(s, &k1, 0.5 * h), p);
    let k3 = derivative(&add(s, &k2, 0.5 * h), p);
    let k4 = derivative(&add(s, &k3, h), p);
    let mut out = *s;
    for i in 0..4 {
        out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

enum Shot {
    /// The end condition met before the partner: residual >= 0 (the partner is further away).
    End { end: State, partner_filling_angle: f64, residual: f64, neck: Option<f64>, steps: usize },
    /// The profile crossed the partner's surface first: residual = r1 (ψ - ψ_target) <= 0 there, the
    /// contact-angle mismatch, which vanishes at the root with the End residual.
    Crossed { residual: f64 },
    /// The profile ran into the axis or turned back towards sphere 1: P far too small.
    Low,
}

/// Solver resolution: RK4 steps per axial gap at the contact line (the profile is about π/2 gaps
/// long, so ~940 steps).
pub const STEPS_PER_GAP: f64 = 600.0;

pub struct Solver {
    pub setup: Setup,
    pub steps_per_gap: f64,
    /// Last converged (β1, P), the starting point of the next inner solve.
    last: std::cell::Cell<Option<(f64, f64)>>,
}

impl Solver {
    pub fn new(setup: Setup) -> Solver {
        Solver { setup, steps_per_gap: STEPS_PER_GAP, last: std::cell::Cell::new(None) }
    }

    pub fn with_steps(setup: Setup, steps_per_gap: f64) -> Solver {
        Solver { setup, steps_per_gap, last: std::cell::Cell::new(None) }
    }

    fn centre_distance(&self, r2: f64) -> f64 {
        self.setup.radius + self.setup.separation + r2
    }

    /// Signed distance of a point outside the partner (> 0) to its surface, and its rate along the
    /// profile.
    fn partner_distance(&self, s: &State) -> (f64, f64) {
        let (sin, cos) = s[2].sin_cos();
        match self.setup.partner {
            Partner::Sphere(r2) => {
                let dx = s[0] - self.centre_distance(r2);
                let dist = dx.hypot(s[1]);
                (dist - r2, (dx * cos + s[1] * sin) / dist)
            }
            Partner::Plane => (self.setup.radius + self.setup.separation - s[0], -cos),
        }
    }

    /// Axial gap between the two surfaces at the height of the contact line on sphere 1.
    fn gap(&self, beta1: f64) -> f64 {
        let r1 = self.setup.radius;
        let (x1, y1) = (r1 * beta1.cos(), r1 * beta1.sin());
        let far = match self.setup.partner {
            Partner::Sphere(r2) if y1 < r2 => self.centre_distance(r2) - (r2 * r2 - y1 * y1).sqrt(),
            Partner::Sphere(r2) => self.centre_distance(r2),
            Partner::Plane => r1 + self.setup.separation,
        };
        far - x1
    }

    /// The end condition along the profile, smooth through grazing contact (θ = 0). At a profile
    /// point with tangent ψ, the partner that the profile would meet there at the contact angle has
    /// filling angle β2 = π/2 - θ - ψ; for a sphere of radius r2 that point lies at height
    /// r2 sin β2 = r2 cos(θ + ψ), so the profile ends where e = y - r2 cos(θ + ψ) turns positive, and
    /// the miss is the distance between the true centre and that sphere's, x + r2 cos β2. For a
    /// plane the profile ends where ψ reaches π/2 - θ, and the miss is the plane's distance.
    /// Returns (e, de/ds).
    fn end_condition(&self, s: &State, p: f64) -> (f64, f64) {
        let theta = self.setup.contact_angle;
        let psi_rate = s[2].cos() / s[1] + p;
        match self.setup.partner {
            Partner::Sphere(r2) => {
                (s[1] - r2 * (theta + s[2]).cos(), s[2].sin() + r2 * (theta + s[2]).sin() * psi_rate)
            }
            Partner::Plane => (s[2] - (FRAC_PI_2 - theta), psi_rate),
        }
    }

    /// Newton on the step fraction τ in [0, h] for q(rk4(start, τ)) = 0.
    fn locate(
        &self,
        start: &State,
        h: f64,
        p: f64,
        q: &dyn Fn(&State) -> (f64, f64),
        q0: f64,
        q1: f64,
    ) -> (f64, State) {
        let mut tau = (h * q0 / (q0 - q1)).clamp(0.0, h);
        let mut s = rk4(start, tau, p);
        for _ in 0..8 {
            let (value, rate) = q(&s);
            if rate == 0.0 {
                break;
            }
            let next = (tau - value / rate).clamp(0.0, h);
            if (next - tau).abs() <= 1e-15 * h {
                break;
            }
            tau = next;
            s = rk4(start, tau, p);
        }
        (tau, s)
    }

    fn shoot(&self, beta1: f64, p: f64) -> Shot {
        let r1 = self.setup.radius;
        let theta = self.setup.contact_angle;
        let mut s: State = [r1 * beta1.cos(), r1 * beta1.sin(), beta1 + theta - FRAC_PI_2, 0.0];
        let h = self.gap(beta1) / self.steps_per_gap;
        let max_steps = (50.0 * self.steps_per_gap) as usize;
        let mut neck = None;
        let mut e0 = self.end_condition(&s, p).0;
        let mut g0 = self.partner_distance(&s).0;
        for n in 1..=max_steps {
            let next = rk4(&s, h, p);
            if !next.iter().all(|v| v.is_finite()) || next[1] <= 0.0 || next[2] <= -FRAC_PI_2 {
                return Shot::Low;
            }
            if s[2] < 0.0 && next[2] >= 0.0 {
                let rate = |st: &State| (st[2], st[2].cos() / st[1] + p);
                neck = Some(self.locate(&s, h, p, &rate, s[2], next[2]).1[1]);
            }
            let e1 = self.end_condition(&next, p).0;
            let g1 = self.partner_distance(&next).0;
            // The first step leaves e = 0 for equal spheres at θ = 0 (sphere 1 mirrored): the end
            // is a crossing from below.
            let ended =
                (e0 < 0.0 && e1 >= 0.0).then(|| self.locate(&s, h, p, &|st: &State| self.end_condition(st, p), e0, e1));
            let crossed = (g1 <= 0.0).then(|| self.locate(&s, h, p, &|st: &State| self.partner_distance(st), g0, g1));
            match (ended, crossed) {
                (Some((t_end, end)), c) if c.is_none_or(|(t_cross, _)| t_end <= t_cross) => {
                    let beta2 = FRAC_PI_2 - theta - end[2];
                    let (residual, beta2) = match self.setup.partner {
                        Partner::Sphere(r2) => (self.centre_distance(r2) - (end[0] + r2 * beta2.cos()), beta2),
                        Partner::Plane => (r1 + self.setup.separation - end[0], 0.0),
                    };
                    return Shot::End { end, partner_filling_angle: beta2, residual, neck, steps: n };
                }
                (_, Some((_, at))) => {
                    let target = match self.setup.partner {
                        Partner::Sphere(r2) => FRAC_PI_2 - at[1].atan2(self.centre_distance(r2) - at[0]) - theta,
                        Partner::Plane => FRAC_PI_2 - theta,
                    };
                    return Shot::Crossed { residual: r1 * (at[2] - target).min(0.0) };
                }
                _ => {}
            }
            if next[2] >= FRAC_PI_2 {
                return Shot::Low;
            }
            s = next;
            e0 = e1;
            g0 = g1;
        }
        Shot::Low
    }

    /// Miss distance of the profile, increasing with P (a more curved profile ends sooner).
    fn residual(&self, beta1: f64, p: f64) -> f64 {
        match self.shoot(beta1, p) {
            Shot::End { residual, .. } | Shot::Crossed { residual } => residual,
            Shot::Low => -10.0 * self.setup.radius,
        }
    }

    /// The bridge with filling angle β1 on sphere 1 that meets the partner at the contact angle,
    /// or None where no profile does.
    pub fn bridge_at(&self, beta1: f64) -> Option<Bridge> {
        let r1 = self.setup.radius;
        let theta = self.setup.contact_angle;
        let y1 = r1 * beta1.sin();
        let gap = self.gap(beta1);
        let scale = 1.0 / gap + 1.0 / y1;
        let p0 = match self.last.get() {
            Some((b, p)) if (b - beta1).abs() < 0.2 * beta1 => p,
            _ => 2.0 * theta.cos() / gap - 1.0 / y1,
        };
        let f = |p: f64| self.residual(beta1, p);
        let (lo, hi) = top_root_bracket(&f, p0, 0.02 * scale)?;
        let root = brent(&f, lo, hi, 1e-14 * scale)?;
        // Brent may stop on the crossing side of the root: step onto the end side.
        let (p, shot) = (0..4)
            .map(|k| root + k as f64 * 1e-14 * scale)
            .map(|p| (p, self.shoot(beta1, p)))
            .find(|(_, shot)| matches!(shot, Shot::End { .. }))?;
        match shot {
            Shot::End { end, partner_filling_angle, residual, neck, steps } if residual.abs() < 1e-10 * r1 => {
                self.last.set(Some((beta1, p)));
                let (h1, h2) = match self.setup.partner {
                    Partner::Sphere(r2) => {
                        (r1 * (1.0 - beta1.cos()), Some((r2, r2 * (1.0 - partner_filling_angle.cos()))))
                    }
                    Partner::Plane => (r1 * (1.0 - beta1.cos()), None),
                };
                let mut volume = end[3] - PI * h1 * h1 * (3.0 * r1 - h1) / 3.0;
                if let Some((r2, h2)) = h2 {
                    volume -= PI * h2 * h2 * (3.0 * r2 - h2) / 3.0;
                }
                let axial = |y: f64, psi: f64| 2.0 * PI * y * psi.cos() + PI * y * y * p;
                Some(Bridge {
                    filling_angle: beta1,
                    partner_filling_angle,
                    suction: p,
                    volume,
                    force_contact: axial(y1, beta1 + theta - FRAC_PI_2),
                    force_partner: axial(end[1], end[2]),
                    force_gorge: neck.map(|y0| axial(y0, 0.0)),
                    neck_radius: neck,
                    steps,
                })
            }
            _ => None,
        }
    }

    /// The stable bridge of liquid volume `volume`, searched from filling angle `guess` (the
    /// Derjaguin estimate when None), or None where none exists (beyond rupture).
    pub fn solve(&self, volume: f64, guess: Option<f64>) -> Option<Bridge> {
        let r1 = self.setup.radius;
        let derjaguin = match self.setup.partner {
            Partner::Sphere(r2) => 2.0 * r1 * r2 / (r1 + r2),
            Partner::Plane => 2.0 * r1,
        };
        // Thin film: V = π a⁴ / (2 R) at contact.
        let estimate = ((2.0 * derjaguin * volume / PI).powf(0.25) / r1).min(0.9).asin();
        let limit = 0.98 * (FRAC_PI_2 - self.setup.contact_angle);
        let mut beta_hi = guess.unwrap_or(estimate).min(limit);
        let g = |beta: f64| self.bridge_at(beta).map_or(-volume, |b| b.volume - volume);
        let mut g_hi = g(beta_hi);
        let mut tries = 0;
        while g_hi < 0.0 {
            if beta_hi >= limit || tries > 40 {
                return None;
            }
            beta_hi = (beta_hi * 1.1).min(limit);
            g_hi = g(beta_hi);
            tries += 1;
        }
        let mut beta_lo = beta_hi * 0.93;
        tries = 0;
        while g(beta_lo) > 0.0 {
            beta_hi = beta_lo;
            beta_lo *= 0.93;
            tries += 1;
            if tries > 200 {
                return None;
            }
        }
        let beta = brent(&g, beta_lo, beta_hi, 1e-14 * beta_hi)?;
        let bridge = self.bridge_at(beta)?;
        ((bridge.volume - volume).abs() <= 1e-9 * volume).then_some(bridge)
    }
}

/// A bracket of the largest root of the inner residual f(P), searched from p0. Above that root f
/// grows with P; below it lies a well of negative values (profiles crossing the partner), and below
/// the well, for small P, positive values again that belong to no physical bridge. Descending from
/// above finds the root; a first step that makes f grow means p0 lies below the well, so the search
/// climbs through the well instead. A positive minimum passed without a sign change means there is
/// no bridge at this filling angle (beyond the fold that ends the stable branch).
fn top_root_bracket(f: &dyn Fn(f64) -> f64, p0: f64, step0: f64) -> Option<(f64, f64)> {
    let f0 = f(p0);
    if f0 > 0.0 {
        let (mut p, mut fp, mut step) = (p0, f0, step0);
        for i in 0..60 {
            let q = p - step;
            let fq = f(q);
            if fq <= 0.0 {
                return Some((q, p));
            }
            if fq > fp {
                if i == 0 {
                    break;
                }
                return None;
            }
            (p, fp) = (q, fq);
            step *= 1.5;
        }
    }
    let (mut p, mut fp, mut step) = (p0, f0, step0);
    let mut seen_negative = f0 <= 0.0;
    for _ in 0..80 {
        let q = p + step;
        let fq = f(q);
        if fq <= 0.0 {
            seen_negative = true;
        } else if seen_negative {
            return Some((p, q));
        } else if fq > fp {
            return None;
        }
        (p, fp) = (q, fq);
        step *= 1.5;
    }
    None
}

/// Brent's root finder on a bracket [a, b] with f(a) f(b) <= 0 (Brent 1973, as in Numerical
/// Recipes' zbrent), to an absolute tolerance `tol` on x.
pub fn brent(f: &dyn Fn(f64) -> f64, a: f64, b: f64, tol: f64) -> Option<f64> {
    let (mut a, mut b, mut c) = (a, b, b);
    let (mut fa, mut fb) = (f(a), f(b));
    if fa * fb > 0.0 {
        return None;
    }
    let mut fc = fb;
    let (mut d, mut e) = (b - a, b - a);
    for _ in 0..200 {
        if fb * fc > 0.0 {
            c = a;
            fc = fa;
            d = b - a;
            e = d;
        }
        if fc.abs() < fb.abs() {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        let tol1 = 2.0 * f64::EPSILON * b.abs() + 0.5 * tol;
        let xm = 0.5 * (c - b);
        if xm.abs() <= tol1 || fb == 0.0 {
            return Some(b);
        }
        if e.abs() >= tol1 && fa.abs() > fb.abs() {
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * xm * s;
                q = 1.0 - s;
            } else {
                let qq = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * xm * qq * (qq - r) - (b - a) * (r - 1.0));
                q = (qq - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            }
            p = p.abs();
            let min1 = 3.0 * xm * q - (tol1 * q).abs();
            let min2 = (e * q).abs();
            if 2.0 * p < min1.min(min2) {
                e = d;
                d = p / q;
            } else {
                d = xm;
                e = d;
            }
        } else {
            d = xm;
            e = d;
        }
        a = b;
        fa = fb;
        b += if d.abs() > tol1 { d } else { tol1.copysign(xm) };
        fb = f(b);
    }
    None
}
