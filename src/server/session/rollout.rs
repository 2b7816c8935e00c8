//! Rollout: every warm track of a frame predicted in one batched call per step, alone or in a
//! batch with other frames that are ready now ([`crate::server::batch`]), each
//! track's draws seeded by what the promise names only.

use std::sync::Arc;

use crate::server::batch::{BatchKey, Batcher};
use crate::server::options::Options;
use crate::server::registry::ServedModel;
use crate::server::schedule::ClientCores;
use tpose_core::error::Result;
use tpose_core::model::StepModel;
use tpose_core::rollout::{RolloutOptions, TrackRollout, WarmState, prediction_seed, rollout_full};

/// What one frame's rollout runs on: its model step (split over idle cores), the client's turns
/// on the cores, and the batcher when frames are batched.
pub(super) struct Rollout<'a> {
    pub step: &'a dyn StepModel,
    pub cores: &'a ClientCores<'a>,
    pub batcher: Option<&'a Batcher>,
    pub client: Arc<str>,
    /// Roll out each track's mean too ([`RolloutOptions::mean_row`]).
    pub mean_row: bool,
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
            mean_row: self.mean_row,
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
