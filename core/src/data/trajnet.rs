//! TrajNet++ ndjson: one JSON object a line, `{"scene": {"id","p","s","e","fps","tag"}}` or
//! `{"track": {"f","p","x","y"}}`; frames at the scenes' `fps` (or `fps`, default 2.5 Hz).

use std::path::Path;

use serde::Deserialize;

use super::rows::{FileRows, numbered_lines};
use crate::error::{Error, Result};
use crate::track::Observation;

#[derive(Deserialize)]
#[serde(rename_all = "lowercase")]
enum Line {
    Scene(Scene),
    Track(TrackRow),
}

#[derive(Deserialize)]
struct Scene {
    fps: Option<f64>,
}

#[derive(Deserialize)]
struct TrackRow {
    f: f64,
    p: serde_json::Value,
    x: Option<f64>,
    y: Option<f64>,
}

pub(crate) fn read(path: &Path, text: &str, fps: Option<f64>) -> Result<FileRows> {
    let mut out = FileRows::new(path, false);
    let mut scene_fps: Option<f64> = None;
    for (line, l) in numbered_lines(text) {
        let parsed: Line = serde_json::from_str(l).map_err(|e| {
            Error::parse(
                path,
                line,
                format!("not a TrajNet++ scene or track line: {e}"),
            )
        })?;
        match parsed {
            Line::Scene(s) => {
                if let (Some(new), Some(old)) = (s.fps, scene_fps)
                    && new != old
                {
                    return Err(Error::parse(
                        path,
                        line,
                        format!("scene fps {new} differs from {old}"),
                    ));
                }
                scene_fps = scene_fps.or(s.fps);
            }
            Line::Track(r) => {
                let rate = fps.or(scene_fps).unwrap_or(2.5);
                let key = match &r.p {
                    serde_json::Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                let obs = Observation {
                    t: r.f / rate,
                    x: r.x.unwrap_or(f64::NAN),
                    y: r.y.unwrap_or(f64::NAN),
                    yaw: None,
                };
                out.push(key, line, obs);
            }
        }
    }
    Ok(out)
}
