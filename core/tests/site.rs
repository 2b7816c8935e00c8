//! The cross-site parts on the real data: each site's train, val and test parts are disjoint by
//! person and together hold every track; ETH/UCY's test part is its five folds' test scenes; sites
//! join at one step; coarsening a 2.5 Hz set smooths it as a 1 Hz tracker would.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;

use tpose_core::data::site::{SitePart, load_site, load_sites};
use tpose_core::data::split::person_of;
use tpose_core::data::{Format, LoadOptions, load};
use tpose_core::data_root;

fn at(dt: f64) -> LoadOptions {
    LoadOptions {
        dt: Some(dt),
        ..LoadOptions::default()
    }
}

fn persons(ds: &tpose_core::data::Dataset) -> BTreeSet<String> {
    ds.tracks
        .iter()
        .map(|t| person_of(&t.id).to_string())
        .collect()
}

#[test]
fn lcas_parts_partition_its_persons_in_bands_of_one_hash() {
    let root = data_root();
    let parts = [SitePart::Test, SitePart::Val, SitePart::Train]
        .map(|p| load_site(&root, "lcas", p, &at(0.4)).map_err(|e| e.to_string()));
    let [test, val, train] = parts.map(|p| p.unwrap());
    let all = load(&root.join("lcas"), None, &at(0.4)).map_err(|e| e.to_string());
    let all = all.unwrap();
    assert_eq!(
        test.tracks.len() + val.tracks.len() + train.tracks.len(),
        all.tracks.len()
    );
    let (pt, pv, pr) = (persons(&test), persons(&val), persons(&train));
    assert!(pt.is_disjoint(&pv) && pt.is_disjoint(&pr) && pv.is_disjoint(&pr));
    let n = persons(&all).len() as f64;
    // 20 % / 10 % / 70 % of persons, within what a hash of ~190 persons gives.
    for (p, share) in [(&pt, 0.2), (&pv, 0.1), (&pr, 0.7)] {
        let got = p.len() as f64 / n;
        assert!(
            (got - share).abs() < 0.08,
            "{got} of persons, expected about {share}"
        );
    }
    // The test band is the held-out side of the usual split at 20 %.
    let held = tpose_core::data::split::split_by_person(
        all.tracks,
        0.2,
        tpose_core::data::split::Part::Val,
    );
    assert_eq!(held.len(), test.tracks.len());
}

#[test]
fn eth_ucy_test_is_the_five_test_scenes_and_sites_join_at_one_step() {
    let root = data_root();
    let test = load_site(&root, "eth-ucy", SitePart::Test, &at(0.4));
    let test = test.unwrap();
    let scenes: BTreeSet<&str> = test
        .tracks
        .iter()
        .filter_map(|t| t.id.split('#').next())
        .collect();
    // The five folds' test scenes (univ's is two files).
    let expected = [
        "biwi_eth",
        "biwi_hotel",
        "crowds_zara01",
        "crowds_zara02",
        "students001",
        "students003",
    ];
    assert_eq!(scenes, BTreeSet::from(expected));
    let joined = load_sites(
        &root,
        &["eth-ucy".into(), "lcas".into()],
        SitePart::Val,
        &at(0.4),
    );
    let joined = joined.unwrap();
    let count =
        |s: &str| load_site(&root, s, SitePart::Val, &at(0.4)).map_or(0, |d| d.tracks.len());
    assert_eq!(joined.tracks.len(), count("eth-ucy") + count("lcas"));
    assert!(count("lcas") > 0);
    assert!((joined.dt - 0.4).abs() < 1e-12);
    // Sites differ in native step: without --dt they are refused.
    let err = load_site(&root, "atc", SitePart::Val, &LoadOptions::default());
    assert!(err.is_err_and(|e| e.to_string().contains("--dt")));
}

#[test]
fn coarsening_to_one_second_leaves_only_straight_pieces_between_seconds() {
    let path = data_root().join("eth-ucy/zara1/test");
    let fine = load(&path, Some(Format::EthUcy), &at(0.4)).unwrap();
    let coarse = LoadOptions {
        coarsen_s: Some(1.0),
        ..at(0.4)
    };
    let coarse = load(&path, Some(Format::EthUcy), &coarse).unwrap();
    assert_eq!(fine.tracks.len(), coarse.tracks.len());
    // Turning (second differences of position) happens only where a 1 s knot falls between
    // grid points: on a straight 1 s piece three consecutive grid points are collinear.
    let bends = |ds: &tpose_core::data::Dataset| -> f64 {
        let mut bent = 0usize;
        let mut n = 0usize;
        for t in &ds.tracks {
            for w in t.poses.windows(3) {
                let (ax, ay) = (w[1].x - w[0].x, w[1].y - w[0].y);
                let (bx, by) = (w[2].x - w[1].x, w[2].y - w[1].y);
                n += 1;
                if ((ax - bx).powi(2) + (ay - by).powi(2)).sqrt() > 1e-9 {
                    bent += 1;
                }
            }
        }
        bent as f64 / n as f64
    };
    let (f, c) = (bends(&fine), bends(&coarse));
    assert!(f > 0.7, "real 2.5 Hz tracks bend at most steps: {f}");
    eprintln!("share of grid points where the track bends: {f:.3} real, {c:.3} from 1 s");
    assert!(
        c < 0.85 * f,
        "coarsened ones bend only near the 1 s knots: {c} against {f}"
    );
}
