//! What a model file says about itself in ONNX `metadata_props`: everything the server needs and
//! nothing it must guess. Each key is `tpose.<name>`; structured values are JSON.

use std::collections::BTreeMap;

use crate::error::{Error, Result};
use crate::features::FeatureSpec;
use crate::region::{RegionCalibration, RegionRadii};

/// Version of this metadata layout.
pub const META_VERSION: u32 = 1;

/// Validation metrics measured when the model was trained.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ValidationMetrics {
    pub windows: usize,
    pub obs: usize,
    pub pred: usize,
    pub ade: f64,
    pub fde: f64,
    pub aede_deg: Option<f64>,
    pub coverage_1sigma: Option<f64>,
    pub coverage_2sigma: Option<f64>,
}

/// One data file a model was trained or validated on: its path relative to the data root
/// (`$TPOSE_DATA`), so that the model says what it saw wherever it runs, and its content's digest.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DataFile {
    pub path: String,
    pub sha256: String,
}

/// The model's description.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModelMeta {
    pub meta_version: u32,
    /// Step of the model (s).
    pub dt: f64,
    pub features: FeatureSpec,
    pub layers: usize,
    pub hidden: usize,
    /// The prediction horizon (steps) the model was validated on.
    pub trained_horizon: usize,
    /// Observed steps of the validation windows.
    pub trained_obs: usize,
    /// Predicted σx, σy are multiplied by this before sampling (fitted on validation windows so
    /// that the 2σ coverage is calibrated; 1 when not fitted).
    pub sigma_scale: f64,
    /// The sampled prediction's calibrated 1σ / 2σ regions per step, fitted on validation
    /// windows; absent in models fitted before them (the Gaussian's ellipses are stated then).
    pub regions: Option<RegionCalibration>,
    /// What it was trained on and validated on: data sets by their paths relative to the data
    /// root, never a machine's absolute paths.
    pub data: String,
    pub split: String,
    /// Every data file behind `data` and `split`, with its sha256; empty in files made before.
    #[serde(default)]
    pub data_files: Vec<DataFile>,
    pub validation: ValidationMetrics,
    /// Anything else worth keeping (seed, epochs, loss); informational.
    pub training: BTreeMap<String, String>,
}

impl ModelMeta {
    /// The radii of predicted step `step`'s 1σ / 2σ regions for a person last seen at `speed`
    /// (m/s), whose history the jitter gate smoothed or not: the fitted ones, or a Gaussian's
    /// without them.
    pub fn region_radii(&self, step: usize, speed: f64, smoothed: bool) -> RegionRadii {
        self.regions
            .as_ref()
            .map_or(RegionRadii::GAUSSIAN, |c| c.radii(step, speed, smoothed))
    }

    /// The speed class of the regions [`ModelMeta::region_radii`] picks (the scope of online
    /// calibration); by [`crate::region::SPEED_EDGES`] without fitted regions.
    pub fn region_class(&self, speed: f64, smoothed: bool) -> u8 {
        self.regions.as_ref().map_or_else(
            || crate::region::speed_class(speed),
            |c| c.class_index(speed, smoothed),
        )
    }

    /// The key/value pairs written into the ONNX file.
    pub fn to_props(&self) -> Result<Vec<(String, String)>> {
        let mut props = vec![
            ("tpose.meta_version".into(), self.meta_version.to_string()),
            ("tpose.dt".into(), self.dt.to_string()),
            ("tpose.variant".into(), self.features.variant.name().into()),
            (
                "tpose.position_mode".into(),
                self.features.position_mode.name().into(),
            ),
            (
                "tpose.feature_spec_version".into(),
                self.features.version.to_string(),
            ),
            ("tpose.features".into(), json(&self.features)?),
            ("tpose.layers".into(), self.layers.to_string()),
            ("tpose.hidden".into(), self.hidden.to_string()),
            (
                "tpose.trained_horizon".into(),
                self.trained_horizon.to_string(),
            ),
            ("tpose.trained_obs".into(), self.trained_obs.to_string()),
            ("tpose.sigma_scale".into(), self.sigma_scale.to_string()),
            ("tpose.data".into(), self.data.clone()),
            ("tpose.split".into(), self.split.clone()),
            ("tpose.validation".into(), json(&self.validation)?),
            ("tpose.training".into(), json(&self.training)?),
        ];
        if let Some(r) = &self.regions {
            props.push(("tpose.regions".into(), json(r)?));
        }
        if !self.data_files.is_empty() {
            props.push(("tpose.data_files".into(), json(&self.data_files)?));
        }
        Ok(props)
    }

    /// Reads and checks the metadata of a model file; `path` names it in errors.
    pub fn from_props(path: &str, props: &BTreeMap<String, String>) -> Result<ModelMeta> {
        let err = |msg: String| Error::Model {
            path: path.into(),
            msg,
        };
        let get = |k: &str| {
            props.get(&format!("tpose.{k}")).ok_or_else(|| {
                err(format!(
                    "metadata `tpose.{k}` is missing: not a tpose model, or a damaged one"
                ))
            })
        };
        let num = |k: &str| -> Result<f64> {
            get(k)?
                .parse::<f64>()
                .map_err(|_| err(format!("metadata `tpose.{k}` is not a number")))
        };
        let count = |k: &str| -> Result<usize> {
            get(k)?
                .parse::<usize>()
                .map_err(|_| err(format!("metadata `tpose.{k}` is not a count")))
        };
        let from_json = |k: &str| -> Result<serde_json::Value> {
            serde_json::from_str(get(k)?).map_err(|e| err(format!("metadata `tpose.{k}`: {e}")))
        };
        let meta_version = count("meta_version")? as u32;
        if meta_version != META_VERSION {
            return Err(err(format!(
                "metadata version {meta_version}, this build reads {META_VERSION}"
            )));
        }
        let features: FeatureSpec = serde_json::from_value(from_json("features")?)
            .map_err(|e| err(format!("metadata `tpose.features`: {e}")))?;
        features.validate().map_err(|e| err(e.to_string()))?;
        let meta = ModelMeta {
            meta_version,
            dt: num("dt")?,
            features,
            layers: count("layers")?,
            hidden: count("hidden")?,
            trained_horizon: count("trained_horizon")?,
            trained_obs: count("trained_obs")?,
            sigma_scale: num("sigma_scale")?,
            regions: match props.get("tpose.regions") {
                None => None,
                Some(_) => Some(
                    serde_json::from_value(from_json("regions")?)
                        .map_err(|e| err(format!("metadata `tpose.regions`: {e}")))?,
                ),
            },
            data: get("data")?.clone(),
            split: get("split")?.clone(),
            data_files: match props.get("tpose.data_files") {
                None => Vec::new(),
                Some(_) => serde_json::from_value(from_json("data_files")?)
                    .map_err(|e| err(format!("metadata `tpose.data_files`: {e}")))?,
            },
            validation: serde_json::from_value(from_json("validation")?)
                .map_err(|e| err(format!("metadata `tpose.validation`: {e}")))?,
            training: serde_json::from_value(from_json("training")?)
                .map_err(|e| err(format!("metadata `tpose.training`: {e}")))?,
        };
        if !(meta.dt.is_finite() && meta.dt > 0.0) {
            return Err(err(format!("dt {} is not a positive step", meta.dt)));
        }
        if !(meta.sigma_scale.is_finite() && meta.sigma_scale > 0.0) {
            return Err(err(format!(
                "sigma_scale {} is not positive",
                meta.sigma_scale
            )));
        }
        if let Some(r) = &meta.regions {
            r.validate()
                .map_err(|e| err(format!("metadata `tpose.regions`: {e}")))?;
        }
        if meta.layers == 0 || meta.hidden == 0 || meta.trained_horizon == 0 {
            return Err(err("layers, hidden and trained_horizon must be > 0".into()));
        }
        Ok(meta)
    }
}

/// Serialises a metadata value to JSON.
fn json<T: serde::Serialize>(v: &T) -> Result<String> {
    serde_json::to_string(v).map_err(|e| Error::InvalidArgument(e.to_string()))
}
