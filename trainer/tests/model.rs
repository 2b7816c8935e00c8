//! The exported model: train/serve parity (burn's step, the plain reference step, tract running
//! the exported file), and refusal of damaged files.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod real;
use real::real_inputs;
use tpose_testkit as common;

use burn::tensor::{Device, Tensor, TensorData};
use tpose_core::data::{Dataset, LoadOptions, load};
use tpose_core::features::{FeatureSpec, PositionMode, Variant};
use tpose_core::model::init_weights;
use tpose_core::model::{
    BatchState, EXACT_BATCHES, LstmWeights, META_VERSION, ModelMeta, SplitStep, StepModel,
    StepOutput, StepPool, TractModel, Unscheduled, ValidationMetrics, WHOLE_PRODUCTS_BELOW,
    onnx_bytes,
};
use tpose_train::TPoseNet;

fn meta(spec: &FeatureSpec, layers: usize, hidden: usize) -> ModelMeta {
    ModelMeta {
        meta_version: META_VERSION,
        dt: 0.4,
        features: spec.clone(),
        layers,
        hidden,
        trained_horizon: 12,
        trained_obs: 8,
        sigma_scale: 1.0,
        regions: None,
        data: "test".into(),
        split: "test".into(),
        data_files: Vec::new(),
        validation: ValidationMetrics::default(),
        training: Default::default(),
    }
}

fn burn_step(
    w: &LstmWeights,
    x: &[f32],
    b: usize,
    h: &[f32],
    c: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let device = Device::flex();
    let net = TPoseNet::from_weights(w, &device);
    let t2 = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [b, w.input_dim]), &device);
    let shape = [w.layers, b, w.hidden];
    let th = Tensor::<3>::from_data(TensorData::new(h.to_vec(), shape), &device);
    let tc = Tensor::<3>::from_data(TensorData::new(c.to_vec(), shape), &device);
    let (p, h, c) = net.step(t2, th, tc);
    let v = |t: TensorData| t.try_to_vec::<f32>().unwrap_or_default();
    (v(p.into_data()), v(h.into_data()), v(c.into_data()))
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// `scene`'s data, a `pose` spec fitted on its tracks, seeded weights of `layers` × `hidden`,
/// and tract running their exported file.
fn fitted_model(
    scene: &str,
    layers: usize,
    hidden: usize,
    seed: u64,
) -> (Dataset, FeatureSpec, LstmWeights, TractModel) {
    let ds = load(
        &common::data_root().join(scene),
        None,
        &LoadOptions::default(),
    )
    .unwrap();
    let spec = FeatureSpec::new(Variant::Pose, PositionMode::Relative, 0).fit(&ds.tracks);
    let w = init_weights(spec.dim(), hidden, layers, seed);
    let tract = TractModel::from_bytes(
        "test",
        &onnx_bytes(&w, &meta(&spec, layers, hidden)).unwrap_or_default(),
    )
    .unwrap();
    (ds, spec, w, tract)
}

/// Asserts that two steps' params, h and c agree within `tol`.
/// One step of `model` on `x` from a zero state: a real, non-zero state to step from.
fn warmed(model: &dyn StepModel, x: &[f32], b: usize) -> StepOutput {
    let zero = vec![0.0; b * model.state_len()];
    model.step(x, b, &zero, &zero).unwrap()
}

fn assert_steps_agree(what: &str, a: &StepOutput, b: (&[f32], &[f32], &[f32]), tol: f32) {
    for (name, x, y) in [
        ("params", &a.params[..], b.0),
        ("h", &a.h, b.1),
        ("c", &a.c, b.2),
    ] {
        let d = max_diff(x, y);
        assert!(d < tol, "{what} {name}: {d}");
    }
}

#[test]
fn trainer_reference_and_tract_agree_on_real_inputs() {
    let (l, hd, b) = (3, 128, 16);
    let (_, spec, w, tract) = fitted_model("eth-ucy/zara1/train", l, hd, 7);
    let x = real_inputs(&spec, b);
    assert_eq!(x.len(), b * spec.dim());
    // Step twice so that the second step starts from a real, non-zero state.
    let zero = vec![0.0; l * b * hd];
    let first = tract.step(&x, b, &zero, &zero).unwrap();
    let (h, c) = (first.h, first.c);
    let t = tract.step(&x, b, &h, &c).unwrap();
    // A rollout's steps read the state the last one wrote as it is: the same step, exactly.
    assert!(
        matches!(h, BatchState::Tensor(_)),
        "tract's state came back copied"
    );
    let passed = tract.step_on(&x, b, &h, &c);
    assert_eq!(passed.as_ref().ok(), Some(&t), "step_on differs from step");
    let r = w.step(&x, b, &h, &c).unwrap();
    let (bp, bh, bc) = burn_step(&w, &x, b, &h, &c);
    assert_steps_agree("tract vs reference", &t, (&r.params, &r.h, &r.c), 1e-4);
    assert_steps_agree("tract vs burn", &t, (&bp, &bh, &bc), 1e-4);
    assert!(
        t.params
            .chunks(7)
            .all(|p| p[2] > 0.0 && p[3] > 0.0 && p[4].abs() < 1.0)
    );
    // Split by rows over threads (3 uneven parts): the same rows, in the same order.
    // Three floating threads and the caller (the cores that pin would be the machine's).
    let pool = StepPool::new(4, false).unwrap();
    let split = SplitStep {
        inner: &tract,
        pool: &pool,
        min_rows: 4,
        max_rows: usize::MAX,
        cores: &Unscheduled { threads: 3 },
    };
    let s = split.step(&x, b, &h, &c).unwrap();
    assert_steps_agree("split vs whole", &s, (&t.params, &t.h, &t.c), 1e-6);
    let s_on = split.step_on(&x, b, &h, &c);
    assert_eq!(
        s_on.as_ref().ok(),
        Some(&s),
        "split step_on differs from step"
    );
    // More parts than threads (none over 3 rows, as a scheduler's turns are): still the same.
    let short = SplitStep {
        max_rows: 3,
        cores: &Unscheduled { threads: 2 },
        ..split
    };
    let p = short.step(&x, b, &h, &c).unwrap();
    assert_steps_agree("short parts vs whole", &p, (&t.params, &t.h, &t.c), 1e-6);
}

#[test]
fn every_plan_agrees_with_the_reference() {
    // Batches up to EXACT_BATCHES run on plans of their own size, the rest on a symbolic one
    // with whole products below WHOLE_PRODUCTS_BELOW rows and on one with cut products from
    // there: each must compute the reference step.
    let (l, hd) = (3, 128);
    let (_, spec, w, tract) = fitted_model("eth-ucy/zara1/train", l, hd, 11);
    let sizes = (1..=EXACT_BATCHES + 2).chain([WHOLE_PRODUCTS_BELOW - 1, WHOLE_PRODUCTS_BELOW]);
    for b in sizes {
        let x = real_inputs(&spec, b);
        let warm = warmed(&w, &x, b);
        let t = tract
            .step(&x, b, &warm.h, &warm.c)
            .unwrap_or_else(|e| panic!("batch {b}: {e}"));
        let r = w.step(&x, b, &warm.h, &warm.c).unwrap();
        let what = format!("batch {b}: tract vs reference");
        assert_steps_agree(&what, &t, (&r.params, &r.h, &r.c), 1e-4);
    }
}

#[test]
fn damaged_model_files_are_refused_clearly() {
    let spec = FeatureSpec::new(Variant::Pose, PositionMode::Relative, 0);
    let w = init_weights(4, 16, 1, 1);
    let good = onnx_bytes(&w, &meta(&spec, 1, 16)).unwrap_or_default();
    assert!(TractModel::from_bytes("good", &good).is_ok());
    let err = |bytes: &[u8]| match TractModel::from_bytes("bad.onnx", bytes) {
        Ok(_) => panic!("a damaged model loaded"),
        Err(e) => e.to_string(),
    };
    let e = err(&good[..good.len() / 2]);
    assert!(
        e.contains("bad.onnx") && e.contains("not a readable ONNX file"),
        "{e}"
    );
    let e = err(b"hello, not a model");
    assert!(e.contains("bad.onnx"), "{e}");
    // A model without the metadata.
    let mut proto =
        <tpose_pb::ModelProto as prost::Message>::decode(good.as_slice()).unwrap_or_default();
    proto.metadata_props.retain(|p| p.key != "tpose.features");
    let e = err(&prost::Message::encode_to_vec(&proto));
    assert!(e.contains("tpose.features") && e.contains("missing"), "{e}");
    proto.metadata_props.clear();
    let e = err(&prost::Message::encode_to_vec(&proto));
    assert!(e.contains("missing"), "{e}");
    // Metadata that lies about the feature count.
    let mut lying = meta(&spec, 1, 16);
    lying.features = FeatureSpec::new(Variant::TPose, PositionMode::Relative, 0);
    let e = err(&onnx_bytes(&w, &lying).unwrap_or_default());
    assert!(e.contains("bad.onnx"), "{e}");
    // Fitted regions travel in the file; broken ones are refused by name.
    let mut fitted = meta(&spec, 1, 16);
    let class = |max_speed, inner: Vec<f64>| RegionClass {
        max_speed,
        windows: 100,
        outer: inner.iter().map(|r| 3.0 * r).collect(),
        inner,
    };
    fitted.regions = Some(RegionCalibration {
        samples: 20,
        windows: 200,
        classes: vec![
            class(Some(0.2), vec![0.2, 0.3]),
            class(None, vec![0.7, 0.9]),
        ],
        smoothed: vec![
            class(Some(0.2), vec![0.25, 0.3]),
            class(None, vec![1.3, 1.4]),
        ],
    });
    let back =
        TractModel::from_bytes("fitted", &onnx_bytes(&w, &fitted).unwrap_or_default()).unwrap();
    assert_eq!(back.meta, fitted);
    let mut broken = fitted.clone();
    broken.regions = Some(RegionCalibration {
        classes: vec![
            class(Some(0.2), vec![0.2, f64::NAN]),
            class(None, vec![0.7]),
        ],
        ..fitted.regions.clone().unwrap_or_else(|| panic!("regions"))
    });
    let e = err(&onnx_bytes(&w, &broken).unwrap_or_default());
    assert!(e.contains("tpose.regions"), "{e}");
    // So are broken classes of smoothed histories (the last one must have no upper speed).
    let mut broken = fitted.clone();
    broken.regions = Some(RegionCalibration {
        smoothed: vec![class(Some(0.2), vec![0.25, 0.3])],
        ..fitted.regions.clone().unwrap_or_else(|| panic!("regions"))
    });
    let e = err(&onnx_bytes(&w, &broken).unwrap_or_default());
    assert!(e.contains("tpose.regions"), "{e}");
    // Rewriting the metadata keeps the graph and its weights byte for byte.
    let dir = std::env::temp_dir().join(format!("tpose-rewrite-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (from, to) = (dir.join("a.onnx"), dir.join("b.onnx"));
    std::fs::write(&from, &good).unwrap();
    tpose_core::model::rewrite_meta(&from, &to, &fitted).unwrap();
    let graph = |p: &std::path::Path| {
        let bytes = std::fs::read(p).unwrap_or_default();
        <tpose_pb::ModelProto as prost::Message>::decode(bytes.as_slice())
            .unwrap_or_default()
            .graph
    };
    assert_eq!(graph(&from), graph(&to));
    assert_eq!(
        TractModel::load(&to).map(|m| m.meta).ok(),
        Some(fitted.clone())
    );
    let _ = std::fs::remove_dir_all(&dir);
    let e = match TractModel::load(std::path::Path::new("/nonexistent/model.onnx")) {
        Ok(_) => panic!("loaded"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("/nonexistent/model.onnx"), "{e}");
}

use tpose_core::region::{RegionCalibration, RegionClass};
use tract_onnx::pb as tpose_pb;

/// Training and serving read the same features the same way: the trainer's whole-sequence
/// forward on a training batch and the serving warm-up (tract, step by step, batched across
/// tracks of different lengths) give the same prediction after every observed pose.
#[test]
fn training_batches_and_serving_warm_up_agree() {
    use tpose_core::rollout::advance;
    let (ds, spec, w, tract) = fitted_model("eth-ucy/hotel/test", 2, 32, 3);
    let seqs: Vec<&[tpose_core::pose::Pose]> = ds
        .tracks
        .iter()
        .filter(|t| t.len() >= 12)
        .take(5)
        .map(|t| &t.poses[..12])
        .collect();
    let t = 10; // 12 poses: features of poses 1..=10, targets up to pose 11
    let device = Device::flex();
    let net = TPoseNet::from_weights(&w, &device);
    let raw = net.forward_seq(tpose_train::batch_inputs(&spec, &seqs, t, &device));
    let raw = raw.into_data().try_to_vec::<f32>().unwrap_or_default();
    for s in [0usize, 4, 9] {
        // Serving: warm on poses 0..=s+1 (the feature of pose s+1 is the last one fed).
        let hist: Vec<&[tpose_core::pose::Pose]> = seqs.iter().map(|q| &q[..s + 2]).collect();
        let warm = advance(&tract, &spec, vec![None; hist.len()], &hist).unwrap();
        for (j, wst) in warm.iter().enumerate() {
            let r = &raw[(s * seqs.len() + j) * 7..][..7];
            let p = &wst.params;
            let d = (r[0] - p[0]).abs()
                + (r[1] - p[1]).abs()
                + (r[2].exp() - p[2]).abs()
                + (r[5] - p[5]).abs();
            assert!(d < 1e-4, "step {s} track {j}: train {r:?} serve {p:?}");
        }
    }
}

/// The exported file in onnxruntime (the pinned PyPI version, installed by `tests/py/venv.sh`)
/// gives what tract gives, on real inputs and a real (non-zero) state.
#[test]
fn onnxruntime_runs_the_exported_file_like_tract() {
    use std::process::Command;
    let ds = load(
        &common::data_root().join("eth-ucy/univ/train"),
        None,
        &LoadOptions::default(),
    )
    .unwrap();
    let spec = FeatureSpec::new(Variant::Pose, PositionMode::Relative, 0).fit(&ds.tracks);
    let (l, hd, b) = (3, 128, 8);
    let w = init_weights(spec.dim(), hd, l, 5);
    // A trained-looking head: the zero-initialised head would make the outputs trivial.
    let mut w = w;
    for (i, v) in w.head_w.iter_mut().enumerate() {
        *v = ((i * 7919) % 1000) as f32 / 1000.0 - 0.5;
    }
    let bytes = onnx_bytes(&w, &meta(&spec, l, hd)).unwrap_or_default();
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.onnx");
    std::fs::write(&model, &bytes).unwrap();
    let tract = TractModel::from_bytes("m", &bytes).unwrap();
    let x = real_inputs(&spec, b);
    let warm = warmed(&tract, &x, b);
    let want = tract.step(&x, b, &warm.h, &warm.c).unwrap();
    let nest2 =
        |v: &[f32], cols: usize| -> Vec<Vec<f32>> { v.chunks(cols).map(<[f32]>::to_vec).collect() };
    let nest3 =
        |v: &[f32]| -> Vec<Vec<Vec<f32>>> { v.chunks(b * hd).map(|s| nest2(s, hd)).collect() };
    let input = serde_json::json!({
        "features": nest2(&x, spec.dim()),
        "h": nest3(&warm.h),
        "c": nest3(&warm.c),
    });
    let inp = dir.path().join("in.json");
    let out = dir.path().join("out.json");
    std::fs::write(&inp, input.to_string()).unwrap();
    let root = common::repo_root();
    let python = common::python_venv();
    let run = Command::new(&python)
        .arg(root.join("tests/py/ort_step.py"))
        .args([&model, &inp, &out])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "onnxruntime: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let got: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&out).unwrap_or_default()).unwrap_or_default();
    assert_eq!(got["onnxruntime"], "1.32.0");
    assert_eq!(got["variant"], "pose");
    let flat = |v: &serde_json::Value| -> Vec<f32> {
        let mut out = Vec::new();
        let mut stack = vec![v];
        while let Some(x) = stack.pop() {
            match x {
                serde_json::Value::Array(a) => stack.extend(a.iter().rev()),
                n => out.push(n.as_f64().unwrap_or(f64::NAN) as f32),
            }
        }
        out
    };
    for (key, ours) in [
        ("params", &want.params[..]),
        ("h_out", &want.h),
        ("c_out", &want.c),
    ] {
        let d = max_diff(&flat(&got[key]), ours);
        assert!(d < 1e-4, "{key}: onnxruntime and tract differ by {d}");
    }
}
