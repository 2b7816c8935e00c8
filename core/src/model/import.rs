//! The inverse of [`super::export`]: a tpose ONNX file's weights and metadata, for fine-tuning a
//! shipped model (`tpose-train train --init MODEL.onnx`).

use std::collections::BTreeMap;
use std::path::Path;

use prost::Message;
use tract_onnx::pb::{ModelProto, tensor_proto::DataType};

use super::PARAMS;
use super::meta::ModelMeta;
use super::weights::LstmWeights;
use crate::error::{Error, Result};

/// Reads the weights and metadata of a model file the exporter wrote.
pub fn import_onnx(path: &Path) -> Result<(LstmWeights, ModelMeta)> {
    let source = path.display().to_string();
    let err = |msg: String| Error::Model {
        path: source.clone(),
        msg,
    };
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let model = ModelProto::decode(bytes.as_slice())
        .map_err(|e| err(format!("not a readable ONNX file ({e})")))?;
    let props: BTreeMap<String, String> = model
        .metadata_props
        .iter()
        .map(|p| (p.key.clone(), p.value.clone()))
        .collect();
    let meta = ModelMeta::from_props(&source, &props)?;
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| err("the ONNX file has no graph".into()))?;
    let tensor = |name: &str, len: usize| -> Result<Vec<f32>> {
        let t = graph
            .initializer
            .iter()
            .find(|t| t.name == name)
            .ok_or_else(|| err(format!("no initializer `{name}`: not a tpose export")))?;
        if t.data_type != DataType::Float as i32 {
            return Err(err(format!("initializer `{name}` is not float")));
        }
        let data: Vec<f32> = if !t.float_data.is_empty() {
            t.float_data.clone()
        } else {
            t.raw_data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect()
        };
        if data.len() != len {
            return Err(err(format!(
                "initializer `{name}` has {} values, the metadata's shape {len}",
                data.len()
            )));
        }
        Ok(data)
    };
    let (f, h, l) = (meta.features.dim(), meta.hidden, meta.layers);
    let w = LstmWeights {
        input_dim: f,
        hidden: h,
        layers: l,
        embed_w: tensor("embed_w", f * h)?,
        embed_b: tensor("embed_b", h)?,
        w_ih: tensor("cell_w_ih", h * 4 * h)?,
        b_ih: tensor("cell_b_ih", 4 * h)?,
        w_hh: tensor("cell_w_hh", h * 4 * h)?,
        b_hh: tensor("cell_b_hh", 4 * h)?,
        head_w: tensor("head_w", h * PARAMS)?,
        head_b: tensor("head_b", PARAMS)?,
    };
    w.validate()?;
    Ok((w, meta))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shipped_model_reads_back_as_it_was_exported() -> Result<()> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default.onnx");
        let (w, meta) = import_onnx(&path)?;
        let again = super::super::export::onnx_bytes(&w, &meta)?;
        let tmp = std::env::temp_dir().join(format!("tpose-import-{}.onnx", std::process::id()));
        std::fs::write(&tmp, &again).map_err(|source| Error::Io {
            path: tmp.clone(),
            source,
        })?;
        let (w2, meta2) = import_onnx(&tmp)?;
        let _ = std::fs::remove_file(&tmp);
        assert_eq!((w2, meta2), (w, meta));
        Ok(())
    }
}
