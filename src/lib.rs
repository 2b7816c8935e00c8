//! tpose: where the people around a robot will be, as T-Pose-LSTM predicts it — the gRPC
//! prediction service.
//!
//! The workspace (see `Cargo.toml`): [`tpose_core`] holds the model and everything it is fed
//! from (data, features, the tract step, rollouts); [`tpose_api`] the generated `tpose.v1`
//! types; this crate the service on top of both; `tpose-train` (trainer/) trains and exports
//! the models, `tpose-load` (loadgen/) loads a server for the benchmarks.
//!
//! [`server`]: `serve(listener, state, shutdown)`, sessions, configuration, the model registry,
//! metrics and their HTTP port. The binary `tpose-server` (`src/bin/`) is thin and chooses the
//! allocator.
#![forbid(unsafe_code)]

pub mod server;
