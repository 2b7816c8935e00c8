//! A frame's shadow work: each predicted track's shadow state brought up to its ring (the new
//! grid poses fed, or the whole ring after a gap or a new shadow version), then one mean
//! rollout per track on the shadow model, kept beside the served prediction for scoring. It
//! runs on the frame's own thread, outside the clients' turns, and only when no other work
//! waits for the cores and the shadow's share of them (`shadow.max_share`, a token bucket of
//! core-seconds: `crate::server::shadow::budget`) is not spent; otherwise the frame runs none
//! (counted) and the tracks' shadow states are dropped, to be rebuilt.

use super::Job;
use crate::server::metrics::Metrics;
use crate::server::options::Options;
use crate::server::shadow::ShadowRun;
use crate::server::shadow::budget::CoreBudget;
use crate::server::track::ShadowTrack;
use tpose_core::forecast::Forecast;
use tpose_core::pose::Pose;
use tpose_core::region::RegionRadii;
use tpose_core::rollout::{RolloutMode, RolloutOptions, WarmState, advance, rollout_full};

/// What one track's shadow needs this frame: its state (None: from the ring's start) and the
/// poses to feed.
struct Need {
    job: usize,
    start: Option<WarmState>,
    feed: Vec<Pose>,
}

/// Runs the shadow's work for the jobs of `ready` (tracks just predicted), if it may.
pub(super) fn shadow_frame(
    run: &ShadowRun,
    budget: &CoreBudget,
    busy: bool,
    jobs: &mut [Job],
    ready: &[usize],
    opts: &Options,
    metrics: &Metrics,
) {
    let version = &run.model.version;
    let spec = &run.model.meta().features;
    let needs: Vec<Need> = ready
        .iter()
        .filter_map(|&j| {
            let t = &jobs[j].track;
            let current = t.shadow.as_ref().filter(|sh| {
                sh.version == *version && t.ring.front().is_some_and(|p| p.t <= sh.last_t + 1e-9)
            });
            match current {
                Some(sh) => Some(Need {
                    job: j,
                    start: Some(sh.warm.clone()),
                    feed: t
                        .ring
                        .iter()
                        .filter(|p| p.t > sh.last_t + 1e-9)
                        .copied()
                        .collect(),
                }),
                None => (t.ring.len() >= spec.min_history()).then_some(Need {
                    job: j,
                    start: None,
                    feed: t.ring.iter().copied().collect(),
                }),
            }
        })
        .collect();
    let started = std::time::Instant::now();
    let skip = if busy {
        Some("busy")
    } else if !budget.allows(started) {
        Some("share")
    } else {
        None
    };
    if let Some(reason) = skip {
        metrics
            .shadow
            .skipped
            .with_label_values(&[run.of.as_str(), reason])
            .inc();
        for &j in ready {
            jobs[j].track.shadow = None;
        }
        return;
    }
    // Charged whatever happens below, errors included.
    let _charge = Charge { budget, started };
    let step = &*run.model.step;
    // Tracks whose shadow has seen every pose already keep their state as it is.
    let (fed, kept): (Vec<Need>, Vec<Need>) = needs
        .into_iter()
        .partition(|n| n.start.is_none() || !n.feed.is_empty());
    let seqs: Vec<&[Pose]> = fed.iter().map(|n| n.feed.as_slice()).collect();
    let starts: Vec<Option<WarmState>> = fed.iter().map(|n| n.start.clone()).collect();
    let Ok(states) = advance(step, spec, starts, &seqs) else {
        return;
    };
    let mut warm: Vec<(usize, WarmState)> = fed.iter().map(|n| n.job).zip(states).collect();
    warm.extend(kept.into_iter().filter_map(|n| n.start.map(|w| (n.job, w))));
    let meta = run.model.meta();
    let ro = RolloutOptions {
        horizon: opts.horizon,
        dt: meta.dt,
        mode: RolloutMode::Mean,
        sigma_scale: meta.sigma_scale,
        standstill_step: 0.2 * meta.dt,
        mean_row: false,
    };
    let states: Vec<WarmState> = warm.iter().map(|(_, w)| w.clone()).collect();
    let seeds = vec![0; states.len()];
    let Ok(rolled) = rollout_full(step, spec, &states, &seeds, &ro) else {
        return;
    };
    for ((j, w), r) in warm.into_iter().zip(rolled) {
        let Some(last) = w.recent.as_slice().last().copied() else {
            continue;
        };
        let f = Forecast::of_rollout(r, RolloutMode::Mean, |_| RegionRadii::GAUSSIAN, w.smooth);
        let steps = f.steps.iter().filter_map(|st| {
            let g = st.position.as_ref()?;
            Some((
                [st.x, st.y],
                [g.cov[(0, 0)], g.cov[(0, 1)], g.cov[(1, 1)]],
                [st.regions.inner, st.regions.outer],
            ))
        });
        let track = &mut jobs[j].track;
        track.scores.attach_shadow(last.t, version.clone(), steps);
        track.shadow = Some(Box::new(ShadowTrack {
            version: version.clone(),
            warm: w,
            last_t: last.t,
        }));
    }
}

/// Charges the shadow's budget the thread time since `started` when dropped.
struct Charge<'a> {
    budget: &'a CoreBudget,
    started: std::time::Instant,
}

impl Drop for Charge<'_> {
    fn drop(&mut self) {
        self.budget
            .charge(self.started.elapsed(), std::time::Instant::now());
    }
}
