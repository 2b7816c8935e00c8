//! Checks of what a client sends: poses and re-warm histories. Messages name the field.

use crate::api;
use crate::track::Observation;

/// What is wrong with a pose, if anything (NaN or infinite values).
pub(crate) fn bad_pose(x: f64, y: f64, yaw: Option<f64>) -> Option<String> {
    if !x.is_finite() {
        return Some(format!("x is {x}"));
    }
    if !y.is_finite() {
        return Some(format!("y is {y}"));
    }
    match yaw {
        Some(v) if !v.is_finite() => Some(format!("yaw is {v}")),
        _ => None,
    }
}

/// Checks a re-warm history: finite, increasing, before the frame, not too long.
pub(crate) fn rewarm_history(
    h: &[api::TimedPose],
    stamp: f64,
    max: usize,
) -> Result<Vec<Observation>, String> {
    if h.len() > max {
        return Err(format!(
            "history of {} poses: limit max_history = {max}",
            h.len()
        ));
    }
    let mut out: Vec<Observation> = Vec::with_capacity(h.len());
    for (i, p) in h.iter().enumerate() {
        if !p.t.is_finite() {
            return Err(format!("history[{i}].t is {}", p.t));
        }
        if let Some(m) = bad_pose(p.x, p.y, p.yaw) {
            return Err(format!("history[{i}]: {m}"));
        }
        if out.last().is_some_and(|l| p.t <= l.t) || p.t >= stamp {
            return Err(format!(
                "history[{i}].t = {} must increase and precede the frame's stamp {stamp}",
                p.t
            ));
        }
        out.push(Observation {
            t: p.t,
            x: p.x,
            y: p.y,
            yaw: p.yaw,
        });
    }
    Ok(out)
}
