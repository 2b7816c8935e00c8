//! Evaluation windows (observe n steps, predict m, stride 1) and the paper's sequence-to-sequence
//! training examples (each o_t paired with o_{t+1}).

use crate::pose::Pose;
use crate::track::Track;

/// One evaluation window of one track.
#[derive(Debug, Clone, Copy)]
pub struct Window<'a> {
    pub track: &'a str,
    pub observed: &'a [Pose],
    pub future: &'a [Pose],
}

/// How many windows a track of `len` steps gives.
pub fn window_count(len: usize, obs: usize, pred: usize) -> usize {
    (len + 1).saturating_sub(obs + pred)
}

/// Every window of `obs` + `pred` consecutive steps, stride 1, over every track long enough.
pub fn windows(tracks: &[Track], obs: usize, pred: usize) -> Vec<Window<'_>> {
    let mut out = Vec::new();
    for tr in tracks {
        for start in 0..window_count(tr.len(), obs, pred) {
            let w = &tr.poses[start..start + obs + pred];
            out.push(Window {
                track: &tr.id,
                observed: &w[..obs],
                future: &w[obs..],
            });
        }
    }
    out
}

/// Sequence-to-sequence training examples: slices of `len + 1` consecutive poses, stride
/// `stride`, each with the index in `tracks` of its track; the model reads poses `0..len` and
/// is scored on poses `1..=len` (o_{t+1} for o_t).
pub fn seq2seq(tracks: &[Track], len: usize, stride: usize) -> Vec<(usize, &[Pose])> {
    let stride = stride.max(1);
    tracks
        .iter()
        .enumerate()
        .flat_map(|(i, tr)| {
            let n = (tr.len()).saturating_sub(len);
            (0..n)
                .step_by(stride)
                .map(move |s| (i, &tr.poses[s..s + len + 1]))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(n: usize) -> Track {
        Track {
            id: "t".into(),
            poses: (0..n)
                .map(|i| Pose::new(i as f64, i as f64, 0.0, 0.0))
                .collect(),
        }
    }

    #[test]
    fn windows_stride_one() {
        let t = [track(21), track(19), track(20)];
        let w = windows(&t, 8, 12);
        assert_eq!(w.len(), 3, "2 + 0 + 1");
        assert_eq!(w[1].observed[0].x, 1.0);
        assert_eq!(w[1].future.len(), 12);
        assert_eq!(w[1].future[0].x, 9.0);
    }

    #[test]
    fn seq2seq_pairs_each_step_with_the_next() {
        let t = [track(5)];
        let s = seq2seq(&t, 3, 1);
        assert_eq!(s.len(), 2);
        assert_eq!(s[1].1.len(), 4);
        assert_eq!(s[1].1[0].x, 1.0);
    }
}
