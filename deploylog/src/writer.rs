//! The writer: a bounded queue that the request path only ever `try_send`s into, and one thread
//! that owns the open MCAP file: it writes each frame into the current chunk, finishes and
//! flushes the chunk every `flush_s` (a killed server loses at most that), begins a new file by
//! size or age, and prunes the folder to its disk bound and retention.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};

use prost::Message as _;
use tpose_api::LoggedFrame;

use crate::config::LogConfig;
use crate::files::{file_name, prune};
use crate::{DECISIONS_SCHEMA, DECISIONS_TOPIC, Error, Result, SCHEMA, TOPIC};

/// The decisions' JSON schema: an object naming what was decided, on which versions, and why.
const DECISION_JSON_SCHEMA: &str = r#"{"type":"object","required":["decision","model"],"properties":{"decision":{"type":"string"},"model":{"type":"string"},"served_version":{"type":"string"},"shadow_version":{"type":"string"}}}"#;

/// What the log counts (registered by the server as Prometheus metrics).
#[derive(Debug, Clone)]
pub struct LogCounters {
    /// Frames written.
    pub written: prometheus::IntCounter,
    /// Frames dropped because the queue was full (the writer fell behind the disk).
    pub dropped: prometheus::IntCounter,
    /// Frames lost to a write error (disk full, folder gone); the writer begins a new file.
    pub failed: prometheus::IntCounter,
    /// Files deleted for the disk bound or the retention.
    pub deleted: prometheus::IntCounter,
}

#[derive(Debug)]
enum Msg {
    Frame(Box<LoggedFrame>),
    /// An audit record (a shadow decision), JSON, at this Unix time (s).
    Decision(String, f64),
    Close,
}

/// The handle the server holds: [`DeployLog::record`] never blocks.
#[derive(Debug)]
pub struct DeployLog {
    tx: SyncSender<Msg>,
    counters: LogCounters,
    thread: Mutex<Option<JoinHandle<()>>>,
}

impl DeployLog {
    /// Creates the folder and starts the writer thread. `replica` names the files.
    pub fn start(cfg: &LogConfig, replica: &str, counters: LogCounters) -> Result<DeployLog> {
        cfg.validate().map_err(|e| Error::Invalid(e.to_string()))?;
        std::fs::create_dir_all(&cfg.dir).map_err(|source| Error::Io {
            path: cfg.dir.clone(),
            source,
        })?;
        let (tx, rx) = sync_channel(cfg.queue);
        let writer = Writer {
            cfg: cfg.clone(),
            replica: replica.to_string(),
            counters: counters.clone(),
            open: None,
            files: 0,
        };
        let thread = std::thread::Builder::new()
            .name("tpose-log".into())
            .spawn(move || writer.run(rx))
            .map_err(|source| Error::Io {
                path: cfg.dir.clone(),
                source,
            })?;
        Ok(DeployLog {
            tx,
            counters,
            thread: Mutex::new(Some(thread)),
        })
    }

    /// Queues one frame; when the queue is full it is dropped and counted, never waited for.
    pub fn record(&self, frame: LoggedFrame) {
        match self.tx.try_send(Msg::Frame(Box::new(frame))) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.counters.dropped.inc()
            }
        }
    }

    /// Queues an audit record on the [`DECISIONS_TOPIC`] channel (JSON); dropped and counted
    /// like a frame when the queue is full.
    pub fn record_decision(&self, json: String, unix_s: f64) {
        if self.tx.try_send(Msg::Decision(json, unix_s)).is_err() {
            self.counters.dropped.inc();
        }
    }

    /// Writes what is queued, finishes the open file (its summary and footer) and stops the
    /// writer. Blocking: at shutdown, off tokio's workers.
    pub fn close(&self) {
        let _ = self.tx.send(Msg::Close);
        let thread = match self.thread.lock() {
            Ok(mut g) => g.take(),
            Err(poisoned) => poisoned.into_inner().take(),
        };
        if let Some(t) = thread {
            let _ = t.join();
        }
    }
}

/// The file being written.
struct Open {
    writer: mcap::Writer<BufWriter<File>>,
    /// A second handle on the file, to read its size.
    file: File,
    path: PathBuf,
    began: Instant,
    channel: u16,
    decisions: u16,
    sequence: u32,
    /// Frames written since the last flush.
    dirty: bool,
}

struct Writer {
    cfg: LogConfig,
    replica: String,
    counters: LogCounters,
    open: Option<Open>,
    files: u64,
}

impl Writer {
    fn run(mut self, rx: Receiver<Msg>) {
        let every = Duration::from_secs_f64(self.cfg.flush_s);
        let mut next_flush = Instant::now() + every;
        loop {
            let wait = next_flush.saturating_duration_since(Instant::now());
            match rx.recv_timeout(wait) {
                Ok(Msg::Frame(f)) => self.write(&f),
                Ok(Msg::Decision(json, t)) => self.write_on(true, t, json.as_bytes()),
                Ok(Msg::Close) | Err(RecvTimeoutError::Disconnected) => break,
                Err(RecvTimeoutError::Timeout) => {}
            }
            if Instant::now() >= next_flush {
                self.flush();
                next_flush = Instant::now() + every;
            }
        }
        // What was queued before the close.
        loop {
            match rx.try_recv() {
                Ok(Msg::Frame(f)) => self.write(&f),
                Ok(Msg::Decision(json, t)) => self.write_on(true, t, json.as_bytes()),
                _ => break,
            }
        }
        self.finish();
        self.prune();
    }

    fn write(&mut self, frame: &LoggedFrame) {
        self.write_on(false, frame.received_unix_s, &frame.encode_to_vec());
    }

    /// One message on the frames' channel or (`decision`) the decisions' at Unix time `t`.
    fn write_on(&mut self, decision: bool, t: f64, bytes: &[u8]) {
        if self.open.is_none() {
            match self.begin() {
                Ok(o) => self.open = Some(o),
                Err(e) => {
                    tracing::warn!(error = %e, "deployment log: cannot begin a file");
                    self.counters.failed.inc();
                    return;
                }
            }
            self.prune();
        }
        let Some(o) = self.open.as_mut() else { return };
        let ns = (t.max(0.0) * 1e9) as u64;
        let header = mcap::records::MessageHeader {
            channel_id: if decision { o.decisions } else { o.channel },
            sequence: o.sequence,
            log_time: ns,
            publish_time: ns,
        };
        o.sequence = o.sequence.wrapping_add(1);
        match o.writer.write_to_known_channel(&header, bytes) {
            Ok(()) => {
                o.dirty = true;
                self.counters.written.inc();
                // Rotation by size at every frame (one fstat), not only at flushes: a busy
                // server writes far more than a file between two flushes.
                if o.file
                    .metadata()
                    .is_ok_and(|m| m.len() >= self.cfg.max_file_bytes)
                {
                    self.finish();
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, path = %o.path.display(), "deployment log: write failed; a new file is begun");
                self.counters.failed.inc();
                // The file is readable up to its last finished chunk; the next frame begins
                // another.
                self.open = None;
            }
        }
    }

    /// Finishes the chunk and flushes it to the file; then rotates by size or age.
    fn flush(&mut self) {
        let Some(o) = self.open.as_mut() else {
            self.prune();
            return;
        };
        if o.dirty {
            if let Err(e) = o.writer.flush() {
                tracing::warn!(error = %e, path = %o.path.display(), "deployment log: flush failed");
                self.counters.failed.inc();
                self.open = None;
                return;
            }
            o.dirty = false;
        }
        let bytes = o.file.metadata().map(|m| m.len()).unwrap_or(0);
        let old = o.began.elapsed().as_secs_f64() >= self.cfg.max_file_age_s;
        if bytes >= self.cfg.max_file_bytes || old {
            self.finish();
        }
        self.prune();
    }

    fn begin(&mut self) -> Result<Open> {
        let name = file_name(&self.replica, SystemTime::now(), self.files);
        self.files += 1;
        let path = self.cfg.dir.join(name);
        let io = |source| Error::Io {
            path: path.clone(),
            source,
        };
        let mcap_err = |source| Error::Mcap {
            path: path.clone(),
            source,
        };
        let file = File::create_new(&path).map_err(io)?;
        let size_handle = file.try_clone().map_err(io)?;
        // Chunks of at most an eighth of a file (and 1 MiB): rotation by size overshoots by
        // little, and a chunk is finished by size even between flushes.
        let chunk = (self.cfg.max_file_bytes / 8).clamp(4096, 1 << 20);
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("tpose-deploylog ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(chunk))
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        let schema = writer
            .add_schema(SCHEMA, "protobuf", tpose_api::FILE_DESCRIPTOR_SET)
            .map_err(mcap_err)?;
        let meta = BTreeMap::from([("replica".to_string(), self.replica.clone())]);
        let channel = writer
            .add_channel(schema, TOPIC, "protobuf", &meta)
            .map_err(mcap_err)?;
        let decision_schema = writer
            .add_schema(
                DECISIONS_SCHEMA,
                "jsonschema",
                DECISION_JSON_SCHEMA.as_bytes(),
            )
            .map_err(mcap_err)?;
        let decisions = writer
            .add_channel(decision_schema, DECISIONS_TOPIC, "json", &meta)
            .map_err(mcap_err)?;
        // The schema and channel are on disk before any frame: a file killed early still reads.
        writer.flush().map_err(mcap_err)?;
        tracing::info!(path = %path.display(), "deployment log: file begun");
        Ok(Open {
            writer,
            file: size_handle,
            path,
            began: Instant::now(),
            channel,
            decisions,
            sequence: 0,
            dirty: false,
        })
    }

    /// Closes the open file with its summary (chunk indexes, statistics) and footer.
    fn finish(&mut self) {
        if let Some(mut o) = self.open.take() {
            match o.writer.finish() {
                Ok(_) => tracing::info!(path = %o.path.display(), "deployment log: file closed"),
                Err(e) => {
                    tracing::warn!(error = %e, path = %o.path.display(), "deployment log: closing failed");
                    self.counters.failed.inc();
                }
            }
        }
    }

    fn prune(&mut self) {
        let active: Option<&Path> = self.open.as_ref().map(|o| o.path.as_path());
        let retention =
            (self.cfg.retention_s > 0.0).then(|| Duration::from_secs_f64(self.cfg.retention_s));
        match prune(
            &self.cfg.dir,
            active,
            self.cfg.max_total_bytes,
            retention,
            SystemTime::now(),
        ) {
            Ok(gone) => {
                for p in gone {
                    tracing::info!(path = %p.display(), "deployment log: file deleted (disk bound or retention)");
                    self.counters.deleted.inc();
                }
            }
            Err(e) => tracing::warn!(error = %e, "deployment log: pruning failed"),
        }
    }
}
