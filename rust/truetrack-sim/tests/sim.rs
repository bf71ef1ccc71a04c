//! The simulator: geometry, determinism, and the figures it must reach.

use truetrack_core::geometry::Geometry;
use truetrack_core::{ControllerConfig, Profile};
use truetrack_sim::terrain::{parse_csv, CentrePath, TerrainSpec};
use truetrack_sim::*;

fn end_yaw(name: &str, c: ControllerChoice, seed: u64) -> f64 {
    let sc = Scenario::builtin(name).unwrap();
    run(
        &sc,
        c,
        RunOptions {
            seed,
            ..Default::default()
        },
    )
    .unwrap()
    .metrics
    .end_yaw_deg
}

/// |end yaw| of each of the first `n` evaluation seeds, in seed order.
struct Runs(Vec<f64>);

impl Runs {
    fn spread(&self) -> Spread {
        Spread::of(&self.0)
    }
    fn mean(&self) -> f64 {
        self.spread().mean
    }
    fn se(&self) -> f64 {
        self.spread().standard_error()
    }
}

/// The signed end yaw of each of the first `n` evaluation seeds, degrees.
fn signed_on_evaluation(sc: &Scenario, c: ControllerChoice, n: u64) -> Vec<f64> {
    seeds::evaluation(n)
        .map(|seed| {
            let o = RunOptions {
                seed,
                ..Default::default()
            };
            run(sc, c, o).unwrap().metrics.end_yaw_deg
        })
        .collect()
}

fn on_evaluation(sc: &Scenario, c: ControllerChoice, n: u64) -> Runs {
    Runs(
        signed_on_evaluation(sc, c, n)
            .into_iter()
            .map(f64::abs)
            .collect(),
    )
}

fn builtin_on_evaluation(name: &str, c: ControllerChoice, n: u64) -> Runs {
    on_evaluation(&Scenario::builtin(name).unwrap(), c, n)
}

/// Standard errors of margin a claim over seeds is held to: a change that
/// is truly no worse than the claim fails it about once in 740 runs.
const Z: f64 = 3.0;

/// The claim "at most `bound`" holds over these seeds with `Z` standard
/// errors to spare.
fn at_most(r: &Runs, bound: f64) -> bool {
    r.mean() + Z * r.se() <= bound
}

/// The claim "`a` is below `k` times `b`" holds with `Z` standard errors
/// to spare. The runs are paired (the same seeds, so the same ground and
/// noise), so the spread is that of the per-seed differences.
fn below(a: &Runs, k: f64, b: &Runs) -> bool {
    let d: Vec<f64> = a.0.iter().zip(&b.0).map(|(x, y)| x - k * y).collect();
    let d = Spread::of(&d);
    d.mean + Z * d.standard_error() <= 0.0
}

/// `better` against `base` on `sc` over `n` evaluation seeds: print both
/// under `what`, check that `better` is below `k` times `base` (paired),
/// and return `better`'s runs.
fn compare(
    what: &str,
    sc: &Scenario,
    (better, better_name): (ControllerChoice, &str),
    (base, base_name): (ControllerChoice, &str),
    k: f64,
    n: u64,
) -> Runs {
    let b = on_evaluation(sc, better, n);
    let a = on_evaluation(sc, base, n);
    println!(
        "{what}, {n} evaluation seeds: {better_name} {:.3}° ± {:.3}, {base_name} {:.3}° ± {:.3}",
        b.mean(),
        b.se(),
        a.mean(),
        a.se()
    );
    assert!(
        below(&b, k, &a),
        "{what}: {better_name} {:?} vs {base_name} {:?}",
        b.spread(),
        a.spread()
    );
    b
}

/// truetrack's run of `sc` (seed 0), with its trace.
fn recorded(sc: &Scenario) -> RunResult {
    let o = RunOptions {
        record: true,
        ..Default::default()
    };
    run(sc, TT, o).unwrap()
}

const OFF: ControllerChoice = ControllerChoice::Off;
const PAPER: ControllerChoice = ControllerChoice::Profile(Profile::Paper);
const TT: ControllerChoice = ControllerChoice::Profile(Profile::Truetrack);

#[test]
fn rolling_circle_centre_path() {
    let g = TerrainSpec::Trapezoid {
        side: terrain::Side::Both,
        start_m: 0.5,
        height_m: 0.18,
        ramp_deg: 45.0,
        top_m: 0.33,
    }
    .sample(-1.0, 3.0, 0)
    .unwrap();
    let r = 0.16;
    let p = CentrePath::new(g.x0, &g.right, r);
    // Flat: one radius up. On the ramp: r / cos 45° above it. With r = 0.16
    // the centre runs straight at 45° only for x in [0.434, 0.567]: from the
    // foot, where the wheel touches flat and ramp at once, to where it
    // starts to pivot over the top edge.
    assert!((p.at(0.0).0 - r).abs() < 1e-9);
    let (h, s) = p.at(0.5);
    assert!((h - r * 2f64.sqrt()).abs() < 2e-3, "{h}");
    assert!((s - 1.0).abs() < 0.02, "{s}");
    // Over the convex top edge the wheel pivots: a circle around the corner.
    let (h, _) = p.at(0.68);
    assert!((h - (0.18 + r)).abs() < 2e-3, "{h}");
    // The path never dips into the ground.
    for k in 0..2000 {
        let x = -1.0 + k as f64 * 0.002;
        let gi = ((x - g.x0) / terrain::DX).round() as usize;
        assert!(p.at(x).0 >= g.right[gi] + r - 1e-9);
    }
}

#[test]
fn flat_ground_drives_straight_for_every_controller() {
    for c in [OFF, PAPER, TT] {
        let sc = Scenario::builtin("flat").unwrap();
        let r = run(
            &sc,
            c,
            RunOptions {
                record: true,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(r.metrics.end_yaw_deg, 0.0, "{}", r.controller);
        let h = r.trace.last().unwrap().true_height;
        assert!(h.iter().all(|&x| (x - 0.16).abs() < 1e-12));
    }
}

#[test]
fn pose_solver_keeps_every_wheel_on_the_ground() {
    let sc = Scenario::builtin("rough").unwrap();
    let mut sim = Sim::new(&sc, Geometry::ORYX2, 4).unwrap();
    for _ in 0..300 {
        sim.command([0.13; 4]);
        sim.advance(0.05);
        let p = sim.pose();
        let (h, _) =
            truetrack_core::kinematics::exact_z_x(&Geometry::ORYX2, p.roll, p.pitch, p.rocker);
        let truth = sim.wheel_centre_heights();
        for i in 0..4 {
            assert!(
                (p.z + h[i] - truth[i]).abs() < 1e-8,
                "wheel {i} off the ground"
            );
        }
    }
}

#[test]
fn runs_are_deterministic_per_seed() {
    let sc = Scenario::builtin("paper-trapezoid-realistic").unwrap();
    let a = run(
        &sc,
        TT,
        RunOptions {
            seed: 7,
            record: true,
            ..Default::default()
        },
    )
    .unwrap();
    let b = run(
        &sc,
        TT,
        RunOptions {
            seed: 7,
            record: true,
            ..Default::default()
        },
    )
    .unwrap();
    let c = run(
        &sc,
        TT,
        RunOptions {
            seed: 8,
            record: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(a.trace, b.trace);
    assert_ne!(a.trace, c.trace);
}

#[test]
fn realism_is_applied() {
    let sc = Scenario::builtin("paper-trapezoid-realistic").unwrap();
    let mut sim = Sim::new(&sc, Geometry::ORYX2, 1).unwrap();
    let q = std::f64::consts::TAU / 4096.0;
    let mut rolls = vec![];
    for _ in 0..200 {
        let s = sim.sense();
        assert!(
            ((s.rocker / q) - (s.rocker / q).round()).abs() < 1e-9,
            "12-bit rocker"
        );
        rolls.push(s.roll - sim.pose().roll);
        sim.command([0.13; 4]);
        sim.advance(0.05);
    }
    let rms = (rolls.iter().map(|x| x * x).sum::<f64>() / rolls.len() as f64).sqrt();
    assert!(
        (rms.to_degrees() - 0.1).abs() < 0.02,
        "IMU noise {}",
        rms.to_degrees()
    );
    // One step of transport delay: a command acts one step later.
    let mut sim = Sim::new(
        &Scenario {
            realism: Realism {
                delay_steps: 1,
                ..Default::default()
            },
            ..sc.clone()
        },
        Geometry::ORYX2,
        1,
    )
    .unwrap();
    sim.command([0.3; 4]);
    sim.advance(0.05);
    assert!((sim.wheel_speeds()[0] - 0.13).abs() < 1e-12);
    sim.command([0.3; 4]);
    sim.advance(0.05);
    assert!((sim.wheel_speeds()[0] - 0.3).abs() < 1e-12);
}

/// The ideal trapezoid is noise-free: one run is the figure. Its bounds
/// are the README's claims (the hardware's 7-9° for `off`), not the
/// measured figures with a margin.
#[test]
fn paper_trapezoid_figures() {
    let off = end_yaw("paper-trapezoid", OFF, 0).abs();
    assert!(
        (7.0..=9.0).contains(&off),
        "off: {off}° (the hardware showed 7-9°)"
    );
    let paper = end_yaw("paper-trapezoid", PAPER, 0).abs();
    let tt = end_yaw("paper-trapezoid", TT, 0).abs();
    println!("paper-trapezoid: off {off:.3}°, paper {paper:.3}°, truetrack {tt:.3}°");
    assert!(paper < 0.1 * off, "paper {paper}");
    // The target figure for truetrack; the literal paper's 0.57° is
    // assumption 3 meeting the rocker's swing (README), not met here.
    assert!(tt <= 0.2, "truetrack {tt}");
    assert!(tt < paper);
}

/// The realistic trapezoid over all 200 evaluation seeds. Measured: off
/// 8.789°, paper 1.949° ± 0.052, truetrack 0.078° ± 0.005 (± one standard
/// error; 0.208° ± 0.012 with each step's median alone). The aim is 0.20°;
/// the claims (truetrack within 0.11°, the measured mean with three
/// standard errors and a hundredth, and under a seventh of the paper's
/// method) must hold by three standard errors.
#[test]
fn realistic_trapezoid_figures() {
    let n = 200;
    let off = builtin_on_evaluation("paper-trapezoid-realistic", OFF, n);
    let paper = builtin_on_evaluation("paper-trapezoid-realistic", PAPER, n);
    let tt = builtin_on_evaluation("paper-trapezoid-realistic", TT, n);
    println!(
        "realistic, {n} evaluation seeds: off {:.3}°, paper {:.3}° ± {:.3}, truetrack {:.3}° ± {:.3}",
        off.mean(),
        paper.mean(),
        paper.se(),
        tt.mean(),
        tt.se()
    );
    assert!((7.0..=9.0).contains(&off.mean()));
    assert!(at_most(&tt, 0.11), "truetrack {:?}", tt.spread());
    assert!(
        below(&tt, 1.0 / 7.0, &paper),
        "truetrack {:?} vs paper {:?}",
        tt.spread(),
        paper.spread()
    );
}

/// The realistic trapezoid with more attitude noise than the 0.1° the
/// defaults were tuned at, which the controller is not told: it measures
/// the noise and lengthens its derivative's span. Against the same
/// controller held to the old fixed span and a configured 0.1°, over the
/// 200 evaluation seeds (measured: see the printout and
/// docs/controller.md), it must stay under half.
#[test]
fn unknown_attitude_noise_figures() {
    let n = 200;
    let mut told = ControllerConfig::truetrack();
    told.derivative.angle_noise_deg = Some(0.1);
    told.derivative.adaptive_span = false;
    // The controller before it measured its noise: each step's median.
    told.estimator.hypotheses.enabled = false;
    let told = ControllerChoice::Custom("told-0.1", told);
    // Bounds: the measured means (0.371°, 0.415°) plus three standard
    // errors, plus a hundredth: a change of float order (an ulp in a sine)
    // moves a 200-seed mean by a few thousandths (0.432° to 0.433° once).
    for (noise, bound) in [(0.3, 0.45), (0.5, 0.50)] {
        let mut sc = Scenario::builtin("paper-trapezoid-realistic").unwrap();
        sc.realism.imu_noise_deg = noise;
        let what = format!("{noise}° noise");
        let f = (told, "told 0.1° with a fixed span");
        let tt = compare(&what, &sc, (TT, "truetrack"), f, 0.5, n);
        assert!(at_most(&tt, bound), "{noise}°: {:?}", tt.spread());
    }
}

/// Attitude noise turns the rover only at random at the level the defaults
/// were tuned at: on the realistic trapezoid (0.1°) the signed end yaw
/// averages to almost zero over the evaluation seeds (measured +0.044° ±
/// 0.007, against a spread of 0.093° from seed to seed; each step's
/// median alone −0.005° ± 0.019, spread 0.27°; `examples/noise_bias.rs`
/// prints it, with each wheel's extra distance). Noise adds path to every
/// wheel through the convexity of `sqrt(vz² + v²)`, and the two sides must
/// get the same share of it. The bound is the measured mean and three
/// standard errors (0.065°) with a hundredth to spare. At 0.3° they do
/// not: the median's mean is +0.12° and the ground set followed over time
/// −0.18° (docs/paper.md).
#[test]
fn attitude_noise_does_not_turn_the_rover_on_average() {
    let sc = Scenario::builtin("paper-trapezoid-realistic").unwrap();
    let s = Spread::of(&signed_on_evaluation(&sc, TT, 200));
    println!(
        "realistic, 200 evaluation seeds: signed end yaw {:+.3}° ± {:.3} (spread {:.3}°)",
        s.mean,
        s.standard_error(),
        s.sd
    );
    assert!(
        s.mean.abs() + Z * s.standard_error() <= 0.075,
        "{s:?}: noise turns the rover one way"
    );
}
/// The truetrack profile with heading hold on.
fn heading_hold() -> ControllerChoice {
    let mut hold = ControllerConfig::truetrack();
    hold.heading.enabled = true;
    ControllerChoice::Custom("truetrack-hold", hold)
}

/// Heading hold on the realistic and field trapezoids, over the 200
/// evaluation seeds, against the feedforward alone: it must take off at
/// least three quarters of what the feedforward leaves.
#[test]
fn heading_hold_figures() {
    let n = 200;
    let hold = heading_hold();
    for name in ["paper-trapezoid-realistic", "paper-trapezoid-field"] {
        let sc = Scenario::builtin(name).unwrap();
        let (h, f) = ((hold, "with heading hold"), (TT, "feedforward"));
        compare(name, &sc, h, f, 0.25, n);
    }
}

/// The hold's gain has a factor of two to spare: at twice the default
/// `kp` the field trapezoid, the slowest loop the hold meets (the IMU's
/// latency and low-pass, the drives' lag and the period's delay), must
/// still end below the feedforward alone, at both frictions (measured at
/// kp 14: 0.318° ± 0.013 against 0.414° ± 0.024, and 0.307° ± 0.014
/// against 0.447° ± 0.025 at 0.8). A little further the loop rings and
/// the hold no longer helps (kp 16 at friction 0.8: 0.53°, against the
/// feedforward's 0.51° with each step's median), so a default of 8 fails
/// this.
#[test]
fn heading_hold_has_a_factor_of_two_in_its_gain() {
    let n = 200;
    let mut twice = ControllerConfig::truetrack();
    twice.heading.enabled = true;
    twice.heading.kp *= 2.0;
    let twice = ControllerChoice::Custom("truetrack-hold-2kp", twice);
    let field = Scenario::builtin("paper-trapezoid-field").unwrap();
    let mut slippery = field.clone();
    slippery.realism.friction = 0.8;
    for (what, sc) in [
        ("paper-trapezoid-field", field),
        ("paper-trapezoid-field, friction 0.8", slippery),
    ] {
        let (h, f) = ((twice, "hold at twice kp"), (TT, "feedforward"));
        compare(what, &sc, h, f, 1.0, n);
    }
}

/// Heading hold follows the IMU's yaw, so that yaw's noise and drift are
/// its limits: with 0.1° of yaw noise and a drift of 0.01°/s (an AHRS
/// without a magnetometer) it must still take off half of what the
/// feedforward alone leaves on the field trapezoid (measured: 0.155° ±
/// 0.008 against 0.470° ± 0.027; at 0.03°/s of drift 0.417°, no better).
/// On the realistic trapezoid the feedforward alone leaves less than that
/// yaw's floor (0.079° ± 0.005 against the hold's 0.141° ± 0.007, 0.093°
/// at 0.002°/s of drift): there the hold must stay within 0.18° (the
/// measured mean, three standard errors and a hundredth, rounded up), and
/// is worth turning on only with a better yaw (docs/paper.md).
#[test]
fn heading_hold_on_a_drifting_yaw() {
    let n = 200;
    let hold = heading_hold();
    let mut field = Scenario::builtin("paper-trapezoid-field").unwrap();
    let mut realistic = Scenario::builtin("paper-trapezoid-realistic").unwrap();
    for sc in [&mut field, &mut realistic] {
        sc.realism.imu_yaw_noise_deg = 0.1;
        sc.realism.imu_yaw_drift_dps = 0.01;
    }
    let what = "field, yaw noise 0.1°, drift 0.01°/s";
    let (h, f) = ((hold, "with heading hold"), (TT, "feedforward"));
    compare(what, &field, h, f, 0.5, n);
    let held = on_evaluation(&realistic, hold, n);
    println!(
        "realistic, yaw noise 0.1°, drift 0.01°/s: with heading hold {:.3}° ± {:.3}",
        held.mean(),
        held.se()
    );
    assert!(at_most(&held, 0.18), "{:?}", held.spread());
}

/// The wheels' lateral position as it is: a rover whose wheels run on a
/// 0.76 m track inside pivots 0.861 m apart, with the controller told
/// (`geometry.wheel_lateral_m = 0.38`) or not (ρ/2), over the evaluation
/// seeds. Told, it must do better on every noisy trapezoid.
#[test]
fn the_wheels_lateral_position_is_its_own_parameter() {
    let n = 200;
    let mut told = ControllerConfig::truetrack();
    told.geometry.wheel_lateral_m = Some(0.38);
    let told = ControllerChoice::Custom("wheels-0.38", told);
    for name in [
        "paper-trapezoid-realistic",
        "paper-trapezoid-field",
        "paper-trapezoid-gyro",
    ] {
        let mut sc = Scenario::builtin(name).unwrap();
        sc.truth.wheel_track_m = Some(0.76);
        let what = format!("{name}, wheels on 0.76 m");
        let (r, a) = ((told, "told 0.38 m"), (TT, "assumed at ρ/2"));
        compare(&what, &sc, r, a, 1.0, n);
    }
}

/// Model mismatch: the simulated rover differs from the controller's
/// geometry by ρ and ℓ ±3 %, φ ±1°, the wheel radius ±5 mm and the
/// rocker encoder's zero ±0.5°, all at once, both ways, over the
/// evaluation seeds. The aim is 0.5° on the realistic trapezoid and 15 %
/// of `off` on rough ground; measured (see the printout), the arm's
/// error misses it: 0.753° ± 0.010 and 0.649° ± 0.007 on the trapezoid,
/// 25.3 % and 22.2 % of `off` on rough ground (each step's median alone:
/// 0.556° and 0.546°, 25.8 % and 22.1 %; ℓ − 3 % alone, tuning seeds:
/// 0.77°, the median 0.62°), since every pitch-borne height is 3 % off and
/// the ground set followed over time, which trusts the model's levers,
/// takes the error for the ground's. The bounds are the measured figures
/// with three standard errors to spare: a regression gate, not the aim.
/// Calibrated with `truetrack calibrate` (the zeros on level ground, the
/// arm over a step), the same rover meets the aim with room
/// (`rust/truetrack/tests/calibrate.rs`: 0.07° and 0.17°, 9 % and 7 %).
/// Heading hold, which sees what the wrong geometry does to the heading,
/// meets the aim with room: it must end within 0.02° on the trapezoid and
/// within 3 % of `off` on rough ground (measured 0.004° both ways, and
/// 1.0 % and 1.6 %).
#[test]
fn model_mismatch_figures() {
    const BOUND: [f64; 2] = [0.79, 0.35];
    let hold = heading_hold();
    let g = Geometry::ORYX2;
    for sign in [1.0, -1.0] {
        let truth = truetrack_sim::body::Truth::mismatch(&g, sign);
        let mut realistic = Scenario::builtin("paper-trapezoid-realistic").unwrap();
        realistic.truth = truth;
        let mut rough = Scenario::builtin("rough").unwrap();
        rough.truth = truth;
        let n = 200;
        let tt = on_evaluation(&realistic, TT, n);
        let rough_tt = on_evaluation(&rough, TT, n);
        let rough_off = on_evaluation(&rough, OFF, n);
        let held = on_evaluation(&realistic, hold, n);
        let rough_held = on_evaluation(&rough, hold, n);
        println!(
            "mismatch {sign:+}: realistic {:.3}° ± {:.3}, rough {:.3}° ± {:.3} against off {:.3}° ({:.1} %); \
             with heading hold {:.3}° ± {:.3} and {:.3}° ± {:.3} ({:.1} %)",
            tt.mean(),
            tt.se(),
            rough_tt.mean(),
            rough_tt.se(),
            rough_off.mean(),
            100.0 * rough_tt.mean() / rough_off.mean(),
            held.mean(),
            held.se(),
            rough_held.mean(),
            rough_held.se(),
            100.0 * rough_held.mean() / rough_off.mean()
        );
        assert!(at_most(&held, 0.02), "{sign}: hold {:?}", held.spread());
        assert!(
            below(&rough_held, 0.03, &rough_off),
            "{sign}: hold {:?} vs {:?}",
            rough_held.spread(),
            rough_off.spread()
        );
        assert!(at_most(&tt, BOUND[0]), "{sign}: {:?}", tt.spread());
        assert!(
            below(&rough_tt, BOUND[1], &rough_off),
            "{sign}: {:?} vs {:?}",
            rough_tt.spread(),
            rough_off.spread()
        );
    }
}

/// A rocker encoder whose zero is off (not calibrated), on a long drive
/// over level ground, where `off` goes straight: without the learner the
/// anchored preview's recording climbs by the error every wheelbase,
/// opposite on the two sides, and the rover turns (0.25° at 0.25°, 0.83°
/// at 0.5°, 2.5° at −1°, after 26 m); the learner takes the error off and
/// the drive stays within 0.15° (measured: 0.001°, 0.03° and 0.12°).
#[test]
fn a_mis_zeroed_rocker_is_learned_on_a_long_level_drive() {
    let level = "name = \"level\"\nforward_mps = 0.13\ncontrol_hz = 20\nduration_s = 200.0\n\
                 [terrain]\nkind = \"flat\"\n";
    let mut unlearned = ControllerConfig::truetrack();
    unlearned.sensors.learn_rocker_zero = false;
    let unlearned = ControllerChoice::Custom("unlearned", unlearned);
    for (zero_deg, at_least) in [(0.25, 0.2), (0.5, 0.6), (-1.0, 2.0)] {
        let mut sc = Scenario::from_toml(level, "level").unwrap();
        sc.truth.rocker_zero_deg = Some(zero_deg);
        let yaw = |c| {
            run(&sc, c, RunOptions::default())
                .unwrap()
                .metrics
                .end_yaw_deg
        };
        let (without, with, off) = (yaw(unlearned), yaw(TT), yaw(OFF));
        println!("rocker zero {zero_deg:+}°: end yaw {without:+.3}° unlearned, {with:+.3}° learned, {off:+.3}° off");
        assert!(off.abs() < 0.01, "{off}");
        assert!(without.abs() > at_least, "{without}");
        assert!(with.abs() < 0.15, "{with}");
    }
}

/// The controller's odometry is slope-aware: on the paper's trapezoid the
/// right wheels roll up and down 45° faces, so they roll further than the
/// rover moves; each side's odometry must follow the distance the rover's
/// centre actually moved along the track (within 1 %), not the rolled
/// distance (8 % longer on the right).
#[test]
fn odometry_follows_the_ground_not_the_wheels() {
    let sc = Scenario::builtin("paper-trapezoid").unwrap();
    let r = recorded(&sc);
    let first = r.trace.first().unwrap();
    let last = r.trace.last().unwrap();
    let moved = last.x_m - first.x_m;
    let rolled: f64 = r
        .trace
        .windows(2)
        .map(|w| w[1].wheel_speed[1] * (w[1].t_s - w[0].t_s))
        .sum();
    let odo = [0, 1].map(|k| last.odometry_m[k] - first.odometry_m[k]);
    println!("moved {moved:.4} m, odometry {odo:?} m, the right wheels rolled {rolled:.4} m");
    for o in odo {
        assert!((o / moved - 1.0).abs() < 0.01, "{o} against {moved}");
    }
    assert!(rolled / moved > 1.05, "{rolled} {moved}");
}

/// The gyro: 0.5° of angle noise, and body rates with 0.05°/s of noise
/// and a drifting bias (`paper-trapezoid-gyro`). Fused, the attitude
/// needs no long span: against the same rover with the gyro ignored, over
/// the 200 evaluation seeds.
#[test]
fn gyro_figures() {
    let n = 200;
    let mut blind = ControllerConfig::truetrack();
    blind.gyro.enabled = false;
    let blind = ControllerChoice::Custom("no-gyro", blind);
    let sc = Scenario::builtin("paper-trapezoid-gyro").unwrap();
    let tt = compare(
        "gyro",
        &sc,
        (TT, "truetrack"),
        (blind, "gyro ignored"),
        0.5,
        n,
    );
    assert!(at_most(&tt, 0.25), "{:?}", tt.spread());
}

/// The field trapezoid: noise three times the defaults' reference,
/// correlated, filtered, late and drifting, and wheels that slip.
/// Measured over 200 evaluation seeds: off 8.822°, paper 3.95°, truetrack
/// 0.414° ± 0.024. The claims: truetrack under half of the paper's method
/// and the paper's under `off` (paired), and truetrack within 0.50° (the
/// measured mean, three standard errors and a hundredth, rounded up).
#[test]
fn field_trapezoid_figures() {
    let n = 200;
    let off = builtin_on_evaluation("paper-trapezoid-field", OFF, n);
    let paper = builtin_on_evaluation("paper-trapezoid-field", PAPER, n);
    let tt = builtin_on_evaluation("paper-trapezoid-field", TT, n);
    println!(
        "field, {n} evaluation seeds: off {:.3}°, paper {:.3}° ± {:.3}, truetrack {:.3}° ± {:.3}",
        off.mean(),
        paper.mean(),
        paper.se(),
        tt.mean(),
        tt.se()
    );
    assert!(
        below(&tt, 0.5, &paper),
        "truetrack {:?} vs paper {:?}",
        tt.spread(),
        paper.spread()
    );
    assert!(below(&paper, 1.0, &off));
    assert!(at_most(&tt, 0.50), "truetrack {:?}", tt.spread());
}

/// The deterministic suite (one run each: its ground has no seed) holds
/// truetrack to a tenth of `off`; rough ground, over 200 evaluation seeds
/// (measured: off 1.116° ± 0.063, truetrack 0.087° ± 0.006, 7.8 %), to
/// an eighth of `off` by three standard errors of the paired differences:
/// 10 % is within the spread of 200 seeds, so it is not claimed.
#[test]
fn suite_figures() {
    for name in ["pit", "bumps", "step", "turning-trapezoid"] {
        let off = end_yaw(name, OFF, 0).abs();
        let tt = end_yaw(name, TT, 0).abs();
        println!(
            "{name}: off {off:.3}°, truetrack {tt:.3}° ({:.1} %)",
            100.0 * tt / off
        );
        assert!(tt <= 0.1 * off, "{name}: truetrack {tt}° vs off {off}°");
    }
    let off = builtin_on_evaluation("rough", OFF, 200);
    let tt = builtin_on_evaluation("rough", TT, 200);
    println!(
        "rough, 200 evaluation seeds: off {:.3}° ± {:.3}, truetrack {:.3}° ± {:.3}",
        off.mean(),
        off.se(),
        tt.mean(),
        tt.se()
    );
    assert!(
        below(&tt, 0.125, &off),
        "rough: {:?} vs off {:?}",
        tt.spread(),
        off.spread()
    );
}

fn scenario_at(name: &str, hz: u32) -> Scenario {
    let mut sc = Scenario::builtin(name).unwrap();
    sc.control_hz = hz;
    sc
}

/// The world is continuous: the command is held over a control step while
/// the slopes under the wheels change. Integrating at the control rate
/// alone (one slope per step) put 0.014° on the trapezoid's `off` run and
/// let a controller match the integrator instead of the ground; now the
/// physics sub-steps, so a run hardly depends on how `advance` is called
/// (0.003°: within a call the wheels' fore-aft swing is extrapolated
/// linearly, and the pose is solved at its end).
#[test]
fn the_world_does_not_depend_on_the_physics_step() {
    let sc = Scenario::builtin("paper-trapezoid").unwrap();
    let base = truetrack_core::compensation::base_speeds(&Geometry::ORYX2, 0.13, 0.0);
    let drive = |dt: f64| {
        let mut sim = Sim::new(&sc, Geometry::ORYX2, 0).unwrap();
        let n = (sc.duration_s / dt).round() as usize;
        for _ in 0..n {
            sim.command(base);
            sim.advance(dt);
        }
        (sim.metrics().end_yaw_deg, sim.position().0)
    };
    let (yaw_coarse, x_coarse) = drive(0.05);
    let (yaw_fine, x_fine) = drive(0.0005);
    assert!(yaw_coarse.abs() > 8.0, "{yaw_coarse}");
    assert!(
        (yaw_coarse - yaw_fine).abs() < 0.005,
        "20 Hz {yaw_coarse}° vs 2 kHz {yaw_fine}°"
    );
    assert!((x_coarse - x_fine).abs() < 1e-4, "{x_coarse} vs {x_fine}");
}

/// The simulator's motion model and `oracle_command` agree: an observer who
/// knows the ground, commanding at 1 kHz, keeps every ideal scenario
/// straight. So what the controllers leave is theirs, not the model's.
#[test]
fn an_oracle_keeps_every_ideal_scenario_straight() {
    for name in [
        "paper-trapezoid",
        "pit",
        "bumps",
        "step",
        "rough",
        "turning-trapezoid",
    ] {
        let sc = Scenario::builtin(name).unwrap();
        let base = truetrack_core::compensation::base_speeds(&Geometry::ORYX2, 0.13, sc.yaw_rate);
        let mut sim = Sim::new(&sc, Geometry::ORYX2, 3).unwrap();
        let dt = 0.001;
        for _ in 0..(sc.duration_s / dt).round() as usize {
            let c = sim.oracle_command(base, dt);
            sim.command(c);
            sim.advance(dt);
        }
        let m = sim.metrics();
        assert!(m.end_yaw_deg.abs() < 0.005, "{name}: {}°", m.end_yaw_deg);
        assert!(
            m.lateral_offset_m.abs() < 1e-4,
            "{name}: {} m",
            m.lateral_offset_m
        );
    }
}

/// "At 20 Hz or faster": the controller's filters are set in seconds, not
/// steps, so a faster loop is at least as good. (With the window and the
/// prediction in steps, 40 Hz gave 0.72° here: the prediction's gain grew
/// with the rate until the commands oscillated between steps.)
#[test]
fn truetrack_holds_at_higher_control_rates() {
    let at20 = mean_abs_end_yaw(&scenario_at("paper-trapezoid", 20), TT, 0..1).unwrap();
    for hz in [25, 40, 50, 100, 200] {
        let sc = scenario_at("paper-trapezoid", hz);
        let r = run(&sc, TT, RunOptions::default()).unwrap();
        let tt = r.metrics.end_yaw_deg.abs();
        println!("paper-trapezoid at {hz} Hz: truetrack {tt:.3}°");
        assert!(tt <= at20, "{hz} Hz: {tt}° vs {at20}° at 20 Hz");
        assert_eq!(r.rejected, 0);
    }
    for hz in [50, 100] {
        let sc = scenario_at("paper-trapezoid-realistic", hz);
        let tt = on_evaluation(&sc, TT, 50);
        println!(
            "realistic at {hz} Hz: truetrack {:.3}° ± {:.3}",
            tt.mean(),
            tt.se()
        );
        assert!(at_most(&tt, 0.25), "{hz} Hz realistic: {:?}", tt.spread());
    }
}

/// A rover that starts with one wheel on a bump: its heights are not
/// coplanar, and the terrain memory starts with the most level plane
/// through three wheels plus a ramp up to the fourth, instead of a
/// straight line between the side's two wheels (which the rear wheel would
/// then follow across ground that is flat). Seeds 3 and 7 of `rough` start
/// like this.
#[test]
fn starting_with_a_wheel_on_a_bump() {
    let sc = Scenario {
        name: "start-on-bump".into(),
        duration_s: 12.0,
        terrain: TerrainSpec::Bumps {
            left: vec![terrain::Bump {
                at_m: 0.4,
                height_m: 0.05,
                width_m: 0.3,
            }],
            right: vec![],
        },
        ..Scenario::builtin("flat").unwrap()
    };
    let off = run(&sc, OFF, RunOptions::default())
        .unwrap()
        .metrics
        .end_yaw_deg;
    let tt = run(&sc, TT, RunOptions::default())
        .unwrap()
        .metrics
        .end_yaw_deg;
    println!("start on a bump: off {off:.3}°, truetrack {tt:.3}°");
    assert!(off.abs() > 0.2, "{off}");
    assert!(tt.abs() <= 0.1 * off.abs(), "truetrack {tt}° vs off {off}°");
}

#[test]
fn scenarios_load_from_toml_and_csv() {
    let text = r#"
name = "mine"
duration_s = 6.0
[terrain]
kind = "step"
side = "left"
start_m = 0.4
height_m = 0.05
[realism]
imu_noise_deg = 0.05
"#;
    let sc = Scenario::from_toml(text, "mine.toml").unwrap();
    assert_eq!(sc.control_hz, 20);
    let off = run(&sc, OFF, RunOptions::default()).unwrap();
    assert!(
        off.metrics.end_yaw_deg > 0.3,
        "a left step turns the rover left"
    );
    let err = Scenario::from_toml(
        "name = \"x\"\nduration_s = 1\n[terrain]\nkind = \"volcano\"\n",
        "bad.toml",
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("bad.toml") && err.to_string().contains("volcano"),
        "{err}"
    );
    let err = Scenario::from_toml(
        "name = \"x\"\nduration_s = -1\n[terrain]\nkind = \"flat\"\n",
        "neg.toml",
    )
    .unwrap_err();
    assert!(err.to_string().contains("duration_s"), "{err}");
    let g = parse_csv(
        "x_m,left_m,right_m\n0,0,0\n1,0.1,0\n2,0,0\n",
        "t.csv",
        -1.0,
        3.0,
    )
    .unwrap();
    let mid = ((1.0 - g.x0) / terrain::DX).round() as usize;
    assert!((g.left[mid] - 0.1).abs() < 1e-9 && g.right[mid] == 0.0);
    let err = parse_csv("0,0,0\n1,oops,0\n", "t.csv", 0.0, 1.0).unwrap_err();
    assert_eq!(err.to_string(), "t.csv:2: `oops` is not a number");
    let err = parse_csv("0,0,0\n0,1,0\n", "t.csv", 0.0, 1.0).unwrap_err();
    assert!(err.to_string().contains("x must increase"));
}

/// Rough ground in reverse (the rear wheels lead and the preview runs the
/// other way) holds what forward does: under an eighth of `off`, by three
/// standard errors of the paired differences, over the evaluation seeds.
#[test]
fn rough_ground_holds_in_reverse() {
    let sc = Scenario {
        name: "rough-reverse".into(),
        forward_mps: -0.13,
        terrain: TerrainSpec::Rough {
            amplitude_m: 0.06,
            from_m: -2.0,
            to_m: -0.4,
            density_per_m: 3.0,
        },
        ..Scenario::builtin("rough").unwrap()
    };
    let off = on_evaluation(&sc, OFF, 200);
    let tt = on_evaluation(&sc, TT, 200);
    println!(
        "rough-reverse, 200 evaluation seeds: off {:.3}°, truetrack {:.3}° ± {:.3} ({:.1} %)",
        off.mean(),
        tt.mean(),
        tt.se(),
        100.0 * tt.mean() / off.mean()
    );
    assert!(
        below(&tt, 0.125, &off),
        "{:?} vs off {:?}",
        tt.spread(),
        off.spread()
    );
}

/// The commands do not chatter on steep ground. With the vertical velocity
/// (a least-squares rate over 0.2 s) divided by the newest wheel speed, a
/// faster wheel measured a smaller slope within one step and the prediction
/// amplified the alternation: on a 55° trapezoid the commands alternated by
/// up to 0.096 m/s from step to step (0.015 m/s at 45°). Now the slope
/// divides by the wheel speeds over the same window.
#[test]
fn commands_do_not_alternate_on_steep_ramps() {
    for deg in [45.0, 55.0] {
        let sc = Scenario {
            name: format!("steep-{deg}"),
            terrain: TerrainSpec::Trapezoid {
                side: terrain::Side::Right,
                start_m: 0.5,
                height_m: 0.18,
                ramp_deg: deg,
                top_m: 0.33,
            },
            ..Scenario::builtin("paper-trapezoid").unwrap()
        };
        let r = recorded(&sc);
        let (mut alternations, mut worst) = (0, 0.0f64);
        for w in 0..4 {
            let v: Vec<f64> = r.trace.iter().map(|t| t.command[w]).collect();
            for i in 1..v.len() - 1 {
                let (a, b) = (v[i] - v[i - 1], v[i + 1] - v[i]);
                if a * b < 0.0 && a.abs() > 1e-3 && b.abs() > 1e-3 {
                    alternations += 1;
                    worst = worst.max(a.abs().min(b.abs()));
                }
            }
        }
        println!(
            "{deg}° trapezoid: {alternations} alternations over 1 mm/s, the largest {worst:.4} m/s, end yaw {:.3}°",
            r.metrics.end_yaw_deg
        );
        assert!(worst < 0.01, "{deg}°: commands alternate by {worst} m/s");
        assert!(alternations < 15, "{deg}°: {alternations} alternations");
    }
}

/// The ground set followed over time (`estimator.hypotheses`, on by
/// default between 0.04° and 0.2° of measured attitude noise) against the
/// median of each step alone (`enabled = false`), on the home simulator's
/// noisy trapezoids over the evaluation seeds. Measured: realistic
/// 0.078° ± 0.005 against 0.208° ± 0.012, field 0.414° ± 0.024 against
/// 0.505° ± 0.028, gyro 0.066° ± 0.004 against 0.092° ± 0.004. It must
/// stay under half the median's on the realistic trapezoid and below it
/// on the others (paired, by three standard errors of the differences).
/// MuJoCo, which shares none of this simulator's contact, ties the two
/// (docs/paper.md).
#[test]
fn the_ground_set_followed_over_time() {
    let n = 200;
    let mut median = ControllerConfig::truetrack();
    median.estimator.hypotheses.enabled = false;
    let median = ControllerChoice::Custom("median", median);
    let cases = [
        ("realistic", "paper-trapezoid-realistic", 0.5),
        ("field", "paper-trapezoid-field", 1.0),
        ("gyro", "paper-trapezoid-gyro", 1.0),
    ];
    for (what, name, k) in cases {
        let sc = Scenario::builtin(name).unwrap();
        compare(
            what,
            &sc,
            (TT, "followed over time"),
            (median, "median"),
            k,
            n,
        );
    }
}
