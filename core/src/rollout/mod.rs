//! Multi-step prediction with a step model: warm the recurrent state on a track's observed poses,
//! then roll the model forward, feeding each predicted pose back in. All tracks × samples of a call
//! go through the model in one batched call per step.
//!
//! Modes: `Sampled` (default; K rollouts, each step sampling the predicted bivariate Gaussian and
//! feeding the sample back), `Paper` (the paper's: at each step the mean of N_s samples fed back,
//! one trajectory), `Mean` (feed back μ, one trajectory).

mod warm;

use nalgebra::{Matrix2, Vector2};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};
use crate::features::{FeatureSpec, Variant};
use crate::model::{BatchState, PARAMS, StepModel};
use crate::pose::{Pose, quat_to_yaw, wrap_angle};

mod seed;

pub use seed::prediction_seed;
use warm::gather;
pub use warm::{RECENT, RecentPoses, WarmState, advance, zero_state};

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
    /// Also roll each track out once more on the predicted means, no draw (`mode = mean`'s
    /// trajectory), beside its samples: the model's deterministic prediction, which the online
    /// correction mixes as the model's mean (the mean of 20 samples carries their noise). Its
    /// row draws nothing, so the samples are those of a rollout without it.
    pub mean_row: bool,
}

/// One track's rollout: its trajectories and, for the first trajectory, the model's predicted
/// covariance of each step (σ scaled), accumulated along the trajectory (displacement errors add).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackRollout {
    pub trajectories: Vec<Vec<Pose>>,
    pub accumulated_cov: Vec<Matrix2<f64>>,
    /// The mean rollout ([`RolloutOptions::mean_row`]; empty without it).
    pub mean_path: Vec<Pose>,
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

/// Rows of a step's bookkeeping between two [`StepModel::checkpoint`]s (about 0.3 ms on one
/// core): a frame of a thousand tracks gives its core to another client's waiting part that
/// often, not once a step.
pub const CHECKPOINT_ROWS: usize = 1024;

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
    // Rollout r = track i, copy j at index i * per + j; with a mean row, it is copy k.
    let mean_row = o.mean_row && matches!(o.mode, RolloutMode::Sampled { .. });
    let per = k + usize::from(mean_row);
    let n = warm.len() * per;
    let mut params: Vec<[f32; PARAMS]> = (0..n).map(|r| warm[r / per].params).collect();
    let mut recent: Vec<RecentPoses> = (0..n).map(|r| warm[r / per].recent).collect();
    let smooth: Vec<bool> = warm.iter().map(|w| w.smooth).collect();
    // The batch's recurrent state stays `[L, n, H]` from step to step: rows never change.
    let rows_h: Vec<&[f32]> = (0..n).map(|r| warm[r / per].h.as_slice()).collect();
    let rows_c: Vec<&[f32]> = (0..n).map(|r| warm[r / per].c.as_slice()).collect();
    let mut h = BatchState::from(gather(&rows_h, l, hd));
    let mut c = BatchState::from(gather(&rows_c, l, hd));
    let mut out: Vec<Vec<Vec<Pose>>> = vec![vec![Vec::with_capacity(o.horizon); k]; warm.len()];
    let mut means: Vec<Vec<Pose>> = vec![Vec::new(); warm.len()];
    let mut covs: Vec<Vec<Matrix2<f64>>> = vec![Vec::with_capacity(o.horizon); warm.len()];
    let mut feats = vec![0.0f32; f];
    for step in 0..o.horizon {
        let mut x = Vec::with_capacity(n * f);
        for r in 0..n {
            if r % CHECKPOINT_ROWS == CHECKPOINT_ROWS - 1 {
                model.checkpoint();
            }
            let [.., prev, cur] = *recent[r].as_slice() else {
                return Err(Error::InvalidArgument(
                    "a warm state holds fewer than two poses".into(),
                ));
            };
            let (mean, cov) = in_world(
                gaussian(&params[r], o.sigma_scale),
                spec.output_frame(&prev, &cur),
            );
            let (i, j) = (r / per, r % per);
            if j == 0 {
                let acc = covs[i].last().copied().unwrap_or_else(Matrix2::zeros) + cov;
                covs[i].push(acc);
            }
            let rng = &mut rngs[i];
            let (bx, by) = spec.base_displacement(recent[r].as_slice(), smooth[i]);
            let d = Vector2::new(bx, by)
                + match o.mode {
                    RolloutMode::Sampled { .. } if j == k => mean,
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
            match out[i].get_mut(j) {
                Some(traj) => traj.push(next),
                None => means[i].push(next),
            }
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
        .zip(means)
        .map(
            |((trajectories, accumulated_cov), mean_path)| TrackRollout {
                trajectories,
                accumulated_cov,
                mean_path,
            },
        )
        .collect())
}
#[cfg(test)]
mod tests {
    use super::*;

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
