//! Every real data file loads, with track and window counts checked against an independent count
//! written here; bad input gives clear errors or counted skips.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use tpose_testkit as common;

use std::collections::BTreeMap;
use std::path::Path;

use tpose_core::data::{Format, LoadOptions, data_files, load};
use tpose_core::pose::angle_distance;
use tpose_core::windows::windows;

/// An independent count of (tracks, 8+12 windows) for frame-numbered data: per person, frames in
/// file order, pieces split where consecutive frames are more than `2 * step` apart, each piece
/// covering (last − first) / step + 1 grid points.
/// Tracks and 8 → 12 windows of frame-numbered groups at `step` frames per grid step, split
/// where two frames are more than `max_gap` frames apart (the loaders' 2 s).
fn count_frames(groups: BTreeMap<String, Vec<i64>>, step: i64, max_gap: i64) -> (usize, usize) {
    let (mut tracks, mut wins) = (0, 0);
    for frames in groups.values() {
        let mut start = frames[0];
        let mut prev = frames[0];
        let mut close = |a: i64, b: i64| {
            let n = ((b - a) / step + 1) as usize;
            if n >= 2 {
                tracks += 1;
                wins += n.saturating_sub(19);
            }
        };
        for &f in &frames[1..] {
            if f - prev > max_gap {
                close(start, prev);
                start = f;
            }
            prev = f;
        }
        close(start, prev);
    }
    (tracks, wins)
}

fn eth_groups(path: &Path) -> BTreeMap<String, Vec<i64>> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut g: BTreeMap<String, Vec<i64>> = BTreeMap::new();
    for l in text.lines().filter(|l| !l.trim().is_empty()) {
        let f: Vec<&str> = l.split('\t').collect();
        let frame = f[0].parse::<f64>().unwrap_or(f64::NAN) as i64;
        g.entry(f[1].to_string()).or_default().push(frame);
    }
    g
}

#[test]
fn every_eth_ucy_file_loads_with_the_independent_counts() {
    let root = common::data_root().join("eth-ucy");
    let files = data_files(&root).unwrap();
    // Per fold 7 train + 7 val files + 1 test scene, except univ: 6 + 6 + 2 (students001, 003).
    assert_eq!(files.len(), 4 * 15 + 14, "files found: {}", files.len());
    for file in files {
        let ds = load(&file, None, &LoadOptions::default()).unwrap();
        assert_eq!(ds.format, Format::EthUcy);
        let (tracks, wins) = count_frames(eth_groups(&file), 10, 50);
        assert_eq!(ds.tracks.len(), tracks, "{}", file.display());
        assert_eq!(windows(&ds.tracks, 8, 12).len(), wins, "{}", file.display());
        assert!(
            ds.report.skipped_rows.is_empty(),
            "{}: {}",
            file.display(),
            ds.report
        );
        for tr in &ds.tracks {
            for w in tr.poses.windows(2) {
                assert!(
                    (w[1].t - w[0].t - 0.4).abs() < 1e-9,
                    "grid step in {}",
                    tr.id
                );
            }
        }
    }
}

#[test]
fn atc_loads_with_the_independent_counts_and_keeps_its_motion_angle() {
    let root = common::data_root().join("atc");
    let files = data_files(&root).unwrap();
    assert_eq!(files.len(), 11, "the 12:00 file is missing upstream");
    let mut total_tracks = 0;
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap_or_default();
        let mut g: BTreeMap<&str, Vec<(f64, f64)>> = BTreeMap::new();
        for l in text.lines() {
            let f: Vec<&str> = l.split(',').collect();
            let t: f64 = f[0].parse().unwrap_or(f64::NAN);
            let a: f64 = f[5].parse().unwrap_or(f64::NAN);
            g.entry(f[1]).or_default().push((t, a));
        }
        let (mut tracks, mut wins) = (0usize, 0usize);
        for obs in g.values() {
            let mut pieces = vec![vec![obs[0]]];
            for w in obs.windows(2) {
                if w[1].0 - w[0].0 > 2.0 + 1e-5 {
                    pieces.push(Vec::new());
                }
                if let Some(p) = pieces.last_mut() {
                    p.push(w[1]);
                }
            }
            for p in pieces {
                let first = (p[0].0 - 1e-6).ceil() as i64;
                let last = (p[p.len() - 1].0 + 1e-6).floor() as i64;
                let n = (last - first + 1).max(0) as usize;
                if n >= 2 {
                    tracks += 1;
                    wins += n.saturating_sub(5 + 10 - 1);
                }
            }
        }
        let ds = load(file, None, &LoadOptions::default()).unwrap();
        assert_eq!(ds.format, Format::Atc);
        assert!(ds.absolute_time && (ds.dt - 1.0).abs() < 1e-12);
        assert_eq!(ds.tracks.len(), tracks, "{}", file.display());
        assert_eq!(windows(&ds.tracks, 5, 10).len(), wins, "{}", file.display());
        total_tracks += tracks;
        // Yaw is the file's motion angle (interpolated), not one derived from positions.
        let first = &ds.tracks[0];
        let (_, a0) = g[first.id.rsplit('#').next().unwrap_or("")][0];
        assert!(first.poses.iter().all(|p| p.yaw.is_finite()));
        assert!(
            angle_distance(first.poses[0].yaw, a0) < 1.5,
            "yaw near the file's first angle"
        );
    }
    assert!(total_tracks > 5000, "{total_tracks}");
}

#[test]
fn lcas_trajnet_loads_with_the_independent_counts() {
    let path = common::data_root().join("lcas/lcas-train.ndjson");
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let mut g: BTreeMap<String, Vec<i64>> = BTreeMap::new();
    let mut scenes = 0;
    for l in text.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap_or_default();
        if let Some(t) = v.get("track") {
            g.entry(t["p"].to_string())
                .or_default()
                .push(t["f"].as_i64().unwrap_or(-1));
        } else {
            scenes += 1;
        }
    }
    assert_eq!(scenes, 589);
    let (tracks, wins) = count_frames(g, 1, 5);
    let ds = load(&path, None, &LoadOptions::default()).unwrap();
    assert_eq!(ds.format, Format::Trajnet);
    assert!((ds.dt - 0.4).abs() < 1e-12);
    assert_eq!(ds.tracks.len(), tracks);
    assert_eq!(windows(&ds.tracks, 8, 12).len(), wins);
    assert!(wins > 1000, "{wins}");
}

#[test]
fn lcas_csv_fixture_reads_quaternion_yaw_scenes_and_gaps() {
    let ds = load(
        &common::fixture("lcas-sample.csv"),
        None,
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(ds.format, Format::LcasCsv);
    // corridor#1 (6 frames), corridor#2 (one missing frame: interpolated), canteen#1.
    let ids: Vec<&str> = ds.tracks.iter().map(|t| t.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "lcas-sample#corridor#1",
            "lcas-sample#corridor#2",
            "lcas-sample#canteen#1"
        ]
    );
    assert_eq!(ds.tracks[1].len(), 6);
    assert!(
        (ds.tracks[1].poses[3].y - 2.2).abs() < 1e-9,
        "frame 3 interpolated"
    );
    assert!(
        (ds.tracks[0].poses[5].yaw - 0.6).abs() < 1e-3,
        "yaw from rot_z, rot_w"
    );
    // canteen: 180° then about -178°: wraps, no jump through 0.
    assert!(angle_distance(ds.tracks[2].poses[2].yaw, 182f64.to_radians()) < 1e-3);
    assert!(
        (ds.tracks[0].poses[1].t - 0.4).abs() < 1e-12,
        "2.5 Hz by default"
    );
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn user_csv_with_and_without_yaw() {
    let dir = tempfile::tempdir().unwrap();
    let with = write(
        dir.path(),
        "log.csv",
        "time,track_id,x,y,yaw\n1700000000.0,a,0,0,3.1\n1700000000.5,a,0.5,0,-3.1\n1700000001.0,a,1,0,-3.1\n",
    );
    let ds = load(
        &with,
        None,
        &LoadOptions {
            dt: Some(0.25),
            ..LoadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(ds.format, Format::Csv);
    assert!(ds.absolute_time);
    assert_eq!(ds.tracks[0].len(), 5);
    assert!(
        ds.tracks[0].poses[1].yaw.abs() > 3.1,
        "interpolated across ±π"
    );
    let without = write(
        dir.path(),
        "b.csv",
        "time,track_id,x,y\n0,7,0,0\n0.4,7,0,0.4\n0.8,7,0,0.8\n",
    );
    let ds = load(&without, None, &LoadOptions::default()).unwrap();
    assert!(!ds.absolute_time);
    assert!(
        ds.tracks[0]
            .poses
            .iter()
            .all(|p| (p.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12)
    );
}

#[test]
fn bad_input_names_the_file_and_line_or_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let err = |name: &str, text: &str, fmt: Option<Format>| {
        let p = write(dir.path(), name, text);
        match load(&p, fmt, &LoadOptions::default()) {
            Ok(_) => panic!("{name} loaded"),
            Err(e) => e.to_string(),
        }
    };
    let e = err("short.txt", "0\t1\t1.0\t2.0\n10\t1\t1.5\n", None);
    assert!(
        e.contains("short.txt:2") && e.contains("expected 4 fields"),
        "{e}"
    );
    let e = err("word.txt", "0\t1\t1.0\t2.0\n10\t1\tabc\t2.0\n", None);
    assert!(
        e.contains("word.txt:2") && e.contains("`x` is not a number"),
        "{e}"
    );
    let e = err(
        "back.txt",
        "0\t1\t1\t1\n10\t2\t1\t1\n20\t1\t1\t1\n5\t1\t1\t1\n",
        None,
    );
    assert!(
        e.contains("back.txt:4") && e.contains("time goes backwards") && e.contains("line 3"),
        "{e}"
    );
    let e = err("atc.csv", "1,2,3,4,5,6\n1,2,3\n", Some(Format::Atc));
    assert!(e.contains("atc.csv:2") && e.contains("motion_angle"), "{e}");
    let e = err(
        "t.ndjson",
        "{\"track\": {\"f\": 0, \"p\": 1, \"x\": 0, \"y\": 0}}\n{oops\n",
        None,
    );
    assert!(e.contains("t.ndjson:2"), "{e}");
    let e = err("noheader.csv", "1,a,0,0\n", Some(Format::Csv));
    assert!(e.contains("noheader.csv:1") && e.contains("header"), "{e}");
    let e = err("data.xyz", "1 2 3 4\n", None);
    assert!(
        e.contains("cannot tell the format") && e.contains("--format"),
        "{e}"
    );
    assert!(Format::parse("parquet").is_err_and(|e| e.to_string().contains("unknown format")));

    // NaN and infinite values are skipped, counted, and the rest of the track is kept.
    let p = write(
        dir.path(),
        "nan.txt",
        "0\t1\t0.0\t0.0\n10\t1\tnan\t0.0\n20\t1\t0.8\tinf\n30\t1\t1.2\t0.0\n40\t1\t1.6\t0.0\n\
         80\t1\t3.2\t0.0\n160\t1\t6.4\t0.0\n170\t1\t6.8\t0.0\n",
    );
    let ds = load(&p, None, &LoadOptions::default()).unwrap();
    assert_eq!(
        ds.report.skipped_rows.get("NaN or infinite value"),
        Some(&2)
    );
    assert!(
        ds.report
            .to_string()
            .contains("skipped 2 rows: NaN or infinite value")
    );
    // The gap rule is in seconds (2 s, the server's): frames 0 → 30 (1.2 s) and 40 → 80 (1.6 s)
    // are bridged, 0-80 is one track of 9 grid points; 80 → 160 (3.2 s) splits, 160-170 is a
    // second track.
    assert_eq!(ds.report.gap_splits, 1);
    assert_eq!(ds.report.short_pieces, 0);
    assert_eq!(ds.tracks.len(), 2);
    assert_eq!((ds.tracks[0].len(), ds.tracks[1].len()), (9, 2));
}

/// The data's default folder holds from the folder cargo runs this crate's tests in, with no
/// `TPOSE_DATA` (the README's test command as a new user runs it).
#[test]
fn default_data_root_resolves_from_this_crates_folder() {
    tpose_testkit::assert_default_data_root();
}
