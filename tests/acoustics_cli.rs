//! End-to-end tests of `acoustobots field`, `trap` and `solve` through the binary.
use serde_json::Value;
use std::process::Command;

fn run(args: &[&str]) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .args(args)
        .output()
        .expect("runs");
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

fn json(args: &[&str]) -> Value {
    let (ok, out, err) = run(args);
    assert!(ok, "{args:?} failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("{args:?}: bad JSON {e}: {out}"))
}

#[test]
fn field_json_has_positions_activations_and_a_field_other_tools_can_recompute() {
    let v = json(&[
        "field",
        "--json",
        "--focus",
        "0,0,0.02",
        "--point",
        "0,0,0.018",
        "--point",
        "0.002,0,0.02",
    ]);
    let tr = v["board"]["transducers"].as_array().unwrap();
    let acts = v["activations"].as_array().unwrap();
    assert_eq!(tr.len(), 64);
    assert_eq!(acts.len(), 64);
    // Recompute p at the first point from the JSON alone: Σ P_ref A D/d e^{i(kd+φ)}.
    let k = v["wavenumber"].as_f64().unwrap();
    let pref = v["acoustic"]["transducer"]["p_ref"].as_f64().unwrap();
    let a = v["acoustic"]["transducer"]["piston_radius"]
        .as_f64()
        .unwrap();
    let pt = [0.002, 0.0, 0.02];
    let (mut re, mut im) = (0.0, 0.0);
    for (t, act) in tr.iter().zip(acts) {
        let pos: Vec<f64> = t["position"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let r = [pt[0] - pos[0], pt[1] - pos[1], pt[2] - pos[2]];
        let d = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        let x = k * a * (1.0 - (r[2] / d).powi(2)).sqrt();
        // 2 J1(x)/x by its series
        let (mut s, mut term) = (0.0, 1.0);
        for m in 0..30 {
            s += term;
            term *= -(x * x / 4.0) / ((m + 1) as f64 * (m + 2) as f64);
        }
        let amp = pref * act["amplitude"].as_f64().unwrap() * s / d;
        let ph = k * d + act["phase"].as_f64().unwrap();
        re += amp * ph.cos();
        im += amp * ph.sin();
    }
    let p = &v["points"][1]["pressure"];
    let (pr, pi) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
    let err = ((pr - re).powi(2) + (pi - im).powi(2)).sqrt() / (re * re + im * im).sqrt();
    assert!(err < 1e-9, "recomputed {re},{im} vs {pr},{pi}");
    // On the twin-trap axis below the focus the lateral force vanishes and the axial one pushes up.
    let f = &v["points"][0]["force"];
    assert!(f[2].as_f64().unwrap() > 0.0);
    assert!(f[0].as_f64().unwrap().abs() < 1e-6 * f[2].as_f64().unwrap());
}

#[test]
fn trap_height_and_table() {
    let v = json(&["trap", "--json", "--height", "0.02"]);
    let r = &v["report"];
    assert_eq!(r["holdable"], Value::Bool(true), "{r}");
    assert!((r["equilibrium_z"].as_f64().unwrap() - 0.02).abs() < 1e-4);
    assert!(r["focus_z"].as_f64().unwrap() > 0.02);
    assert_eq!(v["activations"].as_array().unwrap().len(), 64);
    let t = json(&["trap", "--json", "--table"]);
    let rows = t["table"].as_array().unwrap();
    assert_eq!(rows.len(), 10);
    for row in rows {
        assert_eq!(row["holdable"].as_bool().unwrap(), row["reason"].is_null());
    }
    // Constants change the answer: a weaker transducer holds less.
    let weak = json(&["trap", "--json", "--table", "--p-ref", "3.4"]);
    let n = |v: &Value| {
        v["table"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["holdable"].as_bool().unwrap())
            .count()
    };
    assert!(n(&weak) < n(&t), "{} vs {}", n(&weak), n(&t));
    let (ok, out, _) = run(&["trap", "--table"]);
    assert!(ok && out.contains("h(mm)"));
    assert!(out.contains("holdable on the axis: 4.0–49.8 mm"), "{out}");
    // The 10 cm answer (docs/model.md): the 8×8 cannot hold it, an OpenMPD 16×16 can.
    let big = json(&[
        "trap",
        "--json",
        "--height",
        "0.1",
        "--board",
        "openmpd-16x16",
    ]);
    assert_eq!(
        big["report"]["holdable"],
        Value::Bool(true),
        "{}",
        big["report"]
    );
    assert!(!rows[9]["holdable"].as_bool().unwrap());
    // The JSON states the holdable range and a margin per row (null where nothing holds).
    let range = &t["range"];
    let (lo, hi) = (
        range["lowest"]["height"].as_f64().unwrap(),
        range["highest"]["height"].as_f64().unwrap(),
    );
    assert!(lo < 0.01 && hi > 0.045 && hi < 0.05, "{range}");
    assert_eq!(range["highest"]["holdable"], Value::Bool(true));
    let margins = t["margin"].as_array().unwrap();
    assert_eq!(margins.len(), rows.len());
    for (m, row) in margins.iter().zip(rows) {
        assert_eq!(
            m.is_null(),
            !row["holdable"].as_bool().unwrap(),
            "{m} {row}"
        );
        if let Some(m) = m.as_f64() {
            let up = row["accel_up"].as_f64().unwrap();
            assert!(m > 0.0 && m <= up, "margin {m} ≤ a_up {up}");
        }
    }
}

#[test]
fn solve_reports_phases_amplitudes_pressure_and_frame() {
    let v = json(&[
        "solve",
        "--json",
        "--point",
        "0,0,0.05",
        "--amplitude",
        "1000",
    ]);
    assert_eq!(v["activations"].as_array().unwrap().len(), 64);
    let frame = v["frame_hex"].as_str().unwrap();
    assert_eq!(frame.len(), 256, "128 bytes");
    let b0 = u8::from_str_radix(&frame[0..2], 16).unwrap();
    assert!(b0 >= 128, "start flag on byte 0");
    // Phase-only: amplitude bytes are full power (64).
    for i in 64..128 {
        assert_eq!(&frame[2 * i..2 * i + 2], "40");
    }
    assert!(v["achieved_abs_pressure"][0].as_f64().unwrap() > 1000.0);
    let w = json(&[
        "solve",
        "--json",
        "--mode",
        "amplitude",
        "--weighted",
        "--point",
        "0.01,0,0.05",
        "--point",
        "-0.01,0,0.05",
        "--amplitude",
        "800",
    ]);
    for a in w["achieved_abs_pressure"].as_array().unwrap() {
        assert!((a.as_f64().unwrap() / 800.0 - 1.0).abs() < 0.02, "{a}");
    }
    // The f32 solver gives the same frame and pressures to its accuracy.
    let three = [
        "--point",
        "0.01,0,0.05",
        "--point",
        "-0.01,0.01,0.04",
        "--point",
        "0,-0.01,0.06",
    ];
    let f64_run = json(&[&["solve", "--json", "--mode", "amplitude"][..], &three].concat());
    let f32_run = json(
        &[
            &["solve", "--json", "--mode", "amplitude", "--f32"][..],
            &three,
        ]
        .concat(),
    );
    for (a, b) in f64_run["achieved_abs_pressure"]
        .as_array()
        .unwrap()
        .iter()
        .zip(f32_run["achieved_abs_pressure"].as_array().unwrap())
    {
        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
        assert!((a - b).abs() < 1e-3 * a, "{a} vs {b}");
    }
    let (ok, _, err) = run(&["solve", "--f32", "--weighted", "--point", "0,0,0.05"]);
    assert!(!ok && err.contains("--weighted"), "{err}");
}

#[test]
fn bad_input_is_an_error_message_not_a_panic() {
    for args in [
        &["solve", "--point", "0,0"][..],
        &["solve", "--point", "0,0,0.05", "--amplitude", "-1"],
        &["trap", "--height", "0.02", "--p-ref", "-3"],
        &["field", "--signature", "spiral"],
        &["field", "--board", "/nonexistent/board.json"],
        &["trap"],
    ] {
        let (ok, _, err) = run(args);
        assert!(!ok, "{args:?} should fail");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
}
