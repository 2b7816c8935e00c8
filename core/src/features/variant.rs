//! What a model reads ([`Variant`]: the paper's three inputs) and how positions enter it
//! ([`PositionMode`]); both are named in every model's metadata.

use crate::error::{Error, Result};

/// Which observation the model reads (the paper's Social-LSTM-without-pooling, Pose-LSTM and
/// T-Pose-LSTM inputs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Variant {
    #[serde(rename = "2d")]
    TwoD,
    #[serde(rename = "pose")]
    Pose,
    #[serde(rename = "tpose")]
    TPose,
}

/// How positions enter the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PositionMode {
    Absolute,
    Relative,
    Heading,
}

impl Variant {
    pub fn parse(s: &str) -> Result<Variant> {
        match s {
            "2d" => Ok(Variant::TwoD),
            "pose" => Ok(Variant::Pose),
            "tpose" => Ok(Variant::TPose),
            _ => Err(Error::InvalidArgument(format!(
                "unknown variant `{s}`: expected 2d, pose or tpose"
            ))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Variant::TwoD => "2d",
            Variant::Pose => "pose",
            Variant::TPose => "tpose",
        }
    }
}

impl PositionMode {
    pub fn parse(s: &str) -> Result<PositionMode> {
        match s {
            "absolute" => Ok(PositionMode::Absolute),
            "relative" => Ok(PositionMode::Relative),
            "heading" => Ok(PositionMode::Heading),
            _ => Err(Error::InvalidArgument(format!(
                "unknown position mode `{s}`: expected absolute, relative or heading"
            ))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            PositionMode::Absolute => "absolute",
            PositionMode::Relative => "relative",
            PositionMode::Heading => "heading",
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::fmt::Display for PositionMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
