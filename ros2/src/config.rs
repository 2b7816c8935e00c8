//! The bridge's typed configuration, layered as the server's is: defaults < `tpose-ros2.toml`
//! < `TPOSE_ROS2__*` environment < `--set key=value`, validated before anything starts.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
pub use tpose_config::Validate;

use crate::{Error, Result};

/// Which tracker message the input topic carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InputType {
    /// `spencer_tracking_msgs/TrackedPersons`.
    TrackedPersons,
    /// `people_msgs/People`.
    People,
}

/// DDS reliability of a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    BestEffort,
    Reliable,
}

pub use crate::options::Options;

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
pub struct BridgeConfig {
    /// The tpose server, `http://host:port`.
    pub server: String,
    /// Sent as `x-session-key` (a session-sticky proxy keeps the robot on one replica) and the
    /// node's name: the robot's name.
    pub robot: String,
    /// A bearer token for servers with `[auth]`.
    pub token: Option<String>,
    /// The same, read from a file (a mounted secret); one of `token` and `token_file`.
    pub token_file: Option<PathBuf>,
    /// For an `https://` server: the CA certificate (PEM) that signed the server's.
    pub tls_ca: Option<PathBuf>,
    /// The name the server's certificate must carry, when it is not the address's host.
    pub tls_domain: Option<String>,
    pub domain_id: u16,
    pub input_type: InputType,
    pub input_topic: String,
    /// Trackers publish best-effort as a rule; a best-effort reader also hears reliable writers.
    pub input_reliability: Reliability,
    pub objects_topic: String,
    pub poses_topic: String,
    pub markers_topic: String,
    /// Also publish the people's predicted 2σ regions as a `sensor_msgs/PointCloud2` here, for
    /// Nav2's obstacle layer (`""`: not published).
    pub cloud_topic: String,
    /// The cloud holds each person's steps up to this far ahead (s).
    pub cloud_horizon_s: f64,
    /// Also put each sample into PredictedObjects as a path (confidence 1/K each).
    pub samples_as_paths: bool,
    /// Occluded SPENCER tracks carry the tracker's own extrapolation, not an observation: leave
    /// them out (the server keeps their state across the gap).
    pub skip_occluded: bool,
    /// Seconds between attempts to reach the server again.
    pub reconnect_s: f64,
    /// Poses kept per track to re-warm it on a new stream after a reconnect.
    pub rewarm_poses: usize,
    pub options: Options,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        BridgeConfig {
            server: "http://127.0.0.1:50051".into(),
            robot: "robot".into(),
            token: None,
            token_file: None,
            tls_ca: None,
            tls_domain: None,
            domain_id: 0,
            input_type: InputType::TrackedPersons,
            input_topic: "/spencer/perception/tracked_persons".into(),
            input_reliability: Reliability::BestEffort,
            objects_topic: "/tpose/predicted_objects".into(),
            poses_topic: "/tpose/predicted_poses".into(),
            markers_topic: "/tpose/markers".into(),
            cloud_topic: String::new(),
            cloud_horizon_s: 2.0,
            samples_as_paths: false,
            skip_occluded: true,
            reconnect_s: 1.0,
            rewarm_poses: 20,
            options: Options::default(),
        }
    }
}

/// The bridge's layers: `tpose-ros2.toml`, `TPOSE_ROS2__*` variables, `--set` flags (the
/// server's `TPOSE_*` variables are the server's: the bridge reads only its own prefix).
pub const LOADER: tpose_config::Loader = tpose_config::Loader {
    default_file: "tpose-ros2.toml",
    env_prefix: "TPOSE_ROS2__",
    env_others: &[],
};

impl BridgeConfig {
    /// Layers defaults, the file, the environment and `overrides`; unknown keys and values out
    /// of range are errors naming the key.
    pub fn load(file: Option<&Path>, overrides: &[(String, String)]) -> Result<BridgeConfig> {
        Ok(LOADER.load(file, overrides)?)
    }

    /// What each answered frame is turned into.
    pub fn outputs(&self) -> crate::answer::OutputOptions {
        crate::answer::OutputOptions {
            samples_as_paths: self.samples_as_paths,
            cloud_horizon_s: (!self.cloud_topic.is_empty()).then_some(self.cloud_horizon_s),
            scene: false,
        }
    }

    /// The client library's configuration: the server, TLS, the token and the robot's name as
    /// the session key.
    pub fn client(&self) -> Result<tpose_client::ClientConfig> {
        Ok(tpose_client::ClientConfig {
            server: self.server.clone(),
            tls_ca: self.tls_ca.clone(),
            tls_domain: self.tls_domain.clone(),
            token: self.bearer()?,
            session_key: Some(self.robot.clone()),
            ..tpose_client::ClientConfig::default()
        })
    }

    /// The bearer token, from `token` or `token_file` (trimmed).
    pub fn bearer(&self) -> Result<Option<String>> {
        match (&self.token, &self.token_file) {
            (Some(t), _) => Ok(Some(t.clone())),
            (None, Some(f)) => std::fs::read_to_string(f)
                .map(|t| Some(t.trim().to_string()))
                .map_err(|e| Error::Config(format!("token_file {}: {e}", f.display()))),
            (None, None) => Ok(None),
        }
    }
}

impl tpose_config::Validate for BridgeConfig {
    /// Checks every value against the range the bridge works in; the error names the key.
    fn validate(&self) -> tpose_config::Result<()> {
        use tpose_config::{Error, check};
        if !(self.server.starts_with("http://") || self.server.starts_with("https://")) {
            return Err(Error::invalid(
                "server",
                format!("`{}` is not an http(s):// address", self.server),
            ));
        }
        let https = self.server.starts_with("https://");
        if https != self.tls_ca.is_some() {
            return Err(Error::invalid(
                "tls_ca",
                format!(
                    "server `{}`: an https:// server needs tls_ca (the CA's PEM), and tls_ca \
                     needs https://",
                    self.server
                ),
            ));
        }
        if self.token.is_some() && self.token_file.is_some() {
            return Err(Error::invalid(
                "token_file",
                "give one of token and token_file",
            ));
        }
        if self.robot.is_empty()
            || !self
                .robot
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return Err(Error::invalid(
                "robot",
                format!("`{}`: a ROS node name (letters, digits, _)", self.robot),
            ));
        }
        check::count("domain_id", self.domain_id.into(), 0, 232)?;
        for (key, t) in [
            ("input_topic", &self.input_topic),
            ("objects_topic", &self.objects_topic),
            ("poses_topic", &self.poses_topic),
            ("markers_topic", &self.markers_topic),
        ] {
            crate::names::topic(t).map_err(|e| Error::invalid(key, e.to_string()))?;
        }
        if !self.cloud_topic.is_empty() {
            crate::names::topic(&self.cloud_topic)
                .map_err(|e| Error::invalid("cloud_topic", e.to_string()))?;
        }
        check::number("cloud_horizon_s", self.cloud_horizon_s, 0.01, 3600.0)?;
        check::number("reconnect_s", self.reconnect_s, 0.01, check::MAX_SECONDS)?;
        check::count("rewarm_poses", self.rewarm_poses as u64, 1, 200)?;
        let o = &self.options;
        if let Some(m) = &o.mode {
            check::one_of("options.mode", m, &["sampled", "mean", "paper"])?;
        }
        if let Some(h) = o.horizon_s {
            check::number("options.horizon_s", h, 0.01, 3600.0)?;
        }
        if let Some(k) = o.samples {
            check::count("options.samples", k.into(), 1, 10_000)?;
        }
        Ok(())
    }
}
