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
