//! Figures of the learned policy: the training curves (each seed and the mean ± one standard
//! deviation, as the paper draws them) and the trajectory figure (raw grid trajectories beside
//! the smoothed, resampled ones, over the map).

use std::path::Path;

use plotters::prelude::*;

use marl::evaluate::EvalEpisode;
use marl::metrics::EpisodeRow;
use marl::waypoints::{resample, smooth};
use marl::GridMap;

use crate::figure::{fail, font, register_font, FigureError};

/// A training curve: its title in the figure, its entity in Rerun, how it is read off a row.
pub struct Curve {
    pub title: &'static str,
    pub entity: &'static str,
    pub get: fn(&EpisodeRow) -> f64,
}

/// The curves of the paper's figure.
pub const CURVES: [Curve; 5] = [
    Curve {
        title: "total reward",
        entity: "total_reward",
        get: |r| r.total_reward as f64,
    },
    Curve {
        title: "success rate",
        entity: "success",
        get: |r| r.success as f64,
    },
    Curve {
        title: "episode length (steps)",
        entity: "steps",
        get: |r| r.steps as f64,
    },
    Curve {
        title: "collisions",
        entity: "collisions",
        get: |r| r.collisions as f64,
    },
    Curve {
        title: "distance to goal (cells)",
        entity: "distance",
        get: |r| r.mean_distance as f64,
    },
];

/// Each seed's curve `c`, smoothed over `window` episodes.
pub fn smoothed(seeds: &[Vec<EpisodeRow>], c: &Curve, window: usize) -> Vec<Vec<f64>> {
    seeds
        .iter()
        .map(|rows| moving_average(&rows.iter().map(c.get).collect::<Vec<_>>(), window))
        .collect()
}

/// Trailing moving average over `w` episodes.
pub fn moving_average(v: &[f64], w: usize) -> Vec<f64> {
    let w = w.max(1);
    let mut sum = 0.0;
    v.iter()
        .enumerate()
        .map(|(i, &x)| {
            sum += x;
            if i >= w {
                sum -= v[i - w];
            }
            sum / (i + 1).min(w) as f64
        })
        .collect()
}

/// Mean and population standard deviation of `values` (0, 0 for none).
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let m = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// Mean and population standard deviation across seeds at each episode (up to the shortest).
pub fn mean_std(curves: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let len = curves.iter().map(Vec::len).min().unwrap_or(0);
    (0..len)
        .map(|i| mean_sd(&curves.iter().map(|c| c[i]).collect::<Vec<_>>()))
        .collect()
}

/// The five training curves of every seed, smoothed over `window` episodes.
pub fn learning_curves(
    path: &Path,
    seeds: &[Vec<EpisodeRow>],
    window: usize,
) -> Result<(), FigureError> {
    register_font();
    let err = fail(path);
    let root = BitMapBackend::new(path, (1500, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let panels = root.split_evenly((2, 3));
    for (c, area) in CURVES.iter().zip(&panels) {
        curve_panel(area, c.title, &smoothed(seeds, c, window)).map_err(&err)?;
    }
    let note = format!(
        "{} seeds, moving average over {window} episodes;\nthin lines: each seed; thick: mean; band: ± 1 s.d.",
        seeds.len()
    );
    for (k, line) in note.lines().enumerate() {
        panels[5]
            .draw_text(line, &font(16.0), (30, 60 + 26 * k as i32))
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))
}

fn curve_panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    title: &str,
    curves: &[Vec<f64>],
) -> Result<(), String> {
    let stats = mean_std(curves);
    let len = stats.len().max(2);
    let (lo, hi) = curves
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else {
        (lo - 1.0, lo + 1.0)
    };
    let pad = 0.05 * (hi - lo);
    let mut chart = ChartBuilder::on(area)
        .caption(title, font(18.0))
        .margin(12)
        .x_label_area_size(32)
        .y_label_area_size(52)
        .build_cartesian_2d(0f64..len as f64, (lo - pad)..(hi + pad))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .x_labels(5)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .label_style(font(12.0))
        .draw()
        .map_err(|e| e.to_string())?;
    // At most ~1500 points a line: the figure is 500 px wide.
    let stride = (len / 1500).max(1);
    let band: Vec<(f64, f64)> = stats
        .iter()
        .enumerate()
        .step_by(stride)
        .map(|(i, (m, s))| (i as f64, m + s))
        .chain(
            stats
                .iter()
                .enumerate()
                .rev()
                .step_by(stride)
                .map(|(i, (m, s))| (i as f64, m - s)),
        )
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(
            band,
            RGBColor(31, 119, 180).mix(0.2).filled(),
        )))
        .map_err(|e| e.to_string())?;
    for c in curves {
        let pts = c
            .iter()
            .enumerate()
            .step_by(stride)
            .map(|(i, &y)| (i as f64, y));
        chart
            .draw_series(LineSeries::new(pts, RGBColor(120, 120, 120).mix(0.6)))
            .map_err(|e| e.to_string())?;
    }
    let mean = stats
        .iter()
        .enumerate()
        .step_by(stride)
        .map(|(i, (m, _))| (i as f64, *m));
    chart
        .draw_series(LineSeries::new(
            mean,
            RGBColor(31, 119, 180).stroke_width(3),
        ))
        .map_err(|e| e.to_string())?;
    Ok(())
}

const AGENT_COLOURS: [RGBColor; 4] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// The paper's trajectory figure: raw grid trajectories (left) and the same after
/// line-of-sight smoothing and resampling to `points` points (right), over the map.
pub fn trajectories(
    path: &Path,
    map: &GridMap,
    episodes: &[EvalEpisode],
    points: usize,
) -> Result<(), FigureError> {
    register_font();
    let err = fail(path);
    let root = BitMapBackend::new(path, (1400, 720)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (left, right) = root.split_horizontally(700);
    let raw: Vec<Vec<Vec<[f64; 2]>>> = episodes
        .iter()
        .map(|e| {
            e.paths
                .iter()
                .map(|p| p.iter().map(centre).collect())
                .collect()
        })
        .collect();
    let smoothed: Vec<Vec<Vec<[f64; 2]>>> = episodes
        .iter()
        .map(|e| {
            e.paths
                .iter()
                .map(|p| {
                    resample(
                        &smooth(map, p).iter().map(centre).collect::<Vec<_>>(),
                        points,
                    )
                })
                .collect()
        })
        .collect();
    map_panel(&left, map, "raw grid trajectories", &raw, episodes).map_err(&err)?;
    map_panel(
        &right,
        map,
        "line-of-sight smoothed, resampled",
        &smoothed,
        episodes,
    )
    .map_err(&err)?;
    root.present().map_err(|e| err(e.to_string()))
}

fn centre(c: &[i32; 2]) -> [f64; 2] {
    [c[0] as f64 + 0.5, c[1] as f64 + 0.5]
}

fn map_panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    map: &GridMap,
    title: &str,
    lines: &[Vec<Vec<[f64; 2]>>],
    episodes: &[EvalEpisode],
) -> Result<(), String> {
    let (w, h) = (map.width() as f64, map.height() as f64);
    // y grows downwards (row 0 at the top), as the text maps are printed.
    let mut chart = ChartBuilder::on(area)
        .caption(title, font(18.0))
        .margin(12)
        .x_label_area_size(28)
        .y_label_area_size(36)
        .build_cartesian_2d(0f64..w, h..0f64)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_mesh()
        .label_style(font(12.0))
        .draw()
        .map_err(|e| e.to_string())?;
    let blocked = (0..map.height() as i32)
        .flat_map(|y| (0..map.width() as i32).map(move |x| [x, y]))
        .filter(|&c| map.is_obstacle(c))
        .map(|[x, y]| {
            let (x, y) = (x as f64, y as f64);
            Rectangle::new([(x, y), (x + 1.0, y + 1.0)], RGBColor(90, 90, 90).filled())
        });
    chart.draw_series(blocked).map_err(|e| e.to_string())?;
    for (ep, agents) in episodes.iter().zip(lines) {
        for (i, pts) in agents.iter().enumerate() {
            let colour = AGENT_COLOURS[i % AGENT_COLOURS.len()];
            let series = pts.iter().map(|p| (p[0], p[1]));
            chart
                .draw_series(LineSeries::new(series, colour.stroke_width(2)))
                .map_err(|e| e.to_string())?;
            if let Some(s) = pts.first() {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (s[0], s[1]),
                        5,
                        colour.filled(),
                    )))
                    .map_err(|e| e.to_string())?;
            }
        }
        let g = centre(&ep.goal);
        chart
            .draw_series(std::iter::once(Cross::new(
                (g[0], g[1]),
                8,
                BLACK.stroke_width(3),
            )))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_and_spread_against_hand_values() {
        assert_eq!(
            moving_average(&[1.0, 3.0, 5.0, 7.0], 2),
            vec![1.0, 2.0, 4.0, 6.0]
        );
        let s = mean_std(&[vec![1.0, 2.0], vec![3.0, 2.0, 9.0]]);
        assert_eq!(s, vec![(2.0, 1.0), (2.0, 0.0)]);
    }
}
