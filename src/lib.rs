//! tpose: where the people around a robot will be, as T-Pose-LSTM predicts it.
//!
//! Map of the crate:
//! - [`pose`]: the 3DOF pose and angle arithmetic; [`track`]: tracks and raw observations.
//! - [`data`]: one loader per file format behind [`data::load`]; [`resample`]: the Δt grid and
//!   heading from motion.
//! - [`features`]: **the** definition of the model's inputs and targets (trainer and server);
//!   [`features::base`]: the base the predicted displacement adds to, with its jitter gate;
//!   [`features::normalise`]: the statistics fitted on training tracks.
//! - [`windows`]: evaluation windows and seq2seq training examples.
//! - [`forecast`]: what a predictor returns; [`predictor`]: the interface and the baselines.
//! - [`model`]: the step model (weights, ONNX export, metadata, tract); [`rollout`]: warm-up and
//!   multi-step sampled prediction over any step model.
//! - [`metrics`]: ADE, FDE, AEDE, best-of-K, calibration; [`eval`]: the evaluator and the ETH/UCY
//!   benchmark; [`calibration`]: the sampled prediction's 1σ / 2σ regions fitted on validation.
//! - [`train`] (feature `train`): the burn trainer (teacher forcing as in the paper, or rollout
//!   training: the rollout inside the graph), validation through the exported file.
//! - [`api`]: the generated `tpose.v1` gRPC types; [`server`]: the prediction service
//!   (`serve(listener, state, shutdown)`), sessions, configuration, metrics and their HTTP port.
//! - [`loadgen`]: the load generator of the benchmarks (N streams × M tracks at R Hz).
//! - Binaries in `src/bin/` are thin: `tpose-train` (eval, train, info), `tpose-server`,
//!   `tpose-load`.
#![forbid(unsafe_code)]

pub mod api;
pub mod calibration;
pub mod data;
pub mod error;
pub mod eval;
pub mod features;
pub mod forecast;
pub mod loadgen;
pub mod metrics;
pub mod model;
#[cfg(feature = "train")]
pub mod plot;
pub mod pose;
pub mod predictor;
pub mod resample;
pub mod rollout;
pub mod server;
pub mod track;
#[cfg(feature = "train")]
pub mod train;
pub mod windows;

pub use error::{Error, Result};

/// mimalloc instead of the system allocator: tract allocates each op's output afresh every
/// step, and glibc hands blocks of this size back to the kernel and faults them in again each
/// time (a [1024, 128] matmul of the model took 690 µs with it, 355 µs with mimalloc).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Where the real data sets live: `$TPOSE_DATA`, else `../shared/data` (beside the repository).
pub fn data_root() -> std::path::PathBuf {
    std::env::var_os("TPOSE_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from("../shared/data"))
}
