//! Checks of what a client sends: poses and re-warm histories. Messages name the field.

use tpose_api as api;
use tpose_core::track::Observation;

/// The largest |x| or |y| accepted (m): room for UTM northings and Earth-centred frames, while
/// the sample statistics keep millimetres (an f64 near 1e8 resolves 15 nm).
pub const MAX_COORDINATE_M: f64 = 1e8;
/// The largest |t| accepted (s): Unix time in seconds until the year 2286. Milliseconds or
/// nanoseconds sent as seconds are refused here, rather than every frame restarting its tracks.
pub const MAX_TIME_S: f64 = 1e10;

/// What is wrong with a pose, if anything (NaN, infinite or out-of-range values).
pub(crate) fn bad_pose(x: f64, y: f64, yaw: Option<f64>) -> Option<String> {
    for (name, v) in [("x", x), ("y", y)] {
        if !v.is_finite() {
            return Some(format!("{name} is {v}"));
        }
        if v.abs() > MAX_COORDINATE_M {
            return Some(format!("{name} = {v} m is beyond ±{MAX_COORDINATE_M:e} m"));
        }
    }
    match yaw {
        Some(v) if !v.is_finite() => Some(format!("yaw is {v}")),
        _ => None,
    }
}

/// What is wrong with a time (s), if anything.
pub(crate) fn bad_time(t: f64) -> Option<String> {
    if !t.is_finite() {
        return Some(format!("is {t}"));
    }
    (t.abs() > MAX_TIME_S).then(|| {
        format!("= {t} is beyond ±{MAX_TIME_S:e} s: times are seconds (milliseconds sent?)")
    })
}

/// Checks a re-warm history: finite, increasing, before the frame, not too long. Returns the
/// poses after its last gap longer than `max_gap_s` (none if the frame itself comes after such a
/// gap), as a stream with that gap would have restarted the track; so a replay spans at most
/// `max` gaps of `max_gap_s`, however far apart the times are.
pub(crate) fn rewarm_history(
    h: &[api::TimedPose],
    stamp: f64,
    max: usize,
    max_gap_s: f64,
) -> Result<Vec<Observation>, String> {
    if h.len() > max {
        return Err(format!(
            "history of {} poses: limit max_history = {max}",
            h.len()
        ));
    }
    let mut out: Vec<Observation> = Vec::with_capacity(h.len());
    for (i, p) in h.iter().enumerate() {
        if let Some(m) = bad_time(p.t) {
            return Err(format!("history[{i}].t {m}"));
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
    let next_t = |i: usize| out.get(i + 1).map_or(stamp, |o| o.t);
    let restart = (0..out.len())
        .rev()
        .find(|&i| next_t(i) - out[i].t > max_gap_s)
        .map_or(0, |i| i + 1);
    out.drain(..restart);
    Ok(out)
}

/// A Predict as the frame it is answered by: a Track stream's first frame, its newest pose
/// with the rest as the re-warm history. The error says what is wrong with the request.
pub fn predict_as_frame(req: api::PredictRequest) -> Result<api::TrackRequest, String> {
    let Some((last, history)) = req.history.split_last() else {
        return Err("history is empty: send the track's recent poses".into());
    };
    if let Some(m) = bad_time(last.t) {
        return Err(format!("history[{}].t {m}", history.len()));
    }
    Ok(api::TrackRequest {
        options: req.options,
        stamp: last.t,
        poses: vec![api::Observation {
            track_id: req.track_id,
            x: last.x,
            y: last.y,
            yaw: last.yaw,
            history: history.to_vec(),
        }],
        ended_track_ids: Vec::new(),
        frame_id: String::new(),
    })
}
