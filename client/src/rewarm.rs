//! The re-warm ring: each track's recent poses that the server took in, sent as the track's
//! history on the first frame of a new stream, so that a reconnect continues every track's
//! predictions at once instead of warming it up again.

use std::collections::{BTreeMap, VecDeque};

use tpose_api as api;

/// A track whose newest pose is this much older than the frame being sent is forgotten: the
/// server forgot it long before (its `track_ttl_s`, 10 s by default), and a ring must not grow
/// with tracks a client stopped sending without ending them.
pub const FORGET_AFTER_S: f64 = 30.0;

/// Each track's recent accepted poses, and the poses of the frame in flight.
#[derive(Debug, Clone)]
pub struct Rewarm {
    /// Only poses the server took in (answered with a prediction, warming up, or skipped for a
    /// newer frame): a pose it refused (NaN, a stamp not after the last) would be refused again
    /// in a re-warm history and restart the track cold.
    rings: BTreeMap<String, VecDeque<api::TimedPose>>,
    /// The poses of the frame sent last, until its answer says which were taken in.
    sent: BTreeMap<String, api::TimedPose>,
    ring_len: usize,
}

impl Rewarm {
    /// Rings of `ring_len` poses (at least one). The server re-warms from up to 40 grid steps
    /// (16 s at 0.4 s); more poses than that are not used.
    pub fn new(ring_len: usize) -> Rewarm {
        Rewarm {
            rings: BTreeMap::new(),
            sent: BTreeMap::new(),
            ring_len: ring_len.max(1),
        }
    }

    /// Readies `frame` to be sent. Forgets the tracks it ends and those long unseen, and
    /// remembers its poses. On a `new_stream` (which knows none of the tracks) each observation
    /// without a history of its own gets its track's ring as history, and no track is named
    /// ended. Returns how many history poses each observation carries.
    pub fn prepare(&mut self, frame: &mut api::TrackRequest, new_stream: bool) -> Vec<usize> {
        for id in &frame.ended_track_ids {
            self.rings.remove(id);
        }
        if new_stream {
            frame.ended_track_ids.clear();
        }
        // A NaN stamp (which the server refuses) forgets nothing.
        let oldest = frame.stamp - FORGET_AFTER_S;
        self.rings
            .retain(|_, r| r.back().is_none_or(|p| p.t >= oldest || oldest.is_nan()));
        self.sent.clear();
        let mut history = Vec::with_capacity(frame.poses.len());
        for o in &mut frame.poses {
            let ring = self.rings.entry(o.track_id.clone()).or_default();
            if new_stream && o.history.is_empty() {
                o.history = ring.iter().cloned().collect();
            }
            history.push(o.history.len());
            self.sent.insert(
                o.track_id.clone(),
                api::TimedPose {
                    t: frame.stamp,
                    x: o.x,
                    y: o.y,
                    yaw: o.yaw,
                },
            );
        }
        history
    }

    /// The answer to the frame prepared last: its poses that the server took in join their
    /// tracks' rings. A frame refused whole adds nothing.
    pub fn answered(&mut self, answer: &api::TrackResponse) {
        let mut sent = std::mem::take(&mut self.sent);
        if answer.frame_error.is_some() {
            return;
        }
        for r in &answer.results {
            let (Some(pose), true) = (sent.remove(&r.track_id), taken_in(r)) else {
                continue;
            };
            let Some(ring) = self.rings.get_mut(&r.track_id) else {
                continue;
            };
            ring.push_back(pose);
            while ring.len() > self.ring_len {
                ring.pop_front();
            }
        }
    }

    /// The frame prepared last got no answer (the stream broke): its poses are not known to be
    /// taken in, so none joins a ring.
    pub fn unanswered(&mut self) {
        self.sent.clear();
    }

    /// A track's ring, oldest first.
    pub fn ring(&self, track_id: &str) -> impl Iterator<Item = &api::TimedPose> {
        self.rings.get(track_id).into_iter().flatten()
    }

    /// How many tracks have a ring.
    pub fn tracks(&self) -> usize {
        self.rings.len()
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

#[cfg(test)]
mod tests {
    use super::*;
    use api::error::Code;

    fn frame(t: f64, ids: &[&str], ended: &[&str]) -> api::TrackRequest {
        api::TrackRequest {
            stamp: t,
            poses: ids
                .iter()
                .map(|id| api::Observation {
                    track_id: (*id).into(),
                    x: t,
                    ..Default::default()
                })
                .collect(),
            ended_track_ids: ended.iter().map(|s| (*s).into()).collect(),
            ..Default::default()
        }
    }

    /// An answer to `r`: a prediction for every track but those of `refused`.
    fn answer(r: &api::TrackRequest, refused: &[(&str, Code)]) -> api::TrackResponse {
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
            stamp: r.stamp,
            results,
            ..Default::default()
        }
    }

    fn times(r: &api::Observation) -> Vec<f64> {
        r.history.iter().map(|p| p.t).collect()
    }

    #[test]
    fn a_new_stream_gets_the_rings_and_ends_nothing() {
        let mut w = Rewarm::new(3);
        for t in 0..5 {
            let mut f = frame(f64::from(t), &["1", "2"], &[]);
            assert_eq!(w.prepare(&mut f, t == 0), vec![0, 0]);
            w.answered(&answer(&f, &[]));
        }
        let mut f = frame(5.0, &["1"], &["2"]);
        w.prepare(&mut f, false);
        assert_eq!(f.ended_track_ids, vec!["2".to_string()]);
        w.answered(&answer(&f, &[]));
        assert_eq!(w.tracks(), 1);
        let mut f = frame(6.0, &["1", "3"], &["9"]);
        assert_eq!(w.prepare(&mut f, true), vec![3, 0]);
        assert_eq!(times(&f.poses[0]), vec![3.0, 4.0, 5.0]);
        assert!(f.ended_track_ids.is_empty());
        w.answered(&answer(&f, &[]));
        let mut f = frame(7.0, &["1", "3"], &[]);
        w.prepare(&mut f, false);
        assert!(f.poses.iter().all(|p| p.history.is_empty()));
    }

    #[test]
    fn only_the_poses_the_server_took_in_are_re_sent() {
        let mut w = Rewarm::new(10);
        for (t, refused) in [
            (0.0, vec![]),
            (1.0, vec![("1", Code::InvalidPose)]),
            (2.0, vec![("1", Code::WarmingUp)]),
            (3.0, vec![("1", Code::TimeNotIncreasing)]),
            (4.0, vec![("1", Code::Skipped)]),
        ] {
            let mut f = frame(t, &["1"], &[]);
            w.prepare(&mut f, false);
            w.answered(&answer(&f, &refused));
        }
        // A frame refused whole, and one whose answer never came.
        let mut f = frame(5.0, &["1"], &[]);
        w.prepare(&mut f, false);
        let mut refused = answer(&f, &[]);
        refused.frame_error = Some(api::Error::default());
        w.answered(&refused);
        let mut f = frame(6.0, &["1"], &[]);
        w.prepare(&mut f, false);
        w.unanswered();
        let mut f = frame(7.0, &["1"], &[]);
        w.prepare(&mut f, true);
        assert_eq!(times(&f.poses[0]), vec![0.0, 2.0, 4.0]);
    }

    #[test]
    fn a_track_long_unseen_is_forgotten_and_its_own_history_is_kept() {
        let mut w = Rewarm::new(5);
        let mut f = frame(0.0, &["old", "own"], &[]);
        w.prepare(&mut f, false);
        w.answered(&answer(&f, &[]));
        let mut f = frame(FORGET_AFTER_S + 1.0, &["own"], &[]);
        f.poses[0].history = vec![api::TimedPose {
            t: 30.5,
            ..Default::default()
        }];
        assert_eq!(w.prepare(&mut f, true), vec![1]);
        assert_eq!(times(&f.poses[0]), vec![30.5]);
        assert_eq!(w.ring("old").count(), 0);
        assert_eq!(w.tracks(), 1);
    }
}
