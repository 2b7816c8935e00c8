//! T-Pose-LSTM behind the predictor interface: the point prediction is the mean rollout, the
//! samples (and from them the position Gaussians) come from the sampled rollout.

use std::sync::Arc;

use super::{PredictOptions, Predictor};
use crate::error::{Error, Result};
use crate::features::Variant;
use crate::forecast::{Forecast, StepForecast, summarize};
use crate::model::{ModelMeta, StepModel, TractModel};
use crate::region::last_speed;
use crate::rollout::{RolloutMode, RolloutOptions, advance, rollout};

/// A step model with the metadata that says how to feed it.
#[derive(Clone)]
pub struct LstmPredictor {
    model: Arc<dyn StepModel>,
    meta: ModelMeta,
    name: String,
}

impl std::fmt::Debug for LstmPredictor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LstmPredictor")
            .field("name", &self.name)
            .finish()
    }
}

impl LstmPredictor {
    pub fn new(name: impl Into<String>, model: Arc<dyn StepModel>, meta: ModelMeta) -> Self {
        LstmPredictor {
            model,
            meta,
            name: name.into(),
        }
    }

    /// Loads an exported ONNX file through tract.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let m = TractModel::load(path)?;
        let meta = m.meta.clone();
        let name = path
            .file_stem()
            .map_or("model".into(), |s| s.to_string_lossy().into_owned());
        Ok(Self::new(name, Arc::new(m), meta))
    }

    pub fn meta(&self) -> &ModelMeta {
        &self.meta
    }

    /// The step model it runs.
    pub fn step_model(&self) -> &dyn StepModel {
        self.model.as_ref()
    }

    fn options(&self, opts: &PredictOptions, mode: RolloutMode) -> RolloutOptions {
        RolloutOptions {
            horizon: opts.horizon,
            dt: self.meta.dt,
            mode,
            sigma_scale: self.meta.sigma_scale,
            standstill_step: 0.2 * self.meta.dt,
            mean_row: false,
        }
    }
}

impl Predictor for LstmPredictor {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn min_history(&self) -> usize {
        self.meta.features.min_history()
    }

    fn predict(
        &self,
        histories: &[&[crate::pose::Pose]],
        opts: &PredictOptions,
    ) -> Result<Vec<Forecast>> {
        if (opts.dt - self.meta.dt).abs() > 1e-6 * self.meta.dt {
            return Err(Error::InvalidArgument(format!(
                "the data step is {} s but model `{}` steps at {} s: pass --dt {}",
                opts.dt, self.name, self.meta.dt, self.meta.dt
            )));
        }
        let spec = &self.meta.features;
        let m = self.model.as_ref();
        let warm = advance(m, spec, vec![None; histories.len()], histories)?;
        let seeds: Vec<u64> = (0..histories.len() as u64)
            .map(|i| {
                opts.seed
                    .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                    .wrapping_add(i)
            })
            .collect();
        let single = match opts.paper_samples {
            0 => RolloutMode::Mean,
            samples => RolloutMode::Paper { samples },
        };
        let mean = rollout(m, spec, &warm, &seeds, &self.options(opts, single))?;
        let sampled = if opts.samples > 0 {
            let mode = RolloutMode::Sampled {
                samples: opts.samples,
            };
            rollout(m, spec, &warm, &seeds, &self.options(opts, mode))?
        } else {
            vec![Vec::new(); histories.len()]
        };
        let yaw = spec.variant != Variant::TwoD;
        Ok(mean
            .into_iter()
            .zip(sampled)
            .zip(histories)
            .zip(&warm)
            .map(|(((mean, samples), history), w)| {
                let summary = (!samples.is_empty()).then(|| summarize(&samples));
                let speed = last_speed(history);
                let steps = mean[0]
                    .iter()
                    .enumerate()
                    .map(|(h, p)| {
                        let s = summary.as_ref().map(|v| v[h]);
                        StepForecast {
                            t: p.t,
                            x: p.x,
                            y: p.y,
                            yaw: yaw.then_some(p.yaw),
                            yaw_spread: s.and_then(|s| s.yaw_spread).filter(|_| yaw),
                            position: s.and_then(|s| s.position),
                            regions: self.meta.region_radii(h, speed, w.smooth),
                        }
                    })
                    .collect();
                Forecast {
                    steps,
                    samples,
                    smoothed: w.smooth,
                }
            })
            .collect())
    }
}
