//! The shadow's share of the cores: a token bucket of core-seconds, refilled at
//! `shadow.max_share × inference_threads` per second and holding at most one second of it.
//! A frame runs its shadow work only while the bucket is not empty, and is charged the thread
//! time it took (the work runs on the frame's own thread: one core while it runs). Over any
//! window of T seconds the shadow therefore takes at most `max_share × cores × T` core-seconds
//! plus one second's refill and one frame's work, however the served load moves.

use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Core-seconds the shadow may still spend.
#[derive(Debug)]
pub struct CoreBudget {
    /// Core-seconds per second.
    rate: f64,
    bucket: Mutex<(f64, Instant)>,
}

impl CoreBudget {
    /// A full bucket for `share` of `cores`.
    pub fn new(share: f64, cores: usize, now: Instant) -> CoreBudget {
        let rate = share.max(0.0) * cores.max(1) as f64;
        CoreBudget {
            rate,
            bucket: Mutex::new((rate, now)),
        }
    }

    fn refilled(&self, b: &mut (f64, Instant), now: Instant) {
        let dt = now.saturating_duration_since(b.1).as_secs_f64();
        b.0 = (b.0 + dt * self.rate).min(self.rate);
        b.1 = now;
    }

    /// Whether shadow work may start now.
    pub fn allows(&self, now: Instant) -> bool {
        let mut b = super::lock(&self.bucket);
        self.refilled(&mut b, now);
        self.rate > 0.0 && b.0 > 0.0
    }

    /// Takes `spent` of thread time out of the bucket (it may go below empty: the next frames
    /// then wait until it has refilled).
    pub fn charge(&self, spent: Duration, now: Instant) {
        let mut b = super::lock(&self.bucket);
        self.refilled(&mut b, now);
        b.0 -= spent.as_secs_f64();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shadow_gets_its_share_of_the_cores_and_no_more() {
        let t0 = Instant::now();
        let s = Duration::from_secs_f64;
        // A quarter of two cores: half a core-second every second.
        let b = CoreBudget::new(0.25, 2, t0);
        assert!(b.allows(t0));
        b.charge(s(0.8), t0);
        assert!(!b.allows(t0 + s(0.5)), "0.5 - 0.8 + 0.25 < 0");
        assert!(b.allows(t0 + s(0.7)), "refilled past empty");
        // Spending as fast as it allows for 100 s takes about 50 core-seconds.
        let mut spent = 0.0;
        let mut t = t0 + s(1.0);
        while t < t0 + s(101.0) {
            if b.allows(t) {
                b.charge(s(0.05), t);
                spent += 0.05;
            }
            t += s(0.01);
        }
        assert!((49.0..=51.6).contains(&spent), "{spent}");
        assert!(!CoreBudget::new(0.0, 8, t0).allows(t0), "share 0: never");
    }
}
