//! Model-step benchmark (not a test): the exported step model in tract on one thread, at batch 1,
//! 20, 256 and 1024, as a rollout of the server calls it after its first step
//! (`TractModel::step_on`: the features copied in, the recurrent state the tensors a step wrote,
//! the params copied out). `TPOSE_STEP_STATE=passed,copied` times that beside `step` (the state
//! copied in from plain values and out again, as the first step and the warm-up do).
//! `cargo bench --bench step [-- MODEL.onnx…]` prints JSON lines, one per model and batch, and one
//! with this CPU's fp32 peak; `benches/run.sh` puts them beside onnxruntime's.
//! `TPOSE_STEP_BATCHES=183,…` times those batch sizes instead, `TPOSE_STEP_SECONDS` for at least
//! that long each (default 0.5). `TPOSE_STEP_PLANS=by-size,whole,cut-wide,tract` times the
//! server's plans (`by-size`, the default) beside one kind of plan for every batch
//! (`src/model/plans.rs`), taking turns `TPOSE_STEP_ROUNDS` times (default 1) at each batch.
//! `TPOSE_STEP_PROFILE=1` prints instead each node's median time over 200 steps of the server's
//! plan (`TractModel::profile`), one JSON line per node, for `benches/peer/ort_profile.py` to be
//! set beside. `TPOSE_STEP_PAIRED="python benches/peer/ort_bench.py --serve"` times tract and
//! onnxruntime (that command, a child process) taking turns in blocks of
//! `TPOSE_STEP_BLOCK_SECONDS` (default 0.05), `TPOSE_STEP_PAIRS` pairs (default 30) per model
//! and batch, one JSON line per pair ([`paired`]).
//!
//! The peak of one core: FMA pipes × fp32 lanes per pipe × 2 FLOP × clock. Lanes come from
//! `/proc/cpuinfo` (`avx512f` → 16 lanes, else `avx2`+`fma` → 8); AMD's Zen 4 (family 25) runs
//! AVX-512 as two 256-bit halves, so it counts 8. FMA pipes are not reported by the machine: 2 on
//! every x86-64 core with FMA since Haswell and Zen 2. The clock: `cpu MHz` is the nominal one,
//! and a VM's cores run faster under load (boost), so the clock is also measured: a chain of
//! dependent 64-bit integer multiplications takes 3 cycles each on every x86-64 core since
//! Nehalem and Zen 1 (floating-point latencies differ: Golden Cove adds in 2 cycles, where an
//! earlier chain of additions read its clock twice too high); the peak uses the larger clock.

use std::time::Instant;
use tpose_core::model::kernels::{cpuinfo, is_zen4};

use tpose_core::model::{PlanChoice, StepModel, TractModel};

mod paired;
use paired::paired;

/// The clock a busy core runs at (MHz), from a chain of dependent integer multiplications.
fn measured_mhz() -> f64 {
    let n = 300_000_000u64;
    let mut x = std::hint::black_box(1u64);
    let t = Instant::now();
    for _ in 0..n {
        // The factor goes through black_box each time so that the compiler cannot fold the
        // chain into fewer multiplications; its load does not depend on x.
        x = x.wrapping_mul(std::hint::black_box(0x9E37_79B9_7F4A_7C15));
    }
    let secs = t.elapsed().as_secs_f64();
    std::hint::black_box(x);
    n as f64 * 3.0 / secs / 1e6
}

fn peak_json(tract_cpu_isa: &str) -> String {
    let flags = cpuinfo("flags").unwrap_or_default();
    let has = |f: &str| flags.split_whitespace().any(|x| x == f);
    let family: u32 = cpuinfo("cpu family")
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let model: u32 = cpuinfo("model").and_then(|v| v.parse().ok()).unwrap_or(0);
    let lanes = if has("avx512f") && !is_zen4() {
        16
    } else if has("avx2") && has("fma") {
        8
    } else {
        4
    };
    let nominal: f64 = cpuinfo("cpu MHz")
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    let measured = measured_mhz();
    let mhz = nominal.max(measured);
    let fma_pipes = 2;
    let per_core = fma_pipes as f64 * lanes as f64 * 2.0 * mhz / 1e3;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!(
        "{{\"peak\":true,\"cpu\":{:?},\"family\":{family},\"model\":{model},\"mhz\":{mhz:.0},\"nominal_mhz\":{nominal},\"measured_mhz\":{measured:.0},\"lanes\":{lanes},\"fma_pipes\":{fma_pipes},\"cores\":{cores},\"gflops_per_core\":{per_core:.1},\"tract_cpu_isa\":{tract_cpu_isa:?}}}",
        cpuinfo("model name").unwrap_or_default()
    )
}

/// The median time of a step at batch `b` (µs), over at least `min_calls` calls and `seconds`,
/// and the number of calls: `m.step_on` from a state a step wrote when `passed`, else `m.step`.
pub(crate) fn time_step(
    m: &TractModel,
    b: usize,
    seconds: f64,
    min_calls: usize,
    passed: bool,
) -> (f64, usize) {
    let (f, l, h) = (m.input_dim(), m.layers(), m.hidden());
    let x: Vec<f32> = (0..b * f).map(|i| ((i % 7) as f32 - 3.0) * 0.3).collect();
    let st: Vec<f32> = (0..l * b * h)
        .map(|i| ((i % 11) as f32 - 5.0) * 0.05)
        .collect();
    let Ok(written) = m.step(&x, b, &st, &st) else {
        return (f64::NAN, 0);
    };
    let call = || {
        if passed {
            m.step_on(&x, b, &written.h, &written.c)
        } else {
            m.step(&x, b, &st, &st)
        }
    };
    for _ in 0..5 {
        let _ = call();
    }
    let mut t = Vec::new();
    let t0 = Instant::now();
    while t.len() < min_calls || t0.elapsed().as_secs_f64() < seconds {
        let s = Instant::now();
        let _ = std::hint::black_box(call());
        t.push(s.elapsed().as_secs_f64() * 1e6);
    }
    let calls = t.len();
    (tpose_load::quantile(&mut t, 0.5), calls)
}

/// `$name` as a number, or `default` when unset or unreadable.
fn env_number<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// `$name` (default `default`) as comma-separated names, each with what `parse` makes of it; a
/// name it does not know is reported (it is not one of `expected`) and skipped.
fn env_names<T>(
    name: &str,
    default: &str,
    expected: &str,
    parse: impl Fn(&str) -> Option<T>,
) -> Vec<(String, T)> {
    std::env::var(name)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .filter_map(|item| {
            let item = item.trim();
            let parsed = parse(item);
            if parsed.is_none() {
                eprintln!("{name}: {item:?} is not {expected}");
            }
            parsed.map(|p| (item.to_string(), p))
        })
        .collect()
}

/// The allocator the server runs with (see `src/bin/tpose-server.rs`), so that timings match.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a.ends_with(".onnx"))
        .collect();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let models: Vec<std::path::PathBuf> = if args.is_empty() {
        vec![
            root.join("models/default.onnx"),
            root.join("models/default-l3.onnx"),
        ]
    } else {
        args.iter().map(std::path::PathBuf::from).collect()
    };
    // The server's kernel choice (`kernels` = auto unless TPOSE_KERNELS says otherwise).
    let kernels = std::env::var("TPOSE_KERNELS").unwrap_or_else(|_| "auto".into());
    let isa = match tpose_core::model::kernels::Kernels::parse(&kernels) {
        Ok(k) => tpose_core::model::kernels::choose(k).unwrap_or_default(),
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    // TPOSE_STEP_BATCHES=183,200 times other batch sizes (benches/profile.sh: the server's).
    let batches: Vec<usize> = match std::env::var("TPOSE_STEP_BATCHES") {
        Ok(v) => v
            .split(',')
            .filter_map(|b| b.trim().parse().ok())
            .filter(|&b| b > 0)
            .collect(),
        Err(_) => vec![1, 20, 256, 1024],
    };
    let seconds: f64 = env_number("TPOSE_STEP_SECONDS", 0.5);
    let rounds: usize = env_number("TPOSE_STEP_ROUNDS", 1);
    let plans = env_names(
        "TPOSE_STEP_PLANS",
        "by-size",
        "by-size, whole, cut-wide or tract",
        PlanChoice::parse,
    );
    let states = env_names(
        "TPOSE_STEP_STATE",
        "passed",
        "passed or copied",
        |name| match name {
            "passed" => Some(true),
            "copied" => Some(false),
            _ => None,
        },
    );
    println!("{}", peak_json(&isa));
    if std::env::var("TPOSE_STEP_PROFILE").is_ok_and(|v| v == "1") {
        profile(&models, &batches);
        return;
    }
    if let Ok(peer) = std::env::var("TPOSE_STEP_PAIRED") {
        let pairs = env_number("TPOSE_STEP_PAIRS", 30);
        let block = env_number("TPOSE_STEP_BLOCK_SECONDS", 0.05);
        if let Err(e) = paired(&peer, &models, &batches, pairs, block) {
            eprintln!("paired: {e}");
        }
        return;
    }
    for path in models {
        let loaded: Vec<(&str, TractModel)> = plans
            .iter()
            .filter_map(
                |(name, choice)| match TractModel::load_with(&path, *choice) {
                    Ok(m) => Some((name.as_str(), m)),
                    Err(e) => {
                        eprintln!("{e}");
                        None
                    }
                },
            )
            .collect();
        let file = file_name(&path);
        for &b in &batches {
            for round in 0..rounds {
                for ((name, m), (state, passed)) in loaded
                    .iter()
                    .flat_map(|m| states.iter().map(move |s| (m, s)))
                {
                    let (med, calls) = time_step(m, b, seconds, 50, *passed);
                    println!(
                        "{{\"engine\":\"tract\",\"plans\":{name:?},\"state\":{state:?},\"round\":{round},\"model\":{file:?},\"layers\":{},\"hidden\":{},\"batch\":{b},\"median_us\":{med:.1},\"calls\":{calls},\"macs_per_row\":{}}}",
                        m.layers(),
                        m.hidden(),
                        m.macs_per_row()
                    );
                }
            }
        }
    }
}

/// Each model with its path and file name, loaded with the server's plans; a model that does
/// not load is reported and skipped.
pub(crate) fn load_each(
    models: &[std::path::PathBuf],
) -> impl Iterator<Item = (&std::path::Path, String, TractModel)> {
    models
        .iter()
        .filter_map(|path| match TractModel::load(path) {
            Ok(m) => Some((path.as_path(), file_name(path), m)),
            Err(e) => {
                eprintln!("{e}");
                None
            }
        })
}

/// The file name of a model's path, for the JSON lines.
fn file_name(path: &std::path::Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Each node's median time at each batch (`TPOSE_STEP_PROFILE=1`).
fn profile(models: &[std::path::PathBuf], batches: &[usize]) {
    for (_, file, m) in load_each(models) {
        for &b in batches {
            match m.profile(b, 200) {
                Ok(nodes) => {
                    for n in nodes {
                        println!(
                            "{{\"profile\":\"tract\",\"model\":{file:?},\"batch\":{b},\"node\":{:?},\"op\":{:?},\"info\":{:?},\"median_us\":{:.2}}}",
                            n.name, n.op, n.info, n.median_us
                        );
                    }
                }
                Err(e) => eprintln!("{file} batch {b}: {e}"),
            }
        }
    }
}
