//! A data set's tracks replayed in time order through a model as the server serves them: each
//! grid pose fed into its track's warm state, the track's earlier predictions scored against it
//! (the cells learning from the outcomes), then a new prediction served from the cells, all
//! through the functions the server runs. `tpose-train eval --online` reports it.
//!
//! Every track of the set counts as one scope's (one site's robot), as a server would hold
//! them; the first `warmup` share of the predictions is left out of the scores.

use std::collections::HashMap;
use std::sync::Arc;

use super::book::OnlineBook;
use super::cell::Served;
use super::pending::{Pending, position_at};
pub use super::scores::{ClassScores, CurvePoint, ReplayReport, StepScores};
use super::scores::{Sums, oracle_areas, point};
use super::serve::{baselines, correct};
use super::{ModeKind, OnlineConfig};
use crate::data::Dataset;
use crate::error::Result;
use crate::forecast::Forecast;
use crate::model::{ModelMeta, StepModel};
use crate::region::last_speed;
use crate::rollout::{
    RolloutMode, RolloutOptions, WarmState, advance, prediction_seed, rollout_full,
};

/// The scope every replayed track is served from.
const SCOPE: &str = "replay";

/// How to replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayOptions {
    pub horizon: usize,
    /// Sampled trajectories per prediction (the server's default mode).
    pub samples: usize,
    pub seed: u64,
    /// The online correction; None: the fitted radii and the model's mean, as without it.
    pub online: Option<OnlineConfig>,
    /// Share of the predictions, from the start, left out of the scores.
    pub warmup: f64,
    /// Outcomes per point of the learning curve.
    pub curve_every: usize,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            horizon: 12,
            samples: 20,
            seed: 0,
            online: Some(OnlineConfig::default()),
            warmup: 0.3,
            curve_every: 2000,
        }
    }
}

struct Live {
    warm: Option<WarmState>,
    pending: Vec<(u64, Pending)>,
}

/// Replays `ds` (tracks on the model's grid) through `model` of `version`.
pub fn replay(
    ds: &Dataset,
    model: &dyn StepModel,
    meta: &ModelMeta,
    version: &str,
    o: &ReplayOptions,
) -> Result<ReplayReport> {
    let spec = &meta.features;
    let needs = spec.min_history().max(2);
    let cfg = o.online.unwrap_or_default();
    let mut book = OnlineBook::new(cfg, 1);
    let version: Arc<str> = version.into();
    let mode = RolloutMode::Sampled {
        samples: o.samples.max(1),
    };
    let ro = RolloutOptions {
        horizon: o.horizon,
        dt: meta.dt,
        mode,
        sigma_scale: meta.sigma_scale,
        standstill_step: 0.2 * meta.dt,
        // The correction mixes the model's mean rollout, as the server does.
        mean_row: o.online.is_some(),
    };
    let total: u64 = ds
        .tracks
        .iter()
        .map(|t| (t.poses.len() + 1).saturating_sub(needs) as u64)
        .sum();
    let scored_from = (o.warmup.clamp(0.0, 1.0) * total as f64).ceil() as u64;
    // Every grid pose, in time order.
    let mut events: Vec<(f64, usize, usize)> = ds
        .tracks
        .iter()
        .enumerate()
        .flat_map(|(i, t)| t.poses.iter().enumerate().map(move |(j, p)| (p.t, i, j)))
        .collect();
    events.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut live: HashMap<usize, Live> = HashMap::new();
    let (mut steps, mut all) = (vec![Sums::default(); o.horizon], Sums::default());
    let mut classes: std::collections::BTreeMap<u8, Sums> = std::collections::BTreeMap::new();
    let mut stretch = Sums::default();
    let mut curve = Vec::new();
    let mut oracle: Vec<(usize, u8, f64, f64)> = Vec::new();
    let (mut made, mut paths, mut whole) = (0u64, 0u64, 0u64);
    let mut seen = 0u64;
    let mut at = 0;
    while at < events.len() {
        // One frame: the poses of a grid time, each track once.
        let t0 = events[at].0;
        let mut frame: Vec<(usize, usize)> = Vec::new();
        while at < events.len()
            && events[at].0 < t0 + 0.5 * meta.dt
            && !frame.iter().any(|f| f.0 == events[at].1)
        {
            frame.push((events[at].1, events[at].2));
            at += 1;
        }
        // Feed.
        let feeding: Vec<(usize, usize)> = frame
            .iter()
            .copied()
            .filter(|&(i, j)| live.get(&i).is_some_and(|l| l.warm.is_some()) || j + 1 >= needs)
            .collect();
        let starts: Vec<Option<WarmState>> = feeding
            .iter()
            .map(|(i, _)| live.get(i).and_then(|l| l.warm.clone()))
            .collect();
        let seqs: Vec<&[crate::pose::Pose]> = feeding
            .iter()
            .zip(&starts)
            .map(|(&(i, j), s)| {
                let p = &ds.tracks[i].poses;
                if s.is_some() { &p[j..=j] } else { &p[..=j] }
            })
            .collect();
        let warmed = advance(model, spec, starts, &seqs)?;
        for (&(i, j), w) in feeding.iter().zip(warmed) {
            let l = live.entry(i).or_insert(Live {
                warm: None,
                pending: Vec::new(),
            });
            l.warm = Some(w);
            // Score earlier predictions against the truth up to this pose.
            let poses = &ds.tracks[i].poses[..=j];
            let recent = &poses[poses.len().saturating_sub(o.horizon + 2)..];
            let now = poses[j].t;
            for (seq, p) in l.pending.iter_mut() {
                let counted = *seq >= scored_from;
                let mut outs = Vec::new();
                p.score(now, |t| position_at(recent, t), |out| outs.push(out));
                for out in outs {
                    if o.online.is_some() {
                        book.learn(SCOPE, p, &out);
                    }
                    seen += 1;
                    stretch.add(&out);
                    if stretch.n as usize >= o.curve_every.max(1) {
                        curve.push(point(&stretch, seen));
                        stretch = Sums::default();
                    }
                    if counted {
                        all.add(&out);
                        classes.entry(p.class).or_default().add(&out);
                        if let Some(s) = steps.get_mut(out.step) {
                            s.add(&out);
                        }
                        let f = out.fitted[1];
                        oracle.push((out.step, p.class, out.distance / f, out.unit_area * f * f));
                    }
                }
                if counted && let Some(inside) = p.path_inside() {
                    paths += 1;
                    whole += u64::from(inside);
                }
            }
            l.pending.retain(|(_, p)| p.open() > 0);
        }
        // Predict.
        let ready: Vec<(usize, usize)> = feeding;
        if ready.is_empty() || o.horizon == 0 {
            continue;
        }
        let warm: Vec<WarmState> = ready
            .iter()
            .filter_map(|(i, _)| live.get(i).and_then(|l| l.warm.clone()))
            .collect();
        let seeds: Vec<u64> = ready
            .iter()
            .map(|&(i, j)| {
                prediction_seed(o.seed, &version, &ds.tracks[i].id, ds.tracks[i].poses[j].t)
            })
            .collect();
        let rolled = rollout_full(model, spec, &warm, &seeds, &ro)?;
        for ((&(i, j), w), mut r) in ready.iter().zip(&warm).zip(rolled) {
            let mean_path = std::mem::take(&mut r.mean_path);
            let recent = w.recent.as_slice();
            let speed = last_speed(recent);
            let class = meta.region_class(speed, w.smooth);
            let mut f =
                Forecast::of_rollout(r, mode, |h| meta.region_radii(h, speed, w.smooth), w.smooth);
            let served = if o.online.is_some() {
                book.served(SCOPE, &version, (ModeKind::Sampled, class), f.steps.len())
            } else {
                vec![Served::FITTED; f.steps.len()]
            };
            let from = ds.tracks[i].poses[j];
            let base = baselines(recent, spec.base_displacement(recent, w.smooth));
            let s = correct(
                &mut f.steps,
                &mut f.samples,
                &from,
                base,
                &served,
                &mean_path,
            );
            let p = Pending::new(
                version.clone(),
                (ModeKind::Sampled, class),
                &from,
                meta.dt,
                base,
                &s,
            );
            if let Some(l) = live.get_mut(&i) {
                l.pending.push((made, p));
            }
            made += 1;
        }
        // A track whose last pose this was is done.
        for &(i, j) in &frame {
            if j + 1 == ds.tracks[i].poses.len() {
                live.remove(&i);
            }
        }
    }
    if stretch.n > 0 {
        curve.push(point(&stretch, seen));
    }
    let oracle_area = oracle_areas(&mut oracle, o.horizon, cfg.level_2sigma);
    Ok(ReplayReport {
        dataset: ds.name.clone(),
        version: version.to_string(),
        online: o.online.is_some(),
        predictions: made,
        pooled: all.scores(
            0,
            oracle_area.iter().map(|(a, n)| a * *n as f64).sum::<f64>() / all.n.max(1) as f64,
        ),
        steps: steps
            .iter()
            .enumerate()
            .map(|(h, s)| s.scores(h + 1, oracle_area.get(h).map_or(0.0, |a| a.0)))
            .collect(),
        path_inside_2sigma: whole as f64 / paths.max(1) as f64,
        classes: classes
            .iter()
            .map(|(&class, s)| s.class_scores(class))
            .collect(),
        curve,
    })
}
