//! `tpose-train`: the offline program. `eval` scores a predictor on real trajectories, `train`
//! learns and exports a model, `calibrate` fits a model's probability regions on validation,
//! `relabel` rewrites what a model records of its data, `compare` and `promote` decide on and
//! install a model trained from a deployment log, `adapt` runs that loop unattended, `info` prints a model's metadata.
//! One file per command: its arguments and what it runs.

mod adapt;
mod calibrate;
mod compare;
mod eval;
mod relabel;
mod train;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tpose_core::predictor::LstmPredictor;
use tpose_core::{Error, Result};

use adapt::AdaptArgs;
use calibrate::CalibrateArgs;
use compare::CompareArgs;
use eval::EvalArgs;
use train::TrainArgs;

#[derive(Parser, Debug)]
#[command(
    name = "tpose-train",
    version,
    about = "T-Pose-LSTM: evaluate, train and export",
    // A later flag overrides an earlier one (scripts add a configuration's flags to defaults).
    args_override_self = true
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Score a predictor on every window of a data set (or on the ETH/UCY benchmark).
    Eval(EvalArgs),
    /// Train T-Pose-LSTM on real tracks and export it as ONNX.
    Train(Box<TrainArgs>),
    /// Fit a model's 1σ / 2σ probability regions on validation data and write them into its
    /// metadata (graph and weights unchanged); `train` does this itself.
    Calibrate(CalibrateArgs),
    /// Rewrite, in place, the data a model records as paths relative to the data root
    /// (`$TPOSE_DATA`) with the data files' digests; graph and weights unchanged.
    Relabel {
        /// The ONNX models.
        #[arg(required = true)]
        models: Vec<PathBuf>,
    },
    /// Score a candidate model against the current one on the most recent part of a
    /// deployment log and say whether it may replace it (exit 0: it may; 3: keep the current).
    Compare(CompareArgs),
    /// The site loop's job: train a candidate from a deployment log by fine-tuning the served
    /// model with rehearsal of its own data, gate it offline (the log's recent part, the
    /// served model's validation parts) and hand a passing one to the servers; once or on a
    /// schedule.
    Adapt(Box<AdaptArgs>),
    /// Replace a served model file atomically with a candidate (after checking it loads).
    Promote {
        /// The new model.
        candidate: PathBuf,
        /// The file the server serves (its watch or SIGHUP picks the new one up).
        target: PathBuf,
    },
    /// Print a model file's metadata as JSON (after checking it loads in tract).
    Info {
        /// The ONNX model.
        model: PathBuf,
    },
}

pub(crate) fn json<T: serde::Serialize>(v: &T) -> Result<String> {
    serde_json::to_string(v).map_err(|e| Error::InvalidArgument(format!("json: {e}")))
}

/// The allocator the trainer and its validation in tract run with, as the server (`src/bin/tpose-server.rs`).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The server's kernels, so that validation runs the model as it will be served.
    tpose_core::model::kernels::choose(tpose_core::model::kernels::Kernels::Auto);
    let result = match &cli.command {
        Command::Eval(a) => eval::run_eval(a),
        Command::Train(a) => train::run_train(a),
        Command::Calibrate(a) => calibrate::run_calibrate(a),
        Command::Relabel { models } => relabel::run_relabel(models),
        Command::Compare(a) => match compare::run_compare(a) {
            Ok(true) => Ok(()),
            Ok(false) => return ExitCode::from(3),
            Err(e) => Err(e),
        },
        Command::Adapt(a) => adapt::run_adapt(a),
        Command::Promote { candidate, target } => compare::run_promote(candidate, target),
        Command::Info { model } => LstmPredictor::load(model)
            .and_then(|p| json(p.meta()))
            .map(|j| println!("{j}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
