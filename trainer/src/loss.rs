//! The paper's loss: bivariate Gaussian negative log-likelihood of the next position, plus the L2
//! distance between predicted and true quaternion parts (qz, qw), over unmasked steps. (The
//! 0.005·‖W‖² term is the optimizer's weight decay.)

use burn::tensor::{Tensor, activation};

/// ln(2π): the constant of the bivariate normal log-density.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Mean loss over the unmasked steps; `raw` `[T, B, 7]` from [`super::net::TPoseNet::forward_seq`],
/// `target` `[T, B, 4]` (Δx, Δy, qz, qw), `mask` `[T, B]` (1 for real steps, 0 for padding).
/// `yaw_weight` 0 drops the quaternion term (the `2d` variant).
pub fn sequence_loss(
    raw: Tensor<3>,
    target: Tensor<3>,
    mask: Tensor<2>,
    yaw_weight: f64,
) -> Tensor<1> {
    let [t, b, _] = raw.dims();
    let col = |x: &Tensor<3>, i: usize| x.clone().narrow(2, i, 1).reshape([t, b]);
    let (mx, my, lsx, lsy, r) = (
        col(&raw, 0),
        col(&raw, 1),
        col(&raw, 2),
        col(&raw, 3),
        col(&raw, 4),
    );
    let (tx, ty) = (col(&target, 0), col(&target, 1));
    let rho = activation::tanh(r).clamp(-0.999, 0.999);
    let zx = (tx - mx) / lsx.clone().exp();
    let zy = (ty - my) / lsy.clone().exp();
    let one_m = rho.clone().square().neg().add_scalar(1.0);
    let z = zx.clone().square() + zy.clone().square() - (zx * zy * rho).mul_scalar(2.0);
    let nll = (lsx + lsy + one_m.clone().log().mul_scalar(0.5) + z / one_m.mul_scalar(2.0))
        .add_scalar(LN_2PI);
    let mut per_step = nll;
    if yaw_weight > 0.0 {
        let dq =
            (col(&raw, 5) - col(&target, 2)).square() + (col(&raw, 6) - col(&target, 3)).square();
        per_step = per_step + dq.mul_scalar(yaw_weight);
    }
    let n = mask.clone().sum().clamp_min(1.0);
    (per_step * mask).sum() / n
}

/// The same loss for one step in plain f64, the definition the tensor version is tested against.
pub fn step_loss(raw: &[f64; 7], target: &[f64; 4], yaw_weight: f64) -> f64 {
    let (sx, sy, rho) = (
        raw[2].exp(),
        raw[3].exp(),
        raw[4].tanh().clamp(-0.999, 0.999),
    );
    let (zx, zy) = ((target[0] - raw[0]) / sx, (target[1] - raw[1]) / sy);
    let om = 1.0 - rho * rho;
    let z = zx * zx + zy * zy - 2.0 * rho * zx * zy;
    // −ln N(x; μ, Σ) with |Σ| = σx²σy²(1 − ρ²).
    let nll = LN_2PI + (sx * sy).ln() + 0.5 * om.ln() + z / (2.0 * om);
    nll + yaw_weight * ((raw[5] - target[2]).powi(2) + (raw[6] - target[3]).powi(2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};
    use nalgebra::{Matrix2, Vector2};

    /// −ln N(x; μ, Σ) straight from the density, independent of the loss code.
    fn density_nll(mu: [f64; 2], sx: f64, sy: f64, rho: f64, x: [f64; 2]) -> f64 {
        let cov = Matrix2::new(sx * sx, rho * sx * sy, rho * sx * sy, sy * sy);
        let d = Vector2::new(x[0] - mu[0], x[1] - mu[1]);
        let inv = cov.try_inverse().unwrap_or_else(Matrix2::identity);
        (2.0 * std::f64::consts::PI).ln()
            + 0.5 * cov.determinant().ln()
            + 0.5 * (d.transpose() * inv * d)[(0, 0)]
    }

    #[test]
    fn loss_of_a_known_gaussian() {
        // Standard normal, one metre off: ln 2π + 1/2.
        let l = step_loss(
            &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            &[1.0, 0.0, 0.0, 1.0],
            1.0,
        );
        assert!((l - (LN_2PI + 0.5)).abs() < 1e-12, "{l}");
        // Correlated, scaled, with a quaternion error of (0.1, −0.2): adds 0.05.
        let raw = [0.2, -0.1, 0.5, -0.3, 0.4, 0.1, 0.8];
        let x = [0.5, 0.3];
        let want = density_nll([0.2, -0.1], 0.5f64.exp(), (-0.3f64).exp(), 0.4f64.tanh(), x) + 0.05;
        let got = step_loss(&raw, &[x[0], x[1], 0.0, 1.0], 1.0);
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }

    fn tensor3(v: Vec<f32>, shape: [usize; 3], d: &Device) -> Tensor<3> {
        Tensor::from_data(TensorData::new(v, shape), d)
    }

    #[test]
    fn tensor_loss_matches_the_reference_and_ignores_padding() {
        let d = Device::flex();
        // T = 2 steps, B = 1; step 2 is padding filled with garbage.
        let raw = vec![
            0.2, -0.1, 0.5, -0.3, 0.4, 0.1, 0.8, 9.0, -9.0, 5.0, 5.0, 3.0, 7.0, 7.0,
        ];
        let tgt = vec![0.5, 0.3, 0.0, 1.0, 100.0, 100.0, 1.0, 0.0];
        let loss = |mask: Vec<f32>| {
            let m = Tensor::<2>::from_data(TensorData::new(mask, [2, 1]), &d);
            let v: f32 = sequence_loss(
                tensor3(raw.clone(), [2, 1, 7], &d),
                tensor3(tgt.clone(), [2, 1, 4], &d),
                m,
                1.0,
            )
            .into_scalar();
            f64::from(v)
        };
        let want = step_loss(
            &[0.2, -0.1, 0.5, -0.3, 0.4, 0.1, 0.8],
            &[0.5, 0.3, 0.0, 1.0],
            1.0,
        );
        let masked = loss(vec![1.0, 0.0]);
        assert!((masked - want).abs() < 1e-5, "{masked} vs {want}");
        assert!(
            (loss(vec![1.0, 1.0]) - masked).abs() > 1.0,
            "the padded step would count"
        );
    }
}
