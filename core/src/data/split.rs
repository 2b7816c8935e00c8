//! A deterministic split of tracks by person, for data sets that come without one (ATC, L-CAS):
//! every piece of one person's track lands on the same side.

use crate::track::Track;

/// Which side of a split.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Train,
    Val,
}

/// FNV-1a: stable across platforms and versions, unlike `DefaultHasher`.
pub fn fnv1a(s: &str) -> u64 {
    fnv1a_extend(FNV1A_OFFSET, s.as_bytes())
}

/// FNV-1a's starting value.
pub const FNV1A_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a of `h` continued over `bytes` (to hash several fields without joining them).
pub fn fnv1a_extend(h: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
}

/// The person a track id belongs to: the id without the `~n` suffix of pieces after gaps.
pub fn person_of(track_id: &str) -> &str {
    track_id.split('~').next().unwrap_or(track_id)
}

/// The scene a track id belongs to: its file stem (ids are `<file stem>#<person>[~n]`).
pub fn scene_of(track_id: &str) -> &str {
    track_id.split('#').next().unwrap_or(track_id)
}

/// The tracks on `part` of a split that puts a `val_fraction` of persons on the validation side.
pub fn split_by_person(tracks: Vec<Track>, val_fraction: f64, part: Part) -> Vec<Track> {
    match part {
        Part::Val => band_by_person(tracks, 0.0, val_fraction),
        Part::Train => band_by_person(tracks, val_fraction, 1.0),
    }
}

/// The tracks whose person's hash, as a share in [0, 1), lies in `[lo, hi)`: bands of one hash
/// nest, so a split's training side can be cut again (the sites' test, val and train bands).
pub fn band_by_person(tracks: Vec<Track>, lo: f64, hi: f64) -> Vec<Track> {
    let at = |f: f64| (f.clamp(0.0, 1.0) * 10_000.0) as u64;
    let (lo, hi) = (at(lo), if hi >= 1.0 { u64::MAX } else { at(hi) });
    tracks
        .into_iter()
        .filter(|t| {
            let h = fnv1a(person_of(&t.id)) % 10_000;
            lo <= h && h < hi
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;

    #[test]
    fn the_scene_is_the_file_stem() {
        assert_eq!(scene_of("students001_train#12~1"), "students001_train");
        assert_eq!(scene_of("plain"), "plain");
    }

    #[test]
    fn pieces_of_one_person_stay_together_and_sides_partition() {
        let t = |id: &str| Track {
            id: id.into(),
            poses: vec![Pose::new(0.0, 0.0, 0.0, 0.0)],
        };
        let all: Vec<Track> = (0..200)
            .flat_map(|i| [t(&format!("f#{i}")), t(&format!("f#{i}~1"))])
            .collect();
        let val = split_by_person(all.clone(), 0.3, Part::Val);
        let train = split_by_person(all.clone(), 0.3, Part::Train);
        assert_eq!(val.len() + train.len(), all.len());
        assert!(val.len() > 80 && val.len() < 160, "{}", val.len());
        for v in &val {
            assert!(!train.iter().any(|tr| person_of(&tr.id) == person_of(&v.id)));
        }
    }
}
