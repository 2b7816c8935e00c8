//! The writer on real frames (zara1's tracks, frame by frame): a full queue drops and counts
//! instead of waiting, files rotate by size and the folder stays under its bound, the oldest
//! files going first, and the reader gives back what was written, as the loaders' tracks.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use tpose_api::{LoggedFrame, Observation, TrackRequest};
use tpose_core::data::{Format, LoadOptions, load};
use tpose_deploylog::{DeployLog, LogConfig, LogCounters, read};

fn counters() -> LogCounters {
    let c = |n: &str| prometheus::IntCounter::new(n, n).unwrap();
    LogCounters {
        written: c("written"),
        dropped: c("dropped"),
        failed: c("failed"),
        deleted: c("deleted"),
    }
}

/// zara1's frames as a client would send them, one session.
fn frames() -> Vec<LoggedFrame> {
    let path = tpose_testkit::data_root().join("eth-ucy/zara1/test/crowds_zara01.txt");
    let ds = load(&path, Some(Format::EthUcy), &LoadOptions::default()).unwrap();
    let mut by_time: std::collections::BTreeMap<i64, Vec<Observation>> = Default::default();
    for t in &ds.tracks {
        for p in &t.poses {
            by_time
                .entry((p.t * 1000.0).round() as i64)
                .or_default()
                .push(Observation {
                    track_id: t.id.clone(),
                    x: p.x,
                    y: p.y,
                    yaw: None,
                    history: Vec::new(),
                });
        }
    }
    by_time
        .into_iter()
        .enumerate()
        .map(|(i, (ms, poses))| LoggedFrame {
            session: "s".into(),
            client: "anonymous".into(),
            received_unix_s: 1.7e9 + i as f64 * 0.4,
            replica: "r".into(),
            model: "default".into(),
            model_version: "f08b38426f79".into(),
            frame: Some(TrackRequest {
                stamp: ms as f64 / 1000.0,
                poses,
                ..Default::default()
            }),
        })
        .collect()
}

#[test]
fn a_full_queue_drops_and_counts_without_waiting() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = LogConfig {
        dir: dir.path().to_path_buf(),
        queue: 1,
        ..Default::default()
    };
    let c = counters();
    let log = DeployLog::start(&cfg, "r", c.clone()).unwrap();
    let all = frames();
    let n = all.len() * 20;
    let t = std::time::Instant::now();
    for f in all.iter().cycle().take(n) {
        log.record(f.clone());
    }
    let took = t.elapsed();
    log.close();
    assert!(c.dropped.get() > 0, "a queue of 1 overflowed");
    assert_eq!(c.written.get() + c.dropped.get(), n as u64);
    let (read, truncated) = read::read_frames(dir.path()).unwrap();
    assert_eq!((read.len() as u64, truncated), (c.written.get(), 0));
    // Never waited for the disk: about a clone per record (a bound far above it, for CI).
    assert!(took < Duration::from_secs(5), "{took:?}");
}

#[test]
fn files_rotate_by_size_and_the_folder_stays_under_its_bound() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = LogConfig {
        dir: dir.path().to_path_buf(),
        max_file_bytes: 128 << 10,
        max_total_bytes: 512 << 10,
        flush_s: 0.01,
        // Room for every frame: this test is of rotation, the one above of overflow.
        queue: 1 << 20,
        ..Default::default()
    };
    let c = counters();
    let log = DeployLog::start(&cfg, "r", c.clone()).unwrap();
    let all = frames();
    for f in all.iter().cycle().take(all.len() * 40) {
        log.record(f.clone());
    }
    log.close();
    assert_eq!(c.dropped.get() + c.failed.get(), 0);
    let files = tpose_deploylog::files::list(dir.path()).unwrap();
    let total: u64 = files.iter().map(|f| f.bytes).sum();
    assert!(files.len() >= 3, "{} files", files.len());
    assert!(c.deleted.get() > 0, "the bound deleted files");
    assert!(total <= cfg.max_total_bytes, "{total} bytes");
    for f in &files {
        // Each file: past its size by a chunk, and its summary (which repeats the schema).
        let schema = tpose_api::FILE_DESCRIPTOR_SET.len() as u64;
        assert!(
            f.bytes < cfg.max_file_bytes + cfg.max_file_bytes / 4 + schema,
            "{}: {}",
            f.path.display(),
            f.bytes
        );
    }
    // What is left is the newest frames, in order, the last one last.
    let (read, truncated) = read::read_frames(dir.path()).unwrap();
    assert_eq!(truncated, 0);
    assert!(!read.is_empty() && (read.len() as u64) < c.written.get());
    let last = all.last().map(|f| f.frame.clone());
    assert_eq!(read.last().map(|f| f.frame.clone()), last);
}

#[test]
fn the_log_loads_as_the_tracks_that_were_sent() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = LogConfig {
        dir: dir.path().to_path_buf(),
        ..Default::default()
    };
    let log = DeployLog::start(&cfg, "r", counters()).unwrap();
    for f in frames() {
        log.record(f);
    }
    log.close();
    let path = tpose_testkit::data_root().join("eth-ucy/zara1/test/crowds_zara01.txt");
    let opts = LoadOptions {
        dt: Some(0.4),
        ..Default::default()
    };
    let original = load(&path, Some(Format::EthUcy), &opts).unwrap();
    let logged = read::load(dir.path(), &opts).unwrap();
    assert_eq!(logged.tracks.len(), original.tracks.len());
    let by_id: std::collections::HashMap<String, _> = logged
        .tracks
        .iter()
        .map(|t| (t.id.split_once("#s/").map_or("", |x| x.1).to_string(), t))
        .collect();
    for t in &original.tracks {
        let l = by_id
            .get(&t.id)
            .unwrap_or_else(|| panic!("{} not in the log", t.id));
        assert_eq!(l.poses.len(), t.poses.len(), "{}", t.id);
        for (a, b) in l.poses.iter().zip(&t.poses) {
            assert!((a.t - b.t).abs() < 1e-9 && (a.x - b.x).abs() < 1e-9);
            assert!((a.y - b.y).abs() < 1e-9 && (a.yaw - b.yaw).abs() < 1e-9);
        }
    }
}

/// The data's default folder holds from the folder cargo runs this crate's tests in, with no
/// `TPOSE_DATA` (the README's test command as a new user runs it).
#[test]
fn default_data_root_resolves_from_this_crates_folder() {
    tpose_testkit::assert_default_data_root();
}
