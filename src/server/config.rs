//! The server's typed configuration: defaults < `tpose.toml` < `TPOSE_*` environment < CLI flags,
//! validated before anything binds.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::auth::Auth;
use super::quota::Quotas;
use super::tls::Tls;
use tpose_config::{Error, Result, Validate, check};

/// One model to load: the ONNX file at `path`, or without a path the built-in model of that
/// name ([`super::builtin`]).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct ModelEntry {
    pub name: String,
    #[serde(default)]
    pub path: Option<PathBuf>,
}

impl ModelEntry {
    /// The built-in model `name`.
    pub fn builtin(name: &str) -> ModelEntry {
        ModelEntry {
            name: name.into(),
            path: None,
        }
    }

    /// The model file at `path`, served as `name`.
    pub fn file(name: &str, path: impl Into<PathBuf>) -> ModelEntry {
        ModelEntry {
            name: name.into(),
            path: Some(path.into()),
        }
    }
}

/// Limits that bound memory and work; exceeding one answers with an error naming it.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
pub struct Limits {
    pub max_sessions: usize,
    pub max_tracks_per_session: usize,
    pub max_horizon_steps: usize,
    pub max_samples: usize,
    pub max_frame_poses: usize,
    pub max_history: usize,
    /// Largest request message (bytes): a frame of `max_frame_poses` tracks, each re-warmed with
    /// `max_history` poses, is about 8 MB, over gRPC's usual 4 MiB.
    pub max_message_bytes: usize,
    /// Largest answer (bytes) a frame may need: gRPC clients decode 4 MiB unless told more, and
    /// a bigger answer would break the client's stream rather than the frame.
    pub max_response_bytes: usize,
    /// Model rows one frame may cost (every pose's re-warm history and new pose, plus its
    /// rollout: steps × trajectories), checked before any work: one frame at the other limits'
    /// maxima is about 5 M rows, several seconds of every core, and cannot be cancelled.
    pub max_rows_per_frame: usize,
    /// Frames read off the transport ahead of the session's model work (a bounded queue per
    /// stream): a burst is taken in as it arrives instead of sitting unread in HTTP/2's buffers.
    pub max_queued_frames: usize,
    /// Concurrent HTTP/2 streams per connection (hyper's cap is off unless it is set).
    pub max_concurrent_streams: u32,
    /// Predict calls in flight at once; past it RESOURCE_EXHAUSTED at once, not a queue.
    pub max_predicts_in_flight: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_sessions: 256,
            max_tracks_per_session: 1024,
            max_horizon_steps: 50,
            max_samples: 100,
            max_frame_poses: 1024,
            max_history: 200,
            max_message_bytes: 16 << 20,
            max_response_bytes: 4 << 20,
            // 1024 tracks × 20 samples × 12 steps, plus their new poses.
            max_rows_per_frame: 1 << 18,
            max_queued_frames: 64,
            max_concurrent_streams: 1024,
            max_predicts_in_flight: 64,
        }
    }
}

/// Everything the server reads at start.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
pub struct ServerConfig {
    /// gRPC address.
    pub listen: String,
    /// Prometheus metrics address (HTTP, path /metrics); empty: no metrics endpoint.
    pub metrics_listen: String,
    /// Models to load; the first is the default unless `default_model` names another.
    pub models: Vec<ModelEntry>,
    pub default_model: String,
    /// This replica's name in GetModelInfo and the `x-tpose-replica` response header.
    pub replica_id: String,
    pub limits: Limits,
    /// TLS on the gRPC port (`[tls]`: cert, key, client_ca); none by default.
    pub tls: Tls,
    /// Client identity (`[auth]`: clients, tokens_file, certificate_clients, reflection); none
    /// by default.
    pub auth: Auth,
    /// Per-client quotas (`[quotas]`: default, clients.NAME).
    pub quotas: Quotas,
    /// The deployment log (`[log]`: dir, rotation, disk bound, retention); off by default.
    pub log: tpose_deploylog::LogConfig,
    /// Default prediction options.
    pub horizon_steps: usize,
    pub samples: usize,
    /// A track not seen for this long (s of wall time) is freed.
    pub track_ttl_s: f64,
    /// A track whose observations are further apart than this (s of stream time, either way)
    /// restarts.
    pub max_gap_s: f64,
    /// A Track stream that sends no frame for this long (s) is ended with DEADLINE_EXCEEDED and
    /// its session permit and tracks are freed.
    pub session_idle_s: f64,
    /// A Track stream whose client has not taken an answer for this long (s) is ended: a client
    /// that stops reading holds no session.
    pub send_timeout_s: f64,
    /// Grid poses kept per track to rebuild its state (e.g. for another model).
    pub ring_len: usize,
    /// Frames run through the model at once (each on its own blocking thread); default: the
    /// CPUs this process may use.
    pub inference_threads: usize,
    /// Split a step's rows over inference threads that are idle (`SplitStep`). Where waking
    /// another core costs about what half a step does (a VM whose idle vCPUs sleep in the
    /// host), it only adds hand-overs: turn it off there.
    pub split_steps: bool,
    /// Pin the threads that take split parts, one to a core, where the process may run on
    /// exactly `inference_threads` CPUs (`tpose_core::model::StepPool`: woken unpinned on a VM,
    /// the second half of a step ran after the first on the same vCPU).
    pub pin_threads: bool,
    /// Roll out frames that are ready together in one batch, across clients, each billed its
    /// rows (`batch.rs`).
    pub batch_rollouts: bool,
    /// Answer with gzip clients that accept it (requests in gzip are always understood).
    pub compress_answers: bool,
    /// Grace period for in-flight frames at shutdown (s).
    pub shutdown_grace_s: f64,
    /// Poll the model files this often (s) and reload those that changed (a Kubernetes volume
    /// or ConfigMap update); 0: no poll (SIGHUP and `ReloadModels` still reload).
    pub models_watch_s: f64,
    /// pretty | json.
    pub log_format: String,
    /// tract's kernels: auto | native | avx2 (`tpose_core::model::kernels`).
    pub kernels: String,
    /// Let transparent huge pages back the process's memory (`process::huge_pages`, applied
    /// by the binary). Off by default: in the fleet's shape (600 tracks as 120 clients) the
    /// server's p99 read 0.5-0.6 s with them and 7-66 ms without (`benches/results/fleet.md`);
    /// with them, a robot beside a hostile client kept closer to its p99 alone (`fairness.md`).
    pub huge_pages: bool,
    /// The online correction from the server's own outcomes (`super::online`).
    pub online: super::online::OnlineSettings,
    /// A candidate model scored in shadow, promoted and rolled back by live numbers
    /// (`super::shadow`); off without `shadow.candidate`.
    pub shadow: super::shadow::ShadowSettings,
    /// The live view, a Foxglove WebSocket server of every session's scene (`super::live_view`);
    /// off by default.
    pub foxglove: super::live_view::LiveViewSettings,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            listen: "127.0.0.1:50051".into(),
            metrics_listen: "127.0.0.1:9090".into(),
            models: vec![
                ModelEntry::builtin("default"),
                ModelEntry::builtin("default-l3"),
            ],
            default_model: String::new(),
            replica_id: String::new(),
            limits: Limits::default(),
            tls: Tls::default(),
            auth: Auth::default(),
            quotas: Quotas::default(),
            log: tpose_deploylog::LogConfig::default(),
            horizon_steps: 12,
            samples: 20,
            track_ttl_s: 10.0,
            max_gap_s: tpose_core::data::MAX_GAP_S,
            session_idle_s: 60.0,
            send_timeout_s: 10.0,
            ring_len: 40,
            // The CPUs this process may use (Rust's count honours cgroup quotas, so a container
            // limited to 2 CPUs gets 2 on a larger host).
            inference_threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            split_steps: true,
            pin_threads: true,
            batch_rollouts: true,
            compress_answers: false,
            shutdown_grace_s: 5.0,
            models_watch_s: 0.0,
            log_format: "pretty".into(),
            kernels: "auto".into(),
            huge_pages: false,
            online: super::online::OnlineSettings::default(),
            shadow: super::shadow::ShadowSettings::default(),
            foxglove: super::live_view::LiveViewSettings::default(),
        }
    }
}

/// The server's layers: `tpose.toml`, `TPOSE_*` variables, `--set` flags.
pub const LOADER: tpose_config::Loader = tpose_config::Loader {
    default_file: "tpose.toml",
    env_prefix: "TPOSE_",
    // The variables of the other programs and tools (README, "Configuration"): a server in the
    // robot's pod shares its environment with the bridge.
    env_others: &[
        "TPOSE_DATA",
        "TPOSE_VENV",
        "TPOSE_ROS2__*",
        "TPOSE_LOAD_*",
        "TPOSE_BENCH_*",
        "TPOSE_STEP_*",
        "TPOSE_TRAIN",
        "TPOSE_ABLATION_OUT",
        "TPOSE_IMAGE_WORK",
    ],
};

/// The most models one server loads (each holds its plans and weights in memory).
const MAX_MODELS: u64 = 64;

impl ServerConfig {
    /// Layers defaults, the TOML file (`file`, or `tpose.toml` if present), the `TPOSE_*`
    /// environment (nested keys with `__`: `TPOSE_LIMITS__MAX_SAMPLES`) and `overrides`
    /// (`key=value` from the command line, dotted keys: `limits.max_samples=50`); a key that
    /// names no setting is an error, and so is a value outside the range the server works in.
    pub fn load(file: Option<&Path>, overrides: &[(String, String)]) -> Result<ServerConfig> {
        LOADER.load(file, overrides)
    }

    /// The name of the default model.
    pub fn default_model_name(&self) -> &str {
        if self.default_model.is_empty() {
            self.models.first().map_or("", |m| m.name.as_str())
        } else {
            &self.default_model
        }
    }
}

impl Validate for ServerConfig {
    /// Checks every value against the range the server works in; the error names the key.
    fn validate(&self) -> Result<()> {
        if self.listen.parse::<SocketAddr>().is_err() {
            return Err(Error::invalid(
                "listen",
                format!("`{}` is not an address like 127.0.0.1:50051", self.listen),
            ));
        }
        if !self.metrics_listen.is_empty() && self.metrics_listen.parse::<SocketAddr>().is_err() {
            return Err(Error::invalid(
                "metrics_listen",
                format!("`{}` is not an address (empty: none)", self.metrics_listen),
            ));
        }
        check::count("models", self.models.len() as u64, 1, MAX_MODELS)?;
        let mut names: Vec<&str> = self.models.iter().map(|m| m.name.as_str()).collect();
        names.sort_unstable();
        if names.windows(2).any(|w| w[0] == w[1]) || names.iter().any(|n| n.is_empty()) {
            return Err(Error::invalid(
                "models",
                "names must be unique and non-empty",
            ));
        }
        if let Some(m) = self
            .models
            .iter()
            .find(|m| m.path.is_none() && super::builtin::builtin(&m.name).is_none())
        {
            return Err(Error::invalid(
                "models",
                format!(
                    "`{}` has no path and is not a built-in model ({})",
                    m.name,
                    super::builtin::names()
                ),
            ));
        }
        if !self.default_model.is_empty() && !names.contains(&self.default_model.as_str()) {
            return Err(Error::invalid(
                "default_model",
                format!("`{}` is not among models", self.default_model),
            ));
        }
        self.limits.validate()?;
        let l = &self.limits;
        for (k, v, limit, max) in [
            (
                "horizon_steps",
                self.horizon_steps,
                "limits.max_horizon_steps",
                l.max_horizon_steps,
            ),
            ("samples", self.samples, "limits.max_samples", l.max_samples),
        ] {
            if !(1..=max).contains(&v) {
                return Err(Error::invalid(
                    k,
                    format!("{v} must be in 1..={max} ({limit})"),
                ));
            }
        }
        // A one-pose frame at the default options must fit in a frame's rows.
        let rows = self.horizon_steps * self.samples + 1;
        if l.max_rows_per_frame < rows {
            return Err(Error::invalid(
                "limits.max_rows_per_frame",
                format!(
                    "{} is below one track's frame at the default options \
                     (horizon_steps × samples + 1 = {rows})",
                    l.max_rows_per_frame
                ),
            ));
        }
        // A track freed between two frames of a 1 Hz tracker would never warm up.
        check::number("track_ttl_s", self.track_ttl_s, 1.0, check::MAX_SECONDS)?;
        check::seconds("max_gap_s", self.max_gap_s)?;
        // A client needs time to send its next frame and to read an answer.
        check::number(
            "session_idle_s",
            self.session_idle_s,
            0.1,
            check::MAX_SECONDS,
        )?;
        check::number(
            "send_timeout_s",
            self.send_timeout_s,
            0.1,
            check::MAX_SECONDS,
        )?;
        check::seconds("shutdown_grace_s", self.shutdown_grace_s)?;
        if self.models_watch_s != 0.0 {
            check::number(
                "models_watch_s",
                self.models_watch_s,
                0.1,
                check::MAX_SECONDS,
            )
            .map_err(|_| {
                Error::invalid(
                    "models_watch_s",
                    format!(
                        "{} must be 0 (off) or seconds in 0.1..={}",
                        self.models_watch_s,
                        check::MAX_SECONDS
                    ),
                )
            })?;
        }
        check::count("ring_len", self.ring_len as u64, 1, 10_000)?;
        check::count("inference_threads", self.inference_threads as u64, 1, 1024)?;
        // Reads and parses the files, so a bad certificate is named before anything binds.
        self.tls
            .apply(tonic::transport::Server::builder())
            .map_err(|e| Error::invalid("tls", e.to_string()))?;
        let tokens = self
            .auth
            .tokens()
            .map_err(|e| Error::invalid("auth", e.to_string()))?;
        if let Some(a) = self.auth.admin_clients.iter().find(|a| !tokens.knows(a)) {
            return Err(Error::invalid(
                "auth.admin_clients",
                format!("names `{a}`, which is no configured client"),
            ));
        }
        if !self.auth.certificate_clients.is_empty() && self.tls.client_ca.is_empty() {
            return Err(Error::invalid(
                "auth.certificate_clients",
                "needs mutual TLS (tls.client_ca)",
            ));
        }
        self.quotas.validate()?;
        self.log.validate()?;
        self.online.validate(&tokens)?;
        self.shadow
            .validate(&tokens, &self.models, self.default_model_name())?;
        self.foxglove.validate(&tokens, &self.auth.admin_clients)?;
        if let Err(e) = tpose_core::model::kernels::Kernels::parse(&self.kernels) {
            return Err(Error::invalid("kernels", e.to_string()));
        }
        check::one_of("log_format", &self.log_format, &["pretty", "json"])
    }
}

impl Limits {
    fn validate(&self) -> Result<()> {
        let max = check::MAX_COUNT;
        for (k, v, lo, hi) in [
            ("limits.max_sessions", self.max_sessions, 1, max),
            (
                "limits.max_tracks_per_session",
                self.max_tracks_per_session,
                1,
                max,
            ),
            ("limits.max_horizon_steps", self.max_horizon_steps, 1, 1000),
            ("limits.max_samples", self.max_samples, 1, 10_000),
            ("limits.max_frame_poses", self.max_frame_poses, 1, max),
            // Predict needs a model's `min_history` (at most 3 poses) to predict at all.
            ("limits.max_history", self.max_history, 3, 100_000),
            // A frame of one pose, and an answer of one prediction, must fit.
            (
                "limits.max_message_bytes",
                self.max_message_bytes,
                64 << 10,
                1 << 30,
            ),
            (
                "limits.max_response_bytes",
                self.max_response_bytes,
                64 << 10,
                1 << 30,
            ),
            (
                "limits.max_rows_per_frame",
                self.max_rows_per_frame,
                1,
                1 << 30,
            ),
            (
                "limits.max_queued_frames",
                self.max_queued_frames,
                1,
                65_536,
            ),
            (
                "limits.max_concurrent_streams",
                self.max_concurrent_streams as usize,
                1,
                1 << 20,
            ),
            (
                "limits.max_predicts_in_flight",
                self.max_predicts_in_flight,
                1,
                max,
            ),
        ] {
            check::count(k, v as u64, lo, hi)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_use_every_cpu_allowed() {
        let cfg = ServerConfig::default();
        assert!(cfg.validate().is_ok(), "{:?}", cfg.validate());
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        assert_eq!(cfg.inference_threads, cpus);
        let two = ServerConfig::load(None, &[("inference_threads".into(), "2".into())]);
        assert_eq!(two.map(|c| c.inference_threads).ok(), Some(2));
        assert!(cfg.split_steps);
        let whole = ServerConfig::load(None, &[("split_steps".into(), "false".into())]);
        assert_eq!(whole.map(|c| c.split_steps).ok(), Some(false));
        assert!(cfg.pin_threads);
        let floating = ServerConfig::load(None, &[("pin_threads".into(), "false".into())]);
        assert_eq!(floating.map(|c| c.pin_threads).ok(), Some(false));
    }
}
