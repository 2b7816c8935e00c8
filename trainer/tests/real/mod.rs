//! Real model inputs the trainer's tests share: features of real ETH/UCY poses.

use tpose_core::data::{LoadOptions, load};
use tpose_core::features::FeatureSpec;

/// `batch` rows of features of real zara1 tracks' first two poses (tracks repeat past the scene's count).
pub fn real_inputs(spec: &FeatureSpec, batch: usize) -> Vec<f32> {
    let ds = load(
        &tpose_testkit::data_root().join("eth-ucy/zara1/test"),
        None,
        &LoadOptions::default(),
    )
    .unwrap();
    let mut x = Vec::new();
    // More rows than the scene has tracks repeat them (the large plans' batches).
    for tr in ds.tracks.iter().cycle().take(batch) {
        x.extend(
            spec.encode_history(&tr.poses[..2])
                .pop()
                .unwrap_or_default(),
        );
    }
    x
}
