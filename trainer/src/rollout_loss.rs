//! Rollout training (not in the paper): the last steps of each training slice are fed with the
//! model's own predictions, as the server's rollout feeds them, and the distance of each
//! predicted position to the true one is added to the loss, with gradients through the whole
//! rollout. Teacher forcing alone fits one step; measured here, its small biases add up over a
//! 12-step rollout (a noisy last displacement predicts a shorter next one, and the rollout keeps
//! shortening), so the mean rollout lost to constant velocity. Relative and absolute positions:
//! their features are a differentiable function of the predicted displacement and position.

use burn::tensor::{Device, Tensor, TensorData};

use super::batch::make_batch;
use super::net::TPoseNet;
use tpose_core::features::{FeatureSpec, PositionMode, Variant};
use tpose_core::pose::{Pose, yaw_to_quat};

/// Observed input steps a slice keeps before its rollout (8 observed poses: the benchmark's).
pub const MIN_OBSERVED_STEPS: usize = 7;

/// Input steps of a slice of `len` steps fed with predictions when `predict` positions are
/// scored: `predict − 1`, leaving [`MIN_OBSERVED_STEPS`] observed.
pub fn free_inputs(len: usize, predict: usize) -> usize {
    predict
        .saturating_sub(1)
        .min(len.saturating_sub(MIN_OBSERVED_STEPS))
}

/// A batch for rollout training, time-major like [`super::batch::Batch`].
#[derive(Debug)]
pub struct RolloutBatch {
    /// Features of the observed poses `[T, B, F]` and one-step targets `[T, B, 4]`.
    pub x: Tensor<3>,
    pub y: Tensor<3>,
    /// `[T, B]`: 1 where the step's input is an observed pose (the one-step loss's mask).
    pub observed: Tensor<2>,
    /// `[T, B]`: 1 where the step's output is a rollout position scored against the truth.
    pub scored: Tensor<2>,
    /// `[T, B, 1]`: 1 where the step reads the observed pose (observed or padding), 0 where it
    /// reads the rollout's.
    teacher: Tensor<3>,
    /// The input pose's position (relative to the slice's first), displacement and yaw
    /// quaternion, and the true next position and yaw quaternion: `[T, B, 2]` each.
    pos: Tensor<3>,
    disp: Tensor<3>,
    /// The observed base of each step's correction ([`FeatureSpec::observed_base`]) `[T, B, 2]`.
    base: Tensor<3>,
    /// `[B, 1]`: 1 where the fed steps' base is the base window's mean
    /// ([`FeatureSpec::smooths`] on the slice's observed poses), 0 where it is the last displacement.
    smooth: Tensor<2>,
    quat: Tensor<3>,
    next: Tensor<3>,
    next_quat: Tensor<3>,
    /// `[B, 2]`: each slice's first position (what `pos` is relative to), for absolute features.
    origin: Tensor<2>,
}

/// Builds a [`RolloutBatch`]; slices and lengths as for [`make_batch`].
pub fn make_rollout_batch(
    spec: &FeatureSpec,
    seqs: &[&[Pose]],
    lens: &[usize],
    t: usize,
    predict: usize,
    device: &Device,
) -> RolloutBatch {
    let base = make_batch(spec, seqs, lens, t, device);
    let (b, m) = (seqs.len(), spec.min_history());
    let mut observed = vec![0.0f32; t * b];
    let mut scored = vec![0.0f32; t * b];
    let mut teacher = vec![1.0f32; t * b];
    let mut origin = vec![0.0f32; b * 2];
    let (mut pos, mut disp, mut quat, mut next, mut next_quat) = (
        vec![0.0f32; t * b * 2],
        vec![0.0f32; t * b * 2],
        vec![0.0f32; t * b * 2],
        vec![0.0f32; t * b * 2],
        vec![0.0f32; t * b * 2],
    );
    let mut base_disp = vec![0.0f32; t * b * 2];
    let mut smooth = vec![0.0f32; b];
    for (j, (seq, &len)) in seqs.iter().zip(lens).enumerate() {
        let len = len.min(t);
        let free = free_inputs(len, predict);
        let first_free = len - free;
        let o = &seq[0];
        // The last observed input pose: index m − 1 + first_free − 1 (or the first input's).
        let last_observed = m - 1 + first_free.saturating_sub(1);
        if spec.smooths(&seq[..=last_observed.min(seq.len() - 1)]) {
            smooth[j] = 1.0;
        }
        origin[2 * j..2 * j + 2].copy_from_slice(&[o.x as f32, o.y as f32]);
        for s in 0..len {
            let (i, at) = (m - 1 + s, s * b + j);
            let (p, q) = (&seq[i], &seq[i - 1]);
            let (qz, qw) = yaw_to_quat(p.yaw);
            pos[2 * at..2 * at + 2].copy_from_slice(&[(p.x - o.x) as f32, (p.y - o.y) as f32]);
            disp[2 * at..2 * at + 2].copy_from_slice(&[(p.x - q.x) as f32, (p.y - q.y) as f32]);
            let (bx, by) = spec.observed_base(&seq[..=i]);
            base_disp[2 * at..2 * at + 2].copy_from_slice(&[bx as f32, by as f32]);
            quat[2 * at..2 * at + 2].copy_from_slice(&[qz as f32, qw as f32]);
            let n = &seq[i + 1];
            next[2 * at..2 * at + 2].copy_from_slice(&[(n.x - o.x) as f32, (n.y - o.y) as f32]);
            let (nz, nw) = yaw_to_quat(n.yaw);
            next_quat[2 * at..2 * at + 2].copy_from_slice(&[nz as f32, nw as f32]);
            if s < first_free {
                observed[at] = 1.0;
            } else {
                teacher[at] = 0.0;
            }
            if free > 0 && s + 1 >= first_free {
                scored[at] = 1.0;
            }
        }
    }
    let t2 = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [t, b]), device);
    let t3 = |v: Vec<f32>, d: usize| Tensor::<3>::from_data(TensorData::new(v, [t, b, d]), device);
    RolloutBatch {
        x: base.x,
        y: base.y,
        observed: t2(observed),
        scored: t2(scored),
        teacher: t3(teacher, 1),
        pos: t3(pos, 2),
        disp: t3(disp, 2),
        base: t3(base_disp, 2),
        smooth: Tensor::<2>::from_data(TensorData::new(smooth, [b, 1]), device),
        quat: t3(quat, 2),
        next: t3(next, 2),
        next_quat: t3(next_quat, 2),
        origin: Tensor::<2>::from_data(TensorData::new(origin, [b, 2]), device),
    }
}

/// What [`forward_rollout`] gives: `raw` head outputs `[T, B, 7]` (as [`TPoseNet::forward_seq`]
/// gives them), and per step `[T, B]` the distance (m) of the predicted next position to the true
/// one and the yaw error `2 − 2|q̂·q|` of the unit quaternions (≈ Δyaw²/4; zero for `2d`).
#[derive(Debug)]
pub struct RolloutOutput {
    pub raw: Tensor<3>,
    pub dist: Tensor<2>,
    pub yaw_err: Tensor<2>,
}

/// Runs the batch, feeding each unobserved step with the rollout so far.
pub fn forward_rollout(net: &TPoseNet, b: &RolloutBatch, spec: &FeatureSpec) -> RolloutOutput {
    debug_assert_ne!(spec.position_mode, PositionMode::Heading);
    let absolute = spec.position_mode == PositionMode::Absolute;
    let [t, n, f] = b.x.dims();
    let device = b.x.device();
    let (layers, hd) = (net.layers(), net.hidden());
    let at = |x: &Tensor<3>, s: usize, w: usize| x.clone().narrow(0, s, 1).reshape([n, w]);
    let row = |v: &[f64]| -> Tensor<2> {
        let v: Vec<f32> = v.iter().map(|&x| x as f32).collect();
        let w = v.len();
        Tensor::<2>::from_data(TensorData::new(v, [1, w]), &device).expand([n, w])
    };
    let yaw = spec.variant != Variant::TwoD;
    let fed_dims = if yaw { 4 } else { 2 };
    let (d_mean, d_std) = (row(&spec.mean[..2]), row(&spec.std[..2]));
    let (q_mean, q_std) = if yaw {
        (row(&spec.mean[2..4]), row(&spec.std[2..4]))
    } else {
        (d_mean.clone(), d_std.clone())
    };
    let mut h: Vec<Tensor<2>> = (0..layers)
        .map(|_| Tensor::zeros([n, hd], &device))
        .collect();
    let mut c = h.clone();
    let (mut pos, mut disp, mut quat) = (at(&b.pos, 0, 2), at(&b.disp, 0, 2), at(&b.quat, 0, 2));
    let (mut raws, mut dists, mut yaw_errs) = (Vec::new(), Vec::new(), Vec::new());
    // The last `base_window` displacements (observed or fed), for the base of fed steps.
    let k = spec.base_window.max(1);
    let mut recent: std::collections::VecDeque<Tensor<2>> = std::collections::VecDeque::new();
    for s in 0..t {
        let teach = at(&b.teacher, s, 1);
        let fed_w = teach.clone().neg().add_scalar(1.0);
        let blend = |obs: Tensor<2>, fed: Tensor<2>, w: usize| {
            obs * teach.clone().expand([n, w]) + fed * fed_w.clone().expand([n, w])
        };
        if s > 0 {
            pos = blend(at(&b.pos, s, 2), pos, 2);
            disp = blend(at(&b.disp, s, 2), disp, 2);
            quat = blend(at(&b.quat, s, 2), quat, 2);
        }
        let x_obs = at(&b.x, s, f);
        // The position features: the last displacement, or the absolute position.
        let position = if absolute {
            pos.clone() + b.origin.clone()
        } else {
            disp.clone()
        };
        let mut parts = vec![(position - d_mean.clone()) / d_std.clone()];
        if yaw {
            parts.push((quat.clone() - q_mean.clone()) / q_std.clone());
        }
        if f > fed_dims {
            // Time context: the same instants as the observed poses'.
            parts.push(x_obs.clone().narrow(1, fed_dims, f - fed_dims));
        }
        let x = blend(x_obs, Tensor::cat(parts, 1), f);
        let raw = net.raw_step(x, &mut h, &mut c);
        let base = if k == 1 {
            disp.clone()
        } else {
            recent.push_back(disp.clone());
            if recent.len() > k {
                recent.pop_front();
            }
            // Observed steps take the base from the slice (it reaches before the slice's first
            // fed step); fed ones average the rollout's own last K displacements, as the
            // server does, where the observed poses decided to smooth (otherwise the last
            // displacement). Fed steps come after MIN_OBSERVED_STEPS ≥ K observed ones.
            let mean = recent
                .iter()
                .cloned()
                .reduce(|a, d| a + d)
                .unwrap_or_else(|| disp.clone())
                .div_scalar(recent.len().max(1) as f32);
            let sm = b.smooth.clone().expand([n, 2]);
            let fed = mean * sm.clone() + disp.clone() * sm.neg().add_scalar(1.0);
            blend(at(&b.base, s, 2), fed, 2)
        };
        disp = base + raw.clone().narrow(1, 0, 2);
        pos = pos + disp.clone();
        let err = (pos.clone() - at(&b.next, s, 2)).square().sum_dim(1);
        dists.push(err.add_scalar(1e-9).sqrt().reshape([n]));
        if yaw {
            // Turn by the predicted quaternion (normalised), then back to qw ≥ 0 as the
            // features write a yaw.
            let turn = raw.clone().narrow(1, 5, 2);
            let norm = turn.clone().square().sum_dim(1).add_scalar(1e-12).sqrt();
            let turn = turn / norm.expand([n, 2]);
            let (tz, tw) = (turn.clone().narrow(1, 0, 1), turn.narrow(1, 1, 1));
            let (qz, qw) = (quat.clone().narrow(1, 0, 1), quat.narrow(1, 1, 1));
            let z = qw.clone() * tz.clone() + qz.clone() * tw.clone();
            let w = qw * tw - qz * tz;
            let sign = w
                .clone()
                .greater_equal_elem(0.0)
                .float()
                .mul_scalar(2.0)
                .sub_scalar(1.0);
            quat = Tensor::cat(vec![z * sign.clone(), w * sign], 1);
            let dot = (quat.clone() * at(&b.next_quat, s, 2)).sum_dim(1).abs();
            yaw_errs.push(dot.mul_scalar(-2.0).add_scalar(2.0).reshape([n]));
        } else {
            yaw_errs.push(Tensor::zeros([n], &device));
        }
        raws.push(raw);
    }
    RolloutOutput {
        raw: Tensor::stack(raws, 0),
        dist: Tensor::stack(dists, 0),
        yaw_err: Tensor::stack(yaw_errs, 0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tpose_core::model::LstmWeights;
    use tpose_core::rollout::{RolloutMode, RolloutOptions, advance, rollout};

    #[test]
    fn every_slice_keeps_eight_observed_poses() {
        assert_eq!(free_inputs(20, 12), 11);
        assert_eq!(free_inputs(10, 12), 3);
        assert_eq!(free_inputs(7, 12), 0);
        assert_eq!(free_inputs(20, 0), 0);
    }

    /// The rollout inside the training graph is the server's rollout: the same positions from
    /// the same weights, for a random (untrained) network whose corrections are large.
    #[test]
    fn the_training_rollout_is_the_serving_rollout() {
        // Relative features, and absolute ones (their statistics those of a scene's positions).
        let (rel, abs) = (([0.1, -0.05], [0.3, 0.25]), ([1.5, 0.8], [2.0, 1.2]));
        training_rollout_is_serving_rollout(PositionMode::Relative, rel, 1, None);
        training_rollout_is_serving_rollout(PositionMode::Absolute, abs, 1, None);
        // The correction's base the mean of the last 3 displacements: observed, then fed ones.
        training_rollout_is_serving_rollout(PositionMode::Relative, rel, 3, None);
        // With a jitter gate, on a walk that jitters while observed: one gate that smooths it,
        // one that does not.
        training_rollout_is_serving_rollout(PositionMode::Relative, rel, 4, Some(-0.1));
        training_rollout_is_serving_rollout(PositionMode::Relative, rel, 4, Some(-0.999));
    }

    fn training_rollout_is_serving_rollout(
        mode: PositionMode,
        (mean, std): ([f64; 2], [f64; 2]),
        base_window: usize,
        gate: Option<f64>,
    ) {
        let device = Device::flex();
        let mut spec = FeatureSpec::new(Variant::Pose, mode, 0)
            .with_base_window(base_window)
            .with_base_gate(gate);
        spec.mean = vec![mean[0], mean[1], 0.2, 0.7];
        spec.std = vec![std[0], std[1], 0.5, 0.3];
        let mut w: LstmWeights = tpose_core::model::init_weights(4, 16, 2, 3);
        let mut k = 0.37f32;
        for v in w.head_w.iter_mut() {
            k = (k * 7.13).fract();
            *v = (k - 0.5) * 0.2;
        }
        let net = TPoseNet::from_weights(&w, &device);
        // A curved walk with yaw from motion: the slice's 20 steps and the poses before them;
        // with a gate, every other observed position 4 cm off to the side (jitter), the
        // predicted ones clean (so a decision judged on them would differ from the observed one).
        let m = spec.min_history();
        let (len, predict) = (20, 12);
        let last_observed = len - free_inputs(len, predict) + m - 2;
        let jitter = |i: usize| {
            if gate.is_some() && i <= last_observed {
                0.04 * (i % 2) as f64
            } else {
                0.0
            }
        };
        let poses: Vec<Pose> = (0..20 + m)
            .map(|i| {
                let a = i as f64 * 0.15;
                Pose::new(
                    i as f64 * 0.4,
                    3.0 * a.sin(),
                    2.0 * (1.0 - a.cos()) + jitter(i),
                    a + 0.3,
                )
            })
            .collect();
        let b = make_rollout_batch(&spec, &[&poses], &[len], len, predict, &device);
        let out = forward_rollout(&net, &b, &spec);
        let dist: Vec<f32> = super::super::net::values(out.dist);
        let yaw_err: Vec<f32> = super::super::net::values(out.yaw_err);
        // Serving: observe the poses up to the last observed input (9 inputs from pose m − 1 on,
        // after the poses their first needs), roll 12 out.
        let observed = &poses[..=last_observed];
        let warm = advance(&w, &spec, vec![None], &[observed]).unwrap();
        if let Some(g) = gate {
            assert_eq!(warm[0].smooth, g > -0.5, "the gate {g} on a jittery walk");
        }
        let opts = RolloutOptions {
            horizon: predict,
            dt: 0.4,
            mode: RolloutMode::Mean,
            sigma_scale: 1.0,
            standstill_step: 0.08,
            mean_row: false,
        };
        let traj = rollout(&w, &spec, &warm, &[0], &opts).unwrap();
        let first = len - free_inputs(len, predict) - 1; // the step whose output is the first prediction
        for (k, p) in traj[0][0].iter().enumerate() {
            let truth = &poses[observed.len() + k];
            let want = (p.x - truth.x).hypot(p.y - truth.y);
            let got = f64::from(dist[first + k]);
            assert!(
                (got - want).abs() < 1e-3,
                "{mode:?}, base window {base_window}, gate {gate:?}, step {k}: {got} vs {want}"
            );
            let dyaw = tpose_core::pose::wrap_angle(p.yaw - truth.yaw);
            let want = 2.0 - 2.0 * (0.5 * dyaw).cos().abs();
            let got = f64::from(yaw_err[first + k]);
            assert!(
                (got - want).abs() < 1e-3,
                "yaw at step {k}: {got} vs {want}"
            );
        }
        assert!(
            dist[first + 11] > 0.05,
            "{mode:?}: a random head drifts away"
        );
    }
}
