//! Per-client quotas, keyed by the identity the tokens give (anonymous clients share one):
//! open sessions, tracks across them, frames per second and model rows per second (the real
//! cost: tracks × samples × steps). Rates are token buckets holding one second of the quota, so
//! a client may burst to its quota and no further. Over a quota a stream is refused
//! (RESOURCE_EXHAUSTED) or a frame answered in-band (LIMIT_EXCEEDED), naming the quota.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use serde::Deserialize;

use super::metrics::Metrics;

/// One client's quota.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(default)]
pub struct Quota {
    /// Open Track streams.
    pub sessions: usize,
    /// Tracks held across the client's streams.
    pub tracks: usize,
    /// Track frames and Predict calls per second.
    pub frames_per_s: f64,
    /// Model rows per second (poses and histories fed, steps × trajectories rolled out).
    pub rows_per_s: f64,
    /// Frames of the client's streams and Predicts in the model at once; the others wait
    /// their turn. Bounds what one client holds in memory and in the cores' queue.
    pub frames_in_flight: usize,
}

impl Default for Quota {
    /// Above what two cores serve (about 1000 tracks at 2.5 Hz, 600 000 rows/s), so that the
    /// defaults limit nobody on one replica; fleets set their own.
    fn default() -> Self {
        Quota {
            sessions: 256,
            tracks: 16_384,
            frames_per_s: 2_000.0,
            rows_per_s: 4_000_000.0,
            frames_in_flight: 4,
        }
    }
}

/// The `[quotas]` table: `default` for every client, `clients.NAME` for named ones.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, serde::Serialize)]
#[serde(default)]
pub struct Quotas {
    pub default: Quota,
    pub clients: BTreeMap<String, Quota>,
}

impl Quotas {
    /// Checks every quota against the range the server works in; the error names the key.
    pub fn validate(&self) -> tpose_config::Result<()> {
        use tpose_config::check;
        let all = std::iter::once(("default", &self.default))
            .chain(self.clients.iter().map(|(n, q)| (n.as_str(), q)));
        for (name, q) in all {
            for (k, v) in [
                ("sessions", q.sessions),
                ("tracks", q.tracks),
                ("frames_in_flight", q.frames_in_flight),
            ] {
                check::count(&format!("quotas.{name}.{k}"), v as u64, 1, check::MAX_COUNT)?;
            }
            for (k, v) in [
                ("frames_per_s", q.frames_per_s),
                ("rows_per_s", q.rows_per_s),
            ] {
                check::number(&format!("quotas.{name}.{k}"), v, 1.0, 1e12)?;
            }
        }
        Ok(())
    }
}

/// A token bucket of one second of `rate`.
#[derive(Debug)]
struct Bucket {
    rate: f64,
    level: f64,
    at: Instant,
}

impl Bucket {
    fn new(rate: f64) -> Self {
        Bucket {
            rate,
            level: rate,
            at: Instant::now(),
        }
    }

    fn refill(&mut self, now: Instant) {
        let dt = now.saturating_duration_since(self.at).as_secs_f64();
        self.level = (self.level + dt * self.rate).min(self.rate);
        self.at = now;
    }
}

/// One client's metrics (`tpose_client_*{client="NAME"}`).
#[derive(Debug, Clone)]
pub struct ClientMetrics {
    sessions: prometheus::IntGauge,
    tracks: prometheus::IntGauge,
    frames: prometheus::IntCounter,
    rows: prometheus::IntCounter,
    refused: prometheus::IntCounterVec,
    name: String,
}

impl ClientMetrics {
    pub fn new(m: &Metrics, name: &str) -> Self {
        ClientMetrics {
            sessions: m.client_sessions.with_label_values(&[name]),
            tracks: m.client_tracks.with_label_values(&[name]),
            frames: m.client_frames.with_label_values(&[name]),
            rows: m.client_rows.with_label_values(&[name]),
            refused: m.client_refused.clone(),
            name: name.to_string(),
        }
    }

    fn refused(&self, quota: &str) {
        self.refused.with_label_values(&[&self.name, quota]).inc();
    }
}

/// What one client holds now, against its quota.
#[derive(Debug)]
pub struct ClientUsage {
    /// Also the key of its turns on the cores and of its batches.
    pub name: Arc<str>,
    pub quota: Quota,
    sessions: AtomicUsize,
    tracks: AtomicUsize,
    /// Frames, rows.
    buckets: Mutex<(Bucket, Bucket)>,
    /// One permit per frame in the model (`frames_in_flight`).
    pub frames: Arc<tokio::sync::Semaphore>,
    metrics: ClientMetrics,
}

/// A session counted against its client's quota; the count is given back on drop.
#[derive(Debug)]
pub struct SessionGuard(Arc<ClientUsage>);

impl Drop for SessionGuard {
    fn drop(&mut self) {
        self.0.sessions.fetch_sub(1, Ordering::AcqRel);
        self.0.metrics.sessions.dec();
    }
}

impl ClientUsage {
    fn new(name: &str, quota: Quota, metrics: ClientMetrics) -> Self {
        ClientUsage {
            metrics,
            name: name.into(),
            buckets: Mutex::new((
                Bucket::new(quota.frames_per_s),
                Bucket::new(quota.rows_per_s),
            )),
            frames: Arc::new(tokio::sync::Semaphore::new(quota.frames_in_flight)),
            quota,
            sessions: AtomicUsize::new(0),
            tracks: AtomicUsize::new(0),
        }
    }

    /// Opens a session, or says which quota it is over.
    pub fn open_session(self: &Arc<Self>) -> Result<SessionGuard, String> {
        let max = self.quota.sessions;
        let ok = self
            .sessions
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < max).then_some(n + 1)
            });
        match ok {
            Ok(_) => {
                self.metrics.sessions.inc();
                Ok(SessionGuard(self.clone()))
            }
            Err(_) => Err(self.refuse(
                "sessions",
                format!(
                    "quota sessions = {max} of client `{}` reached: no more Track streams",
                    self.name
                ),
            )),
        }
    }

    /// Counts a refusal by `quota`; gives back its message.
    pub fn refuse(&self, quota: &str, message: String) -> String {
        self.metrics.refused(quota);
        message
    }

    /// Takes one frame of `rows` model rows from the rate quotas, or says which is exhausted
    /// (then nothing is taken).
    pub fn charge(&self, rows: usize) -> Result<(), String> {
        let Ok(mut b) = self.buckets.lock() else {
            return Ok(());
        };
        let now = Instant::now();
        b.0.refill(now);
        b.1.refill(now);
        if b.0.level < 1.0 {
            return Err(self.refuse(
                "frames_per_s",
                format!(
                    "quota frames_per_s = {} of client `{}` exhausted: send fewer frames",
                    self.quota.frames_per_s, self.name
                ),
            ));
        }
        if b.1.level < rows as f64 {
            return Err(self.refuse(
                "rows_per_s",
                format!(
                    "quota rows_per_s = {} of client `{}` exhausted by a frame of {rows} model \
                     rows: ask fewer tracks, samples or steps per second",
                    self.quota.rows_per_s, self.name
                ),
            ));
        }
        b.0.level -= 1.0;
        b.1.level -= rows as f64;
        self.metrics.frames.inc();
        self.metrics.rows.inc_by(rows as u64);
        Ok(())
    }

    /// Tracks the client holds across its sessions.
    pub fn tracks(&self) -> usize {
        self.tracks.load(Ordering::Acquire)
    }

    /// A session's track count changed by `delta`.
    pub fn add_tracks(&self, delta: i64) {
        self.metrics.tracks.add(delta);
        if delta >= 0 {
            self.tracks.fetch_add(delta as usize, Ordering::AcqRel);
        } else {
            let d = delta.unsigned_abs() as usize;
            let _ = self
                .tracks
                .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                    Some(n.saturating_sub(d))
                });
        }
    }
}

/// Every client's usage, made on its first call.
#[derive(Debug)]
pub struct QuotaBook {
    quotas: Quotas,
    clients: Mutex<HashMap<String, Arc<ClientUsage>>>,
    metrics: Arc<Metrics>,
}

impl QuotaBook {
    pub fn new(quotas: Quotas, metrics: Arc<Metrics>) -> Self {
        QuotaBook {
            quotas,
            clients: Mutex::new(HashMap::new()),
            metrics,
        }
    }

    /// The usage of client `name` (bounded: only configured names and `anonymous` reach here).
    pub fn client(&self, name: &str) -> Arc<ClientUsage> {
        let usage = || {
            Arc::new(ClientUsage::new(
                name,
                self.quota_of(name).clone(),
                ClientMetrics::new(&self.metrics, name),
            ))
        };
        match self.clients.lock() {
            Ok(mut m) => m.entry(name.to_string()).or_insert_with(usage).clone(),
            Err(_) => usage(),
        }
    }

    fn quota_of(&self, name: &str) -> &Quota {
        self.quotas
            .clients
            .get(name)
            .unwrap_or(&self.quotas.default)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_hold_one_second_and_sessions_count_back() {
        let q = Quota {
            sessions: 1,
            tracks: 10,
            frames_per_s: 3.0,
            rows_per_s: 100.0,
            frames_in_flight: 1,
        };
        let m = Metrics::new();
        let u = Arc::new(ClientUsage::new("r", q, ClientMetrics::new(&m, "r")));
        for _ in 0..3 {
            assert!(u.charge(10).is_ok());
        }
        let e = u.charge(10).err().unwrap_or_default();
        assert!(e.contains("frames_per_s = 3"), "{e}");
        let e = ClientUsage::new("r", u.quota.clone(), ClientMetrics::new(&m, "r"))
            .charge(101)
            .err()
            .unwrap_or_default();
        assert!(e.contains("rows_per_s = 100"), "{e}");
        let g = u.open_session();
        assert!(g.is_ok());
        assert!(
            u.open_session()
                .err()
                .unwrap_or_default()
                .contains("quota sessions = 1")
        );
        drop(g);
        assert!(u.open_session().is_ok());
        u.add_tracks(4);
        u.add_tracks(-6);
        assert_eq!(u.tracks(), 0);
        let refused = |q: &str| m.client_refused.with_label_values(&["r", q]).get();
        assert_eq!(
            (
                refused("frames_per_s"),
                refused("rows_per_s"),
                refused("sessions")
            ),
            (1, 1, 1)
        );
        assert_eq!(m.client_frames.with_label_values(&["r"]).get(), 3);
        assert_eq!(m.client_rows.with_label_values(&["r"]).get(), 30);
    }
}
