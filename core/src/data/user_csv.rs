//! A user's own tracker log: a header `time,track_id,x,y` or `time,track_id,x,y,yaw`, then one row
//! per observation. Time in seconds (unix seconds make time-of-day features meaningful), x and y in
//! metres in a fixed world frame, yaw in radians counter-clockwise from x; without a yaw column the
//! heading is derived from motion.

use std::path::Path;

use super::rows::{FileRows, numbered_lines};
use crate::error::{Error, Result};
use crate::track::Observation;

/// Times from this many seconds on are read as unix time (after 2001-09-09).
const UNIX_TIME_FROM: f64 = 1e9;

pub(crate) fn read(path: &Path, text: &str) -> Result<FileRows> {
    let mut lines = numbered_lines(text);
    let Some((hline, header)) = lines.next() else {
        return Err(Error::parse(
            path,
            1,
            "empty file: expected a header `time,track_id,x,y[,yaw]`",
        ));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let has_yaw = match cols.as_slice() {
        ["time", "track_id", "x", "y"] => false,
        ["time", "track_id", "x", "y", "yaw"] => true,
        _ => {
            return Err(Error::parse(
                path,
                hline,
                format!(
                    "header must be `time,track_id,x,y` or `time,track_id,x,y,yaw`, found `{header}`"
                ),
            ));
        }
    };
    let mut out = FileRows::new(path, true);
    for (line, l) in lines {
        let f = out.fields(line, l, Some(','), &cols)?;
        let t = out.num(line, "time", f[0])?;
        out.absolute_time &= t >= UNIX_TIME_FROM;
        if f[1].is_empty() {
            return Err(Error::parse(path, line, "empty track_id"));
        }
        let obs = Observation {
            t,
            x: out.num(line, "x", f[2])?,
            y: out.num(line, "y", f[3])?,
            yaw: if has_yaw {
                Some(out.num(line, "yaw", f[4])?)
            } else {
                None
            },
        };
        out.push(f[1].to_string(), line, obs);
    }
    Ok(out)
}
