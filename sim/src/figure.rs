//! Figures as PNG (plotters, bitmap backend): the run figure (`acoustobots run --out` writes
//! run.png) and the stress sweep's survival map and worst-cell time trace. Text is drawn with
//! DejaVu Sans embedded from assets/fonts (its licence beside it), so nothing is needed from the
//! system.

use crate::events::{Event, EventKind};
use crate::mapper::FloorMap;
use crate::telemetry_logger::TelemetryRow;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, RGBColor};
use std::path::Path;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

#[derive(Debug, thiserror::Error)]
#[error("{path}: drawing the figure: {why}")]
pub struct FigureError {
    pub path: String,
    pub why: String,
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
/// Draws a legend symbol centred at a point.
type Symbol<'s> = &'s dyn Fn(&Area, (i32, i32)) -> Result<(), String>;

pub(crate) fn fail(path: &Path) -> impl Fn(String) -> FigureError + '_ {
    move |why| FigureError {
        path: path.display().to_string(),
        why,
    }
}

pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The font is embedded and known good, so this cannot fail in practice.
            let _ = plotters::style::register_font("sans-serif", style, FONT);
        }
    });
}

/// Piecewise-linear colour map over stops in [0, 1].
fn ramp(stops: &[(f64, [u8; 3])], x: f64) -> RGBColor {
    let x = if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        0.0
    };
    for w in stops.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if x <= b {
            let s = if b > a { (x - a) / (b - a) } else { 0.0 };
            let m = |i: usize| (ca[i] as f64 + s * (cb[i] as f64 - ca[i] as f64)).round() as u8;
            return RGBColor(m(0), m(1), m(2));
        }
    }
    let c = stops[stops.len() - 1].1;
    RGBColor(c[0], c[1], c[2])
}

/// Viridis (approximate): the bead-height colours.
pub fn viridis(x: f64) -> RGBColor {
    ramp(
        &[
            (0.0, [68, 1, 84]),
            (0.25, [59, 82, 139]),
            (0.5, [33, 145, 140]),
            (0.75, [94, 201, 98]),
            (1.0, [253, 231, 37]),
        ],
        x,
    )
}

/// Light sand to brown: φ on land, kept pale so paths stand out.
pub fn land(x: f64) -> RGBColor {
    ramp(
        &[
            (0.0, [246, 241, 222]),
            (0.5, [226, 196, 142]),
            (1.0, [176, 110, 60]),
        ],
        x,
    )
}

/// Red (0) → yellow → green (1): survived fraction.
pub fn survival(x: f64) -> RGBColor {
    ramp(
        &[
            (0.0, [215, 48, 39]),
            (0.5, [254, 224, 139]),
            (1.0, [26, 152, 80]),
        ],
        x,
    )
}

const SEA: RGBColor = RGBColor(198, 224, 242);
const NOT_HOLDABLE: RGBColor = RGBColor(170, 170, 170);

pub(crate) fn font(size: f64) -> TextStyle<'static> {
    ("sans-serif", size).into_font().into()
}

/// A vertical colour bar with a title and min/max labels at (x, y), w × h pixels.
#[allow(clippy::too_many_arguments)]
fn colour_bar(
    area: &Area,
    at: (i32, i32),
    size: (i32, i32),
    title: &str,
    lo: &str,
    hi: &str,
    cmap: &dyn Fn(f64) -> RGBColor,
) -> Result<(), String> {
    let (x, y) = at;
    let (w, h) = size;
    area.draw(&Text::new(title.to_string(), (x, y - 22), font(15.0)))
        .map_err(|e| e.to_string())?;
    for k in 0..h {
        let c = cmap(1.0 - k as f64 / (h - 1).max(1) as f64);
        area.draw(&Rectangle::new(
            [(x, y + k), (x + w, y + k + 1)],
            c.filled(),
        ))
        .map_err(|e| e.to_string())?;
    }
    area.draw(&Rectangle::new([(x, y), (x + w, y + h)], BLACK))
        .map_err(|e| e.to_string())?;
    area.draw(&Text::new(hi.to_string(), (x + w + 6, y - 6), font(13.0)))
        .map_err(|e| e.to_string())?;
    area.draw(&Text::new(
        lo.to_string(),
        (x + w + 6, y + h - 8),
        font(13.0),
    ))
    .map_err(|e| e.to_string())?;
    Ok(())
}

/// One cell of the survival map.
#[derive(Debug, Clone, PartialEq)]
pub struct GridCell {
    /// Survived fraction over the runs in this cell (NaN: none).
    pub survived: f64,
    pub runs: usize,
    pub not_holdable: bool,
    pub first_drop: Option<f64>,
}

/// The survival map's data: `cells[x + nx·y]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SurvivalGrid {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_ticks: Vec<String>,
    pub y_ticks: Vec<String>,
    pub cells: Vec<GridCell>,
}

/// The survival map: a coloured grid (survived fraction), each cell labelled with the fraction
/// and the earliest drop time; grey where the height cannot be held at all.
pub fn survival_map(path: &Path, g: &SurvivalGrid) -> Result<(), FigureError> {
    register_font();
    let f = fail(path);
    let nx = g.x_ticks.len().max(1);
    let ny = g.y_ticks.len().max(1);
    let (w, h) = (
        (180 + 90 * nx as u32).clamp(640, 1600),
        (170 + 60 * ny as u32).clamp(300, 1200),
    );
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| f(e.to_string()))?;
    let (main, side) = root.split_horizontally(w as i32 - 150);
    let mut chart = ChartBuilder::on(&main)
        .caption(&g.title, font(20.0))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(if g.y_label.is_empty() { 10 } else { 80 })
        .build_cartesian_2d(0f64..nx as f64, 0f64..ny as f64)
        .map_err(|e| f(e.to_string()))?;
    let xt = g.x_ticks.clone();
    let yt = g.y_ticks.clone();
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(g.x_label.as_str())
        .y_desc(g.y_label.as_str())
        .x_labels(nx * 2 + 1)
        .y_labels(ny * 2 + 1)
        .x_label_formatter(&|v| {
            let k = v.floor() as usize;
            if (v - k as f64 - 0.5).abs() < 1e-6 && k < xt.len() {
                xt[k].clone()
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|v| {
            let k = v.floor() as usize;
            if (v - k as f64 - 0.5).abs() < 1e-6 && k < yt.len() {
                yt[k].clone()
            } else {
                String::new()
            }
        })
        .label_style(font(14.0))
        .axis_desc_style(font(16.0))
        .draw()
        .map_err(|e| f(e.to_string()))?;
    for yk in 0..ny {
        for xk in 0..nx {
            let Some(c) = g.cells.get(xk + nx * yk) else {
                continue;
            };
            let (x0, y0) = (xk as f64, yk as f64);
            let colour = if c.not_holdable {
                NOT_HOLDABLE
            } else if c.survived.is_finite() {
                survival(c.survived)
            } else {
                WHITE
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0 + 0.02, y0 + 0.03), (x0 + 0.98, y0 + 0.97)],
                    colour.filled(),
                )))
                .map_err(|e| f(e.to_string()))?;
            let (l1, l2) = if c.not_holdable {
                ("not".to_string(), "holdable".to_string())
            } else {
                (
                    format!("{:.0} %", 100.0 * c.survived),
                    c.first_drop
                        .map(|t| format!("drop {t:.2} s"))
                        .unwrap_or_default(),
                )
            };
            let p = chart.backend_coord(&(x0 + 0.5, y0 + 0.5));
            for (k, l) in [l1, l2].iter().enumerate() {
                if l.is_empty() {
                    continue;
                }
                let style = font(13.0).pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                ));
                root.draw(&Text::new(l.clone(), (p.0, p.1 - 8 + 17 * k as i32), style))
                    .map_err(|e| f(e.to_string()))?;
            }
        }
    }
    let bar_h = (h as i32 - 160).clamp(80, 400);
    colour_bar(
        &side,
        (20, 60),
        (22, bar_h),
        "survived",
        "0 %",
        "100 %",
        &survival,
    )
    .map_err(&f)?;
    side.draw(&Rectangle::new(
        [(20, 80 + bar_h), (42, 96 + bar_h)],
        NOT_HOLDABLE.filled(),
    ))
    .map_err(|e| f(e.to_string()))?;
    side.draw(&Text::new("not holdable", (48, 80 + bar_h), font(13.0)))
        .map_err(|e| f(e.to_string()))?;
    root.present().map_err(|e| f(e.to_string()))?;
    Ok(())
}

/// A time trace of one robot's bead: height against target, and the robot's motion.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub title: String,
    pub rows: Vec<TelemetryRow>,
    /// The drop, if any: time and cause.
    pub drop: Option<(f64, String)>,
}

/// Two panels: bead height, commanded and target height (mm) above; speed (m/s), acceleration
/// (m/s², right axis scaled into the same panel as ÷10) and turn rate below.
pub fn time_trace(path: &Path, tr: &Trace) -> Result<(), FigureError> {
    register_font();
    let f = fail(path);
    let root = BitMapBackend::new(path, (1100, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| f(e.to_string()))?;
    let root = root
        .titled(&tr.title, font(19.0))
        .map_err(|e| f(e.to_string()))?;
    let (top, bottom) = root.split_vertically(380);
    let t1 = tr.rows.last().map_or(1.0, |r| r.t).max(1e-3);
    let mm = |x: Option<f64>| x.map(|v| v * 1e3);
    let heights: Vec<f64> = tr
        .rows
        .iter()
        .flat_map(|r| [mm(r.bead_h), mm(r.target_h), mm(r.cmd_h)])
        .flatten()
        .filter(|v| v.is_finite())
        .collect();
    let (hlo, hhi) = heights
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (hlo, hhi) = if hlo.is_finite() {
        let pad = ((hhi - hlo) * 0.15).max(1.0);
        (hlo - pad, hhi + pad)
    } else {
        (0.0, 100.0)
    };
    let mut c = ChartBuilder::on(&top)
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..t1, hlo..hhi)
        .map_err(|e| f(e.to_string()))?;
    c.configure_mesh()
        .x_desc("t (s)")
        .y_desc("height above board (mm)")
        .label_style(font(13.0))
        .axis_desc_style(font(14.0))
        .draw()
        .map_err(|e| f(e.to_string()))?;
    let series = |get: &dyn Fn(&TelemetryRow) -> Option<f64>| -> Vec<(f64, f64)> {
        tr.rows
            .iter()
            .filter_map(|r| get(r).filter(|v| v.is_finite()).map(|v| (r.t, v)))
            .collect()
    };
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(255, 127, 14);
    let green = RGBColor(44, 160, 44);
    let red = RGBColor(214, 39, 40);
    for (name, colour, width, data) in [
        ("target (φ)", green, 2, series(&|r| mm(r.target_h))),
        ("command", orange, 2, series(&|r| mm(r.cmd_h))),
        ("bead", blue, 2, series(&|r| mm(r.bead_h))),
    ] {
        c.draw_series(LineSeries::new(data, colour.stroke_width(width)))
            .map_err(|e| f(e.to_string()))?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
            });
    }
    if let Some((t, cause)) = &tr.drop {
        let t = *t;
        c.draw_series(std::iter::once(PathElement::new(
            vec![(t, hlo), (t, hhi)],
            red.stroke_width(2),
        )))
        .map_err(|e| f(e.to_string()))?
        .label(format!("drop: {}", short(cause, 60)))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(3)));
    }
    c.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(font(13.0))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| f(e.to_string()))?;
    let motion: Vec<f64> = tr
        .rows
        .iter()
        .flat_map(|r| [r.v, r.acc, r.w])
        .filter(|v| v.is_finite())
        .collect();
    let (mlo, mhi) = motion
        .iter()
        .fold((0.0f64, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    let pad = ((mhi - mlo) * 0.1).max(0.05);
    let mut c = ChartBuilder::on(&bottom)
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..t1, (mlo - pad)..(mhi + pad))
        .map_err(|e| f(e.to_string()))?;
    c.configure_mesh()
        .x_desc("t (s)")
        .y_desc("v (m/s), a (m/s²), ω (rad/s)")
        .label_style(font(13.0))
        .axis_desc_style(font(14.0))
        .draw()
        .map_err(|e| f(e.to_string()))?;
    let purple = RGBColor(148, 103, 189);
    for (name, colour, data) in [
        ("speed v", blue, series(&|r| Some(r.v))),
        ("acceleration", orange, series(&|r| Some(r.acc))),
        ("turn rate ω", purple, series(&|r| Some(r.w))),
    ] {
        c.draw_series(LineSeries::new(data, colour.stroke_width(2)))
            .map_err(|e| f(e.to_string()))?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
            });
    }
    if let Some((t, _)) = &tr.drop {
        let t = *t;
        c.draw_series(std::iter::once(PathElement::new(
            vec![(t, mlo - pad), (t, mhi + pad)],
            red.stroke_width(2),
        )))
        .map_err(|e| f(e.to_string()))?;
    }
    c.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(font(13.0))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| f(e.to_string()))?;
    root.present().map_err(|e| f(e.to_string()))?;
    Ok(())
}

pub fn short(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        s.chars().take(n - 1).collect::<String>() + "…"
    }
}

/// The run figure: the floor map with φ on land (sea in blue), the coast, the cities labelled,
/// each robot's driven path coloured by its bead's height (grey once dropped or without
/// levitation), starts, and events: drops, contacts and safety interventions, with a legend and
/// colour bars.
pub fn run_figure(
    path: &Path,
    map: &FloorMap,
    field: &str,
    title: &str,
    telemetry: &[TelemetryRow],
    events: &[Event],
) -> Result<(), FigureError> {
    register_font();
    let f = fail(path);
    let [fw, fh] = map.grid.extent();
    let map_px_h = 1000i32;
    let map_px_w = ((map_px_h as f64 - 90.0) * fw / fh) as i32 + 90;
    let side_w = 300;
    let w = (map_px_w + side_w) as u32;
    let root = BitMapBackend::new(path, (w, map_px_h as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| f(e.to_string()))?;
    let (left, side) = root.split_horizontally(map_px_w);
    let mut chart = ChartBuilder::on(&left)
        .caption(short(title, 60), font(18.0))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0f64..fw, 0f64..fh)
        .map_err(|e| f(e.to_string()))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(font(12.0))
        .axis_desc_style(font(13.0))
        .draw()
        .map_err(|e| f(e.to_string()))?;
    let layer = map.layer(field).unwrap_or_else(|| map.population());
    let s = map.grid.cell_size();
    let mut rects = Vec::new();
    for r in 0..map.grid.rows() {
        for c in 0..map.grid.cols() {
            let (x0, y0) = (c as f64 * s, r as f64 * s);
            let colour = if map.grid.is_free((c, r)) {
                land(layer.value((c, r)))
            } else {
                SEA
            };
            rects.push(Rectangle::new(
                [(x0, y0), (x0 + s, y0 + s)],
                colour.filled(),
            ));
        }
    }
    chart.draw_series(rects).map_err(|e| f(e.to_string()))?;
    let coast = RGBColor(60, 90, 120);
    for poly in &map.coastline {
        for ring in std::iter::once(&poly.exterior).chain(poly.holes.iter()) {
            let pts: Vec<(f64, f64)> = ring.iter().map(|p| (p[0], p[1])).collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    pts,
                    coast.stroke_width(1),
                )))
                .map_err(|e| f(e.to_string()))?;
        }
    }
    for city in &map.cities {
        let (x, y) = (city.pos[0], city.pos[1]);
        chart
            .draw_series(std::iter::once(Circle::new((x, y), 3, BLACK.filled())))
            .map_err(|e| f(e.to_string()))?;
        let p = chart.backend_coord(&(x, y));
        left.draw(&Text::new(
            city.name.clone(),
            (p.0 + 5, p.1 - 14),
            font(12.0),
        ))
        .map_err(|e| f(e.to_string()))?;
    }
    // Paths, per robot in order of first appearance, coloured by bead height.
    let mut ids: Vec<&str> = Vec::new();
    for r in telemetry {
        if !ids.contains(&r.robot.as_str()) {
            ids.push(&r.robot);
        }
    }
    let hmax = telemetry
        .iter()
        .filter_map(|r| r.bead_h.or(r.target_h))
        .fold(0.0f64, f64::max)
        .max(0.01);
    let hcolour = |h: Option<f64>| match h {
        Some(h) if h.is_finite() => viridis(h / hmax),
        _ => RGBColor(120, 120, 120),
    };
    for id in &ids {
        let rows: Vec<&TelemetryRow> = telemetry.iter().filter(|r| r.robot == *id).collect();
        let segs = rows.windows(2).map(|w| {
            PathElement::new(
                vec![(w[0].x, w[0].y), (w[1].x, w[1].y)],
                hcolour(w[1].bead_h).stroke_width(4),
            )
        });
        chart.draw_series(segs).map_err(|e| f(e.to_string()))?;
        if let Some(r0) = rows.first() {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(r0.x - 0.03, r0.y - 0.03), (r0.x + 0.03, r0.y + 0.03)],
                    BLACK.stroke_width(2),
                )))
                .map_err(|e| f(e.to_string()))?;
            let p = chart.backend_coord(&(r0.x, r0.y));
            left.draw(&Text::new(id.to_string(), (p.0 + 8, p.1 + 4), font(13.0)))
                .map_err(|e| f(e.to_string()))?;
        }
    }
    // Events at the robot's position nearest in time.
    let pos_at = |robot: &str, t: f64| {
        telemetry
            .iter()
            .filter(|r| r.robot == robot)
            .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
            .map(|r| (r.x, r.y))
    };
    let red = RGBColor(214, 39, 40);
    let orange = RGBColor(255, 140, 0);
    let magenta = RGBColor(200, 0, 160);
    for e in events {
        let Some((x, y)) = pos_at(&e.robot, e.t) else {
            continue;
        };
        let p = chart.backend_coord(&(x, y));
        match e.kind {
            EventKind::Drop { .. } => {
                left.draw(&Cross::new(p, 9, red.stroke_width(4)))
                    .map_err(|e| f(e.to_string()))?;
            }
            EventKind::Contact { .. } => {
                left.draw(&TriangleMarker::new(p, 8, magenta.filled()))
                    .map_err(|e| f(e.to_string()))?;
            }
            EventKind::Safety { .. } => {
                left.draw(&Circle::new(p, 7, orange.stroke_width(3)))
                    .map_err(|e| f(e.to_string()))?;
            }
            _ => {}
        }
    }
    // Side panel: colour bars and the legend.
    colour_bar(
        &side,
        (20, 70),
        (22, 260),
        &format!("φ ({field})"),
        "0",
        "1",
        &land,
    )
    .map_err(&f)?;
    colour_bar(
        &side,
        (150, 70),
        (22, 260),
        "bead height",
        "0 mm",
        &format!("{:.0} mm", hmax * 1e3),
        &viridis,
    )
    .map_err(&f)?;
    let y0 = 400;
    let mut y = y0;
    let mut item = |draw: Symbol, label: &str| -> Result<(), String> {
        draw(&side, (30, y + 8))?;
        side.draw(&Text::new(label.to_string(), (55, y), font(14.0)))
            .map_err(|e| e.to_string())?;
        y += 30;
        Ok(())
    };
    item(
        &|a, p| {
            a.draw(&Rectangle::new(
                [(p.0 - 9, p.1 - 8), (p.0 + 9, p.1 + 8)],
                SEA.filled(),
            ))
            .map_err(|e| e.to_string())
        },
        "sea",
    )
    .map_err(&f)?;
    item(
        &|a, p| {
            a.draw(&Circle::new(p, 3, BLACK.filled()))
                .map_err(|e| e.to_string())
        },
        "city",
    )
    .map_err(&f)?;
    item(
        &|a, p| {
            a.draw(&Rectangle::new(
                [(p.0 - 6, p.1 - 6), (p.0 + 6, p.1 + 6)],
                BLACK.stroke_width(2),
            ))
            .map_err(|e| e.to_string())
        },
        "robot start",
    )
    .map_err(&f)?;
    item(
        &|a, p| {
            a.draw(&PathElement::new(
                vec![(p.0 - 12, p.1), (p.0 + 12, p.1)],
                viridis(0.6).stroke_width(4),
            ))
            .map_err(|e| e.to_string())
        },
        "path (bead height)",
    )
    .map_err(&f)?;
    item(
        &|a, p| {
            a.draw(&PathElement::new(
                vec![(p.0 - 12, p.1), (p.0 + 12, p.1)],
                RGBColor(120, 120, 120).stroke_width(4),
            ))
            .map_err(|e| e.to_string())
        },
        "path, no bead",
    )
    .map_err(&f)?;
    item(
        &|a, p| {
            a.draw(&Cross::new(p, 9, red.stroke_width(4)))
                .map_err(|e| e.to_string())
        },
        "bead dropped",
    )
    .map_err(&f)?;
    item(
        &|a, p| {
            a.draw(&TriangleMarker::new(p, 8, magenta.filled()))
                .map_err(|e| e.to_string())
        },
        "collision",
    )
    .map_err(&f)?;
    item(
        &|a, p| {
            a.draw(&Circle::new(p, 7, orange.stroke_width(3)))
                .map_err(|e| e.to_string())
        },
        "safety intervention",
    )
    .map_err(&f)?;
    let counts = |k: &str| events.iter().filter(|e| e.kind.name() == k).count();
    side.draw(&Text::new(
        format!(
            "{} drops, {} contacts, {} interventions",
            counts("drop"),
            counts("contact"),
            counts("safety")
        ),
        (20, y + 10),
        font(13.0),
    ))
    .map_err(|e| f(e.to_string()))?;
    root.present().map_err(|e| f(e.to_string()))?;
    Ok(())
}

/// One bar chart of `values` (one per scenario, labelled underneath) on `area`.
fn bars(
    area: &Area,
    title: &str,
    labels: &[String],
    values: &[f64],
    top: f64,
    colour: RGBColor,
) -> Result<(), String> {
    let n = values.len().max(1) as f64;
    let mut c = ChartBuilder::on(area)
        .caption(title, font(15.0))
        .margin(12)
        .x_label_area_size(70)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..n, 0f64..top)
        .map_err(|e| e.to_string())?;
    c.configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .label_style(font(12.0))
        .draw()
        .map_err(|e| e.to_string())?;
    for (k, &v) in values.iter().enumerate() {
        let x = k as f64;
        c.draw_series(std::iter::once(Rectangle::new(
            [(x + 0.2, 0.0), (x + 0.8, v.clamp(0.0, top))],
            colour.filled(),
        )))
        .map_err(|e| e.to_string())?;
        c.draw_series(std::iter::once(Text::new(
            format!("{v:.2}"),
            (x + 0.35, (v + 0.04 * top).min(0.97 * top)),
            font(12.0),
        )))
        .map_err(|e| e.to_string())?;
    }
    let plot = c.plotting_area().clone();
    for (k, l) in labels.iter().enumerate() {
        // map_coordinate gives backend pixels; `area` draws relative to its own corner.
        let (px, py) = plot.map_coordinate(&(k as f64 + 0.5, 0.0));
        let (bx, by) = area.get_base_pixel();
        let (px, py) = (px - bx, py - by);
        let x = px - 5 * l.chars().count().min(28) as i32 / 2;
        area.draw(&Text::new(short(l, 28), (x.max(0), py + 10), font(11.0)))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The evaluation figure (`acoustobots evaluate --out`): success rate and collisions per trial,
/// one bar per scenario, as the paper's Table 1 reports them.
pub fn evaluation_figure(
    path: &Path,
    rows: &[crate::cli::evaluate_cmd::EvalRow],
) -> Result<(), FigureError> {
    register_font();
    let f = fail(path);
    let root = BitMapBackend::new(path, (1100, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| f(e.to_string()))?;
    let trials = rows.iter().map(|r| r.trials).max().unwrap_or(0);
    let root = root
        .titled(
            &format!("Evaluation: {trials} trials per scenario"),
            font(18.0),
        )
        .map_err(|e| f(e.to_string()))?;
    let (left, right) = root.split_horizontally(550);
    let labels: Vec<String> = rows.iter().map(|r| r.scenario.clone()).collect();
    let success: Vec<f64> = rows.iter().map(|r| 100.0 * r.success_rate).collect();
    let hits: Vec<f64> = rows.iter().map(|r| r.collisions_per_trial).collect();
    let top = hits.iter().copied().fold(1.0, f64::max) * 1.2;
    bars(
        &left,
        "success (%)",
        &labels,
        &success,
        110.0,
        RGBColor(44, 160, 44),
    )
    .map_err(&f)?;
    bars(
        &right,
        "collisions per trial",
        &labels,
        &hits,
        top,
        RGBColor(200, 0, 160),
    )
    .map_err(&f)?;
    root.present().map_err(|e| f(e.to_string()))?;
    Ok(())
}
