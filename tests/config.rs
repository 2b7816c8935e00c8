//! The configuration refuses what it does not understand: a misspelt key fails the start with
//! the key and the nearest known one (file, environment, flags), and no value of any key can
//! panic or silently break the server: each extreme value either exits 2 naming the key or
//! gives a server that answers a Track frame and a Predict.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::process::{Command, Output};
use std::time::Duration;

use common::server::{frame, obs, start, timed};
use tokio_stream::StreamExt;
use tpose::server::config::{LOADER, ServerConfig};
use tpose_api as api;
use tpose_core::pose::Pose;

fn server(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tpose-server"));
    c.args(["--listen", "127.0.0.1:0", "--metrics-listen", ""])
        .args(args)
        .env_remove("RUST_LOG");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

/// Exit 2, and stderr names every one of `words`.
fn refused(out: &Output, words: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for w in words {
        assert!(err.contains(w), "`{w}` not in: {err}");
    }
}

#[test]
fn misspelt_keys_fail_the_start_with_the_nearest_known_key() {
    let dir = tempfile::tempdir().unwrap();
    let file = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let f = file("a.toml", "[limts]\nmax_sessions = 3\n");
    refused(
        &server(&["--config", &f], &[]),
        &["`limts`", "`limits`", "a.toml"],
    );
    let f = file("b.toml", "sesion_idle_s = 5\n");
    refused(
        &server(&["--config", &f], &[]),
        &["`sesion_idle_s`", "`session_idle_s`"],
    );
    // A typo in [auth] must never start a server with no authentication.
    let f = file("c.toml", "[auth]\nrequird = true\n");
    refused(
        &server(&["--config", &f], &[]),
        &["`auth.requird`", "`auth.required`"],
    );
    let sha = tpose::server::auth::sha256_hex("t");
    let f = file(
        "d.toml",
        &format!("[[auth.client]]\nname = \"robot\"\nsha256 = \"{sha}\"\n"),
    );
    refused(
        &server(&["--config", &f], &[]),
        &["`auth.client`", "`auth.clients`"],
    );
    let f = file(
        "e.toml",
        "[[auth.clients]]\nname = \"robot\"\nsha = \"x\"\n",
    );
    refused(&server(&["--config", &f], &[]), &["sha"]);
    refused(
        &server(&[], &[("TPOSE_LIMTS__MAX_SESSIONS", "3")]),
        &["TPOSE_LIMTS__MAX_SESSIONS", "`limits`"],
    );
    refused(
        &server(&[], &[("TPOSE_SESION_IDLE_S", "3")]),
        &["TPOSE_SESION_IDLE_S", "`session_idle_s`"],
    );
    refused(
        &server(&["--set", "limts.max_sessions=3"], &[]),
        &["command line", "`limits`"],
    );
    refused(
        &server(&["--set", "limits.max_sesions=3"], &[]),
        &["`limits.max_sessions`"],
    );
    // A tokens file is a configuration file too.
    let t = file(
        "tokens.toml",
        "[[clients]]\nname = \"a\"\nsha256 = \"b\"\nextra = 1\n",
    );
    refused(
        &server(&["--set", &format!("auth.tokens_file={t}")], &[]),
        &["extra"],
    );
}

/// Every leaf key of the configuration, dotted, from the defaults themselves (so a key added
/// later is covered), and a named client's quota.
fn every_key() -> Vec<String> {
    let known = tpose_config::loader::known_keys(&ServerConfig::default());
    let mut out: Vec<String> = known
        .iter()
        .filter(|k| !known.iter().any(|o| o.starts_with(&format!("{k}."))))
        .cloned()
        .collect();
    for k in [
        "sessions",
        "tracks",
        "frames_per_s",
        "rows_per_s",
        "frames_in_flight",
    ] {
        out.push(format!("quotas.clients.robot.{k}"));
    }
    out
}

/// Zero, negatives, NaN, ∞, huge, tiny, past the integer types, wrong types, empty.
const EXTREMES: &[&str] = &[
    "0",
    "-1",
    "NaN",
    "inf",
    "-inf",
    "1e300",
    "1e-300",
    "0.0001",
    "4294967296",
    "18446744073709551616",
    "x",
    "true",
    "",
];

/// A refusal that is an answer: the configured quota or limit, named (a quota of 1 frame/s
/// refuses the test's second frame, as it should).
fn names_a_limit(e: &tonic::Status, what: &str) {
    let m = e.message();
    assert!(
        e.code() == tonic::Code::ResourceExhausted && (m.contains("quota") || m.contains("limit")),
        "{what}: failed with {e}"
    );
}

/// A server over `cfg` answers a Track frame (two poses of one track, the second predicted)
/// and a Predict, within a bound.
async fn answers(cfg: ServerConfig, what: &str) {
    let s = start(cfg).await;
    let mut c = s.client().await;
    let poses = [
        Pose::new(0.0, 0.0, 0.0, 0.0),
        Pose::new(0.4, 0.5, 0.0, 0.0),
        Pose::new(0.8, 1.0, 0.0, 0.0),
    ];
    let frames: Vec<_> = poses
        .iter()
        .map(|p| frame(p.t, vec![obs("w", p)], None))
        .collect();
    let track = async {
        let mut answers = Vec::new();
        let mut s = c
            .clone()
            .track(tokio_stream::iter(frames))
            .await?
            .into_inner();
        while let Some(r) = s.next().await {
            answers.push(r?);
        }
        Ok::<_, tonic::Status>(answers)
    };
    let got = tokio::time::timeout(Duration::from_secs(20), track).await;
    let got = got.unwrap_or_else(|_| panic!("{what}: no Track answer in 20 s"));
    match got {
        Ok(got) => assert_eq!(got.len(), poses.len(), "{what}: one answer per frame"),
        Err(e) => names_a_limit(&e, what),
    }
    let predict = c.predict(api::PredictRequest {
        track_id: "w".into(),
        history: timed(&poses),
        options: None,
    });
    let p = tokio::time::timeout(Duration::from_secs(20), predict).await;
    let p = p.unwrap_or_else(|_| panic!("{what}: no Predict answer in 20 s"));
    match p {
        Ok(p) => {
            let steps = p.get_ref().prediction.as_ref().map_or(0, |p| p.steps.len());
            assert!(steps > 0, "{what}: an empty prediction");
        }
        Err(e) => names_a_limit(&e, what),
    }
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_value_of_any_key_panics_or_breaks_the_server() {
    let dir = tempfile::tempdir().unwrap();
    let keys = every_key();
    assert!(keys.len() > 50, "{keys:?}");
    let (mut exits, mut serves) = (0, 0);
    for key in &keys {
        for &raw in EXTREMES {
            // Paths go into a folder of the test's own, not the repository.
            let value =
                if ["log.dir", "online.state_file"].contains(&key.as_str()) && !raw.is_empty() {
                    dir.path().join(raw).display().to_string()
                } else {
                    raw.to_string()
                };
            let what = format!("{key}={value:?}");
            let mut flags = vec![
                ("listen".to_string(), "127.0.0.1:0".to_string()),
                ("metrics_listen".to_string(), String::new()),
            ];
            flags.retain(|(k, _)| k != key);
            flags.push((key.clone(), value.clone()));
            let no_env: [(String, String); 0] = [];
            match LOADER.load_from::<ServerConfig>(None, no_env, &flags) {
                Err(e) => {
                    let m = e.to_string();
                    let top = key.split('.').next().unwrap_or(key);
                    assert!(m.contains(top), "{what}: the error names no key: {m}");
                    // The binary says the same and exits 2.
                    let out = server(&["--set", &format!("{key}={value}")], &[]);
                    refused(&out, &[top]);
                    exits += 1;
                }
                Ok(cfg) => {
                    answers(cfg, &what).await;
                    serves += 1;
                }
            }
        }
    }
    println!(
        "{} keys × {} values: {exits} refused, {serves} served",
        keys.len(),
        EXTREMES.len()
    );
    assert!(exits > 0 && serves > 0);
}

/// Whether transparent huge pages may back the memory of process `pid` (None: a kernel whose
/// /proc does not say).
fn huge_pages_allowed(pid: u32) -> Option<bool> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("THP_enabled:"))?;
    Some(line.split_whitespace().nth(1)? == "1")
}

#[test]
fn the_binary_keeps_huge_pages_off_unless_asked() {
    for (set, want) in [(None, false), (Some("huge_pages=true"), true)] {
        let addr = format!("127.0.0.1:{}", common::free_port());
        let mut c = Command::new(env!("CARGO_BIN_EXE_tpose-server"));
        c.args(["--listen", &addr, "--metrics-listen", ""])
            .stderr(std::process::Stdio::null());
        if let Some(s) = set {
            c.args(["--set", s]);
        }
        let child = common::Killer(c.spawn().unwrap());
        common::wait_serving(&addr);
        let thp = std::path::Path::new("/sys/kernel/mm/transparent_hugepage").exists();
        match huge_pages_allowed(child.0.id()) {
            Some(got) if thp => assert_eq!(got, want, "{set:?}"),
            // A kernel built without them reports 0 whatever the process asks.
            Some(got) => assert!(!got),
            None => eprintln!("this kernel's /proc does not report THP_enabled: not checked"),
        }
    }
}
