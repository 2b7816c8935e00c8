//! Mini-batches of seq2seq examples as time-major tensors, with the binary mask over padded
//! steps (the paper's variable-length training).

use burn::tensor::{Device, Tensor, TensorData};

use crate::features::FeatureSpec;
use crate::pose::{Pose, wrap_angle};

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
            for (d, v) in spec
                .target(&seq[i - 1], &seq[i], &seq[i + 1])
                .iter()
                .enumerate()
            {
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

/// `seq` rotated by `angle` about its first pose: positions and headings alike.
pub fn rotated(seq: &[Pose], angle: f64) -> Vec<Pose> {
    let Some(o) = seq.first() else {
        return Vec::new();
    };
    let (s, c) = angle.sin_cos();
    seq.iter()
        .map(|p| {
            let (dx, dy) = (p.x - o.x, p.y - o.y);
            Pose::new(
                p.t,
                o.x + c * dx - s * dy,
                o.y + s * dx + c * dy,
                wrap_angle(p.yaw + angle),
            )
        })
        .collect()
}

/// The input tensor `[T, B, F]` alone of full-length examples (for parity checks).
pub fn batch_inputs(spec: &FeatureSpec, seqs: &[&[Pose]], t: usize, device: &Device) -> Tensor<3> {
    let lens = vec![t; seqs.len()];
    make_batch(spec, seqs, &lens, t, device).x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_keeps_shape_and_turns_headings() {
        let seq = [
            Pose::new(0.0, 1.0, 1.0, 0.0),
            Pose::new(0.4, 2.0, 1.0, 0.0),
            Pose::new(0.8, 2.0, 3.0, 1.5),
        ];
        let r = rotated(&seq, std::f64::consts::FRAC_PI_2);
        assert_eq!((r[0].x, r[0].y), (1.0, 1.0));
        assert!((r[1].x - 1.0).abs() < 1e-12 && (r[1].y - 2.0).abs() < 1e-12);
        let d = |a: &Pose, b: &Pose| (a.x - b.x).hypot(a.y - b.y);
        assert!((d(&r[1], &r[2]) - d(&seq[1], &seq[2])).abs() < 1e-12);
        assert!((r[2].yaw - wrap_angle(1.5 + std::f64::consts::FRAC_PI_2)).abs() < 1e-12);
        assert_eq!(r[2].t, 0.8);
    }
}
