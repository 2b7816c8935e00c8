//! Prediction options as a session resolves them: server defaults < the stream's first frame <
//! this frame; every value checked against the limits.

use super::config::ServerConfig;
use super::registry::Registry;
use tpose_api as api;
use tpose_core::rollout::RolloutMode;

/// Options with every value decided.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub horizon: usize,
    pub samples: usize,
    pub return_samples: bool,
    pub seed: u64,
    pub model: String,
    pub mode: RolloutMode,
}

impl Options {
    /// The server's defaults.
    pub fn defaults(cfg: &ServerConfig, registry: &Registry) -> Options {
        Options {
            horizon: cfg.horizon_steps,
            samples: cfg.samples,
            return_samples: false,
            seed: 0,
            model: registry.default_name().to_string(),
            mode: RolloutMode::Sampled {
                samples: cfg.samples,
            },
        }
    }

    /// `self` overlaid with `o`; the error message names the option and the limit.
    pub fn overlay(
        &self,
        o: Option<&api::PredictionOptions>,
        cfg: &ServerConfig,
        registry: &Registry,
    ) -> Result<Options, String> {
        let Some(o) = o else { return Ok(self.clone()) };
        let mut out = self.clone();
        if let Some(m) = &o.model {
            if registry.get(Some(m)).is_none() {
                let known: Vec<&str> = registry.all().map(|m| m.name.as_str()).collect();
                return Err(format!("unknown model `{m}`; loaded: {}", known.join(", ")));
            }
            out.model = m.clone();
        }
        let dt = registry.get(Some(&out.model)).map_or(1.0, |m| m.meta().dt);
        let max_h = cfg.limits.max_horizon_steps;
        if let Some(h) = o.horizon_steps {
            out.horizon = h as usize;
        } else if let Some(s) = o.horizon_s {
            if !(s.is_finite() && s > 0.0) {
                return Err(format!(
                    "horizon_s must be a positive number of seconds, got {s}"
                ));
            }
            out.horizon = (s / dt - 1e-9).ceil().clamp(1.0, 1e6) as usize;
        }
        if out.horizon == 0 || out.horizon > max_h {
            return Err(format!(
                "horizon {} steps is outside 1..={max_h} (limit max_horizon_steps = {max_h})",
                out.horizon
            ));
        }
        if let Some(k) = o.samples {
            out.samples = k as usize;
        }
        let max_k = cfg.limits.max_samples;
        if out.samples == 0 || out.samples > max_k {
            return Err(format!(
                "samples {} is outside 1..={max_k} (limit max_samples = {max_k})",
                out.samples
            ));
        }
        if let Some(r) = o.return_samples {
            out.return_samples = r;
        }
        if let Some(s) = o.seed {
            out.seed = s;
        }
        out.mode = match api::RolloutMode::try_from(o.mode) {
            Ok(api::RolloutMode::Unspecified) => match self.mode {
                RolloutMode::Sampled { .. } => RolloutMode::Sampled {
                    samples: out.samples,
                },
                RolloutMode::Paper { .. } => RolloutMode::Paper {
                    samples: out.samples,
                },
                RolloutMode::Mean => RolloutMode::Mean,
            },
            Ok(api::RolloutMode::Sampled) => RolloutMode::Sampled {
                samples: out.samples,
            },
            Ok(api::RolloutMode::Paper) => RolloutMode::Paper {
                samples: out.samples,
            },
            Ok(api::RolloutMode::Mean) => RolloutMode::Mean,
            Err(_) => return Err(format!("unknown rollout mode {}", o.mode)),
        };
        Ok(out)
    }
}
