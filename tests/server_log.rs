//! The deployment log on the real binary: frames a real Python client sent are read back equal
//! by an independent reader (PyPI `mcap` + `mcap-protobuf-support`) after a clean SIGTERM and
//! after a SIGKILL (files without their summary, read to their last flushed chunk), and by the
//! log's own reader.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn run(py: &str, args: &[&str]) {
    let out = Command::new(py)
        .arg(common::repo_root().join("tests/py/log_roundtrip.py"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "log_roundtrip.py {args:?}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Starts the binary with its log in `dir`, sends real frames from Python, stops it with
/// `signal`; returns the sent file's path.
fn serve_and_send(dir: &Path, signal: &str) -> std::path::PathBuf {
    let py = common::python_venv();
    let addr = format!("127.0.0.1:{}", common::free_port());
    let log_dir = dir.join("log");
    let child = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .current_dir(common::repo_root())
        .args(["--listen", &addr, "--metrics-listen", ""])
        .args(["--set", &format!("log.dir={}", log_dir.display())])
        .args(["--set", "log.flush_s=0.2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = common::Killer(child);
    common::wait_serving(&addr);
    let data = common::data_root().join("eth-ucy/hotel/test/biwi_hotel.txt");
    let sent = dir.join("sent.bin");
    run(
        &py,
        &[
            "send",
            &addr,
            &data.to_string_lossy(),
            &sent.to_string_lossy(),
        ],
    );
    // Past a flush: every frame sent is in a finished chunk on disk.
    std::thread::sleep(Duration::from_millis(800));
    let pid = child.0.id().to_string();
    let ok = Command::new("kill").args([signal, &pid]).status();
    assert!(ok.is_ok_and(|s| s.success()));
    let t = Instant::now();
    loop {
        if let Ok(Some(status)) = child.0.try_wait() {
            if signal == "-TERM" {
                assert!(status.success(), "{status}");
            }
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "server did not exit");
        std::thread::sleep(Duration::from_millis(20));
    }
    sent
}

#[test]
fn a_clean_stop_leaves_finished_files_read_back_equal() {
    let dir = tempfile::tempdir().unwrap();
    let sent = serve_and_send(dir.path(), "-TERM");
    let log_dir = dir.path().join("log");
    run(
        &common::python_venv(),
        &["check", &log_dir.to_string_lossy(), &sent.to_string_lossy()],
    );
    let (frames, truncated) = tpose_deploylog::read::read_frames(&log_dir).unwrap();
    assert_eq!((frames.len(), truncated), (40, 0));
}

#[test]
fn a_sigkill_leaves_every_file_readable_to_its_last_flushed_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let sent = serve_and_send(dir.path(), "-KILL");
    let log_dir = dir.path().join("log");
    run(
        &common::python_venv(),
        &[
            "check",
            &log_dir.to_string_lossy(),
            &sent.to_string_lossy(),
            "killed",
        ],
    );
    let (frames, truncated) = tpose_deploylog::read::read_frames(&log_dir).unwrap();
    assert_eq!(frames.len(), 40);
    assert_eq!(truncated, 1, "the killed file has no footer");
}
