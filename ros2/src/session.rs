//! From tracker messages to `Track` frames: one [`InputFrame`] per message (its stamp, frame and
//! persons), and the stream's state: which tracks ended since the last frame, and each track's
//! recent poses, sent as history on the first frame of a new stream so that a reconnect re-warms
//! every track instead of starting it cold.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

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

/// One `Track` stream's view of the tracks.
#[derive(Debug)]
pub struct Session {
    rings: BTreeMap<String, VecDeque<api::TimedPose>>,
    ring_len: usize,
    live: BTreeSet<String>,
    /// The next frame opens a new stream: send each track's ring as its history.
    rewarm: bool,
}

impl Session {
    pub fn new(ring_len: usize) -> Session {
        Session {
            rings: BTreeMap::new(),
            ring_len: ring_len.max(1),
            live: BTreeSet::new(),
            rewarm: false,
        }
    }

    /// The stream broke: the next frame goes to a new one, which knows none of the tracks.
    pub fn reconnected(&mut self) {
        self.rewarm = true;
    }

    /// The `Track` frame for `f`; remembers its poses.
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
        for id in &ended {
            self.rings.remove(id);
        }
        let rewarm = std::mem::take(&mut self.rewarm);
        let poses = f
            .persons
            .iter()
            .map(|p| {
                let ring = self.rings.entry(p.id.clone()).or_default();
                let history = if rewarm {
                    ring.iter().cloned().collect()
                } else {
                    Vec::new()
                };
                ring.push_back(api::TimedPose {
                    t: f.stamp(),
                    x: p.x,
                    y: p.y,
                    yaw: p.yaw,
                });
                while ring.len() > self.ring_len {
                    ring.pop_front();
                }
                api::Observation {
                    track_id: p.id.clone(),
                    x: p.x,
                    y: p.y,
                    yaw: p.yaw,
                    history,
                }
            })
            .collect();
        self.live = now;
        api::TrackRequest {
            options: Some(options.clone()),
            stamp: f.stamp(),
            poses,
            ended_track_ids: if rewarm { Vec::new() } else { ended },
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
        let mut s = Session::new(3);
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

    #[test]
    fn tracks_that_leave_are_ended_and_a_reconnect_sends_the_rings() {
        let mut s = Session::new(3);
        let o = prediction_options(&Options::default(), false);
        for t in 0..5 {
            let r = s.request(&frame(f64::from(t), &["1", "2"]), &o);
            assert!(r.ended_track_ids.is_empty());
            assert!(r.poses.iter().all(|p| p.history.is_empty()));
        }
        let r = s.request(&frame(5.0, &["1"]), &o);
        assert_eq!(r.ended_track_ids, vec!["2".to_string()]);
        s.reconnected();
        let r = s.request(&frame(6.0, &["1", "3"]), &o);
        // Track 1's last three poses (t = 3, 4, 5) re-warm it; 3 is new; nothing is ended on a
        // stream that never knew the tracks.
        let h: Vec<f64> = r.poses[0].history.iter().map(|p| p.t).collect();
        assert_eq!(h, vec![3.0, 4.0, 5.0]);
        assert!(r.poses[1].history.is_empty());
        assert!(r.ended_track_ids.is_empty());
        let r = s.request(&frame(7.0, &["1", "3"]), &o);
        assert!(r.poses.iter().all(|p| p.history.is_empty()));
    }
}
