//! The served mean as a weighted mix of three predictors' means (the model, constant velocity,
//! the gated baseline), the weights learnt by the exponentially weighted average forecaster
//! (Hedge; Littlestone & Warmuth 1994, Freund & Schapire 1997) with fixed share (Herbster &
//! Warmuth 1998), on each predictor's own realized error.
//!
//! Why this and not a switch, or exponentiated gradient on the mix: the loss, the distance
//! `‖Σ wᵢ μᵢ − y‖` of the mixed mean from the truth, is convex in `w`, so the mix is never
//! worse than the weighted mean of the predictors' errors (Jensen) and better where their
//! errors differ in direction; the weights move only on the predictors' whole errors, so a
//! predictor that is worse at a site loses its weight steadily. (Exponentiated gradient on the
//! mix's linearised loss competes with the best fixed mix, but on the validation parts its
//! noisy gradients served a mean worse than the model alone where the model was best.)
//!
//! Guarantee: with losses `ℓᵢ = min(eᵢ, L) / L` in [0, 1], the mix's loss after `T` outcomes
//! exceeds the best single predictor's by at most `ln 3 / η + η T / 8` (Cesa-Bianchi & Lugosi
//! 2006, Thm. 2.2), in units of `L` metres; fixed share with rate `β` extends it to the best
//! *sequence* of predictors with `S` changes at a cost of about `(S + 1) ln(3 / β) / η + β T
//! / η` (Herbster & Warmuth 1998), and keeps every weight at least `β / 3`, so a site that
//! changes is followed. Outcomes arrive late (a step's truth comes `k` steps after it was
//! predicted); the bound grows by the delay (Joulani et al. 2013). State: three `f64`; step:
//! each log-weight moves by at most `η`.

use serde::{Deserialize, Serialize};

/// Weights of the three predictors, summing to one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExpertWeights {
    pub w: [f64; 3],
}

impl ExpertWeights {
    pub fn new(prior: [f64; 3]) -> Self {
        let s: f64 = prior.iter().sum();
        ExpertWeights {
            w: if s > 0.0 && s.is_finite() {
                prior.map(|p| p / s)
            } else {
                [1.0 / 3.0; 3]
            },
        }
    }

    /// The mixed mean of the predictors' means.
    pub fn mix(w: &[f64; 3], means: &[[f64; 2]; 3]) -> [f64; 2] {
        let mut p = [0.0; 2];
        for (wi, m) in w.iter().zip(means) {
            p[0] += wi * m[0];
            p[1] += wi * m[1];
        }
        p
    }

    /// One outcome: each predictor's realized error (m). `rate` is η, `share` β, `scale` L
    /// (metres: errors are clipped to it and divided by it, so a loss lies in [0, 1]).
    pub fn update(&mut self, errors: [f64; 3], (rate, share, scale): (f64, f64, f64)) {
        if rate == 0.0 || errors.iter().any(|e| !e.is_finite()) {
            return;
        }
        let loss = errors.map(|e| (e / scale).clamp(0.0, 1.0));
        let logw: [f64; 3] = std::array::from_fn(|i| self.w[i].max(1e-300).ln() - rate * loss[i]);
        let top = logw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let raw = logw.map(|l| (l - top).exp());
        let s: f64 = raw.iter().sum();
        self.w = raw.map(|r| (1.0 - share) * r / s + share / 3.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_weight_moves_to_the_predictor_that_is_right() {
        let mut w = ExpertWeights::new([1.0, 0.0, 0.0]);
        // Constant velocity is right to 0.1 m, the model 1 m off, the gated one 0.5 m.
        for _ in 0..200 {
            w.update([1.0, 0.1, 0.5], (0.5, 0.02, 2.0));
        }
        assert!(w.w[1] > 0.9, "weights {:?}", w.w);
        assert!(w.w.iter().all(|&x| x >= 0.02 / 3.0 - 1e-12));
        assert!((w.w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let p = ExpertWeights::mix(&w.w, &[[1.0, 0.0], [0.0, 0.0], [-0.5, 0.0]]);
        assert!(p[0].abs() < 0.1, "{p:?}");
    }

    #[test]
    fn a_predictor_as_good_as_another_shares_the_weight() {
        let mut w = ExpertWeights::new([1.0, 0.0, 0.0]);
        for _ in 0..2000 {
            w.update([1.0, 0.3, 0.3], (0.5, 0.02, 2.0));
        }
        // Fixed share keeps the loser near its floor, not at β / 3 exactly.
        assert!((w.w[1] - w.w[2]).abs() < 1e-9 && w.w[0] < 0.05, "{:?}", w.w);
    }
}
