//! ETH/UCY (Social-GAN split): `frame person x y`, whitespace-separated; 10 frames = 0.4 s.

use std::path::Path;

use super::rows::{FileRows, numbered_lines, person_key};
use crate::error::Result;
use crate::track::Observation;

/// Video frames per second of the annotation: frames step by 10 per 0.4 s.
const FRAMES_PER_SECOND: f64 = 25.0;

pub(crate) fn read(path: &Path, text: &str) -> Result<FileRows> {
    let mut out = FileRows::new(path, false);
    for (line, l) in numbered_lines(text) {
        let f = out.fields(line, l, None, &["frame", "person", "x", "y"])?;
        let frame = out.num(line, "frame", f[0])?;
        let obs = Observation {
            t: frame / FRAMES_PER_SECOND,
            x: out.num(line, "x", f[2])?,
            y: out.num(line, "y", f[3])?,
            yaw: None,
        };
        out.push(person_key(f[1]), line, obs);
    }
    Ok(out)
}
