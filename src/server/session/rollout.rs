//! Rollout: every warm track of a frame predicted in one batched call per step, alone or in a
//! batch with its client's other frames that are ready now ([`crate::server::batch`]), each
//! track's draws seeded by what the promise names only.

use std::sync::Arc;

use crate::server::batch::{BatchKey, Batcher};
use crate::server::options::Options;
use crate::server::registry::ServedModel;
use crate::server::schedule::ClientCores;
use tpose_core::data::split::{FNV1A_OFFSET, fnv1a_extend};
use tpose_core::error::Result;
use tpose_core::model::StepModel;
use tpose_core::rollout::{RolloutOptions, TrackRollout, WarmState, rollout_full};

/// What one frame's rollout runs on: its model step (split over idle cores), the client's turns
/// on the cores, and the batcher when frames of a client are batched.
pub(super) struct Rollout<'a> {
    pub step: &'a dyn StepModel,
    pub cores: &'a ClientCores<'a>,
    pub batcher: Option<&'a Batcher>,
    pub client: Arc<str>,
}

impl Rollout<'_> {
    /// The rollouts of `warm` (the states of tracks `ids`) with `opts` on `model`.
    pub(super) fn run(
        &self,
        model: &ServedModel,
        opts: &Options,
        warm: &[WarmState],
        ids: &[&str],
    ) -> Result<Vec<TrackRollout>> {
        let meta = model.meta();
        let seeds: Vec<u64> = warm
            .iter()
            .zip(ids)
            .map(|(w, id)| {
                let t = w.recent.as_slice().last().map_or(0.0, |p| p.t);
                prediction_seed(opts.seed, &model.version, id, t)
            })
            .collect();
        let ro = RolloutOptions {
            horizon: opts.horizon,
            dt: meta.dt,
            mode: opts.mode,
            sigma_scale: meta.sigma_scale,
            standstill_step: 0.2 * meta.dt,
        };
        match self.batcher {
            Some(batcher) => {
                let key = BatchKey {
                    client: self.client.clone(),
                    model: model.name.clone(),
                    version: model.version.clone(),
                    horizon: ro.horizon,
                    mode: ro.mode,
                };
                batcher.rollout(
                    key,
                    self.step,
                    self.cores,
                    &meta.features,
                    warm,
                    &seeds,
                    &ro,
                )
            }
            None => rollout_full(self.step, &meta.features, warm, &seeds, &ro),
        }
    }
}

/// The seed of one prediction's draws: a function of what the promise names (the request's
/// seed, the model version, the track and the time the prediction starts from, the last grid
/// pose of its history) and of nothing else: not of the other tracks of its frame or batch, not
/// of how many predictions came before. FNV-1a over those, then SplitMix64's finaliser so that
/// neighbouring stamps give unrelated streams.
pub fn prediction_seed(seed: u64, model_version: &str, track_id: &str, t: f64) -> u64 {
    let h = [
        &seed.to_le_bytes()[..],
        model_version.as_bytes(),
        &[0xff],
        track_id.as_bytes(),
        &[0xff],
        &t.to_bits().to_le_bytes(),
    ]
    .into_iter()
    .fold(FNV1A_OFFSET, fnv1a_extend);
    let mut z = h.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_named_input_moves_the_seed() {
        let s = prediction_seed(7, "abc", "p1", 0.4);
        assert_eq!(s, prediction_seed(7, "abc", "p1", 0.4));
        for other in [
            prediction_seed(8, "abc", "p1", 0.4),
            prediction_seed(7, "abd", "p1", 0.4),
            prediction_seed(7, "abc", "p2", 0.4),
            prediction_seed(7, "abc", "p1", 0.8),
            // The separators keep the fields apart.
            prediction_seed(7, "abcp", "1", 0.4),
        ] {
            assert_ne!(s, other);
        }
    }
}
