//! Helpers of the server's integration tests: those of every crate (`tpose-testkit`), the
//! re-warm tolerance, and waiting for a `tpose-server` to serve.

#![allow(dead_code)]

pub mod prometheus;
pub mod server;

#[allow(unused_imports)] // each test binary uses its own share
pub use tpose_testkit::{
    Killer, data_root, fixture, free_port, http_get, http_status, python_venv, repo_root,
};

/// How far a re-warmed track's mean prediction may stray from the unbroken stream's (m, worst
/// step of 12, worst track), with the server's default ring of 40 grid poses: measured in
/// `tests/server.rs` (max 1.4 mm on zara1), held by failover through nginx (`tests/deploy.rs`).
pub const REWARM_TOLERANCE_M: f64 = 0.05;

/// Waits up to `secs` for `ok`, looking every 20 ms.
pub async fn eventually(secs: f64, mut ok: impl FnMut() -> bool) -> bool {
    let t0 = std::time::Instant::now();
    while t0.elapsed().as_secs_f64() < secs {
        if ok() {
            return true;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    ok()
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
