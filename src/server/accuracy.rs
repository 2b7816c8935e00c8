//! Live accuracy: a track's later poses are the truth for the predictions made for it earlier.
//! Each prediction is kept as the core's [`Pending`] (every step: the served mean and
//! covariance, the fitted radii and served scales, the three predictors' means); when the
//! track's grid reaches a step's time it is scored ([`Pending::score`], the implementation the
//! offline replay runs), counted in the metrics per model version, and learnt from by the
//! session's scope of the online correction. Memory per track is bounded: one prediction per
//! grid step is kept, only while its horizon is open (at most horizon predictions).

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use tpose_core::online::book::OnlineBook;
use tpose_core::online::pending::{Outcome, Pending, position_at};
use tpose_core::online::{EXPERTS, ModeKind};
use tpose_core::pose::Pose;

use super::metrics::Metrics;
use super::shadow::Pair;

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

    /// Scores a shadow's prediction beside the latest kept one, if that was made at `made_at`.
    pub fn attach_shadow(
        &mut self,
        made_at: f64,
        version: Arc<str>,
        steps: impl IntoIterator<Item = ([f64; 2], [f64; 3], [f64; 2])>,
    ) -> bool {
        match self.open.back_mut() {
            Some(p) if (p.made_at - made_at).abs() < 1e-9 => {
                p.attach_shadow(version, steps);
                true
            }
            _ => false,
        }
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

    /// Scores every open step whose time the track's grid (`ring`) has reached into `tally`
    /// (the metrics and what the correction learns, applied once for the frame).
    pub fn score(&mut self, ring: &VecDeque<Pose>, tally: &mut Tally) {
        let (Some(first), Some(now)) = (ring.front().map(|p| p.t), ring.back().map(|p| p.t)) else {
            return;
        };
        let model: Arc<str> = self.model.clone().unwrap_or_else(|| "".into());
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
            for o in outs {
                tally.add(&model, p, &o, histogrammed.contains(&o.step));
                if let (Some(sh), Some(v)) = (o.shadow, p.shadow_version()) {
                    tally.pairs.push(Pair {
                        served_version: p.version.clone(),
                        shadow_version: v.clone(),
                        step: o.step,
                        served_error: o.errors[1],
                        served_inside: [o.inside_fitted(0), o.inside_fitted(1)],
                        shadow: sh,
                    });
                }
                if tally.learning {
                    tally.learnt.push((p.version.clone(), (p.mode, p.class), o));
                }
            }
        }
        self.open.retain(|p| p.open() > 0);
    }
}

/// One frame's outcomes, summed per series before they reach the metrics, and what the online
/// correction learns from them: a frame of a thousand tracks looks each series up once, and
/// holds the scopes' book only to apply its cells' updates, not while it scores (a client's
/// large frames must not hold up every other client's answers).
#[derive(Debug, Default)]
pub struct Tally {
    /// Whether the outcomes are learnt from (the correction on).
    pub learning: bool,
    /// (prediction's version, (mode, class), outcome), in the order scored.
    pub learnt: Vec<(Arc<str>, (ModeKind, u8), Outcome)>,
    /// The steps scored for a shadow too (`super::shadow`).
    pub pairs: Vec<Pair>,
    steps: BTreeMap<Series, StepSums>,
    /// Per (model, version, step): the step's Δt and the histograms' outcomes (the horizon's
    /// label is made once per series, in [`Tally::count`]).
    horizons: BTreeMap<Series, (f64, Vec<Histogrammed>)>,
}

/// A series of a frame's outcomes: (model, model version, 0-based step).
type Series = (Arc<str>, Arc<str>, usize);

/// An outcome at a histogram's horizon: the served and cv errors, whether inside 1σ / 2σ.
type Histogrammed = (f64, f64, [bool; 2]);

#[derive(Debug, Default)]
struct StepSums {
    outcomes: u64,
    inside: [u64; 2],
    scale: [f64; 2],
    weights: [f64; 3],
    errors: [f64; 4],
}

impl Tally {
    pub fn new(learning: bool) -> Tally {
        Tally {
            learning,
            ..Tally::default()
        }
    }

    fn add(&mut self, model: &Arc<str>, p: &Pending, o: &Outcome, histogram: bool) {
        let s = self
            .steps
            .entry((model.clone(), p.version.clone(), o.step))
            .or_default();
        s.outcomes += 1;
        for r in 0..2 {
            s.inside[r] += u64::from(o.inside(r));
            s.scale[r] += o.scale[r];
        }
        for (sum, w) in s.weights.iter_mut().zip(p.weights(o.step)) {
            *sum += w;
        }
        for (sum, e) in s.errors.iter_mut().zip(o.errors) {
            *sum += e;
        }
        if histogram {
            self.horizons
                .entry((model.clone(), p.version.clone(), o.step))
                .or_insert_with(|| (p.dt(), Vec::new()))
                .1
                .push((o.errors[0], o.errors[2], [o.inside(0), o.inside(1)]));
        }
    }

    /// Counts the frame's outcomes in `metrics`, each series looked up once.
    pub fn count(&self, metrics: &Metrics) {
        let m = &metrics.online;
        for ((model, version, step), s) in &self.steps {
            let step = (step + 1).to_string();
            let labels = [&**model, &**version, &step];
            m.outcomes.with_label_values(&labels).inc_by(s.outcomes);
            for (r, region) in ["1sigma", "2sigma"].into_iter().enumerate() {
                let labels = [&**model, &**version, &step, region];
                if s.inside[r] > 0 {
                    m.inside.with_label_values(&labels).inc_by(s.inside[r]);
                }
                m.scale_sum.with_label_values(&labels).inc_by(s.scale[r]);
            }
            for (w, expert) in s.weights.into_iter().zip(EXPERTS) {
                m.weight_sum
                    .with_label_values(&[&**model, &**version, &step, expert])
                    .inc_by(w);
            }
            for (e, who) in s.errors.into_iter().zip(["served", "model", "cv", "gated"]) {
                m.error_sum
                    .with_label_values(&[&**model, &**version, &step, who])
                    .inc_by(e);
            }
        }
        for ((model, version, step), (dt, outs)) in &self.horizons {
            let horizon = format!("{:.1}", (step + 1) as f64 * dt);
            let labels = [&**model, &**version, horizon.as_str()];
            let served = metrics.realized_error.with_label_values(&labels);
            let cv = metrics.realized_error_cv.with_label_values(&labels);
            let mut inside = [0u64; 2];
            for (e, c, i) in outs {
                served.observe(*e);
                cv.observe(*c);
                for r in 0..2 {
                    inside[r] += u64::from(i[r]);
                }
            }
            for (r, region) in ["1sigma", "2sigma"].into_iter().enumerate() {
                if inside[r] > 0 {
                    metrics
                        .realized_inside
                        .with_label_values(&[&**model, &**version, horizon.as_str(), region])
                        .inc_by(inside[r]);
                }
            }
        }
    }

    /// Teaches the frame's outcomes to `scope` of `book`.
    pub fn learn(&self, book: &mut OnlineBook, scope: &str) {
        for (version, key, o) in &self.learnt {
            book.learn_at(scope, version, *key, o);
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
