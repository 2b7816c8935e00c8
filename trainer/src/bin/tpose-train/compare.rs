//! `tpose-train compare`: may a candidate model replace the current one? Both are scored on the
//! same windows: a deployment log's most recent share by time (never trained on: `train
//! --format mcap` leaves it out), or all of a text data set. The candidate may replace the
//! current model when its single-prediction ADE is better by `--margin` and its regions'
//! calibration (distance of the 1σ / 2σ coverage from 39.3 % / 86.5 %) is no worse than the
//! current model's by more than `--calibration-slack` points. `promote` writes it in place.

use std::path::{Path, PathBuf};

use clap::Args;
use tpose_core::data::{Dataset, LoadOptions};
use tpose_core::eval::{EvalOptions, EvalReport, evaluate};
use tpose_core::predictor::{ConstantVelocity, LstmPredictor};
use tpose_core::{Error, Result};
use tpose_train::data::{DataFormat, LogPart, load_all};

use crate::json;

/// The 1σ / 2σ shares of a 2-D Gaussian: what calibrated regions hold.
const NOMINAL: (f64, f64) = (39.35, 86.47);

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The model serving now.
    #[arg(long)]
    current: PathBuf,
    /// The model that would replace it.
    #[arg(long)]
    candidate: PathBuf,
    /// A deployment log (folder or .mcap files; its most recent 20 % by time is scored) or a
    /// data set in a text format (all of it).
    #[arg(long, required = true)]
    data: Vec<PathBuf>,
    #[arg(long, value_parser = DataFormat::parse)]
    format: Option<DataFormat>,
    #[arg(long, default_value_t = 8)]
    obs: usize,
    #[arg(long, default_value_t = 12)]
    pred: usize,
    /// The relative ADE improvement required (0.02: 2 % better).
    #[arg(long, default_value_t = 0.02)]
    margin: f64,
    /// How many points the candidate's calibration error may exceed the current's by (the
    /// coverage of a few thousand windows moves by about that from sampling alone).
    #[arg(long, default_value_t = 2.0)]
    calibration_slack: f64,
}

/// Σ |coverage − nominal| over 1σ and 2σ, in points; `None` without regions.
fn calibration_error(r: &EvalReport) -> Option<f64> {
    let (c1, c2) = (
        r.metrics.coverage_1sigma.as_ref()?,
        r.metrics.coverage_2sigma.as_ref()?,
    );
    Some((100.0 * c1.all - NOMINAL.0).abs() + (100.0 * c2.all - NOMINAL.1).abs())
}

fn summary(r: &EvalReport) -> serde_json::Value {
    serde_json::json!({
        "ade": r.metrics.ade, "fde": r.metrics.fde,
        "coverage_1sigma": r.metrics.coverage_1sigma.as_ref().map(|c| c.all),
        "coverage_2sigma": r.metrics.coverage_2sigma.as_ref().map(|c| c.all),
        "calibration_error_points": calibration_error(r),
    })
}

/// The verdict: true when the candidate may replace the current model.
pub fn run_compare(a: &CompareArgs) -> Result<bool> {
    let current = LstmPredictor::load(&a.current)?;
    let candidate = LstmPredictor::load(&a.candidate)?;
    let dt = current.meta().dt;
    if (candidate.meta().dt - dt).abs() > 1e-9 {
        return Err(Error::InvalidArgument(format!(
            "the candidate's step is {} s, the current model's {dt} s",
            candidate.meta().dt
        )));
    }
    let opts = LoadOptions {
        dt: Some(dt),
        ..LoadOptions::default()
    };
    let ds = load_all(&a.data, a.format.as_ref(), &opts, LogPart::Recent)?;
    let eo = EvalOptions {
        obs: a.obs,
        pred: a.pred,
        ..EvalOptions::default()
    };
    let verdict = gate(
        &current,
        &candidate,
        &ds,
        &eo,
        a.margin,
        a.calibration_slack,
    )?;
    println!("{}", json(&verdict.json)?);
    Ok(verdict.replace)
}

/// What [`gate`] decided, and its numbers.
pub struct Verdict {
    pub replace: bool,
    pub json: serde_json::Value,
}

/// May `candidate` replace `current`, scored on the same windows of `ds`: ADE better by
/// `margin` (relative) and calibration no worse by more than `slack` points.
pub fn gate(
    current: &LstmPredictor,
    candidate: &LstmPredictor,
    ds: &Dataset,
    eo: &EvalOptions,
    margin: f64,
    slack: f64,
) -> Result<Verdict> {
    let cur = evaluate(ds, current, eo)?;
    let cand = evaluate(ds, candidate, eo)?;
    let cv = evaluate(ds, &ConstantVelocity, eo)?;
    let (Some(ade_cur), Some(ade_cand)) = (cur.metrics.ade, cand.metrics.ade) else {
        return Err(Error::InvalidArgument(format!(
            "{}: no window of {} + {} steps to score on",
            ds.name, eo.obs, eo.pred
        )));
    };
    let better = ade_cand <= ade_cur * (1.0 - margin);
    let calibrated = match (calibration_error(&cur), calibration_error(&cand)) {
        (Some(c), Some(n)) => n <= c + slack,
        (None, _) => true,
        (Some(_), None) => false,
    };
    let replace = better && calibrated;
    let json = serde_json::json!({
        "data": ds.name,
        "windows": cur.metrics.windows,
        "current": summary(&cur),
        "candidate": summary(&cand),
        "constant_velocity": {"ade": cv.metrics.ade, "fde": cv.metrics.fde},
        "ade_gain": 1.0 - ade_cand / ade_cur,
        "margin": margin,
        "better_by_margin": better,
        "calibration_no_worse": calibrated,
        "replace": replace,
    });
    eprintln!(
        "{}: candidate ADE {ade_cand:.4} m against {ade_cur:.4} m (constant velocity {}) on {} windows; {}",
        ds.name,
        cv.metrics.ade.map_or("-".into(), |v| format!("{v:.4}")),
        cur.metrics.windows,
        if replace {
            "it may replace the current model"
        } else if !better {
            "keep the current model: not better by the margin"
        } else {
            "keep the current model: its calibration is worse"
        }
    );
    Ok(Verdict { replace, json })
}

/// `tpose-train promote CANDIDATE TARGET`: checks that the candidate loads, then replaces
/// `TARGET` atomically (a temporary file in TARGET's folder, synced, renamed over it), so the
/// server's watch or SIGHUP never reads half a file.
pub fn run_promote(candidate: &Path, target: &Path) -> Result<()> {
    LstmPredictor::load(candidate)?;
    let bytes = std::fs::read(candidate).map_err(|source| Error::Io {
        path: candidate.to_path_buf(),
        source,
    })?;
    let dir = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model.onnx".into());
    let tmp = dir.join(format!(".{name}.promote-{}", std::process::id()));
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| Error::Io { path, source }
    };
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(&bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    if let Err(e) = std::fs::rename(&tmp, target) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(target)(e));
    }
    eprintln!("promoted {} to {}", candidate.display(), target.display());
    Ok(())
}
