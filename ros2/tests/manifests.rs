//! The bridge in the deployment files (no container runs here): the compose sidecar and the
//! robot pod's second container, their `TPOSE_ROS2__*` variables loaded by the bridge's own
//! configuration loader and checked against the server beside them.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::Value;
use tpose_ros2::config::{BridgeConfig, LOADER};
use tpose_testkit::repo_root;

fn file(rel: &str) -> PathBuf {
    repo_root().join(rel)
}

fn docs(rel: &str) -> Vec<Value> {
    let text = std::fs::read_to_string(file(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
    serde_yaml_ng::Deserializer::from_str(&text)
        .map(|d| Value::deserialize(d).unwrap_or_else(|e| panic!("{rel}: {e}")))
        .collect()
}

/// The bridge's configuration from `TPOSE_ROS2__KEY` = value pairs, read by its own loader as
/// the environment.
fn bridge(vars: &[(String, String)]) -> BridgeConfig {
    assert!(
        vars.iter().any(|(k, _)| k.starts_with("TPOSE_ROS2__")),
        "no TPOSE_ROS2__ variable in {vars:?}"
    );
    LOADER
        .load_from(Some(&file("ros2/tests/empty.toml")), vars.to_vec(), &[])
        .unwrap()
}

/// The bridge's binary with `args` and `env`: its exit code and what it said.
fn bridge_binary(args: &[&str], env: &[(&str, &str)]) -> (Option<i32>, String) {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_tpose-ros2"));
    c.args(["--config", "ros2/tests/empty.toml"])
        .args(args)
        .current_dir(repo_root());
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_misspelt_bridge_key_fails_the_start_with_the_nearest_known_key() {
    for (args, env, words) in [
        (
            vec!["--set", "robott=r1"],
            vec![],
            vec!["`robott`", "`robot`", "command line"],
        ),
        (
            vec![],
            vec![("TPOSE_ROS2__INPUT_TOPC", "/t")],
            vec!["TPOSE_ROS2__INPUT_TOPC", "`input_topic`"],
        ),
        (
            vec!["--set", "options.sampels=5"],
            vec![],
            vec!["`options.sampels`", "`options.samples`"],
        ),
        (
            vec!["--set", "reconnect_s=NaN"],
            vec![],
            vec!["reconnect_s"],
        ),
        (
            vec!["--set", "rewarm_poses=0"],
            vec![],
            vec!["rewarm_poses"],
        ),
    ] {
        let (code, err) = bridge_binary(&args, &env);
        assert_eq!(code, Some(2), "{args:?} {env:?}: {err}");
        for w in words {
            assert!(err.contains(w), "{args:?} {env:?}: `{w}` not in {err}");
        }
    }
    // The server's variables beside it are not the bridge's keys (a robot's pod shares them).
    let c: BridgeConfig = LOADER
        .load_from(
            Some(&file("ros2/tests/empty.toml")),
            vec![("TPOSE_LIMITS__MAX_SESSIONS".to_string(), "3".to_string())],
            &[],
        )
        .unwrap();
    assert_eq!(c, BridgeConfig::default());
}

fn port(addr: &str) -> String {
    addr.rsplit(':').next().unwrap_or_default().to_string()
}

#[test]
fn the_compose_sidecar_reaches_the_server_with_tls_and_its_token() {
    let c = &docs("deploy/compose.yaml")[0];
    let side = &c["services"]["tpose-ros2"];
    let build = &side["build"];
    let dockerfile = Path::new("deploy")
        .join(build["context"].as_str().unwrap_or_default())
        .join(build["dockerfile"].as_str().unwrap_or_default());
    let text = std::fs::read_to_string(file(&dockerfile.to_string_lossy()))
        .unwrap_or_else(|e| panic!("{}: {e}", dockerfile.display()));
    assert!(text.contains("-p tpose-ros2 --bin tpose-ros2"), "{text}");
    assert_eq!(side["network_mode"], "host", "DDS needs the host's network");
    let vars: Vec<(String, String)> = side["environment"]
        .as_object()
        .map(|m| {
            m.iter()
                .map(|(k, v)| (k.clone(), v.as_str().unwrap_or_default().to_string()))
                .collect()
        })
        .unwrap_or_default();
    let cfg = bridge(&vars);
    // The server's published port, on the host's loopback.
    let published = c["services"]["tpose"]["ports"][0]
        .as_str()
        .unwrap_or_default();
    assert_eq!(
        cfg.server,
        format!(
            "https://localhost:{}",
            port(published.rsplit_once(':').map_or("", |p| p.0))
        )
    );
    let secrets: Vec<&str> = side["secrets"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    for p in [cfg.tls_ca.clone(), cfg.token_file.clone()] {
        let p = p.unwrap_or_else(|| panic!("the sidecar needs tls_ca and token_file"));
        let name = p
            .strip_prefix("/run/secrets")
            .unwrap_or_else(|_| panic!("{}", p.display()))
            .to_string_lossy()
            .to_string();
        assert!(
            secrets.contains(&name.as_str()),
            "{name} not among {secrets:?}"
        );
        assert!(c["secrets"][&name]["file"].is_string(), "secret {name}");
    }
    assert_eq!(
        side["depends_on"]["tpose"]["condition"], "service_healthy",
        "the bridge waits for a serving server"
    );
}

#[test]
fn the_robot_pod_runs_server_and_bridge_on_the_host_network() {
    let d = docs("deploy/k8s/robot.yaml")
        .into_iter()
        .find(|d| d["kind"] == "Deployment")
        .unwrap_or_else(|| panic!("robot.yaml: no Deployment"));
    assert_eq!(d["spec"]["replicas"], 1, "one bridge per robot");
    assert_eq!(d["spec"]["strategy"]["type"], "Recreate");
    let pod = &d["spec"]["template"]["spec"];
    assert_eq!(pod["hostNetwork"], true);
    let containers = pod["containers"].as_array().cloned().unwrap_or_default();
    let env = |name: &str| -> Vec<(String, String)> {
        let c = containers
            .iter()
            .find(|c| c["name"] == name)
            .unwrap_or_else(|| panic!("no container {name}"));
        c["env"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|e| {
                        Some((
                            e["name"].as_str()?.to_string(),
                            e["value"].as_str()?.to_string(),
                        ))
                    })
                    .collect()
            })
            .unwrap_or_default()
    };
    assert_eq!(containers.len(), 2);
    let server = env("tpose");
    let listen = server
        .iter()
        .find(|(k, _)| k == "TPOSE_LISTEN")
        .map(|(_, v)| v.clone())
        .unwrap_or_default();
    assert!(
        listen.starts_with("127.0.0.1:"),
        "only the pod reaches the gRPC port: {listen}"
    );
    let cfg = bridge(&env("tpose-ros2"));
    assert_eq!(cfg.server, format!("http://{listen}"));
}
