//! Robot bags as data: a rosbag2 bag (MCAP storage) written by PyPI `rosbags` from zara1's real
//! tracks, as spencer_tracking_msgs/TrackedPersons, loads through `--format rosbag2` as the same
//! tracks as the original file; a bag without the topic, or with another type on it, says so.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use tpose_core::data::{Format, LoadOptions, load};
use tpose_train::data::{DataFormat, LogPart, load_all};

/// The bag's stamps: zara1's frame times from this epoch on (`tests/py/ros2_bag.py`).
const EPOCH_S: f64 = 1_700_000_000.0;

#[test]
fn a_rosbags_bag_of_zara1_loads_as_zara1() {
    let data = tpose_testkit::data_root().join("eth-ucy/zara1/test/crowds_zara01.txt");
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("zara1_bag");
    let out = Command::new(tpose_testkit::python_venv())
        .arg(tpose_testkit::repo_root().join("tests/py/ros2_bag.py"))
        .arg("write")
        .arg(&data)
        .arg("100000")
        .arg(&bag)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let opts = LoadOptions {
        dt: Some(0.4),
        ..LoadOptions::default()
    };
    let format =
        DataFormat::with_topic(DataFormat::parse("rosbag2").ok(), Some("/tracked_persons"));
    let format = format.unwrap();
    let from_bag = load_all(
        std::slice::from_ref(&bag),
        format.as_ref(),
        &opts,
        LogPart::All,
    );
    let from_bag = from_bag.unwrap();
    let original = load(&data, Some(Format::EthUcy), &opts).unwrap();
    assert!(from_bag.absolute_time);
    assert_eq!(from_bag.tracks.len(), original.tracks.len());
    let key = |id: &str| {
        id.split_once('#')
            .map(|(_, k)| k.to_string())
            .unwrap_or_default()
    };
    let mut a: Vec<_> = from_bag.tracks.iter().map(|t| (key(&t.id), t)).collect();
    let mut b: Vec<_> = original.tracks.iter().map(|t| (key(&t.id), t)).collect();
    a.sort_by(|x, y| x.0.cmp(&y.0));
    b.sort_by(|x, y| x.0.cmp(&y.0));
    let mut poses = 0;
    for ((ka, ta), (kb, tb)) in a.iter().zip(&b) {
        assert_eq!(ka, kb);
        assert_eq!(ta.poses.len(), tb.poses.len(), "track {ka}");
        for (p, q) in ta.poses.iter().zip(&tb.poses) {
            assert!(
                (p.t - EPOCH_S - q.t).abs() < 1e-5,
                "{ka}: t {} vs {}",
                p.t,
                q.t
            );
            assert!((p.x - q.x).abs() < 1e-5 && (p.y - q.y).abs() < 1e-5, "{ka}");
            assert!(
                tpose_core::pose::angle_distance(p.yaw, q.yaw) < 1e-4,
                "{ka}: yaw"
            );
            poses += 1;
        }
    }
    assert!(poses > 5000, "{poses}");

    let other = DataFormat::with_topic(DataFormat::parse("rosbag2").ok(), Some("/people"));
    let other = other.unwrap();
    let err = load_all(&[bag], other.as_ref(), &opts, LogPart::All);
    assert!(
        err.as_ref()
            .is_err_and(|e| e.to_string().contains("no topic /people")
                && e.to_string().contains("/tracked_persons")),
        "{:?}",
        err.map(|d| d.tracks.len())
    );
    assert!(DataFormat::with_topic(DataFormat::parse("rosbag2").ok(), None).is_err());
}
