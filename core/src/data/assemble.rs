//! From one file's raw rows to tracks: group by person, check time order, split at gaps, resample
//! onto the Δt grid, derive the heading where the file has none.

use std::collections::HashMap;

use super::rows::FileRows;
use super::{LoadOptions, LoadReport};
use crate::error::{Error, Result};
use crate::pose::Pose;
use crate::resample::{heading_from_motion, resample};
use crate::track::{Observation, Track};

pub(crate) fn assemble(
    file: FileRows,
    dt: f64,
    opts: &LoadOptions,
    report: &mut LoadReport,
    tracks: &mut Vec<Track>,
) -> Result<()> {
    report.rows += file.lines;
    for (why, n) in &file.skipped {
        *report.skipped_rows.entry(why.clone()).or_insert(0) += n;
    }
    let stem = file
        .path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();

    // Group rows by person in order of first appearance, keeping file order within a person.
    let mut order: Vec<String> = Vec::new();
    let mut groups: HashMap<String, Vec<(usize, Observation)>> = HashMap::new();
    for row in file.rows {
        let g = groups.entry(row.key.clone()).or_insert_with(|| {
            order.push(row.key.clone());
            Vec::new()
        });
        if let Some(&(prev_line, prev)) = g.last() {
            if row.obs.t < prev.t {
                return Err(Error::parse(
                    &file.path,
                    row.line,
                    format!(
                        "time goes backwards for person `{}`: {} s after {} s on line {prev_line}",
                        row.key, row.obs.t, prev.t
                    ),
                ));
            }
            if row.obs.t == prev.t {
                *report
                    .skipped_rows
                    .entry("repeated time stamp for a person".into())
                    .or_insert(0) += 1;
                continue;
            }
        }
        g.push((row.line, row.obs));
    }

    let max_gap = opts.max_gap_s * (1.0 + 1e-6);
    let min_step = opts.standstill_speed * dt;
    for key in order {
        let obs: Vec<Observation> = groups
            .remove(&key)
            .unwrap_or_default()
            .into_iter()
            .map(|(_, o)| o)
            .collect();
        let pieces: Vec<&[Observation]> = obs.chunk_by(|a, b| b.t - a.t <= max_gap).collect();
        report.gap_splits += pieces.len().saturating_sub(1);
        for (n, piece) in pieces.into_iter().enumerate() {
            let grid = match opts.coarsen_s {
                // As a slower tracker would have seen the person, then onto the grid.
                Some(c) => resample(&resample(piece, c), dt),
                None => resample(piece, dt),
            };
            if grid.len() < 2 {
                report.short_pieces += 1;
                continue;
            }
            let yaw: Vec<f64> = if grid.iter().all(|o| o.yaw.is_some()) {
                grid.iter().map(|o| o.yaw.unwrap_or(0.0)).collect()
            } else {
                let xy: Vec<(f64, f64)> = grid.iter().map(|o| (o.x, o.y)).collect();
                heading_from_motion(&xy, min_step)
            };
            let id = if n == 0 {
                format!("{stem}#{key}")
            } else {
                format!("{stem}#{key}~{n}")
            };
            let poses = grid
                .iter()
                .zip(yaw)
                .map(|(o, yaw)| Pose::new(o.t, o.x, o.y, yaw))
                .collect();
            tracks.push(Track { id, poses });
        }
    }
    Ok(())
}
