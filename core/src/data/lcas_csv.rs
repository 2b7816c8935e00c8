//! The paper's L-CAS/STRANDS CSV: `frame, person, x, y, rot_z, rot_w, scene`, yaw as the z and w
//! parts of a quaternion, an optional header line. Frames are at `fps` (default 2.5 Hz).

use std::path::Path;

use super::rows::{FileRows, numbered_lines, person_key};
use crate::error::{Error, Result};
use crate::pose::quat_to_yaw;
use crate::track::Observation;

pub(crate) fn read(path: &Path, text: &str, fps: Option<f64>) -> Result<FileRows> {
    let fps = fps.unwrap_or(2.5);
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "fps must be > 0, got {fps}"
        )));
    }
    let mut out = FileRows::new(path, false);
    let names = ["frame", "person", "x", "y", "rot_z", "rot_w", "scene"];
    for (i, (line, l)) in numbered_lines(text).enumerate() {
        let f = out.fields(line, l, Some(','), &names)?;
        if i == 0 && f[0].eq_ignore_ascii_case("frame") {
            continue; // header
        }
        let frame = out.num(line, "frame", f[0])?;
        let (qz, qw) = (out.num(line, "rot_z", f[4])?, out.num(line, "rot_w", f[5])?);
        let yaw = if !(qz.is_finite() && qw.is_finite()) {
            f64::NAN // counted as skipped by `push`
        } else if qz.hypot(qw) < 1e-9 {
            return Err(Error::parse(path, line, "rot_z and rot_w are both zero"));
        } else {
            quat_to_yaw(qz, qw)
        };
        let obs = Observation {
            t: frame / fps,
            x: out.num(line, "x", f[2])?,
            y: out.num(line, "y", f[3])?,
            yaw: Some(yaw),
        };
        out.push(format!("{}#{}", f[6], person_key(f[1])), line, obs);
    }
    Ok(out)
}
