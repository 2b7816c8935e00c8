//! The paired mode of the step bench (`TPOSE_STEP_PAIRED`): tract and onnxruntime taking
//! turns in short blocks, so that each pair of blocks sees the same mood of a noisy machine.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use tpose_core::model::StepModel;

use crate::{load_each, time_step};

/// The fewest calls a block times, for either engine (a 3-layer step at 1024 rows takes 13 ms).
const BLOCK_MIN_CALLS: usize = 20;

/// `TPOSE_STEP_PAIRED="python benches/peer/ort_bench.py --serve"`: tract and onnxruntime (the
/// command, a child process) take turns in short blocks, `pairs` pairs per model and batch, in
/// the order tract, onnxruntime, then onnxruntime, tract (so that a drift within a pair favours
/// neither). This machine's speed swings by 1.5× within seconds; a pair's two blocks, a tenth of
/// a second apart, see the same mood, so the ratio within each pair is what the table reports.
/// One JSON line per pair; run under `taskset` both engines share one core.
pub(crate) fn paired(
    peer: &str,
    models: &[PathBuf],
    batches: &[usize],
    pairs: usize,
    block: f64,
) -> std::io::Result<()> {
    let mut words = peer.split_whitespace();
    let program = words.next().unwrap_or("python3");
    let mut child = std::process::Command::new(program)
        .args(words)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()?;
    let (Some(mut to_peer), Some(from_peer)) = (child.stdin.take(), child.stdout.take()) else {
        return Err(std::io::Error::other("the peer's pipes"));
    };
    let mut from_peer = std::io::BufReader::new(from_peer).lines();
    let mut ort_block = move |path: &Path, b: usize| -> std::io::Result<(f64, String)> {
        let ask = serde_json::json!({
            "model": path.to_string_lossy(),
            "batch": b,
            "seconds": block,
            "min_calls": BLOCK_MIN_CALLS,
        });
        writeln!(to_peer, "{ask}")?;
        let line = from_peer
            .next()
            .ok_or_else(|| std::io::Error::other("the peer closed its output"))??;
        let said: serde_json::Value = serde_json::from_str(&line)?;
        let med = said["median_us"].as_f64();
        let engine = said["engine"].as_str().unwrap_or_default().to_string();
        med.map(|m| (m, engine))
            .ok_or_else(|| std::io::Error::other(format!("the peer said {line:?}")))
    };
    for (path, file, m) in load_each(models) {
        for &b in batches {
            for pair in 0..pairs {
                let tract_first = pair % 2 == 0;
                let tract = || time_step(&m, b, block, BLOCK_MIN_CALLS, true);
                let (tract, (ort, engine)) = if tract_first {
                    let t = tract();
                    (t, ort_block(path, b)?)
                } else {
                    let o = ort_block(path, b)?;
                    (tract(), o)
                };
                println!(
                    "{{\"paired\":true,\"model\":{file:?},\"layers\":{},\"hidden\":{},\"batch\":{b},\"block_seconds\":{block},\"pair\":{pair},\"tract_first\":{tract_first},\"tract_us\":{:.2},\"tract_calls\":{},\"ort_us\":{ort:.2},\"ort_engine\":{engine:?},\"macs_per_row\":{}}}",
                    m.layers(),
                    m.hidden(),
                    tract.0,
                    tract.1,
                    m.macs_per_row()
                );
            }
        }
    }
    drop(ort_block); // closes the peer's input, so that it ends
    let _ = child.wait();
    Ok(())
}
