//! The online correction's metrics, per model version and predicted step, pooled over scopes.

use prometheus::{CounterVec, IntCounterVec, IntGauge, Opts, core::Collector};

use crate::server::metrics::must;

/// The online correction's series (see [`crate::server::metrics::Metrics::online`]).
#[derive(Debug, Clone)]
pub struct OnlineMetrics {
    pub outcomes: IntCounterVec,
    pub inside: IntCounterVec,
    pub scale_sum: CounterVec,
    pub weight_sum: CounterVec,
    pub error_sum: CounterVec,
    /// Scopes held, and evicted for the bound.
    pub scopes: IntGauge,
    pub evicted: IntGauge,
}

impl OnlineMetrics {
    pub fn new() -> Self {
        let labels = ["model", "version", "step"];
        let with = |extra: &'static str| ["model", "version", "step", extra];
        OnlineMetrics {
            outcomes: must(IntCounterVec::new(
                Opts::new(
                    "tpose_online_outcomes_total",
                    "predicted steps whose truth arrived, by predicted step",
                ),
                &labels,
            )),
            inside: must(IntCounterVec::new(
                Opts::new(
                    "tpose_online_inside_total",
                    "of them, the truths inside the served 1sigma / 2sigma region",
                ),
                &with("region"),
            )),
            scale_sum: must(CounterVec::new(
                Opts::new(
                    "tpose_online_scale_sum",
                    "summed factors on the fitted radii that were served (over outcomes)",
                ),
                &with("region"),
            )),
            weight_sum: must(CounterVec::new(
                Opts::new(
                    "tpose_online_weight_sum",
                    "summed weights of the served mean's predictors: model, cv, gated",
                ),
                &with("expert"),
            )),
            error_sum: must(CounterVec::new(
                Opts::new(
                    "tpose_online_error_sum_m",
                    "summed realized errors (m) of the served mean and of each predictor",
                ),
                &with("predictor"),
            )),
            scopes: must(IntGauge::new(
                "tpose_online_scopes",
                "scopes (clients, sites) holding online state",
            )),
            evicted: must(IntGauge::new(
                "tpose_online_scopes_evicted",
                "scopes evicted for online.max_scopes since start",
            )),
        }
    }

    /// Every series, to register.
    pub fn collectors(&self) -> Vec<Box<dyn Collector>> {
        vec![
            Box::new(self.outcomes.clone()),
            Box::new(self.inside.clone()),
            Box::new(self.scale_sum.clone()),
            Box::new(self.weight_sum.clone()),
            Box::new(self.error_sum.clone()),
            Box::new(self.scopes.clone()),
            Box::new(self.evicted.clone()),
        ]
    }
}

impl Default for OnlineMetrics {
    fn default() -> Self {
        Self::new()
    }
}
