//! Properties over generated inputs within the documented ranges (|x|, |y| ≤ 1e4 m here, times
//! increasing): the resampler keeps to the grid and stays finite, the feature pipeline is finite,
//! and a rollout of the shipped default model is finite, for any such input.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use tpose_core::features::FeatureSpec;
use tpose_core::pose::Pose;
use tpose_core::predictor::{LstmPredictor, PredictOptions, Predictor};
use tpose_core::resample::resample;
use tpose_core::track::Observation;
use tpose_testkit::repo_root;

/// The shipped default model, loaded once.
fn default_model() -> &'static LstmPredictor {
    static MODEL: std::sync::OnceLock<LstmPredictor> = std::sync::OnceLock::new();
    MODEL.get_or_init(|| LstmPredictor::load(&repo_root().join("models/default.onnx")).unwrap())
}

/// Observations with increasing times: (gap s, x, y, yaw?) steps from a start.
fn observations() -> impl Strategy<Value = Vec<Observation>> {
    prop::collection::vec(
        (
            0.01f64..2.0,
            -1e4f64..1e4,
            -1e4f64..1e4,
            prop::option::of(-10.0f64..10.0),
        ),
        1..40,
    )
    .prop_map(|steps| {
        let mut t = 1000.0;
        steps
            .into_iter()
            .map(|(dt, x, y, yaw)| {
                t += dt;
                Observation { t, x, y, yaw }
            })
            .collect()
    })
}

/// A walk of 2-30 poses 0.4 s apart with steps of up to ±3 m.
fn walk() -> impl Strategy<Value = Vec<Pose>> {
    (
        -1e4f64..1e4,
        -1e4f64..1e4,
        prop::collection::vec((-3.0f64..3.0, -3.0f64..3.0, -4.0f64..4.0), 2..30),
    )
        .prop_map(|(x0, y0, steps)| {
            let (mut x, mut y) = (x0, y0);
            steps
                .into_iter()
                .enumerate()
                .map(|(i, (dx, dy, yaw))| {
                    x += dx;
                    y += dy;
                    Pose::new(0.4 * i as f64, x, y, yaw)
                })
                .collect()
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn resampling_stays_on_the_grid_finite_and_inside_the_observations(obs in observations()) {
        let dt = 0.4;
        let out = resample(&obs, dt);
        let (t0, t1) = (obs[0].t, obs[obs.len() - 1].t);
        for (k, o) in out.iter().enumerate() {
            prop_assert!(o.t.is_finite() && o.x.is_finite() && o.y.is_finite());
            prop_assert!(o.yaw.is_none_or(f64::is_finite));
            prop_assert!(((o.t / dt) - (o.t / dt).round()).abs() < 1e-6, "off the grid: {}", o.t);
            prop_assert!(o.t >= t0 - 1e-6 && o.t <= t1 + 1e-6);
            if k > 0 {
                prop_assert!(o.t > out[k - 1].t);
            }
            prop_assert!(o.x.abs() <= 1e4 + 1e-6 && o.y.abs() <= 1e4 + 1e-6);
        }
    }

    #[test]
    fn features_of_any_walk_are_finite(poses in walk()) {
        let spec: FeatureSpec = default_model().meta().features.clone();
        for row in spec.encode_history(&poses) {
            prop_assert!(row.iter().all(|v| v.is_finite()), "{row:?}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn a_rollout_of_the_default_model_is_finite(poses in walk(), seed in any::<u64>()) {
        let model = default_model();
        let opts = PredictOptions {
            horizon: 12,
            dt: 0.4,
            samples: 20,
            seed,
            paper_samples: 0,
        };
        let f = model
            .predict(&[&poses], &opts)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        for s in &f[0].steps {
            prop_assert!(s.x.is_finite() && s.y.is_finite(), "{s:?}");
            prop_assert!(s.yaw.is_none_or(f64::is_finite));
            if let Some(g) = &s.position {
                prop_assert!(g.mean.iter().chain(g.cov.iter()).all(|v| v.is_finite()), "{g:?}");
            }
        }
        for k in &f[0].samples {
            prop_assert!(k.iter().all(|p| p.x.is_finite() && p.y.is_finite() && p.yaw.is_finite()));
        }
    }
}
