//! The paper's metrics (ADE, FDE, AEDE), error per predicted step, best-of-K for sampled
//! predictors, and the calibration of predicted position Gaussians (1σ / 2σ coverage).

use nalgebra::Vector2;

use crate::forecast::Forecast;
use crate::pose::{Pose, angle_distance};
use crate::region::{RegionRadii, inside};

/// Mean displacement over the steps of one trajectory (one window's term of ADE).
pub fn displacement_errors(pred: &[(f64, f64)], truth: &[Pose]) -> Vec<f64> {
    pred.iter()
        .zip(truth)
        .map(|(p, t)| (p.0 - t.x).hypot(p.1 - t.y))
        .collect()
}

/// AEDE term: min(|ez_p − ez_g|, 2π − |ez_p − ez_g|) of two yaws, in degrees.
pub fn yaw_error_deg(pred_yaw: f64, true_yaw: f64) -> f64 {
    angle_distance(pred_yaw, true_yaw).to_degrees()
}

/// Calibration of one predicted step: share of true positions inside the 1σ and 2σ ellipses.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Coverage {
    /// Over all steps of all windows.
    pub all: f64,
    /// Per predicted step.
    pub per_step: Vec<f64>,
}

/// Best-of-K: per window the smallest ADE and the smallest FDE over K samples, then averaged.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BestOfK {
    pub k: usize,
    pub ade: f64,
    pub fde: f64,
}

/// The metrics of one predictor on a set of windows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Metrics {
    pub windows: usize,
    pub ade: Option<f64>,
    pub fde: Option<f64>,
    pub aede_deg: Option<f64>,
    pub per_step_ade: Vec<f64>,
    pub per_step_aede_deg: Option<Vec<f64>>,
    pub best_of_k: Option<BestOfK>,
    /// Coverage of the regions the predictor states (its calibrated radii, else the Gaussian's).
    pub coverage_1sigma: Option<Coverage>,
    pub coverage_2sigma: Option<Coverage>,
    /// Coverage of the plain 1σ / 2σ ellipses, when the predictor states calibrated regions.
    pub gaussian_coverage_1sigma: Option<Coverage>,
    pub gaussian_coverage_2sigma: Option<Coverage>,
    /// Squared Mahalanobis distance of every true position, `[step][window]` (what the regions
    /// are fitted on).
    #[serde(skip)]
    pub mahalanobis2: Vec<Vec<f64>>,
}

/// Accumulates metrics window by window.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    pred: usize,
    windows: usize,
    disp: Vec<f64>,
    yaw: Vec<f64>,
    yaw_windows: usize,
    best: Option<(usize, f64, f64)>,
    inside1: Vec<usize>,
    inside2: Vec<usize>,
    calibrated: bool,
    d2: Vec<Vec<f64>>,
    gauss_windows: usize,
}

impl MetricsAccumulator {
    pub fn new(pred: usize) -> Self {
        MetricsAccumulator {
            pred,
            windows: 0,
            disp: vec![0.0; pred],
            yaw: vec![0.0; pred],
            yaw_windows: 0,
            best: None,
            inside1: vec![0; pred],
            inside2: vec![0; pred],
            calibrated: false,
            d2: vec![Vec::new(); pred],
            gauss_windows: 0,
        }
    }

    /// Scores one forecast against the true future (both `pred` steps long).
    pub fn add(&mut self, truth: &[Pose], f: &Forecast) {
        debug_assert_eq!(truth.len(), self.pred);
        self.windows += 1;
        let xy: Vec<(f64, f64)> = f.steps.iter().map(|s| (s.x, s.y)).collect();
        for (acc, e) in self.disp.iter_mut().zip(displacement_errors(&xy, truth)) {
            *acc += e;
        }
        if f.steps.iter().all(|s| s.yaw.is_some()) {
            self.yaw_windows += 1;
            for ((acc, s), t) in self.yaw.iter_mut().zip(&f.steps).zip(truth) {
                *acc += yaw_error_deg(s.yaw.unwrap_or(0.0), t.yaw);
            }
        }
        if !f.samples.is_empty() {
            let (mut best_ade, mut best_fde) = (f64::INFINITY, f64::INFINITY);
            for s in &f.samples {
                let xy: Vec<(f64, f64)> = s.iter().map(|p| (p.x, p.y)).collect();
                let e = displacement_errors(&xy, truth);
                best_ade = best_ade.min(e.iter().sum::<f64>() / e.len() as f64);
                best_fde = best_fde.min(e.last().copied().unwrap_or(f64::INFINITY));
            }
            let b = self.best.get_or_insert((f.samples.len(), 0.0, 0.0));
            b.1 += best_ade;
            b.2 += best_fde;
        }
        if f.steps.iter().all(|s| s.position.is_some()) {
            self.gauss_windows += 1;
            for (h, (s, t)) in f.steps.iter().zip(truth).enumerate() {
                if let Some(g) = s.position {
                    let d2 = g.mahalanobis2(Vector2::new(t.x, t.y));
                    let r = s.regions;
                    self.calibrated |= r != RegionRadii::GAUSSIAN;
                    self.inside1[h] += usize::from(inside(d2, r.inner));
                    self.inside2[h] += usize::from(inside(d2, r.outer));
                    self.d2[h].push(d2);
                }
            }
        }
    }

    pub fn finish(self) -> Metrics {
        let n = self.windows as f64;
        let some = |v: f64| (self.windows > 0).then_some(v);
        let per_step_ade: Vec<f64> = self.disp.iter().map(|d| d / n).collect();
        let yaw_ok = self.windows > 0 && self.yaw_windows == self.windows;
        let per_step_aede: Vec<f64> = self.yaw.iter().map(|d| d / n).collect();
        // The plain ellipses' counts, from the distances kept for fitting.
        let within = |r2: f64| -> Vec<usize> {
            self.d2
                .iter()
                .map(|step| step.iter().filter(|&&d| d <= r2).count())
                .collect()
        };
        let coverage = |inside: &[usize]| {
            (self.windows > 0 && self.gauss_windows == self.windows).then(|| Coverage {
                all: inside.iter().sum::<usize>() as f64 / (n * self.pred as f64),
                per_step: inside.iter().map(|&c| c as f64 / n).collect(),
            })
        };
        Metrics {
            windows: self.windows,
            ade: some(per_step_ade.iter().sum::<f64>() / self.pred as f64),
            fde: some(per_step_ade.last().copied().unwrap_or(f64::NAN)),
            aede_deg: yaw_ok.then(|| per_step_aede.iter().sum::<f64>() / self.pred as f64),
            per_step_aede_deg: yaw_ok.then_some(per_step_aede),
            per_step_ade,
            best_of_k: self
                .best
                .filter(|_| self.windows > 0)
                .map(|(k, a, f)| BestOfK {
                    k,
                    ade: a / n,
                    fde: f / n,
                }),
            coverage_1sigma: coverage(&self.inside1),
            coverage_2sigma: coverage(&self.inside2),
            gaussian_coverage_1sigma: coverage(&within(1.0)).filter(|_| self.calibrated),
            gaussian_coverage_2sigma: coverage(&within(4.0)).filter(|_| self.calibrated),
            mahalanobis2: self.d2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forecast::{Gaussian2, StepForecast};
    use crate::pose::{quat_to_yaw, yaw_to_quat};
    use crate::region::{GAUSSIAN2_1SIGMA, GAUSSIAN2_2SIGMA};
    use nalgebra::Matrix2;

    fn step(t: f64, x: f64, y: f64, yaw: f64) -> StepForecast {
        StepForecast {
            t,
            x,
            y,
            yaw: Some(yaw),
            yaw_spread: None,
            position: None,
            regions: RegionRadii::GAUSSIAN,
        }
    }

    #[test]
    fn ade_fde_aede_on_hand_computed_windows() {
        // Window 1: errors 3-4-5 triangle (5 m) then 0; window 2: 1 m then 2 m.
        let truth1 = [Pose::new(1.0, 0.0, 0.0, 0.0), Pose::new(2.0, 1.0, 0.0, 0.0)];
        let truth2 = [
            Pose::new(1.0, 0.0, 0.0, 0.0),
            Pose::new(2.0, 0.0, 0.0, 170f64.to_radians()),
        ];
        let f1 = Forecast {
            steps: vec![step(1.0, 3.0, 4.0, 0.5), step(2.0, 1.0, 0.0, 0.0)],
            samples: vec![],
            smoothed: false,
        };
        // Yaw from a quaternion, as the model gives it: -170° is 20° from 170°, across the wrap.
        let (qz, qw) = yaw_to_quat(-170f64.to_radians());
        let f2 = Forecast {
            steps: vec![
                step(1.0, 1.0, 0.0, 0.0),
                step(2.0, 0.0, 2.0, quat_to_yaw(qz, qw)),
            ],
            samples: vec![],
            smoothed: false,
        };
        let mut acc = MetricsAccumulator::new(2);
        acc.add(&truth1, &f1);
        acc.add(&truth2, &f2);
        let m = acc.finish();
        assert_eq!(m.windows, 2);
        // ADE = (5 + 0 + 1 + 2) / 4 = 2; FDE = (0 + 2) / 2 = 1.
        assert!((m.ade.unwrap_or(0.0) - 2.0).abs() < 1e-12);
        assert!((m.fde.unwrap_or(0.0) - 1.0).abs() < 1e-12);
        assert_eq!(m.per_step_ade, vec![3.0, 1.0]);
        // AEDE = (28.6479° + 0 + 0 + 20°) / 4.
        let want = (0.5f64.to_degrees() + 20.0) / 4.0;
        assert!((m.aede_deg.unwrap_or(0.0) - want).abs() < 1e-9);
        assert!(m.best_of_k.is_none() && m.coverage_1sigma.is_none());
    }

    #[test]
    fn best_of_k_takes_ade_and_fde_minima_separately() {
        let truth = [Pose::new(1.0, 0.0, 0.0, 0.0), Pose::new(2.0, 0.0, 0.0, 0.0)];
        let traj = |a: f64, b: f64| vec![Pose::new(1.0, a, 0.0, 0.0), Pose::new(2.0, b, 0.0, 0.0)];
        let f = Forecast {
            steps: vec![step(1.0, 0.0, 0.0, 0.0), step(2.0, 0.0, 0.0, 0.0)],
            // ADE 1.5 / FDE 3 and ADE 2 / FDE 0: best ADE 1.5, best FDE 0.
            samples: vec![traj(0.0, 3.0), traj(4.0, 0.0)],
            smoothed: false,
        };
        let mut acc = MetricsAccumulator::new(2);
        acc.add(&truth, &f);
        let b = acc
            .finish()
            .best_of_k
            .unwrap_or_else(|| panic!("no best-of-k"));
        assert_eq!((b.k, b.ade, b.fde), (2, 1.5, 0.0));
    }

    #[test]
    fn coverage_counts_points_inside_ellipses() {
        let g = Gaussian2 {
            mean: Vector2::zeros(),
            cov: Matrix2::new(1.0, 0.0, 0.0, 1.0),
        };
        let mut s = step(1.0, 0.0, 0.0, 0.0);
        s.position = Some(g);
        let f = Forecast {
            steps: vec![s],
            samples: vec![],
            smoothed: false,
        };
        let mut acc = MetricsAccumulator::new(1);
        for r in [0.5, 1.5, 2.5] {
            acc.add(&[Pose::new(1.0, r, 0.0, 0.0)], &f);
        }
        let m = acc.finish();
        let c1 = m.coverage_1sigma.unwrap_or_else(|| panic!("no coverage"));
        let c2 = m.coverage_2sigma.unwrap_or_else(|| panic!("no coverage"));
        assert!((c1.all - 1.0 / 3.0).abs() < 1e-12);
        assert!((c2.per_step[0] - 2.0 / 3.0).abs() < 1e-12);
        assert!(m.gaussian_coverage_1sigma.is_none());
        assert_eq!(m.mahalanobis2, vec![vec![0.25, 2.25, 6.25]]);

        // Stated regions of radius 2 and 3 count 0.5 and 1.5 in, then all three.
        let mut f = f;
        f.steps[0].regions = RegionRadii {
            inner: 2.0,
            outer: 3.0,
        };
        let mut acc = MetricsAccumulator::new(1);
        for r in [0.5, 1.5, 2.5] {
            acc.add(&[Pose::new(1.0, r, 0.0, 0.0)], &f);
        }
        let m = acc.finish();
        let all = |c: Option<Coverage>| c.map(|c| c.all).unwrap_or(f64::NAN);
        assert!((all(m.coverage_1sigma) - 2.0 / 3.0).abs() < 1e-12);
        assert!((all(m.coverage_2sigma) - 1.0).abs() < 1e-12);
        assert!((all(m.gaussian_coverage_1sigma) - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn gaussian_reference_shares() {
        assert!((GAUSSIAN2_1SIGMA - (1.0 - (-0.5f64).exp())).abs() < 1e-15);
        assert!((GAUSSIAN2_2SIGMA - (1.0 - (-2.0f64).exp())).abs() < 1e-15);
    }
}
