//! Multi-step prediction with a step model: warm the recurrent state on a track's observed poses,
//! then roll the model forward, feeding each predicted pose back in. All tracks × samples of a call
//! go through the model in one batched call per step.
//!
//! Modes: `Sampled` (default; K rollouts, each step sampling the predicted bivariate Gaussian and
//! feeding the sample back), `Paper` (the paper's: at each step the mean of N_s samples fed back,
//! one trajectory), `Mean` (feed back μ, one trajectory).

use nalgebra::{Matrix2, Vector2};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};
use crate::features::base::GATE_POSES;
use crate::features::{FeatureSpec, MAX_BASE_WINDOW, Variant};
use crate::model::{BatchState, PARAMS, StepModel};
use crate::pose::{Pose, quat_to_yaw, wrap_angle};

/// How predicted steps are fed back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RolloutMode {
    Sampled { samples: usize },
    Paper { samples: usize },
    Mean,
}

impl RolloutMode {
    /// Trajectories per track this mode returns.
    pub fn trajectories(self) -> usize {
        match self {
            RolloutMode::Sampled { samples } => samples,
            RolloutMode::Paper { .. } | RolloutMode::Mean => 1,
        }
    }
}

/// A track's recurrent state after its latest observation, and the model's prediction of the
/// next step from it.
#[derive(Debug, Clone, PartialEq)]
pub struct WarmState {
    /// `[L, H]` each.
    pub h: Vec<f32>,
    pub c: Vec<f32>,
    pub params: [f32; PARAMS],
    /// The latest poses the state has seen, oldest first: as many as the spec reads
    /// ([`FeatureSpec::reads`]: at least two, the prediction is relative to their
    /// displacement) and at most [`RECENT`].
    pub recent: RecentPoses,
    /// Whether predictions from here add to the base window's mean ([`FeatureSpec::smooths`],
    /// decided on these observed poses and kept through the rollout).
    pub smooth: bool,
}

/// Poses a [`WarmState`] keeps: the most any feature's context (3), base window (its
/// displacements and one pose more) or jitter gate reads.
pub const RECENT: usize = if MAX_BASE_WINDOW + 1 > GATE_POSES {
    MAX_BASE_WINDOW + 1
} else {
    GATE_POSES
};

/// The latest (at most [`RECENT`]) poses of a track or rollout row, oldest first, in place:
/// rollouts copy and extend them per row and step without allocating.
#[derive(Debug, Clone, Copy)]
pub struct RecentPoses {
    poses: [Pose; RECENT],
    len: usize,
    /// How many it keeps (at most [`RECENT`]): what the spec reads, so that a rollout of a
    /// relative model moves two poses per row and step, not eight.
    keep: usize,
}

impl PartialEq for RecentPoses {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl RecentPoses {
    /// The last `keep` (at most [`RECENT`]) poses of `from`.
    pub fn new(from: &[Pose], keep: usize) -> Self {
        let keep = keep.clamp(1, RECENT);
        let from = &from[from.len().saturating_sub(keep)..];
        let mut poses = [Pose::new(0.0, 0.0, 0.0, 0.0); RECENT];
        poses[..from.len()].copy_from_slice(from);
        RecentPoses {
            poses,
            len: from.len(),
            keep,
        }
    }

    fn push(&mut self, p: Pose) {
        if self.len == self.keep {
            self.poses.copy_within(1..self.keep, 0);
            self.poses[self.keep - 1] = p;
        } else {
            self.poses[self.len] = p;
            self.len += 1;
        }
    }

    pub fn as_slice(&self) -> &[Pose] {
        &self.poses[..self.len]
    }
}

/// Copies per-track `[L, H]` states into one `[L, B, H]` batch.
fn gather(states: &[&[f32]], layers: usize, hidden: usize) -> Vec<f32> {
    let b = states.len();
    let mut out = vec![0.0; layers * b * hidden];
    for (i, s) in states.iter().enumerate() {
        for l in 0..layers {
            out[(l * b + i) * hidden..][..hidden].copy_from_slice(&s[l * hidden..][..hidden]);
        }
    }
    out
}

/// The inverse of [`gather`]: row `i` of a `[L, B, H]` batch as an `[L, H]` state.
fn scatter(batch: &[f32], i: usize, b: usize, layers: usize, hidden: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(layers * hidden);
    for l in 0..layers {
        out.extend_from_slice(&batch[(l * b + i) * hidden..][..hidden]);
    }
    out
}

/// A fresh (zero) state for one track.
pub fn zero_state(model: &dyn StepModel) -> Vec<f32> {
    vec![0.0; model.state_len()]
}

/// Advances each track's state by its own sequence of poses, batched across tracks (sequences
/// of different lengths are aligned at their ends). `starts[i]` is track i's state before its
/// sequence and the pose before it (for relative features), or `None` for a new track.
pub fn advance(
    model: &dyn StepModel,
    spec: &FeatureSpec,
    starts: Vec<Option<WarmState>>,
    sequences: &[&[Pose]],
) -> Result<Vec<WarmState>> {
    let (l, hd, f) = (model.layers(), model.hidden(), spec.dim());
    if model.input_dim() != f {
        return Err(Error::Inference(format!(
            "model reads {} features, the spec defines {f}",
            model.input_dim()
        )));
    }
    // Per track: its recent poses then the new ones; the new ones from `first` on produce a
    // feature each (a new track's first poses only give the context of its first feature).
    struct Job {
        h: Vec<f32>,
        c: Vec<f32>,
        params: Option<[f32; PARAMS]>,
        poses: Vec<Pose>,
        first: usize,
    }
    let mut jobs: Vec<Job> = starts
        .into_iter()
        .zip(sequences)
        .map(|(start, seq)| {
            let (h, c, params, mut poses) = match start {
                Some(w) => (w.h, w.c, Some(w.params), w.recent.as_slice().to_vec()),
                None => (zero_state(model), zero_state(model), None, Vec::new()),
            };
            let first = poses.len().max(spec.min_history() - 1);
            poses.extend_from_slice(seq);
            Job {
                h,
                c,
                params,
                first: first.min(poses.len()),
                poses,
            }
        })
        .collect();
    let steps = |j: &Job| j.poses.len() - j.first;
    let longest = jobs.iter().map(steps).max().unwrap_or(0);
    let mut feats = vec![0.0f32; f];
    for s in 0..longest {
        let active: Vec<usize> = (0..jobs.len())
            .filter(|&i| longest - steps(&jobs[i]) <= s)
            .collect();
        let b = active.len();
        let mut x = Vec::with_capacity(b * f);
        for &i in &active {
            let j = &jobs[i];
            let at = j.first + s - (longest - steps(j));
            if !spec.encode_into(&j.poses[..=at], &mut feats) {
                return Err(Error::Inference("a feature needs a previous pose".into()));
            }
            x.extend_from_slice(&feats);
        }
        let hs: Vec<&[f32]> = active.iter().map(|&i| jobs[i].h.as_slice()).collect();
        let cs: Vec<&[f32]> = active.iter().map(|&i| jobs[i].c.as_slice()).collect();
        let out = model.step(&x, b, &gather(&hs, l, hd), &gather(&cs, l, hd))?;
        for (k, &i) in active.iter().enumerate() {
            let mut p = [0.0; PARAMS];
            p.copy_from_slice(&out.params[k * PARAMS..][..PARAMS]);
            jobs[i].params = Some(p);
            jobs[i].h = scatter(&out.h, k, b, l, hd);
            jobs[i].c = scatter(&out.c, k, b, l, hd);
        }
    }
    jobs.into_iter()
        .map(|j| match j.params {
            Some(params) if j.poses.len() >= 2 => Ok(WarmState {
                h: j.h,
                c: j.c,
                params,
                recent: RecentPoses::new(&j.poses, spec.reads()),
                smooth: spec.smooths(&j.poses),
            }),
            _ => Err(Error::InvalidArgument(format!(
                "a history needs at least {} poses before the model can predict",
                spec.min_history()
            ))),
        })
        .collect()
}

/// The predicted position Gaussian of one step: mean and covariance of (Δx, Δy), σ scaled.
fn gaussian(p: &[f32; PARAMS], sigma_scale: f64) -> (Vector2<f64>, Matrix2<f64>) {
    let (sx, sy) = (f64::from(p[2]) * sigma_scale, f64::from(p[3]) * sigma_scale);
    let rho = f64::from(p[4]).clamp(-0.999, 0.999);
    let mean = Vector2::new(f64::from(p[0]), f64::from(p[1]));
    let cov = Matrix2::new(sx * sx, rho * sx * sy, rho * sx * sy, sy * sy);
    (mean, cov)
}

/// A Gaussian given in the frame turned by `angle`, in the world frame.
fn in_world((mean, cov): (Vector2<f64>, Matrix2<f64>), angle: f64) -> (Vector2<f64>, Matrix2<f64>) {
    if angle == 0.0 {
        return (mean, cov);
    }
    let (s, c) = angle.sin_cos();
    let r = Matrix2::new(c, -s, s, c);
    (r * mean, r * cov * r.transpose())
}

fn draw(mean: Vector2<f64>, cov: Matrix2<f64>, rng: &mut StdRng) -> Vector2<f64> {
    let z = Vector2::new(StandardNormal.sample(rng), StandardNormal.sample(rng));
    match cov.cholesky() {
        Some(ch) => mean + ch.l() * z,
        // Degenerate (σ underflowed): the mean is the only sensible draw.
        None => mean,
    }
}

/// Options of a rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutOptions {
    pub horizon: usize,
    pub dt: f64,
    pub mode: RolloutMode,
    pub sigma_scale: f64,
    /// Predicted steps shorter than this (m) keep the previous heading (`2d` models, which
    /// predict no yaw).
    pub standstill_step: f64,
}

/// One track's rollout: its trajectories and, for the first trajectory, the model's predicted
/// covariance of each step (σ scaled), accumulated along the trajectory (displacement errors add).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackRollout {
    pub trajectories: Vec<Vec<Pose>>,
    pub accumulated_cov: Vec<Matrix2<f64>>,
}

/// Rolls every warmed track forward `horizon` steps; returns per track its trajectories
/// (`mode.trajectories()` of them, each `horizon` poses). `seeds[i]` seeds track i's sampling.
pub fn rollout(
    model: &dyn StepModel,
    spec: &FeatureSpec,
    warm: &[WarmState],
    seeds: &[u64],
    o: &RolloutOptions,
) -> Result<Vec<Vec<Vec<Pose>>>> {
    Ok(rollout_full(model, spec, warm, seeds, o)?
        .into_iter()
        .map(|r| r.trajectories)
        .collect())
}

/// [`rollout`] with the accumulated model covariances.
pub fn rollout_full(
    model: &dyn StepModel,
    spec: &FeatureSpec,
    warm: &[WarmState],
    seeds: &[u64],
    o: &RolloutOptions,
) -> Result<Vec<TrackRollout>> {
    let (l, hd, f) = (model.layers(), model.hidden(), spec.dim());
    let k = o.mode.trajectories();
    if k == 0 || o.horizon == 0 {
        return Ok(vec![TrackRollout::default(); warm.len()]);
    }
    if seeds.len() != warm.len() {
        return Err(Error::InvalidArgument("one seed per track".into()));
    }
    let mut rngs: Vec<StdRng> = seeds.iter().map(|&s| StdRng::seed_from_u64(s)).collect();
    // Rollout r = track i, copy j at index i * k + j.
    let n = warm.len() * k;
    let mut params: Vec<[f32; PARAMS]> = (0..n).map(|r| warm[r / k].params).collect();
    let mut recent: Vec<RecentPoses> = (0..n).map(|r| warm[r / k].recent).collect();
    let smooth: Vec<bool> = warm.iter().map(|w| w.smooth).collect();
    // The batch's recurrent state stays `[L, n, H]` from step to step: rows never change.
    let rows_h: Vec<&[f32]> = (0..n).map(|r| warm[r / k].h.as_slice()).collect();
    let rows_c: Vec<&[f32]> = (0..n).map(|r| warm[r / k].c.as_slice()).collect();
    let mut h = BatchState::from(gather(&rows_h, l, hd));
    let mut c = BatchState::from(gather(&rows_c, l, hd));
    let mut out: Vec<Vec<Vec<Pose>>> = vec![vec![Vec::with_capacity(o.horizon); k]; warm.len()];
    let mut covs: Vec<Vec<Matrix2<f64>>> = vec![Vec::with_capacity(o.horizon); warm.len()];
    let mut feats = vec![0.0f32; f];
    for step in 0..o.horizon {
        let mut x = Vec::with_capacity(n * f);
        for r in 0..n {
            let [.., prev, cur] = *recent[r].as_slice() else {
                return Err(Error::InvalidArgument(
                    "a warm state holds fewer than two poses".into(),
                ));
            };
            let (mean, cov) = in_world(
                gaussian(&params[r], o.sigma_scale),
                spec.output_frame(&prev, &cur),
            );
            if r % k == 0 {
                let acc = covs[r / k].last().copied().unwrap_or_else(Matrix2::zeros) + cov;
                covs[r / k].push(acc);
            }
            let rng = &mut rngs[r / k];
            let (bx, by) = spec.base_displacement(recent[r].as_slice(), smooth[r / k]);
            let d = Vector2::new(bx, by)
                + match o.mode {
                    RolloutMode::Sampled { .. } => draw(mean, cov, rng),
                    RolloutMode::Paper { samples } => {
                        let ns = samples.max(1);
                        (0..ns).fold(Vector2::zeros(), |a, _| a + draw(mean, cov, rng)) / ns as f64
                    }
                    RolloutMode::Mean => mean,
                };
            let p = &params[r];
            let yaw = if spec.variant == Variant::TwoD {
                if d.norm() >= o.standstill_step {
                    wrap_angle(d.y.atan2(d.x))
                } else {
                    cur.yaw
                }
            } else {
                wrap_angle(cur.yaw + quat_to_yaw(f64::from(p[5]), f64::from(p[6])))
            };
            let next = Pose::new(cur.t + o.dt, cur.x + d.x, cur.y + d.y, yaw);
            out[r / k][r % k].push(next);
            recent[r].push(next);
            if step + 1 < o.horizon {
                spec.encode_into(recent[r].as_slice(), &mut feats);
                x.extend_from_slice(&feats);
            }
        }
        if step + 1 == o.horizon {
            break;
        }
        // From the second step on, the state is the one the model wrote (read without a copy).
        let res = model.step_on(&x, n, &h, &c)?;
        for (r, p) in params.iter_mut().enumerate() {
            p.copy_from_slice(&res.params[r * PARAMS..][..PARAMS]);
        }
        (h, c) = (res.h, res.c);
    }
    Ok(out
        .into_iter()
        .zip(covs)
        .map(|(trajectories, accumulated_cov)| TrackRollout {
            trajectories,
            accumulated_cov,
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recent_poses_keep_the_latest_few() {
        let p = |t: f64| Pose::new(t, t, 0.0, 0.0);
        let mut r = RecentPoses::new(&[p(0.0), p(1.0)], 3);
        assert_eq!(r.as_slice(), &[p(0.0), p(1.0)]);
        r.push(p(2.0));
        r.push(p(3.0));
        assert_eq!(r.as_slice(), &[p(1.0), p(2.0), p(3.0)]);
        let long = RecentPoses::new(&[p(0.0), p(1.0), p(2.0), p(3.0), p(4.0)], 3);
        assert_eq!(long.as_slice(), &[p(2.0), p(3.0), p(4.0)]);
        let all: Vec<Pose> = (0..20).map(|t| p(t as f64)).collect();
        assert_eq!(RecentPoses::new(&all, 99).as_slice(), &all[20 - RECENT..]);
    }

    #[test]
    fn gather_and_scatter_are_inverse() {
        let a: Vec<f32> = (0..6).map(|v| v as f32).collect(); // L=2, H=3
        let b: Vec<f32> = (10..16).map(|v| v as f32).collect();
        let batch = gather(&[&a, &b], 2, 3);
        assert_eq!(
            batch,
            [0., 1., 2., 10., 11., 12., 3., 4., 5., 13., 14., 15.]
        );
        assert_eq!(scatter(&batch, 1, 2, 2, 3), b);
    }

    #[test]
    fn draws_follow_the_covariance() {
        let (mean, cov) = gaussian(&[1.0, -1.0, 0.5, 2.0, 0.6, 0.0, 1.0], 1.0);
        let mut rng = StdRng::seed_from_u64(7);
        let n = 40_000;
        let d: Vec<Vector2<f64>> = (0..n).map(|_| draw(mean, cov, &mut rng)).collect();
        let m = d.iter().fold(Vector2::zeros(), |a, v| a + v) / n as f64;
        let s = d
            .iter()
            .fold(Matrix2::zeros(), |a, v| a + (v - m) * (v - m).transpose())
            / n as f64;
        assert!((m - mean).norm() < 0.03, "{m}");
        assert!(
            (s[(0, 0)] - 0.25).abs() < 0.01 && (s[(1, 1)] - 4.0).abs() < 0.1,
            "{s}"
        );
        assert!((s[(0, 1)] - 0.6).abs() < 0.03, "{s}");
    }
}
