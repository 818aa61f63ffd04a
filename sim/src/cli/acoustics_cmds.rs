//! `acoustobots field`, `acoustobots trap`, `acoustobots solve`: the acoustics crate on the
//! command line. Every constant can be set by a flag or a board/medium file; `--json` prints
//! machine-readable output (documented in acoustics/README.md).

use acoustics::frame::{dequantise, quantise, to_hex, wire_frame, QuantiseOptions};
use acoustics::{
    Acoustic, Activation, AmplitudeMode, ArrayField, Board, Gorkov, GsPat, GsPatOptions, Particle,
    Signature, TrapModel,
};
use anyhow::{bail, Context, Result};
use clap::Args;
use serde_json::{json, Value};
use std::path::PathBuf;

use super::{key_range, number_in};

/// Board, medium, transducer and bead: shared by the three commands.
#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// Board preset (acoustobots-8x8, openmpd-16x16, openmpd-pair) or a board JSON file
    #[arg(long, default_value = "acoustobots-8x8")]
    pub board: String,
    /// Replace the board by a centred N×N grid, N from 1 to 32 (same levels and link) …
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=32))]
    pub grid: Option<u16>,
    /// … at this pitch, m (default 0.0105; 0.001 to 0.1)
    #[arg(long, value_parser = number_in(0.001, 0.1, "m"))]
    pub pitch: Option<f64>,
    /// Medium/transducer JSON file: {"medium":{"sound_speed","density","viscosity"},"transducer":{"frequency","p_ref","piston_radius"}}
    #[arg(long)]
    pub medium: Option<PathBuf>,
    /// Frequency, Hz [default 40000]
    #[arg(long)]
    pub frequency: Option<f64>,
    /// P_ref, peak Pa at 1 m on axis for full drive [default 8.02]
    #[arg(long)]
    pub p_ref: Option<f64>,
    /// Effective piston radius, m [default 0.0045]
    #[arg(long)]
    pub piston_radius: Option<f64>,
    /// Speed of sound in air c0, m/s [default 343]
    #[arg(long)]
    pub c0: Option<f64>,
    /// Air density ρ0, kg/m³ [default 1.2]
    #[arg(long)]
    pub rho0: Option<f64>,
    /// Bead preset: eps-0.5mm, eps-0.75mm, eps-1mm, eps-1.25mm, eps-1.5mm
    #[arg(long, default_value = "eps-1mm")]
    pub bead: String,
    /// Bead radius, m (overrides the preset; 1e-5 to 2.5e-3)
    #[arg(long, value_parser = key_range("levitation.bead_radius"))]
    pub bead_radius: Option<f64>,
    /// Bead density, kg/m³ [EPS 29.36]
    #[arg(long, value_parser = key_range("levitation.bead_density"))]
    pub bead_density: Option<f64>,
    /// Speed of sound in the bead, m/s [EPS 1052]
    #[arg(long, value_parser = key_range("levitation.bead_sound_speed"))]
    pub bead_sound_speed: Option<f64>,
    /// Print JSON
    #[arg(long)]
    pub json: bool,
}

impl ModelArgs {
    fn board(&self) -> Result<Board> {
        let mut b = if self.board.ends_with(".json") || std::path::Path::new(&self.board).exists() {
            Board::load(std::path::Path::new(&self.board))?
        } else {
            Board::preset(&self.board)?
        };
        if self.grid.is_some() || self.pitch.is_some() {
            let n = self
                .grid
                .map_or(((b.len() as f64).sqrt()) as usize, usize::from);
            let g = Board::grid(&format!("{n}x{n}"), n, n, self.pitch.unwrap_or(0.0105))?;
            b.transducers = g.transducers;
            b.name = format!("{}-{}x{}", b.name, n, n);
        }
        Ok(b)
    }
    fn acoustic(&self) -> Result<Acoustic> {
        let mut m = match &self.medium {
            Some(p) => {
                let s = userfile::read_text(p, scenario::MAX_FILE_BYTES)
                    .with_context(|| format!("reading {}", p.display()))?;
                serde_json::from_str::<Acoustic>(&s)
                    .with_context(|| format!("parsing {}", p.display()))?
            }
            None => Acoustic::default(),
        };
        if let Some(v) = self.frequency {
            m.transducer.frequency = v;
        }
        if let Some(v) = self.p_ref {
            m.transducer.p_ref = v;
        }
        if let Some(v) = self.piston_radius {
            m.transducer.piston_radius = v;
        }
        if let Some(v) = self.c0 {
            m.medium.sound_speed = v;
        }
        if let Some(v) = self.rho0 {
            m.medium.density = v;
        }
        m.validate()?;
        Ok(m)
    }
    fn particle(&self) -> Result<Particle> {
        let mut p = Particle::preset(&self.bead)?;
        if let Some(v) = self.bead_radius {
            p.radius = v;
        }
        if let Some(v) = self.bead_density {
            p.density = v;
        }
        if let Some(v) = self.bead_sound_speed {
            p.sound_speed = v;
        }
        p.validate()?;
        Ok(p)
    }
}

/// Farthest a field point may be from the board (m): the floor is 4 m × 3 m.
const MAX_POINT_M: f64 = 10.0;

/// Most points one command evaluates or solves for.
const MAX_POINTS: usize = 1024;

fn parse_points(points: &[String]) -> Result<Vec<[f64; 3]>> {
    if points.len() > MAX_POINTS {
        bail!("{} points: expected at most {MAX_POINTS}", points.len());
    }
    points.iter().map(|s| parse_point(s)).collect()
}

fn parse_point(s: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("point `{s}`: expected x,y,z in metres"))?;
    if v.len() != 3 || !v.iter().all(|x| x.is_finite() && x.abs() <= MAX_POINT_M) {
        bail!("point `{s}`: expected three numbers x,y,z within ±{MAX_POINT_M} m of the board");
    }
    Ok([v[0], v[1], v[2]])
}

fn model_json(board: &Board, m: &Acoustic, p: Option<&Particle>) -> Value {
    json!({
        "board": {"name": board.name, "phase_levels": board.phase_levels,
                  "amplitude_levels": board.amplitude_levels,
                  "transducers": board.transducers},
        "acoustic": m,
        "wavenumber": m.wavenumber(),
        "bead": p.map(|p| json!({"radius": p.radius, "density": p.density,
                                  "sound_speed": p.sound_speed, "mass": p.mass()})),
    })
}

fn c(z: acoustics::C64) -> Value {
    json!([z.re, z.im])
}

/// `acoustobots field`
#[derive(Args, Debug, Clone)]
pub struct FieldArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Focus x,y,z (m, array frame)
    #[arg(long, default_value = "0,0,0.02", allow_hyphen_values = true)]
    pub focus: String,
    /// Levitation signature: twin[:angle_deg], vortex[:charge], none
    #[arg(long, default_value = "twin")]
    pub signature: String,
    /// Emit the continuous phases instead of the board's quantised ones
    #[arg(long)]
    pub no_quantise: bool,
    /// Evaluation point x,y,z (m); repeat for several [default: the focus]
    #[arg(long = "point", allow_hyphen_values = true)]
    pub points: Vec<String>,
}

/// Prints pressure, potential and force at the points.
pub fn run_field(a: &FieldArgs) -> Result<()> {
    let board = a.model.board()?;
    let m = a.model.acoustic()?;
    let bead = a.model.particle()?;
    let focus = parse_point(&a.focus)?;
    let sig = Signature::parse(&a.signature)?;
    let mut tm = TrapModel::new(board.clone(), m, bead, sig)?;
    tm.quantise = !a.no_quantise;
    let trap = tm.trap(focus)?;
    let g = Gorkov::new(&bead, &m)?;
    let pts: Vec<[f64; 3]> = if a.points.is_empty() {
        vec![focus]
    } else {
        parse_points(&a.points)?
    };
    let d = trap.field.derivs_batch(&pts)?;
    let rows: Vec<Value> = pts
        .iter()
        .zip(&d)
        .map(|(p, d)| {
            json!({"point": p, "pressure": c(d.p), "abs_pressure": d.p.norm(),
                   "gradient": d.grad.iter().map(|z| c(*z)).collect::<Vec<_>>(),
                   "potential": g.potential(d), "force": g.force(d)})
        })
        .collect();
    if a.model.json {
        let mut out = model_json(&board, &m, Some(&bead));
        out["focus"] = json!(focus);
        out["signature"] = json!(sig);
        out["activations"] = json!(trap.activations);
        out["gorkov"] = json!({"k1": g.k1, "k2": g.k2});
        out["points"] = json!(rows);
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "board {} ({} transducers), focus {:?} m, signature {:?}",
            board.name,
            board.len(),
            focus,
            sig
        );
        println!(
            "{:>28} {:>12} {:>14} {:>36}",
            "point (m)", "|p| (Pa)", "U (J)", "F (N)"
        );
        for (p, d) in pts.iter().zip(&d) {
            let f = g.force(d);
            println!(
                "{:>28} {:>12.2} {:>14.4e} {:>36}",
                format!("({:.4},{:.4},{:.4})", p[0], p[1], p[2]),
                d.p.norm(),
                g.potential(d),
                format!("({:.3e},{:.3e},{:.3e})", f[0], f[1], f[2])
            );
        }
    }
    Ok(())
}

/// `acoustobots trap`
#[derive(Args, Debug, Clone)]
pub struct TrapArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Commanded bead height h*, m (0.005 to 0.2)
    #[arg(long, allow_negative_numbers = true, value_parser = key_range("levitation.fixed_height"))]
    pub height: Option<f64>,
    /// The whole 1–10 cm table (1 cm steps), with the holdable range
    #[arg(long)]
    pub table: bool,
    /// Which boards, drives, beads and signatures reach 10 cm: the holdable range of each of a
    /// grid of them (AcoustoBots 8×8 and OpenMPD 16×16 at P_ref 8.02, 12, 16 Pa·m, twin and
    /// vortex; two facing 16×16, plain focus and twin; EPS of 15 and 29.36 kg/m³), in parallel,
    /// as a Markdown table
    #[arg(long)]
    pub reach: bool,
    /// Levitation signature: twin[:angle_deg], vortex[:charge], none
    #[arg(long, default_value = "twin")]
    pub signature: String,
}

/// Prints the planner's answer for one height or the table.
/// The margin of a height: the smallest acceleration the trap holds along any axis (m/s²;
/// up, down and both lateral), None where it holds nothing.
fn hold_margin(r: &acoustics::HeightReport) -> Option<f64> {
    let l = r.accel_lateral?;
    Some(r.accel_up?.min(r.accel_down?).min(l[0]).min(l[1])).filter(|_| r.holdable)
}

/// One row of `trap --reach`: a board, drive, bead and signature, and what it holds.
fn reach_row(board: &str, p_ref: f64, density: f64, sig: &str) -> Result<String> {
    let b = Board::preset(board)?;
    let mut m = Acoustic::default();
    m.transducer.p_ref = p_ref;
    let mut bead = acoustics::Particle::eps(1e-3);
    bead.density = density;
    let mut tm = TrapModel::new(b, m, bead, Signature::parse(sig)?)?;
    let range = tm.holdable_range()?;
    let (span, top) = match &range {
        Some(r) => (
            format!(
                "{:.1}–{:.1} mm",
                r.lowest.height * 1e3,
                r.highest.height * 1e3
            ),
            r.highest.height,
        ),
        None => ("nothing".into(), 0.0),
    };
    let at_10 = if top >= 0.10 {
        let rep = tm.report(0.10)?;
        hold_margin(&rep).map_or("no margin".into(), |m| format!("yes, {m:.1} m/s²"))
    } else {
        "no".into()
    };
    let margin_top = range
        .as_ref()
        .and_then(|r| hold_margin(&r.highest))
        .map_or("—".into(), |m| format!("{m:.1}"));
    Ok(format!(
        "| {board} | {p_ref} | {density} | {sig} | {span} | {margin_top} | {at_10} |"
    ))
}

/// `trap --reach`: the grid of boards, drives, densities and signatures.
fn run_reach() -> Result<()> {
    use rayon::prelude::*;
    let mut grid = Vec::new();
    for board in ["acoustobots-8x8", "openmpd-16x16"] {
        for p_ref in [8.02, 12.0, 16.0] {
            for density in [15.0, 29.36] {
                for sig in ["twin", "vortex"] {
                    grid.push((board, p_ref, density, sig));
                }
            }
        }
    }
    // Two 16×16 facing each other 0.239 m apart: a standing wave needs no signature.
    for density in [15.0, 29.36] {
        for sig in ["none", "twin"] {
            grid.push(("openmpd-pair", 8.02, density, sig));
        }
    }
    let rows = grid
        .par_iter()
        .map(|&(b, p, d, s)| reach_row(b, p, d, s))
        .collect::<Result<Vec<_>>>()?;
    println!("1 mm EPS bead (radius does not change the hold accelerations: force, weight and stiffness all scale with r³)");
    println!("| board | P_ref (Pa·m) | bead density (kg/m³) | signature | holdable on the axis | margin at the top (m/s²) | 10 cm held, margin |");
    println!("|---|---|---|---|---|---|---|");
    rows.iter().for_each(|r| println!("{r}"));
    Ok(())
}

pub fn run_trap(a: &TrapArgs) -> Result<()> {
    if a.reach {
        return run_reach();
    }
    let board = a.model.board()?;
    let m = a.model.acoustic()?;
    let bead = a.model.particle()?;
    let sig = Signature::parse(&a.signature)?;
    let mut tm = TrapModel::new(board.clone(), m, bead, sig)?;
    let heights = match (a.height, a.table) {
        (Some(h), false) => vec![h],
        (None, true) => acoustics::trap::standard_heights(),
        _ => bail!("give exactly one of --height H or --table"),
    };
    let reports = tm.table(&heights)?;
    let range = if a.table { tm.holdable_range()? } else { None };
    if a.model.json {
        let mut out = model_json(&board, &m, Some(&bead));
        out["signature"] = json!(sig);
        out["weight"] = json!(bead.mass() * acoustics::trap::G0);
        if let [r] = reports.as_slice() {
            out["report"] = json!(r);
            if let Some(zf) = r.focus_z {
                let cc = board.centre();
                out["activations"] = json!(tm.activations([cc[0], cc[1], zf])?);
            }
        } else {
            out["table"] = json!(reports);
            out["margin"] = json!(reports.iter().map(hold_margin).collect::<Vec<_>>());
            out["range"] = json!(range);
        }
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "board {}, bead r = {} mm, P_ref = {} Pa·m, signature {:?}",
            board.name,
            bead.radius * 1e3,
            m.transducer.p_ref,
            sig
        );
        match &range {
            Some(r) => println!(
                "holdable on the axis: {:.1}–{:.1} mm (focus {:.1} mm for the lowest, {:.1} mm for the highest)",
                r.lowest.height * 1e3,
                r.highest.height * 1e3,
                r.lowest.focus_z.unwrap_or(f64::NAN) * 1e3,
                r.highest.focus_z.unwrap_or(f64::NAN) * 1e3,
            ),
            None if a.table => println!("holdable on the axis: nothing"),
            None => {}
        }
        println!(
            "{:>6} {:>5} {:>8} {:>8} {:>7} {:>24} {:>8} {:>8} {:>16} {:>8}",
            "h(mm)",
            "hold",
            "focus",
            "eq(mm)",
            "sag",
            "k x,y,z (N/m)",
            "a_up",
            "a_down",
            "a_lat x,y (m/s²)",
            "margin"
        );
        for r in &reports {
            if r.holdable || r.focus_z.is_some() {
                let k = r.stiffness.unwrap_or_default();
                let l = r.accel_lateral.unwrap_or_default();
                println!(
                    "{:>6.1} {:>5} {:>8.2} {:>8.3} {:>7.2} {:>24} {:>8.1} {:>8.1} {:>16} {:>8}",
                    r.height * 1e3,
                    if r.holdable { "yes" } else { "NO" },
                    r.focus_z.unwrap_or(f64::NAN) * 1e3,
                    r.equilibrium_z.unwrap_or(f64::NAN) * 1e3,
                    r.sag.unwrap_or(f64::NAN) * 1e3,
                    format!("{:.2e},{:.2e},{:.2e}", k[0], k[1], k[2]),
                    r.accel_up.unwrap_or(f64::NAN),
                    r.accel_down.unwrap_or(f64::NAN),
                    format!("{:.0},{:.0}", l[0], l[1]),
                    hold_margin(r).map_or("—".into(), |m| format!("{m:.1}")),
                );
            }
            if let Some(why) = &r.reason {
                println!("{:>6.1}  NO   {}", r.height * 1e3, why);
            }
        }
    }
    Ok(())
}

/// `acoustobots solve`
#[derive(Args, Debug, Clone)]
pub struct SolveArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Target point x,y,z (m); repeat for several (at most 1024)
    #[arg(
        long = "point",
        required = true,
        allow_hyphen_values = true,
        num_args = 1
    )]
    pub points: Vec<String>,
    /// Target |p| in Pa (0 to 100000): one for all points, or one per point
    #[arg(long = "amplitude", default_value = "1000", value_parser = number_in(0.0, 1e5, "Pa"))]
    pub amplitudes: Vec<f64>,
    /// GS-PAT iterations (1 to 10000)
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u16).range(1..=10_000))]
    pub iterations: u16,
    /// phase-only or amplitude
    #[arg(long, default_value = "phase-only")]
    pub mode: String,
    /// Weighted-GS extension (amplitudes converge on the targets)
    #[arg(long)]
    pub weighted: bool,
    /// Signature added after solving (none, twin[:deg], vortex[:charge])
    #[arg(long, default_value = "none")]
    pub signature: String,
    /// Solve in f32 with SIMD (the instruction set chosen at run time; the published
    /// algorithm, not --weighted): 3–9× faster, drives within 3e-3 of the f64 solution
    #[arg(long, conflicts_with = "weighted")]
    pub f32: bool,
}

/// Solves GS-PAT and prints phases, amplitudes, achieved |p| and the board frame.
pub fn run_solve(a: &SolveArgs) -> Result<()> {
    let board = a.model.board()?;
    let m = a.model.acoustic()?;
    let pts = parse_points(&a.points)?;
    let targets: Vec<f64> = match a.amplitudes.len() {
        1 => vec![a.amplitudes[0]; pts.len()],
        n if n == pts.len() => a.amplitudes.clone(),
        n => bail!(
            "{n} amplitudes for {} points: give one, or one per point",
            pts.len()
        ),
    };
    let mode = match a.mode.as_str() {
        "phase-only" => AmplitudeMode::PhaseOnly,
        "amplitude" => AmplitudeMode::Amplitude,
        o => bail!("--mode `{o}`: expected phase-only or amplitude"),
    };
    let opts = GsPatOptions {
        iterations: usize::from(a.iterations),
        mode,
        weighted: a.weighted,
    };
    let mut acts = if a.f32 {
        acoustics::GsPatF32::new(&board, &m)?.solve(&pts, &targets, &opts)?
    } else {
        GsPat::new(&board, &m)?.solve(&pts, &targets, &opts)?
    };
    let sig = Signature::parse(&a.signature)?;
    if sig != Signature::None {
        let c0 = pts[0];
        for (x, p) in acts.iter_mut().zip(sig.phases(&board, [c0[0], c0[1]])) {
            x.phase += p;
        }
    }
    let q = quantise(&board, &acts, QuantiseOptions::default())?;
    let emitted: Vec<Activation> = dequantise(&board, &q, QuantiseOptions::default())?;
    let f_ideal = ArrayField::new(&board, &m, &acts)?;
    let f_q = ArrayField::new(&board, &m, &emitted)?;
    let achieved: Vec<f64> = pts.iter().map(|p| f_ideal.pressure(*p).norm()).collect();
    let achieved_q: Vec<f64> = pts.iter().map(|p| f_q.pressure(*p).norm()).collect();
    let frame = wire_frame(&board, &q).ok().map(|f| to_hex(&f));
    if a.model.json {
        let mut out = model_json(&board, &m, None);
        out["points"] = json!(pts);
        out["targets"] = json!(targets);
        out["options"] = json!(opts);
        out["signature"] = json!(sig);
        out["activations"] = json!(acts);
        out["achieved_abs_pressure"] = json!(achieved);
        out["quantised"] = json!(q);
        out["emitted_activations"] = json!(emitted);
        out["achieved_abs_pressure_quantised"] = json!(achieved_q);
        out["frame_hex"] = json!(frame);
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "GS-PAT on {} ({} transducers), {} points, {:?}",
            board.name,
            board.len(),
            pts.len(),
            opts
        );
        for (i, p) in pts.iter().enumerate() {
            println!(
                "  point {i} ({:.4},{:.4},{:.4}) m: target {:.1} Pa, |p| {:.1} Pa ({:.1} Pa quantised)",
                p[0], p[1], p[2], targets[i], achieved[i], achieved_q[i]
            );
        }
        println!(
            "phases (rad): {}",
            acts.iter()
                .map(|a| format!("{:.3}", a.phase))
                .collect::<Vec<_>>()
                .join(" ")
        );
        println!(
            "amplitudes:   {}",
            acts.iter()
                .map(|a| format!("{:.3}", a.amplitude))
                .collect::<Vec<_>>()
                .join(" ")
        );
        match frame {
            Some(h) => println!("frame ({} bytes): {h}", h.len() / 2),
            None => println!("frame: board has no wire format"),
        }
    }
    Ok(())
}
