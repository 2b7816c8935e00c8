//! Training on a slice of real data: the loss falls, the model beats constant position, and the
//! seed alone decides the weights.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use tpose_testkit as common;

use tpose_core::data::{Dataset, LoadOptions, load};
use tpose_core::eval::{EvalOptions, evaluate};
use tpose_core::features::{PositionMode, Variant};
use tpose_core::predictor::ConstantPosition;
use tpose_core::region::{GAUSSIAN2_1SIGMA, GAUSSIAN2_2SIGMA};
use tpose_train::{
    CALIBRATION_SAMPLES, Checkpoint, TrainConfig, TrainJob, Trained, as_predictor, thin, train,
};

fn slice(path: &str, every: usize) -> Dataset {
    let mut ds = load(
        &common::data_root().join(path),
        None,
        &LoadOptions::default(),
    )
    .unwrap();
    ds.tracks = ds.tracks.into_iter().step_by(every).collect();
    ds
}

fn small(seed: u64) -> TrainConfig {
    TrainConfig {
        variant: Variant::Pose,
        position_mode: PositionMode::Relative,
        layers: 1,
        hidden: 32,
        batch: 64,
        epochs: 3,
        epochs2: 1,
        lr: 0.002,
        lr2: 0.001,
        stride: 5,
        seed,
        patience: 10,
        val_windows: 400,
        ..TrainConfig::default()
    }
}

fn job<'a>(train_ds: &'a Dataset, val: &'a Dataset) -> TrainJob<'a> {
    TrainJob {
        train: train_ds,
        val,
        data_desc: "zara1 fold slice".into(),
        split_desc: "val".into(),
        data_files: Vec::new(),
        checkpoint: None,
        resume: false,
        init: None,
    }
}

fn run(cfg: &TrainConfig, train_ds: &Dataset, val: &Dataset) -> Trained {
    train(cfg, job(train_ds, val), &mut |_| {}).unwrap()
}

/// Constant position's ADE on `val` (what any trained model must beat).
fn constant_position_ade(val: &Dataset) -> f64 {
    let opts = EvalOptions {
        samples: 0,
        ..EvalOptions::default()
    };
    let stat = evaluate(val, &ConstantPosition, &opts).unwrap();
    stat.metrics.ade.unwrap_or(0.0)
}

/// The message a configuration that must not train is refused with.
fn refusal(cfg: &TrainConfig, train_ds: &Dataset, val: &Dataset) -> String {
    train(cfg, job(train_ds, val), &mut |_| {})
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default()
}

#[test]
fn a_short_run_learns_and_the_seed_decides_the_weights() {
    let tr = slice("eth-ucy/zara1/train", 3);
    let val = slice("eth-ucy/zara1/val", 2);
    let a = run(&small(11), &tr, &val);
    // The untrained model is already constant velocity (zero head), so the fall is modest.
    let first = &a.log[0];
    let last = &a.log[a.log.len() - 1];
    assert!(
        last.loss < first.loss - 0.1,
        "loss {} → {}",
        first.loss,
        last.loss
    );
    let model_ade = a.meta.validation.ade;
    let static_ade = constant_position_ade(&val);
    assert!(
        model_ade < static_ade,
        "model {model_ade} vs constant position {static_ade}"
    );
    assert!(a.meta.sigma_scale > 0.0 && a.meta.validation.coverage_2sigma.is_some());

    // The fitted 1σ / 2σ regions travel in the exported file, and the model scored through it
    // on the windows they were fitted on states regions that hold about 39.3 % and 86.5 %, far
    // closer than the plain ellipses do.
    let regions = a
        .meta
        .regions
        .clone()
        .unwrap_or_else(|| panic!("no regions"));
    assert_eq!(regions.classes.len(), 4);
    for c in &regions.classes {
        assert_eq!(c.inner.len(), 12);
        assert!(c.inner.iter().zip(&c.outer).all(|(i, o)| 0.0 < *i && i < o));
    }
    let p = as_predictor(&a.weights, &a.meta).unwrap();
    let r = evaluate(
        &thin(&val, 8, 12, 400),
        &p,
        &EvalOptions {
            samples: CALIBRATION_SAMPLES,
            seed: 1,
            batch: 1024,
            ..EvalOptions::default()
        },
    )
    .unwrap();
    let per_step = |c: &Option<tpose_core::metrics::Coverage>| {
        c.as_ref().map(|c| c.per_step.clone()).unwrap_or_default()
    };
    let n = r.metrics.windows as f64;
    for (want, got) in [
        (GAUSSIAN2_1SIGMA, per_step(&r.metrics.coverage_1sigma)),
        (GAUSSIAN2_2SIGMA, per_step(&r.metrics.coverage_2sigma)),
    ] {
        assert_eq!(got.len(), 12);
        for g in got {
            // Exact (within a window) in every speed class with its own radii; a class with
            // fewer than MIN_CLASS_WINDOWS windows (some, in this 400-window slice) holds the
            // pooled radii, which fit it only roughly.
            assert!((g - want).abs() < 0.06 + 2.0 / n, "{g} vs {want}");
        }
    }
    let all = |c: &Option<tpose_core::metrics::Coverage>| c.as_ref().map_or(f64::NAN, |c| c.all);
    let (fitted, plain) = (
        all(&r.metrics.coverage_1sigma),
        all(&r.metrics.gaussian_coverage_1sigma),
    );
    assert!(
        (fitted - GAUSSIAN2_1SIGMA).abs() < 0.5 * (plain - GAUSSIAN2_1SIGMA).abs(),
        "1σ: regions {fitted}, plain ellipses {plain}"
    );

    let b = run(&small(11), &tr, &val);
    assert_eq!(
        a.weights, b.weights,
        "same seed, same data: identical weights"
    );
    let c = run(
        &TrainConfig {
            epochs: 1,
            epochs2: 0,
            ..small(12)
        },
        &tr,
        &val,
    );
    assert_ne!(a.weights.embed_w[..8], c.weights.embed_w[..8]);
}

#[test]
fn rollout_training_learns_and_heading_mode_trains() {
    let tr = slice("eth-ucy/zara1/train", 3);
    let val = slice("eth-ucy/zara1/val", 2);
    let cfg = TrainConfig {
        rollout_steps: 12,
        rollout_weight: 10.0,
        epochs: 2,
        epochs2: 1,
        ..small(5)
    };
    let a = run(&cfg, &tr, &val);
    let (first, last) = (&a.log[0], &a.log[a.log.len() - 1]);
    assert!(
        last.loss < first.loss,
        "loss {} → {}",
        first.loss,
        last.loss
    );
    assert!(a.meta.validation.ade < constant_position_ade(&val));

    // Heading mode trains teacher-forced; rollout training refuses it by name.
    let heading = TrainConfig {
        position_mode: PositionMode::Heading,
        epochs: 1,
        epochs2: 0,
        ..small(5)
    };
    let h = run(&heading, &tr, &val);
    assert!(h.meta.validation.ade.is_finite() && h.meta.features.min_history() == 3);
    let err = refusal(
        &TrainConfig {
            rollout_steps: 12,
            ..heading
        },
        &tr,
        &val,
    );
    assert!(err.contains("relative"), "{err}");
}

#[test]
fn weight_averaging_exports_the_average_and_leaves_training_alone() {
    let tr = slice("eth-ucy/zara1/train", 3);
    let val = slice("eth-ucy/zara1/val", 2);
    let cfg = TrainConfig {
        epochs: 1,
        epochs2: 0,
        ..small(7)
    };
    let dir = tempfile::tempdir().unwrap();
    let ck_path = dir.path().join("avg.ckpt.json");
    let averaged_cfg = TrainConfig {
        weight_average: 0.9,
        ..cfg.clone()
    };
    let averaged = train(
        &averaged_cfg,
        TrainJob {
            checkpoint: Some(ck_path.clone()),
            ..job(&tr, &val)
        },
        &mut |_| {},
    )
    .unwrap();
    let ck = Checkpoint::load(&ck_path).unwrap();
    let avg = ck
        .average
        .unwrap_or_else(|| panic!("no average in the checkpoint"));
    // One epoch: the best is its average, which is what the run returns (and exports) …
    assert_eq!(&averaged.weights, avg.weights(&ck.weights));
    assert_ne!(
        averaged.weights, ck.weights,
        "the average is not the last batch's weights"
    );
    // … and what was validated: its ADE through the serving path is the logged one.
    let p = as_predictor(&averaged.weights, &averaged.meta).unwrap();
    let r = evaluate(
        &thin(&val, 8, 12, cfg.val_windows),
        &p,
        &EvalOptions {
            samples: 0,
            ..EvalOptions::default()
        },
    )
    .unwrap();
    let ade = r.metrics.ade.unwrap_or(f64::NAN);
    assert!(
        (ade - averaged.log[0].val_ade).abs() < 1e-6,
        "{ade} vs {}",
        averaged.log[0].val_ade
    );
    // Averaging only watches: the trained weights are those of the same run without it.
    let plain = run(&cfg, &tr, &val);
    assert_eq!(plain.weights, ck.weights);

    let err = refusal(
        &TrainConfig {
            weight_average: 1.0,
            ..cfg
        },
        &tr,
        &val,
    );
    assert!(err.contains("--weight-average"), "{err}");
}

/// The data's default folder holds from the folder cargo runs this crate's tests in, with no
/// `TPOSE_DATA` (the README's test command as a new user runs it).
#[test]
fn default_data_root_resolves_from_this_crates_folder() {
    tpose_testkit::assert_default_data_root();
}
