//! The model's parameters as plain row-major `f32` arrays (`[in, out]` matrices), the form the
//! trainer produces and the exporter writes; with a plain-Rust reference step.

use super::PARAMS;
use super::step::{StepModel, StepOutput};
use crate::error::{Error, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// All weights of a T-Pose-LSTM; matrices are `[in, out]`, row-major.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LstmWeights {
    pub input_dim: usize,
    pub hidden: usize,
    pub layers: usize,
    /// `[F, H]`, `[H]`: the embedding.
    pub embed_w: Vec<f32>,
    pub embed_b: Vec<f32>,
    /// `[H, 4H]`, `[4H]`: the shared cell's input transform (gates i, f, g, o).
    pub w_ih: Vec<f32>,
    pub b_ih: Vec<f32>,
    /// `[H, 4H]`, `[4H]`: the shared cell's recurrent transform.
    pub w_hh: Vec<f32>,
    pub b_hh: Vec<f32>,
    /// `[H, 7]`, `[7]`: the head.
    pub head_w: Vec<f32>,
    pub head_b: Vec<f32>,
}

impl LstmWeights {
    /// Checks that every array has the size its shape says.
    pub fn validate(&self) -> Result<()> {
        let (f, h) = (self.input_dim, self.hidden);
        let want = [
            ("embed_w", self.embed_w.len(), f * h),
            ("embed_b", self.embed_b.len(), h),
            ("w_ih", self.w_ih.len(), h * 4 * h),
            ("b_ih", self.b_ih.len(), 4 * h),
            ("w_hh", self.w_hh.len(), h * 4 * h),
            ("b_hh", self.b_hh.len(), 4 * h),
            ("head_w", self.head_w.len(), h * PARAMS),
            ("head_b", self.head_b.len(), PARAMS),
        ];
        for (name, got, need) in want {
            if got != need {
                return Err(Error::InvalidArgument(format!(
                    "weights {name} has {got} values, expected {need}"
                )));
            }
        }
        if self.layers == 0 || f == 0 || h == 0 {
            return Err(Error::InvalidArgument(
                "layers, input and hidden must be > 0".into(),
            ));
        }
        Ok(())
    }
}

/// y[b, o] = Σ_i x[b, i]·w[i, o] + bias[o]
fn affine(x: &[f32], batch: usize, w: &[f32], bias: &[f32], n_in: usize, n_out: usize) -> Vec<f32> {
    let mut y = Vec::with_capacity(batch * n_out);
    for b in 0..batch {
        y.extend_from_slice(bias);
        let row = &mut y[b * n_out..];
        for i in 0..n_in {
            let xi = x[b * n_in + i];
            for (o, yo) in row[..n_out].iter_mut().enumerate() {
                *yo += xi * w[i * n_out + o];
            }
        }
    }
    y
}

fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + (-v).exp())
}

impl StepModel for LstmWeights {
    fn input_dim(&self) -> usize {
        self.input_dim
    }
    fn layers(&self) -> usize {
        self.layers
    }
    fn hidden(&self) -> usize {
        self.hidden
    }

    /// The reference step, in plain loops: slow, but the definition the faster ones must match.
    fn step(&self, x: &[f32], batch: usize, h: &[f32], c: &[f32]) -> Result<StepOutput> {
        let (f, hd, l) = (self.input_dim, self.hidden, self.layers);
        if x.len() != batch * f || h.len() != l * batch * hd || c.len() != h.len() {
            return Err(Error::Inference(
                "step input sizes do not match the model".into(),
            ));
        }
        let mut input: Vec<f32> = affine(x, batch, &self.embed_w, &self.embed_b, f, hd)
            .into_iter()
            .map(|v| v.max(0.0))
            .collect();
        let (mut h_out, mut c_out) = (vec![0.0; h.len()], vec![0.0; c.len()]);
        for layer in 0..l {
            let off = layer * batch * hd;
            let hl = &h[off..off + batch * hd];
            let gi = affine(&input, batch, &self.w_ih, &self.b_ih, hd, 4 * hd);
            let gh = affine(hl, batch, &self.w_hh, &self.b_hh, hd, 4 * hd);
            for b in 0..batch {
                for j in 0..hd {
                    let g = |k: usize| gi[b * 4 * hd + k * hd + j] + gh[b * 4 * hd + k * hd + j];
                    let (i, fg, gg, o) = (sigmoid(g(0)), sigmoid(g(1)), g(2).tanh(), sigmoid(g(3)));
                    let cn = fg * c[off + b * hd + j] + i * gg;
                    c_out[off + b * hd + j] = cn;
                    h_out[off + b * hd + j] = o * cn.tanh();
                }
            }
            input = h_out[off..off + batch * hd].to_vec();
        }
        let mut params = affine(&input, batch, &self.head_w, &self.head_b, hd, PARAMS);
        for p in params.chunks_mut(PARAMS) {
            p[2] = p[2].exp();
            p[3] = p[3].exp();
            p[4] = p[4].tanh();
        }
        Ok(StepOutput {
            params,
            h: h_out.into(),
            c: c_out.into(),
        })
    }
}

/// Initial weights, a function of the seed alone: uniform ±1/√fan_in (as PyTorch's LSTM), the
/// forget gate's bias at 1 so that early training remembers, and a zero head whose bias makes the
/// untrained model constant velocity with constant heading and σ = 5 cm: training starts from
/// the baseline and can only learn corrections to it.
pub fn init_weights(input_dim: usize, hidden: usize, layers: usize, seed: u64) -> LstmWeights {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut uniform = |n: usize, fan_in: usize| -> Vec<f32> {
        let k = 1.0 / (fan_in as f32).sqrt();
        (0..n).map(|_| rng.random_range(-k..k)).collect()
    };
    let h = hidden;
    let mut b_ih = uniform(4 * h, h);
    for v in &mut b_ih[h..2 * h] {
        *v = 1.0;
    }
    LstmWeights {
        input_dim,
        hidden,
        layers,
        embed_w: uniform(input_dim * h, input_dim),
        embed_b: uniform(h, input_dim),
        w_ih: uniform(h * 4 * h, h),
        b_ih,
        w_hh: uniform(h * 4 * h, h),
        b_hh: vec![0.0; 4 * h],
        head_w: vec![0.0; h * PARAMS],
        head_b: vec![0.0, 0.0, 0.05f32.ln(), 0.05f32.ln(), 0.0, 0.0, 1.0],
    }
}
