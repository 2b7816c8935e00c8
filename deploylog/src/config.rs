//! What the log keeps and for how long: `[log]` of the server's configuration.

use std::path::PathBuf;

/// The deployment log's settings (off while `dir` is empty).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default)]
pub struct LogConfig {
    /// The folder of the MCAP files; empty: no log.
    pub dir: PathBuf,
    /// A file is closed and the next one begun once it holds this many bytes.
    pub max_file_bytes: u64,
    /// ... or once it has been open this long (seconds).
    pub max_file_age_s: f64,
    /// All log files together stay under this: the oldest are deleted first.
    pub max_total_bytes: u64,
    /// Files older than this (seconds since they were last written) are deleted; 0: kept until
    /// the disk bound needs their room.
    pub retention_s: f64,
    /// Records waiting for the writer; past it a record is dropped and counted.
    pub queue: usize,
    /// The open file's chunk is finished and flushed this often (seconds): a killed server
    /// loses at most this much.
    pub flush_s: f64,
}

impl Default for LogConfig {
    fn default() -> Self {
        LogConfig {
            dir: PathBuf::new(),
            max_file_bytes: 64 << 20,
            max_file_age_s: 3600.0,
            max_total_bytes: 4 << 30,
            retention_s: 30.0 * 86_400.0,
            queue: 4096,
            flush_s: 1.0,
        }
    }
}

impl LogConfig {
    pub fn enabled(&self) -> bool {
        !self.dir.as_os_str().is_empty()
    }

    /// Checks every value against the range the writer works in; the error names the key.
    pub fn validate(&self) -> tpose_config::Result<()> {
        use tpose_config::{Error, check};
        check::seconds("log.max_file_age_s", self.max_file_age_s)?;
        check::seconds("log.flush_s", self.flush_s)?;
        check::seconds_or_off("log.retention_s", self.retention_s)?;
        // The queue's slots are allocated up front.
        check::count("log.queue", self.queue as u64, 1, 1 << 20)?;
        check::count("log.max_file_bytes", self.max_file_bytes, 4096, 1 << 40)?;
        if self.max_total_bytes < self.max_file_bytes {
            return Err(Error::invalid(
                "log.max_total_bytes",
                format!(
                    "{} must be ≥ log.max_file_bytes ({})",
                    self.max_total_bytes, self.max_file_bytes
                ),
            ));
        }
        Ok(())
    }
}
