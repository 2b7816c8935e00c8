//! Debian's prometheus (and the other packages the deployment tests run), installed on first
//! use, running the shipped `deploy/prometheus/prometheus.yml` against a server.

use std::path::Path;
use std::process::{Command, Stdio};

use super::{Killer, repo_root};

/// Installs nginx / prometheus / ip from Debian when missing (`tests/deploy/need.sh`).
pub fn need(commands: &[&str]) {
    let out = Command::new(repo_root().join("tests/deploy/need.sh"))
        .args(commands)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "installing {commands:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Prometheus on 127.0.0.1:`port` with the shipped configuration, its target rewritten to
/// 127.0.0.1:`metrics_port` and its scrape interval to 1 s; config and storage in `dir`.
pub fn prometheus(dir: &Path, metrics_port: u16, port: u16) -> Killer {
    need(&["prometheus"]);
    let shipped = "deploy/prometheus/prometheus.yml";
    let text = std::fs::read_to_string(repo_root().join(shipped)).unwrap();
    for old in ["tpose:9090", "scrape_interval: 5s"] {
        assert!(text.contains(old), "{shipped} no longer has `{old}`");
    }
    let conf = dir.join("prometheus.yml");
    std::fs::write(
        &conf,
        text.replace("tpose:9090", &format!("127.0.0.1:{metrics_port}"))
            .replace("scrape_interval: 5s", "scrape_interval: 1s"),
    )
    .unwrap();
    let child = Command::new("prometheus")
        .arg(format!("--config.file={}", conf.display()))
        .arg(format!(
            "--storage.tsdb.path={}",
            dir.join("tsdb").display()
        ))
        .arg(format!("--web.listen-address=127.0.0.1:{port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("prometheus: {e}"));
    Killer(child)
}
