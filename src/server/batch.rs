//! Rollouts of several frames in one batch, as Triton's dynamic batcher does: a frame that is
//! ready to roll out joins an open batch of the same model version and options, if one is
//! waiting for a core, or opens one. The batch's first frame (its leader) waits for its
//! client's turn on a core; whatever joined by then is rolled out with it, one model call per
//! step instead of one per frame, and each frame takes its tracks' rollouts back. An idle
//! server batches nothing (the turn comes at once); many small streams, which would otherwise
//! pay the per-call cost of the model frame by frame, share it: a fleet's robots as much as one
//! client's streams. Every track keeps its own random stream, so a track's rollout does not
//! depend on the frames beside it.
//!
//! Fairness across clients: the leader's turns charge its client for the whole batch, and the
//! leader then bills every other client its share (rows in proportion to its tracks), so each
//! client's account in the fair scheduler is what it would be alone. A frame joins another
//! client's batch only while the batch stays under [`MAX_SHARED_ROWS`] rows a step and only when
//! the scheduler would serve the leader's client no later than its own, so that sharing never
//! makes a frame wait behind a client that the scheduler would put after it.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};

use tpose_core::error::{Error, Result};
use tpose_core::features::FeatureSpec;
use tpose_core::model::{Cores, StepModel};

use super::schedule::ClientCores;
use tpose_core::rollout::{RolloutMode, RolloutOptions, TrackRollout, WarmState, rollout_full};

/// The most rows a step of a batch holds with frames of more than one client in it: about 100
/// tracks of 20 samples, so that a frame never waits behind a long batch of another client's (a
/// worst-case frame exceeds it alone and shares with nobody).
pub const MAX_SHARED_ROWS: usize = 2048;

/// A frame's client and what frames must share to be rolled out together.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchKey {
    pub client: Arc<str>,
    pub model: String,
    /// Frames of two versions of a model (a reload between them) never share a batch.
    pub version: Arc<str>,
    pub horizon: usize,
    pub mode: RolloutMode,
}

impl BatchKey {
    /// Whether a frame of `other` rolls out the same way: the same model version, horizon and
    /// mode (and so the same trajectories per track, and the same rows per track).
    fn rolls_with(&self, other: &BatchKey) -> bool {
        self.model == other.model
            && self.version == other.version
            && self.horizon == other.horizon
            && self.mode == other.mode
    }
}

/// The open batches (a few: one per client, model and options waiting for a core).
#[derive(Debug, Default)]
pub struct Batcher {
    open: Mutex<Vec<(BatchKey, Arc<Batch>)>>,
}

#[derive(Debug, Default)]
struct Batch {
    inner: Mutex<Inner>,
    done: Condvar,
}

#[derive(Debug, Default)]
struct Inner {
    warm: Vec<WarmState>,
    seeds: Vec<u64>,
    /// Each frame's client and tracks, the leader's first: who is billed for what.
    members: Vec<(Arc<str>, usize)>,
    /// The rollouts, one per track in the order they joined; each frame takes its own.
    result: Option<std::result::Result<Vec<Option<TrackRollout>>, Failed>>,
}

/// Why a batch has no rollouts: cancelled (its leader's stream ended), or an error.
#[derive(Debug, Clone)]
enum Failed {
    Cancelled,
    Error(String),
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Ends the batch on drop if its leader did not (a panic in the rollout): the frames that
/// joined are answered with an error instead of waiting for ever.
struct Finish<'a>(&'a Batch);

impl Drop for Finish<'_> {
    fn drop(&mut self) {
        let mut inner = lock(&self.0.inner);
        if inner.result.is_none() {
            inner.result = Some(Err(Failed::Error(
                "the frame that led this batch failed".into(),
            )));
        }
        drop(inner);
        self.0.done.notify_all();
    }
}

impl Batcher {
    /// The rollouts of `warm` (seeded by `seeds`), batched with other frames of `key` that are
    /// ready at the same time; `model` runs on `cores`, the caller's (its client's turns, its
    /// cancellation). A frame whose batch was cancelled with its leader's stream, while its
    /// own goes on, rolls out again by itself.
    #[allow(clippy::too_many_arguments)]
    pub fn rollout(
        &self,
        key: BatchKey,
        model: &dyn StepModel,
        cores: &ClientCores<'_>,
        spec: &FeatureSpec,
        warm: &[WarmState],
        seeds: &[u64],
        o: &RolloutOptions,
    ) -> Result<Vec<TrackRollout>> {
        let n = warm.len();
        let k = o.mode.trajectories();
        let (batch, first, leader) = {
            let mut open = lock(&self.open);
            let joinable = |lead: &BatchKey, b: &Batch| {
                if !lead.rolls_with(&key) {
                    return false;
                }
                if lead.client == key.client {
                    return true;
                }
                let rows = (lock(&b.inner).warm.len() + n).saturating_mul(k);
                rows <= MAX_SHARED_ROWS && cores.served_no_later(&lead.client)
            };
            match open.iter().find(|(lead, b)| joinable(lead, b)) {
                Some((_, b)) => {
                    let b = b.clone();
                    let mut inner = lock(&b.inner);
                    let first = inner.warm.len();
                    inner.warm.extend_from_slice(warm);
                    inner.seeds.extend_from_slice(seeds);
                    inner.members.push((key.client.clone(), n));
                    drop(inner);
                    (b, first, false)
                }
                None => {
                    let b = Arc::new(Batch {
                        inner: Mutex::new(Inner {
                            warm: warm.to_vec(),
                            seeds: seeds.to_vec(),
                            members: vec![(key.client.clone(), n)],
                            result: None,
                        }),
                        done: Condvar::new(),
                    });
                    open.push((key.clone(), b.clone()));
                    (b, 0, true)
                }
            }
        };
        if leader {
            let finish = Finish(&batch);
            // Others join while this frame waits for its client's turn on a core.
            let turn = cores.run_held(0, &mut || {});
            lock(&self.open).retain(|(_, b)| !Arc::ptr_eq(b, &batch));
            let (warm, seeds, members) = {
                let mut inner = lock(&batch.inner);
                (
                    std::mem::take(&mut inner.warm),
                    std::mem::take(&mut inner.seeds),
                    std::mem::take(&mut inner.members),
                )
            };
            let before = cores.charged();
            let rolled = turn.and_then(|()| rollout_full(model, spec, &warm, &seeds, o));
            // Every track costs the same rows: each other client pays its tracks' share.
            let rows = cores.charged().saturating_sub(before);
            let tracks = warm.len().max(1) as u64;
            for (client, t) in members.iter().filter(|(c, _)| *c != key.client) {
                cores.bill(client, rows.saturating_mul(*t as u64) / tracks);
            }
            let mut inner = lock(&batch.inner);
            inner.result = Some(match rolled {
                Ok(r) => Ok(r.into_iter().map(Some).collect()),
                Err(Error::Cancelled(_)) => Err(Failed::Cancelled),
                Err(e) => Err(Failed::Error(e.to_string())),
            });
            drop(inner);
            drop(finish);
        }
        // A frame that waits for its batch's leader takes no core: the leader may split its
        // steps over the one this frame would count as taken.
        let _aside = (!leader).then(|| cores.aside());
        let mut inner = lock(&batch.inner);
        while inner.result.is_none() {
            inner = batch.done.wait(inner).unwrap_or_else(|e| e.into_inner());
        }
        match inner.result.as_mut() {
            Some(Ok(all)) => Ok(all
                .iter_mut()
                .skip(first)
                .take(n)
                .map(|r| r.take().unwrap_or_default())
                .collect()),
            Some(Err(Failed::Cancelled)) if cores.is_cancelled() => {
                Err(Error::Cancelled("the stream ended".into()))
            }
            Some(Err(Failed::Cancelled)) => {
                drop(inner);
                rollout_full(model, spec, warm, seeds, o)
            }
            Some(Err(Failed::Error(m))) => Err(Error::Inference(m.clone())),
            None => Err(Error::Inference("the batch ended without an answer".into())),
        }
    }
}
