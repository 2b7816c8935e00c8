//! The shadow's series: served and shadow side by side per predicted step, what was skipped,
//! and every decision.

use prometheus::{CounterVec, IntCounterVec, Opts, core::Collector};

use crate::server::metrics::must;

#[derive(Debug, Clone)]
pub struct ShadowMetrics {
    /// Paired outcomes, per (model, served version, shadow version, step).
    pub outcomes: IntCounterVec,
    /// Summed realized errors (m) of the served model's own mean and the shadow's.
    pub error_sum: CounterVec,
    /// Truths inside each one's fitted 1σ / 2σ regions.
    pub inside: IntCounterVec,
    /// Frames that ran no shadow work, and why.
    pub skipped: IntCounterVec,
    /// promoted, rolled_back, kept, rejected, promotion_failed.
    pub decisions: IntCounterVec,
}

impl ShadowMetrics {
    pub fn new() -> Self {
        let pair = ["model", "served_version", "shadow_version", "step"];
        let who = ["model", "served_version", "shadow_version", "step", "who"];
        ShadowMetrics {
            outcomes: must(IntCounterVec::new(
                Opts::new(
                    "tpose_shadow_outcomes_total",
                    "predicted steps scored for both the served model and its shadow",
                ),
                &pair,
            )),
            error_sum: must(CounterVec::new(
                Opts::new(
                    "tpose_shadow_error_sum_m",
                    "summed realized errors (m) of the model's own mean: who = served | shadow",
                ),
                &who,
            )),
            inside: must(IntCounterVec::new(
                Opts::new(
                    "tpose_shadow_inside_total",
                    "truths inside the model's fitted 1sigma / 2sigma region: who = served | shadow",
                ),
                &[
                    "model",
                    "served_version",
                    "shadow_version",
                    "step",
                    "who",
                    "region",
                ],
            )),
            skipped: must(IntCounterVec::new(
                Opts::new(
                    "tpose_shadow_skipped_total",
                    "frames that ran no shadow work: busy (work waited for the cores) or share",
                ),
                &["model", "reason"],
            )),
            decisions: must(IntCounterVec::new(
                Opts::new(
                    "tpose_shadow_decisions_total",
                    "shadow decisions: promoted, rolled_back, kept, rejected, promotion_failed",
                ),
                &["model", "decision"],
            )),
        }
    }

    pub fn collectors(&self) -> Vec<Box<dyn Collector>> {
        vec![
            Box::new(self.outcomes.clone()),
            Box::new(self.error_sum.clone()),
            Box::new(self.inside.clone()),
            Box::new(self.skipped.clone()),
            Box::new(self.decisions.clone()),
        ]
    }
}

impl Default for ShadowMetrics {
    fn default() -> Self {
        Self::new()
    }
}
