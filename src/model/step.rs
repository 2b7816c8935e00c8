//! The interface of one batched model step, with the recurrent state passed in and out
//! explicitly (the caller owns it; nothing is kept between calls).

use crate::error::Result;

/// The result of one step for a batch of B tracks.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// `[B, 7]` row-major: μx, μy, σx, σy, ρ, qz, qw.
    pub params: Vec<f32>,
    /// `[L, B, H]`.
    pub h: Vec<f32>,
    /// `[L, B, H]`.
    pub c: Vec<f32>,
}

/// A model that advances B independent tracks by one step.
pub trait StepModel: Send + Sync {
    fn input_dim(&self) -> usize;
    fn layers(&self) -> usize;
    fn hidden(&self) -> usize;
    /// `features` `[B, F]`, `h` and `c` `[L, B, H]`, all row-major.
    fn step(&self, features: &[f32], batch: usize, h: &[f32], c: &[f32]) -> Result<StepOutput>;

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
}
