//! Mini-batches of seq2seq examples as time-major tensors, with the binary mask over padded
//! steps (the paper's variable-length training).

use burn::tensor::{Device, Tensor, TensorData};

use tpose_core::features::FeatureSpec;
use tpose_core::pose::Pose;

/// A batch: inputs `[T, B, F]`, targets `[T, B, 4]`, mask `[T, B]`.
#[derive(Debug)]
pub struct Batch {
    pub x: Tensor<3>,
    pub y: Tensor<3>,
    pub mask: Tensor<2>,
}

/// Builds a batch from pose slices of `t + spec.min_history()` poses each; example i uses its
/// first `lens[i]` steps (≤ t), the rest is padding with mask 0.
pub fn make_batch(
    spec: &FeatureSpec,
    seqs: &[&[Pose]],
    lens: &[usize],
    t: usize,
    device: &Device,
) -> Batch {
    let (b, f) = (seqs.len(), spec.dim());
    let m = spec.min_history();
    let mut x = vec![0.0f32; t * b * f];
    let mut y = vec![0.0f32; t * b * 4];
    let mut mask = vec![0.0f32; t * b];
    for (j, (seq, &len)) in seqs.iter().zip(lens).enumerate() {
        for s in 0..len.min(t) {
            let i = m - 1 + s; // ≥ 1: every step has a predecessor
            let at = s * b + j;
            spec.encode_into(&seq[..=i], &mut x[at * f..(at + 1) * f]);
            for (d, v) in spec.target(&seq[..=i], &seq[i + 1]).iter().enumerate() {
                y[at * 4 + d] = *v as f32;
            }
            mask[at] = 1.0;
        }
    }
    Batch {
        x: Tensor::from_data(TensorData::new(x, [t, b, f]), device),
        y: Tensor::from_data(TensorData::new(y, [t, b, 4]), device),
        mask: Tensor::from_data(TensorData::new(mask, [t, b]), device),
    }
}

/// The input tensor `[T, B, F]` alone of full-length examples (for parity checks).
pub fn batch_inputs(spec: &FeatureSpec, seqs: &[&[Pose]], t: usize, device: &Device) -> Tensor<3> {
    let lens = vec![t; seqs.len()];
    make_batch(spec, seqs, &lens, t, device).x
}
