//! ATC shopping centre: `time(unix s), person, x, y, speed, motion_angle`; the motion angle is the
//! yaw (direction of travel, counter-clockwise from x).

use std::path::Path;

use super::rows::{FileRows, numbered_lines, person_key};
use crate::error::Result;
use crate::track::Observation;

pub(crate) fn read(path: &Path, text: &str) -> Result<FileRows> {
    let mut out = FileRows::new(path, true);
    let names = ["time", "person", "x", "y", "speed", "motion_angle"];
    for (line, l) in numbered_lines(text) {
        let f = out.fields(line, l, Some(','), &names)?;
        let obs = Observation {
            t: out.num(line, "time", f[0])?,
            x: out.num(line, "x", f[2])?,
            y: out.num(line, "y", f[3])?,
            yaw: Some(out.num(line, "motion_angle", f[5])?),
        };
        out.num(line, "speed", f[4])?;
        out.push(person_key(f[1]), line, obs);
    }
    Ok(out)
}
