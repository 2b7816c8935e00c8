//! The seed of one prediction's draws, the same live and in the offline replay.

use crate::data::split::{FNV1A_OFFSET, fnv1a_extend};

/// The seed of one prediction's draws: a function of what the promise names (the request's
/// seed, the model version, the track and the time the prediction starts from, the last grid
/// pose of its history) and of nothing else: not of the other tracks of its frame or batch, not
/// of how many predictions came before. FNV-1a over those, then SplitMix64's finaliser so that
/// neighbouring stamps give unrelated streams.
pub fn prediction_seed(seed: u64, model_version: &str, track_id: &str, t: f64) -> u64 {
    let h = [
        &seed.to_le_bytes()[..],
        model_version.as_bytes(),
        &[0xff],
        track_id.as_bytes(),
        &[0xff],
        &t.to_bits().to_le_bytes(),
    ]
    .into_iter()
    .fold(FNV1A_OFFSET, fnv1a_extend);
    let mut z = h.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_named_input_moves_the_seed() {
        let s = prediction_seed(7, "abc", "p1", 0.4);
        assert_eq!(s, prediction_seed(7, "abc", "p1", 0.4));
        for other in [
            prediction_seed(8, "abc", "p1", 0.4),
            prediction_seed(7, "abd", "p1", 0.4),
            prediction_seed(7, "abc", "p2", 0.4),
            prediction_seed(7, "abc", "p1", 0.8),
            // The separators keep the fields apart.
            prediction_seed(7, "abcp", "1", 0.4),
        ] {
            assert_ne!(s, other);
        }
    }
}
