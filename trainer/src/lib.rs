//! tpose-train: T-Pose-LSTM learned with burn on real tracks, as the paper
//! trains it (RMSprop, mini-batch 128, phase 1 fixed length, phase 2 variable lengths with a mask),
//! validated each epoch through the exported ONNX file in tract — the serving path — with early
//! stopping on validation ADE, a resumable checkpoint, and the σ scale calibrated on validation.
//!
//! [`plot`]: trajectory plots of an evaluation; the binary `tpose-train` (eval, train, calibrate,
//! info) is thin.
#![forbid(unsafe_code)]

mod augment;
mod average;
mod balance;
mod batch;
mod checkpoint;
mod config;
pub mod data;
mod loss;
mod net;
pub mod plot;
pub mod provenance;
pub mod recorded;
mod rollout_loss;
pub mod rosbag;
mod validate;

pub use augment::Augment;
pub use average::WeightAverage;
pub use balance::SceneBalance;
pub use batch::batch_inputs;
pub use checkpoint::Checkpoint;
pub use config::{DEFAULTS, TrainConfig};
pub use loss::{sequence_loss, step_loss};
pub use net::TPoseNet;
pub use validate::{
    CALIBRATION_SAMPLES, as_predictor, baseline_on_validation, calibrate, thin, validate,
};

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use burn::grad_clipping::GradientClippingConfig;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{GradientsParams, RmsPropConfig};
use burn::tensor::Device;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

use tpose_core::data::{Dataset, LoadOptions};
use tpose_core::region::RegionCalibration;

use tpose_core::error::{Error, Result};

use tpose_core::data::split::scene_of;
use tpose_core::features::{FeatureSpec, Variant};
use tpose_core::model::{LstmWeights, ModelMeta, ValidationMetrics, init_weights};
use tpose_core::windows::seq2seq;

/// What a training run records per epoch.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub loss: f64,
    pub val_ade: f64,
    pub val_fde: f64,
    pub seconds: f64,
}

/// Inputs of a run besides the configuration.
#[derive(Debug)]
pub struct TrainJob<'a> {
    pub train: &'a Dataset,
    pub val: &'a Dataset,
    pub data_desc: String,
    pub split_desc: String,
    /// The data files behind both, with their digests ([`provenance`]).
    pub data_files: Vec<tpose_core::model::DataFile>,
    pub checkpoint: Option<PathBuf>,
    pub resume: bool,
    /// Fine-tune: start from these weights (instead of a random init) with this feature spec
    /// (the init model's, with its normalisation kept or refitted on `train`).
    pub init: Option<(LstmWeights, FeatureSpec)>,
}

/// A progress report.
#[derive(Debug, Clone, Copy)]
pub enum Progress {
    Batch {
        epoch: usize,
        epochs: usize,
        done: usize,
        total: usize,
        loss: f64,
    },
    Epoch {
        epoch: usize,
        epochs: usize,
        loss: f64,
        val_ade: f64,
        best_ade: f64,
        seconds: f64,
    },
}

/// The trained model: its weights, its metadata (validation metrics included) and the log.
#[derive(Debug, Clone)]
pub struct Trained {
    pub weights: LstmWeights,
    pub meta: ModelMeta,
    pub log: Vec<EpochLog>,
    pub seconds_per_epoch: f64,
}

fn meta_for(cfg: &TrainConfig, spec: &FeatureSpec, dt: f64, job: &TrainJob<'_>) -> ModelMeta {
    let mut training = BTreeMap::new();
    training.insert("seed".into(), cfg.seed.to_string());
    training.insert(
        "config".into(),
        serde_json::to_string(cfg).unwrap_or_default(),
    );
    ModelMeta {
        meta_version: tpose_core::model::META_VERSION,
        dt,
        features: spec.clone(),
        layers: cfg.layers,
        hidden: cfg.hidden,
        trained_horizon: cfg.val_pred,
        trained_obs: cfg.val_obs,
        sigma_scale: 1.0,
        regions: None,
        data: job.data_desc.clone(),
        split: job.split_desc.clone(),
        data_files: job.data_files.clone(),
        validation: ValidationMetrics::default(),
        training,
    }
}

/// Trains a model; see the module documentation.
/// Progress is reported to `progress` once per batch and epoch (the CLI draws a bar).
pub fn train(
    cfg: &TrainConfig,
    job: TrainJob<'_>,
    progress: &mut dyn FnMut(Progress),
) -> Result<Trained> {
    cfg.validate(job.train.absolute_time)?;
    let augment = cfg.augment(LoadOptions::default().standstill_speed * job.train.dt);
    let dt = job.train.dt;
    let mut spec = match &job.init {
        Some((_, spec)) => spec.clone(),
        None => FeatureSpec::new(cfg.variant, cfg.position_mode, cfg.utc_offset_s)
            .with_base_window(cfg.base_window)
            .with_base_gate(cfg.base_gate)
            .fit(&job.train.tracks),
    };
    if cfg.isotropic_norm && job.init.is_none() {
        spec = spec.isotropic();
    }
    let m = spec.min_history();
    let slices = seq2seq(&job.train.tracks, cfg.seq_len + m - 1, cfg.stride);
    let balance = SceneBalance::new(
        slices
            .iter()
            .map(|&(t, _)| scene_of(&job.train.tracks[t].id)),
        cfg.scene_balance,
        cfg.epoch_slices,
    );
    let seqs: Vec<&[tpose_core::pose::Pose]> = slices.into_iter().map(|(_, s)| s).collect();
    if seqs.is_empty() {
        return Err(Error::InvalidArgument(format!(
            "no training track has {} steps",
            cfg.seq_len + m
        )));
    }
    let val = thin(job.val, cfg.val_obs, cfg.val_pred, cfg.val_windows);
    let mut meta = meta_for(cfg, &spec, dt, &job);

    let resumed = match (&job.checkpoint, job.resume) {
        (Some(p), true) if p.exists() => Some(Checkpoint::load(p)?),
        _ => None,
    };
    if let Some(ck) = &resumed
        && (ck.config != *cfg || ck.features != spec)
    {
        return Err(Error::InvalidArgument(
            "the checkpoint was made with another configuration or data: drop --resume".into(),
        ));
    }
    let (mut weights, mut best, mut best_epoch, mut best_ade, mut log, mut average) = match resumed
    {
        Some(ck) => (
            ck.weights,
            ck.best,
            ck.best_epoch,
            ck.best_ade,
            ck.log,
            ck.average
                .unwrap_or_else(|| WeightAverage::new(cfg.weight_average)),
        ),
        None => {
            let w = match &job.init {
                Some((w, _)) => w.clone(),
                None => init_weights(spec.dim(), cfg.hidden, cfg.layers, cfg.seed),
            };
            let average = WeightAverage::new(cfg.weight_average);
            (w.clone(), w, 0, f64::INFINITY, Vec::new(), average)
        }
    };

    let device = Device::flex().autodiff();
    device.seed(cfg.seed);
    let mut net = TPoseNet::from_weights(&weights, &device);
    let mut optim = RmsPropConfig::new()
        .with_alpha(0.9)
        .with_momentum(0.0)
        .with_epsilon(1e-7)
        .with_weight_decay(Some(WeightDecayConfig::new(cfg.weight_decay as f32)))
        .with_grad_clipping(Some(GradientClippingConfig::Norm(cfg.grad_clip as f32)))
        .init();
    let yaw_weight = if cfg.variant == Variant::TwoD {
        0.0
    } else {
        1.0
    };
    let total_epochs = cfg.epochs + cfg.epochs2;
    let mut order: Vec<usize> = (0..seqs.len()).collect();
    let start_epoch = log.len();
    let mut since_best = log.len().saturating_sub(best_epoch);
    for epoch in start_epoch..total_epochs {
        if since_best >= cfg.patience {
            break;
        }
        let t0 = Instant::now();
        let phase2 = epoch >= cfg.epochs;
        let lr = if phase2 {
            cfg.lr2 * cfg.lr_decay.powi((epoch - cfg.epochs) as i32)
        } else {
            cfg.lr * cfg.lr_decay.powi(epoch as i32)
        };
        let mut rng = StdRng::seed_from_u64(cfg.seed.wrapping_add(1 + epoch as u64));
        if balance.is_active() {
            order = balance.epoch(&mut rng);
        } else {
            order.shuffle(&mut rng);
        }
        let batches = order.len().div_ceil(cfg.batch);
        let (mut loss_sum, mut loss_n) = (0.0, 0usize);
        for (bi, idx) in order.chunks(cfg.batch).enumerate() {
            let augmented: Vec<Vec<tpose_core::pose::Pose>> = if augment.is_active() {
                idx.iter()
                    .map(|&i| augment.apply(seqs[i], &mut rng))
                    .collect()
            } else {
                Vec::new()
            };
            let batch_seqs: Vec<&[tpose_core::pose::Pose]> = if augment.is_active() {
                augmented.iter().map(Vec::as_slice).collect()
            } else {
                idx.iter().map(|&i| seqs[i]).collect()
            };
            let lens: Vec<usize> = idx
                .iter()
                .map(|_| {
                    if phase2 {
                        rng.random_range(cfg.min_len..=cfg.seq_len)
                    } else {
                        cfg.seq_len
                    }
                })
                .collect();
            let t = *lens.iter().max().unwrap_or(&cfg.seq_len);
            let loss = if cfg.rollout_steps > 0 {
                let b = rollout_loss::make_rollout_batch(
                    &spec,
                    &batch_seqs,
                    &lens,
                    t,
                    cfg.rollout_steps,
                    &device,
                );
                let out = rollout_loss::forward_rollout(&net, &b, &spec);
                let n = b.scored.clone().sum().clamp_min(1.0);
                let scored = (out.dist + out.yaw_err.mul_scalar(yaw_weight)) * b.scored;
                sequence_loss(out.raw, b.y, b.observed, yaw_weight)
                    + (scored.sum() / n).mul_scalar(cfg.rollout_weight)
            } else {
                let b = batch::make_batch(&spec, &batch_seqs, &lens, t, &device);
                let raw = net.forward_seq(b.x);
                sequence_loss(raw, b.y, b.mask, yaw_weight)
            };
            let value: f64 = loss.clone().into_scalar::<f32>().into();
            if !value.is_finite() {
                return Err(Error::Inference(format!(
                    "the loss diverged (epoch {}, batch {bi}): lower --lr",
                    epoch + 1
                )));
            }
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optim.step(lr, net, grads);
            if average.is_active() {
                average.update(net.to_weights());
            }
            loss_sum += value;
            loss_n += 1;
            progress(Progress::Batch {
                epoch,
                epochs: total_epochs,
                done: bi + 1,
                total: batches,
                loss: loss_sum / loss_n as f64,
            });
        }
        weights = net.to_weights();
        let scored = average.weights(&weights);
        let r = validate(scored, &meta, &val, cfg.val_obs, cfg.val_pred, 0)?;
        let (ade, fde) = (
            r.metrics.ade.unwrap_or(f64::INFINITY),
            r.metrics.fde.unwrap_or(f64::INFINITY),
        );
        if ade < best_ade {
            best_ade = ade;
            best = scored.clone();
            best_epoch = epoch + 1;
            since_best = 0;
        } else {
            since_best += 1;
        }
        let entry = EpochLog {
            epoch: epoch + 1,
            loss: loss_sum / loss_n.max(1) as f64,
            val_ade: ade,
            val_fde: fde,
            seconds: t0.elapsed().as_secs_f64(),
        };
        progress(Progress::Epoch {
            epoch,
            epochs: total_epochs,
            loss: entry.loss,
            val_ade: ade,
            best_ade,
            seconds: entry.seconds,
        });
        log.push(entry);
        if let Some(p) = &job.checkpoint {
            Checkpoint {
                config: cfg.clone(),
                features: spec.clone(),
                weights: weights.clone(),
                best: best.clone(),
                best_epoch,
                best_ade,
                log: log.clone(),
                average: Some(average.clone()),
            }
            .save(p)?;
        }
    }
    let (scale, report) = calibrate(&best, &meta, &val, cfg.val_obs, cfg.val_pred)?;
    meta.sigma_scale = scale;
    // The 1σ / 2σ regions of the sampled prediction, fitted on the windows just scored.
    meta.regions = Some(RegionCalibration::fit(
        &report.metrics.mahalanobis2,
        &report.last_speeds,
        &report.smoothed,
        validate::CALIBRATION_SAMPLES,
    )?);
    meta.validation = ValidationMetrics {
        windows: report.metrics.windows,
        obs: cfg.val_obs,
        pred: cfg.val_pred,
        ade: report.metrics.ade.unwrap_or(f64::NAN),
        fde: report.metrics.fde.unwrap_or(f64::NAN),
        aede_deg: report.metrics.aede_deg,
        coverage_1sigma: report.metrics.coverage_1sigma.as_ref().map(|c| c.all),
        coverage_2sigma: report.metrics.coverage_2sigma.as_ref().map(|c| c.all),
    };
    meta.training
        .insert("best_epoch".into(), best_epoch.to_string());
    meta.training
        .insert("epochs_run".into(), log.len().to_string());
    let secs: Vec<f64> = log.iter().map(|e| e.seconds).collect();
    let seconds_per_epoch = if secs.is_empty() {
        0.0
    } else {
        secs.iter().sum::<f64>() / secs.len() as f64
    };
    meta.training.insert(
        "seconds_per_epoch".into(),
        format!("{seconds_per_epoch:.1}"),
    );
    Ok(Trained {
        weights: best,
        meta,
        log,
        seconds_per_epoch,
    })
}
