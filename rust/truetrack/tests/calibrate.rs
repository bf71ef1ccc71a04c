//! `truetrack calibrate` on logs of the home simulator's rover with known
//! sensor zeros and skid-steer track: a turn on level ground with a
//! mis-mounted IMU and an offset encoder, written as a real LCM event log.
//! The command's config lines, loaded by `truetrack config`, must give the
//! zeros and the factor back.

use std::path::{Path, PathBuf};
use std::process::Command;

use lcm::{LogWriter, Message};
use truetrack_core::compensation::base_speeds;
use truetrack_core::kinematics::along_track;
use truetrack_core::{ControllerConfig, Geometry};
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT, WheelStateT};
use truetrack_sim::terrain::{Bump, Side, TerrainSpec};
use truetrack_sim::{abs_end_yaw_spread, ControllerChoice, Realism, Scenario, Sim};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("truetrack-cal-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The truth behind a log.
struct Truth {
    roll_deg: f64,
    pitch_deg: f64,
    rocker_deg: f64,
    /// The track the rover turns with, m (the controller assumes
    /// `icr_expansion × track_m` = 0.836 m).
    skid_track_m: f64,
    yaw_rate: f64,
    terrain: &'static str,
    /// The true arm over the controller's (`Geometry::ORYX2`).
    arm_scale: f64,
}

/// A level rover on flat ground, mounted true, that turns as the
/// controller assumes and drives straight.
const LEVEL: Truth = Truth {
    roll_deg: 0.0,
    pitch_deg: 0.0,
    rocker_deg: 0.0,
    skid_track_m: 0.836,
    yaw_rate: 0.0,
    terrain: "flat",
    arm_scale: 1.0,
};

/// Drive the simulated rover with its base speeds and log what its
/// sensors and drives report, as the daemon's inputs.
fn write_log(path: &Path, t: &Truth, seed: u64) {
    let mut sc = Scenario::builtin(t.terrain).unwrap();
    sc.yaw_rate = t.yaw_rate;
    sc.duration_s = 12.0;
    sc.realism = Realism {
        imu_noise_deg: 0.1,
        imu_bias_deg: [t.roll_deg, t.pitch_deg],
        rocker_bits: 12,
        wheel_speed_noise_mps: 0.003,
        ..Realism::default()
    };
    sc.truth.rocker_zero_deg = Some(t.rocker_deg);
    sc.truth.skid_track_m = Some(t.skid_track_m);
    let g = Geometry::ORYX2;
    sc.truth.arm_m = Some(g.arm_m * t.arm_scale);
    write_scenario_log(path, &sc, seed);
}

/// Drive the simulated rover of `sc` with its base speeds for the
/// scenario's duration and log what its sensors and drives report.
fn write_scenario_log(path: &Path, sc: &Scenario, seed: u64) {
    let mut log = LogWriter::create(path).unwrap();
    log_drive(&mut log, sc, seed, 0);
    log.finish().unwrap();
}

/// Log one drive of `sc` into `log`, its times `t0_us` later than the
/// simulator's.
fn log_drive(log: &mut LogWriter, sc: &Scenario, seed: u64, t0_us: i64) {
    let g = Geometry::ORYX2;
    let mut sim = Sim::new(sc, g, seed).unwrap();
    let base = base_speeds(&g, sc.forward_mps, sc.yaw_rate);
    let dt = 1.0 / f64::from(sc.control_hz);
    for _ in 0..(sc.duration_s / dt).round() as u64 {
        let s = sim.sense();
        let u = s.utime + t0_us;
        let at = 1_700_000_000_000_000 + u;
        let drive = DriveCmdT {
            utime: u,
            forward_velocity: sc.forward_mps,
            yaw_rate: sc.yaw_rate,
        };
        let state = WheelStateT {
            utime: u,
            velocity: sim.measured_wheel_speeds(),
            ..WheelStateT::default()
        };
        let rocker = RockerT {
            utime: u,
            angle: s.rocker,
        };
        let imu = ImuT {
            utime: u,
            roll: s.roll,
            pitch: s.pitch,
            yaw: s.yaw,
        };
        log.write(at, "ROVER_DRIVE", &drive.encode().unwrap())
            .unwrap();
        log.write(at, "ROVER_WHEEL_STATE", &state.encode().unwrap())
            .unwrap();
        log.write(at, "ROVER_ROCKER", &rocker.encode().unwrap())
            .unwrap();
        log.write(at, "ROVER_IMU", &imu.encode().unwrap()).unwrap();
        sim.command(base);
        sim.advance(dt);
    }
}

fn truetrack(args: &[&str]) -> (String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_truetrack"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "truetrack {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    (
        String::from_utf8(o.stdout).unwrap(),
        String::from_utf8(o.stderr).unwrap(),
    )
}

/// A key's value in `truetrack config --keys` output.
fn key(keys: &str, k: &str) -> f64 {
    keys.lines()
        .find_map(|l| l.strip_prefix(&format!("{k} = ")))
        .unwrap_or_else(|| panic!("no {k}"))
        .parse()
        .unwrap()
}

#[test]
fn the_zeros_and_the_skid_steer_factor_come_back() {
    let dir = tmp("turn");
    // The encoder's quantum (12 bits) bounds how well a level rocker's
    // zero can be read.
    let quantum = 360.0 / 4096.0;
    for (seed, t) in [
        (
            1,
            Truth {
                roll_deg: 0.8,
                pitch_deg: -0.5,
                rocker_deg: 0.7,
                skid_track_m: 1.0,
                yaw_rate: 0.1,
                ..LEVEL
            },
        ),
        (
            2,
            Truth {
                roll_deg: -1.5,
                pitch_deg: 0.3,
                rocker_deg: -2.0,
                skid_track_m: 0.9,
                yaw_rate: -0.15,
                ..LEVEL
            },
        ),
    ] {
        let log = dir.join(format!("turn-{seed}.lcmlog"));
        write_log(&log, &t, seed);
        let (out, err) = truetrack(&["calibrate", log.to_str().unwrap()]);
        println!("{out}{err}");
        assert!(!err.contains("not level"), "{err}");
        let lines = out
            .split("# add to the daemon's config:\n")
            .nth(1)
            .expect("config lines");
        let cfg = dir.join(format!("cal-{seed}.toml"));
        std::fs::write(&cfg, lines).unwrap();
        let (keys, _) = truetrack(&["config", "--config", cfg.to_str().unwrap(), "--keys"]);
        let roll = key(&keys, "controller.sensors.imu_roll_offset_deg");
        let pitch = key(&keys, "controller.sensors.imu_pitch_offset_deg");
        let rocker = key(&keys, "controller.sensors.rocker_zero_deg");
        let chi = key(&keys, "controller.geometry.icr_expansion");
        // 0.1° of noise over 240 samples: a median within 0.02°.
        assert!(
            (roll - t.roll_deg).abs() < 0.02,
            "roll {roll} for {}",
            t.roll_deg
        );
        assert!(
            (pitch - t.pitch_deg).abs() < 0.02,
            "pitch {pitch} for {}",
            t.pitch_deg
        );
        assert!(
            (rocker - t.rocker_deg).abs() <= 0.5 * quantum + 1e-3,
            "rocker {rocker} for {}",
            t.rocker_deg
        );
        let want = t.skid_track_m / Geometry::ORYX2.track_m;
        assert!((chi / want - 1.0).abs() < 0.02, "χ {chi} for {want}");
    }
}

#[test]
fn a_straight_drive_gives_no_skid_steer_factor_and_rough_ground_is_flagged() {
    let dir = tmp("straight");
    let log = dir.join("straight.lcmlog");
    write_log(
        &log,
        &Truth {
            roll_deg: 0.4,
            pitch_deg: 0.2,
            ..LEVEL
        },
        3,
    );
    let (out, err) = truetrack(&["calibrate", log.to_str().unwrap()]);
    assert!(out.contains("not estimated"), "{out}");
    assert!(!out.contains("icr_expansion"), "{out}");
    assert!(!err.contains("not level"), "{err}");
    // Over the paper's trapezoid the angles are not the zeros: it says so.
    let log = dir.join("trapezoid.lcmlog");
    write_log(
        &log,
        &Truth {
            terrain: "paper-trapezoid",
            ..LEVEL
        },
        4,
    );
    let (_, err) = truetrack(&["calibrate", log.to_str().unwrap()]);
    assert!(err.contains("not level"), "{err}");
}

#[test]
fn a_log_without_sensors_is_a_clear_error() {
    let dir = tmp("empty");
    let log = dir.join("empty.lcmlog");
    let mut w = LogWriter::create(&log).unwrap();
    w.write(1, "ROVER_DRIVE", &DriveCmdT::default().encode().unwrap())
        .unwrap();
    w.finish().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_truetrack"))
        .args(["calibrate", log.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("at least 20"), "{err}");
}

/// The arm the daemon's online watch gives for the log: what `truetrack
/// replay` (the daemon's supervisor and watch over the log) says at its end.
fn online_arm(log: &Path, out: &Path) -> f64 {
    let (_, err) = truetrack(&[
        "replay",
        "--log",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    err.lines()
        .find_map(|l| l.strip_prefix("replay: the arm measured over "))
        .and_then(|l| l.split(": ").nth(1))
        .and_then(|l| l.split(' ').next())
        .unwrap_or_else(|| panic!("no arm in the replay's log: {err}"))
        .parse()
        .unwrap()
}

/// A straight drive over the 8 cm step under the right side, with the
/// rover's arm 3 % shorter or longer than the config's, or as it is, ten
/// seeds each: the arm comes back within `BOUND` % (measured: 0.18 % RMS,
/// mean +0.09 %, at worst 0.39 %), and the zeros, read off ground that
/// was not level, are printed commented out. The daemon's watch, over the
/// same log as the daemon would have stepped it, gives the arm as well,
/// within `BOUND` of the truth and `AGREE` % of the log's estimate.
#[test]
fn the_arm_comes_back_from_a_drive_over_a_step() {
    const BOUND: f64 = 1.0;
    const AGREE: f64 = 0.2;
    let dir = tmp("arm");
    let mut errors = Vec::new();
    let mut online = Vec::new();
    for scale in [0.97, 1.03, 1.0] {
        for seed in truetrack_sim::seeds::evaluation(10) {
            let log = dir.join(format!("step-{seed}.lcmlog"));
            write_log(
                &log,
                &Truth {
                    terrain: "step",
                    arm_scale: scale,
                    ..LEVEL
                },
                seed,
            );
            let (out, _) = truetrack(&["calibrate", log.to_str().unwrap()]);
            let lines = out
                .split("# add to the daemon's config:\n")
                .nth(1)
                .expect("config lines");
            assert!(
                lines.contains("# not level, not a zero: rocker_zero_deg"),
                "{lines}"
            );
            let cfg = dir.join(format!("arm-{seed}.toml"));
            std::fs::write(&cfg, lines).unwrap();
            let (keys, _) = truetrack(&["config", "--config", cfg.to_str().unwrap(), "--keys"]);
            assert_eq!(key(&keys, "controller.sensors.rocker_zero_deg"), 0.0);
            let arm = key(&keys, "controller.geometry.arm_m");
            let want = Geometry::ORYX2.arm_m * scale;
            errors.push(100.0 * (arm / want - 1.0));
            let live = online_arm(&log, &dir.join(format!("replay-{seed}.lcmlog")));
            online.push((100.0 * (live / want - 1.0), 100.0 * (live / arm - 1.0)));
        }
    }
    let n = errors.len() as f64;
    let rms = |e: &mut dyn Iterator<Item = f64>| (e.map(|e| e * e).sum::<f64>() / n).sqrt();
    let mean = errors.iter().sum::<f64>() / n;
    let worst = errors.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    println!(
        "arm error over {n} drives: {:.3} % RMS, mean {mean:+.3} %, worst {worst:.3} %: \
         {errors:.2?}",
        rms(&mut errors.iter().copied())
    );
    let worst_online = online.iter().fold(0.0f64, |a, e| a.max(e.0.abs()));
    let apart = online.iter().fold(0.0f64, |a, e| a.max(e.1.abs()));
    println!(
        "the daemon's watch: {:.3} % RMS, worst {worst_online:.3} %; at most {apart:.3} % from \
         the log's estimate: {online:.2?}",
        rms(&mut online.iter().map(|e| e.0))
    );
    assert!(worst < BOUND, "{errors:?}");
    assert!(worst_online < BOUND, "{online:?}");
    assert!(apart < AGREE, "{online:?}");
}

/// The sensors of the calibration drives: 0.1° of IMU noise, a 12-bit
/// rocker, 3 mm/s of wheel-speed noise.
fn calibration_realism() -> Realism {
    Realism {
        imu_noise_deg: 0.1,
        rocker_bits: 12,
        wheel_speed_noise_mps: 0.003,
        ..Realism::default()
    }
}

/// The sides of the crossings `truetrack calibrate` printed, in order, and
/// the arm it gives.
fn crossings_and_arm(out: &str) -> (Vec<&str>, f64) {
    let sides = out
        .lines()
        .filter_map(|l| l.strip_prefix("arm over the obstacle under the "))
        .map(|l| l.split(' ').next().unwrap())
        .collect();
    let arm = out
        .lines()
        .find_map(|l| l.strip_prefix("arm_m = "))
        .expect("an arm")
        .parse()
        .unwrap();
    (sides, arm)
}

/// Two drives in one log (a gap between them), over the step under the
/// right side and then under the left, of a rover whose arm is 3 % short:
/// two crossings, each side's, and their combination within 1 %.
#[test]
fn crossings_under_both_sides_combine() {
    let dir = tmp("both");
    let g = Geometry::ORYX2;
    let path = dir.join("both.lcmlog");
    let mut log = LogWriter::create(&path).unwrap();
    for (k, side) in [Side::Right, Side::Left].into_iter().enumerate() {
        let mut sc = Scenario::builtin("step").unwrap();
        sc.duration_s = 12.0;
        sc.terrain = TerrainSpec::Step {
            side,
            start_m: 0.5,
            height_m: 0.08,
        };
        sc.realism = calibration_realism();
        sc.truth.arm_m = Some(0.97 * g.arm_m);
        log_drive(&mut log, &sc, 1_000_040 + k as u64, 20_000_000 * k as i64);
    }
    log.finish().unwrap();
    let (out, _) = truetrack(&["calibrate", path.to_str().unwrap()]);
    println!("{out}");
    let (sides, arm) = crossings_and_arm(&out);
    assert_eq!(sides, ["right", "left"], "{out}");
    assert!(out.contains("arm over 2 crossings"), "{out}");
    assert!((arm / (0.97 * g.arm_m) - 1.0).abs() < 0.01, "{arm}");
}

/// One straight drive of a rover whose arm is 3 % long over a bump under
/// its right side and, 1.8 m later, one under its left: each is a crossing
/// of its own (the other side level beside it), and the two combine within
/// 1 %; the daemon's watch (replay) finds both as well.
#[test]
fn obstacles_under_each_side_in_one_straight_drive() {
    let dir = tmp("bumps");
    let g = Geometry::ORYX2;
    let path = dir.join("bumps.lcmlog");
    let mut sc = Scenario::builtin("step").unwrap();
    sc.duration_s = 30.0;
    let bump = |at_m| Bump {
        at_m,
        height_m: 0.06,
        width_m: 0.3,
    };
    sc.terrain = TerrainSpec::Bumps {
        left: vec![bump(2.6)],
        right: vec![bump(0.8)],
    };
    sc.realism = calibration_realism();
    sc.truth.arm_m = Some(1.03 * g.arm_m);
    write_scenario_log(&path, &sc, 1_000_050);
    let (out, _) = truetrack(&["calibrate", path.to_str().unwrap()]);
    println!("{out}");
    let (sides, arm) = crossings_and_arm(&out);
    assert_eq!(sides, ["right", "left"], "{out}");
    assert!((arm / (1.03 * g.arm_m) - 1.0).abs() < 0.01, "{arm}");
    let (_, err) = truetrack(&[
        "replay",
        "--log",
        path.to_str().unwrap(),
        "--out",
        dir.join("replay.lcmlog").to_str().unwrap(),
    ]);
    println!("{err}");
    assert!(err.contains("the arm measured over 2 crossings"), "{err}");
    let live = online_arm(&path, &dir.join("replay2.lcmlog"));
    assert!((live / arm - 1.0).abs() < 0.002, "{live} against {arm}");
}

/// A long straight drive (110 s) whose crossing of the 8 cm step comes
/// late: inside the watch's first 90 s window, and across its end (the
/// front wheel at 88 s, the rear 5 s later). The daemon's watch (replay)
/// finds it once, as the log's estimate does.
#[test]
fn a_crossing_late_in_a_long_drive_is_found_once() {
    let dir = tmp("long");
    let g = Geometry::ORYX2;
    for (k, front_s) in [80.0, 88.0].into_iter().enumerate() {
        let path = dir.join(format!("long-{k}.lcmlog"));
        let mut sc = Scenario::builtin("step").unwrap();
        sc.duration_s = 110.0;
        sc.terrain = TerrainSpec::Step {
            side: Side::Right,
            start_m: sc.forward_mps * front_s + along_track(&g, 0.0, 0.0)[0],
            height_m: 0.08,
        };
        sc.realism = calibration_realism();
        sc.truth.arm_m = Some(0.97 * g.arm_m);
        write_scenario_log(&path, &sc, 1_000_060 + k as u64);
        let (out, _) = truetrack(&["calibrate", path.to_str().unwrap()]);
        let (sides, arm) = crossings_and_arm(&out);
        assert_eq!(sides, ["right"], "{out}");
        let (_, err) = truetrack(&[
            "replay",
            "--log",
            path.to_str().unwrap(),
            "--out",
            dir.join(format!("replay-{k}.lcmlog")).to_str().unwrap(),
        ]);
        println!("front wheel at {front_s} s: calibrate {arm} m; {err}");
        assert!(err.contains("the arm measured over 1 crossing:"), "{err}");
        let live = online_arm(&path, &dir.join(format!("replay2-{k}.lcmlog")));
        assert!((arm / (0.97 * g.arm_m) - 1.0).abs() < 0.01, "{arm}");
        assert!((live / arm - 1.0).abs() < 0.002, "{live} against {arm}");
    }
}

/// Mean |end yaw| (degrees) of `sc` under `choice` over the first `n`
/// evaluation seeds, and its standard error.
fn end_yaw(sc: &Scenario, choice: ControllerChoice, n: u64) -> (f64, f64) {
    let s = abs_end_yaw_spread(sc, choice, truetrack_sim::seeds::evaluation(n)).unwrap();
    (s.mean, s.standard_error())
}

/// Model mismatch, calibrated: the rover built differently from the
/// config by ρ and ℓ ±3 %, φ ±1°, the wheel radius ±5 mm and the rocker
/// encoder's zero ±0.5°, all at once, both ways (as `tests/sim.rs`'s
/// `model_mismatch_figures`), calibrated as in the field: a straight drive
/// on level ground gives the zeros, then one over the 8 cm step under the
/// right side, with those zeros in the config, gives the arm. Calibrated,
/// the realistic trapezoid must end within 0.5° and rough ground within
/// 15 % of `off` (each with three standard errors to spare), over the
/// 200 evaluation seeds. Measured (see the printout): uncalibrated 0.753°
/// and 0.649°, 25.3 % and 22.2 % of `off`; calibrated 0.073° ± 0.004 and
/// 0.165° ± 0.007, 8.7 % ± 0.5 and 7.0 % ± 0.5.
#[test]
fn a_mismatched_rover_calibrated_over_a_step_holds_its_figures() {
    let g = Geometry::ORYX2;
    let dir = tmp("mismatch");
    for (sign, seed) in [(1.0, 1_000_020), (-1.0, 1_000_021)] {
        let truth = truetrack_sim::body::Truth::mismatch(&g, sign);
        // As in the field: the zeros from a straight drive on level
        // ground, then, with them in the config, the arm from a straight
        // drive over the step.
        let realism = Realism {
            rocker_bits: 12,
            wheel_speed_noise_mps: 0.003,
            ..Scenario::builtin("paper-trapezoid-realistic")
                .unwrap()
                .realism
        };
        let mut cfg_text = String::new();
        let mut keys = String::new();
        for (k, terrain) in ["flat", "step"].into_iter().enumerate() {
            let mut drive = Scenario::builtin(terrain).unwrap();
            drive.duration_s = 12.0;
            drive.realism = realism;
            drive.truth = truth;
            let log = dir.join(format!("{terrain}-{seed}.lcmlog"));
            write_scenario_log(&log, &drive, seed + 10 * k as u64);
            let cfg = dir.join(format!("mismatch-{seed}-{k}.toml"));
            std::fs::write(&cfg, &cfg_text).unwrap();
            let (out, err) = truetrack(&[
                "calibrate",
                log.to_str().unwrap(),
                "--config",
                cfg.to_str().unwrap(),
            ]);
            println!("{out}{err}");
            let lines = out
                .split("# add to the daemon's config:\n")
                .nth(1)
                .expect("config lines");
            // The level drive's zeros, and the step's arm after them.
            cfg_text = if k == 0 {
                lines.to_string()
            } else {
                let arm = lines
                    .lines()
                    .find(|l| l.starts_with("arm_m = "))
                    .expect("an arm");
                format!("{cfg_text}\n[controller.geometry]\n{arm}\n")
            };
            std::fs::write(&cfg, &cfg_text).unwrap();
            keys = truetrack(&["config", "--config", cfg.to_str().unwrap(), "--keys"]).0;
        }
        let mut calibrated = ControllerConfig::truetrack();
        calibrated.geometry.arm_m = key(&keys, "controller.geometry.arm_m");
        calibrated.sensors.rocker_zero_deg = key(&keys, "controller.sensors.rocker_zero_deg");
        calibrated.sensors.imu_roll_offset_deg =
            key(&keys, "controller.sensors.imu_roll_offset_deg");
        calibrated.sensors.imu_pitch_offset_deg =
            key(&keys, "controller.sensors.imu_pitch_offset_deg");
        let calibrated = ControllerChoice::Custom("calibrated", calibrated);
        let tt = ControllerChoice::Custom("truetrack", ControllerConfig::truetrack());
        let mut realistic = Scenario::builtin("paper-trapezoid-realistic").unwrap();
        realistic.truth = truth;
        let mut rough = Scenario::builtin("rough").unwrap();
        rough.truth = truth;
        let n = 200;
        let (before, before_se) = end_yaw(&realistic, tt, n);
        let (after, after_se) = end_yaw(&realistic, calibrated, n);
        let (rough_before, _) = end_yaw(&rough, tt, n);
        let (rough_after, rough_se) = end_yaw(&rough, calibrated, n);
        let (off, _) = end_yaw(&rough, ControllerChoice::Off, n);
        println!(
            "mismatch {sign:+}, arm_m {:.4} (true {:.4}), rocker zero {:+.3}°: realistic {before:.3}° ± {before_se:.3} → \
             {after:.3}° ± {after_se:.3}; rough {:.1} % → {:.1} % ± {:.1} of off ({off:.3}°)",
            key(&keys, "controller.geometry.arm_m"),
            g.arm_m * (1.0 - 0.03 * sign),
            key(&keys, "controller.sensors.rocker_zero_deg"),
            100.0 * rough_before / off,
            100.0 * rough_after / off,
            100.0 * rough_se / off
        );
        assert!(
            after + 3.0 * after_se <= 0.5,
            "{sign}: {after} ± {after_se}"
        );
        assert!(
            rough_after + 3.0 * rough_se <= 0.15 * off,
            "{sign}: {rough_after} ± {rough_se} against off {off}"
        );
    }
}
