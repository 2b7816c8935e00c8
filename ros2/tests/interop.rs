//! The bridge against an independent DDS peer: Cyclone DDS from PyPI (`tests/py/ros2_peer.py`)
//! publishes real ETH/UCY tracks as `spencer_tracking_msgs/TrackedPersons` at 2.5 Hz and checks
//! the bridge's `PredictedObjects` and `MarkerArray` against the server's own answers.
//!
//! DDS discovery multicasts, so everything runs inside a network namespace this test makes
//! (`ip netns`; only its loopback, multicast on): server, bridge and peer. It needs root and
//! iproute2 (installed by `tests/deploy/need.sh` when missing). The server is the workspace's `tpose-server` binary beside the bridge's
//! (`cargo test` in the workspace builds it with the root package's tests).
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use tpose_testkit::{Killer, data_root, python_venv, repo_root};

struct Netns(String);

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = Command::new("ip").args(["netns", "del", &self.0]).status();
    }
}

fn run(cmd: &mut Command) -> bool {
    cmd.stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn in_ns(ns: &str, program: &Path) -> Command {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", ns]).arg(program);
    c
}

fn server_bin() -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_tpose-ros2")).with_file_name("tpose-server");
    assert!(
        p.exists(),
        "{} is missing: the workspace's `cargo test --release` builds it (or `cargo build --release --bin tpose-server`)",
        p.display()
    );
    p
}

#[test]
fn a_cyclone_dds_peer_hears_the_bridge_answer_as_the_server_does() {
    let need = Command::new(repo_root().join("tests/deploy/need.sh"))
        .arg("ip")
        .status();
    assert!(
        need.is_ok_and(|s| s.success()),
        "tests/deploy/need.sh ip failed"
    );
    let ns = format!("tpose-ros2-{}", std::process::id());
    assert!(
        run(Command::new("ip").args(["netns", "add", &ns])),
        "`ip netns add` failed: this test needs root and iproute2 (DDS discovery multicasts, so it runs only in a namespace of its own)"
    );
    let _ns = Netns(ns.clone());
    for args in [
        &["link", "set", "lo", "up"][..],
        &["link", "set", "lo", "multicast", "on"],
        &["route", "add", "224.0.0.0/4", "dev", "lo"],
    ] {
        assert!(
            run(in_ns(&ns, Path::new("ip")).args(args)),
            "ip {args:?} in {ns}"
        );
    }

    let server = server_bin();
    let model = repo_root().join("models/default.onnx");
    let dir = tempfile::tempdir().unwrap();
    let server_log = dir.path().join("server.log");
    let slog = std::fs::File::create(&server_log).unwrap();
    let _server = Killer(
        in_ns(&ns, &server)
            .args([
                "--listen",
                "127.0.0.1:50051",
                "--metrics-listen",
                "127.0.0.1:9090",
                // The peer compares the bridge's answers with its own session's: with the
                // online correction on, the anonymous scope they share moves between them.
                "--set",
                "online.enabled=false",
            ])
            .arg("--model")
            .arg(format!("default={}", model.display()))
            .stdout(slog.try_clone().unwrap())
            .stderr(slog)
            .spawn()
            .unwrap(),
    );
    let start = Instant::now();
    while !run(in_ns(&ns, &server).args(["healthcheck", "127.0.0.1:50051"])) {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the server did not start: {}",
            std::fs::read_to_string(&server_log).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    }

    let bridge_log = dir.path().join("bridge.log");
    let log = std::fs::File::create(&bridge_log).unwrap();
    let _bridge = Killer(
        in_ns(&ns, Path::new(env!("CARGO_BIN_EXE_tpose-ros2")))
            .args([
                "--set",
                "server=http://127.0.0.1:50051",
                "--set",
                "robot=interop_robot",
                "--set",
                "input_topic=/tracked_persons",
                "--set",
                "options.mode=mean",
                "--set",
                "cloud_topic=/tpose/people_cloud",
                "--set",
                "cloud_horizon_s=2",
            ])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    );

    let summary = dir.path().join("summary.json");
    let data = data_root().join("eth-ucy/zara1/test/crowds_zara01.txt");
    let out = in_ns(&ns, Path::new(&python_venv()))
        .arg(repo_root().join("tests/py/ros2_peer.py"))
        .arg("127.0.0.1:50051")
        .arg(&data)
        .arg("30")
        .arg(&summary)
        .env(
            "CYCLONEDDS_URI",
            "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces></General></Domain></CycloneDDS>",
        )
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}");
    assert!(
        out.status.success(),
        "peer: {stdout}\n{}\nbridge log:\n{}",
        String::from_utf8_lossy(&out.stderr),
        std::fs::read_to_string(&bridge_log).unwrap_or_default()
    );
    let s: serde_json::Value = serde_json::from_str(stdout.trim().lines().last().unwrap_or("{}"))
        .unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(s["objects_messages"], 30, "{s}");
    assert!(s["clouds_checked"].as_u64().unwrap_or(0) > 20, "{s}");
    // Logs written to a file are plain text, and the bridge's DDS stack does not warn of every
    // datagram over 1500 bytes (an answer with a few people is one).
    let bridge_text = std::fs::read_to_string(&bridge_log).unwrap_or_default();
    let server_text = std::fs::read_to_string(&server_log).unwrap_or_default();
    for (who, text) in [("bridge", &bridge_text), ("server", &server_text)] {
        assert!(
            !text.contains('\u{1b}'),
            "ANSI codes in the {who}'s log file:\n{text}"
        );
    }
    assert!(
        !bridge_text.contains("Message size"),
        "the bridge's log warns of datagram sizes:\n{bridge_text}"
    );
    assert!(s["objects_checked"].as_u64().unwrap_or(0) > 50, "{s}");
}
