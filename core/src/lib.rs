//! tpose-core: T-Pose-LSTM without the network — what the trainer, the evaluator and the server
//! share. Data flow one way, each module using only those above it:
//!
//! - [`error`]: the one error type. [`pose`]: the 3DOF pose and angle arithmetic; [`track`]:
//!   tracks and raw observations.
//! - [`data`]: one loader per file format behind [`data::load`]; [`resample`]: the Δt grid and
//!   heading from motion (observation → resample).
//! - [`features`]: **the** definition of the model's inputs and targets, trainer and server alike;
//!   [`features::base`]: the base the predicted displacement adds to, with its jitter gate
//!   (resample → features).
//! - [`region`]: the fitted 1σ / 2σ probability regions a model carries; [`model`]: the step model
//!   (weights, ONNX export, metadata, tract) (features → step).
//! - [`rollout`]: warm-up and multi-step sampled prediction over any step model (step → rollout);
//!   [`forecast`]: what a predictor returns (rollout → answer).
//! - [`windows`]: evaluation windows and seq2seq training examples; [`predictor`]: the interface,
//!   the baselines and the LSTM behind it; [`metrics`]: ADE, FDE, AEDE, best-of-K, coverage;
//!   [`eval`]: the evaluator and the ETH/UCY benchmark; [`calibration`]: fitting the regions on
//!   validation windows.
//! - [`online`]: correction at a site from the server's own outcomes (region scales by
//!   quantile tracking, the mean as a mix of the model and two baselines), and its offline
//!   replay (rollout → answer → outcome).
#![forbid(unsafe_code)]

pub mod calibration;
pub mod data;
pub mod error;
pub mod eval;
pub mod features;
pub mod forecast;
pub mod metrics;
pub mod model;
pub mod online;
pub mod pose;
pub mod predictor;
pub mod region;
pub mod resample;
pub mod rollout;
pub mod track;
pub mod windows;

pub use error::{Error, Result};

/// Where the real data sets live: `$TPOSE_DATA`, else [`default_data_root`].
pub fn data_root() -> std::path::PathBuf {
    std::env::var_os("TPOSE_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(default_data_root)
}

/// `../shared/data` beside the repository this was built from, whatever the working directory
/// (cargo runs each crate's tests in the crate's own folder). A program installed elsewhere (an
/// image) has no repository beside it and is given `$TPOSE_DATA`.
pub fn default_data_root() -> std::path::PathBuf {
    // This crate lives in `core/` of the repository.
    let beside = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    beside.canonicalize().unwrap_or(beside)
}
