//! What an offline replay measured: per step, per speed class and pooled, after the warm-up, and
//! the learning curve; the sums they are made of and the per-site oracle's areas.

use serde::Serialize;

use super::pending::Outcome;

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
pub(super) struct Sums {
    pub(super) n: u64,
    inside: [u64; 2],
    err: [f64; 4],
    area_served: f64,
    area_fitted: f64,
    scale: [f64; 2],
}

impl Sums {
    pub(super) fn add(&mut self, o: &Outcome) {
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

    pub(super) fn class_scores(&self, class: u8) -> ClassScores {
        let n = self.n.max(1) as f64;
        ClassScores {
            class,
            outcomes: self.n,
            inside_1sigma: self.inside[0] as f64 / n,
            inside_2sigma: self.inside[1] as f64 / n,
            scale_1sigma: self.scale[0] / n,
            scale_2sigma: self.scale[1] / n,
        }
    }

    pub(super) fn scores(&self, step: usize, oracle: f64) -> StepScores {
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

pub(super) fn point(s: &Sums, seen: u64) -> CurvePoint {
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
pub(super) fn oracle_areas(
    rows: &mut [(usize, u8, f64, f64)],
    horizon: usize,
    level: f64,
) -> Vec<(f64, u64)> {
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
