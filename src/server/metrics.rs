//! Prometheus metrics of the service (served as text by `http.rs`, on their own port).

pub use super::online::metrics::OnlineMetrics;
pub use super::shadow::metrics::ShadowMetrics;
use prometheus::{
    Encoder, Histogram, HistogramOpts, HistogramVec, IntCounter, IntCounterVec, IntGauge,
    IntGaugeVec, Opts, Registry, TextEncoder,
};
use tpose_core::error::Result;
use tpose_core::model::{BatchState, StepModel, StepOutput};

/// The service's metrics.
#[derive(Debug, Clone)]
pub struct Metrics {
    pub registry: Registry,
    /// Calls by rpc and gRPC status code (for Track: frames by outcome).
    pub requests: IntCounterVec,
    /// In-band track errors by code.
    pub track_errors: IntCounterVec,
    /// Tracks answered with a prediction on Track streams, by model.
    pub predictions: IntCounterVec,
    pub sessions: IntGauge,
    pub tracks: IntGauge,
    /// 1 while the health service says SERVING (after the warm-up, until the drain begins).
    pub serving: IntGauge,
    pub frame_seconds: Histogram,
    /// From a frame's arrival off the transport until its session starts on it.
    pub queue_wait_seconds: Histogram,
    /// Frames answered without a rollout because a newer frame of the stream was waiting.
    pub frames_skipped: IntCounter,
    /// Frames stopped inside the model because their stream ended (or the grace was over).
    pub frames_cancelled: IntCounter,
    /// Track streams the server ended, by reason (`idle`, `send_timeout`).
    pub streams_ended: IntCounterVec,
    pub step_seconds: Histogram,
    pub batch_size: Histogram,
    /// Per client (configured names and `anonymous` only, so the labels stay few).
    pub client_sessions: IntGaugeVec,
    pub client_tracks: IntGaugeVec,
    pub client_frames: IntCounterVec,
    pub client_rows: IntCounterVec,
    /// Refusals by client and the quota that refused.
    pub client_refused: IntCounterVec,
    /// Model files a reload looked at and changed, by model and result (`loaded`, `rejected`).
    pub model_reloads: IntCounterVec,
    /// 1 for the version of each model that serves now.
    pub model_version: IntGaugeVec,
    /// Frames of the deployment log by result (`written`, `dropped`: queue full, `failed`).
    pub log_frames: IntCounterVec,
    /// Deployment log files deleted for the disk bound or the retention.
    pub log_files_deleted: IntCounter,
    /// Live accuracy (`accuracy`): the realized error of the mean prediction (m) by model,
    /// version and horizon (s), constant velocity's from the same history, and the truths that
    /// fell inside the answered regions (`region`: 1sigma, 2sigma; the share is this over the
    /// histogram's count).
    pub realized_error: HistogramVec,
    pub realized_error_cv: HistogramVec,
    pub realized_inside: IntCounterVec,
    /// The online correction, per model, version and predicted step (1-based), pooled over
    /// scopes and speed classes: outcomes scored, those inside the served regions, and sums
    /// over outcomes of the served scales, the mean's weights and the realized errors of the
    /// served mean and of each predictor (a mean is the sum's rate over the outcomes').
    pub online: OnlineMetrics,
    /// The shadow model's scoring and decisions.
    pub shadow: ShadowMetrics,
}

pub(super) fn must<T>(r: prometheus::Result<T>) -> T {
    // Metric names and labels are constants of this file: a failure is a bug here, caught by
    // the tests, never input-dependent.
    match r {
        Ok(v) => v,
        Err(e) => panic!("metric definition: {e}"),
    }
}

impl Metrics {
    pub fn new() -> Self {
        let registry = Registry::new();
        let requests = must(IntCounterVec::new(
            Opts::new(
                "tpose_requests_total",
                "gRPC calls and Track frames by rpc and status code",
            ),
            &["rpc", "code"],
        ));
        let track_errors = must(IntCounterVec::new(
            Opts::new(
                "tpose_track_errors_total",
                "in-band per-track errors by code",
            ),
            &["code"],
        ));
        let predictions = must(IntCounterVec::new(
            Opts::new(
                "tpose_predictions_total",
                "tracks answered with a prediction on Track streams, by model",
            ),
            &["model"],
        ));
        let sessions = must(IntGauge::new("tpose_active_sessions", "open Track streams"));
        let tracks = must(IntGauge::new(
            "tpose_active_tracks",
            "tracks held across all sessions",
        ));
        let serving = must(IntGauge::new(
            "tpose_serving",
            "1 while the server reports SERVING, 0 while warming up or draining",
        ));
        let lat = vec![
            0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0,
        ];
        let frame_seconds = must(Histogram::with_opts(
            HistogramOpts::new("tpose_frame_seconds", "time to answer one frame")
                .buckets(lat.clone()),
        ));
        let queue_wait_seconds = must(Histogram::with_opts(
            HistogramOpts::new(
                "tpose_queue_wait_seconds",
                "time a frame waited between arriving and its session starting on it",
            )
            .buckets(lat.clone()),
        ));
        let frames_skipped = must(IntCounter::new(
            "tpose_frames_skipped_total",
            "frames whose poses were taken in but whose rollout was skipped for a newer frame",
        ));
        let frames_cancelled = must(IntCounter::new(
            "tpose_frames_cancelled_total",
            "frames stopped at a model step because their stream ended",
        ));
        let streams_ended = must(IntCounterVec::new(
            Opts::new(
                "tpose_streams_ended_total",
                "Track streams the server ended, by reason",
            ),
            &["reason"],
        ));
        let step_seconds = must(Histogram::with_opts(
            HistogramOpts::new(
                "tpose_model_step_seconds",
                "one part of a batched model step, on one core",
            )
            .buckets(lat),
        ));
        let batch_size = must(Histogram::with_opts(
            HistogramOpts::new("tpose_batch_size", "rows per part of a model step").buckets(vec![
                1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 5000.0,
            ]),
        ));
        let client_sessions = must(IntGaugeVec::new(
            Opts::new("tpose_client_sessions", "open Track streams by client"),
            &["client"],
        ));
        let client_tracks = must(IntGaugeVec::new(
            Opts::new("tpose_client_tracks", "tracks held by client"),
            &["client"],
        ));
        let client_frames = must(IntCounterVec::new(
            Opts::new(
                "tpose_client_frames_total",
                "Track frames and Predicts taken against the client's quota",
            ),
            &["client"],
        ));
        let client_rows = must(IntCounterVec::new(
            Opts::new(
                "tpose_client_rows_total",
                "model rows taken against the client's quota",
            ),
            &["client"],
        ));
        let client_refused = must(IntCounterVec::new(
            Opts::new(
                "tpose_client_refused_total",
                "streams, frames and tracks refused by the client's quota, by quota",
            ),
            &["client", "quota"],
        ));
        let model_reloads = must(IntCounterVec::new(
            Opts::new(
                "tpose_model_reloads_total",
                "model files a reload found changed, by model and result (loaded, rejected)",
            ),
            &["model", "result"],
        ));
        let model_version = must(IntGaugeVec::new(
            Opts::new(
                "tpose_model_version",
                "1 for the version (short sha256) of each model serving now",
            ),
            &["model", "version"],
        ));
        let log_frames = must(IntCounterVec::new(
            Opts::new(
                "tpose_log_frames_total",
                "frames of the deployment log by result (written, dropped: queue full, failed)",
            ),
            &["result"],
        ));
        let log_files_deleted = must(IntCounter::new(
            "tpose_log_files_deleted_total",
            "deployment log files deleted for the disk bound or the retention",
        ));
        let metres = vec![0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0];
        let realized = |name: &str, help: &str| {
            must(HistogramVec::new(
                HistogramOpts::new(name, help).buckets(metres.clone()),
                &["model", "version", "horizon"],
            ))
        };
        let realized_error = realized(
            "tpose_realized_error_m",
            "distance of the mean prediction from where the person then was, by horizon (s)",
        );
        let realized_error_cv = realized(
            "tpose_realized_error_cv_m",
            "the same for constant velocity from the same history",
        );
        let realized_inside = must(IntCounterVec::new(
            Opts::new(
                "tpose_realized_inside_total",
                "realized positions inside the answered 1sigma / 2sigma region",
            ),
            &["model", "version", "horizon", "region"],
        ));
        let online = OnlineMetrics::new();
        let shadow = ShadowMetrics::new();
        for m in [
            Box::new(requests.clone()) as Box<dyn prometheus::core::Collector>,
            Box::new(realized_error.clone()),
            Box::new(realized_error_cv.clone()),
            Box::new(realized_inside.clone()),
            Box::new(log_frames.clone()),
            Box::new(log_files_deleted.clone()),
            Box::new(model_reloads.clone()),
            Box::new(model_version.clone()),
            Box::new(client_sessions.clone()),
            Box::new(client_tracks.clone()),
            Box::new(client_frames.clone()),
            Box::new(client_rows.clone()),
            Box::new(client_refused.clone()),
            Box::new(track_errors.clone()),
            Box::new(predictions.clone()),
            Box::new(sessions.clone()),
            Box::new(tracks.clone()),
            Box::new(serving.clone()),
            Box::new(frame_seconds.clone()),
            Box::new(queue_wait_seconds.clone()),
            Box::new(frames_skipped.clone()),
            Box::new(frames_cancelled.clone()),
            Box::new(streams_ended.clone()),
            Box::new(step_seconds.clone()),
            Box::new(batch_size.clone()),
        ]
        .into_iter()
        .chain(online.collectors())
        .chain(shadow.collectors())
        {
            must(registry.register(m));
        }
        Metrics {
            registry,
            requests,
            track_errors,
            predictions,
            sessions,
            tracks,
            serving,
            frame_seconds,
            queue_wait_seconds,
            frames_skipped,
            frames_cancelled,
            streams_ended,
            step_seconds,
            batch_size,
            client_sessions,
            client_tracks,
            client_frames,
            client_rows,
            client_refused,
            model_reloads,
            model_version,
            log_frames,
            log_files_deleted,
            realized_error,
            realized_error_cv,
            realized_inside,
            online,
            shadow,
        }
    }

    /// The deployment log's counters, as these metrics.
    pub fn log_counters(&self) -> tpose_deploylog::LogCounters {
        tpose_deploylog::LogCounters {
            written: self.log_frames.with_label_values(&["written"]),
            dropped: self.log_frames.with_label_values(&["dropped"]),
            failed: self.log_frames.with_label_values(&["failed"]),
            deleted: self.log_files_deleted.clone(),
        }
    }

    /// The text exposition format.
    pub fn render(&self) -> String {
        let mut buf = Vec::new();
        let _ = TextEncoder::new().encode(&self.registry.gather(), &mut buf);
        String::from_utf8(buf).unwrap_or_default()
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

/// A step model that records its latency and batch size.
pub struct Timed<'a> {
    pub inner: &'a dyn StepModel,
    pub metrics: &'a Metrics,
}

impl std::fmt::Debug for Timed<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Timed")
    }
}

impl StepModel for Timed<'_> {
    fn input_dim(&self) -> usize {
        self.inner.input_dim()
    }
    fn layers(&self) -> usize {
        self.inner.layers()
    }
    fn hidden(&self) -> usize {
        self.inner.hidden()
    }
    fn step(&self, x: &[f32], batch: usize, h: &[f32], c: &[f32]) -> Result<StepOutput> {
        self.observed(batch, || self.inner.step(x, batch, h, c))
    }
    fn step_on(
        &self,
        x: &[f32],
        batch: usize,
        h: &BatchState,
        c: &BatchState,
    ) -> Result<StepOutput> {
        self.observed(batch, || self.inner.step_on(x, batch, h, c))
    }
}

impl Timed<'_> {
    fn observed(
        &self,
        batch: usize,
        step: impl FnOnce() -> Result<StepOutput>,
    ) -> Result<StepOutput> {
        let t = std::time::Instant::now();
        let out = step();
        self.metrics.step_seconds.observe(t.elapsed().as_secs_f64());
        self.metrics.batch_size.observe(batch as f64);
        out
    }
}
