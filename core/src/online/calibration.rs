//! A region's radius scale learnt from outcomes by online quantile tracking: the P part of
//! conformal PID control (Angelopoulos, Candès & Tibshirani 2023), which is adaptive conformal
//! inference (Gibbs & Candès 2021) run on the score's quantile instead of the level.
//!
//! The score of an outcome is `s = ln(d / r)`: the log of its Mahalanobis distance `d` from the
//! served mean over the region's fitted radius `r`, clipped to `[ln min_scale, ln max_scale]`.
//! The tracker serves the radius `r · e^q` and after each outcome steps
//! `q ← q + η (miss − α)`, where `miss = 1{s > q_served}` and `α = 1 − level`.
//!
//! The step decays with the cell's outcomes, `η_n = max(η, η₀ / √(n + 1))`: large while the
//! cell knows nothing of its site, small once it does.
//!
//! Guarantee (Angelopoulos et al. 2023, Prop. 1; with decaying steps Angelopoulos, Barber &
//! Bates 2024, Thm. 1; the argument of Gibbs & Candès 2021, Prop. 4.1): for **any** sequence
//! of outcomes, adversarial and delayed ones included, `q` stays within
//! `[ln min_scale − η₀, ln max_scale + η₀]`, and so after `T` outcomes the share of misses is
//! within `(ln(max_scale / min_scale) + 2η₀) / (η T)` of `α`. The bound is of the
//! clipped score: where more than `α` of a site's distances lie beyond `max_scale` times the
//! fitted radius, the scale saturates there and the region under-covers (visible in the
//! share inside). State: one `f64`; step: at most `η₀` per outcome.

use serde::{Deserialize, Serialize};

/// One region's scale (the log of the factor on its fitted radius).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ScaleTracker {
    pub log_scale: f64,
}

impl ScaleTracker {
    /// The factor the fitted radius is served with.
    pub fn scale(&self) -> f64 {
        self.log_scale.exp()
    }

    /// One outcome: the distance `d` (Mahalanobis units) of the truth from the served mean, the
    /// region's fitted radius, the scale that was served with the prediction and the target
    /// `level`. Returns whether the truth fell inside the served region.
    pub fn update(
        &mut self,
        d: f64,
        fitted: f64,
        served_scale: f64,
        level: f64,
        rate: f64,
        (min_scale, max_scale): (f64, f64),
    ) {
        let (lo, hi) = (min_scale.ln(), max_scale.ln());
        let score = if fitted > 0.0 && d.is_finite() {
            (d / fitted).ln().clamp(lo, hi)
        } else if d > 0.0 || d.is_nan() {
            hi
        } else {
            lo
        };
        let miss = if score > served_scale.ln() { 1.0 } else { 0.0 };
        // Steps are at most 1 (validated), so clipping the iterate one unit past the score's
        // bounds never binds for a tracker fed only by this update; it bounds a state read
        // from a file.
        self.log_scale = (self.log_scale + rate * (miss - (1.0 - level))).clamp(lo - 1.0, hi + 1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distances of a Gaussian that is `spread` times wider than the model thinks: its true
    /// 2σ quantile sits at `spread` times the fitted radius 2.
    fn distances(spread: f64, n: usize) -> Vec<f64> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        (0..n)
            .map(|_| {
                // |z| of a 2-D standard normal: Rayleigh, sqrt(-2 ln U).
                let u: f64 = rng.random::<f64>().max(1e-300);
                spread * (-2.0 * u.ln()).sqrt()
            })
            .collect()
    }

    #[test]
    fn the_share_inside_converges_to_the_level_and_the_scale_to_the_spread() {
        for spread in [0.5, 1.0, 1.8] {
            let mut t = ScaleTracker::default();
            let mut inside = 0usize;
            let d = distances(spread, 20_000);
            for (i, &d) in d.iter().enumerate() {
                let served = t.scale();
                let hit = d <= 2.0 * served;
                t.update(d, 2.0, served, 0.865, 0.05, (0.25, 4.0));
                if i >= 10_000 && hit {
                    inside += 1;
                }
            }
            let share = inside as f64 / 10_000.0;
            assert!((share - 0.865).abs() < 0.01, "spread {spread}: {share}");
            assert!(
                (t.scale() / spread - 1.0).abs() < 0.15,
                "spread {spread}: scale {}",
                t.scale()
            );
        }
    }

    #[test]
    fn the_scale_is_bounded_whatever_the_outcomes() {
        let mut t = ScaleTracker::default();
        for _ in 0..10_000 {
            let s = t.scale();
            t.update(f64::INFINITY, 2.0, s, 0.865, 0.05, (0.25, 4.0));
        }
        assert!(t.scale() <= 4.0 * 0.05f64.exp() + 1e-12, "{}", t.scale());
        for _ in 0..10_000 {
            let s = t.scale();
            t.update(0.0, 2.0, s, 0.865, 0.05, (0.25, 4.0));
        }
        assert!(
            t.scale() >= 0.25 * (-0.05f64).exp() - 1e-12,
            "{}",
            t.scale()
        );
    }
}
