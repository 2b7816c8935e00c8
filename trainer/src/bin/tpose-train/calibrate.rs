//! `tpose-train calibrate`: fits a model's 1σ / 2σ probability regions on validation data and
//! writes them into its metadata.

use std::path::PathBuf;

use clap::Args;
use tpose_core::Result;
use tpose_core::data::LoadOptions;
use tpose_core::data::split::{Part, split_by_person};
use tpose_core::eval::{EvalOptions, evaluate};
use tpose_core::predictor::LstmPredictor;
use tpose_train::data::{DataFormat, LogPart, load_all};

use crate::json;

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// The ONNX model.
    model: PathBuf,
    /// Validation data: files or folders (repeatable). Never the test scenes.
    #[arg(long, required = true)]
    data: Vec<PathBuf>,
    /// eth-ucy | atc | trajnet | lcas-csv | csv | mcap (a deployment log); detected when left out.
    #[arg(long, value_parser = DataFormat::parse)]
    format: Option<DataFormat>,
    /// Keep only the held-out persons of a split by person (as `train --val-fraction` makes it).
    #[arg(long)]
    val_fraction: Option<f64>,
    /// Observed steps per window (default: the model's validation windows').
    #[arg(long)]
    obs: Option<usize>,
    /// Predicted steps per window (default: the model's validated horizon).
    #[arg(long)]
    pred: Option<usize>,
    /// Write here instead of rewriting the model in place.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run_calibrate(a: &CalibrateArgs) -> Result<()> {
    let p = LstmPredictor::load(&a.model)?;
    let mut meta = p.meta().clone();
    let load_opts = LoadOptions {
        dt: Some(meta.dt),
        ..LoadOptions::default()
    };
    let mut ds = load_all(&a.data, a.format.as_ref(), &load_opts, LogPart::Older)?;
    if let Some(f) = a.val_fraction {
        ds.tracks = split_by_person(ds.tracks, f, Part::Val);
    }
    // The same windows, samples and seed as `train`'s own calibration.
    let opts = EvalOptions {
        obs: a.obs.unwrap_or(meta.trained_obs),
        pred: a.pred.unwrap_or(meta.trained_horizon),
        samples: tpose_train::CALIBRATION_SAMPLES,
        seed: 1,
        batch: 1024,
        ..EvalOptions::default()
    };
    let r = evaluate(&ds, &p, &opts)?;
    let regions = tpose_core::region::RegionCalibration::fit(
        &r.metrics.mahalanobis2,
        &r.last_speeds,
        &r.smoothed,
        opts.samples,
    )?;
    let out = a.out.clone().unwrap_or_else(|| a.model.clone());
    let summary = serde_json::json!({
        "model": a.model,
        "out": out,
        "data": ds.name,
        "windows": r.metrics.windows,
        // The plain ellipses' coverage (the stated regions' when the model has none yet).
        "gaussian_coverage_1sigma": r.metrics.gaussian_coverage_1sigma.as_ref().or(r.metrics.coverage_1sigma.as_ref()).map(|c| c.all),
        "gaussian_coverage_2sigma": r.metrics.gaussian_coverage_2sigma.as_ref().or(r.metrics.coverage_2sigma.as_ref()).map(|c| c.all),
        "regions": regions,
    });
    meta.regions = Some(regions);
    tpose_core::model::rewrite_meta(&a.model, &out, &meta)?;
    // Read back through tract, as the server will.
    LstmPredictor::load(&out)?;
    println!("{}", json(&summary)?);
    Ok(())
}
