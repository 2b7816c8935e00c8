//! How tract optimises a plan of the step model: whole products, wide products cut per slice, or
//! tract's own choice ([`Products`]), and which of them a loaded model runs ([`PlanChoice`]).

use tract_onnx::prelude::*;
use tract_onnx::tract_core::ops::array::Slice;
use tract_onnx::tract_core::optim::{Optimizer, OptimizerSession, TypedPass};

/// Batches up to this size run on plans built for their exact size. With whole products (below)
/// only a single row gains (AMD EPYC Zen 3, one process: 10.4 µs against 12.5 on the symbolic
/// plan; 2-4 rows 20-21 µs against 14-19): the steps of a mean-mode rollout of one track.
pub const EXACT_BATCHES: usize = 1;

/// Batches below this many rows run on plans whose products all stay whole; from here on the
/// gate products are cut into one per gate ([`Products::CutWide`]), which saves copying the gates
/// out of one wide product but costs fixed time per operation. For `default` on an AMD EPYC
/// Zen 3 (one process, alternating, medians): 20 rows 71 against 80 µs, 50 82 against 84, 100
/// 151 against 152, 150 level (214), 200-1024 rows 1-4 % slower (1024: 1465 against 1406);
/// `default-h128` and `default-l3` level at 100 rows, 0.5-4 % slower from 160. Every plan agrees
/// with the reference step (`trainer/tests/model.rs`).
pub const WHOLE_PRODUCTS_BELOW: usize = 128;

/// In plans for large batches, products whose sliced output is narrower than this stay whole.
/// tract cuts every product whose consumers are all slices into one product per slice; for the
/// gates (4 × hidden columns) that saves copying them out of one wide product, but the head's
/// 7 columns become four products of 1-2 columns, each with its own packing of h. Keeping the
/// head whole: `default` at 1024 rows 1406 against 1440 µs and, another time, 1133-1148 against
/// 1178-1211 (medians; 768 rows 1047 against 1088), `default-h128` 4193 against 4287 (AMD EPYC
/// Zen 3, one process, alternating).
const MIN_CUT_WIDTH: usize = 16;

/// How a plan's products meet the slices after them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Products {
    /// Never cut: fewer, larger operations (small batches).
    Whole,
    /// Cut into one product per slice where the product is at least [`MIN_CUT_WIDTH`] wide.
    CutWide,
    /// tract's own optimisation: every product whose consumers are all slices is cut.
    TractUsual,
}

/// Which plans a model runs: the server's choice by batch size, or one kind of products for every
/// batch (to time the plans against each other: `TPOSE_STEP_PLANS` in `benches/step/main.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanChoice {
    /// [`EXACT_BATCHES`] exact-size plans, whole products below [`WHOLE_PRODUCTS_BELOW`] rows,
    /// wide products cut from there.
    BySize,
    /// One symbolic plan for every batch.
    Only(Products),
}

impl PlanChoice {
    /// The names `benches/step/main.rs` takes (`TPOSE_STEP_PLANS`): by-size, whole, cut-wide, tract.
    pub fn parse(name: &str) -> Option<PlanChoice> {
        match name {
            "by-size" => Some(PlanChoice::BySize),
            "whole" => Some(PlanChoice::Only(Products::Whole)),
            "cut-wide" => Some(PlanChoice::Only(Products::CutWide)),
            "tract" => Some(PlanChoice::Only(Products::TractUsual)),
            _ => None,
        }
    }
}

/// tract's full optimisation, with its declutter pass `PushSliceUp` (found by its `Debug` form,
/// the only handle tract gives) left out or wrapped in [`CutWideOnly`]. If a tract version
/// renames the pass, the plan is simply tract's usual one, which
/// `plans_differ_from_tracts_usual_one` then reports.
pub(super) fn optimized(mut typed: TypedModel, products: Products) -> TractResult<TypedModel> {
    let cut_wide = match products {
        Products::TractUsual => return typed.into_optimized(),
        Products::Whole => false,
        Products::CutWide => true,
    };
    let is_slice_pass = |pass: &dyn TypedPass| format!("{pass:?}") == "PushSliceUp";
    let mut declutter = Optimizer::declutter();
    declutter.passes = std::mem::take(&mut declutter.passes)
        .into_iter()
        .filter_map(|p| match (is_slice_pass(p.as_ref()), cut_wide) {
            (false, _) => Some(p),
            (true, true) => Some(Box::new(CutWideOnly(p)) as Box<dyn TypedPass>),
            (true, false) => None,
        })
        .collect();
    declutter.session().optimize(&mut typed)?;
    typed.optimize()?;
    Ok(typed)
}

/// tract's `PushSliceUp`, refusing the patches that would cut a product narrower than
/// [`MIN_CUT_WIDTH`]. A refusal ends the pass: it walks the graph in evaluation order, one patch
/// at a time, and the head, the one narrow product, comes after every gate.
#[derive(Debug, Clone)]
struct CutWideOnly(Box<dyn TypedPass>);

impl TypedPass for CutWideOnly {
    fn reset(&mut self) -> TractResult<()> {
        self.0.reset()
    }

    fn next(
        &mut self,
        session: &mut OptimizerSession,
        model: &TypedModel,
    ) -> TractResult<Option<TypedModelPatch>> {
        let Some(patch) = self.0.next(session, model)? else {
            return Ok(None);
        };
        // The patch replaces the outputs of the slices (its shunts) with the cut products'.
        let mut narrow = false;
        for outlet in patch.shunts.keys() {
            let node = model.node(outlet.node);
            if let (Some(slice), Some(input)) = (node.op_as::<Slice>(), node.inputs.first()) {
                let width = model.outlet_fact(*input)?.shape.get(slice.axis).cloned();
                narrow |= width.is_some_and(|w| w.to_i64().is_ok_and(|w| w < MIN_CUT_WIDTH as i64));
            }
        }
        Ok((!narrow).then_some(patch))
    }
}
