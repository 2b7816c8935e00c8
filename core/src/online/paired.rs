//! Is one predictor better than another on the same outcomes, by a margin, with confidence at
//! any time? A time-uniform confidence sequence on the mean of paired differences: the
//! predictable plug-in empirical-Bernstein confidence sequence of Waudby-Smith & Ramdas
//! ("Estimating means of bounded random variables by betting", JRSS-B 2024, Thm. 2).
//!
//! Each outcome gives `d = (1 − margin) · e_a − e_b` (m): positive when `b`'s error beats
//! `a`'s by more than the margin. `d` is clipped to `[−clip, clip]` and mapped to
//! `x = (d + clip) / (2 clip) ∈ [0, 1]`. The sequence `C_t` covers the (conditional) mean of
//! `x` at **every** `t` at once with probability ≥ 1 − α, so a decision taken the first time
//! `C_t` lies above ½ (b better by the margin) is a sequential test of level α, however often
//! it is looked at: no correction for peeking is needed. Caveat: the guarantee is for a common
//! conditional mean; outcomes of one track's consecutive steps are dependent, which the
//! martingale argument allows, but a mean that drifts (the site changes) is covered only on
//! average. State: nine `f64`s; step: O(1).

use serde::{Deserialize, Serialize};

/// The running sums of the sequence.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PairedTest {
    pub n: u64,
    sum_x: f64,
    sum_sq_dev: f64,
    sum_lambda: f64,
    sum_lambda_x: f64,
    sum_v_psi: f64,
    /// Plain sums of the two errors (m), for what is reported.
    pub sum_a: f64,
    pub sum_b: f64,
}

/// `ψ_E(λ) = (−ln(1 − λ) − λ) / 4`.
fn psi(lambda: f64) -> f64 {
    (-(1.0 - lambda).ln() - lambda) / 4.0
}

impl PairedTest {
    /// One paired outcome: errors `e_a` (the incumbent) and `e_b` (the challenger), in m.
    pub fn push(&mut self, e_a: f64, e_b: f64, margin: f64, clip: f64, alpha: f64) {
        if !(e_a.is_finite() && e_b.is_finite()) || clip <= 0.0 {
            return;
        }
        let d = ((1.0 - margin) * e_a - e_b).clamp(-clip, clip);
        let x = (d + clip) / (2.0 * clip);
        let i = self.n as f64 + 1.0;
        // The predictable estimates, from the outcomes before this one.
        let mu_prev = (0.5 + self.sum_x) / i;
        let var_prev = (0.25 + self.sum_sq_dev) / i;
        let lambda = (2.0 * (2.0 / alpha).ln() / (var_prev * i * (1.0 + i).ln()))
            .sqrt()
            .min(0.5);
        self.sum_lambda += lambda;
        self.sum_lambda_x += lambda * x;
        self.sum_v_psi += 4.0 * (x - mu_prev).powi(2) * psi(lambda);
        self.n += 1;
        self.sum_x += x;
        let mu = (0.5 + self.sum_x) / (i + 1.0);
        self.sum_sq_dev += (x - mu).powi(2);
        self.sum_a += e_a;
        self.sum_b += e_b;
    }

    /// The sequence's interval for the mean of `x` at level `alpha` (the whole [0, 1] before
    /// any outcome).
    pub fn interval(&self, alpha: f64) -> (f64, f64) {
        if self.n == 0 || self.sum_lambda <= 0.0 {
            return (0.0, 1.0);
        }
        let centre = self.sum_lambda_x / self.sum_lambda;
        let half = ((2.0 / alpha).ln() + self.sum_v_psi) / self.sum_lambda;
        ((centre - half).max(0.0), (centre + half).min(1.0))
    }

    /// Whether the challenger beats the incumbent by the margin, at confidence 1 − α.
    pub fn challenger_better(&self, alpha: f64) -> bool {
        self.interval(alpha).0 > 0.5
    }

    /// Mean errors (m) of the incumbent and the challenger.
    pub fn means(&self) -> Option<(f64, f64)> {
        (self.n > 0).then(|| (self.sum_a / self.n as f64, self.sum_b / self.n as f64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn run(gain: f64, n: usize, seed: u64) -> PairedTest {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut t = PairedTest::default();
        for _ in 0..n {
            let a: f64 = 0.3 + rng.random::<f64>() * 0.8;
            let b = (a * (1.0 - gain) + (rng.random::<f64>() - 0.5) * 0.3).max(0.0);
            t.push(a, b, 0.02, 5.0, 0.05);
        }
        t
    }

    #[test]
    fn a_real_gain_is_found_and_none_is_not_claimed() {
        // 10 % better against a 2 % margin: found within 20 000 outcomes.
        assert!(run(0.10, 20_000, 1).challenger_better(0.05));
        // Equal, or better by less than the margin: never claimed, at any time, over many runs.
        for seed in 0..20 {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let mut t = PairedTest::default();
            for _ in 0..20_000 {
                let a: f64 = 0.3 + rng.random::<f64>() * 0.8;
                let b = (a * 0.99 + (rng.random::<f64>() - 0.5) * 0.3).max(0.0);
                t.push(a, b, 0.02, 5.0, 0.05);
                assert!(!t.challenger_better(0.05), "seed {seed} at {}", t.n);
            }
        }
        // Worse: not claimed; and the interval says it lies below ½.
        let worse = run(-0.10, 20_000, 2);
        assert!(!worse.challenger_better(0.05));
        assert!(worse.interval(0.05).1 < 0.5);
    }

    #[test]
    fn bad_numbers_are_ignored_and_the_state_is_bounded() {
        let mut t = PairedTest::default();
        t.push(f64::NAN, 1.0, 0.02, 5.0, 0.05);
        t.push(1.0, f64::INFINITY, 0.02, 5.0, 0.05);
        assert_eq!(t.n, 0);
        assert_eq!(t.interval(0.05), (0.0, 1.0));
        // A huge error moves x by at most its clip.
        t.push(1e9, 0.0, 0.02, 5.0, 0.05);
        let (lo, hi) = t.interval(0.05);
        assert!((0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi));
    }
}
