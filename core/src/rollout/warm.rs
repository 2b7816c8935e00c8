//! Warm-up: each track's recurrent state advanced over its observed poses, batched across
//! tracks, and the latest poses the rollout continues from.

use crate::error::{Error, Result};
use crate::features::base::GATE_POSES;
use crate::features::{FeatureSpec, MAX_BASE_WINDOW};
use crate::model::{PARAMS, StepModel};
use crate::pose::Pose;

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

    pub(super) fn push(&mut self, p: Pose) {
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
pub(super) fn gather(states: &[&[f32]], layers: usize, hidden: usize) -> Vec<f32> {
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
}
