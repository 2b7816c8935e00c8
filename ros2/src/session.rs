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
    /// Each track's recent poses that the server took in (answered with a prediction, warming
    /// up or skipped for a newer frame): a pose it refused (NaN, a stamp not after the last)
    /// would be refused again in a re-warm history and restart the track cold.
    rings: BTreeMap<String, VecDeque<api::TimedPose>>,
    /// The poses of the frame sent last, until its answer says which were taken in.
    sent: BTreeMap<String, api::TimedPose>,
    ring_len: usize,
    live: BTreeSet<String>,
    /// The next frame opens a new stream: send each track's ring as its history.
    rewarm: bool,
}

impl Session {
    pub fn new(ring_len: usize) -> Session {
        Session {
            rings: BTreeMap::new(),
            sent: BTreeMap::new(),
            ring_len: ring_len.max(1),
            live: BTreeSet::new(),
            rewarm: false,
        }
    }

    /// The stream broke: the next frame goes to a new one, which knows none of the tracks.
    pub fn reconnected(&mut self) {
        self.sent.clear();
        self.rewarm = true;
    }

    /// The answer to the frame sent last: its poses that the server took in join their tracks'
    /// rings.
    pub fn answered(&mut self, answer: &api::TrackResponse) {
        let mut sent = std::mem::take(&mut self.sent);
        if answer.frame_error.is_some() {
            return;
        }
        for r in &answer.results {
            let Some(pose) = sent.remove(&r.track_id) else {
                continue;
            };
            if !taken_in(r) {
                continue;
            }
            let Some(ring) = self.rings.get_mut(&r.track_id) else {
                continue;
            };
            ring.push_back(pose);
            while ring.len() > self.ring_len {
                ring.pop_front();
            }
        }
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
        self.sent.clear();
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
                self.sent.insert(
                    p.id.clone(),
                    api::TimedPose {
                        t: f.stamp(),
                        x: p.x,
                        y: p.y,
                        yaw: p.yaw,
                    },
                );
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

/// Whether the server took a track's pose in: it predicted, is warming up, or skipped the frame
/// for a newer one (the pose is taken in all the same).
fn taken_in(r: &api::TrackResult) -> bool {
    use api::error::Code;
    match &r.result {
        Some(api::track_result::Result::Prediction(_)) => true,
        Some(api::track_result::Result::Error(e)) => {
            e.code == Code::WarmingUp as i32 || e.code == Code::Skipped as i32
        }
        None => false,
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
            s.answered(&answer(&r, &[]));
        }
        let r = s.request(&frame(5.0, &["1"]), &o);
        assert_eq!(r.ended_track_ids, vec!["2".to_string()]);
        s.answered(&answer(&r, &[]));
        s.reconnected();
        let r = s.request(&frame(6.0, &["1", "3"]), &o);
        // Track 1's last three poses (t = 3, 4, 5) re-warm it; 3 is new; nothing is ended on a
        // stream that never knew the tracks.
        let h: Vec<f64> = r.poses[0].history.iter().map(|p| p.t).collect();
        assert_eq!(h, vec![3.0, 4.0, 5.0]);
        assert!(r.poses[1].history.is_empty());
        assert!(r.ended_track_ids.is_empty());
        s.answered(&answer(&r, &[]));
        let r = s.request(&frame(7.0, &["1", "3"]), &o);
        assert!(r.poses.iter().all(|p| p.history.is_empty()));
    }

    /// An answer to `r`: a prediction for every track but those of `refused`, which get the
    /// code given.
    fn answer(r: &api::TrackRequest, refused: &[(&str, api::error::Code)]) -> api::TrackResponse {
        let results = r
            .poses
            .iter()
            .map(|p| api::TrackResult {
                track_id: p.track_id.clone(),
                result: Some(match refused.iter().find(|(id, _)| *id == p.track_id) {
                    Some((_, code)) => api::track_result::Result::Error(api::Error {
                        code: *code as i32,
                        message: String::new(),
                    }),
                    None => api::track_result::Result::Prediction(api::Prediction::default()),
                }),
            })
            .collect();
        api::TrackResponse {
            frame_id: r.frame_id.clone(),
            stamp: r.stamp,
            results,
            frame_error: None,
        }
    }

    #[test]
    fn a_reconnect_re_sends_only_the_poses_the_server_took_in() {
        use api::error::Code;
        let mut s = Session::new(10);
        let o = prediction_options(&Options::default(), false);
        for (t, refused) in [
            (0.0, vec![]),
            (1.0, vec![("1", Code::InvalidPose)]),
            (2.0, vec![("1", Code::WarmingUp)]),
            (3.0, vec![("1", Code::TimeNotIncreasing)]),
            (4.0, vec![("1", Code::Skipped)]),
        ] {
            let r = s.request(&frame(t, &["1"]), &o);
            s.answered(&answer(&r, &refused));
        }
        // A frame the server refused whole, and one whose answer never came (the stream broke).
        let r = s.request(&frame(5.0, &["1"]), &o);
        let mut refused = answer(&r, &[]);
        refused.frame_error = Some(api::Error::default());
        s.answered(&refused);
        let _ = s.request(&frame(6.0, &["1"]), &o);
        s.reconnected();
        let r = s.request(&frame(7.0, &["1"]), &o);
        let h: Vec<f64> = r.poses[0].history.iter().map(|p| p.t).collect();
        assert_eq!(h, vec![0.0, 2.0, 4.0]);
    }
}
