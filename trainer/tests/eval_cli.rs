//! The evaluator on the real data, through the real `tpose-train` binary: the constant-velocity
//! ETH/UCY anchor, the JSON contract, and clear failures.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use tpose_testkit as common;

use std::process::Command;

fn tpose_train(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tpose-train"))
        .args(args)
        .env("TPOSE_DATA", common::data_root())
        .output()
        .unwrap_or_else(|e| panic!("cannot run tpose-train: {e}"))
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = tpose_train(args);
    assert!(
        out.status.success(),
        "tpose-train {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("not one JSON object: {e}"))
}

#[test]
fn constant_velocity_on_eth_ucy_matches_the_field() {
    // The table is printed for the record (cargo test -- --nocapture shows it).
    let table = tpose_train(&["eval", "--benchmark", "eth-ucy"]);
    let text = String::from_utf8_lossy(&table.stdout);
    println!("{text}");
    for scene in ["eth", "hotel", "univ", "zara1", "zara2", "average"] {
        assert!(text.contains(scene), "no {scene} row in\n{text}");
    }
    let v = json(&["eval", "--benchmark", "eth-ucy", "--json"]);
    let ade = v["average"]["ade"].as_f64().unwrap_or(f64::NAN);
    let fde = v["average"]["fde"].as_f64().unwrap_or(f64::NAN);
    // An independent re-run of constant velocity on this split reports 0.53 / 1.15 m.
    assert!((ade - 0.53).abs() <= 0.03, "average ADE {ade}");
    assert!((fde - 1.15).abs() <= 0.03, "average FDE {fde}");
    let scenes = v["scenes"].as_array().map_or(0, Vec::len);
    assert_eq!(scenes, 5);
    // Every scene has windows, and the scene average is the mean of the rows.
    let mean: f64 = (0..5)
        .map(|i| v["scenes"][i]["ade"].as_f64().unwrap_or(0.0))
        .sum::<f64>()
        / 5.0;
    assert!((mean - ade).abs() < 1e-12);
    assert!((0..5).all(|i| v["scenes"][i]["windows"].as_u64().unwrap_or(0) > 300));
}

#[test]
fn eval_json_has_the_documented_keys() {
    let data = common::data_root().join("lcas/lcas-train.ndjson");
    let data = data.to_string_lossy();
    let v = json(&[
        "eval", "--data", &data, "--obs", "8", "--pred", "12", "--json",
    ]);
    for key in [
        "dataset",
        "windows",
        "obs",
        "pred",
        "dt",
        "ade",
        "fde",
        "aede_deg",
        "per_step_ade",
        "best_of_k",
        "coverage_1sigma",
        "coverage_2sigma",
    ] {
        assert!(v.get(key).is_some(), "missing key {key} in {v}");
    }
    assert_eq!(v["obs"], 8);
    assert_eq!(v["pred"], 12);
    assert!((v["dt"].as_f64().unwrap_or(0.0) - 0.4).abs() < 1e-12);
    assert_eq!(v["per_step_ade"].as_array().map_or(0, Vec::len), 12);
    // Constant velocity is deterministic and gives no covariance: those keys are null.
    assert!(v["best_of_k"].is_null() && v["coverage_1sigma"].is_null());
    let per_step: Vec<f64> = v["per_step_ade"]
        .as_array()
        .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
        .unwrap_or_default();
    assert!(
        per_step.windows(2).all(|w| w[0] <= w[1]),
        "error grows with the horizon: {per_step:?}"
    );
    let ade = v["ade"].as_f64().unwrap_or(f64::NAN);
    assert!((ade - per_step.iter().sum::<f64>() / 12.0).abs() < 1e-12);

    // ATC at 1 Hz, observe 5 s and predict 10 s: the paper's STRANDS protocol.
    let atc = common::data_root().join("atc/atc-1024-9_train.csv");
    let v = json(&[
        "eval",
        "--data",
        &atc.to_string_lossy(),
        "--obs",
        "5",
        "--pred",
        "10",
        "--json",
    ]);
    assert!((v["dt"].as_f64().unwrap_or(0.0) - 1.0).abs() < 1e-12);
    assert!(v["windows"].as_u64().unwrap_or(0) > 1000);
    assert!(v["aede_deg"].as_f64().is_some());
}

#[test]
fn bad_arguments_fail_clearly() {
    let out = tpose_train(&["eval", "--data", "/nonexistent/file.txt"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/file.txt"), "{err}");
    let out = tpose_train(&["eval", "--data", ".", "--format", "parquet"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown format"));
    let data = common::data_root().join("lcas");
    let out = tpose_train(&["eval", "--data", &data.to_string_lossy(), "--obs", "1"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--obs 1"));
    let out = tpose_train(&[
        "eval",
        "--data",
        &data.to_string_lossy(),
        "--predictor",
        "magic",
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown predictor `magic`"));
    let out = tpose_train(&[
        "eval",
        "--data",
        &data.to_string_lossy(),
        "--predictor",
        "cv0",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("K of cvK must be 1 to 50"));
    let out = tpose_train(&[
        "eval",
        "--data",
        &data.to_string_lossy(),
        "--predictor",
        "cv4@-2",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("R of cvK@R must be a correlation"));
}

/// `eval --data A --data B` scores the windows of both (it once kept only the last flag).
#[test]
fn eval_joins_every_data_flag() {
    let root = common::data_root().join("eth-ucy/eth");
    let (a, b) = (
        root.join("train/biwi_hotel_train.txt"),
        root.join("val/biwi_hotel_val.txt"),
    );
    let windows = |paths: &[&std::path::Path]| {
        let mut args = vec!["eval".to_string()];
        for p in paths {
            args.extend(["--data".to_string(), p.to_string_lossy().into_owned()]);
        }
        args.extend(["--json".to_string()]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        json(&args)["windows"].as_u64().unwrap_or(0)
    };
    let (wa, wb) = (windows(&[&a]), windows(&[&b]));
    assert!(wa > 0 && wb > 0);
    assert_eq!(windows(&[&a, &b]), wa + wb);
}

/// The ADE of `predictor` on every window of `data`, through the real binary.
fn eval_ade(data: &std::path::Path, predictor: &str) -> f64 {
    json(&[
        "eval",
        "--data",
        &data.to_string_lossy(),
        "--predictor",
        predictor,
        "--json",
    ])["ade"]
        .as_f64()
        .unwrap_or(f64::NAN)
}

/// The jitter gate (`cvK@R`) smooths the histories that jitter and leaves clean ones alone: on
/// biwi_hotel's annotations it gains most of what the mean of 4 gains, on crowds_zara02's
/// (where that mean loses) it stays with constant velocity.
#[test]
fn jitter_gate_smooths_only_jittery_histories() {
    let ade = |file: &str, p: &str| eval_ade(&common::data_root().join("eth-ucy").join(file), p);
    let hotel = "eth/train/biwi_hotel_train.txt";
    let (cv, cv4, gated) = (ade(hotel, "cv"), ade(hotel, "cv4"), ade(hotel, "cv4@-0.1"));
    assert!(
        cv4 < 0.85 * cv && gated < 0.9 * cv,
        "hotel: cv {cv}, cv4 {cv4}, gated {gated}"
    );
    let zara = "hotel/train/crowds_zara02_train.txt";
    let (cv, cv4, gated) = (ade(zara, "cv"), ade(zara, "cv4"), ade(zara, "cv4@-0.1"));
    assert!(
        cv4 > 1.1 * cv && gated < 1.01 * cv,
        "zara02: cv {cv}, cv4 {cv4}, gated {gated}"
    );
}

/// `cvK` smooths: on L-CAS's jittery tracker positions the mean of the last 6 displacements
/// beats the last one, on the whole public two thirds.
#[test]
fn mean_velocity_baseline_smooths_jittery_tracks() {
    let data = common::data_root().join("lcas");
    let ade = |p: &str| eval_ade(&data, p);
    let (cv, cv6) = (ade("cv"), ade("cv6"));
    assert!(cv6 < 0.9 * cv, "cv6 {cv6} vs cv {cv}");
}

/// `calibrate` fits a model's 1σ / 2σ regions on validation data and writes them into a copy;
/// scored on those windows the copy's regions hold 39.3 % and 86.5 % of the true positions.
#[test]
fn calibrate_writes_regions_that_hold_their_shares() {
    let root = common::repo_root();
    let model = root.join("models/default.onnx");
    let out = std::env::temp_dir().join(format!("tpose-calibrated-{}.onnx", std::process::id()));
    let data = common::data_root().join("eth-ucy/zara1/val/crowds_zara02_val.txt");
    let (model, out_s, data) = (
        model.to_string_lossy(),
        out.to_string_lossy().into_owned(),
        data.to_string_lossy(),
    );
    let fit = json(&["calibrate", &model, "--data", &data, "--out", &out_s]);
    assert!(fit["windows"].as_u64().unwrap_or(0) > 100, "{fit}");
    let classes = fit["regions"]["classes"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    assert_eq!(classes.len(), 4, "{fit}");
    for c in &classes {
        assert_eq!(c["inner"].as_array().map_or(0, Vec::len), 12, "{fit}");
    }
    let info = json(&["info", &out_s]);
    assert_eq!(info["regions"], fit["regions"]);
    let v = json(&[
        "eval",
        "--data",
        &data,
        "--predictor",
        &out_s,
        "--seed",
        "1",
        "--json",
    ]);
    let all = |k: &str| v[k]["all"].as_f64().unwrap_or(f64::NAN);
    // Other sampling noise than the fit's (other chunks), so within the round's ±5 points (the
    // default's 1σ share moves by about 4 between seeds 0 and 1 on these 1259 windows).
    assert!((all("coverage_1sigma") - 0.393).abs() < 0.05, "{v}");
    assert!((all("coverage_2sigma") - 0.865).abs() < 0.05, "{v}");
    assert!(v["gaussian_coverage_1sigma"]["all"].as_f64().is_some());
    let _ = std::fs::remove_file(&out);
}

/// The paper's single prediction (`--paper-samples N`: at each step the mean of N samples fed
/// back) is noisier than the mean rollout and nears it as N grows (validation windows only).
#[test]
fn paper_single_prediction_nears_the_mean_rollout_with_more_samples() {
    let data = common::data_root().join("eth-ucy/zara1/val/crowds_zara02_val.txt");
    let model = common::repo_root().join("models/eth-ucy/zara1-pose.onnx");
    let model = model.to_string_lossy();
    let ade = |n: usize| {
        json(&[
            "eval",
            "--data",
            &data.to_string_lossy(),
            "--predictor",
            &model,
            "--samples",
            "0",
            "--paper-samples",
            &n.to_string(),
            "--json",
        ])["ade"]
            .as_f64()
            .unwrap_or(f64::NAN)
    };
    let (mean, few, many) = (ade(0), ade(5), ade(100));
    assert!(mean.is_finite() && few.is_finite() && many.is_finite());
    assert!(
        many != mean,
        "100 samples gave exactly the mean rollout: {mean}"
    );
    assert!(
        (many - mean).abs() < (few - mean).abs(),
        "mean rollout {mean}, paper with 5 samples {few}, with 100 {many}"
    );
}
