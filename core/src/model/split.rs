//! One batched step split by rows over threads: the rows of a step are independent, so a large
//! batch runs on every idle core at once. The caller computes the first part itself and the pool
//! the others, each with its own plan state; the recurrent state stays explicit and per row.

use super::PARAMS;
use super::step::{BatchState, StepModel, StepOutput};
use crate::error::{Error, Result};

/// A [`StepModel`] that splits each call's rows into up to `threads_now()` parts of at least
/// `min_rows` rows: the calling thread takes the first, `pool` the rest.
pub struct SplitStep<'a, M: StepModel + ?Sized> {
    pub inner: &'a M,
    pub pool: &'a rayon::ThreadPool,
    /// Fewer rows than this per part cost more in hand-over than they save.
    pub min_rows: usize,
    /// Threads that may take a part now, the caller's own included. The server counts the
    /// frames in flight: under load every core already runs a frame of its own, and handing
    /// halves over would only add waits (on two cores, rayon's wake-ups and spinning took as much
    /// CPU as the model).
    pub threads_now: &'a (dyn Fn() -> usize + Sync),
}

impl<M: StepModel + ?Sized> std::fmt::Debug for SplitStep<'_, M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SplitStep")
            .field("pool_threads", &self.pool.current_num_threads())
            .field("min_rows", &self.min_rows)
            .finish()
    }
}

/// Rows `a..b` of an `[L, B, H]` batch as an `[L, b - a, H]` batch.
fn rows_of(
    state: &[f32],
    layers: usize,
    batch: usize,
    hidden: usize,
    a: usize,
    b: usize,
) -> Vec<f32> {
    let mut out = Vec::with_capacity(layers * (b - a) * hidden);
    for l in 0..layers {
        out.extend_from_slice(&state[(l * batch + a) * hidden..(l * batch + b) * hidden]);
    }
    out
}

/// How many parts a batch of `batch` rows is split into.
pub fn parts(batch: usize, threads: usize, min_rows: usize) -> usize {
    (batch / min_rows.max(1)).clamp(1, threads.max(1))
}

impl<M: StepModel + ?Sized> StepModel for SplitStep<'_, M> {
    fn input_dim(&self) -> usize {
        self.inner.input_dim()
    }
    fn layers(&self) -> usize {
        self.inner.layers()
    }
    fn hidden(&self) -> usize {
        self.inner.hidden()
    }

    fn step(&self, features: &[f32], batch: usize, h: &[f32], c: &[f32]) -> Result<StepOutput> {
        match self.parts_now(batch) {
            n if n > 1 => self.split(n, features, batch, h, c),
            _ => self.inner.step(features, batch, h, c),
        }
    }

    fn step_on(
        &self,
        features: &[f32],
        batch: usize,
        h: &BatchState,
        c: &BatchState,
    ) -> Result<StepOutput> {
        // Unsplit, the inner model may read the state as it is.
        match self.parts_now(batch) {
            n if n > 1 => self.split(n, features, batch, h, c),
            _ => self.inner.step_on(features, batch, h, c),
        }
    }
}

impl<M: StepModel + ?Sized> SplitStep<'_, M> {
    fn parts_now(&self, batch: usize) -> usize {
        let threads = (self.threads_now)().min(self.pool.current_num_threads() + 1);
        parts(batch, threads, self.min_rows)
    }

    /// The step in `n` parts: the first on this thread, the others on the pool.
    fn split(
        &self,
        n: usize,
        features: &[f32],
        batch: usize,
        h: &[f32],
        c: &[f32],
    ) -> Result<StepOutput> {
        let (f, l, hd) = (self.input_dim(), self.layers(), self.hidden());
        if features.len() != batch * f || h.len() != l * batch * hd || c.len() != h.len() {
            return Err(Error::Inference(format!(
                "step sizes: features {} (want {}), h {} and c {} (want {})",
                features.len(),
                batch * f,
                h.len(),
                c.len(),
                l * batch * hd
            )));
        }
        let bounds: Vec<(usize, usize)> = (0..n)
            .map(|p| (batch * p / n, batch * (p + 1) / n))
            .collect();
        let part = |(a, b): (usize, usize)| {
            self.inner.step(
                &features[a * f..b * f],
                b - a,
                &rows_of(h, l, batch, hd, a, b),
                &rows_of(c, l, batch, hd, a, b),
            )
        };
        let mut outs: Vec<Option<Result<StepOutput>>> = (0..n).map(|_| None).collect();
        let (first, rest) = outs.split_at_mut(1);
        self.pool.in_place_scope(|s| {
            for (slot, &bound) in rest.iter_mut().zip(&bounds[1..]) {
                s.spawn(move |_| *slot = Some(part(bound)));
            }
            first[0] = Some(part(bounds[0]));
        });
        let outs = outs
            .into_iter()
            .map(|o| o.unwrap_or_else(|| Err(Error::Inference("a step part did not run".into()))))
            .collect::<Result<Vec<StepOutput>>>()?;
        let mut params = Vec::with_capacity(batch * PARAMS);
        let (mut out_h, mut out_c) = (Vec::with_capacity(h.len()), Vec::with_capacity(c.len()));
        for o in &outs {
            params.extend_from_slice(&o.params);
        }
        for layer in 0..l {
            for (o, &(a, b)) in outs.iter().zip(&bounds) {
                let rows = (b - a) * hd;
                out_h.extend_from_slice(&o.h[layer * rows..][..rows]);
                out_c.extend_from_slice(&o.c[layer * rows..][..rows]);
            }
        }
        Ok(StepOutput {
            params,
            h: out_h.into(),
            c: out_c.into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_respect_threads_and_minimum() {
        assert_eq!(parts(1, 2, 8), 1);
        assert_eq!(parts(15, 2, 8), 1);
        assert_eq!(parts(16, 2, 8), 2);
        assert_eq!(parts(1000, 2, 8), 2);
        assert_eq!(parts(1000, 1, 8), 1);
    }

    #[test]
    fn rows_of_takes_each_layer_block() {
        // L=2, B=3, H=2: values are 100·l + 10·row + k.
        let s: Vec<f32> = (0..2)
            .flat_map(|l| {
                (0..3).flat_map(move |r| (0..2).map(move |k| (100 * l + 10 * r + k) as f32))
            })
            .collect();
        assert_eq!(
            rows_of(&s, 2, 3, 2, 1, 3),
            [10., 11., 20., 21., 110., 111., 120., 121.]
        );
    }
}
