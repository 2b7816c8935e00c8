//! An exported model loaded through tract: optimized plans behind an `Arc`, shared by every
//! caller (two with a symbolic batch, for small and large batches, and one per batch size up to
//! [`EXACT_BATCHES`]); each call runs a plan state with the recurrent state passed in explicitly,
//! so no state is ever shared between tracks (tract issue #2157 bites reused states).

mod profile;

pub use profile::NodeTime;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use prost::Message;
use tract_onnx::prelude::*;

use super::PARAMS;
use super::meta::ModelMeta;
use super::plans::{EXACT_BATCHES, PlanChoice, Products, WHOLE_PRODUCTS_BELOW, optimized};
use super::step::{BatchState, StepModel, StepOutput};
use crate::error::{Error, Result};

/// Idle states kept per plan (a few per inference thread).
const IDLE_STATES: usize = 8;

/// One optimized plan and its idle states, reused across calls to save their allocation. Every
/// call passes the whole recurrent state as inputs, and the graph has no stateful op, so a reused
/// state carries nothing from one call (or track) to the next. A state goes back to the thread
/// that last ran it: tract keeps a session's packed operands in a per-thread cache ("a session
/// moved to another thread just starts cold there"), and its scratch is warm in that core.
#[derive(Debug)]
struct Plan {
    runnable: Arc<TypedRunnableModel>,
    idle: std::sync::Mutex<Vec<(std::thread::ThreadId, TypedSimpleState)>>,
}

/// A model's plans, one per range of batch sizes ([`Plans::for_batch`]).
#[derive(Debug)]
struct Plans {
    /// `exact[b - 1]` runs batch `b`, for `1 <= b <= EXACT_BATCHES` (whole products).
    exact: Vec<Plan>,
    /// Symbolic batch, whole products: the batches between (none for a [`PlanChoice::Only`]).
    whole: Option<Plan>,
    /// Symbolic batch, wide products cut per slice: from [`WHOLE_PRODUCTS_BELOW`] rows (every
    /// batch for a [`PlanChoice::Only`], with its products).
    cut: Plan,
}

impl Plans {
    fn for_batch(&self, batch: usize) -> &Plan {
        let exact = batch.checked_sub(1).and_then(|i| self.exact.get(i));
        let whole = self.whole.as_ref().filter(|_| batch < WHOLE_PRODUCTS_BELOW);
        exact.or(whole).unwrap_or(&self.cut)
    }
}

/// A loaded, checked, optimized model.
#[derive(Debug, Clone)]
pub struct TractModel {
    plans: Arc<Plans>,
    pub meta: ModelMeta,
    /// Where it came from, for messages.
    pub source: String,
}

impl TractModel {
    /// Loads `path`: refuses a file that is not ONNX, is truncated, lacks tpose metadata, or whose
    /// graph does not have the step model's inputs and outputs.
    pub fn load(path: &Path) -> Result<TractModel> {
        Self::load_with(path, PlanChoice::BySize)
    }

    /// As [`TractModel::load`], with the given plans.
    pub fn load_with(path: &Path, plans: PlanChoice) -> Result<TractModel> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes_with(&path.display().to_string(), &bytes, plans)
    }

    /// As [`TractModel::load`], from the bytes of a file; `source` names it in errors.
    pub fn from_bytes(source: &str, bytes: &[u8]) -> Result<TractModel> {
        Self::from_bytes_with(source, bytes, PlanChoice::BySize)
    }

    fn from_bytes_with(source: &str, bytes: &[u8], choice: PlanChoice) -> Result<TractModel> {
        let err = |msg: String| Error::Model {
            path: source.into(),
            msg,
        };
        let proto = tract_onnx::pb::ModelProto::decode(bytes)
            .map_err(|e| err(format!("not a readable ONNX file ({e})")))?;
        if proto.graph.is_none() {
            return Err(err("the ONNX file has no graph".into()));
        }
        let props: BTreeMap<String, String> = proto
            .metadata_props
            .iter()
            .map(|p| (p.key.clone(), p.value.clone()))
            .collect();
        let meta = ModelMeta::from_props(source, &props)?;
        let (f, l, h) = (meta.features.dim(), meta.layers, meta.hidden);
        let graph = proto.graph.as_ref().map(|g| {
            let names = |v: &[tract_onnx::pb::ValueInfoProto]| {
                v.iter().map(|i| i.name.clone()).collect::<Vec<_>>()
            };
            (names(&g.input), names(&g.output))
        });
        let want_in = ["features", "h", "c"];
        let want_out = ["params", "h_out", "c_out"];
        match &graph {
            Some((i, o)) if i == &want_in && o == &want_out => {}
            Some((i, o)) => {
                return Err(err(format!(
                    "graph inputs {i:?} and outputs {o:?} are not the step model's {want_in:?} → {want_out:?}"
                )));
            }
            None => return Err(err("the ONNX file has no graph".into())),
        }
        // Parsed once; each plan optimises its own copy.
        let parsed = tract_onnx::onnx()
            .model_for_proto_model(&proto)
            .map_err(|e| err(format!("tract cannot load the graph: {e:#}")))?;
        let optimize = |batch: Option<usize>, products: Products| {
            let typed = match batch {
                Some(b) => parsed
                    .clone()
                    .with_input_fact(0, f32::fact([b, f]).into())?
                    .with_input_fact(1, f32::fact([l, b, h]).into())?
                    .with_input_fact(2, f32::fact([l, b, h]).into())?
                    .into_typed()?,
                None => {
                    let typed = parsed.clone().into_typed()?;
                    // Without it tract cannot prove that a [B, H] operand has more than a few
                    // elements and keeps its generic element-wise Add/Mul: 2.5× slower per step.
                    typed.symbols.add_assertion("B >= 1")?;
                    typed
                }
            };
            Ok::<_, TractError>(Plan {
                runnable: optimized(typed, products)?.into_runnable()?,
                idle: std::sync::Mutex::new(Vec::new()),
            })
        };
        let plan = |batch, products| {
            optimize(batch, products)
                .map_err(|e| err(format!("tract cannot load the graph: {e:#}")))
        };
        let plans = match choice {
            PlanChoice::BySize => Plans {
                exact: (1..=EXACT_BATCHES)
                    .map(|b| plan(Some(b), Products::Whole))
                    .collect::<Result<_>>()?,
                whole: Some(plan(None, Products::Whole)?),
                cut: plan(None, Products::CutWide)?,
            },
            PlanChoice::Only(products) => Plans {
                exact: Vec::new(),
                whole: None,
                cut: plan(None, products)?,
            },
        };
        let model = TractModel {
            plans: Arc::new(plans),
            meta,
            source: source.into(),
        };
        // A batch through every plan proves the shapes the metadata claims.
        for b in (1..=EXACT_BATCHES + 1).chain([WHOLE_PRODUCTS_BELOW]) {
            let out = model
                .step(
                    &vec![0.0; b * f],
                    b,
                    &vec![0.0; b * l * h],
                    &vec![0.0; b * l * h],
                )
                .map_err(|e| err(format!("a test step of batch {b} failed: {e}")))?;
            if out.params.iter().any(|v| !v.is_finite()) {
                return Err(err("a test step gave non-finite outputs".into()));
            }
        }
        Ok(model)
    }
}

fn tensor(shape: &[usize], data: &[f32]) -> Result<TValue> {
    Tensor::from_shape(shape, data)
        .map(IntoTValue::into_tvalue)
        .map_err(|e| Error::Inference(e.to_string()))
}

fn values(v: &TValue, want: usize, what: &str) -> Result<Vec<f32>> {
    // A contiguous slice: one memcpy (an ndarray iterator over dynamic dims is far slower).
    let plain = v
        .try_as_plain_ram()
        .map_err(|e| Error::Inference(format!("{what}: {e}")))?;
    let slice = plain
        .as_slice::<f32>()
        .map_err(|e| Error::Inference(format!("{what}: {e}")))?;
    if slice.len() != want {
        return Err(Error::Inference(format!(
            "{what} has {} values, expected {want}",
            slice.len()
        )));
    }
    Ok(slice.to_vec())
}

impl StepModel for TractModel {
    fn input_dim(&self) -> usize {
        self.meta.features.dim()
    }
    fn layers(&self) -> usize {
        self.meta.layers
    }
    fn hidden(&self) -> usize {
        self.meta.hidden
    }

    fn step(&self, features: &[f32], batch: usize, h: &[f32], c: &[f32]) -> Result<StepOutput> {
        self.run(features, batch, [h, c], [None, None])
    }

    fn step_on(
        &self,
        features: &[f32],
        batch: usize,
        h: &BatchState,
        c: &BatchState,
    ) -> Result<StepOutput> {
        let shape = [self.layers(), batch, self.hidden()];
        self.run(
            features,
            batch,
            [h, c],
            [h.as_tensor(&shape), c.as_tensor(&shape)],
        )
    }
}

impl TractModel {
    /// One step from the state's values, or from tensors of the step's shape where a state
    /// already is one (`written`, read as it is).
    fn run(
        &self,
        features: &[f32],
        batch: usize,
        [h, c]: [&[f32]; 2],
        [h_written, c_written]: [Option<TValue>; 2],
    ) -> Result<StepOutput> {
        let (f, l, hd) = (self.input_dim(), self.layers(), self.hidden());
        let state = l * batch * hd;
        if batch == 0 || features.len() != batch * f || h.len() != state || c.len() != state {
            return Err(Error::Inference(format!(
                "step sizes: features {} (want {}), h {} and c {} (want {state})",
                features.len(),
                batch * f,
                h.len(),
                c.len()
            )));
        }
        let state_in = |values: &[f32], written: Option<TValue>| {
            written.map_or_else(|| tensor(&[l, batch, hd], values), Ok)
        };
        let inputs = tvec![
            tensor(&[batch, f], features)?,
            state_in(h, h_written)?,
            state_in(c, c_written)?,
        ];
        let plan = self.plans.for_batch(batch);
        let me = std::thread::current().id();
        let pooled = plan.idle.lock().ok().and_then(|mut v| {
            let i = v.iter().position(|(t, _)| *t == me)?;
            Some(v.swap_remove(i).1)
        });
        let mut plan_state = match pooled {
            Some(s) => s,
            None => plan
                .runnable
                .spawn()
                .map_err(|e| Error::Inference(format!("{e:#}")))?,
        };
        let out = plan_state
            .run(inputs)
            .map_err(|e| Error::Inference(format!("{e:#}")))?;
        if let Ok(mut v) = plan.idle.lock() {
            // Threads come and go (tokio's blocking pool): the oldest state makes room.
            if v.len() >= IDLE_STATES {
                v.remove(0);
            }
            v.push((me, plan_state));
        }
        let [params, h_out, c_out]: [TValue; 3] = out
            .into_iter()
            .collect::<Vec<_>>()
            .try_into()
            .map_err(|o: Vec<TValue>| {
                Error::Inference(format!("{} outputs, expected 3", o.len()))
            })?;
        Ok(StepOutput {
            params: values(&params, batch * PARAMS, "params")?,
            h: state_out(h_out, state, "h_out")?,
            c: state_out(c_out, state, "c_out")?,
        })
    }
}

/// A state output kept as the tensor tract wrote, once it is known to hold `want` f32 values.
fn state_out(v: TValue, want: usize, what: &str) -> Result<BatchState> {
    let n = v.len();
    match BatchState::from_tensor(v) {
        Some(s) if n == want => Ok(s),
        _ => Err(Error::Inference(format!(
            "{what} is not {want} f32 values ({n} values)"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_differ_from_tracts_usual_one() {
        // If tract renamed the pass these plans leave out or wrap, all three would be alike: say
        // so here rather than lose the speed without notice.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default.onnx");
        let load = |choice| TractModel::load_with(&path, choice).unwrap();
        let nodes = |p: &Plan| p.runnable.model().nodes().len();
        let by_size = load(PlanChoice::BySize);
        let usual = load(PlanChoice::Only(Products::TractUsual));
        let whole = by_size.plans.whole.as_ref().map_or(0, nodes);
        let (cut, usual) = (nodes(&by_size.plans.cut), nodes(&usual.plans.cut));
        // Whole products: no cuts at all; the cut plan: the gates cut, the head whole.
        assert!(
            0 < whole && whole < cut && cut < usual,
            "nodes: whole {whole}, cut {cut}, tract's usual {usual}"
        );
    }
}

#[cfg(test)]
mod batch_invariance {
    use super::*;

    /// Row 0's outputs, as bits, when it is stepped in a batch of `n` rows (the other rows
    /// varied by `salt`).
    fn row0(m: &TractModel, n: usize, salt: u32) -> Vec<u32> {
        let (f, l, hd) = (m.input_dim(), m.layers(), m.hidden());
        let val = |i: usize, r: usize| {
            let s = if r == 0 { 0 } else { salt };
            (((i * 7919 + r * 104_729 + s as usize * 31) % 1000) as f32 / 500.0) - 1.0
        };
        let x: Vec<f32> = (0..n * f).map(|i| val(i % f, i / f)).collect();
        let mut h = vec![0f32; l * n * hd];
        let mut c = vec![0f32; l * n * hd];
        for li in 0..l {
            for r in 0..n {
                for k in 0..hd {
                    h[(li * n + r) * hd + k] = val(k + 1000, r) * 0.5;
                    c[(li * n + r) * hd + k] = val(k + 2000, r);
                }
            }
        }
        let o = m.step(&x, n, &h, &c).unwrap();
        let mut bits: Vec<u32> = o.params[..7].iter().map(|v| v.to_bits()).collect();
        let hs: &[f32] = &o.h;
        bits.extend((0..l).flat_map(|li| hs[li * n * hd..][..hd].iter().map(|v| v.to_bits())));
        bits
    }

    #[test]
    fn a_rows_outputs_do_not_depend_on_its_batch() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default.onnx");
        let m = TractModel::load(&path).unwrap();
        let want = row0(&m, 20, 1);
        let mut differ = Vec::new();
        for n in [
            1, 2, 3, 7, 8, 16, 19, 20, 21, 40, 64, 100, 127, 128, 129, 200, 256, 300, 1024,
        ] {
            for salt in [1, 2] {
                if row0(&m, n, salt) != want {
                    differ.push((n, salt));
                }
            }
        }
        assert!(
            differ.is_empty(),
            "batch sizes whose row 0 differs: {differ:?}"
        );
    }
}
