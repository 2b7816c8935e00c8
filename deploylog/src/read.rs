//! Reading the log back: the frames of a file or a folder of files, and the tracks they hold
//! for training (`tpose-train --format mcap`), through the loaders' own grouping, gap and
//! resampling rules. A file whose writer was killed ends in the middle of a chunk, or without
//! its summary: it is read up to its last complete record.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use prost::Message as _;
use tpose_api::LoggedFrame;
use tpose_core::data::{Dataset, Format, LoadOptions, LoadReport, assemble_observations};
use tpose_core::track::Observation;

use crate::{Error, Result, SCHEMA};

/// The frames of one file, and whether the file ended early (a killed writer, or one still
/// writing).
#[derive(Debug, Default)]
pub struct FileFrames {
    pub frames: Vec<LoggedFrame>,
    pub truncated: bool,
}

/// The `.mcap` files at `path`: the file itself, or a folder's (recursively), sorted by name
/// (the writer's names sort by when each file was begun).
pub fn log_files(path: &Path) -> Result<Vec<PathBuf>> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    if std::fs::metadata(path).map_err(io)?.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut out = Vec::new();
    let mut stack = vec![path.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).map_err(io)? {
            let p = entry.map_err(io)?.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().and_then(|e| e.to_str()) == Some("mcap") {
                out.push(p);
            }
        }
    }
    out.sort_by(|a, b| a.file_name().cmp(&b.file_name()).then(a.cmp(b)));
    if out.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: no .mcap files found",
            path.display()
        )));
    }
    Ok(out)
}

/// Reads the frames of one file. A record that does not decode as a frame is an error naming
/// the file; a file that ends early is read up to there.
pub fn read_file(path: &Path) -> Result<FileFrames> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // A finished file ends with its footer and the magic; a killed writer's does not.
    let mut out = FileFrames {
        frames: Vec::new(),
        truncated: !bytes.ends_with(mcap::MAGIC),
    };
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|source| Error::Mcap {
            path: path.to_path_buf(),
            source,
        })?;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            // The end of a file cut short: what came before stands.
            Err(_) => {
                out.truncated = true;
                break;
            }
        };
        if m.channel.schema.as_ref().is_none_or(|s| s.name != SCHEMA) {
            continue;
        }
        let frame = LoggedFrame::decode(m.data.as_ref()).map_err(|e| {
            Error::Invalid(format!(
                "{}: message {} is no {SCHEMA}: {e}",
                path.display(),
                m.sequence
            ))
        })?;
        out.frames.push(frame);
    }
    Ok(out)
}

/// Every frame at `path` (a file or folder), in file order, and how many files ended early.
pub fn read_frames(path: &Path) -> Result<(Vec<LoggedFrame>, usize)> {
    read_files(&log_files(path)?)
}

fn read_files(files: &[PathBuf]) -> Result<(Vec<LoggedFrame>, usize)> {
    let mut frames = Vec::new();
    let mut truncated = 0;
    for f in files {
        let ff = read_file(f)?;
        truncated += usize::from(ff.truncated);
        frames.extend(ff.frames);
    }
    Ok((frames, truncated))
}

/// The observations of the frames, keyed by person: `<session>/<track id>` (a client's track
/// ids mean something only within its stream). Re-warm histories count as observations; a
/// pose at or before its person's last time (a replayed history, a pose the server refused as
/// going back in time) is skipped and counted.
pub fn observations(
    frames: &[LoggedFrame],
) -> (Vec<(String, Observation)>, BTreeMap<String, usize>) {
    let mut last: HashMap<String, f64> = HashMap::new();
    let mut rows = Vec::new();
    let mut skipped = BTreeMap::new();
    for lf in frames {
        let Some(frame) = &lf.frame else { continue };
        for o in &frame.poses {
            let key = format!("{}/{}", lf.session, o.track_id);
            let history = o.history.iter().map(|h| (h.t, h.x, h.y, h.yaw));
            let now = std::iter::once((frame.stamp, o.x, o.y, o.yaw));
            for (t, x, y, yaw) in history.chain(now) {
                let prev = last.get(&key).copied();
                if prev.is_some_and(|p| t <= p) {
                    *skipped
                        .entry("not after the person's last time (replayed or refused)".to_string())
                        .or_insert(0) += 1;
                    continue;
                }
                last.insert(key.clone(), t);
                rows.push((key.clone(), Observation { t, x, y, yaw }));
            }
        }
    }
    (rows, skipped)
}

/// The log at `path` as a data set on the grid of `opts.dt` (default 0.4 s), through the
/// loaders' rules (`tpose_core::data`). The data set's format is reported as `csv` (times in
/// seconds, yaw where the client sent it); its times are absolute when every stamp is.
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Dataset> {
    let files = log_files(path)?;
    let (frames, truncated) = read_files(&files)?;
    // Stamps after 2001 are taken for unix time (time-of-day features mean something).
    let absolute_time = !frames.is_empty()
        && frames
            .iter()
            .all(|f| f.frame.as_ref().is_some_and(|r| r.stamp > 1e9));
    let (rows, mut skipped) = observations(&frames);
    if truncated > 0 {
        skipped.insert(
            "files that ended early (read to their last chunk)".into(),
            truncated,
        );
    }
    let dt = opts.dt.unwrap_or(0.4);
    let mut report = LoadReport::default();
    let mut tracks = Vec::new();
    assemble_observations(path, rows, &skipped, dt, opts, &mut report, &mut tracks)
        .map_err(|e| Error::Invalid(e.to_string()))?;
    report.files = files.len();
    Ok(Dataset {
        name: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        format: Format::Csv,
        dt,
        absolute_time,
        tracks,
        report,
    })
}

/// The time (the frames' own stamps) that cuts the log's tracks into an older part and the
/// most recent `recent_fraction` of its time span; a track belongs to the part its first pose
/// falls in. Training uses the older part, `tpose-train compare` the recent one, so a
/// candidate is never scored on what it was trained on.
pub fn recent_cut(ds: &Dataset, recent_fraction: f64) -> Option<f64> {
    let starts = ds
        .tracks
        .iter()
        .filter_map(|t| t.poses.first().map(|p| p.t));
    let (lo, hi) = starts.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
        (lo.min(t), hi.max(t))
    });
    (lo <= hi).then(|| hi - (hi - lo) * recent_fraction.clamp(0.0, 1.0))
}
