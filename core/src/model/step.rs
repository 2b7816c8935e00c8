//! The interface of one batched model step, with the recurrent state passed in and out
//! explicitly (the caller owns it; nothing is kept between calls).

use std::ops::Deref;

use tract_onnx::prelude::{TValue, Tensor};

use crate::error::Result;

/// One of a batch's recurrent states (h or c), `[L, B, H]` row-major: plain values, or the tensor
/// a tract step wrote, which the next step of a rollout reads as it is instead of copying it out
/// and in again (at 256-1024 rows those four copies were 1-2 % of a step).
#[derive(Clone)]
pub enum BatchState {
    Values(Vec<f32>),
    /// A contiguous f32 tensor (checked where it is made).
    Tensor(TValue),
}

impl BatchState {
    /// The tensor a step wrote, if it holds f32 values (`None`: it would not read as a state).
    pub fn from_tensor(t: TValue) -> Option<BatchState> {
        plain(&t)?;
        Some(BatchState::Tensor(t))
    }

    /// The tensor to feed a step as `shape`, if this state already is one of that shape.
    pub fn as_tensor(&self, shape: &[usize]) -> Option<TValue> {
        match self {
            BatchState::Tensor(t) if t.shape() == shape => Some(t.clone()),
            _ => None,
        }
    }
}

impl Deref for BatchState {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        match self {
            BatchState::Values(v) => v,
            // Checked in `from_tensor`; an empty slice would fail every size check downstream.
            BatchState::Tensor(t) => plain(t).unwrap_or(&[]),
        }
    }
}

fn plain(t: &Tensor) -> Option<&[f32]> {
    t.try_as_plain_ram().ok()?.as_slice::<f32>().ok()
}

impl From<Vec<f32>> for BatchState {
    fn from(v: Vec<f32>) -> BatchState {
        BatchState::Values(v)
    }
}

impl PartialEq for BatchState {
    fn eq(&self, other: &BatchState) -> bool {
        **self == **other
    }
}

impl std::fmt::Debug for BatchState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

/// The result of one step for a batch of B tracks.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// `[B, 7]` row-major: μx, μy, σx, σy, ρ, qz, qw.
    pub params: Vec<f32>,
    /// `[L, B, H]`.
    pub h: BatchState,
    /// `[L, B, H]`.
    pub c: BatchState,
}

/// A model that advances B independent tracks by one step.
pub trait StepModel: Send + Sync {
    fn input_dim(&self) -> usize;
    fn layers(&self) -> usize;
    fn hidden(&self) -> usize;
    /// `features` `[B, F]`, `h` and `c` `[L, B, H]`, all row-major.
    fn step(&self, features: &[f32], batch: usize, h: &[f32], c: &[f32]) -> Result<StepOutput>;

    /// [`StepModel::step`] from the state a step returned, which a model may read as it is (a
    /// rollout's every step after the first). The default reads it as values.
    fn step_on(
        &self,
        features: &[f32],
        batch: usize,
        h: &BatchState,
        c: &BatchState,
    ) -> Result<StepOutput> {
        self.step(features, batch, h, c)
    }

    /// Multiply-accumulates of one step of one row: embedding F·H, each of the L layers
    /// (H + H)·4H, the head H·7 (biases and element-wise work not counted).
    fn macs_per_row(&self) -> usize {
        let (f, l, h) = (self.input_dim(), self.layers(), self.hidden());
        f * h + l * 2 * h * 4 * h + h * super::PARAMS
    }

    /// Length of one track's state (h or c): L·H.
    fn state_len(&self) -> usize {
        self.layers() * self.hidden()
    }

    /// A point between two pieces of the caller's own work, where it holds no lock: whoever
    /// hands out the cores may give the caller's core to another client's waiting part here
    /// ([`super::Cores::checkpoint`]). The default does nothing.
    fn checkpoint(&self) {}
}
