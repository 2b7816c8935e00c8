//! The threads that take the parts of a split step ([`super::SplitStep`]) besides the
//! caller's own.
//!
//! Pinned, one to each core, where this process may run on exactly as many CPUs as it has
//! inference threads (a machine or a cpuset of its own): a step's other parts then go to the
//! threads of the cores the caller is *not* on. Why: on 2 vCPUs of a KVM guest, a floating
//! thread woken while the other vCPU idled was placed on the caller's own vCPU (Linux passes
//! over a CPU the host has descheduled), so a frame's two halves ran one after the other: a
//! robot's frame at 10 Hz took 13.3 ms (p50) where pinned threads took 8.6
//! (`benches/results/pin-ab.md`). Elsewhere
//! (a CPU quota among many visible CPUs, where a pinned thread could not leave a neighbour's
//! busy core) `cores - 1` threads float.

use crate::error::{Error, Result};

/// A part of a step, run on some thread before [`StepPool::run`] returns.
pub type Part<'s> = Box<dyn FnOnce() + Send + 's>;

/// Threads for the parts of split steps.
#[derive(Debug)]
pub enum StepPool {
    /// One pool of one thread per CPU, each pinned to the CPU beside it.
    Pinned(Vec<(usize, rayon::ThreadPool)>),
    /// One pool of `cores - 1` threads the OS places.
    Floating(rayon::ThreadPool),
}

impl StepPool {
    /// Threads for `cores` inference cores; `pin`: pinned where the process may run on
    /// exactly that many CPUs.
    pub fn new(cores: usize, pin: bool) -> Result<Self> {
        let cores = cores.max(1);
        let build = |threads: usize, cpu: Option<usize>, name: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(move |i| format!("tpose-infer-{}", name + i))
                .start_handler(move |_| {
                    if let Some(cpu) = cpu {
                        // Refused (a CPU gone since), the thread floats.
                        affinity::pin(cpu);
                    }
                })
                .build()
                .map_err(|e| Error::Inference(format!("inference threads: {e}")))
        };
        let cpus = if pin && cores > 1 {
            affinity::allowed()
        } else {
            Vec::new()
        };
        if cpus.len() == cores {
            let pools = cpus
                .into_iter()
                .enumerate()
                .map(|(i, cpu)| Ok((cpu, build(1, Some(cpu), i)?)))
                .collect::<Result<_>>()?;
            Ok(StepPool::Pinned(pools))
        } else {
            Ok(StepPool::Floating(build((cores - 1).max(1), None, 0)?))
        }
    }

    /// Threads that take parts of one step: the caller, and the pool's others.
    pub fn part_threads(&self) -> usize {
        match self {
            StepPool::Pinned(pools) => pools.len(),
            StepPool::Floating(pool) => pool.current_num_threads() + 1,
        }
    }

    /// Runs `own` on this thread and each of `others` on a thread of the pool (pinned: of a
    /// core this thread is not on); returns once all have run.
    pub fn run<'s>(&self, own: Part<'s>, others: Vec<Part<'s>>) {
        match self {
            StepPool::Floating(pool) => pool.in_place_scope(|s| {
                for part in others {
                    s.spawn(move |_| part());
                }
                own();
            }),
            StepPool::Pinned(pools) => {
                let here = affinity::current();
                let away: Vec<&rayon::ThreadPool> = pools
                    .iter()
                    .filter(|(cpu, _)| Some(*cpu) != here)
                    .map(|(_, p)| p)
                    .collect();
                on_pools(&away, others, own);
            }
        }
    }
}

/// Each of `parts` on one of `pools` (past the pools' count, here), then `own` here, inside
/// every pool's scope.
fn on_pools<'s>(pools: &[&rayon::ThreadPool], mut parts: Vec<Part<'s>>, own: Part<'s>) {
    match (pools.split_first(), parts.pop()) {
        (Some((pool, rest)), Some(part)) => pool.in_place_scope(|s| {
            s.spawn(move |_| part());
            on_pools(rest, parts, own);
        }),
        (None, Some(part)) => {
            part();
            on_pools(pools, parts, own);
        }
        (_, None) => own(),
    }
}

#[cfg(target_os = "linux")]
mod affinity {
    use nix::sched::{CpuSet, sched_getaffinity, sched_getcpu, sched_setaffinity};
    use nix::unistd::Pid;

    /// The CPUs this process may run on.
    pub fn allowed() -> Vec<usize> {
        sched_getaffinity(Pid::from_raw(0)).map_or_else(
            |_| Vec::new(),
            |set| {
                (0..CpuSet::count())
                    .filter(|&c| set.is_set(c).unwrap_or(false))
                    .collect()
            },
        )
    }

    pub fn pin(cpu: usize) {
        let mut set = CpuSet::new();
        if set.set(cpu).is_ok() {
            let _ = sched_setaffinity(Pid::from_raw(0), &set);
        }
    }

    pub fn current() -> Option<usize> {
        sched_getcpu().ok()
    }
}

#[cfg(not(target_os = "linux"))]
mod affinity {
    pub fn allowed() -> Vec<usize> {
        Vec::new()
    }
    pub fn pin(_cpu: usize) {}
    pub fn current() -> Option<usize> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn every_part_runs_once_pinned_or_not() {
        for pin in [false, true] {
            for cores in [1, 2, 3] {
                let Ok(pool) = StepPool::new(cores, pin) else {
                    panic!("a pool of {cores}");
                };
                let ran = AtomicUsize::new(0);
                let part = || -> Part<'_> {
                    Box::new(|| {
                        ran.fetch_add(1, Ordering::AcqRel);
                    })
                };
                pool.run(part(), (0..4).map(|_| part()).collect());
                assert_eq!(ran.load(Ordering::Acquire), 5, "pin {pin}, cores {cores}");
                // One core: the caller alone takes parts (the pool's one thread idles).
                let want = if cores == 1 { 2 } else { cores };
                assert_eq!(pool.part_threads(), want, "pin {pin}, cores {cores}");
            }
        }
    }
}
