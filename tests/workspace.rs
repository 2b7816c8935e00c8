//! The workspace's shape: the server links no trainer, and no crate of ours reaches back up.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use tpose_testkit::repo_root;

/// The packages `cargo tree -e normal -p PACKAGE` lists (names only, each once).
fn normal_deps(package: &str) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(repo_root())
        .args([
            "tree", "-e", "normal", "-p", package, "--prefix", "none", "--format", "{p}",
            "--locked",
        ])
        .output()
        .unwrap_or_else(|e| panic!("cargo tree: {e}"));
    assert!(
        out.status.success(),
        "cargo tree: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut names: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect();
    names.sort();
    names.dedup();
    names
}

#[test]
fn server_builds_without_the_trainer() {
    let server = normal_deps("tpose");
    assert!(server.iter().any(|n| n == "tract-onnx"), "{server:?}");
    for heavy in [
        "burn",
        "plotters",
        "indicatif",
        "tpose-train",
        "tpose-testkit",
    ] {
        assert!(
            !server.iter().any(|n| n == heavy),
            "the server links {heavy}: {server:?}"
        );
    }
}

#[test]
fn the_core_links_no_network_and_the_api_no_model() {
    let core = normal_deps("tpose-core");
    for net in ["tonic", "tokio", "burn", "tpose-api"] {
        assert!(!core.iter().any(|n| n == net), "tpose-core links {net}");
    }
    let api = normal_deps("tpose-api");
    for model in ["tract-onnx", "tpose-core", "burn"] {
        assert!(!api.iter().any(|n| n == model), "tpose-api links {model}");
    }
}

#[test]
fn the_trainer_reads_logs_and_bags_without_a_network_stack_or_a_loader() {
    // The deployment log's messages and the robot bags' types come without the gRPC side.
    let trainer = normal_deps("tpose-train");
    assert!(trainer.iter().any(|n| n == "tpose-ros2"), "{trainer:?}");
    for net in ["tonic", "tokio", "hyper", "config"] {
        assert!(
            !trainer.iter().any(|n| n == net),
            "tpose-train links {net}: {trainer:?}"
        );
    }
}

/// The data's default folder holds from the folder cargo runs this crate's tests in, with no
/// `TPOSE_DATA` (the README's test command as a new user runs it).
#[test]
fn default_data_root_resolves_from_this_crates_folder() {
    tpose_testkit::assert_default_data_root();
}
