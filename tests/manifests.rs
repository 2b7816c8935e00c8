//! The deployment files no cluster runs here: the Kubernetes manifests, the Envoy config, the
//! compose file and the Dockerfile, parsed and checked against each other and against the
//! server's own configuration loader (probes, ports, security context, drain, hash policy).
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::Value;
use tpose::server::config::ServerConfig;

fn file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Every YAML document of a file, as JSON values.
fn docs(rel: &str) -> Vec<Value> {
    let text = std::fs::read_to_string(file(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
    serde_yaml_ng::Deserializer::from_str(&text)
        .map(|d| Value::deserialize(d).unwrap_or_else(|e| panic!("{rel}: {e}")))
        .collect()
}

fn one(rel: &str, kind: &str) -> Value {
    docs(rel)
        .into_iter()
        .find(|d| d["kind"] == kind)
        .unwrap_or_else(|| panic!("{rel}: no {kind}"))
}

/// The tokens file the Secret ships (no client: a template).
fn secret_tokens() -> String {
    let s = one("deploy/k8s/secret.yaml", "Secret");
    s["stringData"]["tokens.toml"]
        .as_str()
        .unwrap_or_default()
        .to_string()
}

/// The ConfigMap's configuration, loaded by the server's own loader with the Secrets' files
/// (the tokens file `tokens`, a certificate made here) where the pod mounts them; also the
/// paths the configuration names, and the folder of the files.
fn load_configmap(
    tokens: &str,
) -> (
    Result<ServerConfig, String>,
    ServerConfig,
    tempfile::TempDir,
) {
    let cm = one("deploy/k8s/configmap.yaml", "ConfigMap");
    let toml = cm["data"]["tpose.toml"].as_str().unwrap_or_default();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tpose.toml");
    std::fs::write(&path, toml).unwrap();
    tpose_testkit::write_certificates(dir.path(), &[("tls", &["tpose-headless.tpose.svc"])]);
    let pem = |name: &str| std::fs::read_to_string(dir.path().join(name)).unwrap();
    let put = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_string_lossy().to_string()
    };
    let overrides = [
        ("auth.tokens_file".to_string(), put("tokens.toml", tokens)),
        ("tls.cert".to_string(), put("tls.crt", &pem("tls.pem"))),
        ("tls.key".to_string(), put("tls.key", &pem("tls-key.pem"))),
    ];
    // The paths as shipped, read as plain TOML (the loader would open the files).
    let text = config::Config::builder()
        .add_source(config::File::from_str(toml, config::FileFormat::Toml))
        .build()
        .unwrap_or_else(|e| panic!("configmap.yaml: {e}"));
    let get = |k: &str| text.get_string(k).unwrap_or_default();
    let mut named = ServerConfig::default();
    named.auth.tokens_file = get("auth.tokens_file");
    named.tls.cert = get("tls.cert");
    named.tls.key = get("tls.key");
    named.auth.required = text.get_bool("auth.required").unwrap_or(false);
    let loaded = ServerConfig::load(Some(&path), &overrides).map_err(|e| e.to_string());
    (loaded, named, dir)
}

/// A tokens file with one client (the SHA-256 of `robot-7-token`).
const ONE_CLIENT: &str = "[[clients]]\nname = \"robot-7\"\nsha256 = \"3d5d2b91a63cbee284dc500ce6c096e9f87931873919eaf59b5a2ee1ded81148\"\n";

/// The configuration the ConfigMap ships, loaded by the server's own loader.
fn configmap_config() -> ServerConfig {
    load_configmap(ONE_CLIENT)
        .0
        .unwrap_or_else(|e| panic!("configmap.yaml: {e}"))
}

/// The `USER uid` and `EXPOSE` ports of the Dockerfile's final stage.
fn dockerfile() -> (i64, Vec<i64>) {
    let text = std::fs::read_to_string(file("deploy/Dockerfile")).unwrap();
    let last = text.rsplit("\nFROM ").next().unwrap_or_default();
    let word = |key: &str| {
        last.lines()
            .find_map(|l| l.strip_prefix(key))
            .unwrap_or_else(|| panic!("Dockerfile: no {key}"))
            .trim()
            .to_string()
    };
    let uid = word("USER ")
        .split(':')
        .next()
        .and_then(|u| u.parse().ok())
        .unwrap_or(-1);
    let ports = word("EXPOSE ")
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect();
    (uid, ports)
}

#[test]
fn deployment_probes_ports_security_and_drain() {
    let cfg = configmap_config();
    let d = one("deploy/k8s/deployment.yaml", "Deployment");
    let pod = &d["spec"]["template"]["spec"];
    let c = &pod["containers"][0];
    let port = |name: &str| {
        c["ports"]
            .as_array()
            .and_then(|ps| ps.iter().find(|p| p["name"] == name))
            .and_then(|p| p["containerPort"].as_i64())
            .unwrap_or_else(|| panic!("no {name} port"))
    };
    let grpc: u16 = cfg
        .listen
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .unwrap_or(0);
    let metrics: u16 = cfg
        .metrics_listen
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .unwrap_or(0);
    assert_eq!(
        port("grpc"),
        i64::from(grpc),
        "container port = configured listen"
    );
    assert_eq!(port("metrics"), i64::from(metrics));
    assert!(
        cfg.listen.starts_with("0.0.0.0:"),
        "a pod must listen beyond loopback"
    );
    let (uid, exposed) = dockerfile();
    assert_eq!(
        exposed,
        [port("grpc"), port("metrics")],
        "Dockerfile EXPOSE"
    );
    // The gRPC port speaks TLS, which native gRPC probes cannot: /healthz on the metrics port.
    assert!(
        !cfg.tls.cert.is_empty(),
        "the shipped configuration serves TLS"
    );
    for probe in ["startupProbe", "livenessProbe", "readinessProbe"] {
        assert_eq!(c[probe]["httpGet"]["port"], "metrics", "{probe}");
        assert_eq!(c[probe]["httpGet"]["path"], "/healthz", "{probe}");
    }
    // Non-root, the image's user, nothing writable, nothing escalates.
    assert_eq!(pod["securityContext"]["runAsNonRoot"], true);
    assert_eq!(
        pod["securityContext"]["runAsUser"], uid,
        "the Dockerfile's USER"
    );
    let sc = &c["securityContext"];
    assert_eq!(sc["readOnlyRootFilesystem"], true);
    assert_eq!(sc["allowPrivilegeEscalation"], false);
    assert_eq!(sc["capabilities"]["drop"][0], "ALL");
    // Resources: CPU for the inference threads, a memory limit.
    let res = &c["resources"];
    assert_eq!(
        res["requests"]["cpu"]
            .as_str()
            .and_then(|v| v.parse::<usize>().ok()),
        Some(cfg.inference_threads),
        "one CPU per inference thread"
    );
    assert!(res["limits"]["memory"].is_string());
    // SIGTERM: the kubelet waits longer than the server drains.
    let grace = pod["terminationGracePeriodSeconds"].as_f64().unwrap_or(0.0);
    assert!(
        grace > cfg.shutdown_grace_s + 5.0,
        "terminationGracePeriodSeconds {grace} vs shutdown_grace_s {}",
        cfg.shutdown_grace_s
    );
    // The config comes from the ConfigMap, where the server is told to read it.
    let args: Vec<&str> = c["args"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    let mount = c["volumeMounts"][0]["mountPath"]
        .as_str()
        .unwrap_or_default();
    assert_eq!(args, ["--config", &format!("{mount}/tpose.toml")]);
    assert_eq!(pod["volumes"][0]["configMap"]["name"], "tpose-config");
}

#[test]
fn the_shipped_configuration_needs_tokens_and_serves_tls_from_the_secrets() {
    let (empty, shipped, _) = load_configmap(&secret_tokens());
    // The Secret as shipped holds no client: the pod refuses to start, and says why.
    let e = empty.err().unwrap_or_default();
    assert!(e.contains("auth.required"), "{e}");
    assert!(shipped.auth.required);
    let (cfg, _, _files) = load_configmap(ONE_CLIENT);
    let cfg = cfg.unwrap();
    assert!(
        !cfg.auth.tokens().map(|t| t.is_empty()).unwrap_or(true),
        "one client in the Secret turns authentication on"
    );
    // Each file the configuration names lies in a volume mounted from the right Secret.
    let d = one("deploy/k8s/deployment.yaml", "Deployment");
    let pod = &d["spec"]["template"]["spec"];
    let mounts = pod["containers"][0]["volumeMounts"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    let secret_of = |path: &str| -> String {
        let m = mounts
            .iter()
            .filter(|m| {
                m["mountPath"]
                    .as_str()
                    .is_some_and(|p| Path::new(path).parent() == Some(Path::new(p)))
            })
            .find_map(|m| m["name"].as_str())
            .unwrap_or_else(|| panic!("nothing mounted where {path} is"));
        pod["volumes"]
            .as_array()
            .and_then(|v| v.iter().find(|v| v["name"] == m))
            .and_then(|v| v["secret"]["secretName"].as_str())
            .unwrap_or_else(|| panic!("volume {m} is not a Secret"))
            .to_string()
    };
    let tokens = one("deploy/k8s/secret.yaml", "Secret");
    assert_eq!(
        secret_of(&shipped.auth.tokens_file),
        tokens["metadata"]["name"].as_str().unwrap_or_default()
    );
    assert!(shipped.auth.tokens_file.ends_with("/tokens.toml"));
    assert_eq!(secret_of(&shipped.tls.cert), "tpose-tls");
    assert_eq!(secret_of(&shipped.tls.key), "tpose-tls");
    assert!(shipped.tls.cert.ends_with("/tls.crt") && shipped.tls.key.ends_with("/tls.key"));

    // Compose: the same through TPOSE_* variables and compose secrets.
    let c = &docs("deploy/compose.yaml")[0];
    let env = &c["services"]["tpose"]["environment"];
    assert_eq!(env["TPOSE_AUTH__REQUIRED"], "true");
    let names: Vec<&str> = c["services"]["tpose"]["secrets"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    for key in [
        "TPOSE_AUTH__TOKENS_FILE",
        "TPOSE_TLS__CERT",
        "TPOSE_TLS__KEY",
    ] {
        let path = env[key].as_str().unwrap_or_default();
        let name = path.strip_prefix("/run/secrets/").unwrap_or_default();
        assert!(
            names.contains(&name),
            "{key} = {path}: not a secret of the service"
        );
        assert!(c["secrets"][name]["file"].is_string(), "secret {name}");
    }
    let check = c["services"]["tpose"]["healthcheck"]["test"].to_string();
    assert!(
        check.contains("--ca"),
        "the health check must trust the CA: {check}"
    );
}

#[test]
fn services_autoscaler_and_disruption_budget_select_the_deployment() {
    let d = one("deploy/k8s/deployment.yaml", "Deployment");
    let labels = &d["spec"]["template"]["metadata"]["labels"];
    assert_eq!(&d["spec"]["selector"]["matchLabels"], labels);
    let services = docs("deploy/k8s/service.yaml");
    assert_eq!(services.len(), 2);
    for s in &services {
        assert_eq!(&s["spec"]["selector"], labels, "{}", s["metadata"]["name"]);
        assert_eq!(s["spec"]["ports"][0]["targetPort"], "grpc");
    }
    assert!(
        services
            .iter()
            .any(|s| s["spec"]["clusterIP"] == "None" && s["metadata"]["name"] == "tpose-headless"),
        "a headless Service gives the pinning proxy one address per pod"
    );
    let hpa = one("deploy/k8s/hpa.yaml", "HorizontalPodAutoscaler");
    assert_eq!(hpa["spec"]["scaleTargetRef"]["name"], d["metadata"]["name"]);
    assert!(hpa["spec"]["minReplicas"].as_i64() >= Some(2));
    let pdb = one("deploy/k8s/pdb.yaml", "PodDisruptionBudget");
    assert_eq!(&pdb["spec"]["selector"]["matchLabels"], labels);
    assert_eq!(pdb["spec"]["maxUnavailable"], 1);
    for f in [
        "configmap",
        "secret",
        "deployment",
        "service",
        "hpa",
        "pdb",
        "site-loop",
    ] {
        for doc in docs(&format!("deploy/k8s/{f}.yaml")) {
            assert_eq!(doc["metadata"]["namespace"], "tpose", "{f}.yaml");
        }
    }
}

#[test]
fn envoy_hashes_on_the_session_key_to_the_pods() {
    let e = &docs("deploy/envoy/envoy.yaml")[0]["static_resources"];
    let hcm = &e["listeners"][0]["filter_chains"][0]["filters"][0]["typed_config"];
    assert_eq!(hcm["codec_type"], "HTTP2");
    assert_eq!(
        hcm["stream_idle_timeout"], "0s",
        "quiet sessions must not be cut"
    );
    let route = &hcm["route_config"]["virtual_hosts"][0]["routes"][0]["route"];
    assert_eq!(
        route["hash_policy"][0]["header"]["header_name"],
        "x-session-key"
    );
    assert_eq!(route["timeout"], "0s", "a stream has no deadline");
    let cluster = &e["clusters"][0];
    assert_eq!(route["cluster"], cluster["name"]);
    assert_eq!(cluster["lb_policy"], "RING_HASH");
    let opts = &cluster["typed_extension_protocol_options"]["envoy.extensions.upstreams.http.v3.HttpProtocolOptions"];
    assert!(opts["explicit_http_config"]["http2_protocol_options"].is_object());
    let ep = &cluster["load_assignment"]["endpoints"][0]["lb_endpoints"][0]["endpoint"]["address"]
        ["socket_address"];
    assert!(
        ep["address"]
            .as_str()
            .is_some_and(|a| a.starts_with("tpose-headless.")),
        "{ep}"
    );
    assert_eq!(ep["port_value"], 50051);
    assert_eq!(
        cluster["health_checks"][0]["grpc_health_check"]["service_name"],
        "tpose.v1.Predictor"
    );
}

#[test]
fn compose_builds_the_dockerfile_and_mounts_the_prometheus_config() {
    let c = &docs("deploy/compose.yaml")[0]["services"];
    let build = &c["tpose"]["build"];
    let context = file("deploy").join(build["context"].as_str().unwrap_or_default());
    assert!(
        context
            .join(build["dockerfile"].as_str().unwrap_or_default())
            .is_file()
    );
    let vol = c["prometheus"]["volumes"][0].as_str().unwrap_or_default();
    let host = vol.split(':').next().unwrap_or_default();
    assert!(file("deploy").join(host).is_file(), "{vol}");
    let prom = &docs("deploy/prometheus/prometheus.yml")[0];
    assert_eq!(
        prom["scrape_configs"][0]["static_configs"][0]["targets"][0],
        "tpose:9090"
    );
    // Grafana: its provisioning and dashboards folders exist, the data source is the compose
    // file's Prometheus, and the dashboard provider reads where the dashboards are mounted.
    let mounts: Vec<(String, String)> = c["grafana"]["volumes"]
        .as_array()
        .map(|v| {
            v.iter()
                .filter_map(|m| m.as_str())
                .filter_map(|m| {
                    let mut p = m.split(':');
                    Some((p.next()?.to_string(), p.next()?.to_string()))
                })
                .collect()
        })
        .unwrap_or_default();
    assert_eq!(mounts.len(), 2, "{mounts:?}");
    for (host, _) in &mounts {
        assert!(file("deploy").join(host).is_dir(), "{host}");
    }
    let source = &docs("deploy/grafana/provisioning/datasources/prometheus.yaml")[0];
    let port = c["prometheus"]["ports"][0].as_str().unwrap_or_default();
    assert!(port.ends_with(":9090"), "{port}");
    assert_eq!(source["datasources"][0]["url"], "http://prometheus:9090");
    let provider = &docs("deploy/grafana/provisioning/dashboards/tpose.yaml")[0];
    let path = provider["providers"][0]["options"]["path"].as_str();
    assert!(
        mounts.iter().any(|(h, m)| Some(m.as_str()) == path
            && file("deploy").join(h).join("tpose.json").is_file()),
        "{path:?} {mounts:?}"
    );
}

/// A container's volume mounts: (volume name, mount path).
fn mounts(c: &Value) -> Vec<(String, String)> {
    c["volumeMounts"]
        .as_array()
        .map(|v| {
            v.iter()
                .map(|m| {
                    (
                        m["name"].as_str().unwrap_or_default().to_string(),
                        m["mountPath"].as_str().unwrap_or_default().to_string(),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Where `claim` is mounted in a pod spec's container `c`.
fn claim_mount(pod: &Value, c: &Value, claim: &str) -> String {
    let volume = pod["volumes"]
        .as_array()
        .and_then(|vs| {
            vs.iter()
                .find(|v| v["persistentVolumeClaim"]["claimName"] == claim)
        })
        .and_then(|v| v["name"].as_str())
        .unwrap_or_else(|| panic!("no volume of claim {claim}"));
    mounts(c)
        .into_iter()
        .find(|(n, _)| n == volume)
        .map(|(_, p)| p)
        .unwrap_or_else(|| panic!("claim {claim} not mounted"))
}

/// The value after `flag` in an argument list.
fn arg_after<'a>(args: &'a [&'a str], flag: &str) -> &'a str {
    args.iter()
        .position(|a| *a == flag)
        .and_then(|i| args.get(i + 1))
        .copied()
        .unwrap_or_else(|| panic!("no {flag} in {args:?}"))
}

fn strs(v: &Value) -> Vec<&str> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default()
}

#[test]
fn the_site_loop_job_shares_the_servers_volumes_and_paths() {
    let cfg = configmap_config();
    let d = one("deploy/k8s/deployment.yaml", "Deployment");
    let pod = &d["spec"]["template"]["spec"];
    let server = &pod["containers"][0];
    let job = one("deploy/k8s/site-loop.yaml", "CronJob");
    assert_eq!(job["spec"]["concurrencyPolicy"], "Forbid");
    let jpod = &job["spec"]["jobTemplate"]["spec"]["template"]["spec"];
    let adapt = &jpod["containers"][0];
    let claims: Vec<String> = docs("deploy/k8s/site-loop.yaml")
        .iter()
        .filter(|d| d["kind"] == "PersistentVolumeClaim")
        .filter_map(|d| d["metadata"]["name"].as_str().map(String::from))
        .collect();
    for c in ["tpose-models", "tpose-log", "tpose-data"] {
        assert!(claims.iter().any(|n| n == c), "{claims:?}");
    }
    let args = strs(&adapt["args"]);
    assert_eq!(args[0], "adapt");
    // The log the servers write is the one the job reads.
    let log = claim_mount(pod, server, "tpose-log");
    assert_eq!(cfg.log.dir.to_string_lossy(), log);
    assert_eq!(
        arg_after(&args, "--log"),
        claim_mount(jpod, adapt, "tpose-log")
    );
    assert_eq!(claim_mount(jpod, adapt, "tpose-log"), log);
    // The served file, on the models volume at the same place in both.
    let models = claim_mount(pod, server, "tpose-models");
    assert_eq!(claim_mount(jpod, adapt, "tpose-models"), models);
    let served = cfg.models[0].path.clone().unwrap();
    assert!(served.starts_with(&models), "{served:?}");
    assert_eq!(arg_after(&args, "--served"), served.to_string_lossy());
    // What the job passes is what the servers shadow.
    let candidate = cfg.shadow.candidate.clone().unwrap();
    assert_eq!(
        candidate,
        Path::new(arg_after(&args, "--out")).join("passed.onnx")
    );
    assert!(cfg.models_watch_s > 0.0, "the servers poll the served file");
    // The seed writes the served file where the server reads it.
    let seed = &pod["initContainers"][0];
    assert!(
        strs(&seed["command"])
            .last()
            .is_some_and(|c| c.ends_with(&*served.to_string_lossy())),
        "{seed}"
    );
    assert_eq!(mounts(seed)[0].1, models);
    // The data the job rehearses, read-only, where TPOSE_DATA points.
    let data = claim_mount(jpod, adapt, "tpose-data");
    let env = adapt["env"].as_array().unwrap();
    assert!(
        env.iter()
            .any(|e| e["name"] == "TPOSE_DATA" && e["value"] == data.as_str()),
        "{env:?}"
    );
    // The job runs as the image's user, nothing writable but its volumes.
    let text = std::fs::read_to_string(file("deploy/adapt.Dockerfile")).unwrap();
    let user = text
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("USER "))
        .and_then(|u| u.split(':').next())
        .and_then(|u| u.trim().parse::<i64>().ok());
    assert_eq!(jpod["securityContext"]["runAsUser"].as_i64(), user);
    assert_eq!(adapt["securityContext"]["readOnlyRootFilesystem"], true);
    assert!(
        text.contains("COPY models/default.onnx"),
        "the image holds the seed"
    );
}

#[test]
fn compose_runs_the_site_loop_on_the_servers_volumes() {
    let c = &docs("deploy/compose.yaml")[0]["services"];
    let named = |svc: &Value| -> Vec<(String, String)> {
        strs(&svc["volumes"])
            .into_iter()
            .filter_map(|m| {
                let mut p = m.split(':');
                Some((p.next()?.to_string(), p.next()?.to_string()))
            })
            .collect()
    };
    let (server, adapt) = (named(&c["tpose"]), named(&c["tpose-adapt"]));
    for v in ["models", "log"] {
        let at = |m: &[(String, String)]| m.iter().find(|(n, _)| n == v).map(|(_, p)| p.clone());
        assert!(at(&server).is_some(), "{v}");
        assert_eq!(at(&server), at(&adapt), "{v}");
    }
    let args = strs(&c["tpose-adapt"]["command"]);
    let env = &c["tpose"]["environment"];
    assert_eq!(
        env["TPOSE_LOG__DIR"].as_str(),
        Some(arg_after(&args, "--log"))
    );
    let model = strs(&c["tpose"]["command"]);
    assert_eq!(
        arg_after(&model, "--model"),
        format!("default={}", arg_after(&args, "--served"))
    );
    assert_eq!(
        env["TPOSE_SHADOW__CANDIDATE"].as_str().map(PathBuf::from),
        Some(Path::new(arg_after(&args, "--out")).join("passed.onnx"))
    );
    assert!(
        arg_after(&args, "--every-s")
            .parse::<f64>()
            .is_ok_and(|s| s > 0.0)
    );
    let build = &c["tpose-seed"]["build"];
    assert!(
        file("deploy")
            .join(build["context"].as_str().unwrap_or_default())
            .join(build["dockerfile"].as_str().unwrap_or_default())
            .is_file()
    );
}
