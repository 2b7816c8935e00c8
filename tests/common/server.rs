//! A real tpose-server on a real port (port 0) with the shipped models, its tonic client, and
//! the frames the server tests send.

use std::sync::Arc;

use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tokio_stream::StreamExt;
use tonic::transport::Channel;
use tpose::server::config::ServerConfig;
use tpose::server::registry::Registry;
use tpose::server::state::AppState;
use tpose_api::{
    self as api, error::Code, predictor_client::PredictorClient, track_result::Result as R,
};
use tpose_core::data::{LoadOptions, load};
use tpose_core::pose::Pose;

pub struct Server {
    pub addr: String,
    pub state: Arc<AppState>,
    pub stop: Option<oneshot::Sender<()>>,
    pub task: tokio::task::JoinHandle<tpose::server::error::Result<()>>,
}

pub fn config() -> ServerConfig {
    // The built-in models: the committed files, compiled into the server. The online
    // correction off: these tests compare answers with the model's own (offline, seeded, across
    // sessions), which the correction moves as it learns; `tests/server_online.rs` tests it on.
    let mut cfg = ServerConfig {
        metrics_listen: String::new(),
        listen: "127.0.0.1:0".into(),
        ..ServerConfig::default()
    };
    cfg.online.enabled = false;
    cfg
}

pub async fn start(cfg: ServerConfig) -> Server {
    let registry = Registry::load(&cfg).unwrap();
    let state = AppState::new(cfg, registry).unwrap();
    start_with(state).await
}

/// A server on a real port over `state` (its own registry, e.g. a model with faults put in).
pub async fn start_with(state: Arc<AppState>) -> Server {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = format!("http://{}", listener.local_addr().unwrap());
    let (tx, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(tpose::server::serve(listener, state.clone(), async move {
        let _ = rx.await;
    }));
    Server {
        addr,
        state,
        stop: Some(tx),
        task,
    }
}

impl Server {
    pub async fn client(&self) -> PredictorClient<Channel> {
        for _ in 0..100 {
            if let Ok(c) = PredictorClient::connect(self.addr.clone()).await {
                return c;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        panic!("server at {} never came up", self.addr)
    }

    pub async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let r = self.task.await.unwrap();
        assert!(r.is_ok(), "serve ended with {r:?}");
    }
}

pub fn obs(id: &str, p: &Pose) -> api::Observation {
    api::Observation {
        track_id: id.into(),
        x: p.x,
        y: p.y,
        yaw: Some(p.yaw),
        history: vec![],
    }
}

/// A track's poses as a re-warm / Predict history.
pub fn timed(poses: &[Pose]) -> Vec<api::TimedPose> {
    poses
        .iter()
        .map(tpose::server::answer::timed_pose)
        .collect()
}

pub fn opts(horizon: u32, samples: u32, mode: api::RolloutMode) -> Option<api::PredictionOptions> {
    Some(api::PredictionOptions {
        horizon_steps: Some(horizon),
        samples: Some(samples),
        seed: Some(7),
        mode: mode as i32,
        ..Default::default()
    })
}

pub fn frame(
    stamp: f64,
    poses: Vec<api::Observation>,
    options: Option<api::PredictionOptions>,
) -> api::TrackRequest {
    api::TrackRequest {
        options,
        stamp,
        poses,
        ended_track_ids: vec![],
        frame_id: format!("f{stamp:.1}"),
    }
}

/// One frame per pose of one track `id`, the options on the first frame (the stream's defaults).
pub fn track_frames(
    id: &str,
    poses: &[Pose],
    options: Option<api::PredictionOptions>,
) -> Vec<api::TrackRequest> {
    poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            frame(
                p.t,
                vec![obs(id, p)],
                if i == 0 { options.clone() } else { None },
            )
        })
        .collect()
}

/// Streams `frames` on one stream, each after the answer to the one before (as a planner
/// waits for its predictions: no frame is skipped for a newer one), and returns every answer.
pub async fn stream(
    c: &mut PredictorClient<Channel>,
    frames: Vec<api::TrackRequest>,
) -> Vec<api::TrackResponse> {
    let n = frames.len();
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    let mut frames = frames.into_iter();
    let mut out = Vec::new();
    let Some(first) = frames.next() else {
        return out;
    };
    let _ = tx.send(first).await;
    let resp = c
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap();
    let mut s = resp.into_inner();
    let mut tx = Some(tx);
    while let Some(r) = s.next().await {
        out.push(r.unwrap_or_else(|e| panic!("stream failed: {e}")));
        match (frames.next(), &tx) {
            (Some(f), Some(t)) => {
                let _ = t.send(f).await;
            }
            _ => tx = None,
        }
    }
    assert_eq!(out.len(), n, "one response per frame");
    out
}

/// Streams `frames` on one stream all at once, as a client flushing a backlog does, and
/// returns every answer.
pub async fn burst(
    c: &mut PredictorClient<Channel>,
    frames: Vec<api::TrackRequest>,
) -> Vec<api::TrackResponse> {
    let n = frames.len();
    let resp = c.track(tokio_stream::iter(frames)).await.unwrap();
    let mut s = resp.into_inner();
    let mut out = Vec::new();
    while let Some(r) = s.next().await {
        out.push(r.unwrap_or_else(|e| panic!("stream failed: {e}")));
    }
    assert_eq!(out.len(), n, "one response per frame");
    out
}

/// `frames` as the client of `token` (none: anonymous) through the client library, each after
/// the answer to the one before (one frame in flight); the answers.
pub async fn lockstep_as(
    addr: &str,
    token: Option<&str>,
    frames: &[api::TrackRequest],
) -> Vec<api::TrackResponse> {
    let cfg = tpose_client::ClientConfig {
        token: token.map(String::from),
        ..tpose_client::ClientConfig::new(addr)
    };
    let mut stream = tpose_client::Client::connect(&cfg).await.unwrap().track();
    let mut out = Vec::new();
    for f in frames {
        out.push(stream.call(f.clone()).await.unwrap());
    }
    out
}

pub fn zara1() -> Vec<tpose_core::track::Track> {
    load(
        &super::data_root().join("eth-ucy/zara1/test"),
        None,
        &LoadOptions::default(),
    )
    .unwrap()
    .tracks
}

/// Asserts that a served 12-step mean prediction is the offline evaluator's within 0.1 mm, and
/// returns the offline steps.
pub fn assert_offline_mean(
    served: &api::Prediction,
    offline: &tpose_core::predictor::LstmPredictor,
    hist: &[Pose],
) -> Vec<tpose_core::forecast::StepForecast> {
    use tpose_core::predictor::{PredictOptions, Predictor};
    let po = PredictOptions {
        horizon: 12,
        dt: 0.4,
        samples: 0,
        seed: 0,
        paper_samples: 0,
    };
    let mut f = offline.predict(&[hist], &po).unwrap();
    let steps = f.pop().map(|f| f.steps).unwrap_or_default();
    for (s, o) in served.steps.iter().zip(&steps) {
        assert!(
            (s.x - o.x).abs() < 1e-4 && (s.y - o.y).abs() < 1e-4,
            "served {s:?} offline {o:?}"
        );
    }
    steps
}

/// The first track of at least 12 poses.
pub fn long_track(tracks: &[tpose_core::track::Track]) -> &tpose_core::track::Track {
    tracks
        .iter()
        .find(|t| t.len() >= 12)
        .unwrap_or_else(|| panic!("no track of 12 poses"))
}

/// 12 steps in mean mode from the model named `model`.
pub fn mean_opts_of(model: &str) -> Option<api::PredictionOptions> {
    let mut o = opts(12, 1, api::RolloutMode::Mean);
    if let Some(o) = o.as_mut() {
        o.model = Some(model.into());
    }
    o
}

pub fn prediction(r: &api::TrackResult) -> &api::Prediction {
    match &r.result {
        Some(R::Prediction(p)) => p,
        other => panic!("{}: expected a prediction, got {other:?}", r.track_id),
    }
}

pub fn error_code(r: &api::TrackResult) -> Code {
    match &r.result {
        Some(R::Error(e)) => Code::try_from(e.code).unwrap_or(Code::Unspecified),
        other => panic!("{}: expected an error, got {other:?}", r.track_id),
    }
}

/// Every number of a predicted step (time, pose, covariance, spread, radii).
pub fn step_fields(s: &api::PredictedStep) -> [f64; 10] {
    [
        s.t,
        s.x,
        s.y,
        s.yaw,
        s.cov_xx,
        s.cov_xy,
        s.cov_yy,
        s.yaw_spread,
        s.region_radius_1sigma,
        s.region_radius_2sigma,
    ]
}

/// The largest difference between two predictions' steps over every field
/// ([`step_fields`]); infinite when they have different numbers of steps.
pub fn steps_apart(a: &[api::PredictedStep], b: &[api::PredictedStep]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b)
        .flat_map(|(a, b)| step_fields(a).into_iter().zip(step_fields(b)))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}
