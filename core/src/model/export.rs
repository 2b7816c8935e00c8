//! Writes a T-Pose-LSTM as an ONNX file (opset 17) of one step, with the recurrent state as an
//! explicit input and output and the batch dimension symbolic (`B`).
//!
//! Graph, following what measured fastest in tract (`../shared/STACK.md`): per layer
//! `Gemm(input, W_ih, b_ih) + Gemm(h_l, W_hh, b_hh)`, `Split` into the gates, `Sigmoid`/`Tanh`,
//! `Mul`/`Add`; the layers share one set of initializers. No ONNX `LSTM` op, so no state is kept
//! inside the runtime between calls.

use std::path::Path;

use prost::Message;
use tract_onnx::pb::{
    AttributeProto, GraphProto, ModelProto, NodeProto, OperatorSetIdProto, StringStringEntryProto,
    TensorProto, TensorShapeProto, TypeProto, ValueInfoProto, attribute_proto::AttributeType,
    tensor_proto::DataType, tensor_shape_proto::Dimension, tensor_shape_proto::dimension,
    type_proto,
};

use super::PARAMS;
use super::meta::ModelMeta;
use super::weights::LstmWeights;
use crate::error::{Error, Result};

/// The opset the export targets.
pub const OPSET: i64 = 17;

#[derive(Default)]
struct Graph {
    nodes: Vec<NodeProto>,
    inits: Vec<TensorProto>,
    n: usize,
}

impl Graph {
    /// Adds a node with one output, returning the output's name.
    fn op(&mut self, op: &str, inputs: &[&str], attrs: Vec<AttributeProto>) -> String {
        self.n += 1;
        let out = format!("{}_{}", op.to_lowercase(), self.n);
        self.op_to(op, inputs, &[&out], attrs);
        out
    }

    fn op_to(&mut self, op: &str, inputs: &[&str], outputs: &[&str], attrs: Vec<AttributeProto>) {
        self.n += 1;
        self.nodes.push(NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: outputs.iter().map(|s| s.to_string()).collect(),
            name: format!("n{}_{op}", self.n),
            op_type: op.into(),
            attribute: attrs,
            ..Default::default()
        });
    }

    fn floats(&mut self, name: &str, dims: &[usize], data: &[f32]) -> String {
        self.inits.push(TensorProto {
            dims: dims.iter().map(|&d| d as i64).collect(),
            data_type: DataType::Float as i32,
            float_data: data.to_vec(),
            name: name.into(),
            ..Default::default()
        });
        name.into()
    }

    fn ints(&mut self, name: &str, data: &[i64]) -> String {
        self.inits.push(TensorProto {
            dims: vec![data.len() as i64],
            data_type: DataType::Int64 as i32,
            int64_data: data.to_vec(),
            name: name.into(),
            ..Default::default()
        });
        name.into()
    }

    fn scalar_int(&mut self, name: &str, v: i64) -> String {
        self.inits.push(TensorProto {
            dims: vec![],
            data_type: DataType::Int64 as i32,
            int64_data: vec![v],
            name: name.into(),
            ..Default::default()
        });
        name.into()
    }
}

fn attr_int(name: &str, v: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Int as i32,
        i: v,
        ..Default::default()
    }
}

fn tensor_info(name: &str, dims: &[Option<usize>]) -> ValueInfoProto {
    let dim = dims
        .iter()
        .map(|d| Dimension {
            value: Some(match d {
                Some(v) => dimension::Value::DimValue(*v as i64),
                None => dimension::Value::DimParam("B".into()),
            }),
            ..Default::default()
        })
        .collect();
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(type_proto::Tensor {
                elem_type: DataType::Float as i32,
                shape: Some(TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The ONNX model of one step of `w`, carrying `meta` in its `metadata_props`.
pub fn onnx_model(w: &LstmWeights, meta: &ModelMeta) -> Result<ModelProto> {
    w.validate()?;
    let (f, h, l) = (w.input_dim, w.hidden, w.layers);
    let mut g = Graph::default();
    let we = g.floats("embed_w", &[f, h], &w.embed_w);
    let be = g.floats("embed_b", &[h], &w.embed_b);
    let wih = g.floats("cell_w_ih", &[h, 4 * h], &w.w_ih);
    let bih = g.floats("cell_b_ih", &[4 * h], &w.b_ih);
    let whh = g.floats("cell_w_hh", &[h, 4 * h], &w.w_hh);
    let bhh = g.floats("cell_b_hh", &[4 * h], &w.b_hh);
    let wo = g.floats("head_w", &[h, PARAMS], &w.head_w);
    let bo = g.floats("head_b", &[PARAMS], &w.head_b);
    let gate_split = g.ints("gate_split", &[h as i64; 4]);
    let head_split = g.ints("head_split", &[2, 2, 1, 2]);
    let axis0 = g.ints("axis0", &[0]);

    let e = g.op("Gemm", &["features", &we, &be], vec![]);
    let mut input = g.op("Relu", &[&e], vec![]);
    let (mut hs, mut cs) = (Vec::new(), Vec::new());
    for layer in 0..l {
        let idx = g.scalar_int(&format!("layer{layer}"), layer as i64);
        let h_l = g.op("Gather", &["h", &idx], vec![attr_int("axis", 0)]);
        let c_l = g.op("Gather", &["c", &idx], vec![attr_int("axis", 0)]);
        let xi = g.op("Gemm", &[&input, &wih, &bih], vec![]);
        let xh = g.op("Gemm", &[&h_l, &whh, &bhh], vec![]);
        let gates = g.op("Add", &[&xi, &xh], vec![]);
        let names: Vec<String> = (0..4).map(|k| format!("gate{layer}_{k}")).collect();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        g.op_to(
            "Split",
            &[&gates, &gate_split],
            &refs,
            vec![attr_int("axis", 1)],
        );
        let i = g.op("Sigmoid", &[refs[0]], vec![]);
        let fg = g.op("Sigmoid", &[refs[1]], vec![]);
        let gg = g.op("Tanh", &[refs[2]], vec![]);
        let o = g.op("Sigmoid", &[refs[3]], vec![]);
        let fc = g.op("Mul", &[&fg, &c_l], vec![]);
        let ig = g.op("Mul", &[&i, &gg], vec![]);
        let c_new = g.op("Add", &[&fc, &ig], vec![]);
        let tc = g.op("Tanh", &[&c_new], vec![]);
        let h_new = g.op("Mul", &[&o, &tc], vec![]);
        hs.push(g.op("Unsqueeze", &[&h_new, &axis0], vec![]));
        cs.push(g.op("Unsqueeze", &[&c_new, &axis0], vec![]));
        input = h_new;
    }
    let hs: Vec<&str> = hs.iter().map(String::as_str).collect();
    let cs: Vec<&str> = cs.iter().map(String::as_str).collect();
    g.op_to("Concat", &hs, &["h_out"], vec![attr_int("axis", 0)]);
    g.op_to("Concat", &cs, &["c_out"], vec![attr_int("axis", 0)]);
    let raw = g.op("Gemm", &[&input, &wo, &bo], vec![]);
    let parts = ["head_mu", "head_log_sigma", "head_rho", "head_q"];
    g.op_to(
        "Split",
        &[&raw, &head_split],
        &parts,
        vec![attr_int("axis", 1)],
    );
    let sigma = g.op("Exp", &["head_log_sigma"], vec![]);
    let rho = g.op("Tanh", &["head_rho"], vec![]);
    g.op_to(
        "Concat",
        &["head_mu", &sigma, &rho, "head_q"],
        &["params"],
        vec![attr_int("axis", 1)],
    );

    let graph = GraphProto {
        node: g.nodes,
        name: "tpose_lstm_step".into(),
        initializer: g.inits,
        input: vec![
            tensor_info("features", &[None, Some(f)]),
            tensor_info("h", &[Some(l), None, Some(h)]),
            tensor_info("c", &[Some(l), None, Some(h)]),
        ],
        output: vec![
            tensor_info("params", &[None, Some(PARAMS)]),
            tensor_info("h_out", &[Some(l), None, Some(h)]),
            tensor_info("c_out", &[Some(l), None, Some(h)]),
        ],
        doc_string: "One T-Pose-LSTM step: features[B,F], h[L,B,H], c[L,B,H] -> params[B,7] \
                     (mu_x, mu_y, sigma_x, sigma_y, rho, qz, qw), h_out, c_out"
            .into(),
        ..Default::default()
    };
    Ok(ModelProto {
        ir_version: 8,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        producer_name: "tpose".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        graph: Some(graph),
        metadata_props: meta
            .to_props()?
            .into_iter()
            .map(|(key, value)| StringStringEntryProto { key, value })
            .collect(),
        ..Default::default()
    })
}

/// The encoded bytes of [`onnx_model`].
pub fn onnx_bytes(w: &LstmWeights, meta: &ModelMeta) -> Result<Vec<u8>> {
    Ok(onnx_model(w, meta)?.encode_to_vec())
}

/// Writes the model to `path`, creating its folder.
pub fn export_onnx(path: &Path, w: &LstmWeights, meta: &ModelMeta) -> Result<()> {
    let bytes = onnx_bytes(w, meta)?;
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::write(path, bytes).map_err(io)
}

/// Rewrites the metadata of the model file at `from` into `to` (which may be the same path),
/// keeping its graph and weights byte for byte: for fitting afterwards what is fitted on
/// validation (the probability regions) without retraining.
pub fn rewrite_meta(from: &Path, to: &Path, meta: &ModelMeta) -> Result<()> {
    let bytes = std::fs::read(from).map_err(|source| Error::Io {
        path: from.to_path_buf(),
        source,
    })?;
    let mut model = ModelProto::decode(bytes.as_slice()).map_err(|e| Error::Model {
        path: from.display().to_string(),
        msg: format!("not a readable ONNX file ({e})"),
    })?;
    model.metadata_props = meta
        .to_props()?
        .into_iter()
        .map(|(key, value)| StringStringEntryProto { key, value })
        .collect();
    std::fs::write(to, model.encode_to_vec()).map_err(|source| Error::Io {
        path: to.to_path_buf(),
        source,
    })
}
