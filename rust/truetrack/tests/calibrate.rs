//! `truetrack calibrate` on logs of the home simulator's rover with known
//! sensor zeros and skid-steer track: a turn on level ground with a
//! mis-mounted IMU and an offset encoder, written as a real LCM event log.
//! The command's config lines, loaded by `truetrack config`, must give the
//! zeros and the factor back.

use std::path::{Path, PathBuf};
use std::process::Command;

use lcm::{LogWriter, Message};
use truetrack_core::compensation::base_speeds;
use truetrack_core::Geometry;
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT, WheelStateT};
use truetrack_sim::{Realism, Scenario, Sim};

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
    let mut sim = Sim::new(&sc, g, seed).unwrap();
    let base = base_speeds(&g, sc.forward_mps, sc.yaw_rate);
    let mut log = LogWriter::create(path).unwrap();
    let dt = 1.0 / f64::from(sc.control_hz);
    for _ in 0..(sc.duration_s / dt).round() as u64 {
        let s = sim.sense();
        let u = s.utime;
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
    log.finish().unwrap();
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
                terrain: "flat",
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
                terrain: "flat",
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
