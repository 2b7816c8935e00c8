//! tpose: where the people around a robot will be, as T-Pose-LSTM predicts it — the gRPC
//! prediction service.
//!
//! The workspace (see `Cargo.toml`): [`tpose_core`] holds the model and everything it is fed
//! from (data, features, the tract step, rollouts); [`tpose_api`] the generated `tpose.v1`
//! types; `tpose_deploylog` the deployment log (MCAP files, written and read); this crate the
//! service on top of them; `tpose-train` (trainer/) trains and exports the models (from the
//! data sets or a deployment log), `tpose-load` (loadgen/) loads a server for the benchmarks.
//!
//! [`server`]: `serve(listener, state, shutdown)`, sessions, configuration, the model registry
//! and its hot reload, live accuracy, metrics and their HTTP port. The binary `tpose-server`
//! (`src/bin/`) is thin: it chooses the allocator and sets the process's memory policy
//! (`server::process`).
#![forbid(unsafe_code)]

pub mod server;
