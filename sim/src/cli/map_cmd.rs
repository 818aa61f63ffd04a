//! `acoustobots map`: the floor map as text — land, sea, cities — optionally with a scenario's
//! planned routes and a run's driven path drawn on it.

use crate::mapper::FloorMap;
use crate::scenario::Scenario;
use crate::telemetry_logger::{for_each_row, TelemetryRow};
use crate::twin::Twin;
use anyhow::Result;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct MapArgs {
    /// Draw this scenario's planned routes (`*`) and starts (`S`)
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Draw the driven path (`o`) from a run's telemetry.csv
    #[arg(long, value_name = "CSV")]
    pub telemetry: Option<PathBuf>,
    /// Characters per cell horizontally (2 looks square in most terminals)
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=8))]
    pub width: u8,
    /// Subdivisions per 10 cm cell (finer drawing of paths)
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=4))]
    pub zoom: u8,
}

pub fn run(args: &MapArgs) -> Result<()> {
    let mut map = FloorMap::uk()?;
    let mut marks: Vec<([f64; 2], char)> = Vec::new();
    if let Some(file) = &args.scenario {
        let (scenario, m) = Scenario::load(file)?;
        map = m;
        let twin = Twin::new(scenario, &map)?;
        for (plan, r) in twin.plans().iter().zip(&twin.scenario().robots) {
            if let Some(p) = plan {
                let line = p.polyline();
                for w in line.windows(2) {
                    let n = ((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) / 0.01)
                        .ceil()
                        .max(1.0) as usize;
                    for k in 0..=n {
                        let u = k as f64 / n as f64;
                        marks.push((
                            [
                                w[0][0] + u * (w[1][0] - w[0][0]),
                                w[0][1] + u * (w[1][1] - w[0][1]),
                            ],
                            '*',
                        ));
                    }
                }
            }
            marks.push((r.start.xy(), 'S'));
        }
    }
    if let Some(csv) = &args.telemetry {
        // One mark per centimetre moved, not per row: a long run's file need not fit in memory.
        let mut last = None;
        for_each_row(csv, |r: TelemetryRow| {
            let at = ((r.x * 100.0).round() as i64, (r.y * 100.0).round() as i64);
            if last != Some(at) {
                marks.push(([r.x, r.y], 'o'));
                last = Some(at);
            }
        })?;
    }
    let grid = &map.grid;
    let z = args.zoom as usize;
    let (cols, rows) = (grid.cols() * z, grid.rows() * z);
    let sub = grid.cell_size() / z as f64;
    let mut canvas: Vec<Vec<char>> = (0..rows)
        .map(|r| {
            (0..cols)
                .map(|c| {
                    if grid.is_free((c / z, r / z)) {
                        '.'
                    } else {
                        '~'
                    }
                })
                .collect()
        })
        .collect();
    let mut put = |p: [f64; 2], ch: char| {
        let (c, r) = ((p[0] / sub).floor(), (p[1] / sub).floor());
        if c >= 0.0 && r >= 0.0 && (c as usize) < cols && (r as usize) < rows {
            canvas[r as usize][c as usize] = ch;
        }
    };
    for &(p, ch) in &marks {
        put(p, ch);
    }
    for city in &map.cities {
        put(city.pos, city.name.chars().next().unwrap_or('?'));
    }
    // Built as one text so a closed pipe (`| head`) is a clean exit, not a panic.
    let mut out = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(
        out,
        "UK floor map, {} × {} cells of {} m (north up; ~ sea, . land)",
        grid.cols(),
        grid.rows(),
        grid.cell_size()
    );
    for r in (0..rows).rev() {
        let line: String = canvas[r]
            .iter()
            .map(|&ch| ch.to_string().repeat(usize::from(args.width)))
            .collect();
        let _ = writeln!(out, "{line}");
    }
    for city in &map.cities {
        let moved = city
            .moved_from
            .map(|_| format!(" (moved {:.2} m off the sea)", city.moved_by()))
            .unwrap_or_default();
        let _ = writeln!(
            out,
            "  {} {:<20} ({:.2}, {:.2}) m{}",
            city.name.chars().next().unwrap_or('?'),
            city.name,
            city.pos[0],
            city.pos[1],
            moved
        );
    }
    use std::io::Write as _;
    match std::io::stdout().lock().write_all(out.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}
