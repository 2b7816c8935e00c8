//! `tpose-train adapt`: the site loop's job, unattended. From a deployment log and the model the
//! servers serve, it trains a candidate (when the log has grown enough), gates it offline and
//! hands a passing one to the servers; once (a Kubernetes CronJob) or every `--every-s`
//! seconds (a compose service).
//!
//! How it keeps what the model knew: **rehearsal** (experience replay; Rolnick et al. 2019,
//! Chaudhry et al. 2019: a share of the old tasks' data mixed into every epoch is the simplest
//! continual-learning method that holds up against regularisers such as EWC) of the served
//! model's own training data, `--replay-ratio` poses of it per pose of the log (3 by default),
//! with the fine-tune's small steps and **early stopping on a joint validation set** (the
//! log's held-out persons and the served model's own validation parts), which keeps the epoch
//! that is best on both: the regulariser is the selection, not a penalty in the loss.
//!
//! The gate, both must hold: on the log's most recent 20 % by time (never trained on) the
//! candidate's ADE is better than the served model's by `--margin` with calibration no worse
//! (`compare`'s rule); on the served model's validation parts (its old sites) its ADE is no
//! worse than the served model's by more than `--forget-margin`.

use std::path::{Path, PathBuf};

use clap::Args;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};
use tpose_core::data::split::{Part, split_by_person};
use tpose_core::data::{Dataset, LoadOptions};
use tpose_core::eval::{EvalOptions, evaluate};
use tpose_core::model::{export_onnx, import_onnx, version_of};
use tpose_core::predictor::LstmPredictor;
use tpose_core::{Error, Result, data_root};
use tpose_train::data::{DataFormat, LogPart, load_hours};
use tpose_train::recorded;
use tpose_train::{Progress, TrainConfig, TrainJob};

use crate::compare::{gate, run_promote};
use crate::json;

#[derive(Args, Debug, Clone)]
pub struct AdaptArgs {
    /// The deployment log (the servers' `log.dir`).
    #[arg(long)]
    log: PathBuf,
    /// The model file the servers serve (and watch).
    #[arg(long)]
    served: PathBuf,
    /// Where candidates, verdicts (`verdicts.jsonl`) and the job's state go.
    #[arg(long)]
    out: PathBuf,
    /// Install a passing candidate over --served (atomically: the servers' watch or SIGHUP
    /// loads it, no stream ends). Without it a passing candidate waits in OUT as `passed.onnx`.
    #[arg(long)]
    promote: bool,
    /// Run again every S seconds; without it, once.
    #[arg(long, value_name = "S")]
    every_s: Option<f64>,
    /// Tracks the log's training part must have gained since the last candidate.
    #[arg(long, default_value_t = 50)]
    min_new_tracks: usize,
    /// Poses of the served model's training data rehearsed per pose of the log's. 3 was chosen
    /// on validation parts: fine-tuning `default-eth-ucy.onnx` on ATC's 11 hours of log lost
    /// 5.4 % on ETH/UCY's val part at 1 and 1.7 % at 3, and gained 25 % and 22 % on the log's
    /// recent part.
    #[arg(long, default_value_t = 3.0)]
    replay_ratio: f64,
    /// Relative ADE gain on the log's recent part a candidate needs (0.02: 2 %).
    #[arg(long, default_value_t = 0.02)]
    margin: f64,
    /// Points of calibration error a candidate may add on the log's recent part.
    #[arg(long, default_value_t = 2.0)]
    calibration_slack: f64,
    /// Relative ADE a candidate may lose on the served model's own validation parts.
    #[arg(long, default_value_t = 0.03)]
    forget_margin: f64,
    /// Of the log, only the tracks that begin in its first H hours (a learning curve).
    #[arg(long, value_name = "H")]
    log_hours: Option<f64>,
    #[arg(long, default_value_t = 6)]
    epochs: usize,
    #[arg(long, default_value_t = 2)]
    epochs2: usize,
    #[arg(long, default_value_t = 3e-4)]
    lr: f64,
    #[arg(long, default_value_t = 2e-4)]
    lr2: f64,
    #[arg(long, default_value_t = 3)]
    patience: usize,
    #[arg(long, default_value_t = 10)]
    stride: usize,
    #[arg(long, default_value_t = 3000)]
    val_windows: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// What the job remembers between runs (in OUT).
#[derive(Debug, Default, Serialize, Deserialize)]
struct JobState {
    /// Tracks of the log's training part when the last candidate was trained.
    log_tracks: usize,
}

const STATE: &str = "adapt-state.json";

/// Runs the job once, or every `--every-s` seconds until killed.
pub fn run_adapt(a: &AdaptArgs) -> Result<()> {
    let Some(every) = a.every_s else {
        return adapt_once(a).map(|_| ());
    };
    if !(every.is_finite() && every > 0.0) {
        return Err(Error::InvalidArgument("--every-s must be > 0".into()));
    }
    loop {
        // A failed run (a log being written, a data root not mounted yet) is reported and
        // tried again at the next turn: the loop is the service.
        if let Err(e) = adapt_once(a) {
            eprintln!("adapt: {e}");
        }
        std::thread::sleep(std::time::Duration::from_secs_f64(every));
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// One turn; returns the verdict written (None: nothing new to learn from).
pub fn adapt_once(a: &AdaptArgs) -> Result<Option<serde_json::Value>> {
    std::fs::create_dir_all(&a.out).map_err(io(&a.out))?;
    let (weights, meta) = import_onnx(&a.served)?;
    let opts = LoadOptions {
        dt: Some(meta.dt),
        ..LoadOptions::default()
    };
    let log = load_hours(
        std::slice::from_ref(&a.log),
        Some(&DataFormat::Mcap),
        &opts,
        LogPart::Older,
        a.log_hours,
    )?;
    let state_path = a.out.join(STATE);
    let state: JobState = std::fs::read(&state_path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default();
    if log.tracks.len() < state.log_tracks + a.min_new_tracks {
        eprintln!(
            "adapt: the log's training part has {} tracks, {} at the last candidate: waiting for {} new",
            log.tracks.len(),
            state.log_tracks,
            a.min_new_tracks
        );
        return Ok(None);
    }
    let (old_data, old_split) = recorded::descriptions(&meta);
    let rec = recorded::parse(&old_data, &old_split)?;
    let (old_train, old_val) = recorded::load(&rec, &data_root(), &opts)?;

    let mut train = log.clone();
    train.tracks = split_by_person(log.tracks.clone(), 0.2, Part::Train);
    let mut val = log.clone();
    val.tracks = split_by_person(log.tracks.clone(), 0.2, Part::Val);
    let log_poses: usize = train.tracks.iter().map(|t| t.poses.len()).sum();
    let rehearsed = rehearsal(&old_train, a.replay_ratio * log_poses as f64, a.seed);
    let rehearsed_n = rehearsed.len();
    train.tracks.extend(rehearsed);
    val.tracks.extend(old_val.tracks.iter().cloned());
    // Named as the model records them (relative to the data root), not by this machine's paths.
    let old_val_name = old_split.trim_start_matches("validation: ").to_string();
    train.name = format!("{} + rehearsal of {old_data}", log.name);
    val.name = format!("{} (held-out persons) + {old_val_name}", log.name);

    let mut cfg: TrainConfig = meta
        .training
        .get("config")
        .and_then(|c| serde_json::from_str(c).ok())
        .unwrap_or_default();
    cfg.epochs = a.epochs;
    cfg.epochs2 = a.epochs2;
    cfg.lr = a.lr;
    cfg.lr2 = a.lr2;
    cfg.patience = a.patience;
    cfg.stride = a.stride;
    cfg.val_windows = a.val_windows;
    cfg.seed = a.seed;
    let log_name = a
        .log
        .file_name()
        .map_or_else(|| "log".into(), |n| n.to_string_lossy().into_owned());
    eprintln!(
        "adapt: {} log tracks and {rehearsed_n} rehearsed ({old_data}), validating on {} tracks",
        train.tracks.len() - rehearsed_n,
        val.tracks.len()
    );
    let job = TrainJob {
        train: &train,
        val: &val,
        data_desc: format!("{old_data} + deployment log `{log_name}`"),
        split_desc: format!(
            "validation: the log's persons held out by hash (20 %) + {}",
            old_split.trim_start_matches("validation: ")
        ),
        data_files: Vec::new(),
        checkpoint: None,
        resume: false,
        init: Some((weights, meta.features.clone())),
    };
    let mut progress = |p: Progress| {
        if let Progress::Epoch {
            epoch,
            epochs,
            val_ade,
            best_ade,
            ..
        } = p
        {
            eprintln!(
                "adapt: epoch {}/{epochs}: joint val ADE {val_ade:.4} (best {best_ade:.4})",
                epoch + 1
            );
        }
    };
    let mut trained = tpose_train::train(&cfg, job, &mut progress)?;
    // The next turn rehearses the first model's data, not a log it cannot find.
    trained.meta.training.insert("rehearsal".into(), old_data);
    trained
        .meta
        .training
        .insert("rehearsal_split".into(), old_split);
    let cand_path = a.out.join("candidate.onnx");
    export_onnx(&cand_path, &trained.weights, &trained.meta)?;

    let served = LstmPredictor::load(&a.served)?;
    let cand = LstmPredictor::load(&cand_path)?;
    let version = |p: &Path| std::fs::read(p).map(|b| version_of(&b)).map_err(io(p));
    let (served_version, cand_version) = (version(&a.served)?, version(&cand_path)?);
    let recent = load_hours(
        std::slice::from_ref(&a.log),
        Some(&DataFormat::Mcap),
        &opts,
        LogPart::Recent,
        None,
    )?;
    let eo = EvalOptions::default();
    let site = gate(&served, &cand, &recent, &eo, a.margin, a.calibration_slack)?;
    let (old_served, old_cand) = (
        evaluate(&old_val, &served, &eo)?,
        evaluate(&old_val, &cand, &eo)?,
    );
    let kept = match (old_served.metrics.ade, old_cand.metrics.ade) {
        (Some(s), Some(c)) => c <= s * (1.0 + a.forget_margin),
        _ => false,
    };
    let passed = site.replace && kept;
    let verdict = serde_json::json!({
        "unix_s": std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64()),
        "served": a.served.file_name().map(|n| n.to_string_lossy().into_owned()),
        "served_version": served_version,
        "candidate_version": cand_version,
        "log_tracks": log.tracks.len(),
        "rehearsed_tracks": rehearsed_n,
        "site": site.json,
        "old_sites": {
            "data": old_val_name,
            "served_ade": old_served.metrics.ade,
            "candidate_ade": old_cand.metrics.ade,
            "forget_margin": a.forget_margin,
            "no_worse": kept,
        },
        "passed": passed,
        "promoted": passed && a.promote,
    });
    if passed {
        if a.promote {
            run_promote(&cand_path, &a.served)?;
        } else {
            let to = a.out.join("passed.onnx");
            std::fs::rename(&cand_path, &to).map_err(io(&to))?;
        }
    }
    let line = json(&verdict)?;
    println!("{line}");
    {
        use std::io::Write;
        let vpath = a.out.join("verdicts.jsonl");
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&vpath)
            .map_err(io(&vpath))?;
        writeln!(f, "{line}").map_err(io(&vpath))?;
    }
    let next = JobState {
        log_tracks: log.tracks.len(),
    };
    std::fs::write(&state_path, json(&next)?).map_err(io(&state_path))?;
    eprintln!(
        "adapt: candidate {cand_version} {}",
        if !passed {
            "rejected"
        } else if a.promote {
            "promoted"
        } else {
            "passed (in OUT as passed.onnx)"
        }
    );
    Ok(Some(verdict))
}

/// Whole tracks of `old`, drawn in a seeded order until they hold `poses` poses; when `old`
/// holds fewer, it is repeated (oversampled, each pass in a new order: the rotations of
/// augmentation make the repeats differ), so that the mix is the ratio asked for even when
/// the log is far larger than the model's own data.
fn rehearsal(old: &Dataset, poses: f64, seed: u64) -> Vec<tpose_core::track::Track> {
    let mut out = Vec::new();
    if old.tracks.iter().all(|t| t.poses.is_empty()) {
        return out;
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut have = 0usize;
    let mut pass = 0usize;
    while (have as f64) < poses {
        let mut order: Vec<usize> = (0..old.tracks.len()).collect();
        order.shuffle(&mut rng);
        for i in order {
            if have as f64 >= poses {
                break;
            }
            let mut t = old.tracks[i].clone();
            if pass > 0 {
                t.id = format!("{}~r{pass}", t.id);
            }
            have += t.poses.len();
            out.push(t);
        }
        pass += 1;
    }
    out
}
