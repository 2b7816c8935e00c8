//! A data set's tracks replayed in time order through a model as the server serves them: each
//! grid pose fed into its track's warm state, the track's earlier predictions scored against it
//! (the cells learning from the outcomes), then a new prediction served from the cells, all
//! through the functions the server runs. `tpose-train eval --online` reports it.
//!
//! Every track of the set counts as one scope's (one site's robot), as a server would hold
//! them; the first `warmup` share of the predictions is left out of the scores.

use std::collections::HashMap;
use std::sync::Arc;

use serde::Serialize;

use super::book::OnlineBook;
use super::cell::Served;
use super::pending::{Outcome, Pending, position_at};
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

/// Scores of one predicted step (or of all, pooled) after the warm-up.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StepScores {
    /// 1-based; 0 for the pooled scores.
    pub step: usize,
    pub outcomes: u64,
    /// Shares of true positions inside the served 1σ / 2σ regions.
    pub inside_1sigma: f64,
    pub inside_2sigma: f64,
    /// Mean realized errors (m): served mean, the model's mean, constant velocity, gated baseline.
    pub ade_served: f64,
    pub ade_model: f64,
    pub ade_cv: f64,
    pub ade_gated: f64,
    /// Mean areas (m²) of the 2σ regions: served, with the fitted radii, and with a per-site
    /// oracle's (one scale per step and speed class fitted on these outcomes to hold 86.5 %).
    pub area_2sigma_served: f64,
    pub area_2sigma_fitted: f64,
    pub area_2sigma_oracle: f64,
}

/// One point of the learning curve: the outcomes of a stretch since cold start.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CurvePoint {
    /// Outcomes since cold start at the stretch's end.
    pub outcomes: u64,
    pub inside_1sigma: f64,
    pub inside_2sigma: f64,
    pub ade_served: f64,
    pub ade_cv: f64,
    pub ade_model: f64,
}

/// One speed class's outcomes after the warm-up, all steps together.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ClassScores {
    /// The model's region class (`RegionCalibration::class_index`).
    pub class: u8,
    pub outcomes: u64,
    pub inside_1sigma: f64,
    pub inside_2sigma: f64,
    /// Mean factors served on the fitted 1σ / 2σ radii.
    pub scale_1sigma: f64,
    pub scale_2sigma: f64,
}

/// What a replay measured.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplayReport {
    pub dataset: String,
    pub version: String,
    pub online: bool,
    pub predictions: u64,
    pub pooled: StepScores,
    pub steps: Vec<StepScores>,
    /// Share of the scored predictions whose whole path lay inside its 2σ regions.
    pub path_inside_2sigma: f64,
    /// Per speed class (all steps): where a class's regions end up, and with what scale.
    pub classes: Vec<ClassScores>,
    pub curve: Vec<CurvePoint>,
}

#[derive(Default, Clone)]
struct Sums {
    n: u64,
    inside: [u64; 2],
    err: [f64; 4],
    area_served: f64,
    area_fitted: f64,
    scale: [f64; 2],
}

impl Sums {
    fn add(&mut self, o: &Outcome) {
        self.n += 1;
        for r in 0..2 {
            self.inside[r] += u64::from(o.inside(r));
        }
        for (s, e) in self.err.iter_mut().zip(o.errors) {
            *s += e;
        }
        for (s, x) in self.scale.iter_mut().zip(o.scale) {
            *s += x;
        }
        let f = o.fitted[1];
        self.area_fitted += o.unit_area * f * f;
        let s = f * o.scale[1];
        self.area_served += o.unit_area * s * s;
    }

    fn scores(&self, step: usize, oracle: f64) -> StepScores {
        let n = self.n.max(1) as f64;
        StepScores {
            step,
            outcomes: self.n,
            inside_1sigma: self.inside[0] as f64 / n,
            inside_2sigma: self.inside[1] as f64 / n,
            ade_served: self.err[0] / n,
            ade_model: self.err[1] / n,
            ade_cv: self.err[2] / n,
            ade_gated: self.err[3] / n,
            area_2sigma_served: self.area_served / n,
            area_2sigma_fitted: self.area_fitted / n,
            area_2sigma_oracle: oracle,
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
        for ((&(i, j), w), r) in ready.iter().zip(&warm).zip(rolled) {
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
            let s = correct(&mut f.steps, &mut f.samples, &from, base, &served);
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
            .map(|(&class, s)| {
                let n = s.n.max(1) as f64;
                ClassScores {
                    class,
                    outcomes: s.n,
                    inside_1sigma: s.inside[0] as f64 / n,
                    inside_2sigma: s.inside[1] as f64 / n,
                    scale_1sigma: s.scale[0] / n,
                    scale_2sigma: s.scale[1] / n,
                }
            })
            .collect(),
        curve,
    })
}

fn point(s: &Sums, seen: u64) -> CurvePoint {
    let n = s.n.max(1) as f64;
    CurvePoint {
        outcomes: seen,
        inside_1sigma: s.inside[0] as f64 / n,
        inside_2sigma: s.inside[1] as f64 / n,
        ade_served: s.err[0] / n,
        ade_cv: s.err[2] / n,
        ade_model: s.err[1] / n,
    }
}

/// Per step: the mean 2σ area (and the outcomes) under the oracle's radii, one scale per step
/// and class, the `level` quantile of the distances over the fitted radius.
fn oracle_areas(rows: &mut [(usize, u8, f64, f64)], horizon: usize, level: f64) -> Vec<(f64, u64)> {
    rows.sort_by(|a, b| (a.0, a.1).cmp(&(b.0, b.1)).then(a.2.total_cmp(&b.2)));
    let mut out = vec![(0.0, 0u64); horizon];
    let mut start = 0;
    while start < rows.len() {
        let key = (rows[start].0, rows[start].1);
        let end = start
            + rows[start..]
                .iter()
                .take_while(|r| (r.0, r.1) == key)
                .count();
        let group = &rows[start..end];
        let q = group[((level * group.len() as f64).ceil() as usize).clamp(1, group.len()) - 1].2;
        let q = if q.is_finite() { q } else { 0.0 };
        if let Some(o) = out.get_mut(key.0) {
            o.0 += group.iter().map(|r| r.3 * q * q).sum::<f64>();
            o.1 += group.len() as u64;
        }
        start = end;
    }
    for o in &mut out {
        o.0 /= o.1.max(1) as f64;
    }
    out
}
