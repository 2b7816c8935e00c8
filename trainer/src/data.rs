//! The trainer's data: the text formats of `tpose_core::data`, the server's deployment log
//! (`--format mcap`, a folder or file of MCAP logs) and robot bags (`--format rosbag2 --topic T`:
//! [`crate::rosbag`]). A log is cut by time: its most recent
//! share (`LOG_RECENT_FRACTION` of its span, by the frames' stamps) is never trained on; it is
//! what `tpose-train compare` scores a candidate on.

use std::path::{Path, PathBuf};

use tpose_core::data::{Dataset, Format, LoadOptions};
use tpose_core::{Error, Result};

/// The share of a log's time span held out from training, most recent last.
pub const LOG_RECENT_FRACTION: f64 = 0.2;

/// A data format the trainer reads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DataFormat {
    Text(Format),
    /// The deployment log's MCAP files.
    Mcap,
    /// rosbag2 MCAP files: the tracker messages of one topic (TrackedPersons or People).
    Rosbag2 {
        topic: String,
    },
}

impl DataFormat {
    /// `mcap`, `rosbag2` (its topic from [`DataFormat::with_topic`]) or a text format's name
    /// (`tpose_core::data::Format::parse`).
    pub fn parse(s: &str) -> Result<DataFormat> {
        match s {
            "mcap" => Ok(DataFormat::Mcap),
            "rosbag2" => Ok(DataFormat::Rosbag2 {
                topic: String::new(),
            }),
            _ => Format::parse(s).map(DataFormat::Text).map_err(|e| {
                Error::InvalidArgument(format!(
                    "{e}; or mcap (a tpose deployment log), rosbag2 (a robot bag, with --topic)"
                ))
            }),
        }
    }

    /// The format with `--topic` given: rosbag2 needs one, the others take none.
    pub fn with_topic(
        format: Option<DataFormat>,
        topic: Option<&str>,
    ) -> Result<Option<DataFormat>> {
        match (format, topic) {
            (Some(DataFormat::Rosbag2 { .. }), Some(t)) => Ok(Some(DataFormat::Rosbag2 {
                topic: t.to_string(),
            })),
            (Some(DataFormat::Rosbag2 { .. }), None) => Err(Error::InvalidArgument(
                "--format rosbag2 needs --topic (the tracker topic in the bag)".into(),
            )),
            (f, None) => Ok(f),
            (_, Some(_)) => Err(Error::InvalidArgument(
                "--topic goes with --format rosbag2".into(),
            )),
        }
    }
}

/// Which part of a deployment log (text formats have no such parts: always all).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogPart {
    All,
    /// The tracks that begin before the recent share: what training sees.
    Older,
    /// The tracks that begin in the recent share: what `compare` scores on.
    Recent,
}

fn is_log(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()) == Some("mcap")
}

/// Loads `paths` in `format` (detected when `None`: `.mcap` files are logs); a log's `part`.
pub fn load_all(
    paths: &[PathBuf],
    format: Option<&DataFormat>,
    opts: &LoadOptions,
    part: LogPart,
) -> Result<Dataset> {
    load_hours(paths, format, opts, part, None)
}

/// As [`load_all`], keeping of a log only the tracks that begin in its first `hours` (by the
/// frames' stamps): the learning curve's "hours of logged data".
pub fn load_hours(
    paths: &[PathBuf],
    format: Option<&DataFormat>,
    opts: &LoadOptions,
    part: LogPart,
    hours: Option<f64>,
) -> Result<Dataset> {
    let mcap = match format {
        Some(DataFormat::Mcap) => true,
        Some(DataFormat::Rosbag2 { topic }) => return crate::rosbag::load(paths, topic, opts),
        Some(DataFormat::Text(_)) => false,
        None => !paths.is_empty() && paths.iter().all(|p| is_log(p)),
    };
    if !mcap {
        let text = match format {
            Some(DataFormat::Text(f)) => Some(*f),
            _ => None,
        };
        return tpose_core::data::load_all(paths, text, opts);
    }
    let mut all: Option<Dataset> = None;
    for p in paths {
        let ds = tpose_deploylog::read::load(p, opts)
            .map_err(|e| Error::InvalidArgument(format!("mcap: {e}")))?;
        match &mut all {
            None => all = Some(ds),
            Some(a) => {
                a.tracks.extend(ds.tracks);
                a.report.files += ds.report.files;
                a.report.rows += ds.report.rows;
            }
        }
    }
    let mut ds = all.ok_or_else(|| Error::InvalidArgument("no data given".into()))?;
    if part != LogPart::All {
        let cut = tpose_deploylog::read::recent_cut(&ds, LOG_RECENT_FRACTION);
        ds.tracks.retain(|t| {
            let start = t.poses.first().map_or(f64::NEG_INFINITY, |p| p.t);
            let recent = cut.is_some_and(|c| start >= c);
            recent == (part == LogPart::Recent)
        });
        ds.name = format!(
            "{} ({} {:.0} % by time)",
            ds.name,
            if part == LogPart::Recent {
                "most recent"
            } else {
                "all but the most recent"
            },
            100.0 * LOG_RECENT_FRACTION
        );
    }
    if let Some(h) = hours {
        let first = ds
            .tracks
            .iter()
            .filter_map(|t| t.poses.first().map(|p| p.t))
            .fold(f64::INFINITY, f64::min);
        ds.tracks
            .retain(|t| t.poses.first().is_some_and(|p| p.t < first + h * 3600.0));
        ds.name = format!("{} (its first {h} h)", ds.name);
    }
    Ok(ds)
}
