//! `truetrack calibrate LOG`: the sensors' zeros and the skid-steer factor
//! from a log of a drive on level ground, and the arm from a drive over an
//! obstacle.
//!
//! On level ground a rover with an averaging suspension stands level:
//! its chassis roll and pitch are zero, and so is its rocker angle. What
//! the IMU and the encoder read there is their zero: the IMU's mounting
//! roll and pitch, the encoder's offset. Each is the median over the log
//! (robust to a bump or a stop), and the spread around it says whether
//! the ground was level. While the rover turns, its yaw rate (from the
//! IMU's yaw) against the difference of its sides' wheel speeds (from
//! `wheel_state_t`, else the commanded speeds) gives the track it turns
//! with, `Δv = ω χ T`, and so the skid-steer factor `χ`
//! (`geometry.icr_expansion`): a least-squares fit of `ω` on `Δv`, since
//! the noise is in the yaw rate. A log without a turn gives no `χ`.
//!
//! A straight drive over an obstacle under one side, with level ground
//! under the other, gives the arm's length as the odometry sees it
//! ([`arm`]): the controller is run over the log, and the shift that lays
//! the rear wheel's trace of the obstacle on the front wheel's says how
//! far the wheelbase is off.

pub mod arm;
pub mod arm_watch;

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use clap::Args;
use lcm::{Event, Message as _};
use truetrack_core::compensation::base_speeds;
use truetrack_core::heading::wrap;
use truetrack_core::{Controller, Sample, StepError};
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT, WheelStateT};

use crate::daemon::config::DaemonConfig;
use arm::TURNING;

/// `truetrack calibrate` options.
#[derive(Args)]
pub struct CalibrateArgs {
    /// The log: a drive on level ground, with a turn for the skid-steer
    /// factor; or a straight drive over an obstacle under one side, for
    /// the arm.
    pub log: PathBuf,
    /// The daemon config the log was recorded with (its channels and
    /// geometry); default: the defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// What a log gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// IMU samples used.
    pub imu_samples: usize,
    /// IMU roll and pitch on level ground, rad (medians).
    pub imu_offset: [f64; 2],
    /// Robust spread (1.4826 × median absolute deviation) of roll and
    /// pitch, rad: large when the ground was not level.
    pub imu_spread: [f64; 2],
    /// Rocker samples used.
    pub rocker_samples: usize,
    /// Rocker reading with the rocker level, rad (median).
    pub rocker_zero: f64,
    /// Its spread, rad.
    pub rocker_spread: f64,
    /// The skid-steer factor and the turning intervals it was fitted
    /// over, if the log has a turn.
    pub icr_expansion: Option<(f64, usize)>,
    /// Whether the wheel speeds were measured (`wheel_state_t`) or taken
    /// from the drive commands.
    pub measured_speeds: bool,
    /// The arm, from a straight drive over an obstacle under one side.
    pub arm: Result<arm::ArmEstimate, arm::ArmError>,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Median and robust spread.
fn centre(mut v: Vec<f64>) -> (f64, f64) {
    let m = median(&mut v);
    let mut dev: Vec<f64> = v.iter().map(|x| (x - m).abs()).collect();
    (m, 1.4826 * median(&mut dev))
}

/// The newest entry at or before `t` in a time-ordered list.
fn at<T: Copy>(list: &[(i64, T)], t: i64) -> Option<T> {
    let k = list.partition_point(|(u, _)| *u <= t);
    (k > 0).then(|| list[k - 1].1)
}

/// Yaw rates are fitted over intervals this long, µs: long enough that
/// the IMU's yaw noise averages out, short against a turn.
const INTERVAL_US: i64 = 500_000;

/// Estimate from a log's events.
pub fn estimate(
    cfg: &DaemonConfig,
    events: &mut dyn FnMut(&mut Event) -> bool,
) -> Result<Calibration> {
    let c = &cfg.channels;
    let mut imu: Vec<(i64, [f64; 3])> = Vec::new();
    let mut rocker: Vec<(i64, f64)> = Vec::new();
    let mut drive: Vec<(i64, [f64; 2])> = Vec::new();
    let mut wheels: Vec<(i64, [f64; 4])> = Vec::new();
    let mut ev = Event {
        eventnum: 0,
        timestamp: 0,
        channel: String::new(),
        data: Vec::new(),
    };
    let mut bad = 0usize;
    while events(&mut ev) {
        if ev.channel == c.imu {
            match ImuT::decode(&ev.data) {
                Ok(m) if m.roll.is_finite() && m.pitch.is_finite() && m.yaw.is_finite() => {
                    imu.push((m.utime, [m.roll, m.pitch, m.yaw]))
                }
                _ => bad += 1,
            }
        } else if ev.channel == c.rocker {
            match RockerT::decode(&ev.data) {
                Ok(m) if m.angle.is_finite() => rocker.push((m.utime, m.angle)),
                _ => bad += 1,
            }
        } else if ev.channel == c.drive {
            match DriveCmdT::decode(&ev.data) {
                Ok(m) if m.forward_velocity.is_finite() && m.yaw_rate.is_finite() => {
                    drive.push((m.utime, [m.forward_velocity, m.yaw_rate]))
                }
                _ => bad += 1,
            }
        } else if ev.channel == c.wheel_state {
            match WheelStateT::decode(&ev.data) {
                Ok(m) if m.velocity.iter().all(|v| v.is_finite()) => {
                    wheels.push((m.utime, m.velocity))
                }
                _ => bad += 1,
            }
        }
    }
    if bad > 0 {
        eprintln!(
            "truetrack calibrate: {bad} messages that did not decode or were not finite, skipped"
        );
    }
    if imu.len() < 20 || rocker.len() < 20 {
        bail!(
            "the log has {} IMU and {} rocker samples on {} and {}: at least 20 of each are needed",
            imu.len(),
            rocker.len(),
            c.imu,
            c.rocker
        );
    }
    drive.sort_by_key(|e| e.0);
    wheels.sort_by_key(|e| e.0);
    imu.sort_by_key(|e| e.0);
    rocker.sort_by_key(|e| e.0);
    let (roll, roll_s) = centre(imu.iter().map(|e| e.1[0]).collect());
    let (pitch, pitch_s) = centre(imu.iter().map(|e| e.1[1]).collect());
    let rocker_samples = rocker.len();
    let (rocker_zero, rocker_spread) = centre(rocker.iter().map(|e| e.1).collect());
    // The skid-steer factor over turning intervals.
    let g = &cfg.controller.geometry;
    let measured = !wheels.is_empty();
    let side_diff = |t: i64| -> Option<f64> {
        if measured {
            at(&wheels, t).map(|v| 0.5 * (v[1] + v[3]) - 0.5 * (v[0] + v[2]))
        } else {
            at(&drive, t).map(|[f, w]| {
                let b = base_speeds(g, f, w);
                b[1] - b[0]
            })
        }
    };
    let (mut swd, mut sdd, mut n) = (0.0, 0.0, 0usize);
    let mut k = 0;
    while k < imu.len() {
        let (t0, a) = imu[k];
        let Some(j) = (k + 1..imu.len()).find(|&j| imu[j].0 - t0 >= INTERVAL_US) else {
            break;
        };
        let (t1, b) = imu[j];
        let turning = at(&drive, t0).is_some_and(|[_, w]| w.abs() > TURNING)
            && at(&drive, t1).is_some_and(|[_, w]| w.abs() > TURNING);
        if turning {
            // The mean side difference over the interval, from its samples.
            let diffs: Vec<f64> = imu[k..=j].iter().filter_map(|e| side_diff(e.0)).collect();
            if !diffs.is_empty() {
                let d = diffs.iter().sum::<f64>() / diffs.len() as f64;
                let w = wrap(b[2] - a[2]) / ((t1 - t0) as f64 * 1e-6);
                swd += w * d;
                sdd += d * d;
                n += 1;
            }
        }
        k = j;
    }
    // ω = Δv / (χ T): the fit gives 1 / (χ T).
    let icr = (n >= 2 && swd.abs() > 0.0).then(|| (sdd / (swd * g.track_m), n));
    let steps = drive_steps(cfg, &imu, &rocker, &drive, &wheels)?;
    let arm = arm::estimate(g, &steps);
    Ok(Calibration {
        imu_samples: imu.len(),
        imu_offset: [roll, pitch],
        imu_spread: [roll_s, pitch_s],
        rocker_samples,
        rocker_zero,
        rocker_spread,
        icr_expansion: icr,
        measured_speeds: measured,
        arm,
    })
}

/// The controller (the config's, its zeros taken off) run over the log's
/// IMU samples, each with the newest rocker, drive and wheel-speed
/// messages: the steps of the straight forward drive (no turn commanded),
/// for the arm.
fn drive_steps(
    cfg: &DaemonConfig,
    imu: &[(i64, [f64; 3])],
    rocker: &[(i64, f64)],
    drive: &[(i64, [f64; 2])],
    wheels: &[(i64, [f64; 4])],
) -> Result<Vec<arm::DriveStep>> {
    let mut ctl = Controller::new(cfg.controller)
        .map_err(|e| anyhow::anyhow!("invalid `controller.{}`: {}", e.key, e.reason))?;
    let mut steps = Vec::with_capacity(imu.len());
    let mut unwrapped: Option<(f64, f64)> = None;
    // A turn, a stop, reversing or a gap ends a straight stretch (a
    // rejected sample does not).
    let (mut stretch, mut open) = (0u32, false);
    for &(t, [roll, pitch, yaw]) in imu {
        let turned = arm::unwrap_yaw(&mut unwrapped, yaw);
        let (Some(angle), Some([forward, yaw_rate])) = (at(rocker, t), at(drive, t)) else {
            continue;
        };
        if let Some(v) = at(wheels, t) {
            ctl.set_measured_wheel_speeds(v);
        }
        let sample = Sample {
            utime: t,
            roll,
            pitch,
            rocker: angle,
            forward,
            yaw_rate,
            yaw: Some(yaw),
        };
        match ctl.step(&sample) {
            Ok(o) if forward > 0.0 && yaw_rate.abs() <= TURNING => {
                open = true;
                steps.push(arm::DriveStep {
                    odometry_m: o.odometry_m,
                    height_m: o.kinematic_height,
                    pitch: o.attitude[1],
                    rocker: angle - ctl.rocker_zero_deg().to_radians(),
                    yaw: turned,
                    stretch,
                })
            }
            Ok(_) => stretch += u32::from(std::mem::take(&mut open)),
            Err(StepError::Gap { .. }) => {
                stretch += u32::from(std::mem::take(&mut open));
                ctl.reset()
            }
            Err(_) => {}
        }
    }
    Ok(steps)
}

/// Estimate from the log at `path`.
pub fn estimate_log(cfg: &DaemonConfig, path: &Path) -> Result<Calibration> {
    let mut events = crate::logs::events(path)?;
    estimate(cfg, &mut |ev| events.read_into(ev))
}

/// A spread above this says the ground was not level, rad (1°).
const LEVEL: f64 = 0.0175;

/// The arm's line is printed when its standard error is within this share
/// of it.
pub const ARM_SE: f64 = 0.005;

/// Crossings whose arms differ by more than this share are warned of.
const ARM_AGREE: f64 = 0.01;

/// Run the command: print the estimates, the config lines and warnings.
pub fn run(a: CalibrateArgs) -> Result<()> {
    let cfg = match &a.config {
        Some(p) => DaemonConfig::load(p)?,
        None => DaemonConfig::default(),
    };
    let cal = estimate_log(&cfg, &a.log)?;
    let deg = f64::to_degrees;
    println!(
        "truetrack calibrate: {} IMU and {} rocker samples from {}",
        cal.imu_samples,
        cal.rocker_samples,
        a.log.display()
    );
    println!(
        "IMU on level ground: roll {:+.3}° (spread {:.3}°), pitch {:+.3}° (spread {:.3}°)",
        deg(cal.imu_offset[0]),
        deg(cal.imu_spread[0]),
        deg(cal.imu_offset[1]),
        deg(cal.imu_spread[1])
    );
    println!(
        "rocker with the rocker level: {:+.3}° (spread {:.3}°)",
        deg(cal.rocker_zero),
        deg(cal.rocker_spread)
    );
    let spread = cal.imu_spread[0]
        .max(cal.imu_spread[1])
        .max(cal.rocker_spread);
    // A drive over an obstacle (the arm's) can hold the rover tilted for
    // most of the log with little spread: not level either.
    let obstacle = matches!(
        cal.arm,
        Ok(_)
            | Err(arm::ArmError::NoMatch { .. }
                | arm::ArmError::Unfinished { .. }
                | arm::ArmError::Gentle { .. })
    );
    let level = spread <= LEVEL && !obstacle;
    if spread > LEVEL {
        eprintln!(
            "truetrack calibrate: warning: the angles spread by {:.2}°: the ground was not level, \
             and the zeros are only as good as that",
            deg(spread)
        );
    } else if obstacle {
        eprintln!(
            "truetrack calibrate: warning: the drive crossed an obstacle under one side: the \
             ground was not level, and the angles are not the zeros"
        );
    }
    match cal.icr_expansion {
        Some((chi, n)) => println!(
            "skid-steer factor: {chi:.3} over {n} turning intervals of {} s ({} wheel speeds)",
            INTERVAL_US as f64 * 1e-6,
            if cal.measured_speeds {
                "measured"
            } else {
                "commanded"
            }
        ),
        None => println!(
            "skid-steer factor: not estimated (no turn in the log: drive a turn on level ground)"
        ),
    }
    let g = &cfg.controller.geometry;
    let mut arm_line = None;
    match &cal.arm {
        Ok(a) => {
            for c in &a.crossings {
                println!(
                    "arm over the obstacle under the {} side ({:.3} m of relief, {} rear-wheel \
                     samples matched): the rear wheel met the front wheel's ground {:+.1} mm (± {:.1}) \
                     past the geometry's {:.1} mm wheelbase (traces within {:.1} mm RMS): arm_m \
                     {:.4} m against {:.4} m ({:+.2} %)",
                    ["left", "right"][c.side],
                    c.relief_m,
                    c.matched,
                    c.shift_m * 1e3,
                    c.shift_se_m * 1e3,
                    c.wheelbase_m * 1e3,
                    c.residual_m * 1e3,
                    c.arm_m,
                    g.arm_m,
                    100.0 * (c.arm_m / g.arm_m - 1.0)
                );
            }
            let (lo, hi) = a.crossings.iter().fold((f64::MAX, f64::MIN), |(l, h), c| {
                (l.min(c.arm_m), h.max(c.arm_m))
            });
            if a.crossings.len() > 1 {
                println!(
                    "arm over {} crossings: {:.4} m ± {:.4} (the crossings {:.4}-{:.4} m)",
                    a.crossings.len(),
                    a.arm_m,
                    a.arm_se_m,
                    lo,
                    hi
                );
                if hi - lo > ARM_AGREE * a.arm_m {
                    eprintln!(
                        "truetrack calibrate: warning: the crossings' arms differ by {:.1} %, more \
                         than {} %: wheels that slip over the obstacle shorten or stretch the \
                         odometry; check the arm with a tape",
                        100.0 * (hi - lo) / a.arm_m,
                        100.0 * ARM_AGREE
                    );
                }
            }
            if a.arm_se_m <= ARM_SE * a.arm_m {
                arm_line = Some(a.arm_m);
            } else {
                eprintln!(
                    "truetrack calibrate: warning: the arm is uncertain by {:.1} mm, more than {} %: \
                     drive over the obstacle again, straight and slowly",
                    a.arm_se_m * 1e3,
                    100.0 * ARM_SE
                );
            }
        }
        Err(e) => println!(
            "arm: not estimated ({e}: drive straight over an obstacle, a board or a ramp 3 cm or \
             more, under one side only)"
        ),
    }
    println!();
    println!("# add to the daemon's config:");
    // Zeros read off ground that was not level are not zeros.
    let mark = if !level {
        "# not level, not a zero: "
    } else {
        ""
    };
    println!("[controller.sensors]");
    println!("{mark}imu_roll_offset_deg = {:.3}", deg(cal.imu_offset[0]));
    println!("{mark}imu_pitch_offset_deg = {:.3}", deg(cal.imu_offset[1]));
    println!("{mark}rocker_zero_deg = {:.3}", deg(cal.rocker_zero));
    let mut geometry = Vec::new();
    if let Some((chi, _)) = cal.icr_expansion {
        if (1.0..=3.0).contains(&chi) {
            geometry.push(format!("icr_expansion = {chi:.3}"));
        } else {
            eprintln!(
                "truetrack calibrate: warning: a skid-steer factor of {chi:.3} is outside [1, 3] \
                 (geometry.icr_expansion's range): check the turn and the wheel speeds"
            );
        }
    }
    if let Some(arm) = arm_line {
        geometry.push(format!("arm_m = {arm:.4}"));
    }
    if !geometry.is_empty() {
        println!();
        println!("[controller.geometry]");
        for l in geometry {
            println!("{l}");
        }
    }
    Ok(())
}
