//! One cell of online state: for a (rollout mode, predicted step, speed class) of one scope and
//! model version, the two regions' scales and the mean's weights, with what it has seen.

use serde::{Deserialize, Serialize};

use super::OnlineConfig;
use super::calibration::ScaleTracker;
use super::experts::ExpertWeights;
use super::pending::Outcome;

/// What a cell serves: the factors on the fitted 1σ / 2σ radii and the weights of the mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Served {
    pub scale: [f64; 2],
    pub weights: [f64; 3],
}

impl Served {
    /// Today's behaviour: the fitted radii and the model's own mean.
    pub const FITTED: Served = Served {
        scale: [1.0, 1.0],
        weights: [1.0, 0.0, 0.0],
    };
}

/// A cell's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub regions: [ScaleTracker; 2],
    pub weights: ExpertWeights,
    /// Outcomes scored, and of them inside the served 1σ / 2σ regions.
    pub outcomes: u64,
    pub inside: [u64; 2],
    /// Summed realized errors (m) of the served mean, the model's, constant velocity's and the
    /// gated baseline's.
    pub error_sum: [f64; 4],
}

impl Cell {
    pub fn new(cfg: &OnlineConfig) -> Self {
        Cell {
            regions: [ScaleTracker::default(); 2],
            weights: ExpertWeights::new(cfg.prior()),
            outcomes: 0,
            inside: [0; 2],
            error_sum: [0.0; 4],
        }
    }

    pub fn served(&self) -> Served {
        Served {
            scale: [self.regions[0].scale(), self.regions[1].scale()],
            weights: self.weights.w,
        }
    }

    /// Learns from one outcome of a prediction this cell (or its earlier self) served, its
    /// scales judged at `judged` (see [`Cell::update_scales_judged`]).
    pub fn update(&mut self, o: &Outcome, cfg: &OnlineConfig, judged: [f64; 2]) {
        self.update_scales_judged(o, cfg, judged);
        self.weights.update(
            [o.errors[1], o.errors[2], o.errors[3]],
            (cfg.weight_rate, cfg.weight_share, cfg.loss_scale_m),
        );
        for (s, e) in self.error_sum.iter_mut().zip(o.errors) {
            *s += e;
        }
    }

    /// Only the regions' scales (and the counts): a step's pooled cell
    /// ([`super::book::POOLED_CLASS`]). Each tracker steps on whether the truth fell inside
    /// the region as *served* (its scale times the class's), so it is a quantile tracker of
    /// the served scale's misses and the guarantee of [`super::calibration`] holds for what
    /// was served, whatever the class cells do within their bounds.
    pub fn update_scales(&mut self, o: &Outcome, cfg: &OnlineConfig) {
        self.update_scales_judged(o, cfg, o.scale);
    }

    /// The scales stepped on whether the truth fell inside the region of scale `judged`.
    /// A class cell judges the scale its step would serve now (its own times the pooled
    /// cell's), not the one served seconds ago: with 12 steps of delay, outcomes judged on a
    /// stale served scale overshoot a class whose share the pooled cell has already moved.
    /// Each class tracker is then the quantile tracker of its residual score against the
    /// current pooled scale; its iterate stays bounded, and the served-coverage bound rests
    /// on the pooled cell.
    fn update_scales_judged(&mut self, o: &Outcome, cfg: &OnlineConfig, judged: [f64; 2]) {
        let bounds = (cfg.min_scale, cfg.max_scale);
        for (i, level) in cfg.levels().into_iter().enumerate() {
            self.regions[i].update(
                o.distance,
                o.fitted[i],
                judged[i],
                level,
                cfg.scale_step(self.outcomes),
                bounds,
            );
            self.inside[i] += u64::from(o.inside(i));
        }
        self.outcomes += 1;
    }

    /// Checks a cell read from a file: finite, weights a distribution, scales within bounds.
    pub fn sane(&self, cfg: &OnlineConfig) -> bool {
        let w = self.weights.w;
        let (lo, hi) = (cfg.min_scale.ln() - 1.0, cfg.max_scale.ln() + 1.0);
        w.iter().all(|x| x.is_finite() && *x >= 0.0)
            && (w.iter().sum::<f64>() - 1.0).abs() < 1e-6
            && self
                .regions
                .iter()
                .all(|r| r.log_scale.is_finite() && (lo..=hi).contains(&r.log_scale))
            && self.error_sum.iter().all(|e| e.is_finite() && *e >= 0.0)
            && self.inside.iter().all(|&n| n <= self.outcomes)
    }
}
