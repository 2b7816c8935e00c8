//! Helpers shared by the integration tests: where the real data are, free ports, child
//! processes that die with the test.

#![allow(dead_code)]

pub mod server;

use std::path::PathBuf;

/// `$TPOSE_DATA` or `../shared/data`; panics with a clear message when the data are missing,
/// because the data-dependent tests must run, never skip.
pub fn data_root() -> PathBuf {
    let root = tpose::data_root();
    assert!(
        root.join("eth-ucy").is_dir(),
        "the real data are missing at {} (set TPOSE_DATA)",
        root.display()
    );
    root
}

pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// How far a re-warmed track's mean prediction may stray from the unbroken stream's (m, worst
/// step of 12, worst track), with the server's default ring of 40 grid poses: measured in
/// `tests/server.rs` (max 1.4 mm on zara1), held by failover through nginx (`tests/deploy.rs`).
pub const REWARM_TOLERANCE_M: f64 = 0.05;

/// The body of an HTTP/1.0 GET of `path` on 127.0.0.1:`port`; empty when nothing answers.
pub fn http_get(port: u16, path: &str) -> String {
    http_status(port, path).1
}

/// The status code and body of an HTTP/1.0 GET of `path` on 127.0.0.1:`port` (0 and empty when
/// nothing answers).
pub fn http_status(port: u16, path: &str) -> (u16, String) {
    use std::io::{Read, Write};
    let Ok(mut sock) = std::net::TcpStream::connect(("127.0.0.1", port)) else {
        return (0, String::new());
    };
    let _ = write!(sock, "GET {path} HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n");
    let mut text = String::new();
    let _ = sock.read_to_string(&mut text);
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text.split_once("\r\n\r\n").map(|(_, b)| b.to_string());
    (status, body.unwrap_or_default())
}

/// A port that was free a moment ago (for processes that need a fixed port on their command line).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// A child process killed when the test ends, however it ends.
#[derive(Debug)]
pub struct Killer(pub std::process::Child);

impl Drop for Killer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The Python of the test virtual environment (grpcio, onnxruntime, grpcurl beside it), made by
/// `tests/py/venv.sh` when missing.
pub fn python_venv() -> String {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::process::Command::new(root.join("tests/py/venv.sh"))
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.status.success(),
        "venv: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// Waits until the `tpose-server` at `addr` reports SERVING (its own `healthcheck` subcommand).
pub fn wait_serving(addr: &str) {
    let t0 = std::time::Instant::now();
    loop {
        let ok = std::process::Command::new(env!("CARGO_BIN_EXE_tpose-server"))
            .args(["healthcheck", addr])
            .stderr(std::process::Stdio::null())
            .status();
        if ok.is_ok_and(|s| s.success()) {
            return;
        }
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(30),
            "server at {addr} never became SERVING"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}
