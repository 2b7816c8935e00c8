//! Raw rows of one file, before grouping: what every reader produces, with its skip counts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::track::Observation;

/// One row: the person it belongs to, its 1-based line and its observation.
#[derive(Debug, Clone)]
pub(crate) struct Row {
    pub key: String,
    pub line: usize,
    pub obs: Observation,
}

/// The rows read from one file.
#[derive(Debug)]
pub(crate) struct FileRows {
    pub path: PathBuf,
    pub rows: Vec<Row>,
    pub lines: usize,
    pub skipped: BTreeMap<String, usize>,
    pub absolute_time: bool,
}

impl FileRows {
    pub fn new(path: &Path, absolute_time: bool) -> Self {
        FileRows {
            path: path.to_path_buf(),
            rows: Vec::new(),
            lines: 0,
            skipped: BTreeMap::new(),
            absolute_time,
        }
    }

    /// Adds a row, or counts it as skipped when a value is NaN or infinite: a tracker that lost a
    /// person for a frame writes such rows, and the rest of the track is still good.
    pub fn push(&mut self, key: String, line: usize, obs: Observation) {
        self.lines += 1;
        let finite = obs.t.is_finite()
            && obs.x.is_finite()
            && obs.y.is_finite()
            && obs.yaw.is_none_or(f64::is_finite);
        if finite {
            self.rows.push(Row { key, line, obs });
        } else {
            self.skip("NaN or infinite value");
        }
    }

    pub fn skip(&mut self, why: &str) {
        *self.skipped.entry(why.to_string()).or_insert(0) += 1;
    }

    /// Parses one numeric field, naming the file, line and field when it is not a number.
    pub fn num(&self, line: usize, field: &str, s: &str) -> Result<f64> {
        s.trim().parse::<f64>().map_err(|_| {
            Error::parse(
                &self.path,
                line,
                format!("field `{field}` is not a number: `{}`", s.trim()),
            )
        })
    }

    /// Splits a line into exactly `n` fields, or explains what was expected.
    pub fn fields<'a>(
        &self,
        line: usize,
        text: &'a str,
        sep: Option<char>,
        names: &[&str],
    ) -> Result<Vec<&'a str>> {
        let f: Vec<&str> = match sep {
            Some(c) => text.split(c).map(str::trim).collect(),
            None => text.split_whitespace().collect(),
        };
        if f.len() != names.len() {
            return Err(Error::parse(
                &self.path,
                line,
                format!(
                    "expected {} fields `{}`, found {}",
                    names.len(),
                    names.join(" "),
                    f.len()
                ),
            ));
        }
        Ok(f)
    }
}

/// A person id as text: numeric ids written as floats (`1.0`) become `1`.
pub(crate) fn person_key(s: &str) -> String {
    let s = s.trim();
    match s.parse::<f64>() {
        Ok(v) if v.fract() == 0.0 && v.abs() < 1e15 => format!("{}", v as i64),
        _ => s.to_string(),
    }
}

/// Iterates over non-blank lines with their 1-based numbers.
pub(crate) fn numbered_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| !l.trim().is_empty())
}
