//! Real clients against the real `tpose-server` binary on real ports: the Python grpcio client,
//! the grpcurl smoke script (reflection only), the metrics endpoint, and SIGTERM draining to
//! exit code 0.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;
use std::process::{Command, Stdio};

use common::{Killer, free_port};
use std::time::{Duration, Instant};

#[test]
fn python_grpcurl_metrics_and_sigterm() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let py = common::python_venv();
    let (port, mport) = (free_port(), free_port());
    let addr = format!("127.0.0.1:{port}");
    let server = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .current_dir(root)
        .args([
            "--listen",
            &addr,
            "--metrics-listen",
            &format!("127.0.0.1:{mport}"),
        ])
        .env("TPOSE_LOG_FORMAT", "json")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut server = Killer(server);
    common::wait_serving(&addr);
    let data = common::data_root().join("eth-ucy/hotel/test/biwi_hotel.txt");
    let out = Command::new(&py)
        .arg(root.join("tests/py/client_test.py"))
        .args([&addr, &data.to_string_lossy().to_string()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python client: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // The burst that used to end every stream of a grpcio connection.
    let out = Command::new(&py)
        .arg(root.join("tests/py/burst_test.py"))
        .arg(&addr)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python burst: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let grpcurl = Path::new(&py).with_file_name("grpcurl");
    let out = Command::new(root.join("tests/py/grpcurl_smoke.sh"))
        .args([addr.as_str(), &grpcurl.to_string_lossy()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "grpcurl: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // Metrics: the frames and tracks the clients produced are counted.
    let body = common::http_get(mport, "/metrics");
    assert!(
        body.contains("tpose_active_tracks 0"),
        "streams ended, tracks freed:\n{body}"
    );
    assert!(
        body.contains("tpose_requests_total{code=\"Ok\",rpc=\"Track\"}"),
        "{body}"
    );
    assert!(body.contains("tpose_model_step_seconds_count"), "{body}");
    assert!(body.contains("tpose_serving 1"), "{body}");
    // The same port answers HTTP health probes, and nothing else.
    assert_eq!(
        common::http_status(mport, "/healthz"),
        (200, "SERVING\n".into())
    );
    assert_eq!(common::http_status(mport, "/").0, 404);
    // SIGTERM: drain and exit 0.
    let pid = server.0.id().to_string();
    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    let t0 = Instant::now();
    loop {
        if let Ok(Some(st)) = server.0.try_wait() {
            assert!(st.success(), "exit status {st}");
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(15),
            "no exit after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn bad_configuration_fails_before_binding() {
    let out = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .args(["--listen", "not-an-address"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("listen: `not-an-address`"));
    let out = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .args(["--set", "limits.max_samples=0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("limits.max_samples"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .args(["--model", "x=/nonexistent.onnx"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.onnx"));
}

/// The Rust example runs exactly as its docs say (the binary `cargo run --release --example
/// planner_client -- URL` runs), against a server started from a folder with no model files in
/// it (the default models are built into the binary). The Python package's example is
/// `tests/python_client.rs`'s.
#[test]
fn the_example_runs_as_documented_against_a_server_started_anywhere() {
    let elsewhere = tempfile::tempdir().unwrap();
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let server = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .current_dir(elsewhere.path())
        .args(["--listen", &addr, "--metrics-listen", ""])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _server = Killer(server);
    common::wait_serving(&addr);
    let predictions = |out: &std::process::Output, who: &str| {
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(
            out.status.success(),
            "{who}: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // Two people, a frame every 0.1 s for 8 s, each frame after the last answer: every frame
        // answers both once they have two grid poses (0.4 s apart), from t = 0.8 s.
        let lines = text.lines().filter(|l| l.contains(" at (")).count();
        assert!(lines >= 2 * 32, "{who}: {lines} predictions:\n{text}");
        for who in ["alice", "bob"] {
            assert!(text.contains(&format!("{who} t=")), "{text}");
        }
    };
    // target/<profile>/deps/<this test> → target/<profile>/examples/planner_client
    let exe = std::env::current_exe().unwrap();
    let example = exe
        .parent()
        .and_then(|deps| deps.parent())
        .map(|profile| profile.join("examples/planner_client"))
        .unwrap_or_else(|| panic!("no profile folder above {}", exe.display()));
    let out = Command::new(&example)
        .arg(format!("http://{addr}"))
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", example.display()));
    predictions(&out, "rust example");
}
