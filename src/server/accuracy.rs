//! Live accuracy: a track's later poses are the truth for the predictions made for it earlier.
//! Each prediction is kept as the core's [`Pending`] (every step: the served mean and
//! covariance, the fitted radii and served scales, the three predictors' means); when the
//! track's grid reaches a step's time it is scored ([`Pending::score`], the implementation the
//! offline replay runs), counted in the metrics per model version, and learnt from by the
//! session's scope of the online correction. Memory per track is bounded: one prediction per
//! grid step is kept, only while its horizon is open (at most horizon predictions).

use std::collections::VecDeque;
use std::sync::Arc;

use tpose_core::online::EXPERTS;
use tpose_core::online::book::OnlineBook;
use tpose_core::online::pending::{Outcome, Pending, position_at};
use tpose_core::pose::Pose;

use super::metrics::Metrics;

/// A track's open predictions.
#[derive(Debug, Clone, Default)]
pub struct Scorebook {
    open: VecDeque<Pending>,
    model: Option<Arc<str>>,
}

/// The steps of a prediction of `n` steps of `dt` whose realized errors the histograms keep (by
/// horizon, s): the first at or past 1 s, the first at or past 2 s, and the last. Every step
/// is scored and learnt from; these bound the histograms' series.
pub fn scored_steps(n: usize, dt: f64) -> Vec<usize> {
    let at = |s: f64| (0..n).find(|&k| (k + 1) as f64 * dt >= s - 1e-9);
    let mut out: Vec<usize> = [at(1.0), at(2.0), n.checked_sub(1)]
        .into_iter()
        .flatten()
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

impl Scorebook {
    /// Predictions with steps still open.
    pub fn open(&self) -> usize {
        self.open.len()
    }

    /// Keeps prediction `p` of model `model`; one prediction per grid time (a second one made
    /// from the same last pose, a re-sent frame, is not kept).
    pub fn record(&mut self, model: &str, p: Pending) {
        if self
            .open
            .back()
            .is_some_and(|q| (q.made_at - p.made_at).abs() < 1e-9)
        {
            return;
        }
        if self.model.as_deref() != Some(model) {
            self.model = Some(model.into());
        }
        self.open.push_back(p);
    }

    /// Scores every open step whose time the track's grid (`ring`) has reached; counts it in
    /// `metrics`, and teaches it to `learn` (the book and the session's scope) when given.
    pub fn score(
        &mut self,
        ring: &VecDeque<Pose>,
        metrics: &Metrics,
        mut learn: Option<(&mut OnlineBook, &str)>,
    ) {
        let (Some(first), Some(now)) = (ring.front().map(|p| p.t), ring.back().map(|p| p.t)) else {
            return;
        };
        let model = self.model.as_deref().unwrap_or("");
        for p in self.open.iter_mut() {
            let mut outs: Vec<Outcome> = Vec::new();
            // A truth the ring no longer holds (a track restarted after a gap) is not scored.
            p.score(
                now,
                |t| (t >= first - 1e-9).then(|| position_at(ring, t)).flatten(),
                |o| outs.push(o),
            );
            if outs.is_empty() {
                continue;
            }
            let histogrammed = scored_steps(p.steps(), p.dt());
            for o in &outs {
                count(metrics, model, p, o, histogrammed.contains(&o.step));
                if let Some((book, scope)) = learn.as_mut() {
                    book.learn(scope, p, o);
                }
            }
        }
        self.open.retain(|p| p.open() > 0);
    }
}

/// One outcome in the metrics.
fn count(metrics: &Metrics, model: &str, p: &Pending, o: &Outcome, histogram: bool) {
    let version = &*p.version;
    let step = (o.step + 1).to_string();
    let m = &metrics.online;
    m.outcomes.with_label_values(&[model, version, &step]).inc();
    for (r, region) in ["1sigma", "2sigma"].into_iter().enumerate() {
        if o.inside(r) {
            m.inside
                .with_label_values(&[model, version, &step, region])
                .inc();
        }
        m.scale_sum
            .with_label_values(&[model, version, &step, region])
            .inc_by(o.scale[r]);
    }
    for (w, expert) in p.weights(o.step).into_iter().zip(EXPERTS) {
        m.weight_sum
            .with_label_values(&[model, version, &step, expert])
            .inc_by(w);
    }
    for (e, who) in o.errors.into_iter().zip(["served", "model", "cv", "gated"]) {
        m.error_sum
            .with_label_values(&[model, version, &step, who])
            .inc_by(e);
    }
    if histogram {
        let horizon = format!("{:.1}", (o.step + 1) as f64 * p.dt());
        let labels = [model, version, &horizon];
        metrics
            .realized_error
            .with_label_values(&labels)
            .observe(o.errors[0]);
        metrics
            .realized_error_cv
            .with_label_values(&labels)
            .observe(o.errors[2]);
        for (r, region) in ["1sigma", "2sigma"].into_iter().enumerate() {
            if o.inside(r) {
                metrics
                    .realized_inside
                    .with_label_values(&[model, version, &horizon, region])
                    .inc();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn horizons_are_the_first_steps_past_one_and_two_seconds_and_the_last() {
        assert_eq!(scored_steps(12, 0.4), vec![2, 4, 11]);
        assert_eq!(scored_steps(10, 1.0), vec![0, 1, 9]);
        assert_eq!(scored_steps(2, 0.4), vec![1]);
    }
}
