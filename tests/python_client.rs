//! The Python client package (`clients/python`) as a user gets it: built as a wheel (its stubs
//! generated from `proto/` by the build), installed into a fresh virtual environment with
//! nothing else in it, then its re-warm tests and its documented example run against a real
//! server that is restarted on the same port midway: the example reconnects, and the first
//! answer on the new stream predicts every person at once from the re-warm histories.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{Killer, free_port, wait_serving};

fn server(port: u16) -> Killer {
    let child = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .args([
            "--listen",
            &format!("127.0.0.1:{port}"),
            "--metrics-listen",
            "",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_serving(&format!("127.0.0.1:{port}"));
    Killer(child)
}

fn ok(cmd: &mut Command, what: &str) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        out.status.success(),
        "{what}:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The package's version and the proto package it says it speaks agree (`tpose.v1` ↔ 1.x).
#[test]
fn the_package_is_versioned_with_the_proto() {
    let root = common::repo_root();
    let py = std::fs::read_to_string(root.join("clients/python/pyproject.toml")).unwrap();
    let version = py
        .lines()
        .find_map(|l| l.strip_prefix("version = \""))
        .and_then(|v| v.split('.').next())
        .unwrap();
    let proto = std::fs::read_to_string(root.join("proto/tpose/v1/tpose.proto")).unwrap();
    assert!(
        proto.contains(&format!("package tpose.v{version};")),
        "{version}"
    );
    let init =
        std::fs::read_to_string(root.join("clients/python/src/tpose_client/__init__.py")).unwrap();
    assert!(init.contains(&format!("PROTO_PACKAGE = \"tpose.v{version}\"")));
}

#[test]
fn the_wheel_installs_alone_and_its_example_rides_through_a_server_restart() {
    let root = common::repo_root();
    let dir = tempfile::tempdir().unwrap();
    let wheels = dir.path().join("wheels");
    // The tests' venv has pip; the build runs isolated with the pyproject's own requirements.
    ok(
        Command::new(common::python_venv())
            .args([
                "-m",
                "pip",
                "wheel",
                "--quiet",
                "--disable-pip-version-check",
                "--no-deps",
            ])
            .arg("-w")
            .arg(&wheels)
            .arg(root.join("clients/python")),
        "pip wheel clients/python",
    );
    let wheel = std::fs::read_dir(&wheels)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|e| e == "whl"))
        .expect("no wheel built");
    let venv = dir.path().join("venv");
    ok(
        Command::new("python3").args(["-m", "venv"]).arg(&venv),
        "python3 -m venv",
    );
    let python = venv.join("bin/python");
    ok(
        Command::new(&python)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
            ])
            .arg(&wheel),
        "pip install the wheel",
    );
    // Run from a folder outside the repository: only the installed package is importable.
    let elsewhere = dir.path();
    ok(
        Command::new(&python)
            .current_dir(elsewhere)
            .arg(root.join("clients/python/tests/test_rewarm.py")),
        "the package's re-warm tests",
    );

    let port = free_port();
    let first = server(port);
    let mut example: Child = Command::new(&python)
        .current_dir(elsewhere)
        .arg(root.join("clients/python/examples/planner.py"))
        .args([&format!("http://127.0.0.1:{port}"), "7"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = BufReader::new(example.stdout.take().unwrap()).lines();
    let mut seen: Vec<serde_json::Value> = Vec::new();
    let mut restarted: Option<Killer> = None;
    let mut first = Some(first);
    let t0 = Instant::now();
    for line in lines {
        let line = line.unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"));
        // Once both people have predicted for a while, a new server takes the port.
        let predicted = seen.iter().filter(|v| v["at_4_8_s"].is_array()).count();
        if first.is_some() && predicted >= 20 {
            drop(first.take());
            restarted = Some(server(port));
        }
        seen.push(v);
        assert!(t0.elapsed() < Duration::from_secs(120), "the example hangs");
    }
    let status = example.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut example.stderr.take().unwrap(), &mut err).unwrap();
    let text: Vec<String> = seen.iter().map(|v| v.to_string()).collect();
    assert!(status.success(), "{err}\n{}", text.join("\n"));
    assert!(
        restarted.is_some(),
        "the server was never restarted:\n{}",
        text.join("\n")
    );
    // The first frame answered after the restart: a new stream, both people re-warmed from
    // their histories and predicted at once, none warming up again.
    let after = seen
        .iter()
        .skip_while(|v| v["new_stream"] != true || v["t"].as_f64() < Some(0.5))
        .collect::<Vec<_>>();
    let t_new = after.first().and_then(|v| v["t"].as_f64());
    let first_answer: Vec<&&serde_json::Value> =
        after.iter().filter(|v| v["t"].as_f64() == t_new).collect();
    assert_eq!(first_answer.len(), 2, "{}", text.join("\n"));
    for v in &first_answer {
        assert!(v["at_4_8_s"].is_array(), "{v}");
        assert!(v["history"].as_u64().unwrap_or(0) >= 2, "{v}");
    }
    assert!(
        !after.iter().any(|v| v["error"] == "CODE_WARMING_UP"),
        "a person warmed up again after the reconnect:\n{}",
        text.join("\n")
    );
    assert!(
        seen.iter().any(|v| v["reconnecting"].is_string()),
        "the broken stream was not reported:\n{}",
        text.join("\n")
    );
}
