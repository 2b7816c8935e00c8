//! Robot bags as training and evaluation data (`--format rosbag2 --topic T`): rosbag2 MCAP files
//! (or folders of them, as `ros2 bag record` writes) read by `tpose_ros2::bag`, each tracker
//! message's persons as observations keyed by track id, then the loaders' own grouping, gap,
//! resampling and heading rules.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use tpose_core::data::{Dataset, Format, LoadOptions, LoadReport, assemble_observations};
use tpose_core::track::Observation;
use tpose_core::{Error, Result};

/// The `.mcap` files at `path` (a file, or a bag folder), sorted.
fn bag_files(path: &Path) -> Result<Vec<PathBuf>> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let rd = std::fs::read_dir(path)
        .map_err(|e| Error::InvalidArgument(format!("{}: {e}", path.display())))?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::InvalidArgument(format!(
            "{}: no .mcap files (a rosbag2 bag in MCAP storage)",
            path.display()
        )));
    }
    Ok(files)
}

/// The tracks of `topic` in the bags at `paths`. Occluded SPENCER tracks (the tracker's own
/// extrapolation) are left out, as the bridge leaves them out.
pub fn load(paths: &[PathBuf], topic: &str, opts: &LoadOptions) -> Result<Dataset> {
    let dt = opts.dt.unwrap_or(0.4);
    let mut report = LoadReport::default();
    let mut tracks = Vec::new();
    let mut absolute_time = true;
    for p in paths {
        for f in bag_files(p)? {
            let frames = tpose_ros2::bag::read_frames(&f, topic, true)
                .map_err(|e| Error::InvalidArgument(e.to_string()))?;
            let mut last: HashMap<String, f64> = HashMap::new();
            let mut skipped = BTreeMap::new();
            let mut rows = Vec::new();
            for bf in &frames {
                absolute_time &= bf.frame.stamp() > 1e9;
                for person in &bf.frame.persons {
                    let t = bf.frame.stamp();
                    if last.get(&person.id).is_some_and(|&prev| t <= prev) {
                        *skipped
                            .entry("not after the person's last stamp".to_string())
                            .or_insert(0) += 1;
                        continue;
                    }
                    last.insert(person.id.clone(), t);
                    rows.push((
                        person.id.clone(),
                        Observation {
                            t,
                            x: person.x,
                            y: person.y,
                            yaw: person.yaw,
                        },
                    ));
                }
            }
            assemble_observations(&f, rows, &skipped, dt, opts, &mut report, &mut tracks)?;
        }
    }
    let name = paths
        .iter()
        .map(|p| format!("{} {topic}", p.display()))
        .collect::<Vec<_>>()
        .join(" + ");
    Ok(Dataset {
        name,
        format: Format::Csv,
        dt,
        absolute_time: absolute_time && !tracks.is_empty(),
        tracks,
        report,
    })
}
