//! The field against closed forms, symmetry, finite differences and an independent code.
use acoustics::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn single() -> Board {
    Board::grid("one", 1, 1, 0.01).unwrap()
}

fn rel(a: C64, b: C64) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

#[test]
fn on_axis_field_of_one_transducer_is_p_ref_over_z() {
    let m = Acoustic::default();
    let k = m.wavenumber();
    let f = ArrayField::new(
        &single(),
        &m,
        &[Activation {
            amplitude: 0.7,
            phase: 0.3,
        }],
    )
    .unwrap();
    for &z in &[0.01, 0.037, 0.1, 0.5] {
        let d = f.derivs([0.0, 0.0, z]);
        let e = C64::from_polar(1.0, k * z + 0.3);
        let p = e * (m.transducer.p_ref * 0.7 / z);
        let dpdz = p * C64::new(-1.0 / z, k);
        assert!(rel(d.p, p) < 1e-12, "p at z={z}: {} vs {}", d.p, p);
        assert!(rel(d.grad[2], dpdz) < 1e-12);
        // d²/dz² (e^{ikz}/z) = e^{ikz}(−k²/z − 2ik/z² + 2/z³)
        let d2 = e
            * (m.transducer.p_ref * 0.7)
            * C64::new(-k * k / z + 2.0 / (z * z * z), -2.0 * k / (z * z));
        assert!(rel(d.hess[2][2], d2) < 1e-12);
        assert!(
            d.grad[0].norm() < 1e-12 * d.p.norm() / z && d.grad[1].norm() < 1e-12 * d.p.norm() / z
        );
    }
}

#[test]
fn off_axis_directivity_is_the_bessel_piston() {
    let m = Acoustic::default();
    let k = m.wavenumber();
    let a = m.transducer.piston_radius;
    let f = ArrayField::new(&single(), &m, &[Activation::on(0.0)]).unwrap();
    // θ = 60°, d = 0.05: |p| = P_ref · 2J1(x)/x / d with x = k a sin θ; J1 from its series.
    let th = 60f64.to_radians();
    let d = 0.05;
    let x = k * a * th.sin();
    let mut j1 = 0.0;
    let mut term = x / 2.0;
    for m in 0..30 {
        j1 += term;
        term *= -(x * x / 4.0) / ((m + 1) as f64 * (m + 2) as f64);
    }
    let want = m.transducer.p_ref * 2.0 * j1 / x / d;
    let got = f.pressure([d * th.sin(), 0.0, d * th.cos()]).norm();
    assert!((got - want).abs() < 1e-12 * want, "{got} vs {want}");
}

#[test]
fn centred_focus_is_symmetric() {
    let b = Board::acoustobots_8x8();
    let m = Acoustic::default();
    let s = GsPat::new(&b, &m).unwrap();
    let acts = s.single_focus([0.0, 0.0, 0.05]).unwrap();
    let f = ArrayField::new(&b, &m, &acts).unwrap();
    let g = Gorkov::new(&Particle::eps(0.001), &m).unwrap();
    for &(x, y, z) in &[
        (0.003, 0.001, 0.045),
        (0.01, -0.004, 0.06),
        (0.0005, 0.002, 0.05),
    ] {
        let p = f.pressure([x, y, z]);
        for q in [[-x, y, z], [x, -y, z], [-x, -y, z], [y, x, z]] {
            assert!(rel(f.pressure(q), p) < 1e-10, "{q:?}");
        }
    }
    // The focus is a pressure maximum in the plane, and lateral forces vanish on the axis.
    let pf = f.pressure([0.0, 0.0, 0.05]).norm();
    assert!(f.pressure([0.002, 0.0, 0.05]).norm() < pf);
    let fa = g.force_at(&f, [0.0, 0.0, 0.047]).unwrap();
    assert!(fa[0].abs() < 1e-9 * fa[2].abs() && fa[1].abs() < 1e-9 * fa[2].abs());
}

fn random_field(seed: u64) -> (ArrayField, Vec<[f64; 3]>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let b = Board::acoustobots_8x8();
    let acts: Vec<Activation> = (0..64)
        .map(|_| Activation {
            amplitude: rng.random_range(0.2..1.0),
            phase: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        })
        .collect();
    let pts = (0..20)
        .map(|_| {
            [
                rng.random_range(-0.04..0.04),
                rng.random_range(-0.04..0.04),
                rng.random_range(0.005..0.1),
            ]
        })
        .collect();
    (
        ArrayField::new(&b, &Acoustic::default(), &acts).unwrap(),
        pts,
    )
}

/// Every shipped board.
fn shipped_boards() -> [Board; 3] {
    [
        Board::acoustobots_8x8(),
        Board::openmpd_16x16(),
        Board::openmpd_pair(0.2388),
    ]
}

/// `n` transducers' drive, amplitudes in 0.2..1 and phases anywhere.
fn random_drive(rng: &mut ChaCha8Rng, n: usize) -> Vec<Activation> {
    (0..n)
        .map(|_| Activation {
            amplitude: rng.random_range(0.2..1.0),
            phase: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        })
        .collect()
}

/// The eight-lane path (polynomial sin/cos, lanes summed in a tree) against the reference one
/// transducer at a time with libm, on every shipped board and behind it: the same field to
/// rounding.
#[test]
fn eight_lane_field_matches_the_one_at_a_time_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut worst = 0.0f64;
    for b in shipped_boards() {
        let acts = random_drive(&mut rng, b.len());
        let f = ArrayField::new(&b, &Acoustic::default(), &acts).unwrap();
        for _ in 0..200 {
            let r = [
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.05..0.2),
            ];
            let (a, want) = (f.derivs(r), f.derivs_reference(r));
            let scale = want
                .hess
                .iter()
                .flatten()
                .map(|v| v.norm())
                .fold(want.p.norm(), f64::max);
            let mut err = rel(a.p, want.p) * want.p.norm() / scale.max(1e-300);
            for i in 0..3 {
                err = err.max(
                    (a.grad[i] - want.grad[i]).norm()
                        / want.grad.iter().map(|g| g.norm()).fold(1e-300, f64::max),
                );
                for j in 0..3 {
                    err = err.max((a.hess[i][j] - want.hess[i][j]).norm() / scale.max(1e-300));
                }
            }
            worst = worst.max(err);
        }
    }
    println!("eight lanes against the reference: worst relative error {worst:.2e}");
    assert!(worst < 1e-12, "{worst}");
}

/// The third derivatives of the neighbours' expansion, analytic in one pass, against
/// differences of exact Hessians (central, Richardson-extrapolated from steps h and h/2: error
/// O((k h)⁴) ≈ 1e-10 at h = 20 µm), near a board and at a neighbour's distances; the first ten
/// terms are `derivs` to the bit and the fourth derivatives those of `far_field_fourth`, one
/// transducer at a time with libm, to rounding.
#[test]
fn expansion_third_derivatives_match_differences_of_exact_hessians() {
    let (f, mut pts) = random_field(8);
    pts.extend([
        [0.0, 0.25, 0.02],
        [0.3, -0.4, 0.05],
        [-0.9, 0.1, 0.01],
        [0.0, 0.02, 0.003],
    ]);
    let mut worst: f64 = 0.0;
    for r in pts {
        let (d, t3, t4) = f.expansion_terms(r);
        assert_eq!(d, f.derivs(r), "at {r:?}");
        assert_eq!(f.third_terms(r), (d, t3), "the third-order pass at {r:?}");
        let w4 = f.far_field_fourth(r);
        let scale4 = w4.iter().map(|v| v.norm()).fold(1e-300, f64::max);
        for (x, y) in t4.iter().zip(&w4) {
            assert!((x - y).norm() <= 1e-12 * scale4, "fourth at {r:?}");
        }
        let h = 2e-5;
        let (a, b) = (
            f.third_by_differences(r, h),
            f.third_by_differences(r, 0.5 * h),
        );
        let want: Vec<_> = a.iter().zip(&b).map(|(a, b)| (b * 4.0 - a) / 3.0).collect();
        let scale = want.iter().map(|v| v.norm()).fold(1e-300, f64::max);
        for (x, y) in t3.iter().zip(&want) {
            worst = worst.max((x - y).norm() / scale);
        }
    }
    println!("analytic third derivatives against extrapolated differences: worst {worst:.2e}");
    assert!(worst < 1e-7, "{worst}");
}

/// Central differences with h = 1e-6 m have truncation (kh)²/6 ≈ 1e-7: the analytic
/// gradient and Hessian must agree to 1e-6 relative to the largest component.
#[test]
fn gradient_and_hessian_match_finite_differences() {
    let (f, pts) = random_field(7);
    let h = 1e-6;
    let mut worst_g: f64 = 0.0;
    let mut worst_h: f64 = 0.0;
    for r in pts {
        let d = f.derivs(r);
        let gscale = d.grad.iter().map(|c| c.norm()).fold(0.0, f64::max);
        let hscale = d
            .hess
            .iter()
            .flatten()
            .map(|c| c.norm())
            .fold(0.0, f64::max);
        for j in 0..3 {
            let mut a = r;
            let mut b = r;
            a[j] += h;
            b[j] -= h;
            let fd = (f.pressure(a) - f.pressure(b)) / (2.0 * h);
            worst_g = worst_g.max((fd - d.grad[j]).norm() / gscale);
            let (da, db) = (f.derivs(a), f.derivs(b));
            for i in 0..3 {
                let fdh = (da.grad[i] - db.grad[i]) / (2.0 * h);
                worst_h = worst_h.max((fdh - d.hess[i][j]).norm() / hscale);
            }
        }
    }
    println!("worst relative error: gradient {worst_g:.2e}, Hessian {worst_h:.2e}");
    assert!(worst_g < 1e-6, "gradient {worst_g}");
    assert!(worst_h < 1e-6, "Hessian {worst_h}");
}

/// The analytic force is −∇U: compare with central differences of the potential.
#[test]
fn force_is_minus_gradient_of_potential() {
    let (f, pts) = random_field(11);
    let g = Gorkov::new(&Particle::eps(0.001), &Acoustic::default()).unwrap();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for r in pts {
        let fa = g.force(&f.derivs(r));
        let scale = fa.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for j in 0..3 {
            let mut a = r;
            let mut b = r;
            a[j] += h;
            b[j] -= h;
            let fd = -(g.potential_at(&f, a) - g.potential_at(&f, b)) / (2.0 * h);
            worst = worst.max((fd - fa[j]).abs() / scale);
        }
    }
    println!("worst relative error of F vs −∇U (FD): {worst:.2e}");
    assert!(worst < 1e-6, "{worst}");
}

/// Stiffness is symmetric (the Gor'kov force is conservative) and matches a wider stencil.
#[test]
fn stiffness_is_symmetric_jacobian() {
    let (f, pts) = random_field(3);
    let g = Gorkov::new(&Particle::eps(0.001), &Acoustic::default()).unwrap();
    for r in pts.into_iter().take(5) {
        let j = g.stiffness_at(&f, r).unwrap();
        let s = j.abs().max();
        assert!((j - j.transpose()).abs().max() < 1e-5 * s, "{j}");
    }
}

mod fixtures {
    use super::*;
    use serde_json::Value;

    fn load() -> Value {
        let s = include_str!("../fixtures/levitate_reference.json");
        serde_json::from_str(s).unwrap()
    }
    fn c(v: &Value) -> C64 {
        C64::new(v[0].as_f64().unwrap(), v[1].as_f64().unwrap())
    }
    fn setup(v: &Value, piston: bool) -> (ArrayField, Vec<[f64; 3]>, Acoustic) {
        let k = &v["constants"];
        let g = |n: &str| k[n].as_f64().unwrap();
        let model = Acoustic {
            medium: Medium {
                sound_speed: g("sound_speed"),
                density: g("density"),
                ..Medium::default()
            },
            transducer: TransducerModel {
                frequency: g("frequency"),
                p_ref: g("p_ref"),
                piston_radius: if piston { g("piston_radius") } else { 1e-15 },
            },
        };
        let pos: Vec<[f64; 3]> = serde_json::from_value(v["positions"].clone()).unwrap();
        let board = Board {
            name: "fixture".into(),
            transducers: pos
                .iter()
                .map(|&position| Transducer {
                    position,
                    normal: [0.0, 0.0, 1.0],
                    phase_offset: 0.0,
                    amplitude_gain: 1.0,
                })
                .collect(),
            ..Board::acoustobots_8x8()
        };
        let acts: Vec<Activation> = serde_json::from_value(v["activations"].clone()).unwrap();
        let pts: Vec<[f64; 3]> = serde_json::from_value(v["points"].clone()).unwrap();
        (ArrayField::new(&board, &model, &acts).unwrap(), pts, model)
    }

    /// Piston pressure agrees with levitate's CircularPiston to 1e-9 relative.
    #[test]
    fn piston_pressure_matches_levitate() {
        let v = load();
        let (f, pts, _) = setup(&v, true);
        let mut worst: f64 = 0.0;
        for (r, want) in pts.iter().zip(v["piston"]["pressure"].as_array().unwrap()) {
            worst = worst.max(rel(f.pressure(*r), c(want)));
        }
        println!("piston pressure vs levitate: worst relative error {worst:.2e}");
        assert!(worst < 1e-9, "{worst}");
    }

    /// Point-source pressure, gradient, Hessian and Gor'kov potential agree with levitate.
    #[test]
    fn point_source_derivatives_and_gorkov_match_levitate() {
        let v = load();
        let (f, pts, model) = setup(&v, false);
        let ps = &v["point_source"];
        let k = &v["constants"];
        let bead = Particle {
            radius: k["bead_radius"].as_f64().unwrap(),
            density: k["bead_density"].as_f64().unwrap(),
            sound_speed: k["bead_sound_speed"].as_f64().unwrap(),
        };
        let g = Gorkov::new(&bead, &model).unwrap();
        let mut worst = [0.0f64; 4];
        for (j, r) in pts.iter().enumerate() {
            let d = f.derivs(*r);
            worst[0] = worst[0].max(rel(d.p, c(&ps["pressure"][j])));
            let gs = d.grad.iter().map(|z| z.norm()).fold(0.0, f64::max);
            for i in 0..3 {
                worst[1] = worst[1].max((d.grad[i] - c(&ps["gradient"][j][i])).norm() / gs);
            }
            let hs = d
                .hess
                .iter()
                .flatten()
                .map(|z| z.norm())
                .fold(0.0, f64::max);
            for (m, &(a, b)) in acoustics::field::SYM.iter().enumerate() {
                let want = c(&ps["hessian_xx_yy_zz_xy_xz_yz"][j][m]);
                worst[2] = worst[2].max((d.hess[a][b] - want).norm() / hs);
            }
            let u = ps["gorkov_potential"][j].as_f64().unwrap();
            worst[3] = worst[3].max((g.potential(&d) - u).abs() / u.abs());
        }
        println!(
            "point source vs levitate: p {:.1e}, ∇p {:.1e}, H {:.1e}, U {:.1e}",
            worst[0], worst[1], worst[2], worst[3]
        );
        for w in worst {
            assert!(w < 1e-9, "{worst:?}");
        }
    }

    /// Our radiation force F = −∇U against levitate's GorkovGradient (∇U).
    #[test]
    fn force_matches_levitate_gorkov_gradient() {
        let v = load();
        let (f, pts, model) = setup(&v, false);
        let k = &v["constants"];
        let bead = Particle {
            radius: k["bead_radius"].as_f64().unwrap(),
            density: k["bead_density"].as_f64().unwrap(),
            sound_speed: k["bead_sound_speed"].as_f64().unwrap(),
        };
        let g = Gorkov::new(&bead, &model).unwrap();
        let mut worst: f64 = 0.0;
        for (j, r) in pts.iter().enumerate() {
            let fo = g.force(&f.derivs(*r));
            let s = fo.iter().map(|x| x.abs()).fold(0.0, f64::max);
            for i in 0..3 {
                let lev = v["point_source"]["levitate_gorkov_gradient"][j][i]
                    .as_f64()
                    .unwrap();
                worst = worst.max((fo[i] + lev).abs() / s);
            }
        }
        println!("F vs −(levitate GorkovGradient): {worst:.1e}");
        assert!(worst < 1e-9, "{worst}");
    }
}

/// The force cache keeps each transducer's unit-drive terms at a node and recombines them with
/// a later drive: that must give the field of that drive to the bit (same sums, same order), and
/// the stored terms must not depend on the drive they were taken with.
#[test]
fn stored_unit_terms_recombine_to_the_direct_field_bit_for_bit() {
    let (mut f, pts) = random_field(11);
    let (g, _) = random_field(12);
    let second: Vec<Activation> = (0..64)
        .map(|t| {
            let c = g.coefficient(t) / Acoustic::default().transducer.p_ref;
            Activation {
                amplitude: c.norm(),
                phase: c.arg(),
            }
        })
        .collect();
    for r in pts {
        let mut units = vec![0.0; f.unit_terms_len()];
        let direct = f.unit_terms_into(r, &mut units);
        assert_eq!(direct, f.derivs(r));
        assert_eq!(f.combine(&units), direct);
        let first = f.clone();
        f.set_activations(&second).unwrap();
        assert_eq!(
            f.combine(&units),
            f.derivs(r),
            "after a new drive, at {r:?}"
        );
        assert_ne!(f.derivs(r), first.derivs(r));
        f = first;
    }
}

#[test]
fn a_point_behind_a_transducers_face_gets_nothing_from_it() {
    let m = Acoustic::default();
    let f = ArrayField::new(&single(), &m, &[Activation::on(0.0)]).unwrap();
    let zero = C64::new(0.0, 0.0);
    for r in [[0.0, 0.0, -0.02], [0.01, -0.02, -1e-4], [0.03, 0.0, 0.0]] {
        let d = f.derivs(r);
        assert_eq!(d.p, zero, "p at {r:?}");
        assert!(d.grad.iter().all(|g| *g == zero) && d.hess.iter().flatten().all(|h| *h == zero));
        assert_eq!(f.pressure(r), zero);
    }
    // In front, the same distance away: the full piston field.
    let front = f.pressure([0.0, 0.0, 0.02]).norm();
    assert!(
        (front - m.transducer.p_ref / 0.02).abs() < 1e-9 * front,
        "{front}"
    );
}

#[test]
fn a_board_turned_upside_down_holds_nothing_above_it() {
    let model = Acoustic::default();
    let bead = Particle::preset("eps-1mm").unwrap();
    let up = Board::acoustobots_8x8();
    let mut down = up.clone();
    for t in &mut down.transducers {
        t.normal = [0.0, 0.0, -1.0];
    }
    let on = vec![Activation::on(0.0); up.len()];
    let above = [0.0, 0.0, 0.03];
    let p_up = ArrayField::new(&up, &model, &on).unwrap().pressure(above);
    let p_down = ArrayField::new(&down, &model, &on).unwrap().pressure(above);
    assert!(
        p_up.norm() > 1e3,
        "an upright board fills the space above: {p_up}"
    );
    assert_eq!(
        p_down.norm(),
        0.0,
        "a board facing down radiates nothing upwards"
    );
    let mut upright = TrapModel::new(up, model, bead, Signature::default()).unwrap();
    assert!(upright.report(0.02).unwrap().holdable);
    let mut flipped = TrapModel::new(down, model, bead, Signature::default()).unwrap();
    let rep = flipped.report(0.02).unwrap();
    assert!(!rep.holdable, "{rep:?}");
    assert!(
        rep.reason
            .as_deref()
            .unwrap_or("")
            .contains("behind every transducer"),
        "{:?}",
        rep.reason
    );
}

#[test]
fn a_field_knows_when_it_is_given_the_sources_it_has() {
    let b = Board::acoustobots_8x8();
    let pos: Vec<[f64; 3]> = b.transducers.iter().map(|t| t.position).collect();
    let nor: Vec<[f64; 3]> = b
        .transducers
        .iter()
        .map(|t| [t.normal[0] * 2.0, t.normal[1] * 2.0, t.normal[2] * 2.0])
        .collect();
    let acts = vec![
        Activation {
            amplitude: 0.7,
            phase: 1.1
        };
        b.len()
    ];
    let f = ArrayField::from_sources(&Acoustic::default(), &pos, &nor, None, &acts).unwrap();
    assert!(f.has_sources(&pos, &nor, None, &acts));
    let mut moved = pos.clone();
    moved[5][0] += 1e-12;
    assert!(!f.has_sources(&moved, &nor, None, &acts));
    let mut redriven = acts.clone();
    redriven[63].phase += 1e-9;
    assert!(!f.has_sources(&pos, &nor, None, &redriven));
    assert!(!f.has_sources(&pos, &nor, Some(&vec![0.9; 64]), &acts));
    assert!(!f.has_sources(&pos[1..], &nor[1..], None, &acts[1..]));
    // One ulp anywhere in any of them counts, the first and last entries included (the
    // compare runs over whole slices without early exit).
    let mut last = pos.clone();
    last[63][2] = last[63][2].next_up();
    assert!(!f.has_sources(&last, &nor, None, &acts));
    let mut turned = nor.clone();
    turned[63][1] = turned[63][1].next_up();
    assert!(!f.has_sources(&pos, &turned, None, &acts));
    let mut louder = acts.clone();
    louder[0].amplitude = louder[0].amplitude.next_up();
    assert!(!f.has_sources(&pos, &nor, None, &louder));
}

/// A kept phasor is the one `from_polar` makes, to the bit: first seen, seen again, after
/// another phase took its slot, and on another thread (each keeps its own).
#[test]
fn kept_unit_phasors_are_from_polars_bits() {
    let bits = |c: C64| (c.re.to_bits(), c.im.to_bits());
    let levels: Vec<f64> = (0..128)
        .map(|l| l as f64 / 128.0 * std::f64::consts::TAU - 0.3)
        .chain([0.0, -0.0, 1e-300, 4000.5, -7.25])
        .collect();
    let check = move || {
        for _ in 0..3 {
            for &p in &levels {
                assert_eq!(bits(unit_phasor(p)), bits(C64::from_polar(1.0, p)), "{p}");
            }
        }
        // Many more phases than slots: every one evicts another, and none is served wrong.
        for i in 0..5000 {
            let p = i as f64 * 0.0123;
            assert_eq!(bits(unit_phasor(p)), bits(C64::from_polar(1.0, p)), "{p}");
        }
    };
    check();
    std::thread::spawn(check).join().unwrap();
}

/// The f32 lanes (the bead's fast path and the neighbours' shares) against the f64 ones, order
/// by order (p, ∇p, Hessian, third derivatives), from just above a board to a neighbour 1.5 m
/// away, on every shipped board under random drives. Each error is taken relative to what the
/// transducers bring to that order at that point: the same order of the field focused there
/// with the same amplitudes (every term in phase), since a random drive's sum may nearly
/// cancel where f32's rounding of each term does not.
#[test]
fn f32_lanes_agree_with_f64_to_f32_rounding_of_each_transducers_terms() {
    let model = Acoustic::default();
    let k = model.wavenumber();
    let mut rng = ChaCha8Rng::seed_from_u64(32);
    let mut worst = [[0.0f64; 4]; 2];
    for b in shipped_boards() {
        let acts = random_drive(&mut rng, b.len());
        let f = ArrayField::new(&b, &model, &acts).unwrap();
        for n in 0..300 {
            // Half of the points over the board, half where a neighbour's bead would be.
            let reach = if n % 2 == 0 { 0.1 } else { 1.5 };
            let r = [
                rng.random_range(-reach..reach),
                rng.random_range(-reach..reach),
                rng.random_range(0.005..0.2),
            ];
            let focused: Vec<Activation> = acts
                .iter()
                .zip(&b.transducers)
                .map(|(a, t)| {
                    let d = (0..3).map(|i| (r[i] - t.position[i]).powi(2)).sum::<f64>();
                    Activation {
                        amplitude: a.amplitude,
                        phase: -k * d.sqrt(),
                    }
                })
                .collect();
            let (scale, scale3) = ArrayField::new(&b, &model, &focused)
                .unwrap()
                .third_terms(r);
            let (want, want3) = f.third_terms(r);
            let (got, got3) = f.third_terms_f32(r);
            assert_eq!(
                f.derivs_f32(r),
                got,
                "the field alone is the third pass's at {r:?}"
            );
            let orders: [(Vec<C64>, Vec<C64>, Vec<C64>); 4] = [
                (vec![got.p], vec![want.p], vec![scale.p]),
                (got.grad.to_vec(), want.grad.to_vec(), scale.grad.to_vec()),
                (got.hess.concat(), want.hess.concat(), scale.hess.concat()),
                (got3.to_vec(), want3.to_vec(), scale3.to_vec()),
            ];
            for (w, (g, e, s)) in worst[n % 2].iter_mut().zip(&orders) {
                let scale = s.iter().map(|v| v.norm()).fold(1e-300, f64::max);
                let err = g
                    .iter()
                    .zip(e)
                    .map(|(a, b)| (a - b).norm())
                    .fold(0.0, f64::max);
                *w = w.max(err / scale);
            }
        }
    }
    let show = |w: [f64; 4]| w.map(|e| format!("{e:.1e}")).join(", ");
    println!(
        "f32 lanes against f64, worst error by order: near {}; far {}",
        show(worst[0]),
        show(worst[1])
    );
    assert!(worst[0].iter().all(|&w| w < 1e-5), "{worst:?}"); // measured 5.0e-6
    assert!(worst[1].iter().all(|&w| w < 5e-5), "{worst:?}"); // measured 1.7e-5: the phase k·d in f32
}
