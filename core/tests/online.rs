//! The offline replay of the online correction (`tpose_core::online::replay`, what
//! `tpose-train eval --online` runs) on a real site the model never saw: L-CAS's validation
//! persons through `models/default-eth-ucy.onnx` (ETH/UCY only). With the correction the 2σ
//! regions hold closer to 86.5 % than the fitted ones, the served mean is no worse than the
//! model's alone by more than the experts' regret allows here, and a replay with it off is the
//! model alone exactly.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use tpose_core::data::LoadOptions;
use tpose_core::data::site::{SitePart, load_site};
use tpose_core::online::replay::{ReplayOptions, replay};
use tpose_core::predictor::LstmPredictor;
use tpose_core::region::{GAUSSIAN2_1SIGMA, GAUSSIAN2_2SIGMA};

#[test]
fn the_replay_moves_the_regions_toward_their_targets_at_an_unseen_site() {
    tpose_testkit::assert_default_data_root();
    let model =
        LstmPredictor::load(&tpose_testkit::repo_root().join("models/default-eth-ucy.onnx"))
            .unwrap();
    let opts = LoadOptions {
        dt: Some(model.meta().dt),
        ..LoadOptions::default()
    };
    let ds = load_site(&tpose_core::data_root(), "lcas", SitePart::Val, &opts).unwrap();
    let on = ReplayOptions::default();
    let off = ReplayOptions { online: None, ..on };
    let run = |o: &ReplayOptions| replay(&ds, model.step_model(), model.meta(), "test", o).unwrap();
    let (fitted, online) = (run(&off), run(&on));
    let (f, o) = (&fitted.pooled, &online.pooled);
    eprintln!(
        "inside 1σ / 2σ: fitted {:.3} / {:.3}, online {:.3} / {:.3}; ADE served {:.3}, model {:.3}, cv {:.3}",
        f.inside_1sigma,
        f.inside_2sigma,
        o.inside_1sigma,
        o.inside_2sigma,
        o.ade_served,
        o.ade_model,
        o.ade_cv
    );
    assert!(
        o.outcomes > 3000 && o.outcomes == f.outcomes,
        "{} / {}",
        o.outcomes,
        f.outcomes
    );
    // Off: the model alone.
    assert_eq!(f.ade_served, f.ade_model);
    assert_eq!(f.area_2sigma_served, f.area_2sigma_fitted);
    for (target, before, after) in [
        (GAUSSIAN2_1SIGMA, f.inside_1sigma, o.inside_1sigma),
        (GAUSSIAN2_2SIGMA, f.inside_2sigma, o.inside_2sigma),
    ] {
        assert!(
            (after - target).abs() < 0.7 * (before - target).abs(),
            "{before:.3} → {after:.3} (target {target:.3})"
        );
    }
    // The same people: constant velocity's errors do not move. The model's mean that the
    // correction mixes is its mean rollout, not the samples' mean that the fitted run serves.
    assert_eq!(o.ade_cv, f.ade_cv);
    assert_ne!(o.ade_model, f.ade_model);
    assert!(o.ade_served <= 1.02 * f.ade_model.min(o.ade_cv), "{o:?}");
    // The learning curve starts at the fitted regions and climbs.
    let first = online.curve.first().unwrap();
    let last = online.curve.last().unwrap();
    assert!(
        last.inside_2sigma > first.inside_2sigma,
        "{:?}",
        online.curve
    );
}
