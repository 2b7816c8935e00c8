//! Predictors by name, as `tpose-train eval --predictor` and the benchmark take them.

use super::{ConstantPosition, ConstantVelocity, LstmPredictor, MeanVelocity, Predictor};
use crate::error::{Error, Result};

/// `cvK`, or `cvK@R` (the mean of the last K displacements, with jitter gate R); `None` when
/// `spec` is not of that form.
fn mean_velocity(spec: &str) -> Option<Result<Box<dyn Predictor>>> {
    let rest = spec.strip_prefix("cv")?;
    let (k, gate) = match rest.split_once('@') {
        Some((k, r)) => (k, Some(r)),
        None => (rest, None),
    };
    let window = k.parse::<usize>().ok()?;
    if !(1..=50).contains(&window) {
        return Some(Err(Error::InvalidArgument(format!(
            "predictor `{spec}`: K of cvK must be 1 to 50"
        ))));
    }
    let gate = match gate.map(str::parse::<f64>) {
        None => None,
        Some(Ok(g)) if (-1.0..=1.0).contains(&g) => Some(g),
        Some(_) => {
            return Some(Err(Error::InvalidArgument(format!(
                "predictor `{spec}`: R of cvK@R must be a correlation in [-1, 1]"
            ))));
        }
    };
    Some(Ok(Box::new(MeanVelocity { window, gate })))
}

/// The predictor a command line names: `cv` (constant velocity), `cvK` (the mean of the last K
/// displacements), `cvK@R` (that mean behind the jitter gate R), `static` (constant position) or
/// a `MODEL.onnx` file.
pub fn by_name(spec: &str) -> Result<Box<dyn Predictor>> {
    if let Some(p) = mean_velocity(spec) {
        return p;
    }
    match spec {
        "cv" => Ok(Box::new(ConstantVelocity)),
        "static" => Ok(Box::new(ConstantPosition)),
        path if path.ends_with(".onnx") => {
            Ok(Box::new(LstmPredictor::load(std::path::Path::new(path))?))
        }
        other => Err(Error::InvalidArgument(format!(
            "unknown predictor `{other}`: expected cv, cvK (the mean of the last K ≤ 50 displacements), cvK@R (with jitter gate R), static or a MODEL.onnx file"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_give_their_predictors_and_bad_ones_say_why() {
        let name = |s: &str| by_name(s).map(|p| p.name()).map_err(|e| e.to_string());
        assert!(name("cv").is_ok() && name("static").is_ok() && name("cv4").is_ok());
        assert!(name("cv6@-0.05").is_ok());
        let err = |s: &str| name(s).err().unwrap_or_default();
        assert!(err("cv0").contains("1 to 50"), "{}", err("cv0"));
        assert!(err("cv4@2").contains("[-1, 1]"), "{}", err("cv4@2"));
        assert!(err("cvx").contains("unknown predictor"), "{}", err("cvx"));
        assert!(err("/nonexistent/model.onnx").contains("model.onnx"));
    }
}
