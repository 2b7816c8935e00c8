//! Pictures for the model cards (feature `train`): a few windows with observed, true and
//! predicted trajectories, samples and 1σ ellipses, and the error against the horizon of each
//! predictor.

use std::path::Path;

use plotters::prelude::*;

use tpose_core::data::Dataset;
use tpose_core::error::{Error, Result};
use tpose_core::eval::{EvalOptions, EvalReport, evaluate};
use tpose_core::forecast::Forecast;
use tpose_core::predictor::{ConstantVelocity, PredictOptions, Predictor};
use tpose_core::windows::Window;

fn err(e: impl std::fmt::Display) -> Error {
    Error::InvalidArgument(format!("plot: {e}"))
}

/// Registers a system sans-serif font for labels; false if none is found (labels are left out).
fn font() -> bool {
    let candidates = [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/TTF/DejaVuSans.ttf",
        "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    ];
    for c in candidates {
        if let Ok(bytes) = std::fs::read(c) {
            // The font must live as long as the process: plotting is a one-shot command.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return true;
            }
        }
    }
    false
}

/// The 1σ ellipse of a 2×2 covariance around (x, y), as a closed polyline.
fn ellipse(x: f64, y: f64, cov: &nalgebra::Matrix2<f64>) -> Vec<(f64, f64)> {
    let eig = nalgebra::SymmetricEigen::new(*cov);
    let (a, b) = (
        eig.eigenvalues[0].max(0.0).sqrt(),
        eig.eigenvalues[1].max(0.0).sqrt(),
    );
    let (u, v) = (eig.eigenvectors.column(0), eig.eigenvectors.column(1));
    (0..=36)
        .map(|i| {
            let t = i as f64 / 36.0 * std::f64::consts::TAU;
            let (c, s) = (a * t.cos(), b * t.sin());
            (x + c * u[0] + s * v[0], y + c * u[1] + s * v[1])
        })
        .collect()
}

/// Draws `shown` windows with their forecasts (left) and per-step ADE of each report (right).
pub fn plot(path: &Path, shown: &[(Window<'_>, Forecast)], reports: &[EvalReport]) -> Result<()> {
    let labels = font();
    let root = BitMapBackend::new(path, (1600, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (left, right) = root.split_horizontally(1000);
    let cells = left.split_evenly((2, 2));
    for (area, (w, f)) in cells.iter().zip(shown) {
        let pts = w.observed.iter().chain(w.future).map(|p| (p.x, p.y));
        let pts = pts.chain(f.samples.iter().flatten().map(|p| (p.x, p.y)));
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (x, y) in pts {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        let pad = 0.5 + 0.5 * (x1 - x0).max(y1 - y0);
        let (cx, cy, half) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0, pad);
        let mut b = ChartBuilder::on(area);
        b.margin(10);
        if labels {
            b.caption(w.track, ("sans-serif", 16))
                .x_label_area_size(25)
                .y_label_area_size(35);
        }
        let mut chart = b
            .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
            .map_err(err)?;
        if labels {
            chart
                .configure_mesh()
                .x_desc("x (m)")
                .y_desc("y (m)")
                .draw()
                .map_err(err)?;
        }
        let red = RGBColor(200, 30, 30);
        for s in &f.samples {
            let line = std::iter::once((
                w.observed[w.observed.len() - 1].x,
                w.observed[w.observed.len() - 1].y,
            ))
            .chain(s.iter().map(|p| (p.x, p.y)));
            chart
                .draw_series(LineSeries::new(line, red.mix(0.15)))
                .map_err(err)?;
        }
        for st in &f.steps {
            if let Some(g) = st.position {
                chart
                    .draw_series(LineSeries::new(
                        ellipse(g.mean.x, g.mean.y, &g.cov),
                        red.mix(0.5),
                    ))
                    .map_err(err)?;
            }
        }
        let obs = w.observed.iter().map(|p| (p.x, p.y));
        chart
            .draw_series(LineSeries::new(obs, BLACK.stroke_width(2)))
            .map_err(err)?;
        let last = w.observed[w.observed.len() - 1];
        let truth = std::iter::once((last.x, last.y)).chain(w.future.iter().map(|p| (p.x, p.y)));
        chart
            .draw_series(LineSeries::new(truth, GREEN.stroke_width(2)))
            .map_err(err)?;
        let mean = std::iter::once((last.x, last.y)).chain(f.steps.iter().map(|s| (s.x, s.y)));
        chart
            .draw_series(LineSeries::new(mean, red.stroke_width(2)))
            .map_err(err)?;
    }
    let horizon = reports
        .iter()
        .map(|r| r.metrics.per_step_ade.len())
        .max()
        .unwrap_or(1);
    let top = reports
        .iter()
        .flat_map(|r| r.metrics.per_step_ade.iter().copied())
        .fold(0.1, f64::max);
    let dt = reports.first().map_or(1.0, |r| r.dt);
    let mut b = ChartBuilder::on(&right);
    b.margin(20);
    if labels {
        b.caption("ADE per predicted step", ("sans-serif", 20))
            .x_label_area_size(35)
            .y_label_area_size(45);
    }
    let mut chart = b
        .build_cartesian_2d(0.0..(horizon as f64 * dt), 0.0..top * 1.1)
        .map_err(err)?;
    if labels {
        chart
            .configure_mesh()
            .x_desc("horizon (s)")
            .y_desc("error (m)")
            .draw()
            .map_err(err)?;
    }
    let colors = [
        RGBColor(200, 30, 30),
        RGBColor(30, 30, 200),
        RGBColor(30, 150, 30),
        BLACK,
    ];
    for (r, color) in reports.iter().zip(colors.iter().cycle()) {
        let pts = r
            .metrics
            .per_step_ade
            .iter()
            .enumerate()
            .map(|(h, e)| ((h + 1) as f64 * dt, *e));
        let s = chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(err)?;
        if labels {
            let c = *color;
            s.label(r.predictor.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
            });
        }
    }
    if labels {
        chart
            .configure_series_labels()
            .background_style(WHITE)
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// Picks four windows spread over the data set, predicts them, and plots them beside the error
/// curves of `p` and of constant velocity.
pub fn plot_examples(
    out: &Path,
    ds: &Dataset,
    p: &dyn Predictor,
    o: &EvalOptions,
    r: &EvalReport,
) -> Result<()> {
    let all = tpose_core::windows::windows(&ds.tracks, o.obs, o.pred);
    let picked: Vec<_> = (0..4)
        .filter_map(|i| all.get(i * all.len() / 4 + all.len() / 8).copied())
        .collect();
    let hist: Vec<_> = picked.iter().map(|w| w.observed).collect();
    let popts = PredictOptions {
        horizon: o.pred,
        dt: ds.dt,
        samples: o.samples,
        seed: o.seed,
        paper_samples: o.paper_samples,
    };
    let forecasts = p.predict(&hist, &popts)?;
    let mut reports = vec![r.clone()];
    if p.name() != "cv" {
        reports.push(evaluate(ds, &ConstantVelocity, o)?);
    }
    let shown: Vec<_> = picked.into_iter().zip(forecasts).collect();
    plot(out, &shown, &reports)
}
