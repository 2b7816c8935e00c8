//! An ensemble of trained T-Pose-LSTMs as one T-Pose-LSTM: the members' hidden units side by
//! side (block-diagonal cell weights), the head the mean of the members' heads. So the ensemble
//! is an ordinary step model, exported, served and evaluated like any other, and its raw head
//! outputs are the members' mean: μ the mean correction, σ their geometric mean, ρ and the yaw
//! through the mean of their pre-activations. Each member is fed the ensemble's own rollout.

use std::path::Path;

use prost::Message;
use tract_onnx::pb::{ModelProto, TensorProto, tensor_proto::DataType};

use super::PARAMS;
use super::meta::ModelMeta;
use super::weights::LstmWeights;
use crate::error::{Error, Result};

/// The weights and metadata of a model file written by this project's exporter.
pub fn read_weights(path: &Path) -> Result<(LstmWeights, ModelMeta)> {
    let source = path.display().to_string();
    let err = |msg: String| Error::Model {
        path: source.clone(),
        msg,
    };
    let bytes = std::fs::read(path).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let proto = ModelProto::decode(bytes.as_slice())
        .map_err(|e| err(format!("not a readable ONNX file ({e})")))?;
    let props = proto
        .metadata_props
        .iter()
        .map(|p| (p.key.clone(), p.value.clone()))
        .collect();
    let meta = ModelMeta::from_props(&source, &props)?;
    let graph = proto
        .graph
        .as_ref()
        .ok_or_else(|| err("the ONNX file has no graph".into()))?;
    let tensor = |name: &str| -> Result<Vec<f32>> {
        let t = graph
            .initializer
            .iter()
            .find(|t| t.name == name)
            .ok_or_else(|| err(format!("no initializer {name}: not a tpose step model")))?;
        floats(t).ok_or_else(|| err(format!("initializer {name} is not float32")))
    };
    let w = LstmWeights {
        input_dim: meta.features.dim(),
        hidden: meta.hidden,
        layers: meta.layers,
        embed_w: tensor("embed_w")?,
        embed_b: tensor("embed_b")?,
        w_ih: tensor("cell_w_ih")?,
        b_ih: tensor("cell_b_ih")?,
        w_hh: tensor("cell_w_hh")?,
        b_hh: tensor("cell_b_hh")?,
        head_w: tensor("head_w")?,
        head_b: tensor("head_b")?,
    };
    w.validate().map_err(|e| err(e.to_string()))?;
    Ok((w, meta))
}

/// A float32 initializer's values, from `float_data` or little-endian `raw_data`.
fn floats(t: &TensorProto) -> Option<Vec<f32>> {
    if t.data_type != DataType::Float as i32 {
        return None;
    }
    if !t.float_data.is_empty() {
        return Some(t.float_data.clone());
    }
    let raw = t.raw_data.chunks_exact(4);
    (raw.remainder().is_empty()).then(|| {
        raw.map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect()
    })
}

/// One model whose step is the members' mean (see the module's comment). The members must have
/// the same input, hidden size and layers.
pub fn ensemble(members: &[LstmWeights]) -> Result<LstmWeights> {
    let first = members
        .first()
        .ok_or_else(|| Error::InvalidArgument("an ensemble needs at least one member".into()))?;
    let (f, h, l) = (first.input_dim, first.hidden, first.layers);
    for (i, m) in members.iter().enumerate() {
        m.validate()?;
        if (m.input_dim, m.hidden, m.layers) != (f, h, l) {
            return Err(Error::InvalidArgument(format!(
                "ensemble member {i} has input {}, hidden {}, layers {}; member 0 has {f}, {h}, {l}",
                m.input_dim, m.hidden, m.layers
            )));
        }
    }
    let n = members.len();
    let nh = n * h;
    let mut w = LstmWeights {
        input_dim: f,
        hidden: nh,
        layers: l,
        embed_w: vec![0.0; f * nh],
        embed_b: vec![0.0; nh],
        w_ih: vec![0.0; nh * 4 * nh],
        b_ih: vec![0.0; 4 * nh],
        w_hh: vec![0.0; nh * 4 * nh],
        b_hh: vec![0.0; 4 * nh],
        head_w: vec![0.0; nh * PARAMS],
        head_b: vec![0.0; PARAMS],
    };
    let scale = 1.0 / n as f32;
    for (k, m) in members.iter().enumerate() {
        let off = k * h;
        for i in 0..f {
            w.embed_w[i * nh + off..i * nh + off + h]
                .copy_from_slice(&m.embed_w[i * h..(i + 1) * h]);
        }
        w.embed_b[off..off + h].copy_from_slice(&m.embed_b);
        // Gate g of member k's unit u is column g·NH + k·H + u; its inputs are rows k·H + ….
        for g in 0..4 {
            let (src, dst) = (g * h, g * nh + off);
            w.b_ih[dst..dst + h].copy_from_slice(&m.b_ih[src..src + h]);
            w.b_hh[dst..dst + h].copy_from_slice(&m.b_hh[src..src + h]);
            for r in 0..h {
                let (from, to) = (r * 4 * h + src, (off + r) * 4 * nh + dst);
                w.w_ih[to..to + h].copy_from_slice(&m.w_ih[from..from + h]);
                w.w_hh[to..to + h].copy_from_slice(&m.w_hh[from..from + h]);
            }
        }
        for r in 0..h {
            for p in 0..PARAMS {
                w.head_w[(off + r) * PARAMS + p] = m.head_w[r * PARAMS + p] * scale;
            }
        }
        for p in 0..PARAMS {
            w.head_b[p] += m.head_b[p] * scale;
        }
    }
    Ok(w)
}

/// Writes the ensemble of the model files `members` to `out`. The members must agree on what
/// the server reads (features and their statistics, Δt, layers, hidden size, horizon); the
/// ensemble has no fitted regions or σ scale yet (`tpose-train calibrate` fits them) and its
/// validation metrics are the members' mean until they are measured again.
pub fn write_ensemble(members: &[&Path], out: &Path) -> Result<ModelMeta> {
    let read: Vec<(LstmWeights, ModelMeta)> = members
        .iter()
        .map(|p| read_weights(p))
        .collect::<Result<_>>()?;
    let (_, first) = read
        .first()
        .ok_or_else(|| Error::InvalidArgument("an ensemble needs at least one member".into()))?;
    for (path, (_, m)) in members.iter().zip(&read).skip(1) {
        let same = m.features == first.features
            && m.dt == first.dt
            && m.trained_horizon == first.trained_horizon
            && m.trained_obs == first.trained_obs;
        if !same {
            return Err(Error::Model {
                path: path.display().to_string(),
                msg: format!(
                    "its features, Δt or horizon differ from {}'s: not an ensemble member",
                    members[0].display()
                ),
            });
        }
    }
    let weights: Vec<LstmWeights> = read.iter().map(|(w, _)| w.clone()).collect();
    let w = ensemble(&weights)?;
    let n = read.len() as f64;
    let mean = |f: &dyn Fn(&ModelMeta) -> f64| read.iter().map(|(_, m)| f(m)).sum::<f64>() / n;
    let mut meta = first.clone();
    meta.hidden = w.hidden;
    meta.sigma_scale = 1.0;
    meta.regions = None;
    meta.validation.ade = mean(&|m| m.validation.ade);
    meta.validation.fde = mean(&|m| m.validation.fde);
    meta.validation.coverage_1sigma = None;
    meta.validation.coverage_2sigma = None;
    let names: Vec<String> = members.iter().map(|p| p.display().to_string()).collect();
    meta.training = std::collections::BTreeMap::from([
        ("ensemble_of".to_string(), names.join(",")),
        (
            "validation".to_string(),
            "the members' mean ADE / FDE".to_string(),
        ),
    ]);
    super::export_onnx(out, &w, &meta)?;
    Ok(meta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::StepModel;

    fn member(seed: u64) -> LstmWeights {
        crate::train::init_weights(4, 8, 2, seed)
    }

    /// The ensemble's step is the members' steps side by side: its state holds theirs, its raw
    /// head output their mean (μ the mean, σ the geometric mean).
    #[test]
    fn an_ensemble_steps_its_members_and_averages_their_heads() {
        let members = [member(1), member(2), member(3)];
        let ens = ensemble(&members).unwrap();
        let (b, h, l) = (2, 8, 2);
        let x: Vec<f32> = (0..b * 4).map(|i| (i as f32 * 0.37).sin()).collect();
        let state = |k: usize| -> Vec<f32> {
            (0..l * b * h)
                .map(|i| ((i + 7 * k) as f32 * 0.11).cos() * 0.5)
                .collect()
        };
        // The ensemble's state [L, B, 3H] holds member k's [L, B, H] at columns k·H…
        let mut eh = vec![0.0f32; l * b * 3 * h];
        let mut ec = eh.clone();
        for k in 0..3 {
            for lb in 0..l * b {
                eh[lb * 3 * h + k * h..lb * 3 * h + (k + 1) * h]
                    .copy_from_slice(&state(k)[lb * h..(lb + 1) * h]);
                ec[lb * 3 * h + k * h..lb * 3 * h + (k + 1) * h]
                    .copy_from_slice(&state(k + 3)[lb * h..(lb + 1) * h]);
            }
        }
        let out = ens.step(&x, b, &eh, &ec).unwrap();
        let outs: Vec<_> = (0..3)
            .map(|k| members[k].step(&x, b, &state(k), &state(k + 3)).unwrap())
            .collect();
        for row in 0..b {
            let p = |o: &crate::model::StepOutput, j: usize| o.params[row * PARAMS + j];
            for j in 0..PARAMS {
                let got = p(&out, j);
                let want = match j {
                    2 | 3 => outs.iter().map(|o| p(o, j).ln()).sum::<f32>() / 3.0,
                    4 => outs.iter().map(|o| p(o, j).atanh()).sum::<f32>() / 3.0,
                    _ => outs.iter().map(|o| p(o, j)).sum::<f32>() / 3.0,
                };
                let got = match j {
                    2 | 3 => got.ln(),
                    4 => got.atanh(),
                    _ => got,
                };
                assert!(
                    (got - want).abs() < 1e-5,
                    "row {row} param {j}: {got} vs {want}"
                );
            }
        }
        for k in 0..3 {
            for lb in 0..l * b {
                let part = &out.h[lb * 3 * h + k * h..lb * 3 * h + (k + 1) * h];
                for (a, e) in part.iter().zip(&outs[k].h[lb * h..(lb + 1) * h]) {
                    assert!((a - e).abs() < 1e-6);
                }
            }
        }
    }

    #[test]
    fn members_of_different_shapes_are_refused() {
        let other = crate::train::init_weights(4, 16, 2, 1);
        let e = ensemble(&[member(1), other]).unwrap_err().to_string();
        assert!(e.contains("member 1 has input 4, hidden 16"), "{e}");
        assert!(ensemble(&[]).is_err());
    }
}
