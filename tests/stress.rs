//! `acoustobots stress` end to end: a tiny sweep (2 × 2 cells, 1 s each) gives a CSV with one row
//! per cell, PNGs that decode, and the same CSV on one thread and on two; the worst cell's trace
//! kept from its run is what a second run of it gives; `acoustobots run --out` writes run.png.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_acoustobots"))
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("acoustobots-stress-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Decodes a PNG fully; returns its size.
fn decode(path: &Path) -> (u32, u32) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    (info.width, info.height)
}

const TINY: &str = r#"
name = "tiny"
base = "BASE"
duration = 1.0
[[axes]]
name = "turn_rate"
unit = "rad/s"
values = [0.0, 2.84]
[[axes]]
name = "height"
key = "levitation.fixed_height"
values = [0.02, 0.06]
[manoeuvre]
script = [[0.0, 0.22, 0.0], [0.3, 0.22, "turn_rate"]]
"#;

fn run_tiny(dir: &Path, threads: &str) -> String {
    let sweep = dir.join("tiny.toml");
    let base = root().join("scenarios/stress/base.toml");
    std::fs::write(&sweep, TINY.replace("BASE", &base.display().to_string())).unwrap();
    let out = dir.join(format!("out-{threads}"));
    let o = bin()
        .arg("stress")
        .arg(&sweep)
        .arg("--out")
        .arg(&out)
        .arg("-q")
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("safe envelope"), "{stdout}");
    for png in ["survival.png", "worst.png"] {
        let (w, h) = decode(&out.join(png));
        assert!(w >= 300 && h >= 200, "{png}: {w}×{h}");
    }
    std::fs::read_to_string(out.join("cells.csv")).unwrap()
}

#[test]
fn tiny_sweep_csv_pngs_and_thread_independence() {
    let dir = tmp("tiny");
    let one = run_tiny(&dir, "1");
    let mut rd = csv::Reader::from_reader(one.as_bytes());
    let header = rd.headers().unwrap().clone();
    for col in [
        "cell",
        "turn_rate",
        "height",
        "seed",
        "survived",
        "time_to_drop_s",
        "drop_cause",
        "max_dev_trap_mm",
        "max_dev_target_mm",
    ] {
        assert!(
            header.iter().any(|h| h == col),
            "no column {col}: {header:?}"
        );
    }
    let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 4);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    // Cells in order: the first axis outermost.
    let cells: Vec<(String, String)> = rows
        .iter()
        .map(|r| {
            (
                r[col("turn_rate")].to_string(),
                r[col("height")].to_string(),
            )
        })
        .collect();
    assert_eq!(
        cells,
        [
            ("0", "0.02"),
            ("0", "0.06"),
            ("2.84", "0.02"),
            ("2.84", "0.06")
        ]
        .map(|(a, b)| (a.to_string(), b.to_string()))
    );
    for r in &rows {
        let h = &r[col("height")];
        // 2 cm holds through a full-speed turn; 6 cm cannot be held by the 8×8 board at all.
        assert_eq!(
            &r[col("survived")],
            if h == "0.02" { "true" } else { "false" },
            "{r:?}"
        );
        assert_eq!(
            &r[col("not_holdable")],
            if h == "0.02" { "false" } else { "true" },
            "{r:?}"
        );
        let dev: f64 = r[col("max_dev_trap_mm")].parse().unwrap();
        assert!(dev.is_finite() && dev < 5.0, "{r:?}");
    }
    let two = run_tiny(&dir, "2");
    assert_eq!(one, two, "the CSV depends on the thread count");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The sweep keeps the worst cell's telemetry from that cell's own run, so worst.png needs no
/// second run of it: the same rows as running the cell again, on one thread and on two.
#[test]
fn the_kept_worst_trace_is_that_cells_own_telemetry() {
    let dir = tmp("kept");
    let file = dir.join("tiny.toml");
    let base = root().join("scenarios/stress/base.toml");
    std::fs::write(&file, TINY.replace("BASE", &base.display().to_string())).unwrap();
    let sweep = sim::stress::Sweep::load(&file).unwrap();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (results, trace) = pool
            .install(|| sweep.run_cells_traced(&sweep.cells(), |_| {}))
            .unwrap();
        let worst = sweep.worst(&results).expect("a simulated cell");
        let trace = trace.expect("the worst cell's trace is kept");
        assert_eq!(trace.cell, worst.cell.index);
        let (_, again) = sweep.run_cell(&worst.cell, true).unwrap();
        assert!(!again.is_empty());
        // Debug strings: exact digits, and a NaN equals itself.
        assert_eq!(format!("{:?}", trace.rows), format!("{again:?}"));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_writes_a_figure_that_decodes() {
    let dir = tmp("run");
    let o = bin()
        .arg("run")
        .arg(root().join("scenarios/stress/base.toml"))
        .arg("--out")
        .arg(&dir)
        .arg("-q")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (w, h) = decode(&dir.join("run.png"));
    assert!(w > 600 && h >= 1000, "{w}×{h}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_sweep_files_name_file_line_and_field() {
    let dir = tmp("bad");
    let base = root()
        .join("scenarios/stress/base.toml")
        .display()
        .to_string();
    for (text, want) in [
        (format!("name = \"x\"\nbase = \"{base}\"\nbogus = 1\n[[axes]]\nname = \"a\"\nvalues = [1]\n"), ":3:"),
        (format!("name = \"x\"\nbase = \"{base}\"\n[[axes]]\nname = \"a\"\nkey = \"levitation.fixed_height\"\n"), "axes[0]"),
        (format!("name = \"x\"\nbase = \"{base}\"\n[[axes]]\nname = \"a\"\nvalues = [1]\n[manoeuvre]\nscript = [[0, \"nope\", 0]]\n"), "manoeuvre.script"),
    ] {
        let f = dir.join("bad.toml");
        std::fs::write(&f, &text).unwrap();
        let o = bin().arg("stress").arg(&f).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{text}");
        assert!(err.contains("bad.toml") && err.contains(want), "{want}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
