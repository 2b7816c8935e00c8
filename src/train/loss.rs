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
