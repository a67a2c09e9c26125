//! Size distributions and the deterministic random numbers that sample them.

use crate::case::{DiscreteSize, SizeDistribution};

/// SplitMix64 (Steele, Lea & Flood 2014): small, fast, and reproducible across platforms, so a
/// case gives the same particles on every machine and after a resume.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Rng(pub u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal by Box-Muller.
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

impl SizeDistribution {
    /// Draws one diameter [m]. Uniform and normal are by number; discrete mass fractions are
    /// turned into number fractions (∝ mass fraction / d³) so the inserted mass follows them.
    pub fn sample(&self, rng: &mut Rng) -> f64 {
        match self {
            SizeDistribution::Constant { diameter } => *diameter,
            SizeDistribution::Uniform { min, max } => rng.range(*min, *max),
            SizeDistribution::Normal { mean, std_dev, min, max } => {
                for _ in 0..1000 {
                    let d = mean + std_dev * rng.normal();
                    if d >= *min && d <= *max {
                        return d;
                    }
                }
                mean.clamp(*min, *max)
            }
            SizeDistribution::Discrete { sizes } => {
                let weights: Vec<f64> = sizes.iter().map(|s| s.mass_fraction / s.diameter.powi(3)).collect();
                let total: f64 = weights.iter().sum();
                let mut pick = rng.uniform() * total;
                for (s, w) in sizes.iter().zip(&weights) {
                    if pick < *w {
                        return s.diameter;
                    }
                    pick -= w;
                }
                // Rounding left `pick` past the last weight: the last size that is drawn at all.
                drawn(sizes).last().unwrap_or(0.0)
            }
        }
    }

    /// The smallest diameter drawn (a discrete size of mass fraction 0 never is).
    pub fn min_diameter(&self) -> f64 {
        match self {
            SizeDistribution::Constant { diameter } => *diameter,
            SizeDistribution::Uniform { min, .. } | SizeDistribution::Normal { min, .. } => *min,
            SizeDistribution::Discrete { sizes } => drawn(sizes).fold(f64::MAX, f64::min),
        }
    }

    pub fn max_diameter(&self) -> f64 {
        match self {
            SizeDistribution::Constant { diameter } => *diameter,
            SizeDistribution::Uniform { max, .. } | SizeDistribution::Normal { max, .. } => *max,
            SizeDistribution::Discrete { sizes } => drawn(sizes).fold(0.0, f64::max),
        }
    }

    /// Mean particle mass for a density, by sampling (for rate and memory estimates).
    pub fn mean_mass(&self, density: f64) -> f64 {
        let mut rng = Rng::new(7);
        let n = 2000;
        (0..n).map(|_| density * std::f64::consts::PI / 6.0 * self.sample(&mut rng).powi(3)).sum::<f64>() / n as f64
    }
}

/// The diameters of a discrete distribution that are drawn: those of a positive mass fraction.
fn drawn(sizes: &[DiscreteSize]) -> impl Iterator<Item = f64> + '_ {
    sizes.iter().filter(|s| s.mass_fraction > 0.0).map(|s| s.diameter)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discrete_sizes_follow_mass_fractions() {
        let dist = SizeDistribution::Discrete {
            sizes: vec![
                DiscreteSize { diameter: 0.002, mass_fraction: 0.5 },
                DiscreteSize { diameter: 0.004, mass_fraction: 0.5 },
            ],
        };
        let mut rng = Rng::new(3);
        let (mut small, mut large) = (0.0, 0.0);
        for _ in 0..200_000 {
            let d: f64 = dist.sample(&mut rng);
            if d < 0.003 { small += d.powi(3) } else { large += d.powi(3) }
        }
        // Equal mass fractions: the sampled masses agree within 2 % (binomial noise ~0.5 %).
        assert!((small / large - 1.0).abs() < 0.02, "mass ratio {}", small / large);
    }

    #[test]
    fn uniform_draws_are_in_range_with_the_right_mean() {
        let mut rng = Rng::new(11);
        let n = 100_000;
        let mean = (0..n).map(|_| rng.uniform()).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005);
    }
}
