//! Loading real trajectories: one reader per file format behind one interface ([`load`]), all
//! delivering [`Track`]s of `(t s, x m, y m, yaw rad)` on a fixed Δt grid.
//!
//! The pipeline is the same for every format: a reader turns lines into raw observations keyed by
//! person ([`rows::FileRows`]); [`assemble`] groups them per person, refuses time going backwards,
//! splits at gaps longer than `max_gap_s` (the server's rule, in seconds), resamples onto the grid and derives the heading
//! from motion where the format has none.

mod assemble;
mod atc;
mod eth_ucy;
mod lcas_csv;
mod rows;
pub mod site;
pub mod split;
mod trajnet;
mod user_csv;

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::track::{Observation, Track};

/// The file formats tpose reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Format {
    /// `frame person x y`, whitespace-separated; 10 frames = 0.4 s (ETH/UCY, Social-GAN split).
    EthUcy,
    /// `time(unix s), person, x, y, speed, motion_angle` (ATC shopping centre).
    Atc,
    /// TrajNet++ ndjson: `{"scene": …}` and `{"track": {"f","p","x","y"}}` lines.
    Trajnet,
    /// The paper's L-CAS/STRANDS CSV: `frame, person, x, y, rot_z, rot_w, scene`.
    LcasCsv,
    /// A user's own tracker log with header `time,track_id,x,y[,yaw]` (seconds, metres, radians).
    Csv,
}

impl Format {
    pub fn name(self) -> &'static str {
        match self {
            Format::EthUcy => "eth-ucy",
            Format::Atc => "atc",
            Format::Trajnet => "trajnet",
            Format::LcasCsv => "lcas-csv",
            Format::Csv => "csv",
        }
    }

    /// Parses a format name as the CLI and config spell it.
    pub fn parse(s: &str) -> Result<Format> {
        [
            Format::EthUcy,
            Format::Atc,
            Format::Trajnet,
            Format::LcasCsv,
            Format::Csv,
        ]
        .into_iter()
        .find(|f| f.name() == s)
        .ok_or_else(|| {
            Error::Format(format!(
                "unknown format `{s}`: expected eth-ucy, atc, trajnet, lcas-csv or csv"
            ))
        })
    }

    /// The native step of the format, used when no Δt is given.
    pub fn native_dt(self, fps: Option<f64>) -> f64 {
        match self {
            Format::Atc => 1.0,
            Format::EthUcy | Format::Csv => 0.4,
            Format::Trajnet | Format::LcasCsv => 1.0 / fps.unwrap_or(2.5),
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The gap (seconds) past which a track restarts: the loaders' default and the server's
/// `max_gap_s` default, one rule for training, evaluation and serving.
pub const MAX_GAP_S: f64 = 2.0;

/// The ETH/UCY scenes, one fold each, in the order papers list them.
pub const ETH_UCY_FOLDS: [&str; 5] = ["eth", "hotel", "univ", "zara1", "zara2"];

/// How raw files become tracks.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadOptions {
    /// Resampling step in seconds; `None`: the format's native step.
    pub dt: Option<f64>,
    /// Frame rate of frame-numbered formats (`trajnet` without a scene fps, `lcas-csv`); default 2.5.
    pub fps: Option<f64>,
    /// Below this speed (m/s) a person counts as standing and keeps the last heading.
    pub standstill_speed: f64,
    /// A gap longer than this (seconds) splits a track: the server's `max_gap_s`, so that
    /// training, evaluation and serving cut tracks at the same gaps whatever the step.
    pub max_gap_s: f64,
    /// Resample every track to this step first, then to `dt`: a data set seen as a slower
    /// tracker would see it (ETH/UCY at 1 s: what ATC's 1 Hz does to a 0.4 s model).
    pub coarsen_s: Option<f64>,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            dt: None,
            fps: None,
            standstill_speed: 0.2,
            max_gap_s: MAX_GAP_S,
            coarsen_s: None,
        }
    }
}

/// What loading did besides producing tracks: nothing is dropped without being counted here.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LoadReport {
    pub files: usize,
    pub rows: usize,
    /// Rows skipped, by reason.
    pub skipped_rows: BTreeMap<String, usize>,
    /// Tracks cut in two at a gap longer than `max_gap_s`.
    pub gap_splits: usize,
    /// Track pieces dropped because they cover fewer than two grid points.
    pub short_pieces: usize,
}

impl fmt::Display for LoadReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} files, {} rows; {} gap splits; {} pieces under 2 steps dropped",
            self.files, self.rows, self.gap_splits, self.short_pieces
        )?;
        for (why, n) in &self.skipped_rows {
            write!(f, "; skipped {n} rows: {why}")?;
        }
        Ok(())
    }
}

/// Tracks loaded from one file or folder.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub name: String,
    pub format: Format,
    pub dt: f64,
    /// Whether times are wall-clock (unix seconds), so that time-of-day features mean something.
    pub absolute_time: bool,
    pub tracks: Vec<Track>,
    pub report: LoadReport,
}

/// Loads every data file at `path` (a file, or a folder searched recursively) in `format`, or in
/// the format detected from each file when `None`.
pub fn load(path: &Path, format: Option<Format>, opts: &LoadOptions) -> Result<Dataset> {
    let files = data_files(path)?;
    let format = match format {
        Some(f) => f,
        None => detect_all(&files)?,
    };
    let dt = opts.dt.unwrap_or_else(|| format.native_dt(opts.fps));
    if !(dt.is_finite() && dt > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "dt must be > 0 s, got {dt}"
        )));
    }
    let mut report = LoadReport::default();
    let mut tracks = Vec::new();
    let mut absolute_time = true;
    for file in &files {
        let text = std::fs::read_to_string(file).map_err(|source| Error::Io {
            path: file.clone(),
            source,
        })?;
        absolute_time &= read_text(file, &text, format, dt, opts, &mut report, &mut tracks)?;
    }
    Ok(Dataset {
        name: dataset_name(path),
        format,
        dt,
        absolute_time,
        tracks,
        report,
    })
}

/// Reads the text of one file (`path` names it in errors) in `format` onto the grid of `dt`:
/// its tracks are added to `tracks`, what was dropped to `report`. True when its times are
/// wall-clock.
pub fn read_text(
    path: &Path,
    text: &str,
    format: Format,
    dt: f64,
    opts: &LoadOptions,
    report: &mut LoadReport,
    tracks: &mut Vec<Track>,
) -> Result<bool> {
    let rows = match format {
        Format::EthUcy => eth_ucy::read(path, text)?,
        Format::Atc => atc::read(path, text)?,
        Format::Trajnet => trajnet::read(path, text, opts.fps)?,
        Format::LcasCsv => lcas_csv::read(path, text, opts.fps)?,
        Format::Csv => user_csv::read(path, text)?,
    };
    let absolute_time = rows.absolute_time;
    report.files += 1;
    assemble::assemble(rows, dt, opts, report, tracks)?;
    Ok(absolute_time)
}

/// Tracks from observations that another reader decoded (the deployment log's MCAP files):
/// `rows` are `(person key, observation)` in time order per person, `skipped` what that reader
/// dropped and why. They go through the same grouping, gap, resampling and heading rules as
/// every file format; ids are `<stem of path>#<key>`.
pub fn assemble_observations(
    path: &Path,
    rows: impl IntoIterator<Item = (String, Observation)>,
    skipped: &BTreeMap<String, usize>,
    dt: f64,
    opts: &LoadOptions,
    report: &mut LoadReport,
    tracks: &mut Vec<Track>,
) -> Result<()> {
    let mut file = rows::FileRows::new(path, true);
    for (line, (key, obs)) in rows.into_iter().enumerate() {
        file.push(key, line + 1, obs);
    }
    for (why, n) in skipped {
        *file.skipped.entry(why.clone()).or_insert(0) += n;
        file.lines += n;
    }
    report.files += 1;
    assemble::assemble(file, dt, opts, report, tracks)
}

fn dataset_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// Files that hold data: `.txt`, `.csv`, `.ndjson`, `.json`, but not the licence, source or
/// readme notes that travel with data sets.
pub fn data_files(path: &Path) -> Result<Vec<PathBuf>> {
    let meta = std::fs::metadata(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if meta.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut out = Vec::new();
    let mut stack = vec![path.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|source| Error::Io {
            path: dir.clone(),
            source,
        })?;
        for entry in entries {
            let p = entry
                .map_err(|source| Error::Io {
                    path: dir.clone(),
                    source,
                })?
                .path();
            if p.is_dir() {
                stack.push(p);
            } else if is_data_file(&p) {
                out.push(p);
            }
        }
    }
    out.sort();
    if out.is_empty() {
        return Err(Error::Format(format!(
            "{}: no data files (.txt, .csv, .ndjson) found",
            path.display()
        )));
    }
    Ok(out)
}

fn is_data_file(p: &Path) -> bool {
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_uppercase())
        .unwrap_or_default();
    let note = ["README", "LICENSE", "SOURCE_COMMIT"]
        .iter()
        .any(|n| name.starts_with(n));
    let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
    !note && matches!(ext, "txt" | "csv" | "ndjson" | "json")
}

fn detect_all(files: &[PathBuf]) -> Result<Format> {
    let mut found: Option<(Format, &PathBuf)> = None;
    for f in files {
        let this = detect(f)?;
        match found {
            None => found = Some((this, f)),
            Some((other, g)) if other != this => {
                return Err(Error::Format(format!(
                    "{} looks like {other} but {} like {this}: give --format",
                    g.display(),
                    f.display()
                )));
            }
            Some(_) => {}
        }
    }
    found
        .map(|(f, _)| f)
        .ok_or_else(|| Error::Format("no files".into()))
}

/// Tells a file's format from its extension and, for `.csv`, its first line.
pub fn detect(path: &Path) -> Result<Format> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    match ext {
        "ndjson" | "json" => return Ok(Format::Trajnet),
        "txt" => return Ok(Format::EthUcy),
        "csv" => {}
        _ => {
            return Err(Error::Format(format!(
                "{}: cannot tell the format from the extension `.{ext}`: give --format",
                path.display()
            )));
        }
    }
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    let fields: Vec<&str> = first.split(',').map(str::trim).collect();
    let numeric = fields.iter().all(|f| f.parse::<f64>().is_ok());
    match (fields.first().copied(), fields.len(), numeric) {
        (Some("time"), _, _) => Ok(Format::Csv),
        (_, 6, true) => Ok(Format::Atc),
        (Some("frame"), 7, _) => Ok(Format::LcasCsv),
        (_, 7, false) if fields[..6].iter().all(|f| f.parse::<f64>().is_ok()) => {
            Ok(Format::LcasCsv)
        }
        _ => Err(Error::Format(format!(
            "{}: cannot tell the format from its first line `{first}`: give --format",
            path.display()
        ))),
    }
}

/// Several files or folders as one data set (all of one format and step), named after them all.
pub fn load_all(paths: &[PathBuf], format: Option<Format>, opts: &LoadOptions) -> Result<Dataset> {
    let mut sets = paths.iter().map(|p| load(p, format, opts));
    let mut all = sets
        .next()
        .ok_or_else(|| Error::InvalidArgument("no data given".into()))??;
    for ds in sets {
        let ds = ds?;
        if (ds.dt - all.dt).abs() > 1e-9 || ds.format != all.format {
            return Err(Error::InvalidArgument(
                "all --data must share format and dt".into(),
            ));
        }
        all.absolute_time &= ds.absolute_time;
        all.tracks.extend(ds.tracks);
        all.report.files += ds.report.files;
        all.report.rows += ds.report.rows;
    }
    all.name = paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(" + ");
    Ok(all)
}
