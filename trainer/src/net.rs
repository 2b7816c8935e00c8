//! The T-Pose-LSTM network in burn, for training: an embedding, one LSTM cell applied as L stacked
//! layers sharing its weights, a head to the 7 Gaussian-and-quaternion outputs. It converts to and
//! from [`LstmWeights`], the form the exporter writes.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData, activation};

use tpose_core::model::{LstmWeights, PARAMS};

/// The network; matrices are `[in, out]` as in [`LstmWeights`].
#[derive(Module, Debug)]
pub struct TPoseNet {
    embed: Linear,
    w_ih: Linear,
    w_hh: Linear,
    head: Linear,
    #[module(skip)]
    layers: usize,
    #[module(skip)]
    hidden: usize,
}

fn linear(w: &[f32], b: &[f32], n_in: usize, n_out: usize, device: &Device) -> Linear {
    Linear {
        weight: Param::from_data(TensorData::new(w.to_vec(), [n_in, n_out]), device),
        bias: Some(Param::from_data(
            TensorData::new(b.to_vec(), [n_out]),
            device,
        )),
    }
}

pub(crate) fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

impl TPoseNet {
    pub fn from_weights(w: &LstmWeights, device: &Device) -> Self {
        let h = w.hidden;
        TPoseNet {
            embed: linear(&w.embed_w, &w.embed_b, w.input_dim, h, device),
            w_ih: linear(&w.w_ih, &w.b_ih, h, 4 * h, device),
            w_hh: linear(&w.w_hh, &w.b_hh, h, 4 * h, device),
            head: linear(&w.head_w, &w.head_b, h, PARAMS, device),
            layers: w.layers,
            hidden: h,
        }
    }

    pub fn to_weights(&self) -> LstmWeights {
        let bias = |l: &Linear| l.bias.as_ref().map(|b| values(b.val())).unwrap_or_default();
        let input_dim = self.embed.weight.val().dims()[0];
        LstmWeights {
            input_dim,
            hidden: self.hidden,
            layers: self.layers,
            embed_w: values(self.embed.weight.val()),
            embed_b: bias(&self.embed),
            w_ih: values(self.w_ih.weight.val()),
            b_ih: bias(&self.w_ih),
            w_hh: values(self.w_hh.weight.val()),
            b_hh: bias(&self.w_hh),
            head_w: values(self.head.weight.val()),
            head_b: bias(&self.head),
        }
    }

    /// One cell update of a batch: `(h, c)` `[B, H]` → `(h', c')`; `xi` is the input transform
    /// already applied.
    fn cell(&self, xi: Tensor<2>, h: Tensor<2>, c: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let gates = xi + self.w_hh.forward(h);
        let hd = self.hidden;
        let i = activation::sigmoid(gates.clone().narrow(1, 0, hd));
        let f = activation::sigmoid(gates.clone().narrow(1, hd, hd));
        let g = activation::tanh(gates.clone().narrow(1, 2 * hd, hd));
        let o = activation::sigmoid(gates.narrow(1, 3 * hd, hd));
        let c = f * c + i * g;
        let h = o * activation::tanh(c.clone());
        (h, c)
    }

    /// One step from an explicit state, with the head's outputs transformed as the exported model
    /// gives them: `x` `[B, F]`, `h`/`c` `[L, B, H]` → `(params [B, 7], h', c')`.
    pub fn step(
        &self,
        x: Tensor<2>,
        h: Tensor<3>,
        c: Tensor<3>,
    ) -> (Tensor<2>, Tensor<3>, Tensor<3>) {
        let [_, b, hd] = h.dims();
        let mut input = activation::relu(self.embed.forward(x));
        let (mut hs, mut cs) = (Vec::new(), Vec::new());
        for l in 0..self.layers {
            let hl = h.clone().narrow(0, l, 1).reshape([b, hd]);
            let cl = c.clone().narrow(0, l, 1).reshape([b, hd]);
            let (hn, cn) = self.cell(self.w_ih.forward(input), hl, cl);
            hs.push(hn.clone());
            cs.push(cn);
            input = hn;
        }
        let raw = self.head.forward(input);
        let params = Tensor::cat(
            vec![
                raw.clone().narrow(1, 0, 2),
                raw.clone().narrow(1, 2, 2).exp(),
                activation::tanh(raw.clone().narrow(1, 4, 1)),
                raw.narrow(1, 5, 2),
            ],
            1,
        );
        (params, Tensor::stack(hs, 0), Tensor::stack(cs, 0))
    }

    /// One step of the stacked cell on per-layer states `h[l]`, `c[l]` `[B, H]` (updated in
    /// place): `x` `[B, F]` → raw head outputs `[B, 7]`, as [`TPoseNet::forward_seq`] gives them.
    pub(super) fn raw_step(
        &self,
        x: Tensor<2>,
        h: &mut [Tensor<2>],
        c: &mut [Tensor<2>],
    ) -> Tensor<2> {
        let mut input = activation::relu(self.embed.forward(x));
        for l in 0..self.layers {
            let (hn, cn) = self.cell(self.w_ih.forward(input), h[l].clone(), c[l].clone());
            h[l] = hn.clone();
            c[l] = cn;
            input = hn;
        }
        self.head.forward(input)
    }

    pub(super) fn layers(&self) -> usize {
        self.layers
    }

    pub(super) fn hidden(&self) -> usize {
        self.hidden
    }

    /// Runs whole sequences from a zero state: `x` `[T, B, F]` → raw head outputs `[T, B, 7]`
    /// (μx, μy, log σx, log σy, atanh-space ρ, qz, qw).
    pub fn forward_seq(&self, x: Tensor<3>) -> Tensor<3> {
        let [t, b, f] = x.dims();
        let hd = self.hidden;
        let device = x.device();
        let e = activation::relu(self.embed.forward(x.reshape([t * b, f])));
        // The first layer's input transform for every step at once: fewer, larger ops.
        let xi0 = self.w_ih.forward(e).reshape([t, b, 4 * hd]);
        let mut h: Vec<Tensor<2>> = (0..self.layers)
            .map(|_| Tensor::zeros([b, hd], &device))
            .collect();
        let mut c: Vec<Tensor<2>> = h.clone();
        let mut tops = Vec::with_capacity(t);
        for s in 0..t {
            let mut xi = xi0.clone().narrow(0, s, 1).reshape([b, 4 * hd]);
            for l in 0..self.layers {
                let (hn, cn) = self.cell(xi.clone(), h[l].clone(), c[l].clone());
                h[l] = hn.clone();
                c[l] = cn;
                if l + 1 < self.layers {
                    xi = self.w_ih.forward(hn);
                }
            }
            tops.push(h[self.layers - 1].clone());
        }
        let top = Tensor::stack::<3>(tops, 0).reshape([t * b, hd]);
        self.head.forward(top).reshape([t, b, PARAMS])
    }
}
