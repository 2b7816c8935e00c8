//! tpose-testkit: what the integration tests of every tpose crate share — where the repository
//! and the real data are, the tests' Python virtual environment, free ports, child processes
//! that die with the test, and TLS certificates ([`write_certificates`]). Dev-only: no shipped binary links it.
#![forbid(unsafe_code)]

mod certs;

pub use certs::write_certificates;

use std::path::{Path, PathBuf};

/// The repository's root folder (this crate lives in `testkit/` under it).
pub fn repo_root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// `$TPOSE_DATA` or `../shared/data` beside the repository ([`tpose_core::data_root`]);
/// panics with a clear message when the data are missing, because the data-dependent tests
/// must run, never skip.
pub fn data_root() -> PathBuf {
    let root = tpose_core::data_root();
    assert!(
        root.join("eth-ucy").is_dir(),
        "the real data are missing at {} (set TPOSE_DATA)",
        root.display()
    );
    root
}

/// The default data root holds every data set (what a test of each crate asserts, from the
/// folder cargo runs that crate's tests in).
pub fn assert_default_data_root() {
    let cwd = std::env::current_dir().unwrap_or_default();
    let root = tpose_core::default_data_root();
    for set in ["eth-ucy", "atc", "lcas"] {
        assert!(
            root.join(set).is_dir(),
            "the default data root {} (tests run in {}) has no {set}/",
            root.display(),
            cwd.display()
        );
    }
}

/// A file of `tests/fixtures/`.
pub fn fixture(name: &str) -> PathBuf {
    repo_root().join("tests/fixtures").join(name)
}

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
/// `tests/py/venv.sh` when missing (one maker at a time: it takes a lock).
pub fn python_venv() -> String {
    installed("tests/py/venv.sh", "venv")
}

/// The `node_modules` folder of the tests' node packages (`tests/node/`), installed by
/// `tests/node/npm.sh` when missing (one installer at a time).
pub fn node_modules() -> String {
    installed("tests/node/npm.sh", "npm")
}

/// Runs the repo's installer `script` and returns the path it prints.
fn installed(script: &str, what: &str) -> String {
    let out = std::process::Command::new(repo_root().join(script))
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// zara1's test people as a tracker sends them: one frame per time, every person seen then
/// (no yaw: the server takes it from the motion).
pub fn zara1_frames() -> Vec<tpose_api::TrackRequest> {
    use tpose_core::data::{Format, LoadOptions, load};
    let path = data_root().join("eth-ucy/zara1/test/crowds_zara01.txt");
    let ds = load(&path, Some(Format::EthUcy), &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut by_time: std::collections::BTreeMap<i64, Vec<tpose_api::Observation>> =
        Default::default();
    for t in &ds.tracks {
        for p in &t.poses {
            by_time
                .entry((p.t * 1000.0).round() as i64)
                .or_default()
                .push(tpose_api::Observation {
                    track_id: t.id.clone(),
                    x: p.x,
                    y: p.y,
                    ..Default::default()
                });
        }
    }
    by_time
        .into_iter()
        .map(|(ms, poses)| tpose_api::TrackRequest {
            stamp: ms as f64 / 1000.0,
            poses,
            ..Default::default()
        })
        .collect()
}
