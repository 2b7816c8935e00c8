//! Faults inside inference stay inside one track or frame: a model step that returns NaN, and
//! one that panics, behind a real server on a real port. The step is the shipped default model
//! wrapped so that it fails on chosen batch sizes, the test's way of putting a fault inside.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::sync::Arc;

use tokio_stream::StreamExt;
use tpose::server::registry::{Registry, ServedModel};
use tpose::server::state::AppState;
use tpose_api::{self as api, error::Code, track_result::Result as R};
use tpose_core::model::{BatchState, StepModel, StepOutput, TractModel};
use tpose_core::pose::Pose;

use common::server::*;

/// The default model, but a step of `NAN_ROWS` rows returns NaN and one of `PANIC_ROWS` panics.
struct Faulty(TractModel);

const NAN_ROWS: usize = 11;
const PANIC_ROWS: usize = 13;

impl StepModel for Faulty {
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn layers(&self) -> usize {
        self.0.layers()
    }
    fn hidden(&self) -> usize {
        self.0.hidden()
    }
    fn step(
        &self,
        x: &[f32],
        batch: usize,
        h: &[f32],
        c: &[f32],
    ) -> tpose_core::Result<StepOutput> {
        assert!(
            batch != PANIC_ROWS,
            "injected fault: a panic inside the model step"
        );
        let mut out = self.0.step(x, batch, h, c)?;
        if batch == NAN_ROWS {
            let n = out.h.len();
            out.h = BatchState::from(vec![f32::NAN; n]);
        }
        Ok(out)
    }
    fn step_on(
        &self,
        x: &[f32],
        batch: usize,
        h: &BatchState,
        c: &BatchState,
    ) -> tpose_core::Result<StepOutput> {
        self.step(x, batch, h, c)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_nan_or_a_panic_in_the_step_fails_its_frame_not_the_stream() {
    let path = common::repo_root().join("models/default.onnx");
    let tract = TractModel::load(&path).unwrap();
    let meta = tract.meta.clone();
    let served = ServedModel::custom("default", meta, Arc::new(Faulty(tract)));
    let registry = Registry::from_models(vec![served], "default").unwrap();
    let state = AppState::new(config(), registry).unwrap();
    let server = start_with(state).await;
    let mut c = server.client().await;
    // People 0..n at time t; those from `fresh` on are new and come with one earlier pose, so
    // that every one of them is fed to the model in the same step.
    let at = |t: f64, n: usize, fresh: usize| -> Vec<api::Observation> {
        (0..n)
            .map(|i| {
                let mut o = obs(&format!("p{i}"), &Pose::new(t, 0.5 * t, i as f64, 0.0));
                if i >= fresh {
                    o.track_id = format!("n{t}-{i}");
                    o.history = timed(&[Pose::new(t - 0.4, 0.5 * (t - 0.4), i as f64, 0.0)]);
                }
                o
            })
            .collect()
    };
    let mean = opts(4, 1, api::RolloutMode::Mean);
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    let mut s = c
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    let mut ask = async |f: api::TrackRequest| {
        let _ = tx.send(f).await;
        s.next()
            .await
            .unwrap_or_else(|| panic!("stream ended"))
            .unwrap_or_else(|e| panic!("stream failed: {e}"))
    };
    // Two poses of 5 people: predictions (5 rows a step).
    let _ = ask(frame(0.0, at(0.0, 5, 5), mean.clone())).await;
    let a = ask(frame(0.4, at(0.4, 5, 5), None)).await;
    assert!(
        a.results
            .iter()
            .all(|r| matches!(r.result, Some(R::Prediction(_))))
    );
    // The five and six new people: the step that takes their 11 poses in returns NaN; each of
    // them gets INTERNAL.
    let a = ask(frame(0.8, at(0.8, NAN_ROWS, 5), None)).await;
    for r in &a.results {
        match &r.result {
            Some(R::Error(e)) => {
                assert_eq!(e.code, Code::Internal as i32);
                assert!(e.message.contains("non-finite"), "{}", e.message);
            }
            other => panic!("{}: {other:?}", r.track_id),
        }
    }
    // 13 people: the step panics; the frame is answered INTERNAL, the stream and process go on.
    let a = ask(frame(1.2, at(1.2, PANIC_ROWS, 5), None)).await;
    let e = a.frame_error.unwrap_or_default();
    assert_eq!(e.code, Code::Internal as i32);
    assert!(e.message.contains("panic"), "{}", e.message);
    // The five first tracks kept their state from before the faults: they predict again.
    let a = ask(frame(1.6, at(1.6, 5, 5), None)).await;
    assert!(
        a.results
            .iter()
            .all(|r| matches!(r.result, Some(R::Prediction(_)))),
        "{a:?}"
    );
    // Only those five are held: the failed new tracks were never committed.
    assert_eq!(server.state.metrics.tracks.get(), 5);
    drop(tx);
    server.stop().await;
}
