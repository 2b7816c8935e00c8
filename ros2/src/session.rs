//! From tracker messages to `Track` frames: one [`InputFrame`] per message (its stamp, frame and
//! persons), and which tracks ended since the last frame.

use std::collections::{BTreeSet, HashMap};

use tpose_api as api;

use crate::msg::input::{People, TrackedPersons};
use crate::msg::{Header, Time};
use crate::options::Options;

/// Yaw variance (rad²) at or above which a tracker marks the orientation unknown (SPENCER
/// writes 99999).
const UNKNOWN_YAW_VARIANCE: f64 = 1e4;

/// One person in one message.
#[derive(Debug, Clone, PartialEq)]
pub struct PersonPose {
    pub id: String,
    pub x: f64,
    pub y: f64,
    pub yaw: Option<f64>,
}

/// One tracker message as the bridge sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct InputFrame {
    /// The message's `header.stamp`, as sent (outputs carry it unchanged).
    pub time: Time,
    pub frame_id: String,
    pub persons: Vec<PersonPose>,
    /// Tracks in the message but not observed in it (occluded, left out): not ended.
    pub held: Vec<String>,
}

impl InputFrame {
    fn new(header: &Header, persons: Vec<PersonPose>, held: Vec<String>) -> InputFrame {
        InputFrame {
            time: header.stamp,
            frame_id: header.frame_id.clone(),
            persons,
            held,
        }
    }

    /// The frame's time in seconds.
    pub fn stamp(&self) -> f64 {
        self.time.as_secs()
    }

    /// Track ids are the tracker's (decimal); yaw from the pose's quaternion when it is set and
    /// its variance says known, else none (the server derives it from motion).
    pub fn from_tracked_persons(m: &TrackedPersons, skip_occluded: bool) -> InputFrame {
        let persons = m
            .tracks
            .iter()
            .filter(|t| !(skip_occluded && t.is_occluded))
            .map(|t| {
                let p = &t.pose.pose;
                let yaw_known = t.pose.covariance.0[35] < UNKNOWN_YAW_VARIANCE;
                PersonPose {
                    id: t.track_id.to_string(),
                    x: p.position.x,
                    y: p.position.y,
                    yaw: if yaw_known { p.orientation.yaw() } else { None },
                }
            })
            .collect();
        let held = m
            .tracks
            .iter()
            .filter(|t| skip_occluded && t.is_occluded)
            .map(|t| t.track_id.to_string())
            .collect();
        InputFrame::new(&m.header, persons, held)
    }

    /// The person's name is the track id; `people_msgs` carries no orientation.
    pub fn from_people(m: &People) -> InputFrame {
        let persons = m
            .people
            .iter()
            .map(|p| PersonPose {
                id: p.name.clone(),
                x: p.position.x,
                y: p.position.y,
                yaw: None,
            })
            .collect();
        InputFrame::new(&m.header, persons, Vec::new())
    }
}

/// Which tracks the tracker has: a track ends when it leaves the tracker's messages. (The
/// re-warm rings and reconnects are the client library's: [`tpose_client::Tracker`].)
#[derive(Debug, Default)]
pub struct Session {
    live: BTreeSet<String>,
    /// Each live track's latest observed position and its time.
    last: HashMap<String, (f64, f64, f64)>,
    /// Each live track's observed velocity at the latest frame (from its previous
    /// observation), what `initial_twist` says.
    velocity: HashMap<String, [f64; 2]>,
}

/// Observations further apart than this give no velocity (the track was lost between them).
const MAX_VELOCITY_GAP_S: f64 = 2.0;

impl Session {
    pub fn new() -> Session {
        Session::default()
    }

    /// The `Track` frame for `f` (no histories: the client adds them on a new stream).
    /// The observed velocity of `track_id` at the latest frame (None on its first frame).
    pub fn velocity(&self, track_id: &str) -> Option<[f64; 2]> {
        self.velocity.get(track_id).copied()
    }

    pub fn request(
        &mut self,
        f: &InputFrame,
        options: &api::PredictionOptions,
    ) -> api::TrackRequest {
        // A track ends when it leaves the tracker's message; an occluded one is held.
        let now: BTreeSet<String> = f
            .persons
            .iter()
            .map(|p| p.id.clone())
            .chain(f.held.iter().cloned())
            .collect();
        let ended: Vec<String> = self.live.difference(&now).cloned().collect();
        let poses = f
            .persons
            .iter()
            .map(|p| api::Observation {
                track_id: p.id.clone(),
                x: p.x,
                y: p.y,
                yaw: p.yaw,
                history: Vec::new(),
            })
            .collect();
        let t = f.stamp();
        self.velocity.clear();
        for p in &f.persons {
            if let Some(&(t0, x0, y0)) = self.last.get(&p.id)
                && t > t0
                && t - t0 <= MAX_VELOCITY_GAP_S
            {
                let v = [(p.x - x0) / (t - t0), (p.y - y0) / (t - t0)];
                self.velocity.insert(p.id.clone(), v);
            }
            self.last.insert(p.id.clone(), (t, p.x, p.y));
        }
        self.last.retain(|id, _| now.contains(id));
        self.live = now;
        api::TrackRequest {
            options: Some(options.clone()),
            stamp: f.stamp(),
            poses,
            ended_track_ids: ended,
            frame_id: f.frame_id.clone(),
        }
    }
}

/// The configured options as the API's; `samples`: return the sampled trajectories too.
pub fn prediction_options(o: &Options, samples: bool) -> api::PredictionOptions {
    let mode = match o.mode.as_deref() {
        Some("sampled") => api::RolloutMode::Sampled,
        Some("mean") => api::RolloutMode::Mean,
        Some("paper") => api::RolloutMode::Paper,
        _ => api::RolloutMode::Unspecified,
    };
    api::PredictionOptions {
        horizon_s: o.horizon_s,
        samples: o.samples,
        return_samples: Some(samples),
        seed: o.seed,
        model: o.model.clone(),
        mode: mode as i32,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(t: f64, ids: &[&str]) -> InputFrame {
        InputFrame {
            time: Time::from_secs(t).unwrap_or_default(),
            frame_id: "map".into(),
            persons: ids
                .iter()
                .map(|id| PersonPose {
                    id: (*id).into(),
                    x: t,
                    y: 0.0,
                    yaw: None,
                })
                .collect(),
            held: Vec::new(),
        }
    }

    #[test]
    fn an_occluded_track_is_held_not_ended() {
        let mut s = Session::new();
        let o = prediction_options(&Options::default(), false);
        s.request(&frame(0.0, &["1", "2"]), &o);
        let mut f = frame(1.0, &["1"]);
        f.held = vec!["2".into()];
        let r = s.request(&f, &o);
        assert!(r.ended_track_ids.is_empty(), "{:?}", r.ended_track_ids);
        assert_eq!(r.poses.len(), 1);
        let r = s.request(&frame(2.0, &["1"]), &o);
        assert_eq!(r.ended_track_ids, vec!["2".to_string()]);
    }
}
