//! What the shipped models record of their data: paths relative to the data root and digests
//! that match the real files; and `tpose-train relabel` rewrites that record keeping the graph
//! and weights, so the step's outputs stay bit for bit.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::Command;

use tpose_core::model::{StepModel, TractModel, rewrite_meta};
mod real;
use tpose_testkit as common;
use tpose_train::provenance::sha256_file;

fn shipped_models() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for dir in ["models", "models/eth-ucy"] {
        for e in std::fs::read_dir(common::repo_root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "onnx") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn shipped_models_name_their_data_relative_to_the_data_root_with_true_digests() {
    let root = common::data_root();
    let models = shipped_models();
    assert!(models.len() >= 18, "{models:?}");
    for path in models {
        let meta = TractModel::load(&path).unwrap().meta;
        for text in [&meta.data, &meta.split] {
            assert!(
                !text.split(' ').any(|w| w.starts_with('/')),
                "{}: an absolute path in `{text}`",
                path.display()
            );
        }
        assert!(!meta.data_files.is_empty(), "{}", path.display());
        for f in &meta.data_files {
            let real = root.join(&f.path);
            assert_eq!(
                sha256_file(&real).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
                f.sha256,
                "{}: {}",
                path.display(),
                f.path
            );
        }
    }
}

fn outputs(model: &TractModel, batch: usize) -> Vec<Vec<f32>> {
    let x = real::real_inputs(&model.meta.features, batch);
    let zeros = vec![0.0f32; model.layers() * batch * model.hidden()];
    let first = model.step(&x, batch, &zeros, &zeros).unwrap();
    // A second step from the state the first wrote.
    let second = model.step(&x, batch, &first.h, &first.c).unwrap();
    vec![
        first.params,
        first.h.to_vec(),
        second.params,
        second.c.to_vec(),
    ]
}

#[test]
fn relabel_rewrites_another_machines_paths_and_keeps_the_step_bit_for_bit() {
    let shipped = common::repo_root().join("models/default.onnx");
    let original = TractModel::load(&shipped).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("default.onnx");
    // As a model trained elsewhere recorded its data before: absolute paths, no digests.
    let mut meta = original.meta.clone();
    meta.data = "/another/machine/data/eth-ucy/zara1/train".into();
    meta.split = "validation: /another/machine/data/eth-ucy/zara1/val".into();
    meta.data_files.clear();
    rewrite_meta(&shipped, &copy, &meta).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tpose-train"))
        .env("TPOSE_DATA", common::data_root())
        .arg("relabel")
        .arg(&copy)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let relabelled = TractModel::load(&copy).unwrap();
    assert_eq!(relabelled.meta.data, "eth-ucy/zara1/train");
    assert_eq!(relabelled.meta.split, "validation: eth-ucy/zara1/val");
    let files: Vec<&str> = relabelled
        .meta
        .data_files
        .iter()
        .map(|f| f.path.as_str())
        .collect();
    assert!(
        files.iter().any(|f| f.starts_with("eth-ucy/zara1/train/"))
            && files.iter().any(|f| f.starts_with("eth-ucy/zara1/val/")),
        "{files:?}"
    );
    // Everything but the data record is as it was, and the step is bit for bit the same.
    let mut expect = original.meta.clone();
    expect.data = relabelled.meta.data.clone();
    expect.split = relabelled.meta.split.clone();
    expect.data_files = relabelled.meta.data_files.clone();
    assert_eq!(relabelled.meta, expect);
    for batch in [1, 20, 300] {
        assert_eq!(
            outputs(&original, batch),
            outputs(&relabelled, batch),
            "batch {batch}"
        );
    }
}
