//! Streams one part of a site (`tpose_core::data::site`: eth-ucy, atc or lcas; test, val or
//! train) through a running server as a robot's tracker would: every grid time one frame with
//! the people seen then, each frame sent after the answer to the one before (the clock
//! compressed; the frames keep the data's own stamps), default options (sampled, K = 20, 12
//! steps). Scores every answer against where the people then were, client side, over the
//! predictions after the first `--warmup` share, and prints one JSON object.
//!
//! `cargo run --release --example site_replay -- http://127.0.0.1:50051 lcas test`
//! (`models/online.sh` runs it against servers with the correction on and off).

use std::collections::{BTreeMap, HashMap};

use nalgebra::{Matrix2, Vector2};
use tokio_stream::StreamExt;
use tpose_api::{self as api, predictor_client::PredictorClient, track_result::Result as R};
use tpose_core::data::LoadOptions;
use tpose_core::data::site::{SitePart, load_site};
use tpose_core::online::pending::position_at;
use tpose_core::region::mahalanobis2;

/// Per step: outcomes, inside 1σ / 2σ, errors of the served mean and of constant velocity,
/// 2σ areas, and each outcome's distance over its 2σ radius with its unit area (the oracle).
#[derive(Default, Clone)]
struct Step {
    n: u64,
    inside: [u64; 2],
    err: f64,
    err_cv: f64,
    area: f64,
    ratios: Vec<(f64, f64)>,
}

#[tokio::main]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let addr = args
        .get(1)
        .cloned()
        .unwrap_or("http://127.0.0.1:50051".into());
    let site = args.get(2).cloned().unwrap_or("lcas".into());
    let part = SitePart::parse(args.get(3).map_or("test", |s| s.as_str()))?;
    let warmup: f64 = args.get(4).map_or(Ok(0.3), |s| s.parse())?;
    let opts = LoadOptions {
        dt: Some(0.4),
        ..LoadOptions::default()
    };
    let ds = load_site(&tpose_core::data_root(), &site, part, &opts)?;
    let truth: HashMap<&str, &[tpose_core::pose::Pose]> = ds
        .tracks
        .iter()
        .map(|t| (t.id.as_str(), t.poses.as_slice()))
        .collect();
    let mut by_time: BTreeMap<i64, Vec<api::Observation>> = BTreeMap::new();
    let mut last: HashMap<&str, i64> = HashMap::new();
    for t in &ds.tracks {
        for p in &t.poses {
            let ms = (p.t * 1000.0).round() as i64;
            by_time.entry(ms).or_default().push(api::Observation {
                track_id: t.id.clone(),
                x: p.x,
                y: p.y,
                yaw: None,
                history: Vec::new(),
            });
            last.insert(&t.id, ms);
        }
    }
    let mut ends: BTreeMap<i64, Vec<String>> = BTreeMap::new();
    for (id, ms) in last {
        ends.entry(ms + 1).or_default().push(id.to_string());
    }
    let mut client = PredictorClient::connect(addr)
        .await?
        .max_decoding_message_size(64 << 20);
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    let mut answers = client
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await?
        .into_inner();
    let mut steps: Vec<Step> = vec![Step::default(); 12];
    let (mut predictions, mut paths, mut whole) = (0u64, 0u64, 0u64);
    let mut kept: Vec<(String, api::Prediction, [f64; 4])> = Vec::new();
    let mut ended: Vec<String> = Vec::new();
    for (ms, poses) in by_time {
        ended.extend(ends.range(..=ms).flat_map(|(_, v)| v.clone()));
        ends.retain(|k, _| *k > ms);
        let req = api::TrackRequest {
            stamp: ms as f64 / 1000.0,
            poses,
            ended_track_ids: std::mem::take(&mut ended),
            frame_id: String::new(),
            options: None,
        };
        tx.send(req).await?;
        let resp = answers.next().await.ok_or("stream ended")??;
        if let Some(e) = resp.frame_error {
            return Err(format!("frame refused: {}", e.message).into());
        }
        for r in resp.results {
            if let Some(R::Prediction(p)) = r.result {
                let poses = truth[r.track_id.as_str()];
                // Constant velocity from the same history: the last two grid poses.
                let t0 = p.steps.first().map_or(0.0, |s| s.t - p.dt);
                let (Some(a), Some(b)) = (position_at(poses, t0 - p.dt), position_at(poses, t0))
                else {
                    continue;
                };
                kept.push((r.track_id, p, [b[0], b[1], b[0] - a[0], b[1] - a[1]]));
            }
        }
    }
    drop(tx);
    let total = kept.len();
    let from = (warmup * total as f64).ceil() as usize;
    for (id, p, cv) in &kept[from..] {
        predictions += 1;
        let poses = truth[id.as_str()];
        let mut all_inside = true;
        let mut complete = true;
        for (k, s) in p.steps.iter().enumerate().take(12) {
            let Some([x, y]) = position_at(poses, s.t) else {
                complete = false;
                continue;
            };
            let cov = Matrix2::new(s.cov_xx, s.cov_xy, s.cov_xy, s.cov_yy);
            let d2 = mahalanobis2(cov, Vector2::new(x - s.x, y - s.y));
            let unit = std::f64::consts::PI * cov.determinant().max(0.0).sqrt();
            let st = &mut steps[k];
            st.n += 1;
            for (i, r) in [s.region_radius_1sigma, s.region_radius_2sigma]
                .into_iter()
                .enumerate()
            {
                st.inside[i] += u64::from(d2 <= r * r);
            }
            all_inside &= d2 <= s.region_radius_2sigma.powi(2);
            st.err += (s.x - x).hypot(s.y - y);
            let lead = (k + 1) as f64;
            st.err_cv += (cv[0] + lead * cv[2] - x).hypot(cv[1] + lead * cv[3] - y);
            let r2 = s.region_radius_2sigma;
            st.area += unit * r2 * r2;
            let fitted = r2 / s.region_scale_2sigma.max(1e-12);
            st.ratios
                .push((d2.sqrt() / fitted.max(1e-12), unit * fitted * fitted));
        }
        if complete {
            paths += 1;
            whole += u64::from(all_inside);
        }
    }
    let json_step = |k: usize, s: &Step| {
        let n = s.n.max(1) as f64;
        let mut r: Vec<(f64, f64)> = s.ratios.clone();
        r.sort_by(|a, b| a.0.total_cmp(&b.0));
        let q = r
            .get(((0.865 * r.len() as f64).ceil() as usize).saturating_sub(1))
            .map_or(0.0, |x| x.0);
        let oracle = r.iter().map(|(_, u)| u * q * q).sum::<f64>() / n;
        let fitted = r.iter().map(|(_, u)| u).sum::<f64>() / n;
        serde_json::json!({
            "step": k + 1, "outcomes": s.n,
            "inside_1sigma": s.inside[0] as f64 / n, "inside_2sigma": s.inside[1] as f64 / n,
            "ade_served": s.err / n, "ade_cv": s.err_cv / n,
            "area_2sigma_served": s.area / n, "area_2sigma_fitted": fitted,
            "area_2sigma_oracle": oracle,
        })
    };
    let mut pooled = Step::default();
    for s in &steps {
        pooled.n += s.n;
        pooled.inside[0] += s.inside[0];
        pooled.inside[1] += s.inside[1];
        pooled.err += s.err;
        pooled.err_cv += s.err_cv;
        pooled.area += s.area;
    }
    let n = pooled.n.max(1) as f64;
    let oracle_all: f64 = steps
        .iter()
        .enumerate()
        .map(|(k, s)| {
            json_step(k, s)["area_2sigma_oracle"]
                .as_f64()
                .unwrap_or(0.0)
                * s.n as f64
        })
        .sum::<f64>()
        / n;
    let fitted_all: f64 = steps
        .iter()
        .flat_map(|s| s.ratios.iter().map(|r| r.1))
        .sum::<f64>()
        / n;
    let out = serde_json::json!({
        "site": site, "part": args.get(3).cloned().unwrap_or("test".into()),
        "predictions": total, "scored": predictions, "warmup": warmup,
        "inside_1sigma": pooled.inside[0] as f64 / n, "inside_2sigma": pooled.inside[1] as f64 / n,
        "ade_served": pooled.err / n, "ade_cv": pooled.err_cv / n,
        "area_2sigma_served": pooled.area / n, "area_2sigma_fitted": fitted_all,
        "area_2sigma_oracle": oracle_all,
        "path_inside_2sigma": whole as f64 / paths.max(1) as f64,
        "steps": steps.iter().enumerate().map(|(k, s)| json_step(k, s)).collect::<Vec<_>>(),
    });
    println!("{out}");
    Ok(())
}
