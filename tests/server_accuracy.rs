//! Live accuracy against the offline evaluator: zara1's real tracks streamed frame by frame in
//! the mean rollout (the evaluator's single prediction) give realized errors, for the model and
//! for constant velocity from the same histories, that agree with `tpose_core::eval` on the same
//! tracks within [`TOLERANCE`]. They are not the same windows: the server scores every
//! prediction from its first (with the whole history so far), the evaluator 8 → 12 windows.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;

use common::server::{config, frame, obs, opts, start, zara1};
use tokio_stream::StreamExt;
use tpose::server::config::ModelEntry;
use tpose_api as api;
use tpose_core::data::Dataset;
use tpose_core::eval::{EvalOptions, evaluate};
use tpose_core::predictor::{ConstantVelocity, LstmPredictor};

/// Relative difference allowed between the server's mean realized error and the evaluator's
/// ADE at a step. Measured (`models/default-eth-ucy.onnx`, the model this test serves, zara1): live / offline 0.138 / 0.126 m at 1.2 s,
/// 0.294 / 0.272 at 2.0 s, 1.004 / 0.970 at 4.8 s; constant velocity 0.133 / 0.122, 0.291 /
/// 0.269, 0.994 / 0.952 (`cargo test --release --test server_accuracy -- --nocapture`).
const TOLERANCE: f64 = 0.15;
const MODEL: &str = "models/default-eth-ucy.onnx";

/// (sum, count) of a histogram series in the text exposition.
fn series(text: &str, name: &str, horizon: &str) -> (f64, f64) {
    let pick = |suffix: &str| {
        text.lines()
            .filter(|l| l.starts_with(&format!("{name}_{suffix}{{")))
            .filter(|l| l.contains(&format!("horizon=\"{horizon}\"")))
            .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
            .sum::<f64>()
    };
    (pick("sum"), pick("count"))
}

fn inside(text: &str, horizon: &str, region: &str) -> f64 {
    text.lines()
        .filter(|l| l.starts_with("tpose_realized_inside_total{"))
        .filter(|l| l.contains(&format!("horizon=\"{horizon}\"")))
        .filter(|l| l.contains(&format!("region=\"{region}\"")))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realized_errors_agree_with_the_offline_evaluator() {
    let tracks = zara1();
    // One fixed model, whose gap between live and offline scoring was measured (above): the
    // gap depends on how a model does on short histories, which only the server scores.
    let mut cfg = config();
    cfg.models = vec![ModelEntry {
        name: "default".into(),
        path: Some(common::repo_root().join(MODEL)),
    }];
    let server = start(cfg).await;
    let mut c = server.client().await;
    let mut by_time: BTreeMap<i64, Vec<api::Observation>> = BTreeMap::new();
    for t in &tracks {
        for p in &t.poses {
            by_time
                .entry((p.t * 1000.0).round() as i64)
                .or_default()
                .push(obs(&t.id, p));
        }
    }
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    let mut answers = c
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    for (i, (ms, poses)) in by_time.into_iter().enumerate() {
        let o = if i == 0 {
            opts(12, 1, api::RolloutMode::Mean)
        } else {
            None
        };
        tx.send(frame(ms as f64 / 1000.0, poses, o)).await.unwrap();
        let r = answers.next().await;
        let r = r.unwrap_or_else(|| panic!("stream ended")).unwrap();
        assert!(r.frame_error.is_none(), "{:?}", r.frame_error);
    }
    drop(tx);
    let text = server.state.metrics.render();
    server.stop().await;

    let ds = Dataset {
        name: "zara1".into(),
        format: tpose_core::data::Format::EthUcy,
        dt: 0.4,
        absolute_time: false,
        tracks,
        report: Default::default(),
    };
    let eo = EvalOptions {
        samples: 0,
        ..EvalOptions::default()
    };
    let model = LstmPredictor::load(&common::repo_root().join(MODEL)).unwrap();
    let lstm = evaluate(&ds, &model, &eo).unwrap();
    let cv = evaluate(&ds, &ConstantVelocity, &eo).unwrap();
    let mut report = Vec::new();
    for (k, horizon) in [(2, "1.2"), (4, "2.0"), (11, "4.8")] {
        let (sum, n) = series(&text, "tpose_realized_error_m", horizon);
        let (cv_sum, cv_n) = series(&text, "tpose_realized_error_cv_m", horizon);
        assert!(
            n > 1000.0 && cv_n == n,
            "{horizon}: {n} scored, {cv_n} for cv"
        );
        let (live, live_cv) = (sum / n, cv_sum / cv_n);
        let (off, off_cv) = (lstm.metrics.per_step_ade[k], cv.metrics.per_step_ade[k]);
        let (i1, i2) = (
            inside(&text, horizon, "1sigma") / n,
            inside(&text, horizon, "2sigma") / n,
        );
        report.push(format!(
            "{horizon} s: live {live:.3} / cv {live_cv:.3} m ({n} scored), offline {off:.3} / cv {off_cv:.3} m; inside 1σ {i1:.3} 2σ {i2:.3}"
        ));
        assert!(0.0 < i1 && i1 < i2 && i2 <= 1.0, "{report:?}");
        for (a, b) in [(live, off), (live_cv, off_cv)] {
            assert!((a - b).abs() / b <= TOLERANCE, "{report:?}");
        }
    }
    eprintln!("{}", report.join("\n"));
}
