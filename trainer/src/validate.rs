//! Scoring a model during training through the serving path (the exported ONNX file in tract),
//! the constant-velocity reference on the same windows, and the σ-scale calibration (the
//! probability regions are then fitted on the same sampled windows).

use std::sync::Arc;

use super::TrainConfig;
use tpose_core::data::Dataset;
use tpose_core::error::{Error, Result};
use tpose_core::eval::{EvalOptions, evaluate};
use tpose_core::model::{LstmWeights, ModelMeta, TractModel, onnx_bytes};
use tpose_core::predictor::LstmPredictor;

/// The exported model as tract runs it, as a predictor.
pub fn as_predictor(w: &LstmWeights, meta: &ModelMeta) -> Result<LstmPredictor> {
    let bytes = onnx_bytes(w, meta)?;
    let m = TractModel::from_bytes("in-training model", &bytes)?;
    Ok(LstmPredictor::new("model", Arc::new(m), meta.clone()))
}

/// Every `n`-th track so that about `max` windows remain (0: all tracks).
pub fn thin(ds: &Dataset, obs: usize, pred: usize, max: usize) -> Dataset {
    let total = tpose_core::windows::windows(&ds.tracks, obs, pred).len();
    let mut out = ds.clone();
    if max > 0 && total > max {
        let every = total.div_ceil(max);
        out.tracks = ds.tracks.iter().step_by(every).cloned().collect();
    }
    out
}

/// Constant velocity's ADE on the validation windows a run scores itself on.
pub fn baseline_on_validation(val: &Dataset, cfg: &TrainConfig) -> Result<f64> {
    let v = thin(val, cfg.val_obs, cfg.val_pred, cfg.val_windows);
    let opts = EvalOptions {
        obs: cfg.val_obs,
        pred: cfg.val_pred,
        samples: 0,
        seed: 0,
        batch: 4096,
        ..EvalOptions::default()
    };
    Ok(
        evaluate(&v, &tpose_core::predictor::ConstantVelocity, &opts)?
            .metrics
            .ade
            .unwrap_or(f64::NAN),
    )
}

/// Validation metrics of `w` on `val` (mean rollout; with samples for calibration).
pub fn validate(
    w: &LstmWeights,
    meta: &ModelMeta,
    val: &Dataset,
    obs: usize,
    pred: usize,
    samples: usize,
) -> Result<tpose_core::eval::EvalReport> {
    let p = as_predictor(w, meta)?;
    let opts = EvalOptions {
        obs,
        pred,
        samples,
        seed: 1,
        batch: 1024,
        ..EvalOptions::default()
    };
    evaluate(val, &p, &opts)
}

/// Sampled trajectories per validation window when calibrating (the server's default K).
pub const CALIBRATION_SAMPLES: usize = 20;

/// Fits the σ scale so that the sampled 2σ coverage on validation matches a calibrated
/// Gaussian's 86.5 %: coverage grows with the scale, so a bisection on log-scale in [1/4, 4]
/// (7 evaluations) finds it; the 1σ coverage is reported beside it.
pub fn calibrate(
    w: &LstmWeights,
    meta: &ModelMeta,
    val: &Dataset,
    obs: usize,
    pred: usize,
) -> Result<(f64, tpose_core::eval::EvalReport)> {
    let at = |scale: f64| -> Result<(f64, tpose_core::eval::EvalReport)> {
        let mut m = meta.clone();
        m.sigma_scale = scale;
        let r = validate(w, &m, val, obs, pred, CALIBRATION_SAMPLES)?;
        let c2 = r
            .metrics
            .coverage_2sigma
            .as_ref()
            .map(|c| c.all)
            .ok_or_else(|| {
                Error::InvalidArgument("no validation windows to calibrate on".into())
            })?;
        Ok((c2, r))
    };
    let (mut lo, mut hi) = ((0.25f64).ln(), (4.0f64).ln());
    let mut best: Option<(f64, f64, tpose_core::eval::EvalReport)> = None;
    for _ in 0..7 {
        let mid = 0.5 * (lo + hi);
        let (c2, r) = at(mid.exp())?;
        let miss = (c2 - tpose_core::region::GAUSSIAN2_2SIGMA).abs();
        if best.as_ref().is_none_or(|b| miss < b.1) {
            best = Some((mid.exp(), miss, r));
        }
        if c2 < tpose_core::region::GAUSSIAN2_2SIGMA {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    best.map(|(s, _, r)| (s, r))
        .ok_or_else(|| Error::InvalidArgument("no validation windows to calibrate on".into()))
}
