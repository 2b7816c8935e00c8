//! Unit tests of the feature definition: the time context, the yaw's round trip, features and
//! targets that do not turn with the scene, the spec's JSON.

use super::*;
use crate::pose::{angle_distance, quat_to_yaw};

#[test]
fn time_context_of_the_atc_day() {
    // 1351038020.969 = 2012-10-24 00:20:20.969 UTC = Wednesday 09:20:20.969 in Osaka (UTC+9).
    let (day, hours) = time_context(1_351_038_020.969, 9 * 3600);
    assert_eq!(day, 2.0);
    assert!((hours - (9.0 + 20.0 / 60.0 + 20.969 / 3600.0)).abs() < 1e-9);
    // The same instant in UTC is still Wednesday, 00:20.
    let (day, hours) = time_context(1_351_038_020.969, 0);
    assert_eq!(day, 2.0);
    assert!((hours - (20.0 / 60.0 + 20.969 / 3600.0)).abs() < 1e-9);
    // Before 1970: Wednesday 1969-12-31.
    assert_eq!(time_context(-3600.0, 0).0, 2.0);
}

#[test]
fn pose_features_round_trip_the_yaw() {
    let spec = FeatureSpec::new(Variant::Pose, PositionMode::Relative, 0);
    assert_eq!(spec.names(), ["dx", "dy", "qz", "qw"]);
    for deg in [-179.0, -90.0, 0.0, 45.0, 180.0] {
        let yaw = f64::to_radians(deg);
        let a = Pose::new(0.0, 1.0, 2.0, 0.0);
        let b = Pose::new(0.4, 1.5, 1.0, yaw);
        let f = spec.raw(&[a, b]).unwrap_or_default();
        assert_eq!(&f[..2], &[0.5, -1.0]);
        assert!(angle_distance(quat_to_yaw(f[2], f[3]), yaw) < 1e-12);
    }
    assert!(spec.raw(&[Pose::new(0.0, 0.0, 0.0, 0.0)]).is_none());
}

#[test]
fn heading_features_and_targets_do_not_change_when_the_scene_turns() {
    let spec = FeatureSpec::new(Variant::Pose, PositionMode::Heading, 0);
    assert_eq!(spec.min_history(), 3);
    // Walking +x, then turning left; yaw from motion as the loaders derive it.
    let walk = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.1), (1.4, 0.4)];
    let poses = |turn: f64| -> Vec<Pose> {
        let (s, c) = turn.sin_cos();
        let mut out: Vec<Pose> = Vec::new();
        for (i, &(x, y)) in walk.iter().enumerate() {
            let (x, y) = (c * x - s * y + 3.0, s * x + c * y - 1.0);
            let yaw = out.last().map_or(turn, |p| (y - p.y).atan2(x - p.x));
            out.push(Pose::new(i as f64 * 0.4, x, y, yaw));
        }
        out
    };
    let (a, b) = (poses(0.0), poses(2.0));
    let fa = spec.raw(&a[..3]).unwrap_or_default();
    let fb = spec.raw(&b[..3]).unwrap_or_default();
    assert_eq!(fa.len(), 4);
    assert!(
        fa.iter().zip(&fb).all(|(x, y)| (x - y).abs() < 1e-12),
        "{fa:?} {fb:?}"
    );
    // The second displacement, in the first one's frame: forward 0.5, left 0.1.
    assert!((fa[0] - 0.5).abs() < 1e-12 && (fa[1] - 0.1).abs() < 1e-12);
    let (ta, tb) = (spec.target(&a[1..3], &a[3]), spec.target(&b[1..3], &b[3]));
    assert!(ta.iter().zip(&tb).all(|(x, y)| (x - y).abs() < 1e-12));
    assert!(spec.raw(&a[..2]).is_none(), "three poses per feature");
    // A relative spec sees the turn of the scene.
    let rel = FeatureSpec::new(Variant::Pose, PositionMode::Relative, 0);
    assert!(
        (rel.raw(&a[..3]).unwrap_or_default()[0] - rel.raw(&b[..3]).unwrap_or_default()[0]).abs()
            > 0.1
    );
}

#[test]
fn spec_survives_json() {
    let spec = FeatureSpec::new(Variant::TPose, PositionMode::Absolute, 32400);
    let json = serde_json::to_string(&spec).unwrap_or_default();
    assert!(json.contains("\"tpose\"") && json.contains("\"absolute\""));
    let back: FeatureSpec = serde_json::from_str(&json).unwrap();
    assert_eq!(back, spec);
    let mut bad = spec.clone();
    bad.version = 99;
    assert!(bad.validate().is_err());
}
