//! Where a step's time goes in tract: every node of the plan a batch runs, timed over many steps
//! (`TPOSE_STEP_PROFILE` in `benches/step/main.rs`), to set beside onnxruntime's own profiler
//! (`benches/peer/ort_profile.py`).

use std::collections::BTreeMap;
use std::time::Instant;

use tract_onnx::prelude::*;
use tract_onnx::tract_core::plan::eval;

use super::{TractModel, tensor};
use crate::error::{Error, Result};

/// One node of a plan and its median time per step.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeTime {
    pub name: String,
    /// The op as tract names it (`OptMatMul`, `Sigmoid`, …).
    pub op: String,
    /// What tract says of the op (for a product: its kernel and shapes).
    pub info: String,
    pub median_us: f64,
}

impl TractModel {
    /// Runs `steps` steps of `batch` rows on the plan the server would use and returns every
    /// node's median time, in evaluation order. The timer adds about a microsecond a node, so the
    /// sum is a little over the step's own time.
    pub fn profile(&self, batch: usize, steps: usize) -> Result<Vec<NodeTime>> {
        let (f, l, h) = (self.meta.features.dim(), self.meta.layers, self.meta.hidden);
        let ramp = |n: usize, scale: f32| -> Vec<f32> {
            (0..n).map(|i| ((i % 7) as f32 - 3.0) * scale).collect()
        };
        let inputs = tvec![
            tensor(&[batch, f], &ramp(batch * f, 0.3))?,
            tensor(&[l, batch, h], &ramp(l * batch * h, 0.05))?,
            tensor(&[l, batch, h], &ramp(l * batch * h, 0.05))?,
        ];
        let plan = self.plans.for_batch(batch);
        let fail = |e: TractError| Error::Inference(format!("{e:#}"));
        let mut state = plan.runnable.spawn().map_err(fail)?;
        let mut times: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        for _ in 0..steps.max(1) {
            state
                .run_plan_with_eval(inputs.clone(), |ctx, op_state, node, input| {
                    let t = Instant::now();
                    let out = eval(ctx, op_state, node, input);
                    let us = t.elapsed().as_secs_f64() * 1e6;
                    times.entry(node.id).or_default().push(us);
                    out
                })
                .map_err(fail)?;
        }
        let model = plan.runnable.model();
        Ok(times
            .into_iter()
            .map(|(id, mut t)| {
                t.sort_by(f64::total_cmp);
                let node = model.node(id);
                NodeTime {
                    name: node.name.clone(),
                    op: node.op().name().to_string(),
                    info: node.op().info().map(|i| i.join("; ")).unwrap_or_default(),
                    median_us: t[t.len() / 2],
                }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_node_of_the_plan_is_timed() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default.onnx");
        let m = TractModel::load(&path).unwrap();
        for batch in [1, 20, 256] {
            let nodes = m.profile(batch, 3).unwrap();
            // Every node the plan evaluates, once each (constants are not evaluated).
            let order = m.plans.for_batch(batch).runnable.order_without_consts();
            assert_eq!(nodes.len(), order.len(), "batch {batch}: {nodes:?}");
            assert!(
                nodes
                    .iter()
                    .all(|n| n.median_us.is_finite() && n.median_us >= 0.0)
            );
            // The gate products are the step's bulk: at least one is timed, and takes time.
            let products = nodes.iter().filter(|n| n.op.contains("MatMul"));
            assert!(products.clone().count() >= 1, "batch {batch}: {nodes:?}");
            assert!(products.map(|n| n.median_us).sum::<f64>() > 0.0);
        }
    }
}
