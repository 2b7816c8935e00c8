//! A served prediction waiting for its truth, kept compactly (positions relative to where the
//! person was, as `f32`: 56 bytes a step), and the outcomes it gives as the truth arrives.
//! The one implementation of realized scoring, live (the server's tracks) and offline
//! ([`super::replay`]).

use std::sync::Arc;

use nalgebra::{Matrix2, Vector2};

use super::ModeKind;
use super::serve::ServedStep;
use crate::pose::Pose;
use crate::region::mahalanobis2;

#[derive(Debug, Clone, Copy)]
struct PendingStep {
    model: [f32; 2],
    served: [f32; 2],
    cov: [f32; 3],
    fitted: [f32; 2],
    scale: [f32; 2],
    weights: [f32; 3],
}

/// One prediction's steps not yet scored.
#[derive(Debug, Clone)]
pub struct Pending {
    pub version: Arc<str>,
    pub mode: ModeKind,
    pub class: u8,
    /// The grid time it was made from, and its step.
    pub made_at: f64,
    dt: f64,
    origin: [f64; 2],
    /// Per-step displacements of constant velocity and the gated baseline.
    cv: [f32; 2],
    gated: [f32; 2],
    steps: Box<[PendingStep]>,
    next: usize,
    /// Whether every step scored so far fell inside its 2σ region, and none was lost.
    whole: bool,
    /// A shadow model's prediction of the same steps, scored beside them (never served).
    shadow: Option<Box<ShadowSteps>>,
}

/// A shadow model's prediction from the same pose: its mean and covariance per step and its
/// fitted radii (relative to the origin, as the served steps).
#[derive(Debug, Clone)]
pub struct ShadowSteps {
    pub version: Arc<str>,
    steps: Box<[ShadowStep]>,
}

#[derive(Debug, Clone, Copy)]
struct ShadowStep {
    mean: [f32; 2],
    cov: [f32; 3],
    fitted: [f32; 2],
}

/// A shadow's step scored against the same truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowOutcome {
    /// Realized error (m) of the shadow's mean.
    pub error: f64,
    /// Whether the truth fell inside its fitted 1σ / 2σ regions.
    pub inside: [bool; 2],
}

/// One predicted step scored against its truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// 0-based predicted step.
    pub step: usize,
    pub truth: [f64; 2],
    pub served: [f64; 2],
    /// The predictors' means (model, constant velocity, gated baseline).
    pub means: [[f64; 2]; 3],
    /// Mahalanobis distance of the truth from the served mean under the served covariance.
    pub distance: f64,
    /// Fitted radii and served scales of the 1σ / 2σ regions.
    pub fitted: [f64; 2],
    pub scale: [f64; 2],
    /// Realized errors (m): served, model, constant velocity, gated baseline.
    pub errors: [f64; 4],
    /// Area (m²) of the ellipse of Mahalanobis radius 1 of the served covariance: π √det Σ.
    pub unit_area: f64,
    /// The shadow model's outcome at this step, when one predicted beside it.
    pub shadow: Option<ShadowOutcome>,
}

impl Outcome {
    /// Whether the truth fell inside the served 1σ (0) or 2σ (1) region.
    pub fn inside(&self, region: usize) -> bool {
        crate::region::inside(
            self.distance * self.distance,
            self.fitted[region] * self.scale[region],
        )
    }

    /// Whether it fell inside the model's fitted region around the served mean (scale 1): how
    /// calibrated the model's own radii are, to compare with a shadow's.
    pub fn inside_fitted(&self, region: usize) -> bool {
        crate::region::inside(self.distance * self.distance, self.fitted[region])
    }
}

impl Pending {
    /// The prediction made at `from` (the last grid pose) of `steps`, with the baselines'
    /// per-step displacements `cv` and `gated`.
    pub fn new(
        version: Arc<str>,
        (mode, class): (ModeKind, u8),
        from: &Pose,
        dt: f64,
        (cv, gated): ([f64; 2], [f64; 2]),
        steps: &[ServedStep],
    ) -> Self {
        let rel = |p: [f64; 2]| [(p[0] - from.x) as f32, (p[1] - from.y) as f32];
        Pending {
            version,
            mode,
            class,
            made_at: from.t,
            dt,
            origin: [from.x, from.y],
            cv: cv.map(|v| v as f32),
            gated: gated.map(|v| v as f32),
            steps: steps
                .iter()
                .map(|s| PendingStep {
                    model: rel(s.model),
                    served: rel(s.served),
                    cov: [s.cov[(0, 0)], s.cov[(0, 1)], s.cov[(1, 1)]].map(|v| v as f32),
                    fitted: s.fitted.map(|v| v as f32),
                    scale: s.scale.map(|v| v as f32),
                    weights: s.weights.map(|v| v as f32),
                })
                .collect(),
            next: 0,
            whole: true,
            shadow: None,
        }
    }

    /// Scores a shadow model's prediction from the same pose beside this one: per step its
    /// mean (absolute), covariance and fitted radii; steps past this prediction's are dropped.
    pub fn attach_shadow(
        &mut self,
        version: Arc<str>,
        steps: impl IntoIterator<Item = ([f64; 2], [f64; 3], [f64; 2])>,
    ) {
        let [ox, oy] = self.origin;
        let steps: Box<[ShadowStep]> = steps
            .into_iter()
            .take(self.steps.len())
            .map(|(m, c, f)| ShadowStep {
                mean: [(m[0] - ox) as f32, (m[1] - oy) as f32],
                cov: c.map(|v| v as f32),
                fitted: f.map(|v| v as f32),
            })
            .collect();
        self.shadow = Some(Box::new(ShadowSteps { version, steps }));
    }

    /// The version of the shadow predicted beside this one.
    pub fn shadow_version(&self) -> Option<&Arc<str>> {
        self.shadow.as_ref().map(|s| &s.version)
    }

    /// Once every step is scored: whether the whole path lay inside its 2σ regions (None while
    /// steps are open or when a step's truth was lost).
    pub fn path_inside(&self) -> Option<bool> {
        (self.next == self.steps.len()).then_some(self.whole)
    }

    /// Steps predicted, and their step (s).
    pub fn steps(&self) -> usize {
        self.steps.len()
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The weights of the mean served at step `k` (model, constant velocity, gated baseline).
    pub fn weights(&self, k: usize) -> [f64; 3] {
        self.steps
            .get(k)
            .map_or([1.0, 0.0, 0.0], |s| s.weights.map(f64::from))
    }

    /// Steps still waiting for their truth (0: the prediction can be dropped).
    pub fn open(&self) -> usize {
        self.steps.len() - self.next
    }

    /// The time of step `k`.
    fn time(&self, k: usize) -> f64 {
        self.made_at + (k + 1) as f64 * self.dt
    }

    /// Scores every open step whose time `now` has reached, its truth from `truth` (None: the
    /// truth is lost, the step is dropped unscored).
    pub fn score(
        &mut self,
        now: f64,
        truth: impl Fn(f64) -> Option<[f64; 2]>,
        mut out: impl FnMut(Outcome),
    ) {
        while self.next < self.steps.len() && self.time(self.next) <= now + 1e-9 * self.dt.max(1.0)
        {
            let k = self.next;
            self.next += 1;
            let Some(y) = truth(self.time(k)) else {
                self.whole = false;
                continue;
            };
            let s = &self.steps[k];
            let abs = |p: [f32; 2]| {
                [
                    self.origin[0] + f64::from(p[0]),
                    self.origin[1] + f64::from(p[1]),
                ]
            };
            let lead = (k + 1) as f64;
            let line = |v: [f32; 2]| {
                [
                    self.origin[0] + lead * f64::from(v[0]),
                    self.origin[1] + lead * f64::from(v[1]),
                ]
            };
            let means = [abs(s.model), line(self.cv), line(self.gated)];
            let served = abs(s.served);
            let [xx, xy, yy] = s.cov.map(f64::from);
            let d2 = mahalanobis2(
                Matrix2::new(xx, xy, xy, yy),
                Vector2::new(y[0] - served[0], y[1] - served[1]),
            );
            let err = |p: [f64; 2]| (p[0] - y[0]).hypot(p[1] - y[1]);
            let det = (xx * yy - xy * xy).max(0.0);
            let shadow = self
                .shadow
                .as_ref()
                .and_then(|sh| sh.steps.get(k))
                .map(|st| {
                    let mean = abs(st.mean);
                    let [a, b, c] = st.cov.map(f64::from);
                    let d2 = mahalanobis2(
                        Matrix2::new(a, b, b, c),
                        Vector2::new(y[0] - mean[0], y[1] - mean[1]),
                    );
                    let r = st.fitted.map(f64::from);
                    ShadowOutcome {
                        error: err(mean),
                        inside: [0, 1].map(|i| crate::region::inside(d2.max(0.0), r[i])),
                    }
                });
            let o = Outcome {
                step: k,
                truth: y,
                served,
                means,
                distance: d2.max(0.0).sqrt(),
                fitted: s.fitted.map(f64::from),
                scale: s.scale.map(f64::from),
                errors: [err(served), err(means[0]), err(means[1]), err(means[2])],
                unit_area: std::f64::consts::PI * det.sqrt(),
                shadow,
            };
            self.whole &= o.inside(1);
            out(o);
        }
    }
}

/// The position at time `t` of a track's grid poses (oldest first), interpolated between the
/// two around it; None outside them.
pub fn position_at<'a>(poses: impl IntoIterator<Item = &'a Pose>, t: f64) -> Option<[f64; 2]> {
    let mut prev: Option<&Pose> = None;
    for b in poses {
        if b.t >= t - 1e-9 {
            if (b.t - t).abs() < 1e-9 {
                return Some([b.x, b.y]);
            }
            let a = prev?;
            let s = (t - a.t) / (b.t - a.t);
            return Some([a.x + (b.x - a.x) * s, a.y + (b.y - a.y) * s]);
        }
        prev = Some(b);
    }
    None
}
