//! An exponential moving average of the weights over training batches (Polyak averaging, not
//! in the paper): at the trainer's learning rates the validation ADE of consecutive epochs jumps
//! by several percent, so the weights at any one epoch's end carry that batch-to-batch noise
//! into the shipped model. Validation, early stopping and export then use the average.

use tpose_core::model::LstmWeights;

/// The running average; `decay` per batch (0: off, the weights as trained).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct WeightAverage {
    decay: f64,
    updates: u64,
    average: Option<LstmWeights>,
}

impl WeightAverage {
    pub fn new(decay: f64) -> Self {
        WeightAverage {
            decay,
            updates: 0,
            average: None,
        }
    }

    pub fn is_active(&self) -> bool {
        self.decay > 0.0
    }

    /// Folds in the weights after one more batch: the plain mean of the first 1 / (1 − decay)
    /// updates, then an exponential average, so that neither the initial weights nor a short
    /// run's early ones linger.
    pub fn update(&mut self, current: LstmWeights) {
        if !self.is_active() {
            return;
        }
        self.updates += 1;
        let n = self.updates as f64;
        let keep = self.decay.min((n - 1.0) / n) as f32;
        match &mut self.average {
            Some(avg) if same_shape(avg, &current) => blend(avg, &current, keep),
            slot => *slot = Some(current),
        }
    }

    /// The averaged weights, or `trained` when averaging is off or has not started.
    pub fn weights<'a>(&'a self, trained: &'a LstmWeights) -> &'a LstmWeights {
        self.average.as_ref().unwrap_or(trained)
    }
}

fn same_shape(a: &LstmWeights, b: &LstmWeights) -> bool {
    (a.input_dim, a.hidden, a.layers) == (b.input_dim, b.hidden, b.layers)
}

/// avg ← keep·avg + (1 − keep)·x, array by array.
fn blend(avg: &mut LstmWeights, x: &LstmWeights, keep: f32) {
    let pairs = [
        (&mut avg.embed_w, &x.embed_w),
        (&mut avg.embed_b, &x.embed_b),
        (&mut avg.w_ih, &x.w_ih),
        (&mut avg.b_ih, &x.b_ih),
        (&mut avg.w_hh, &x.w_hh),
        (&mut avg.b_hh, &x.b_hh),
        (&mut avg.head_w, &x.head_w),
        (&mut avg.head_b, &x.head_b),
    ];
    for (a, b) in pairs {
        for (ai, bi) in a.iter_mut().zip(b) {
            *ai = keep * *ai + (1.0 - keep) * bi;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tpose_core::model::init_weights;

    #[test]
    fn the_average_follows_a_constant_and_stays_between_two_values() {
        let a = init_weights(4, 8, 1, 0);
        let b = init_weights(4, 8, 1, 1);
        let mut avg = WeightAverage::new(0.9);
        avg.update(a.clone());
        assert_eq!(
            avg.weights(&b),
            &a,
            "the first update is the weights themselves"
        );
        for _ in 0..200 {
            avg.update(b.clone());
        }
        let got = avg.weights(&a);
        for (g, want) in got.w_hh.iter().zip(&b.w_hh) {
            assert!((g - want).abs() < 1e-4, "{g} vs {want}");
        }
        let mut half = WeightAverage::new(0.5);
        half.update(a.clone());
        half.updates = 100; // past the warm-up: keep = 0.5
        half.update(b.clone());
        let mid = half.weights(&a);
        for ((m, x), y) in mid.embed_w.iter().zip(&a.embed_w).zip(&b.embed_w) {
            assert!((m - (x + y) / 2.0).abs() < 1e-6);
        }
        let off = WeightAverage::new(0.0);
        assert_eq!(off.weights(&a), &a, "off: the trained weights");
    }
}
