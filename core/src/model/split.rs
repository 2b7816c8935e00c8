//! One batched step split by rows into parts: the rows of a step are independent, so a large
//! batch runs on every idle core at once, and no part is longer than `max_rows`, so that whoever
//! hands out the cores ([`Cores`]: the server's fair scheduler) gets them back often. The caller
//! computes parts itself and the pool the others, each with its own plan state; the recurrent
//! state stays explicit and per row.

use std::borrow::Cow;

use super::PARAMS;
use super::pool::{Part, StepPool};
use super::step::{BatchState, StepModel, StepOutput};
use crate::error::{Error, Result};

/// Who runs a part of a step, and when.
pub trait Cores: Sync {
    /// Runs `work`, a part of `rows` rows, on a core once it is this caller's turn. An error
    /// means the caller's work was cancelled while it waited: `work` did not run.
    fn run(&self, rows: usize, work: &mut dyn FnMut()) -> Result<()>;
    /// Cores that would take a part now besides the caller's own.
    fn idle(&self) -> usize;
    /// As [`Cores::run`], and the core stays the caller's for the work that follows on this
    /// thread (a rollout's bookkeeping between steps, its answer) until its next part, so
    /// that whoever hands out the cores counts all of a caller's work, not only its model's.
    /// Only for a caller that runs no other part meanwhile.
    fn run_held(&self, rows: usize, work: &mut dyn FnMut()) -> Result<()> {
        self.run(rows, work)
    }
    /// Between two pieces of the work that follows a held part (the caller holds no lock): the
    /// core may go to a waiting part of another caller first. The default keeps it.
    fn checkpoint(&self) {}
}

/// Every part at once, on up to `threads` threads (a caller alone on its cores).
#[derive(Debug, Clone, Copy)]
pub struct Unscheduled {
    pub threads: usize,
}

impl Cores for Unscheduled {
    fn run(&self, _rows: usize, work: &mut dyn FnMut()) -> Result<()> {
        work();
        Ok(())
    }
    fn idle(&self) -> usize {
        self.threads.saturating_sub(1)
    }
}

/// A [`StepModel`] that splits each call's rows into parts of at least `min_rows` and at most
/// `max_rows` rows, on up to `cores.idle() + 1` threads: the calling thread and `pool`'s.
pub struct SplitStep<'a, M: StepModel + ?Sized> {
    pub inner: &'a M,
    pub pool: &'a StepPool,
    /// Fewer rows than this per part cost more in hand-over than they save.
    pub min_rows: usize,
    /// The most rows a part holds a core for (`usize::MAX`: parts only for idle threads).
    pub max_rows: usize,
    /// Under load every core already runs a part of another frame, and handing halves over
    /// would only add waits (on two cores, rayon's wake-ups and spinning took as much CPU as the
    /// model): the scheduler says how many are idle.
    pub cores: &'a dyn Cores,
}

impl<M: StepModel + ?Sized> std::fmt::Debug for SplitStep<'_, M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SplitStep")
            .field("part_threads", &self.pool.part_threads())
            .field("min_rows", &self.min_rows)
            .field("max_rows", &self.max_rows)
            .finish()
    }
}

/// Rows `a..b` of an `[L, B, H]` batch as an `[L, b - a, H]` batch: borrowed where they are
/// contiguous already (one layer), copied per layer block otherwise.
fn rows_of(
    state: &[f32],
    layers: usize,
    batch: usize,
    hidden: usize,
    a: usize,
    b: usize,
) -> Cow<'_, [f32]> {
    if layers == 1 {
        return Cow::Borrowed(&state[a * hidden..b * hidden]);
    }
    let mut out = Vec::with_capacity(layers * (b - a) * hidden);
    for l in 0..layers {
        out.extend_from_slice(&state[(l * batch + a) * hidden..(l * batch + b) * hidden]);
    }
    Cow::Owned(out)
}

/// One thread's parts of a split step: where each part's output goes, and its rows.
type Lane<'o> = Vec<(&'o mut Option<Result<StepOutput>>, (usize, usize))>;

/// How many threads take the parts of a batch of `batch` rows.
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
    fn checkpoint(&self) {
        self.cores.checkpoint();
    }

    fn step(&self, features: &[f32], batch: usize, h: &[f32], c: &[f32]) -> Result<StepOutput> {
        match self.plan(batch) {
            (1, 1) => self.whole(batch, || self.inner.step(features, batch, h, c)),
            (threads, n) => self.split(threads, n, features, batch, h, c),
        }
    }

    fn step_on(
        &self,
        features: &[f32],
        batch: usize,
        h: &BatchState,
        c: &BatchState,
    ) -> Result<StepOutput> {
        // Whole, the inner model may read the state as it is.
        match self.plan(batch) {
            (1, 1) => self.whole(batch, || self.inner.step_on(features, batch, h, c)),
            (threads, n) => self.split(threads, n, features, batch, h, c),
        }
    }
}

impl<M: StepModel + ?Sized> SplitStep<'_, M> {
    /// Threads, and parts (at least one per thread, none over `max_rows`).
    fn plan(&self, batch: usize) -> (usize, usize) {
        let idle = self.cores.idle() + 1;
        let threads = parts(batch, idle.min(self.pool.part_threads()), self.min_rows);
        (threads, threads.max(batch.div_ceil(self.max_rows.max(1))))
    }

    /// The whole step as one part, on this thread.
    fn whole(&self, batch: usize, step: impl FnOnce() -> Result<StepOutput>) -> Result<StepOutput> {
        let mut step = Some(step);
        let mut out = None;
        self.cores
            .run_held(batch, &mut || out = step.take().map(|s| s()))?;
        out.unwrap_or_else(|| Err(Error::Inference("the step did not run".into())))
    }

    /// The step in `n` parts taken by `threads` threads: this one, and the pool's.
    fn split(
        &self,
        threads: usize,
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
        // On one thread, every part holds its core for what follows (see `Cores::run_held`);
        // with parts on other threads too, none does (a core held while the caller waits for
        // another thread's part could be the one that part waits for).
        let held = threads == 1;
        let part = |(a, b): (usize, usize)| -> Result<StepOutput> {
            let mut out = None;
            let mut work = || {
                out = Some(self.inner.step(
                    &features[a * f..b * f],
                    b - a,
                    &rows_of(h, l, batch, hd, a, b),
                    &rows_of(c, l, batch, hd, a, b),
                ))
            };
            if held {
                self.cores.run_held(b - a, &mut work)?;
            } else {
                self.cores.run(b - a, &mut work)?;
            }
            out.unwrap_or_else(|| Err(Error::Inference("a step part did not run".into())))
        };
        // Thread t takes parts t, t + threads, …
        let mut outs: Vec<Option<Result<StepOutput>>> = (0..n).map(|_| None).collect();
        let mut lanes: Vec<Lane> = (0..threads).map(|_| Vec::new()).collect();
        for (i, (slot, &bound)) in outs.iter_mut().zip(&bounds).enumerate() {
            lanes[i % threads].push((slot, bound));
        }
        let take = |lane: Lane| {
            for (slot, bound) in lane {
                *slot = Some(part(bound));
            }
        };
        let mut lanes = lanes.into_iter();
        let own = lanes.next().unwrap_or_default();
        let others = lanes
            .map(|lane| -> Part<'_> { Box::new(move || take(lane)) })
            .collect();
        self.pool.run(Box::new(move || take(own)), others);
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
            *rows_of(&s, 2, 3, 2, 1, 3),
            [10., 11., 20., 21., 110., 111., 120., 121.]
        );
        assert_eq!(*rows_of(&s[..6], 1, 3, 2, 1, 3), [10., 11., 20., 21.]);
    }
}
