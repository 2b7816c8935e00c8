//! How long a ring of grid poses a re-warm needs: for every ETH/UCY test track of at least 50
//! poses, the mean prediction after the whole track against the one after only its last R poses
//! (what a re-warmed track has seen). `cargo run --release --example rewarm_ring [MODEL.onnx]`.

use tpose_core::data::{LoadOptions, load};
use tpose_core::model::TractModel;
use tpose_core::rollout::{RolloutMode, RolloutOptions, advance, rollout};

fn main() -> tpose_core::Result<()> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or("models/default.onnx".into());
    let m = TractModel::load(std::path::Path::new(&path))?;
    let spec = m.meta.features.clone();
    let mut tracks = Vec::new();
    for scene in ["eth", "hotel", "univ", "zara1", "zara2"] {
        let dir = tpose_core::data_root().join(format!("eth-ucy/{scene}/test"));
        tracks.extend(load(&dir, None, &LoadOptions::default())?.tracks);
    }
    let o = RolloutOptions {
        horizon: 12,
        dt: m.meta.dt,
        mode: RolloutMode::Mean,
        sigma_scale: 1.0,
        standstill_step: 0.2 * m.meta.dt,
        mean_row: false,
    };
    println!("model {path}; max distance between the mean predictions over 12 steps\n");
    println!(
        "| ring (grid poses) | tracks | median (m) | p95 (m) | max (m) |\n|---|---|---|---|---|"
    );
    for ring in [10usize, 20, 30, 40] {
        let mut d = Vec::new();
        for t in tracks.iter().filter(|t| t.len() >= 50) {
            let whole = &t.poses[..50];
            let recent = &t.poses[50 - ring..50];
            let warm = advance(&m, &spec, vec![None, None], &[whole, recent])?;
            let r = rollout(&m, &spec, &warm, &[1, 1], &o)?;
            let diff = r[0][0]
                .iter()
                .zip(&r[1][0])
                .map(|(p, q)| (p.x - q.x).hypot(p.y - q.y))
                .fold(0.0, f64::max);
            d.push(diff);
        }
        d.sort_by(f64::total_cmp);
        let n = d.len();
        if n == 0 {
            continue;
        }
        println!(
            "| {ring} | {n} | {:.4} | {:.4} | {:.4} |",
            d[n / 2],
            d[n * 95 / 100],
            d[n - 1]
        );
    }
    Ok(())
}
