//! `tpose-train train`: learns T-Pose-LSTM on real tracks, exports it as ONNX and calibrates
//! its probability regions.

use std::path::PathBuf;

use clap::Args;
use tpose_core::data::site::{self, SitePart, load_sites};
use tpose_core::data::split::{Part, split_by_person};
use tpose_core::data::{LoadOptions, load};
use tpose_core::model::export_onnx;
use tpose_core::{Result, data_root};
use tpose_train::data::{DataFormat, LogPart, load_all, load_hours};
use tpose_train::provenance::{describe, digests};
use tpose_train::{Progress, TrainConfig, TrainJob};

use crate::json;

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Training data: files or folders (repeat the flag to join several).
    #[arg(long, required_unless_present = "site")]
    data: Vec<PathBuf>,
    /// Instead of --data: train on these sites' training parts and validate on their
    /// validation parts (eth-ucy | atc | lcas, repeatable; tpose_core::data::site; needs --dt).
    #[arg(long, value_parser = site::parse_site, conflicts_with_all = ["data", "val", "init"])]
    site: Vec<String>,
    /// eth-ucy | atc | trajnet | lcas-csv | csv | mcap (a deployment log: all but its most
    /// recent 20 % by time) | rosbag2 (a robot bag, with --topic); detected when left out.
    #[arg(long, value_parser = DataFormat::parse)]
    format: Option<DataFormat>,
    /// With --format rosbag2: the tracker topic in the bag (TrackedPersons or People).
    #[arg(long)]
    topic: Option<String>,
    /// Fine-tune this model (its weights, layers, feature spec) instead of starting from
    /// random weights.
    #[arg(long)]
    init: Option<PathBuf>,
    /// With --init: refit the input normalisation on --data (default: keep the model's, which
    /// its weights were trained with).
    #[arg(long)]
    refit_norm: bool,
    /// Of a deployment log, only the tracks that begin in its first H hours (a learning curve).
    #[arg(long, value_name = "H")]
    log_hours: Option<f64>,
    /// Validation data (repeatable); without it, --val-fraction of the persons of --data.
    #[arg(long)]
    val: Vec<PathBuf>,
    /// More training data (repeatable), any format at --data's step, all of it on the training
    /// side: e.g. other sites' tracks beside a split of --data.
    #[arg(long)]
    extra_train: Vec<PathBuf>,
    /// Share of persons held out for validation when no --val is given.
    #[arg(long, default_value_t = 0.2)]
    val_fraction: f64,
    /// Resampling step in seconds (default: the format's native step).
    #[arg(long)]
    dt: Option<f64>,
    /// Frame rate of frame-numbered formats.
    #[arg(long)]
    fps: Option<f64>,
    /// The site's local time minus UTC, in hours (ATC, Osaka: 9); used by tpose.
    #[arg(long, default_value_t = 0.0)]
    utc_offset_hours: f64,
    /// The model and how it learns (tpose_train::TrainConfig, whose defaults these are).
    #[command(flatten)]
    model: TrainConfig,
    /// Where to write the model.
    #[arg(long)]
    out: PathBuf,
    /// Checkpoint file (default: OUT with extension .ckpt.json).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Continue from the checkpoint.
    #[arg(long)]
    resume: bool,
    /// No progress bar (logs one line per epoch instead).
    #[arg(long)]
    quiet: bool,
}

pub fn run_train(a: &TrainArgs) -> Result<()> {
    let load_opts = LoadOptions {
        dt: a.dt,
        fps: a.fps,
        ..LoadOptions::default()
    };
    let init = match &a.init {
        Some(p) => Some(tpose_core::model::import_onnx(p)?),
        None => None,
    };
    // A fine-tuned model keeps its model's step.
    let load_opts = LoadOptions {
        dt: init.as_ref().map(|(_, m)| m.dt).or(a.dt),
        ..load_opts
    };
    let format = DataFormat::with_topic(a.format.clone(), a.topic.as_deref())?;
    let root = data_root();
    let (train, val, split) = if !a.site.is_empty() {
        let train = load_sites(&root, &a.site, SitePart::Train, &load_opts)?;
        let val = load_sites(&root, &a.site, SitePart::Val, &load_opts)?;
        let split = format!(
            "validation: the sites' val parts (tpose_core::data::site: {} % of persons by hash after the test {} %; eth-ucy's val halves)",
            100.0 * site::VAL_FRACTION,
            100.0 * site::TEST_FRACTION
        );
        (train, val, split)
    } else {
        let data = load_hours(
            &a.data,
            format.as_ref(),
            &load_opts,
            LogPart::Older,
            a.log_hours,
        )?;
        if a.val.is_empty() {
            let split = format!(
                "{:.0} % of persons held out by hash (tpose_core::data::split)",
                100.0 * a.val_fraction
            );
            let mut tr = data.clone();
            tr.tracks = split_by_person(data.tracks.clone(), a.val_fraction, Part::Train);
            let mut va = data;
            va.tracks = split_by_person(va.tracks, a.val_fraction, Part::Val);
            (tr, va, split)
        } else {
            let val = load_all(
                &a.val,
                format.as_ref(),
                &LoadOptions {
                    dt: Some(data.dt),
                    ..load_opts
                },
                LogPart::Older,
            )?;
            let split = format!("validation: {}", describe(&a.val, &root));
            (data, val, split)
        }
    };
    let mut train = train;
    for p in &a.extra_train {
        let extra = load(
            p,
            None,
            &LoadOptions {
                dt: Some(train.dt),
                ..load_opts
            },
        )?;
        train.tracks.extend(extra.tracks);
        train.name = format!("{} + {}", train.name, p.display());
    }
    // What the model records: paths relative to the data root, and every file's digest.
    let site_paths: Vec<PathBuf> = a
        .site
        .iter()
        .flat_map(|s| match s.as_str() {
            "eth-ucy" => site::eth_ucy_paths(&root, SitePart::Train)
                .into_iter()
                .chain(site::eth_ucy_paths(&root, SitePart::Val))
                .collect(),
            other => vec![root.join(other)],
        })
        .collect();
    let data_desc = if a.site.is_empty() {
        describe(&[a.data.clone(), a.extra_train.clone()].concat(), &root)
    } else {
        format!(
            "sites {} (train parts){}",
            a.site.join(", "),
            if a.extra_train.is_empty() {
                String::new()
            } else {
                format!(" + {}", describe(&a.extra_train, &root))
            }
        )
    };
    let data_files = digests(
        &[
            a.data.clone(),
            site_paths,
            a.extra_train.clone(),
            a.val.clone(),
        ]
        .concat(),
        &root,
    )?;
    let mut cfg = TrainConfig {
        utc_offset_s: (a.utc_offset_hours * 3600.0).round() as i32,
        ..a.model.clone()
    };
    // Fine-tuning: the init model's architecture and features, its normalisation kept (its
    // weights were trained on inputs scaled so) unless --refit-norm.
    let init = init.map(|(w, meta)| {
        let f = &meta.features;
        cfg.variant = f.variant;
        cfg.position_mode = f.position_mode;
        cfg.utc_offset_s = f.utc_offset_s;
        cfg.base_window = f.base_window;
        cfg.base_gate = f.base_gate;
        cfg.layers = w.layers;
        cfg.hidden = w.hidden;
        let spec = if a.refit_norm {
            f.clone().fit(&train.tracks)
        } else {
            f.clone()
        };
        (w, spec)
    });
    let checkpoint = a
        .checkpoint
        .clone()
        .unwrap_or_else(|| a.out.with_extension("ckpt.json"));
    eprintln!(
        "training {} ({} tracks) validating on {} tracks; {}",
        train.name,
        train.tracks.len(),
        val.tracks.len(),
        split
    );
    let cv = tpose_train::baseline_on_validation(&val, &cfg)?;
    eprintln!("constant velocity on the validation windows: ADE {cv:.4} m");
    let job = TrainJob {
        train: &train,
        val: &val,
        data_desc,
        split_desc: split,
        data_files,
        checkpoint: Some(checkpoint),
        resume: a.resume,
        init,
    };
    let bar = indicatif::ProgressBar::new(0);
    if a.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let mut batches = 0;
    let mut progress = |p: Progress| match p {
        Progress::Batch {
            epoch,
            epochs,
            done,
            total,
            loss,
        } => {
            batches = total;
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_prefix(format!("epoch {}/{epochs}", epoch + 1));
            bar.set_message(format!("loss {loss:.4}"));
        }
        Progress::Epoch {
            epoch,
            epochs,
            loss,
            val_ade,
            best_ade,
            seconds,
        } => {
            let left = seconds * (epochs - epoch - 1) as f64;
            let line = format!(
                "epoch {}/{epochs}: loss {loss:.4}  val ADE {val_ade:.4} (best {best_ade:.4})  {seconds:.0} s, {batches} batches  at most {:.0} min left",
                epoch + 1,
                left / 60.0
            );
            if a.quiet {
                eprintln!("{line}")
            } else {
                bar.println(line)
            }
        }
    };
    let trained = tpose_train::train(&cfg, job, &mut progress)?;
    bar.finish_and_clear();
    export_onnx(&a.out, &trained.weights, &trained.meta)?;
    let summary = serde_json::json!({
        "out": a.out,
        "seconds": started.elapsed().as_secs_f64(),
        "seconds_per_epoch": trained.seconds_per_epoch,
        "validation": trained.meta.validation,
        "sigma_scale": trained.meta.sigma_scale,
        "log": trained.log,
    });
    println!("{}", json(&summary)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct Cli {
        #[command(flatten)]
        train: TrainArgs,
    }

    #[test]
    fn the_flags_default_to_the_configs_defaults_and_set_its_fields() {
        let parse = |extra: &[&str]| {
            let args = [&["tpose-train", "--data", "d", "--out", "m.onnx"], extra].concat();
            Cli::try_parse_from(args).map(|c| c.train.model)
        };
        assert_eq!(parse(&[]).ok(), Some(TrainConfig::default()));
        let set = parse(&[
            "--variant",
            "tpose",
            "--base-gate",
            "-0.1",
            "--rotate",
            "--lr2",
            "0.01",
        ]);
        let want = TrainConfig {
            variant: tpose_core::features::Variant::TPose,
            base_gate: Some(-0.1),
            rotate: true,
            lr2: 0.01,
            ..TrainConfig::default()
        };
        assert_eq!(set.ok(), Some(want));
        assert!(parse(&["--variant", "3d"]).is_err());
    }
}
