//! Stress sweeps (`acoustobots stress FILE`): a base scenario mutated along a few axes, each cell
//! a short simulation with a seed, run in parallel; the outcome per cell (survived, time to
//! drop, cause, deviations of the bead), a survival map, a time trace of the worst cell and a
//! one-line safe envelope.
//!
//! A sweep file (TOML, unknown keys rejected; errors name file:line:field):
//!
//! ```toml
//! name = "turn rate × height"
//! base = "base.toml"            # a scenario file (relative to this file), or an inline
//! # [scenario] table holding a whole scenario
//! duration = 3.0                # overrides the scenario's
//! seeds = 2                     # seeds s, s+1 (s = the scenario's seed), or a list [1, 5]
//! [[axes]]
//! name = "height"               # column name; a script parameter too
//! key = "levitation.fixed_height"   # scenario TOML path set in each cell (optional)
//! values = [0.01, 0.02]         # or range = [a, b] with steps = n
//! unit = "m"
//! [[axes]]
//! name = "turn_rate"            # no key: only a parameter of the manoeuvre's script
//! range = [0.0, 2.84]
//! steps = 5
//! [manoeuvre]                   # the script of one robot, with parameters by name
//! robot = "tb3_0"               # default: the first robot
//! script = [[0.0, "speed", 0.0], [1.0, "speed", "turn_rate"], [2.5, 0.0, 0.0]]
//! [plot]
//! x = "turn_rate"               # axes of the survival map (default: the first two)
//! y = "height"
//! ```
//!
//! Key paths are dotted; array elements by index (`robots.0.overrides.lin_jerk_max`) or all of
//! them with `*` (`floor.bumps.*.height`). Script entries are numbers or `"name"`, `"-name"`,
//! `"name*k"` of an axis. The height is pinned with the scenario's `levitation.fixed_height`
//! (the level nearest it); a cell whose pinned level cannot be held by its board and bead (the
//! twin then commands the nearest holdable level) is recorded as not holdable, and so is one
//! where no level holds at all (not simulated).

pub mod exact;

pub use crate::scenario::keys::set_path;
use crate::scenario::overrides::{self, dotted};
use crate::scenario::{line_of, syntax_error, Override, Scenario, ScenarioError};
use crate::telemetry_logger::TelemetryRow;
use crate::twin::{RunOptions, Twin, TwinError};
use rayon::prelude::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::{Spanned, Value};

#[derive(Debug, thiserror::Error)]
pub enum StressError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}")]
    Scenario(#[from] ScenarioError),
    #[error("{file}:{line}: `{field}`: {message}")]
    Invalid {
        file: String,
        line: usize,
        field: String,
        message: String,
    },
    #[error("cell {cell} ({values}): {source}")]
    Cell {
        cell: usize,
        values: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// Seeds: a count (from the scenario's seed) or a list.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum Seeds {
    Count(u64),
    List(Vec<u64>),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSection {
    pub name: Spanned<String>,
    #[serde(default)]
    pub key: Option<String>,
    /// Several keys set to the same value (e.g. a vibration band's f_lo and f_hi).
    #[serde(default)]
    pub keys: Vec<String>,
    #[serde(default)]
    pub values: Option<Vec<Value>>,
    #[serde(default)]
    pub range: Option<[f64; 2]>,
    #[serde(default)]
    pub steps: Option<usize>,
    #[serde(default)]
    pub unit: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManoeuvreSection {
    #[serde(default)]
    pub robot: Option<String>,
    pub script: Spanned<Vec<Vec<Value>>>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlotSection {
    pub x: Option<String>,
    pub y: Option<String>,
}

/// The sweep file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub base: Option<Spanned<String>>,
    #[serde(default)]
    pub scenario: Option<Spanned<toml::Table>>,
    #[serde(default)]
    pub duration: Option<Spanned<f64>>,
    #[serde(default)]
    pub seeds: Option<Spanned<Seeds>>,
    pub axes: Spanned<Vec<AxisSection>>,
    #[serde(default)]
    pub manoeuvre: Option<ManoeuvreSection>,
    #[serde(default)]
    pub plot: PlotSection,
}

/// One axis, resolved.
#[derive(Debug, Clone)]
pub struct Axis {
    pub name: String,
    /// Scenario keys set to the value (none: a parameter of the manoeuvre only).
    pub keys: Vec<String>,
    pub values: Vec<Value>,
    pub unit: String,
}

impl Axis {
    /// A value as a number (strings: their index on the axis).
    pub fn number(&self, k: usize) -> f64 {
        value_number(&self.values[k]).unwrap_or(k as f64)
    }
    pub fn numeric(&self) -> bool {
        self.values.iter().all(|v| value_number(v).is_some())
    }
    pub fn label(&self, k: usize) -> String {
        value_text(&self.values[k])
    }
}

fn value_number(v: &Value) -> Option<f64> {
    match v {
        Value::Float(x) => Some(*x),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Float(x) => format!("{x}"),
        other => other.to_string(),
    }
}

/// A sweep ready to run.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub file: String,
    pub name: String,
    pub description: String,
    pub base: toml::Table,
    /// Folder relative paths of the base scenario resolve against.
    pub base_dir: PathBuf,
    pub axes: Vec<Axis>,
    pub seeds: Vec<u64>,
    pub robot: usize,
    pub robot_id: String,
    /// Script template of the manoeuvring robot, if any.
    pub script: Option<Vec<Vec<Value>>>,
    /// Indices of the survival map's axes (x, y); y is None for one axis.
    pub plot: (usize, Option<usize>),
}

/// One cell: a value index per axis and a seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub index: usize,
    pub at: Vec<usize>,
    pub seed: u64,
}

/// What one cell did.
#[derive(Debug, Clone, PartialEq)]
pub struct CellResult {
    pub cell: Cell,
    /// False when the bead dropped or the height could not be held at all.
    pub survived: bool,
    /// The pinned height (or its board and bead) cannot be held: the cell was not simulated.
    pub not_holdable: bool,
    pub time_to_drop: Option<f64>,
    pub drop_cause: String,
    /// Largest distance of the bead from its trap centre (m): lateral from the board's axis and
    /// vertical from the equilibrium of the current focus, at every bead step.
    pub max_dev_trap: f64,
    /// Largest |target − actual| height (m) over the run (the fidelity's max error).
    pub max_dev_target: f64,
    pub mean_err: f64,
    pub min_margin: f64,
    pub max_speed: f64,
    pub max_acc: f64,
    pub max_turn: f64,
    pub collisions: u32,
    pub interventions: u32,
    pub sim_time: f64,
}

/// The base scenario: a file (checked as a scenario, so that its errors name its own file and
/// line) or the inline `[scenario]` table (its errors name this file's lines).
fn resolve_base(
    sf: &SweepFile,
    cx: &SweepCtx,
    dir: &Path,
    overrides: &[Override],
) -> Result<(toml::Table, PathBuf), StressError> {
    match (&sf.base, &sf.scenario) {
        (Some(b), None) => {
            let p = dir.join(b.get_ref());
            let t = userfile::read_text(&p, scenario::MAX_FILE_BYTES).map_err(|e| {
                cx.err(
                    b.span(),
                    "base",
                    format!("cannot read {}: {e}", p.display()),
                )
            })?;
            let base_dir = p.parent().unwrap_or(Path::new(".")).to_path_buf();
            let name = p.display().to_string();
            Scenario::from_str_with(&t, &name, &base_dir, overrides)?;
            let merged = overrides::apply(&t, &name, overrides)?;
            let table: toml::Table = toml::from_str(&merged)
                .map_err(|e| cx.err(b.span(), "base", e.message().to_string()))?;
            Ok((table, base_dir))
        }
        (None, Some(s)) => {
            let text = toml::to_string(s.get_ref()).unwrap_or_default();
            Scenario::from_str_with(&text, cx.file, dir, overrides)
                .map_err(|e| inline_error(cx, e))?;
            let merged =
                overrides::apply(&text, cx.file, overrides).map_err(|e| inline_error(cx, e))?;
            let table: toml::Table = toml::from_str(&merged).unwrap_or_default();
            Ok((table, dir.to_path_buf()))
        }
        (Some(b), Some(_)) => Err(cx.err(
            b.span(),
            "base",
            "give `base` (a scenario file) or an inline [scenario], not both".into(),
        )),
        (None, None) => Err(cx.err(
            0..0,
            "base",
            "expected `base = \"scenario.toml\"` or an inline [scenario] table".into(),
        )),
    }
}

/// An inline scenario's error, moved to the line of this file that holds the key.
fn inline_error(cx: &SweepCtx, e: ScenarioError) -> StressError {
    match e {
        ScenarioError::Invalid { field, message, .. } => {
            let path = format!("scenario.{}", dotted(&field));
            let span = scenario::keys::span_of(cx.text, &path);
            cx.err(span, &format!("scenario.{field}"), message)
        }
        ScenarioError::Syntax { message, .. } => {
            let span = scenario::keys::span_of(cx.text, "scenario");
            cx.err(span, "scenario", message)
        }
        other => other.into(),
    }
}

fn resolve_axis(
    cx: &SweepCtx,
    k: usize,
    a: &AxisSection,
    base: &toml::Table,
) -> Result<Axis, StressError> {
    let field = format!("axes[{k}]");
    let name = a.name.get_ref().clone();
    let at = a.name.span();
    if name.is_empty() || name.contains(['*', '-', ' ', ',']) {
        return Err(cx.err(
            at,
            &format!("{field}.name"),
            format!("`{name}`: expected a name without spaces, commas, * or -"),
        ));
    }
    let values = match (&a.values, a.range, a.steps) {
        (Some(v), None, None) if !v.is_empty() && v.len() <= MAX_AXIS_STEPS => v.clone(),
        (None, Some([lo, hi]), Some(n))
            if (1..=MAX_AXIS_STEPS).contains(&n) && lo.is_finite() && hi.is_finite() =>
        {
            let at = |i: usize| if n == 1 { lo } else { lo + (hi - lo) * i as f64 / (n - 1) as f64 };
            (0..n).map(|i| Value::Float(at(i))).collect()
        }
        _ => {
            return Err(cx.err(at, &field, format!(
                "expected `values = [...]` (1 to {MAX_AXIS_STEPS}), or `range = [lo, hi]` (finite) with `steps = n` (1 to {MAX_AXIS_STEPS})"
            )))
        }
    };
    let keys: Vec<String> = a.key.iter().chain(&a.keys).cloned().collect();
    if keys.len() > MAX_AXIS_KEYS {
        let msg = format!(
            "{} keys: expected at most {MAX_AXIS_KEYS} per axis",
            keys.len()
        );
        return Err(cx.err(at, &format!("{field}.keys"), msg));
    }
    for key in &keys {
        let mut probe = base.clone();
        set_path(&mut probe, key, &values[0])
            .map_err(|m| cx.err(at.clone(), &format!("{field}.key"), m))?;
        for v in &values {
            scenario::keys::check_value(key, v).map_err(|e| {
                let path = scenario::display_path(&e.path);
                cx.err(
                    at.clone(),
                    &format!("{field}.values"),
                    format!("`{path}`: {}", e.message),
                )
            })?;
        }
    }
    Ok(Axis {
        name,
        keys,
        values,
        unit: a.unit.clone(),
    })
}

fn resolve_seeds(
    sf: &SweepFile,
    cx: &SweepCtx,
    base: &toml::Table,
) -> Result<Vec<u64>, StressError> {
    let scenario_seed = base
        .get("seed")
        .and_then(Value::as_integer)
        .unwrap_or(1)
        .max(0) as u64;
    match sf.seeds.as_ref().map(|s| s.get_ref().clone()) {
        None => Ok(vec![scenario_seed]),
        Some(Seeds::Count(n)) if (1..=10_000).contains(&n) => {
            Ok((0..n).map(|k| scenario_seed.wrapping_add(k)).collect())
        }
        Some(Seeds::List(l)) if !l.is_empty() && l.len() <= 10_000 => Ok(l),
        Some(_) => {
            let s = sf.seeds.as_ref().map(|s| s.span()).unwrap_or(0..0);
            Err(cx.err(
                s,
                "seeds",
                "expected a count from 1 to 10000 or a list of 1 to 10000 seeds".into(),
            ))
        }
    }
}

/// The ids of the base scenario's robots, in order.
fn robot_ids(base: &toml::Table) -> Vec<String> {
    base.get("robots")
        .and_then(Value::as_array)
        .map(|rs| {
            rs.iter()
                .map(|r| {
                    r.get("id")
                        .and_then(Value::as_str)
                        .unwrap_or_default()
                        .to_string()
                })
                .collect()
        })
        .unwrap_or_default()
}

/// The manoeuvring robot and its script template, each entry checked against the axes.
fn resolve_manoeuvre(
    sf: &SweepFile,
    cx: &SweepCtx,
    axes: &[Axis],
    ids: &[String],
) -> Result<(usize, Option<Vec<Vec<Value>>>), StressError> {
    let Some(m) = &sf.manoeuvre else {
        return Ok((0, None));
    };
    let at = m.script.span();
    let robot = match &m.robot {
        None => 0,
        Some(id) => ids.iter().position(|x| x == id).ok_or_else(|| {
            cx.err(
                at.clone(),
                "manoeuvre.robot",
                format!("no robot `{id}` in the base scenario (it has {ids:?})"),
            )
        })?,
    };
    let params: Vec<(String, f64)> = axes
        .iter()
        .filter(|a| a.numeric())
        .map(|a| (a.name.clone(), a.number(0)))
        .collect();
    for row in m.script.get_ref() {
        if row.len() != 3 {
            return Err(cx.err(at, "manoeuvre.script", "expected [t, v, ω] triples".into()));
        }
        for v in row {
            script_value(v, &params).map_err(|e| cx.err(at.clone(), "manoeuvre.script", e))?;
        }
    }
    Ok((robot, Some(m.script.get_ref().clone())))
}

/// Resolves a script template entry against the cell's parameters.
fn script_value(v: &Value, params: &[(String, f64)]) -> Result<f64, String> {
    if let Some(x) = value_number(v) {
        return Ok(x);
    }
    let Value::String(s) = v else {
        return Err(format!("expected a number or an axis name, got {v}"));
    };
    let (neg, rest) = match s.strip_prefix('-') {
        Some(r) => (true, r),
        None => (false, s.as_str()),
    };
    let (name, factor) = match rest.split_once('*') {
        Some((n, f)) => (
            n.trim(),
            f.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{s}`: expected name*number"))?,
        ),
        None => (rest.trim(), 1.0),
    };
    let x = params
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, x)| *x)
        .ok_or_else(|| format!("`{name}` is not a numeric axis of this sweep"))?;
    Ok(if neg { -x * factor } else { x * factor })
}

/// Most values one axis may have, and most cells a sweep may have.
pub const MAX_AXIS_STEPS: usize = 100_000;
pub const MAX_CELLS: usize = 100_000;
/// Most scenario keys one axis sets.
pub const MAX_AXIS_KEYS: usize = 32;

/// Errors at `file`'s lines, for a sweep file being read.
struct SweepCtx<'a> {
    file: &'a str,
    text: &'a str,
}

impl SweepCtx<'_> {
    fn err(&self, span: std::ops::Range<usize>, field: &str, message: String) -> StressError {
        StressError::Invalid {
            file: self.file.into(),
            line: line_of(self.text, span.start),
            field: field.into(),
            message,
        }
    }
}

impl Sweep {
    pub fn load(path: &Path) -> Result<Sweep, StressError> {
        Self::load_with(path, &[])
    }

    /// [`Sweep::load`] with `--set` overrides applied to the base scenario, before the axes.
    pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Sweep, StressError> {
        let file = path.display().to_string();
        let text = userfile::read_text(path, scenario::MAX_FILE_BYTES).map_err(|source| {
            StressError::Io {
                file: file.clone(),
                source,
            }
        })?;
        Self::from_str_with(
            &text,
            &file,
            path.parent().unwrap_or(Path::new(".")),
            overrides,
        )
    }

    pub fn from_str(text: &str, file: &str, dir: &Path) -> Result<Sweep, StressError> {
        Self::from_str_with(text, file, dir, &[])
    }

    pub fn from_str_with(
        text: &str,
        file: &str,
        dir: &Path,
        overrides: &[Override],
    ) -> Result<Sweep, StressError> {
        // The scenario parser's error shape (file:line:column, the key path) serves here too.
        let sf: SweepFile = toml::from_str(text).map_err(|e| syntax_error(&e, text, file))?;
        let cx = SweepCtx { file, text };
        let (mut base, base_dir) = resolve_base(&sf, &cx, dir, overrides)?;
        let mut axes = Vec::new();
        for (k, a) in sf.axes.get_ref().iter().enumerate() {
            let axis = resolve_axis(&cx, k, a, &base)?;
            if axes.iter().any(|x: &Axis| x.name == axis.name) {
                let msg = format!("axis `{}` given twice", axis.name);
                return Err(cx.err(a.name.span(), &format!("axes[{k}].name"), msg));
            }
            axes.push(axis);
        }
        if axes.is_empty() {
            return Err(cx.err(sf.axes.span(), "axes", "expected at least one axis".into()));
        }
        let seeds = resolve_seeds(&sf, &cx, &base)?;
        let ncells = axes
            .iter()
            .try_fold(seeds.len(), |n, a| n.checked_mul(a.values.len()))
            .filter(|&n| n <= MAX_CELLS);
        if ncells.is_none() {
            let counts: Vec<String> = axes.iter().map(|a| a.values.len().to_string()).collect();
            let msg = format!(
                "{} values × {} seeds: expected at most {MAX_CELLS} cells",
                counts.join(" × "),
                seeds.len()
            );
            return Err(cx.err(sf.axes.span(), "axes", msg));
        }
        if let Some(d) = &sf.duration {
            let x = *d.get_ref();
            let r = scenario::keys::range_of("duration").map(|r| r.check(x));
            if let Some(Err(msg)) = r {
                return Err(cx.err(d.span(), "duration", msg));
            }
            base.insert("duration".into(), Value::Float(x));
        }
        let ids = robot_ids(&base);
        let (robot, script) = resolve_manoeuvre(&sf, &cx, &axes, &ids)?;
        let find = |n: &Option<String>, field: &str| -> Result<Option<usize>, StressError> {
            match n {
                None => Ok(None),
                Some(n) => axes
                    .iter()
                    .position(|a| &a.name == n)
                    .map(Some)
                    .ok_or_else(|| {
                        cx.err(0..0, field, format!("`{n}` is not an axis of this sweep"))
                    }),
            }
        };
        let px = find(&sf.plot.x, "plot.x")?.unwrap_or(0);
        let py = find(&sf.plot.y, "plot.y")?.or_else(|| (1..axes.len()).find(|&k| k != px));
        Ok(Sweep {
            file: file.into(),
            name: sf.name.clone(),
            description: sf.description.clone(),
            base,
            base_dir,
            axes,
            seeds,
            robot,
            robot_id: ids.get(robot).cloned().unwrap_or_default(),
            script,
            plot: (px, py.filter(|&y| y != px)),
        })
    }

    /// Every cell: axes in order (the first outermost), the seeds innermost.
    pub fn cells(&self) -> Vec<Cell> {
        let mut cells = Vec::new();
        let dims: Vec<usize> = self.axes.iter().map(|a| a.values.len()).collect();
        let total: usize = dims.iter().product();
        for flat in 0..total {
            let mut at = vec![0; dims.len()];
            let mut rest = flat;
            for (k, &d) in dims.iter().enumerate().rev() {
                at[k] = rest % d;
                rest /= d;
            }
            for &seed in &self.seeds {
                cells.push(Cell {
                    index: cells.len(),
                    at: at.clone(),
                    seed,
                });
            }
        }
        cells
    }

    /// The axis values of a cell, as `name=value` joined by spaces.
    pub fn describe(&self, cell: &Cell) -> String {
        self.axes
            .iter()
            .zip(&cell.at)
            .map(|(a, &k)| format!("{}={}", a.name, a.label(k)))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The cell's scenario text (the base with the axis keys and the manoeuvre applied).
    pub fn cell_scenario(&self, cell: &Cell) -> Result<String, String> {
        let mut t = self.base.clone();
        for (a, &k) in self.axes.iter().zip(&cell.at) {
            for key in &a.keys {
                set_path(&mut t, key, &a.values[k])?;
            }
        }
        if let Some(script) = &self.script {
            let params: Vec<(String, f64)> = self
                .axes
                .iter()
                .zip(&cell.at)
                .filter(|(a, _)| a.numeric())
                .map(|(a, &k)| (a.name.clone(), a.number(k)))
                .collect();
            let mut rows: Vec<Vec<f64>> = script
                .iter()
                .map(|row| {
                    row.iter()
                        .map(|v| script_value(v, &params))
                        .collect::<Result<Vec<_>, _>>()
                })
                .collect::<Result<_, _>>()?;
            // Hold the last command to the end, so the cell runs its whole duration (a script
            // that has ended finishes the run once the robot stops).
            let end = t
                .get("duration")
                .and_then(|d| d.as_float().or_else(|| d.as_integer().map(|i| i as f64)));
            if let (Some(end), Some(last)) = (end, rows.last().cloned()) {
                if last[0] < end {
                    rows.push(vec![end, last[1], last[2]]);
                }
            }
            let rows: Vec<Value> = rows
                .into_iter()
                .map(|r| Value::Array(r.into_iter().map(Value::Float).collect()))
                .collect();
            set_path(
                &mut t,
                &format!("robots.{}.script", self.robot),
                &Value::Array(rows),
            )?;
        }
        toml::to_string(&t).map_err(|e| e.to_string())
    }

    /// Runs one cell; with `keep`, returns the judged robot's telemetry too.
    pub fn run_cell(
        &self,
        cell: &Cell,
        keep: bool,
    ) -> Result<(CellResult, Vec<TelemetryRow>), StressError> {
        let cell_err = |source: Box<dyn std::error::Error + Send + Sync>| StressError::Cell {
            cell: cell.index,
            values: self.describe(cell),
            source,
        };
        let text = self.cell_scenario(cell).map_err(|e| cell_err(e.into()))?;
        // The cell's text is generated: its line numbers would mislead, so only the key is named.
        let (scenario, map) =
            Scenario::from_str(&text, &self.file, &self.base_dir).map_err(|e| match e {
                ScenarioError::Invalid { field, message, .. } => {
                    cell_err(format!("`{field}`: {message}").into())
                }
                other => cell_err(other.into()),
            })?;
        let mut res = CellResult {
            cell: cell.clone(),
            survived: false,
            not_holdable: false,
            time_to_drop: None,
            drop_cause: String::new(),
            max_dev_trap: 0.0,
            max_dev_target: 0.0,
            mean_err: 0.0,
            min_margin: f64::NAN,
            max_speed: 0.0,
            max_acc: 0.0,
            max_turn: 0.0,
            collisions: 0,
            interventions: 0,
            sim_time: 0.0,
        };
        // The pinned height as the cell's scenario gives it (`levitation.fixed_height`).
        let pinned = toml::from_str::<toml::Table>(&text).ok().and_then(|t| {
            let h = t.get("levitation")?.get("fixed_height")?;
            h.as_float().or_else(|| h.as_integer().map(|i| i as f64))
        });
        let twin = match Twin::new(scenario, &map) {
            Ok(t) => t,
            Err(TwinError::LevitationSetup { why, .. }) => {
                res.not_holdable = true;
                res.drop_cause = format!("not holdable: {why}");
                res.time_to_drop = Some(0.0);
                return Ok((res, Vec::new()));
            }
            // A generated cell's lines would mislead: its plan error names the robot only.
            Err(TwinError::Plan { robot, source, .. }) => {
                let why = format!("robot `{robot}`: cannot plan its route: {source}");
                return Err(cell_err(why.into()));
            }
            Err(e) => return Err(cell_err(e.into())),
        };
        let out = twin
            .run(cell.seed, RunOptions { telemetry: true }, |_, _| {})
            .map_err(|e| cell_err(e.into()))?;
        let r = &out.summary.robots[self.robot];
        res.sim_time = out.summary.sim_time;
        res.collisions = r.collisions;
        let rows: Vec<TelemetryRow> = out
            .telemetry
            .into_iter()
            .filter(|row| row.robot == r.id)
            .collect();
        for row in &rows {
            res.max_speed = res.max_speed.max(row.v.abs());
            res.max_acc = res.max_acc.max(row.acc.abs());
            res.max_turn = res.max_turn.max(row.w.abs());
        }
        if let Some(l) = &r.levitation {
            res.survived = l.survived;
            res.time_to_drop = l.dropped.as_ref().map(|d| d.t);
            res.drop_cause = l
                .dropped
                .as_ref()
                .map(|d| format!("{:?}", d.cause))
                .unwrap_or_default();
            res.max_dev_trap = l.max_trap_offset;
            res.max_dev_target = l.fidelity.max_error;
            res.mean_err = l.fidelity.mean_error;
            res.min_margin = l.min_margin;
            res.interventions = l.interventions;
        } else {
            res.survived = true;
            res.drop_cause = "levitation off".into();
        }
        // A pinned height whose level cannot be held was run at the nearest holdable level.
        if let (Some(h), Some(l)) = (pinned, &r.levitation) {
            let heights = &l.level_heights;
            let k = crate::levitation::nearest_of(0..heights.len(), heights, h).unwrap_or(0);
            if let (Some(&lh), Some(&lc)) = (l.level_heights.get(k), l.level_commanded.get(k)) {
                if (lh - lc).abs() > 1e-9 {
                    res.not_holdable = true;
                    res.survived = false;
                    res.drop_cause = format!(
                        "not holdable: level {} ({:.0} mm) cannot be held; the twin commanded {:.0} mm",
                        k + 1,
                        lh * 1e3,
                        lc * 1e3
                    );
                }
            }
        }
        Ok((res, if keep { rows } else { Vec::new() }))
    }

    /// Runs every cell in parallel; `on_done` sees each result as its cell finishes.
    pub fn run(
        &self,
        on_done: impl Fn(&CellResult) + Sync,
    ) -> Result<Vec<CellResult>, StressError> {
        self.run_cells(&self.cells(), on_done)
    }

    /// SHA-256 of what decides the results: every cell's scenario, the axes as cells.csv and the
    /// figures show them, the judged robot and the plot. Not the paths: the same sweep checked
    /// out elsewhere is the same sweep.
    pub fn fingerprint(&self) -> Result<String, StressError> {
        let mut parts: Vec<Vec<u8>> = vec![self.name.clone().into_bytes()];
        for a in &self.axes {
            let labels: Vec<String> = (0..a.values.len()).map(|k| a.label(k)).collect();
            parts.push(format!("{}|{}|{}", a.name, a.unit, labels.join(",")).into_bytes());
        }
        parts.push(format!("{}|{:?}|{:?}", self.robot, self.plot, self.seeds).into_bytes());
        for c in self.cells() {
            let text = self.cell_scenario(&c).map_err(|e| StressError::Cell {
                cell: c.index,
                values: self.describe(&c),
                source: e.into(),
            })?;
            parts.push(text.into_bytes());
        }
        Ok(crate::shard::fingerprint(parts.iter().map(Vec::as_slice)))
    }

    /// Runs `cells` in parallel (rayon); results in cell order whatever the thread count;
    /// `on_done` sees each result as its cell finishes.
    pub fn run_cells(
        &self,
        cells: &[Cell],
        on_done: impl Fn(&CellResult) + Sync,
    ) -> Result<Vec<CellResult>, StressError> {
        self.run_cells_traced(cells, on_done).map(|(r, _)| r)
    }

    /// [`Sweep::run_cells`], keeping the telemetry of the worst of `cells` ([`Sweep::worst`])
    /// as its run recorded it.
    pub fn run_cells_traced(
        &self,
        cells: &[Cell],
        on_done: impl Fn(&CellResult) + Sync,
    ) -> Result<(Vec<CellResult>, Option<WorstTrace>), StressError> {
        // Build each distinct trap planner once, before the parallel part, so threads do not
        // race to build the same one (the twin memoises them per process).
        // Distinct ones are built in parallel with each other.
        let mut warmed = std::collections::BTreeSet::new();
        let mut firsts = Vec::new();
        for c in cells {
            let text = self.cell_scenario(c).unwrap_or_default();
            let lev = toml::from_str::<toml::Table>(&text)
                .ok()
                .and_then(|t| t.get("levitation").cloned())
                .map(|l| l.to_string())
                .unwrap_or_default();
            if warmed.insert(lev) {
                firsts.push(text);
            }
        }
        firsts.par_iter().for_each(|text| {
            if let Ok((sc, map)) = Scenario::from_str(text, &self.file, &self.base_dir) {
                let _ = Twin::new(sc, &map);
            }
        });
        // The worst so far: a total order, so the same cell whatever order the cells end in.
        let worst = std::sync::Mutex::new(None::<(CellResult, Vec<TelemetryRow>)>);
        let mut out: Vec<CellResult> = cells
            .par_iter()
            .map(|c| {
                let (r, rows) = self.run_cell(c, true)?;
                on_done(&r);
                if let Ok(mut w) = worst.lock() {
                    let beaten = |(k, _): &(CellResult, _)| worse(&r, k).is_gt();
                    if !r.not_holdable && w.as_ref().is_none_or(beaten) {
                        *w = Some((r.clone(), rows));
                    }
                }
                Ok(r)
            })
            .collect::<Result<_, StressError>>()?;
        out.sort_by_key(|r| r.cell.index);
        let trace = worst.into_inner().ok().flatten();
        let trace = trace.map(|(r, rows)| WorstTrace {
            cell: r.cell.index,
            rows,
        });
        Ok((out, trace))
    }

    /// The worst cell: the earliest drop among simulated cells, else the largest deviation from
    /// the target height.
    pub fn worst<'a>(&self, results: &'a [CellResult]) -> Option<&'a CellResult> {
        results
            .iter()
            .filter(|r| !r.not_holdable)
            .max_by(|a, b| worse(a, b))
    }

    /// Writes the CSV of every cell.
    pub fn write_csv(&self, path: &Path, results: &[CellResult]) -> Result<(), csv::Error> {
        let mut w = csv::Writer::from_path(path)?;
        w.write_record(self.csv_header())?;
        for r in results {
            w.write_record(self.csv_record(r))?;
        }
        w.flush()?;
        Ok(())
    }

    /// cells.csv's columns.
    pub fn csv_header(&self) -> Vec<String> {
        let mut header: Vec<String> = vec!["cell".into()];
        header.extend(self.axes.iter().map(|a| a.name.clone()));
        header.extend(
            [
                "seed",
                "survived",
                "not_holdable",
                "time_to_drop_s",
                "drop_cause",
                "max_dev_trap_mm",
                "max_dev_target_mm",
                "mean_err_mm",
                "min_margin",
                "max_speed",
                "max_acc",
                "max_turn",
                "collisions",
                "interventions",
                "sim_time_s",
            ]
            .map(String::from),
        );
        header
    }

    /// One cell as cells.csv writes it (a quantity that could not be computed is empty).
    pub fn csv_record(&self, r: &CellResult) -> Vec<String> {
        let num = |x: f64| {
            if x.is_finite() {
                crate::cli::run_cmd::num(x, 6)
            } else {
                String::new()
            }
        };
        let mut rec: Vec<String> = vec![r.cell.index.to_string()];
        rec.extend(self.axes.iter().zip(&r.cell.at).map(|(a, &k)| a.label(k)));
        rec.extend([
            r.cell.seed.to_string(),
            r.survived.to_string(),
            r.not_holdable.to_string(),
            r.time_to_drop.map(num).unwrap_or_default(),
            r.drop_cause.clone(),
            num(r.max_dev_trap * 1e3),
            num(r.max_dev_target * 1e3),
            num(r.mean_err * 1e3),
            num(r.min_margin),
            num(r.max_speed),
            num(r.max_acc),
            num(r.max_turn),
            r.collisions.to_string(),
            r.interventions.to_string(),
            num(r.sim_time),
        ]);
        rec
    }

    /// Survived fraction per (x, y) value pair of the plot axes, over seeds and other axes,
    /// with the earliest drop and whether every cell there was not holdable.
    pub fn survival_grid(&self, results: &[CellResult]) -> crate::figure::SurvivalGrid {
        let (px, py) = self.plot;
        let nx = self.axes[px].values.len();
        let ny = py.map_or(1, |y| self.axes[y].values.len());
        let mut held = vec![0usize; nx * ny];
        let mut count = vec![0usize; nx * ny];
        let mut nh = vec![0usize; nx * ny];
        let mut first = vec![f64::INFINITY; nx * ny];
        for r in results {
            let i = r.cell.at[px] + nx * py.map_or(0, |y| r.cell.at[y]);
            count[i] += 1;
            if r.survived {
                held[i] += 1;
            }
            if r.not_holdable {
                nh[i] += 1;
            } else if let Some(t) = r.time_to_drop {
                first[i] = first[i].min(t);
            }
        }
        let label = |a: &Axis| {
            if a.unit.is_empty() {
                a.name.clone()
            } else {
                format!("{} ({})", a.name, a.unit)
            }
        };
        crate::figure::SurvivalGrid {
            title: self.name.clone(),
            x_label: label(&self.axes[px]),
            y_label: py.map_or(String::new(), |y| label(&self.axes[y])),
            x_ticks: (0..nx).map(|k| self.axes[px].label(k)).collect(),
            y_ticks: py.map_or(vec![String::new()], |y| {
                (0..ny).map(|k| self.axes[y].label(k)).collect()
            }),
            cells: (0..nx * ny)
                .map(|i| crate::figure::GridCell {
                    survived: if count[i] > 0 {
                        held[i] as f64 / count[i] as f64
                    } else {
                        f64::NAN
                    },
                    runs: count[i],
                    not_holdable: count[i] > 0 && nh[i] == count[i],
                    first_drop: first[i].is_finite().then_some(first[i]),
                })
                .collect(),
        }
    }

    /// The safe envelope in one line: along the map's x axis, for each y value, the largest x
    /// up to which every cell (all seeds, all other axes) kept its bead.
    pub fn envelope(&self, results: &[CellResult]) -> String {
        let g = self.survival_grid(results);
        let (px, py) = self.plot;
        let ax = &self.axes[px];
        let nx = g.x_ticks.len();
        let unit = |a: &Axis| {
            if a.unit.is_empty() {
                String::new()
            } else {
                format!(" {}", a.unit)
            }
        };
        let mut parts: Vec<(String, String, String)> = Vec::new();
        for (yk, y) in g.y_ticks.iter().enumerate() {
            let row = &g.cells[yk * nx..(yk + 1) * nx];
            let status = |c: &crate::figure::GridCell| {
                if c.not_holdable {
                    "not holdable"
                } else if c.survived >= 1.0 {
                    "holds"
                } else {
                    "drops"
                }
            };
            let text = if row.iter().all(|c| status(c) == status(&row[0])) {
                format!("{} for every {} tried", status(&row[0]), ax.name)
            } else {
                // Runs of equal status along x: "holds at x=a–b, drops at c–d".
                let mut runs: Vec<(usize, usize, &str)> = Vec::new();
                for (k, c) in row.iter().enumerate() {
                    match runs.last_mut() {
                        Some((_, last, st)) if *st == status(c) => *last = k,
                        _ => runs.push((k, k, status(c))),
                    }
                }
                runs.iter()
                    .map(|&(a0, a1, st)| {
                        let span = if a0 == a1 {
                            ax.label(a0)
                        } else {
                            format!("{}–{}", ax.label(a0), ax.label(a1))
                        };
                        format!("{st} at {}={span}{}", ax.name, unit(ax))
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            // Consecutive rows with the same verdict are told once: "at y=a–b: …".
            match parts.last_mut() {
                Some((_, last, t)) if *t == text => *last = y.clone(),
                _ => parts.push((y.clone(), y.clone(), text)),
            }
        }
        let parts: Vec<String> = parts
            .into_iter()
            .map(|(first, last, text)| match py {
                None => text,
                Some(p) => {
                    let a = &self.axes[p];
                    let span = if first == last {
                        first
                    } else {
                        format!("{first}–{last}")
                    };
                    format!("at {}={span}{}: {text}", a.name, unit(a))
                }
            })
            .collect();
        let n = results.len();
        let held = results.iter().filter(|r| r.survived).count();
        format!(
            "safe envelope ({held}/{n} cells held): {}",
            parts.join("; ")
        )
    }
}

/// The judged robot's telemetry in the worst cell, as the cell's run recorded it.
#[derive(Debug, Clone)]
pub struct WorstTrace {
    pub cell: usize,
    pub rows: Vec<TelemetryRow>,
}

/// Whether simulated cell `a` is worse than `b` (`Greater`): a drop is worse than none, an
/// earlier drop worse than a later one, a larger deviation from the target height worse than a
/// smaller; of two alike the lower index. A total order: no two cells share an index.
fn worse(a: &CellResult, b: &CellResult) -> std::cmp::Ordering {
    let drop = |r: &CellResult| r.time_to_drop.unwrap_or(f64::INFINITY);
    let by = match (a.survived, b.survived) {
        (false, true) => std::cmp::Ordering::Greater,
        (true, false) => std::cmp::Ordering::Less,
        (false, false) => drop(b).total_cmp(&drop(a)),
        (true, true) => a.max_dev_target.total_cmp(&b.max_dev_target),
    };
    by.then(b.cell.index.cmp(&a.cell.index))
}
