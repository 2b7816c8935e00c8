//! `tpose-train eval`: scores a predictor on every window of a data set, or on the ETH/UCY
//! benchmark.

use std::path::PathBuf;

use clap::Args;
use tpose_core::data::LoadOptions;
use tpose_core::data::site::{SitePart, load_site};
use tpose_core::data::split::{Part, split_by_person};
use tpose_core::eval::{EvalOptions, benchmark_eth_ucy, evaluate};
use tpose_core::predictor;
use tpose_core::{Error, Result, data_root};
use tpose_train::data::{DataFormat, LogPart, load_all};

use crate::json;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Data files or folders (searched recursively; repeat the flag to join several). With
    /// --benchmark eth-ucy: the eth-ucy folder (default $TPOSE_DATA/eth-ucy).
    #[arg(long)]
    data: Vec<PathBuf>,
    /// eth-ucy | atc | trajnet | lcas-csv | csv | mcap (a deployment log) | rosbag2 (a robot bag,
    /// with --topic); detected from the files when left out.
    #[arg(long, value_parser = DataFormat::parse)]
    format: Option<DataFormat>,
    /// With --format rosbag2: the tracker topic in the bag (TrackedPersons or People).
    #[arg(long)]
    topic: Option<String>,
    /// Observed steps per window.
    #[arg(long, default_value_t = 8)]
    obs: usize,
    /// Predicted steps per window.
    #[arg(long, default_value_t = 12)]
    pred: usize,
    /// Resampling step in seconds (default: the format's native step).
    #[arg(long)]
    dt: Option<f64>,
    /// Frame rate of frame-numbered formats (trajnet without scene fps, lcas-csv).
    #[arg(long)]
    fps: Option<f64>,
    /// Resample every track to this step (s) first, then to --dt: the data as a slower tracker
    /// would have seen them (e.g. 1: ETH/UCY as ATC's 1 Hz tracker sees people).
    #[arg(long, value_name = "S")]
    coarsen: Option<f64>,
    /// Speed (m/s) below which a person counts as standing and keeps its heading.
    #[arg(long, default_value_t = 0.2)]
    standstill: f64,
    /// cv (constant velocity) | cvK (the mean of the last K displacements) | cvK@R (that mean
    /// behind the jitter gate R) | static (constant position) | MODEL.onnx.
    #[arg(long, default_value = "cv")]
    predictor: String,
    /// Samples per window for sampled predictors (best-of-K, calibration).
    #[arg(long, default_value_t = 20)]
    samples: usize,
    /// Seed of the sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The single prediction of a model: 0 its mean rollout, N the paper's (at each step the
    /// mean of N samples, fed back).
    #[arg(long, default_value_t = 0)]
    paper_samples: usize,
    /// Run a standard benchmark instead: eth-ucy (5 folds, each fold's test scene).
    #[arg(long)]
    benchmark: Option<String>,
    /// Instead of --data: one part of a site of the cross-site benchmark (eth-ucy | atc | lcas;
    /// tpose_core::data::site; needs --dt). eth-ucy's test part is the five folds' test
    /// scenes, scored as --benchmark eth-ucy ({fold} in --predictor names each fold's model).
    #[arg(long, value_parser = tpose_core::data::site::parse_site, conflicts_with_all = ["data", "benchmark", "val_fraction"])]
    site: Option<String>,
    /// …and which part: test, val or train.
    #[arg(long, default_value = "test", value_parser = SitePart::parse)]
    site_part: SitePart,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Evaluate only one side of a split by person (as `train --val-fraction` makes it): the
    /// share of persons held out…
    #[arg(long)]
    val_fraction: Option<f64>,
    /// …and which side: val (the held-out persons) or train.
    #[arg(long, default_value = "val", value_parser = ["val", "train"])]
    part: String,
    /// Replay the data in time order through the model (--predictor MODEL.onnx) as the server
    /// serves it, with its online correction (regions' scales, the mean's mix), and report the
    /// shares inside, errors and areas after the warm-up, per step, and the learning curve.
    #[arg(long)]
    online: bool,
    /// With --online: replay without the correction (the fitted radii, the model's mean).
    #[arg(long, requires = "online")]
    fitted: bool,
    /// With --online: the share of predictions, from the start, left out of the scores.
    #[arg(long, default_value_t = 0.3, requires = "online")]
    warmup: f64,
    /// With --online: the correction's settings as KEY=VALUE (the server's `[online]` keys of
    /// tpose_core::online::OnlineConfig, e.g. scale_rate=0.1; repeat it); defaults for the rest.
    #[arg(long, requires = "online")]
    online_set: Vec<String>,
    /// Draw four windows (observed, true, predicted, samples, 1σ ellipses) and the error per
    /// step of this predictor and of constant velocity into a PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
}

pub fn run_eval(a: &EvalArgs) -> Result<()> {
    if let Some(c) = a.coarsen
        && !(c.is_finite() && c > 0.0)
    {
        return Err(Error::InvalidArgument(format!(
            "--coarsen must be > 0 s, got {c}"
        )));
    }
    let load_opts = LoadOptions {
        dt: a.dt,
        fps: a.fps,
        coarsen_s: a.coarsen,
        standstill_speed: a.standstill,
        ..LoadOptions::default()
    };
    let opts = EvalOptions {
        obs: a.obs,
        pred: a.pred,
        samples: a.samples,
        seed: a.seed,
        paper_samples: a.paper_samples,
        ..EvalOptions::default()
    };
    if a.online {
        return run_online(a, &load_opts);
    }
    if let Some(site) = &a.site {
        if site == "eth-ucy" && a.site_part == SitePart::Test {
            let template = a.predictor.clone();
            let per_fold = move |fold: &str| predictor::by_name(&template.replace("{fold}", fold));
            let r = benchmark_eth_ucy(&data_root().join("eth-ucy"), &per_fold, &opts, &load_opts)?;
            if a.json {
                println!("{}", json(&r)?);
            } else {
                print!("{}", r.table());
            }
            return Ok(());
        }
        let ds = load_site(&data_root(), site, a.site_part, &load_opts)?;
        let p = predictor::by_name(&a.predictor)?;
        let r = evaluate(&ds, p.as_ref(), &opts)?;
        if a.json {
            println!("{}", json(&r)?);
        } else {
            print!("{}", r.table());
        }
        return Ok(());
    }
    match a.benchmark.as_deref() {
        Some("eth-ucy") => {
            let root = match a.data.as_slice() {
                [] => data_root().join("eth-ucy"),
                [one] => one.clone(),
                _ => {
                    return Err(Error::InvalidArgument(
                        "--benchmark eth-ucy takes one --data folder".into(),
                    ));
                }
            };
            let template = a.predictor.clone();
            let per_fold = move |fold: &str| predictor::by_name(&template.replace("{fold}", fold));
            let r = benchmark_eth_ucy(&root, &per_fold, &opts, &load_opts)?;
            if a.json {
                println!("{}", json(&r)?);
            } else {
                print!("{}", r.table());
            }
        }
        Some(other) => {
            return Err(Error::InvalidArgument(format!(
                "unknown benchmark `{other}`: expected eth-ucy"
            )));
        }
        None => {
            if a.data.is_empty() {
                return Err(Error::InvalidArgument(
                    "--data is required (or --benchmark eth-ucy)".into(),
                ));
            }
            let format = DataFormat::with_topic(a.format.clone(), a.topic.as_deref())?;
            let mut ds = load_all(&a.data, format.as_ref(), &load_opts, LogPart::All)?;
            if let Some(f) = a.val_fraction {
                let part = if a.part == "train" {
                    Part::Train
                } else {
                    Part::Val
                };
                ds.tracks = split_by_person(ds.tracks, f, part);
            }
            let p = predictor::by_name(&a.predictor)?;
            let r = evaluate(&ds, p.as_ref(), &opts)?;
            if let Some(out) = &a.plot {
                tpose_train::plot::plot_examples(out, &ds, p.as_ref(), &opts, &r)?;
            }
            if a.json {
                println!("{}", json(&r)?);
            } else {
                print!("{}", r.table());
            }
        }
    }
    Ok(())
}

/// `eval --online`: the replay of [`tpose_core::online::replay`].
fn run_online(a: &EvalArgs, load_opts: &LoadOptions) -> Result<()> {
    use tpose_core::online::OnlineConfig;
    use tpose_core::online::replay::{ReplayOptions, replay};
    let path = PathBuf::from(&a.predictor);
    let bytes = std::fs::read(&path).map_err(|e| Error::Io {
        path: path.clone(),
        source: e,
    })?;
    let version = tpose_core::model::version_of(&bytes);
    let model = tpose_core::predictor::LstmPredictor::load(&path)?;
    let meta = model.meta();
    let load_opts = LoadOptions {
        dt: Some(meta.dt),
        ..load_opts.clone()
    };
    let ds = match &a.site {
        Some(site) => load_site(&data_root(), site, a.site_part, &load_opts)?,
        None => {
            let format = DataFormat::with_topic(a.format.clone(), a.topic.as_deref())?;
            load_all(&a.data, format.as_ref(), &load_opts, LogPart::All)?
        }
    };
    let mut table = serde_json::Map::new();
    for kv in &a.online_set {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| Error::InvalidArgument(format!("--online-set {kv}: KEY=VALUE")))?;
        let v: f64 = v.trim().parse().map_err(|_| {
            Error::InvalidArgument(format!("--online-set {kv}: the value is not a number"))
        })?;
        let known = serde_json::to_value(OnlineConfig::default()).unwrap_or_default();
        if known.get(k.trim()).is_none() {
            return Err(Error::InvalidArgument(format!(
                "--online-set {kv}: no such key (the keys: {})",
                known
                    .as_object()
                    .map(|o| o.keys().cloned().collect::<Vec<_>>().join(", "))
                    .unwrap_or_default()
            )));
        }
        table.insert(k.trim().to_string(), serde_json::json!(v));
    }
    let cfg: OnlineConfig = serde_json::from_value(serde_json::Value::Object(table))
        .map_err(|e| Error::InvalidArgument(format!("--online-set: {e}")))?;
    cfg.validate()?;
    let o = ReplayOptions {
        horizon: a.pred,
        samples: a.samples,
        seed: a.seed,
        online: (!a.fitted).then_some(cfg),
        warmup: a.warmup,
        ..ReplayOptions::default()
    };
    let r = replay(&ds, model.step_model(), meta, &version, &o)?;
    if a.json {
        println!("{}", json(&r)?);
    } else {
        println!(
            "{} · {} · online {} · {} predictions (first {:.0} % warm-up)",
            r.dataset,
            a.predictor,
            if r.online { "on" } else { "off" },
            r.predictions,
            100.0 * a.warmup
        );
        println!(
            "| step | in 1σ % | in 2σ % | ADE served | model | cv | gated | 2σ area served / fitted / oracle (m²) |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        for s in r.steps.iter().chain([&r.pooled]) {
            println!(
                "| {} | {:.1} | {:.1} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2} / {:.2} / {:.2} |",
                if s.step == 0 {
                    "all".to_string()
                } else {
                    s.step.to_string()
                },
                100.0 * s.inside_1sigma,
                100.0 * s.inside_2sigma,
                s.ade_served,
                s.ade_model,
                s.ade_cv,
                s.ade_gated,
                s.area_2sigma_served,
                s.area_2sigma_fitted,
                s.area_2sigma_oracle
            );
        }
        println!(
            "whole path inside 2σ: {:.1} %",
            100.0 * r.path_inside_2sigma
        );
    }
    Ok(())
}
