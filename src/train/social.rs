//! PROBE (not for main): social context for the rollout. Each step's input gains five features
//! from the other people of the same scene at the same time: a Gaussian-weighted sum of their
//! offsets from the person, of their velocities relative to the person's, and of the weights.
//! Observed steps see the neighbours as recorded; fed (future) steps see them extrapolated at
//! constant velocity from the last observed step, as a live server would know them.

use std::collections::HashMap;

use burn::tensor::{Device, Tensor, TensorData};

use crate::pose::Pose;
use crate::track::Track;

pub const SOCIAL_DIMS: usize = 5;
const SIGMA: f32 = 1.5;
const VEL_SCALE: f32 = 0.5;
const MAX_NEIGHBOURS: usize = 12;

/// Who is where when: (scene, time step) → (track, pose index).
pub struct SocialIndex {
    at: HashMap<(usize, i64), Vec<(usize, usize)>>,
    scene: Vec<usize>,
    dt: f64,
}

impl SocialIndex {
    pub fn new(tracks: &[Track], dt: f64) -> SocialIndex {
        let mut names: HashMap<&str, usize> = HashMap::new();
        let mut scene = Vec::new();
        let mut at: HashMap<(usize, i64), Vec<(usize, usize)>> = HashMap::new();
        for (ti, tr) in tracks.iter().enumerate() {
            let n = names.len();
            let s = *names
                .entry(super::balance::scene_of(&tr.id))
                .or_insert(n);
            scene.push(s);
            for (k, p) in tr.poses.iter().enumerate() {
                at.entry((s, (p.t / dt).round() as i64))
                    .or_default()
                    .push((ti, k));
            }
        }
        SocialIndex { at, scene, dt }
    }

    /// The others at the time of pose `k` of track `ego`: `[x, y, vx, vy]` (velocity per step,
    /// from their previous pose; 0 for someone just appeared).
    pub fn around(&self, tracks: &[Track], ego: usize, k: usize) -> Vec<[f64; 4]> {
        let p: &Pose = &tracks[ego].poses[k];
        let key = (self.scene[ego], (p.t / self.dt).round() as i64);
        let Some(list) = self.at.get(&key) else {
            return Vec::new();
        };
        list.iter()
            .filter(|&&(ti, _)| ti != ego)
            .map(|&(ti, pk)| {
                let q = &tracks[ti].poses[pk];
                let (vx, vy) = if pk > 0 {
                    let r = &tracks[ti].poses[pk - 1];
                    (q.x - r.x, q.y - r.y)
                } else {
                    (0.0, 0.0)
                };
                [q.x, q.y, vx, vy]
            })
            .collect()
    }
}

/// Neighbours of every step of a rollout batch, in the slices' (rotated) frame relative to
/// each slice's first pose: positions and velocities `[T, B, N, 2]`, mask `[T, B, N]`.
#[derive(Debug)]
pub struct SocialBatch {
    pub pos: Tensor<4>,
    pub vel: Tensor<4>,
    pub mask: Tensor<3>,
    pub on: f32,
}

/// `slices[j]`: (track, start pose, rotation angle of the augmentation about the first pose).
#[allow(clippy::too_many_arguments)]
pub fn social_batch(
    index: &SocialIndex,
    tracks: &[Track],
    slices: &[(usize, usize, f64)],
    lens: &[usize],
    t: usize,
    predict: usize,
    m: usize,
    on: f32,
    device: &Device,
) -> SocialBatch {
    let b = slices.len();
    let mut all: Vec<Vec<[f64; 4]>> = Vec::with_capacity(t * b);
    let mut n_max = 1;
    let mut grid: Vec<Vec<[f64; 4]>> = vec![Vec::new(); t * b];
    for (j, (&(ti, start, angle), &len)) in slices.iter().zip(lens).enumerate() {
        let len = len.min(t);
        let free = super::rollout_loss::free_inputs(len, predict);
        let first_free = len - free;
        let last_observed = m - 1 + first_free.saturating_sub(1);
        let poses = &tracks[ti].poses;
        let o = &poses[start];
        let (sn, cs) = angle.sin_cos();
        for s in 0..len {
            let i = m - 1 + s;
            let (k, ahead) = if i <= last_observed {
                (start + i, 0.0)
            } else {
                (start + last_observed, (i - last_observed) as f64)
            };
            let me = &poses[k];
            let mut nbs = index.around(tracks, ti, k);
            for nb in nbs.iter_mut() {
                nb[0] += ahead * nb[2];
                nb[1] += ahead * nb[3];
            }
            nbs.sort_by(|a, c| {
                let da = (a[0] - me.x).powi(2) + (a[1] - me.y).powi(2);
                let dc = (c[0] - me.x).powi(2) + (c[1] - me.y).powi(2);
                da.total_cmp(&dc)
            });
            nbs.truncate(MAX_NEIGHBOURS);
            let rotated: Vec<[f64; 4]> = nbs
                .iter()
                .map(|nb| {
                    let (dx, dy) = (nb[0] - o.x, nb[1] - o.y);
                    [
                        cs * dx - sn * dy,
                        sn * dx + cs * dy,
                        cs * nb[2] - sn * nb[3],
                        sn * nb[2] + cs * nb[3],
                    ]
                })
                .collect();
            n_max = n_max.max(rotated.len());
            grid[s * b + j] = rotated;
        }
    }
    all.extend(grid);
    let mut pos = vec![0.0f32; t * b * n_max * 2];
    let mut vel = vec![0.0f32; t * b * n_max * 2];
    let mut mask = vec![0.0f32; t * b * n_max];
    for (cell, nbs) in all.iter().enumerate() {
        for (q, nb) in nbs.iter().enumerate() {
            let at = cell * n_max + q;
            pos[2 * at] = nb[0] as f32;
            pos[2 * at + 1] = nb[1] as f32;
            vel[2 * at] = nb[2] as f32;
            vel[2 * at + 1] = nb[3] as f32;
            mask[at] = 1.0;
        }
    }
    SocialBatch {
        pos: Tensor::<4>::from_data(TensorData::new(pos, [t, b, n_max, 2]), device),
        vel: Tensor::<4>::from_data(TensorData::new(vel, [t, b, n_max, 2]), device),
        mask: Tensor::<3>::from_data(TensorData::new(mask, [t, b, n_max]), device),
        on,
    }
}

/// The five social features of step `s` for positions `pos` `[n, 2]` and displacements `disp`.
pub fn features(sb: &SocialBatch, s: usize, pos: &Tensor<2>, disp: &Tensor<2>) -> Tensor<2> {
    let [_, n, k, _] = sb.pos.dims();
    let q = sb.pos.clone().narrow(0, s, 1).reshape([n, k, 2]);
    let u = sb.vel.clone().narrow(0, s, 1).reshape([n, k, 2]);
    let mask = sb.mask.clone().narrow(0, s, 1).reshape([n, k, 1]);
    let p = pos.clone().reshape([n, 1, 2]).expand([n, k, 2]);
    let v = disp.clone().reshape([n, 1, 2]).expand([n, k, 2]);
    let sigma: f32 = std::env::var("TPOSE_SOCIAL_SIGMA")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(SIGMA);
    let diff = q - p;
    let d2 = diff.clone().square().sum_dim(2);
    let w = d2.mul_scalar(-1.0 / (2.0 * sigma * sigma)).exp() * mask;
    let we = w.clone().expand([n, k, 2]);
    let a = (diff * we.clone()).sum_dim(1).reshape([n, 2]).div_scalar(sigma);
    let b = ((u - v) * we).sum_dim(1).reshape([n, 2]).div_scalar(VEL_SCALE);
    let c = w.sum_dim(1).reshape([n, 1]).div_scalar(2.0);
    // Variant: TPOSE_SOCIAL_PARTS picks which of a (offsets), b (relative velocities), c (weight)
    // are kept; the others are zeroed.
    let parts = std::env::var("TPOSE_SOCIAL_PARTS").unwrap_or_else(|_| "abc".into());
    let keep = |t: Tensor<2>, k: char| if parts.contains(k) { t } else { t.mul_scalar(0.0) };
    Tensor::cat(vec![keep(a, 'a'), keep(b, 'b'), keep(c, 'c')], 1).mul_scalar(sb.on)
}

/// ADE / FDE of the rollout-trained model's in-graph rollout over val slices shaped like the
/// training ones (`len` inputs, the last `predict` positions scored), at most 3000 slices.
#[allow(clippy::too_many_arguments)]
pub fn probe_validate(
    w: &crate::model::LstmWeights,
    spec: &crate::features::FeatureSpec,
    tracks: &[Track],
    index: &SocialIndex,
    len: usize,
    predict: usize,
    on: f32,
    device: &Device,
) -> (f64, f64) {
    let m = spec.min_history();
    let all = crate::windows::seq2seq_by_track(tracks, len + m - 1, 1);
    let stride = all.len().div_ceil(3000).max(1);
    let picked: Vec<_> = all.into_iter().step_by(stride).collect();
    let net = super::TPoseNet::from_weights(w, device);
    let (mut sum, mut n, mut last, mut nb) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for chunk in picked.chunks(256) {
        let seqs: Vec<&[Pose]> = chunk.iter().map(|c| c.2).collect();
        let lens = vec![len; seqs.len()];
        let info: Vec<(usize, usize, f64)> = chunk.iter().map(|c| (c.0, c.1, 0.0)).collect();
        let mut b = super::rollout_loss::make_rollout_batch(spec, &seqs, &lens, len, predict, device);
        b.social = Some(social_batch(index, tracks, &info, &lens, len, predict, m, on, device));
        let out = super::rollout_loss::forward_rollout(&net, &b, spec);
        let d = out.dist * b.scored.clone();
        let tot: f32 = d.clone().sum().into_scalar();
        let cnt: f32 = b.scored.sum().into_scalar();
        let fde: f32 = d.narrow(0, len - 1, 1).sum().into_scalar();
        sum += f64::from(tot);
        n += f64::from(cnt);
        last += f64::from(fde);
        nb += seqs.len();
    }
    (sum / n.max(1.0), last / nb.max(1) as f64)
}
