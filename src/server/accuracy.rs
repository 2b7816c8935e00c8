//! Live accuracy: a track's later poses are the truth for the predictions made for it earlier.
//! Each prediction leaves, per scored horizon (the first step at or past 1 s, at or past 2 s,
//! and its last step), its mean, covariance and region radii, and what constant velocity would
//! have said from the same history; when the track's grid reaches that time the realized error
//! of both and whether the truth fell inside the 1σ / 2σ regions are counted per model version.
//! Memory per track is bounded: one prediction per grid step is kept, only while its horizon is
//! open (at most 3 × horizon targets).

use std::collections::VecDeque;
use std::sync::Arc;

use nalgebra::{Matrix2, Vector2};
use tpose_api as api;
use tpose_core::pose::Pose;
use tpose_core::region::{inside, mahalanobis2};

use super::metrics::Metrics;

/// One horizon of one prediction, waiting for its truth.
#[derive(Debug, Clone)]
pub struct Target {
    model: Arc<str>,
    version: Arc<str>,
    /// The horizon's label: its lead time in seconds (`1.2` at Δt 0.4 s).
    horizon: Arc<str>,
    t: f64,
    mean: (f64, f64),
    /// Position covariance (xx, xy, yy) and the 1σ / 2σ radii (Mahalanobis units).
    cov: (f64, f64, f64),
    radii: (f64, f64),
    cv: (f64, f64),
}

/// A track's open targets, and the grid time of the prediction it last kept.
#[derive(Debug, Clone, Default)]
pub struct Scorebook {
    open: VecDeque<Target>,
    last_made: Option<f64>,
}

/// The steps scored of a prediction of `n` steps of `dt`: the first at or past 1 s, the first at
/// or past 2 s, and the last.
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
    pub fn open(&self) -> usize {
        self.open.len()
    }

    /// Keeps the scored horizons of prediction `p`, made from the last pose of `ring` (the
    /// track's grid poses), with constant velocity's twin; one prediction per grid step.
    pub fn record(&mut self, ring: &VecDeque<Pose>, p: &api::Prediction) {
        let (Some(last), Some(prev)) = (ring.back(), ring.iter().rev().nth(1)) else {
            return;
        };
        if self.last_made.is_some_and(|t| (t - last.t).abs() < 1e-9) {
            return;
        }
        self.last_made = Some(last.t);
        let dt = last.t - prev.t;
        if dt <= 0.0 {
            return;
        }
        let v = ((last.x - prev.x) / dt, (last.y - prev.y) / dt);
        let model: Arc<str> = p.model.as_str().into();
        let version: Arc<str> = p.model_version.as_str().into();
        for k in scored_steps(p.steps.len(), p.dt) {
            let s = &p.steps[k];
            let lead = s.t - last.t;
            self.open.push_back(Target {
                model: model.clone(),
                version: version.clone(),
                horizon: format!("{:.1}", (k + 1) as f64 * p.dt).into(),
                t: s.t,
                mean: (s.x, s.y),
                cov: (s.cov_xx, s.cov_xy, s.cov_yy),
                radii: (s.region_radius_1sigma, s.region_radius_2sigma),
                cv: (last.x + v.0 * lead, last.y + v.1 * lead),
            });
        }
    }

    /// Scores every open target whose time the track's grid (`ring`) has reached.
    pub fn score(&mut self, ring: &VecDeque<Pose>, metrics: &Metrics) {
        let (Some(first), Some(last)) = (ring.front().map(|p| p.t), ring.back().map(|p| p.t))
        else {
            return;
        };
        self.open.retain(|g| {
            if g.t > last + 1e-9 {
                return true;
            }
            // A truth the ring no longer holds (a track restarted after a gap) is not scored.
            if g.t >= first - 1e-9
                && let Some((x, y)) = truth_at(ring, g.t)
            {
                let labels = [&*g.model, &*g.version, &*g.horizon];
                let err = (g.mean.0 - x).hypot(g.mean.1 - y);
                let cv = (g.cv.0 - x).hypot(g.cv.1 - y);
                metrics
                    .realized_error
                    .with_label_values(&labels)
                    .observe(err);
                metrics
                    .realized_error_cv
                    .with_label_values(&labels)
                    .observe(cv);
                let d2 = mahalanobis2(cov_matrix(g.cov), Vector2::new(x - g.mean.0, y - g.mean.1));
                for (region, r) in [("1sigma", g.radii.0), ("2sigma", g.radii.1)] {
                    if inside(d2, r) {
                        metrics
                            .realized_inside
                            .with_label_values(&[&*g.model, &*g.version, &*g.horizon, region])
                            .inc();
                    }
                }
            }
            false
        });
    }
}

/// The position of the ring at time `t`, interpolated between its grid poses.
fn truth_at(ring: &VecDeque<Pose>, t: f64) -> Option<(f64, f64)> {
    let i = ring.iter().position(|p| p.t >= t - 1e-9)?;
    let b = &ring[i];
    if (b.t - t).abs() < 1e-9 {
        return Some((b.x, b.y));
    }
    let a = ring.get(i.checked_sub(1)?)?;
    let s = (t - a.t) / (b.t - a.t);
    Some((a.x + (b.x - a.x) * s, a.y + (b.y - a.y) * s))
}

/// Σ = [[xx, xy], [xy, yy]].
fn cov_matrix((xx, xy, yy): (f64, f64, f64)) -> Matrix2<f64> {
    Matrix2::new(xx, xy, xy, yy)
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
