//! `tpose-train`: the offline program. `eval` scores a predictor on real trajectories.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use tpose::data::{Format, LoadOptions, load};
use tpose::eval::{EvalOptions, benchmark_eth_ucy, evaluate};
use tpose::predictor::{ConstantPosition, ConstantVelocity, Predictor};
use tpose::{Error, Result, data_root};

#[derive(Parser, Debug)]
#[command(
    name = "tpose-train",
    version,
    about = "T-Pose-LSTM: evaluate, train and export"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Score a predictor on every window of a data set (or on the ETH/UCY benchmark).
    Eval(EvalArgs),
}

#[derive(Args, Debug)]
struct EvalArgs {
    /// Data file or folder (searched recursively). With --benchmark eth-ucy: the eth-ucy folder
    /// (default $TPOSE_DATA/eth-ucy).
    #[arg(long)]
    data: Option<PathBuf>,
    /// eth-ucy | atc | trajnet | lcas-csv | csv; detected from the files when left out.
    #[arg(long, value_parser = Format::parse)]
    format: Option<Format>,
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
    /// Speed (m/s) below which a person counts as standing and keeps its heading.
    #[arg(long, default_value_t = 0.2)]
    standstill: f64,
    /// cv (constant velocity) | static (constant position) | MODEL.onnx.
    #[arg(long, default_value = "cv")]
    predictor: String,
    /// Samples per window for sampled predictors (best-of-K, calibration).
    #[arg(long, default_value_t = 20)]
    samples: usize,
    /// Seed of the sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Run a standard benchmark instead: eth-ucy (5 folds, each fold's test scene).
    #[arg(long)]
    benchmark: Option<String>,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

fn predictor(spec: &str) -> Result<Box<dyn Predictor>> {
    match spec {
        "cv" => Ok(Box::new(ConstantVelocity)),
        "static" => Ok(Box::new(ConstantPosition)),
        other => Err(Error::InvalidArgument(format!(
            "unknown predictor `{other}`: expected cv, static or a MODEL.onnx file"
        ))),
    }
}

fn run_eval(a: &EvalArgs) -> Result<()> {
    let load_opts = LoadOptions {
        dt: a.dt,
        fps: a.fps,
        standstill_speed: a.standstill,
        ..LoadOptions::default()
    };
    let opts = EvalOptions {
        obs: a.obs,
        pred: a.pred,
        samples: a.samples,
        seed: a.seed,
        ..EvalOptions::default()
    };
    match a.benchmark.as_deref() {
        Some("eth-ucy") => {
            let root = a
                .data
                .clone()
                .unwrap_or_else(|| data_root().join("eth-ucy"));
            let template = a.predictor.clone();
            let per_fold = move |fold: &str| predictor(&template.replace("{fold}", fold));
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
            let path = a.data.clone().ok_or_else(|| {
                Error::InvalidArgument("--data is required (or --benchmark eth-ucy)".into())
            })?;
            let ds = load(&path, a.format, &load_opts)?;
            let p = predictor(&a.predictor)?;
            let r = evaluate(&ds, p.as_ref(), &opts)?;
            if a.json {
                println!("{}", json(&r)?);
            } else {
                print!("{}", r.table());
            }
        }
    }
    Ok(())
}

fn json<T: serde::Serialize>(v: &T) -> Result<String> {
    serde_json::to_string(v).map_err(|e| Error::InvalidArgument(format!("json: {e}")))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Eval(a) => run_eval(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
