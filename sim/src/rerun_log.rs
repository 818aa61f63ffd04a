//! Rerun logging: a run, live in the Rerun viewer or saved as an .rrd recording (cargo feature
//! `rerun`, on by default). `acoustobots run FILE --rerun | --rerun-spawn | --rrd FILE`.
//!
//! Everything is on the `sim_time` time line (simulated seconds). The static map is logged once;
//! per robot, poses and time series are decimated to [`RerunRates`] (30 Hz by default) and the
//! trail to 2 Hz (a point per 2 cm); the last telemetry row of each robot is always logged ([`RerunLogger::finish`]).
//! Entity paths (`<id>` is a robot's id; floor metres, x east, y north):
//!
//! | path | archetype | what |
//! |---|---|---|
//! | `world/floor` | Transform3D (static) | flips y so that north is up in the 2-D view |
//! | `world/floor/phi` | Image (static) | the map: sea, land coloured by the field φ, one pixel per cell |
//! | `world/floor/coast`, `world/floor/coast_3d` | LineStrips2D / 3D (static) | coastline polygons |
//! | `world/floor/cities` | Points2D (static) | cities, labelled, radius by population |
//! | `world/floor/plans/<id>` | LineStrips2D (static) | the planned path |
//! | `world/floor/robots/<id>` | Transform3D | true pose: translation (x, y, 0), rotation θ about z |
//! | `world/floor/robots/<id>/footprint`, `…/heading`, `…/body` | LineStrips2D, Arrows2D, Cylinders3D (static, robot frame) | the body |
//! | `world/floor/trails/<id>` | LineStrips2D | the path driven so far |
//! | `series/speed/<id>` | Scalars [cmd, actual] | m/s |
//! | `series/turn_rate/<id>` | Scalars [cmd, actual] | rad/s |
//! | `series/phi/<id>` | Scalars | φ at the true pose |
//! | `events` | TextLog | notes, contacts (WARN when counted), waypoints, done, safety (WARN), drop (ERROR) |
//!
//! With levitation on (the coupled twin; [`blueprint`] with `acoustics = true` adds their views):
//!
//! | path | archetype | what |
//! |---|---|---|
//! | `world/floor/robots/<id>/board` | Boxes3D (static, robot frame) | the board, its surface at the mount height |
//! | `world/floor/robots/<id>/bead`, `…/focus` | Points3D (robot frame, z up from the floor) | the bead (world position from the telemetry row, at the pose's rate) and the focus (board centre, focus_z above the board surface) |
//! | `world/floor/drops/<id>` | Points3D (floor frame) | where the bead was lost (bead and focus are cleared then) |
//! | `boards/<id>/phases`, `boards/<id>/amplitude` | Image (RGB, L8) | the board's phases (cyclic hue, 0…2π) and amplitudes (0…1), one pixel per transducer (8×8), x right, +y up |
//! | `series/height/<id>/cmd`, `…/target`, `…/actual` | Scalars | the controller's command, what φ at the true pose asks for, the bead's height above the board (m; actual ends at a drop) |
//! | `series/trap_margin/<id>`, `series/pressure/<id>`, `series/level/<id>` | Scalars | 1 − demand/hold, peak probe pressure (Pa), level 1–n |
//! | `series/shadow_error/<id>` | Scalars | shadow runs: distance between the twin and reality (m) |

use crate::events::{Event, EventKind};
use crate::levitation::LevitationSpec;
use crate::mapper::FloorMap;
use crate::planner::RoutePlan;
use crate::scenario::RobotSpec;
use crate::telemetry_logger::TelemetryRow;
use crate::twin::RunObserver;
use anyhow::{Context, Result};
use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel,
    Spatial2DView, Spatial3DView, Tabs, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::RecordingStream;
use std::collections::HashMap;
use std::path::PathBuf;

/// The time line everything is logged on (simulated seconds).
pub const TIMELINE: &str = "sim_time";
/// The application id recordings carry.
pub const APP_ID: &str = "acoustobots";
/// The port a Rerun viewer listens on by default.
pub const DEFAULT_PORT: u16 = 9876;
/// [`RerunLogger::log_series`] names for the coupled twin.
pub const TRAP_MARGIN: &str = "trap_margin";
pub const PRESSURE: &str = "pressure";
pub const LEVEL: &str = "level";
/// Shadow runs: how far the twin is from reality (m).
pub const SHADOW_ERROR: &str = "shadow_error";

/// Where a recording goes: any of a running viewer, a spawned one and a file.
#[derive(Debug, Clone, Default)]
pub struct RerunSinks {
    /// A viewer's gRPC URL, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    pub connect: Option<String>,
    /// Spawn a viewer (bound to 127.0.0.1) and stream to it.
    pub spawn: bool,
    /// Save an .rrd recording here.
    pub rrd: Option<PathBuf>,
}

/// The URL of a viewer on this machine.
pub fn local_url(port: u16) -> String {
    format!("rerun+http://127.0.0.1:{port}/proxy")
}

/// How often each kind of data is logged, per robot, in simulated time (Hz).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RerunRates {
    pub pose_hz: f64,
    pub series_hz: f64,
    pub trail_hz: f64,
}

impl Default for RerunRates {
    fn default() -> Self {
        Self {
            pose_hz: 30.0,
            series_hz: 30.0,
            trail_hz: 2.0,
        }
    }
}

/// The trail keeps a point once the robot has moved this far from the last one (m).
const TRAIL_SPACING: f64 = 0.02;

const PALETTE: [[u8; 3]; 6] = [
    [255, 99, 71],
    [30, 144, 255],
    [255, 215, 0],
    [186, 85, 211],
    [60, 179, 113],
    [255, 140, 0],
];

fn color(i: usize) -> [u8; 3] {
    PALETTE[i % PALETTE.len()]
}

/// A viridis-like colour map on [0, 1].
fn viridis(x: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = x.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - k as f64;
    let c = |j: usize| (STOPS[k][j] * (1.0 - f) + STOPS[k + 1][j] * f).round() as u8;
    [c(0), c(1), c(2)]
}

/// A cyclic colour map on [0, 1) (hue at full saturation): phase 0 and 2π look the same.
fn hue(x: f64) -> [u8; 3] {
    let h = x.rem_euclid(1.0) * 6.0;
    let f = h - h.floor();
    let (a, b) = ((255.0 * (1.0 - f)).round() as u8, (255.0 * f).round() as u8);
    match h as usize {
        0 => [255, b, 0],
        1 => [a, 255, 0],
        2 => [0, 255, b],
        3 => [0, a, 255],
        4 => [b, 0, 255],
        _ => [255, 0, a],
    }
}

/// The board as the logger draws it: each transducer's pixel, the centre and the mount height.
#[derive(Debug, Clone)]
struct BoardLayout {
    /// Board centre in the array (robot) frame (m).
    centre: [f64; 2],
    /// Half extents of the transducer grid, plus half a pitch (m).
    half: [f64; 2],
    /// Board surface above the floor (m).
    mount: f64,
    width: u32,
    height: u32,
    /// Pixel (row-major, row 0 along the board's +y edge, x to the right) of each transducer.
    pixel: Vec<usize>,
}

impl BoardLayout {
    /// Transducers on a grid get their grid cell; any other layout is laid out row-major in a square.
    fn new(board: &acoustics::Board, mount: f64) -> Self {
        let pos: Vec<[f64; 2]> = board
            .transducers
            .iter()
            .map(|t| [t.position[0], t.position[1]])
            .collect();
        let n = pos.len().max(1);
        let uniq = |k: usize| {
            let mut v: Vec<f64> = pos.iter().map(|p| p[k]).collect();
            v.sort_by(f64::total_cmp);
            v.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
            v
        };
        let (xs, ys) = (uniq(0), uniq(1));
        let find = |v: &[f64], q: f64| v.iter().position(|a| (a - q).abs() < 1e-6).unwrap_or(0);
        let (w, h) = (xs.len().max(1), ys.len().max(1));
        let mut pixel: Vec<usize> = pos
            .iter()
            .map(|p| (h - 1 - find(&ys, p[1])) * w + find(&xs, p[0]))
            .collect();
        let mut seen = pixel.clone();
        seen.sort_unstable();
        seen.dedup();
        let (width, height) = if seen.len() == pos.len() && w * h <= 4 * n {
            (w, h)
        } else {
            let side = (n as f64).sqrt().ceil() as usize;
            pixel = (0..pos.len()).collect();
            (side, n.div_ceil(side))
        };
        let c = board.centre();
        let ext = |v: &[f64]| {
            let pitch = v
                .windows(2)
                .map(|p| p[1] - p[0])
                .fold(f64::INFINITY, f64::min);
            let pitch = if pitch.is_finite() { pitch } else { 0.01 };
            (v.last().unwrap_or(&0.0) - v.first().unwrap_or(&0.0) + pitch) / 2.0
        };
        Self {
            centre: [c[0], c[1]],
            half: [ext(&xs), ext(&ys)],
            mount,
            width: width as u32,
            height: height as u32,
            pixel,
        }
    }

    /// `n` transducers in a square, row-major (when no board was given).
    fn square(n: usize) -> Self {
        let side = ((n.max(1)) as f64).sqrt().ceil() as usize;
        Self {
            centre: [0.0; 2],
            half: [0.04; 2],
            mount: 0.0,
            width: side as u32,
            height: n.max(1).div_ceil(side) as u32,
            pixel: (0..n).collect(),
        }
    }
}

/// The default layout for robots `ids`: the floor map (2-D, north up, with a 3-D tab) over the
/// event log, beside the time series; the time panel follows the latest data. `acoustics` adds
/// the coupled twin's views: a 3-D view riding on each robot (body, board, bead, focus), the
/// board phases, and the bead height, trap margin, pressure and level series.
pub fn blueprint(ids: &[String], acoustics: bool) -> Blueprint {
    let series = |name: &str, path: &str| -> ContainerLike {
        TimeSeriesView::new(name)
            .with_origin(format!("series/{path}"))
            .with_contents(["$origin/**"])
            .into()
    };
    let plots = vec![
        series("speed (m/s): cmd, actual", "speed"),
        series("turn rate (rad/s): cmd, actual", "turn_rate"),
        series("φ at the robot", "phi"),
    ];
    // 2-D and 3-D archetypes share the robots' frames: each view takes its own kind.
    let mut map_2d = vec![
        "+ $origin/**".to_string(),
        "- $origin/floor/coast_3d".into(),
    ];
    let mut scene_3d = vec![
        "+ $origin/coast_3d".to_string(),
        "+ $origin/drops/**".to_string(),
    ];
    map_2d.push("- $origin/floor/drops/**".into());
    for id in ids {
        for part in ["body", "heading_3d", "board", "bead", "focus"] {
            map_2d.push(format!("- $origin/floor/robots/{id}/{part}"));
            scene_3d.push(format!("+ $origin/robots/{id}/{part}"));
        }
    }
    let spatial: Vec<ContainerLike> = vec![
        Spatial2DView::new("floor map")
            .with_origin("world")
            .with_contents(map_2d)
            .into(),
        Spatial3DView::new("3-D")
            .with_origin("world/floor")
            .with_contents(scene_3d)
            .into(),
    ];
    let events: ContainerLike = TextLogView::new("events")
        .with_origin("events")
        .with_contents(["$origin/**"])
        .into();
    let (left, right): (ContainerLike, ContainerLike) = if acoustics {
        // Beside the map: a 3-D view riding on each robot, the board phases under them.
        let mut close: Vec<ContainerLike> = ids
            .iter()
            .map(|id| {
                Spatial3DView::new(format!("bead on {id}"))
                    .with_origin(format!("world/floor/robots/{id}"))
                    .with_contents(["+ $origin/board", "+ $origin/bead", "+ $origin/focus"])
                    .into()
            })
            .collect();
        close.push(
            Spatial2DView::new("board phases | amplitude")
                .with_origin("boards")
                .with_contents(["$origin/**"])
                .into(),
        );
        let n = close.len() as f32;
        let mut shares = vec![2.0; close.len() - 1];
        shares.push(n.max(2.0) - 1.0);
        let left = Vertical::new([
            Horizontal::new([
                Tabs::new(spatial).into(),
                Vertical::new(close).with_row_shares(shares).into(),
            ])
            .with_column_shares([3.0, 2.0])
            .into(),
            events,
        ])
        .with_row_shares([3.0, 1.0])
        .into();
        let motion: ContainerLike = Tabs::new(plots).into();
        let right = Vertical::new([
            series("bead height (m): cmd, target, actual", "height"),
            series("trap margin (1 − demand/hold)", TRAP_MARGIN),
            series("probe pressure (Pa)", PRESSURE),
            series("level", LEVEL),
            motion,
        ])
        .with_row_shares([2.0, 1.0, 1.0, 1.0, 1.5])
        .into();
        (left, right)
    } else {
        (
            Vertical::new([Tabs::new(spatial).into(), events])
                .with_row_shares([3.0, 1.0])
                .into(),
            Vertical::new(plots).into(),
        )
    };
    Blueprint::new(Horizontal::new([left, right]).with_column_shares([3.0, 2.0]))
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_state(PanelState::Collapsed)
                .with_timeline(TIMELINE)
                .with_play_state(PlayState::Following),
        )
}

struct Track {
    id: String,
    next_pose: f64,
    next_series: f64,
    next_trail: f64,
    next_phases: f64,
    /// The bead was lost and its drop logged.
    dropped: bool,
    trail: Vec<[f32; 2]>,
    /// The latest row and whether its pose was logged.
    last: Option<(TelemetryRow, bool)>,
}

/// Logs a run to Rerun. Feed it as a [`RunObserver`] to [`crate::twin::Twin::run_observed`].
pub struct RerunLogger {
    rec: RecordingStream,
    rates: RerunRates,
    tracks: Vec<Track>,
    index: HashMap<String, usize>,
    /// Set by [`RerunLogger::log_static_map`] when levitation is on.
    board: Option<BoardLayout>,
}

impl RerunLogger {
    /// A recording to the given sinks (at least one), with the default layout.
    pub fn open(sinks: &RerunSinks, recording_name: &str) -> Result<Self> {
        let rec = rerun::RecordingStreamBuilder::new(APP_ID)
            .recording_name(recording_name)
            .buffered()
            .context("starting a Rerun recording")?;
        let mut out: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
        if let Some(path) = &sinks.rrd {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating folder {}", dir.display()))?;
            }
            out.push(Box::new(rerun::sink::FileSink::new(path).with_context(
                || format!("creating recording {}", path.display()),
            )?));
        }
        if sinks.spawn {
            let opts = rerun::SpawnOptions {
                extra_args: vec!["--bind".into(), "127.0.0.1".into()],
                executable_path: viewer_executable(),
                ..Default::default()
            };
            let info = rerun::spawn(&opts).context("spawning a Rerun viewer")?;
            out.push(grpc_sink(&local_url(info.port))?);
        }
        if let Some(url) = &sinks.connect {
            out.push(grpc_sink(url)?);
        }
        anyhow::ensure!(
            !out.is_empty(),
            "no Rerun sink: give --rerun, --rerun-spawn or --rrd"
        );
        rec.set_sinks(out);
        Ok(Self::new(rec, RerunRates::default()))
    }

    /// A logger on an existing recording stream.
    pub fn new(rec: RecordingStream, rates: RerunRates) -> Self {
        Self {
            rec,
            rates,
            tracks: Vec::new(),
            index: HashMap::new(),
            board: None,
        }
    }

    /// The recording stream, for logging anything else.
    pub fn recording(&self) -> &RecordingStream {
        &self.rec
    }

    fn time(&self, t: f64) {
        self.rec.set_duration_secs(TIMELINE, t);
    }

    /// The static scene (map image with φ, coast, cities, each robot's body and planned path,
    /// and with `levitation` its board) and the default layout, [`blueprint`].
    pub fn log_static_map(
        &mut self,
        map: &FloorMap,
        field: &str,
        robots: &[RobotSpec],
        plans: &[Option<RoutePlan>],
        levitation: Option<&LevitationSpec>,
    ) -> Result<()> {
        self.board = levitation.map(|l| BoardLayout::new(&l.board, l.mount_height));
        let rec = &self.rec;
        let ids: Vec<String> = robots.iter().map(|r| r.id.clone()).collect();
        blueprint(&ids, levitation.is_some())
            .send(rec, BlueprintActivation::default())
            .context("sending the Rerun blueprint")?;
        let grid = &map.grid;
        let cell = grid.cell_size() as f32;
        // y up in the 2-D view (whose own y points down): flip the floor frame.
        rec.log_static(
            "world/floor",
            &rerun::Transform3D::from_scale([1.0, -1.0, 1.0]),
        )?;
        rec.log_static("world/floor", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let phi = map.layer(field).unwrap_or_else(|| map.population());
        let (cols, rows) = (grid.cols(), grid.rows());
        let mut rgb = Vec::with_capacity(cols * rows * 3);
        // Image row v sits at y = v·cell: grid rows from the south, as the layer stores them.
        for r in 0..rows {
            for c in 0..cols {
                rgb.extend(if grid.is_free((c, r)) {
                    viridis(phi.value((c, r)))
                } else {
                    [18, 36, 72]
                });
            }
        }
        rec.log_static(
            "world/floor/phi",
            &rerun::Transform3D::from_scale([cell, cell, 1.0]),
        )?;
        rec.log_static(
            "world/floor/phi",
            &rerun::Image::from_rgb24(rgb, [cols as u32, rows as u32]).with_draw_order(-10.0),
        )?;
        let rings: Vec<Vec<[f32; 2]>> = map
            .coastline
            .iter()
            .flat_map(|p| std::iter::once(&p.exterior).chain(&p.holes))
            .map(|ring| ring.iter().map(|q| [q[0] as f32, q[1] as f32]).collect())
            .collect();
        rec.log_static(
            "world/floor/coast",
            &rerun::LineStrips2D::new(rings.clone())
                .with_colors([[230, 230, 230]])
                .with_radii([0.004]),
        )?;
        rec.log_static(
            "world/floor/coast_3d",
            &rerun::LineStrips3D::new(
                rings
                    .iter()
                    .map(|r| r.iter().map(|q| [q[0], q[1], 0.0]).collect::<Vec<_>>()),
            )
            .with_colors([[90, 140, 220]]),
        )?;
        let max_pop = map.cities.iter().map(|c| c.population).max().unwrap_or(1) as f64;
        rec.log_static(
            "world/floor/cities",
            &rerun::Points2D::new(
                map.cities
                    .iter()
                    .map(|c| [c.pos[0] as f32, c.pos[1] as f32]),
            )
            .with_radii(
                map.cities
                    .iter()
                    .map(|c| (0.012 + 0.03 * (c.population as f64 / max_pop).sqrt()) as f32),
            )
            .with_labels(map.cities.iter().map(|c| c.name.clone()))
            .with_colors([[255, 255, 255]]),
        )?;
        self.tracks.clear();
        self.index.clear();
        for (i, r) in robots.iter().enumerate() {
            let rad = r.profile.footprint_radius as f32;
            let base = format!("world/floor/robots/{}", r.id);
            let circle: Vec<[f32; 2]> = (0..=48)
                .map(|k| {
                    let a = k as f32 / 48.0 * std::f32::consts::TAU;
                    [rad * a.cos(), rad * a.sin()]
                })
                .collect();
            rec.log_static(
                format!("{base}/footprint"),
                &rerun::LineStrips2D::new([circle])
                    .with_colors([color(i)])
                    .with_radii([0.006])
                    .with_labels([r.id.clone()]),
            )?;
            rec.log_static(
                format!("{base}/heading"),
                &rerun::Arrows2D::from_vectors([[1.6 * rad, 0.0]])
                    .with_colors([color(i)])
                    .with_radii([0.008]),
            )?;
            rec.log_static(
                format!("{base}/body"),
                &rerun::Cylinders3D::from_lengths_and_radii([0.19], [rad])
                    .with_centers([[0.0, 0.0, 0.095]])
                    .with_colors([color(i)]),
            )?;
            rec.log_static(
                format!("{base}/heading_3d"),
                &rerun::Arrows3D::from_vectors([[1.6 * rad, 0.0, 0.0]])
                    .with_origins([[0.0, 0.0, 0.19]])
                    .with_colors([color(i)]),
            )?;
            if let Some(Some(plan)) = plans.get(i) {
                rec.log_static(
                    format!("world/floor/plans/{}", r.id),
                    &rerun::LineStrips2D::new([plan
                        .polyline()
                        .iter()
                        .map(|q| [q[0] as f32, q[1] as f32])
                        .collect::<Vec<_>>()])
                    .with_colors([color(i).map(|c| c / 2 + 64)])
                    .with_radii([0.005]),
                )?;
            }
            for (path, names) in [
                ("speed", ["cmd", "actual"].as_slice()),
                ("turn_rate", &["cmd", "actual"]),
                ("phi", &["φ"]),
            ] {
                rec.log_static(
                    format!("series/{path}/{}", r.id),
                    &rerun::SeriesLines::new()
                        .with_names(names.iter().map(|n| format!("{} {n}", r.id)))
                        .with_colors(
                            [color(i), color(i).map(|c| c / 2)]
                                .into_iter()
                                .take(names.len()),
                        ),
                )?;
            }
            if let Some(b) = &self.board {
                rec.log_static(
                    format!("{base}/board"),
                    &rerun::Boxes3D::from_centers_and_half_sizes(
                        [[
                            b.centre[0] as f32,
                            b.centre[1] as f32,
                            b.mount as f32 - 0.001,
                        ]],
                        [[b.half[0] as f32, b.half[1] as f32, 0.001]],
                    )
                    .with_colors([[40, 120, 60]]),
                )?;
                let series_line = |path: String, name: String, c: [u8; 3]| {
                    rec.log_static(
                        path,
                        &rerun::SeriesLines::new()
                            .with_names([name])
                            .with_colors([c]),
                    )
                };
                let dim = color(i).map(|c| c / 2);
                for (part, c) in [
                    ("cmd", dim),
                    ("target", [200, 200, 200]),
                    ("actual", color(i)),
                ] {
                    series_line(
                        format!("series/height/{}/{part}", r.id),
                        format!("{} {part}", r.id),
                        c,
                    )?;
                }
                for name in [TRAP_MARGIN, PRESSURE, LEVEL] {
                    series_line(format!("series/{name}/{}", r.id), r.id.clone(), color(i))?;
                }
                // Each board's two images side by side, boards one under the other.
                rec.log_static(
                    format!("boards/{}", r.id),
                    &rerun::Transform3D::from_translation([
                        0.0,
                        (i as u32 * (b.height + 2)) as f32,
                        0.0,
                    ]),
                )?;
                rec.log_static(
                    format!("boards/{}/amplitude", r.id),
                    &rerun::Transform3D::from_translation([(b.width + 1) as f32, 0.0, 0.0]),
                )?;
            }
            self.index.insert(r.id.clone(), i);
            self.tracks.push(Track {
                id: r.id.clone(),
                next_pose: 0.0,
                next_series: 0.0,
                next_trail: 0.0,
                next_phases: 0.0,
                dropped: false,
                trail: Vec::new(),
                last: None,
            });
        }
        // The robots at their start poses, before the first step.
        for r in robots {
            self.time(0.0);
            self.rec.log(
                format!("world/floor/robots/{}", r.id),
                &pose(r.start.x, r.start.y, r.start.theta),
            )?;
        }
        Ok(())
    }

    fn log_pose(&mut self, k: usize, row: &TelemetryRow) -> Result<()> {
        let tr = &mut self.tracks[k];
        let p = [row.x as f32, row.y as f32];
        if tr
            .trail
            .last()
            .is_none_or(|q| ((q[0] - p[0]) as f64).hypot((q[1] - p[1]) as f64) >= TRAIL_SPACING)
        {
            tr.trail.push(p);
        }
        self.rec.log(
            format!("world/floor/robots/{}", tr.id),
            &pose(row.x, row.y, row.theta),
        )?;
        self.log_bead_row(k, row)
    }

    /// The bead of a row (world position) in its robot's frame, with the focus; at a drop, the
    /// place it was lost instead.
    fn log_bead_row(&mut self, k: usize, row: &TelemetryRow) -> Result<()> {
        let (Some(b), Some(bx), Some(by), Some(bz)) =
            (&self.board, row.bead_x, row.bead_y, row.bead_z)
        else {
            return Ok(());
        };
        let id = self.tracks[k].id.clone();
        match row.bead_h {
            Some(h) => {
                // The inverse of the pose logged with it: floor → robot frame (z unchanged).
                let (s, c) = row.theta.sin_cos();
                let (dx, dy) = (bx - row.x, by - row.y);
                let bead = [c * dx + s * dy, -s * dx + c * dy, bz];
                // The board surface rides bumps and vibration: it is h below the bead.
                let focus = [b.centre[0], b.centre[1], bz - h + row.focus_z.unwrap_or(h)];
                self.log_bead(row.t, &id, bead, focus)
            }
            None if !self.tracks[k].dropped => {
                self.tracks[k].dropped = true;
                let base = format!("world/floor/robots/{id}");
                self.rec
                    .log(format!("{base}/bead"), &rerun::Clear::flat())?;
                self.rec
                    .log(format!("{base}/focus"), &rerun::Clear::flat())?;
                self.rec.log(
                    format!("world/floor/drops/{id}"),
                    &rerun::Points3D::new([[bx as f32, by as f32, bz as f32]])
                        .with_radii([0.01])
                        .with_colors([[255, 40, 40]])
                        .with_labels([format!("{id}: bead lost")]),
                )?;
                Ok(())
            }
            None => Ok(()),
        }
    }

    fn log_trail(&mut self, k: usize, row: &TelemetryRow) -> Result<()> {
        let tr = &mut self.tracks[k];
        let p = [row.x as f32, row.y as f32];
        if tr.trail.last() != Some(&p) {
            tr.trail.push(p);
        }
        self.rec.log(
            format!("world/floor/trails/{}", tr.id),
            &rerun::LineStrips2D::new([tr.trail.clone()])
                .with_colors([color(k)])
                .with_radii([0.004]),
        )?;
        Ok(())
    }

    /// One robot's telemetry row, decimated to the logger's rates.
    pub fn log_step(&mut self, row: &TelemetryRow) -> Result<()> {
        let Some(&k) = self.index.get(&row.robot) else {
            return Ok(());
        };
        self.time(row.t);
        let eps = 1e-9;
        let mut posed = false;
        if row.t + eps >= self.tracks[k].next_pose {
            self.log_pose(k, row)?;
            self.tracks[k].next_pose += 1.0 / self.rates.pose_hz;
            posed = true;
        }
        if row.t + eps >= self.tracks[k].next_trail {
            self.log_trail(k, row)?;
            self.tracks[k].next_trail += 1.0 / self.rates.trail_hz;
        }
        if row.t + eps >= self.tracks[k].next_series {
            let id = self.tracks[k].id.clone();
            self.rec.log(
                format!("series/speed/{id}"),
                &rerun::Scalars::new([row.cmd_v, row.v]),
            )?;
            self.rec.log(
                format!("series/turn_rate/{id}"),
                &rerun::Scalars::new([row.cmd_w, row.w]),
            )?;
            self.rec
                .log(format!("series/phi/{id}"), &rerun::Scalars::single(row.phi))?;
            if let Some(e) = row.shadow_error {
                self.log_series(row.t, SHADOW_ERROR, &id, e)?;
            }
            if let (Some(cmd), Some(target)) = (row.cmd_h, row.target_h) {
                self.log_heights(row.t, &id, cmd, target, row.bead_h)?;
                if let Some(m) = row.margin {
                    self.log_series(row.t, TRAP_MARGIN, &id, m)?;
                }
                if let Some(p) = row.pressure {
                    self.log_series(row.t, PRESSURE, &id, p)?;
                }
                if let Some(l) = row.level {
                    self.log_series(row.t, LEVEL, &id, l as f64)?;
                }
            }
            self.tracks[k].next_series += 1.0 / self.rates.series_hz;
        }
        self.tracks[k].last = Some((row.clone(), posed));
        Ok(())
    }

    /// An event as a text log entry at its time.
    pub fn log_event(&mut self, e: &Event) -> Result<()> {
        self.time(e.t);
        let level = match e.kind {
            EventKind::Contact { counted: false, .. } => rerun::TextLogLevel::DEBUG,
            EventKind::Contact { .. } | EventKind::Safety { .. } | EventKind::Recovery { .. } => {
                rerun::TextLogLevel::WARN
            }
            EventKind::Drop { .. }
            | EventKind::LinkDown { .. }
            | EventKind::WatchdogStop { .. }
            | EventKind::Divergence { .. }
            | EventKind::Halt { .. } => rerun::TextLogLevel::ERROR,
            _ => rerun::TextLogLevel::INFO,
        };
        let who = if e.robot.is_empty() {
            String::new()
        } else {
            format!("{}: ", e.robot)
        };
        self.rec.log(
            "events",
            &rerun::TextLog::new(format!("{who}{}: {}", e.kind.name(), e.kind)).with_level(level),
        )?;
        Ok(())
    }

    /// The bead and the acoustic focus of robot `id` at `t`, in its frame (m, z up from the floor).
    pub fn log_bead(&mut self, t: f64, id: &str, bead: [f64; 3], focus: [f64; 3]) -> Result<()> {
        self.time(t);
        let f = |p: [f64; 3]| [p[0] as f32, p[1] as f32, p[2] as f32];
        let base = format!("world/floor/robots/{id}");
        self.rec.log(
            format!("{base}/bead"),
            &rerun::Points3D::new([f(bead)])
                .with_radii([0.004])
                .with_colors([[240, 240, 240]]),
        )?;
        self.rec.log(
            format!("{base}/focus"),
            &rerun::Points3D::new([f(focus)])
                .with_radii([0.002])
                .with_colors([[255, 0, 255]]),
        )?;
        Ok(())
    }

    /// The board's activations of robot `id` at `t`, decimated to the series rate.
    pub fn log_board(
        &mut self,
        t: f64,
        id: &str,
        activations: &[acoustics::Activation],
    ) -> Result<()> {
        let Some(&k) = self.index.get(id) else {
            return Ok(());
        };
        if t + 1e-9 >= self.tracks[k].next_phases {
            self.log_phases(t, id, activations)?;
            self.tracks[k].next_phases += 1.0 / self.rates.series_hz;
        }
        Ok(())
    }

    /// The board's phases (rad; hue, 0…2π a full turn) and amplitudes (0…1 → 0…255) of robot
    /// `id` as two images, one pixel per transducer (8×8 for an 8×8 board).
    pub fn log_phases(
        &mut self,
        t: f64,
        id: &str,
        activations: &[acoustics::Activation],
    ) -> Result<()> {
        self.time(t);
        let fallback;
        let layout = match &self.board {
            Some(b) if b.pixel.len() == activations.len() => b,
            _ => {
                fallback = BoardLayout::square(activations.len());
                &fallback
            }
        };
        let (w, h) = (layout.width, layout.height);
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        let mut amp = vec![0u8; (w * h) as usize];
        for (a, &px) in activations.iter().zip(&layout.pixel) {
            rgb[3 * px..3 * px + 3].copy_from_slice(&hue(a.phase / std::f64::consts::TAU));
            amp[px] = (a.amplitude.clamp(0.0, 1.0) * 255.0).round() as u8;
        }
        self.rec.log(
            format!("boards/{id}/phases"),
            &rerun::Image::from_rgb24(rgb, [w, h]),
        )?;
        self.rec.log(
            format!("boards/{id}/amplitude"),
            &rerun::Image::from_l8(amp, [w, h]),
        )?;
        Ok(())
    }

    /// Commanded, target and actual (None once dropped) bead height of robot `id` (m).
    pub fn log_heights(
        &mut self,
        t: f64,
        id: &str,
        commanded: f64,
        target: f64,
        actual: Option<f64>,
    ) -> Result<()> {
        self.time(t);
        let base = format!("series/height/{id}");
        self.rec
            .log(format!("{base}/cmd"), &rerun::Scalars::single(commanded))?;
        self.rec
            .log(format!("{base}/target"), &rerun::Scalars::single(target))?;
        if let Some(a) = actual {
            self.rec
                .log(format!("{base}/actual"), &rerun::Scalars::single(a))?;
        }
        Ok(())
    }

    /// Any scalar series of robot `id` at `series/<name>/<id>` ([`TRAP_MARGIN`], [`PRESSURE`]).
    pub fn log_series(&mut self, t: f64, name: &str, id: &str, value: f64) -> Result<()> {
        self.time(t);
        self.rec.log(
            format!("series/{name}/{id}"),
            &rerun::Scalars::single(value),
        )?;
        Ok(())
    }

    /// Logs each robot's last row if decimation skipped it, then flushes the sinks.
    pub fn finish(mut self) -> Result<()> {
        for k in 0..self.tracks.len() {
            if let Some((row, posed)) = self.tracks[k].last.take() {
                self.time(row.t);
                if !posed {
                    self.log_pose(k, &row)?;
                }
                self.log_trail(k, &row)?;
            }
        }
        self.rec
            .flush_blocking()
            .context("flushing the Rerun recording")?;
        Ok(())
    }
}

fn pose(x: f64, y: f64, theta: f64) -> rerun::Transform3D {
    rerun::Transform3D::from_translation_rotation(
        [x as f32, y as f32, 0.0],
        rerun::RotationAxisAngle::new([0.0, 0.0, 1.0], rerun::Angle::from_radians(theta as f32)),
    )
}

fn grpc_sink(url: &str) -> Result<Box<dyn rerun::sink::LogSink>> {
    let uri = url.parse().with_context(|| {
        format!("`{url}` is not a Rerun gRPC URL (rerun+http://HOST:PORT/proxy)")
    })?;
    Ok(Box::new(rerun::sink::GrpcSink::new(uri)))
}

/// The viewer to spawn: `rerun` on PATH, else the repository's .venv (scripts/setup-test-venv.sh).
fn viewer_executable() -> Option<String> {
    let on_path = std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join("rerun").is_file()));
    if on_path {
        return None;
    }
    [
        ".venv/bin/rerun",
        concat!(env!("CARGO_MANIFEST_DIR"), "/../.venv/bin/rerun"),
    ]
    .iter()
    .map(PathBuf::from)
    .find(|p| p.is_file())
    .map(|p| p.display().to_string())
}

/// Errors in logging do not stop the run: the first is kept and reported at the end.
pub struct RerunObserver {
    pub logger: RerunLogger,
    pub error: Option<anyhow::Error>,
}

impl RerunObserver {
    fn keep(&mut self, r: Result<()>) {
        if let (Err(e), None) = (r, &self.error) {
            self.error = Some(e);
        }
    }
    /// Flushes; the first logging error, if any.
    pub fn finish(self) -> Result<()> {
        if let Some(e) = self.error {
            return Err(e);
        }
        self.logger.finish()
    }
}

impl RunObserver for RerunObserver {
    fn on_telemetry(&mut self, row: &TelemetryRow) {
        let r = self.logger.log_step(row);
        self.keep(r);
    }
    fn on_event(&mut self, event: &Event) {
        let r = self.logger.log_event(event);
        self.keep(r);
    }
    fn on_phases(&mut self, t: f64, robot: &str, activations: &[acoustics::Activation]) {
        let r = self.logger.log_board(t, robot, activations);
        self.keep(r);
    }
}
