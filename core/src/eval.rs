//! The offline evaluator: every window of a data set through a predictor, scored with the paper's
//! metrics; and the standard ETH/UCY leave-one-scene-out benchmark.

use std::fmt::Write as _;
use std::path::Path;

use crate::data::{Dataset, LoadOptions, LoadReport, load};
use crate::error::{Error, Result};
use crate::metrics::{BestOfK, Coverage, Metrics, MetricsAccumulator};
use crate::predictor::{PredictOptions, Predictor};
use crate::windows::windows;

/// The ETH/UCY scenes, one fold each (defined with the data: [`crate::data::ETH_UCY_FOLDS`]).
pub use crate::data::ETH_UCY_FOLDS;

/// How to evaluate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    pub obs: usize,
    pub pred: usize,
    /// Samples per window for sampled predictors (best-of-K and calibration); 0: none.
    pub samples: usize,
    pub seed: u64,
    /// The single prediction: 0 the mean rollout, N the paper's mean of N samples per step.
    pub paper_samples: usize,
    /// Windows per predictor call.
    pub batch: usize,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            obs: 8,
            pred: 12,
            samples: 20,
            seed: 0,
            paper_samples: 0,
            batch: 512,
        }
    }
}

/// The result of one evaluation; its JSON form is the `eval --json` output.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EvalReport {
    pub dataset: String,
    pub predictor: String,
    pub obs: usize,
    pub pred: usize,
    pub dt: f64,
    /// What was measured (its JSON fields inline in the report's).
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Each window's [`crate::region::last_speed`] (m/s), in the order of the metrics' windows.
    #[serde(skip)]
    pub last_speeds: Vec<f64>,
    /// Whether the predictor's jitter gate smoothed each window's history, in the same order.
    #[serde(skip)]
    pub smoothed: Vec<bool>,
    pub tracks: usize,
    pub load: LoadReport,
}

/// Scores `predictor` on every `obs` + `pred` window of `ds`.
pub fn evaluate(ds: &Dataset, predictor: &dyn Predictor, o: &EvalOptions) -> Result<EvalReport> {
    if o.obs < predictor.min_history() {
        return Err(Error::InvalidArgument(format!(
            "--obs {} is below the {} observed steps `{}` needs",
            o.obs,
            predictor.min_history(),
            predictor.name()
        )));
    }
    if o.pred == 0 {
        return Err(Error::InvalidArgument("--pred must be at least 1".into()));
    }
    let all = windows(&ds.tracks, o.obs, o.pred);
    let popts = PredictOptions {
        horizon: o.pred,
        dt: ds.dt,
        samples: o.samples,
        seed: o.seed,
        paper_samples: o.paper_samples,
    };
    let mut acc = MetricsAccumulator::new(o.pred);
    let mut last_speeds = Vec::with_capacity(all.len());
    let mut smoothed = Vec::with_capacity(all.len());
    for (i, chunk) in all.chunks(o.batch.max(1)).enumerate() {
        let histories: Vec<_> = chunk.iter().map(|w| w.observed).collect();
        // A distinct seed per chunk, so that chunks do not repeat one another's noise.
        let opts = PredictOptions {
            seed: popts.seed.wrapping_add(i as u64),
            ..popts
        };
        let forecasts = predictor.predict(&histories, &opts)?;
        for (w, f) in chunk.iter().zip(&forecasts) {
            acc.add(w.future, f);
            last_speeds.push(crate::region::last_speed(w.observed));
            smoothed.push(f.smoothed);
        }
    }
    Ok(EvalReport {
        dataset: ds.name.clone(),
        predictor: predictor.name(),
        obs: o.obs,
        pred: o.pred,
        dt: ds.dt,
        metrics: acc.finish(),
        last_speeds,
        smoothed,
        tracks: ds.tracks.len(),
        load: ds.report.clone(),
    })
}

/// Per-scene reports of the ETH/UCY benchmark and their average (the mean of the scenes).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchmarkReport {
    pub benchmark: String,
    pub predictor: String,
    pub scenes: Vec<EvalReport>,
    pub average: Average,
}

/// Scene-averaged metrics.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Average {
    pub ade: Option<f64>,
    pub fde: Option<f64>,
    pub aede_deg: Option<f64>,
    pub best_of_k: Option<BestOfK>,
    /// Shares inside the stated 1σ / 2σ regions.
    pub coverage_1sigma: Option<f64>,
    pub coverage_2sigma: Option<f64>,
}

/// The standard ETH/UCY protocol: for each fold, the predictor of that fold (trained without the
/// scene) on the fold's `test/` scene; the average is the mean over the five scenes.
pub fn benchmark_eth_ucy(
    root: &Path,
    predictor_for: &dyn Fn(&str) -> Result<Box<dyn Predictor>>,
    o: &EvalOptions,
    load_opts: &LoadOptions,
) -> Result<BenchmarkReport> {
    let mut scenes = Vec::new();
    for fold in ETH_UCY_FOLDS {
        let ds = load(
            &root.join(fold).join("test"),
            Some(crate::data::Format::EthUcy),
            load_opts,
        )?;
        let p = predictor_for(fold)?;
        let mut r = evaluate(&ds, p.as_ref(), o)?;
        r.dataset = fold.to_string();
        scenes.push(r);
    }
    let mean = |f: &dyn Fn(&EvalReport) -> Option<f64>| -> Option<f64> {
        let v: Option<Vec<f64>> = scenes.iter().map(f).collect();
        v.map(|v| v.iter().sum::<f64>() / v.len() as f64)
    };
    let best_of_k = scenes[0].metrics.best_of_k.as_ref().and_then(|b| {
        Some(BestOfK {
            k: b.k,
            ade: mean(&|r| r.metrics.best_of_k.as_ref().map(|b| b.ade))?,
            fde: mean(&|r| r.metrics.best_of_k.as_ref().map(|b| b.fde))?,
        })
    });
    let average = Average {
        ade: mean(&|r| r.metrics.ade),
        fde: mean(&|r| r.metrics.fde),
        aede_deg: mean(&|r| r.metrics.aede_deg),
        best_of_k,
        coverage_1sigma: mean(&|r| r.metrics.coverage_1sigma.as_ref().map(|c| c.all)),
        coverage_2sigma: mean(&|r| r.metrics.coverage_2sigma.as_ref().map(|c| c.all)),
    };
    Ok(BenchmarkReport {
        benchmark: "eth-ucy".into(),
        predictor: scenes[0].predictor.clone(),
        scenes,
        average,
    })
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

impl EvalReport {
    /// A readable summary table.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{} on {}: {} windows from {} tracks, observe {} predict {} at {} s",
            self.predictor,
            self.dataset,
            self.metrics.windows,
            self.tracks,
            self.obs,
            self.pred,
            self.dt
        );
        let _ = writeln!(s, "  load: {}", self.load);
        let _ = writeln!(
            s,
            "  ADE {} m   FDE {} m   AEDE {}°",
            cell(self.metrics.ade, 3),
            cell(self.metrics.fde, 3),
            cell(self.metrics.aede_deg, 1)
        );
        if let Some(b) = &self.metrics.best_of_k {
            let _ = writeln!(
                s,
                "  best-of-{}: ADE {:.3} m   FDE {:.3} m",
                b.k, b.ade, b.fde
            );
        }
        let calibrated = self.metrics.gaussian_coverage_1sigma.is_some();
        let _ = writeln!(
            s,
            "  step  t(s)   ADE(m)  AEDE(°)  in 1σ   in 2σ{}",
            if calibrated {
                "   (plain ellipses: 1σ  2σ)"
            } else {
                ""
            }
        );
        let pct = |c: &Option<Coverage>, h: usize| c.as_ref().map(|c| 100.0 * c.per_step[h]);
        for h in 0..self.metrics.per_step_ade.len() {
            let aede = self.metrics.per_step_aede_deg.as_ref().map(|v| v[h]);
            let _ = write!(
                s,
                "  {:>4}  {:>5.1}  {:>6.3}  {:>7}  {:>6}  {:>6}",
                h + 1,
                (h + 1) as f64 * self.dt,
                self.metrics.per_step_ade[h],
                cell(aede, 1),
                cell(pct(&self.metrics.coverage_1sigma, h), 1),
                cell(pct(&self.metrics.coverage_2sigma, h), 1)
            );
            if calibrated {
                let _ = write!(
                    s,
                    "                   {:>6}  {:>6}",
                    cell(pct(&self.metrics.gaussian_coverage_1sigma, h), 1),
                    cell(pct(&self.metrics.gaussian_coverage_2sigma, h), 1)
                );
            }
            let _ = writeln!(s);
        }
        if let (Some(c1), Some(c2)) = (&self.metrics.coverage_1sigma, &self.metrics.coverage_2sigma)
        {
            let _ = writeln!(
                s,
                "  coverage: {:.1} % in 1σ (calibrated 39.3 %), {:.1} % in 2σ (86.5 %){}",
                100.0 * c1.all,
                100.0 * c2.all,
                if calibrated {
                    " in the model's fitted regions"
                } else {
                    ""
                }
            );
        }
        if let (Some(c1), Some(c2)) = (
            &self.metrics.gaussian_coverage_1sigma,
            &self.metrics.gaussian_coverage_2sigma,
        ) {
            let _ = writeln!(
                s,
                "  plain 1σ / 2σ ellipses of the samples' covariance: {:.1} % / {:.1} %",
                100.0 * c1.all,
                100.0 * c2.all
            );
        }
        s
    }
}

impl BenchmarkReport {
    /// Per-scene rows and the average row.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{} on the ETH/UCY benchmark (leave one scene out)",
            self.predictor
        );
        let _ = writeln!(
            s,
            "  {:<8} {:>7} {:>7} {:>7} {:>8} {:>9} {:>9} {:>6} {:>6}",
            "scene", "windows", "ADE", "FDE", "AEDE(°)", "minADE_K", "minFDE_K", "in1σ%", "in2σ%"
        );
        let row = |s: &mut String, name: &str, w: String, a: &Average| {
            let _ = writeln!(
                s,
                "  {:<8} {:>7} {:>7} {:>7} {:>8} {:>9} {:>9} {:>6} {:>6}",
                name,
                w,
                cell(a.ade, 3),
                cell(a.fde, 3),
                cell(a.aede_deg, 1),
                cell(a.best_of_k.as_ref().map(|b| b.ade), 3),
                cell(a.best_of_k.as_ref().map(|b| b.fde), 3),
                cell(a.coverage_1sigma.map(|c| 100.0 * c), 1),
                cell(a.coverage_2sigma.map(|c| 100.0 * c), 1)
            );
        };
        for r in &self.scenes {
            let a = Average {
                ade: r.metrics.ade,
                fde: r.metrics.fde,
                aede_deg: r.metrics.aede_deg,
                best_of_k: r.metrics.best_of_k.clone(),
                coverage_1sigma: r.metrics.coverage_1sigma.as_ref().map(|c| c.all),
                coverage_2sigma: r.metrics.coverage_2sigma.as_ref().map(|c| c.all),
            };
            row(&mut s, &r.dataset, r.metrics.windows.to_string(), &a);
        }
        let total: usize = self.scenes.iter().map(|r| r.metrics.windows).sum();
        row(&mut s, "average", total.to_string(), &self.average);
        s
    }
}
