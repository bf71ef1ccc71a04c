//! `truetrack calibrate LOG`: the sensors' zeros and the skid-steer factor
//! from a log of a drive on level ground.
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

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use clap::Args;
use lcm::{Event, Message as _};
use truetrack_core::compensation::base_speeds;
use truetrack_core::heading::wrap;
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT, WheelStateT};

use crate::daemon::config::DaemonConfig;

/// `truetrack calibrate` options.
#[derive(Args)]
pub struct CalibrateArgs {
    /// The log: a drive on level ground, with a turn for the skid-steer
    /// factor.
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

/// A commanded yaw rate above this is a turn, rad/s.
const TURNING: f64 = 0.02;

/// Estimate from a log's events.
pub fn estimate(
    cfg: &DaemonConfig,
    events: &mut dyn FnMut(&mut Event) -> bool,
) -> Result<Calibration> {
    let c = &cfg.channels;
    let mut imu: Vec<(i64, [f64; 3])> = Vec::new();
    let mut rocker: Vec<f64> = Vec::new();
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
                Ok(m) if m.angle.is_finite() => rocker.push(m.angle),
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
    let (roll, roll_s) = centre(imu.iter().map(|e| e.1[0]).collect());
    let (pitch, pitch_s) = centre(imu.iter().map(|e| e.1[1]).collect());
    let rocker_samples = rocker.len();
    let (rocker_zero, rocker_spread) = centre(rocker);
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
    Ok(Calibration {
        imu_samples: imu.len(),
        imu_offset: [roll, pitch],
        imu_spread: [roll_s, pitch_s],
        rocker_samples,
        rocker_zero,
        rocker_spread,
        icr_expansion: icr,
        measured_speeds: measured,
    })
}

/// Estimate from the log at `path`.
pub fn estimate_log(cfg: &DaemonConfig, path: &Path) -> Result<Calibration> {
    let mut events = crate::logs::events(path)?;
    estimate(cfg, &mut |ev| events.read_into(ev))
}

/// A spread above this says the ground was not level, rad (1°).
const LEVEL: f64 = 0.0175;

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
    if spread > LEVEL {
        eprintln!(
            "truetrack calibrate: warning: the angles spread by {:.2}°: the ground was not level, \
             and the zeros are only as good as that",
            deg(spread)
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
    println!();
    println!("# add to the daemon's config:");
    println!("[controller.sensors]");
    println!("imu_roll_offset_deg = {:.3}", deg(cal.imu_offset[0]));
    println!("imu_pitch_offset_deg = {:.3}", deg(cal.imu_offset[1]));
    println!("rocker_zero_deg = {:.3}", deg(cal.rocker_zero));
    if let Some((chi, _)) = cal.icr_expansion {
        if (1.0..=3.0).contains(&chi) {
            println!();
            println!("[controller.geometry]");
            println!("icr_expansion = {chi:.3}");
        } else {
            eprintln!(
                "truetrack calibrate: warning: a skid-steer factor of {chi:.3} is outside [1, 3] \
                 (geometry.icr_expansion's range): check the turn and the wheel speeds"
            );
        }
    }
    Ok(())
}
