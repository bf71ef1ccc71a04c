//! `truetrack plot LOG [--out DIR] [--compare OTHER]`: the figures a field
//! engineer looks at first, from any truetrack log (live or simulated):
//! attitude and rocker, kinematic and pseudo-global wheel heights,
//! commanded against measured wheel velocities, yaw, the measured attitude
//! noise and the derivative's span, each side's odometry, and the status
//! flags.
//! With `--compare`, the commands of OTHER (a replay with another config,
//! say) against this log's.

use std::path::{Path, PathBuf};

use anyhow::Result;
use lcm::Message;
use plotters::prelude::{RGBColor, SeriesLabelPosition};
use truetrack_core::flags;
use truetrack_msgs::channels;
use truetrack_msgs::truetrack::{FfStatusT, ImuT, RockerT, WheelCmdT, WheelStateT};

use crate::plot::{line_chart, Series, WHEEL_COLORS};

const WHEELS: [&str; 4] = ["FL", "FR", "RL", "RR"];

/// The series of one log, times in seconds from its first event.
#[derive(Default)]
pub struct LogSeries {
    imu: Vec<(f64, ImuT)>,
    rocker: Vec<(f64, f64)>,
    status: Vec<(f64, FfStatusT)>,
    cmd: Vec<(f64, [f64; 4])>,
    state: Vec<(f64, [f64; 4])>,
}

/// Read the series of a log.
pub fn read(log: &Path) -> Result<LogSeries> {
    let mut s = LogSeries::default();
    let mut t0 = None;
    for ev in crate::logs::events(log)? {
        let t = (ev.timestamp - *t0.get_or_insert(ev.timestamp)) as f64 * 1e-6;
        match ev.channel.as_str() {
            channels::IMU => s.imu.extend(ImuT::decode(&ev.data).ok().map(|m| (t, m))),
            channels::ROCKER => s
                .rocker
                .extend(RockerT::decode(&ev.data).ok().map(|m| (t, m.angle))),
            channels::FF_STATUS => s
                .status
                .extend(FfStatusT::decode(&ev.data).ok().map(|m| (t, m))),
            channels::WHEEL_CMD => s
                .cmd
                .extend(WheelCmdT::decode(&ev.data).ok().map(|m| (t, m.velocity))),
            channels::WHEEL_STATE => s
                .state
                .extend(WheelStateT::decode(&ev.data).ok().map(|m| (t, m.velocity))),
            _ => {}
        }
    }
    Ok(s)
}

fn lighter(c: RGBColor) -> RGBColor {
    let f = |x: u8| ((u16::from(x) + 2 * 255) / 3) as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

fn per_wheel(name: &str, pts: &[(f64, [f64; 4])], light: bool, scale: f64) -> Vec<Series> {
    (0..4)
        .map(|i| Series {
            name: format!("{} {name}", WHEELS[i]),
            color: if light {
                lighter(WHEEL_COLORS[i])
            } else {
                WHEEL_COLORS[i]
            },
            points: pts.iter().map(|(t, v)| (*t, v[i] * scale)).collect(),
        })
        .collect()
}

/// Write the figures; returns the files written and the figures skipped
/// for lack of data.
pub fn plot(
    log: &Path,
    out: &Path,
    compare: Option<&Path>,
) -> Result<(Vec<PathBuf>, Vec<&'static str>)> {
    std::fs::create_dir_all(out)?;
    let s = read(log)?;
    let mut files = Vec::new();
    let mut skipped = Vec::new();
    let mut chart =
        |name: &'static str, title: &str, y: &str, series: Vec<Series>, legend| -> Result<()> {
            if series.iter().all(|x| x.points.is_empty()) {
                skipped.push(name);
                return Ok(());
            }
            let p = out.join(format!("{name}.png"));
            line_chart(&p, title, "time (s)", y, &series, legend)?;
            files.push(p);
            Ok(())
        };
    let deg = 180.0 / std::f64::consts::PI;
    chart(
        "attitude",
        "Attitude and rocker",
        "angle (deg)",
        vec![
            Series {
                name: "roll".into(),
                color: WHEEL_COLORS[0],
                points: s.imu.iter().map(|(t, m)| (*t, m.roll * deg)).collect(),
            },
            Series {
                name: "pitch".into(),
                color: WHEEL_COLORS[1],
                points: s.imu.iter().map(|(t, m)| (*t, m.pitch * deg)).collect(),
            },
            Series {
                name: "rocker".into(),
                color: WHEEL_COLORS[2],
                points: s.rocker.iter().map(|(t, a)| (*t, a * deg)).collect(),
            },
        ],
        SeriesLabelPosition::UpperRight,
    )?;
    let kin: Vec<(f64, [f64; 4])> = s
        .status
        .iter()
        .map(|(t, m)| (*t, m.kinematic_height))
        .collect();
    chart(
        "kinematic-heights",
        "Kinematic wheel heights (relative to the chassis)",
        "height (m)",
        per_wheel("", &kin, false, 1.0),
        SeriesLabelPosition::UpperRight,
    )?;
    let pseudo: Vec<(f64, [f64; 4])> = s
        .status
        .iter()
        .map(|(t, m)| (*t, m.pseudo_height))
        .collect();
    chart(
        "pseudo-heights",
        "Pseudo-global wheel heights (above the estimated ground)",
        "height (m)",
        per_wheel("", &pseudo, false, 1.0),
        SeriesLabelPosition::UpperRight,
    )?;
    let mut wheels = per_wheel("commanded", &s.cmd, false, 1.0);
    wheels.extend(per_wheel("measured", &s.state, true, 1.0));
    chart(
        "wheel-velocities",
        "Commanded (dark) and measured (light) wheel velocities",
        "wheel surface speed (m/s)",
        wheels,
        SeriesLabelPosition::UpperRight,
    )?;
    chart(
        "yaw",
        "Yaw (IMU)",
        "yaw (deg)",
        vec![Series {
            name: "yaw".into(),
            color: WHEEL_COLORS[0],
            points: s.imu.iter().map(|(t, m)| (*t, m.yaw * deg)).collect(),
        }],
        SeriesLabelPosition::UpperRight,
    )?;
    // The controller's own figures come with its steps only: the
    // supervisor's (the watchdog's, a stop, base speeds, a rejected sample,
    // the last zero) carry none.
    let none = flags::WATCHDOG | flags::STOPPED | flags::UNCOMPENSATED | flags::INPUT_REJECTED;
    let stepped: Vec<&(f64, FfStatusT)> = s
        .status
        .iter()
        .filter(|(_, m)| m.flags as u32 & none == 0)
        .collect();
    chart(
        "noise",
        "Measured attitude noise (deg RMS) and the derivative's span (s)",
        "deg, s",
        vec![
            Series {
                name: "roll/pitch noise (deg)".into(),
                color: WHEEL_COLORS[0],
                points: stepped
                    .iter()
                    .map(|(t, m)| (*t, f64::from(m.angle_noise_deg)))
                    .collect(),
            },
            Series {
                name: "derivative span (s)".into(),
                color: WHEEL_COLORS[1],
                points: stepped
                    .iter()
                    .map(|(t, m)| (*t, f64::from(m.window_s)))
                    .collect(),
            },
        ],
        SeriesLabelPosition::UpperRight,
    )?;
    chart(
        "odometry",
        "Each side's distance along the ground (slope-aware odometry)",
        "distance (m)",
        ["left", "right"]
            .iter()
            .enumerate()
            .map(|(k, name)| Series {
                name: (*name).to_string(),
                color: WHEEL_COLORS[k],
                points: stepped.iter().map(|(t, m)| (*t, m.odometry_m[k])).collect(),
            })
            .collect(),
        SeriesLabelPosition::UpperLeft,
    )?;
    let flag_series: Vec<Series> = flags::NAMES
        .iter()
        .enumerate()
        .map(|(k, (bit, name))| Series {
            name: (*name).to_string(),
            color: [
                WHEEL_COLORS[k % 4],
                lighter(WHEEL_COLORS[(k + 1) % 4]),
                RGBColor(120, 120, 120),
            ][k % 3],
            points: s
                .status
                .iter()
                .map(|(t, m)| {
                    (
                        *t,
                        k as f64 + if m.flags as u32 & bit != 0 { 0.8 } else { 0.0 },
                    )
                })
                .collect(),
        })
        .collect();
    chart(
        "flags",
        "Status flags (each line steps up while its flag is set)",
        "flag",
        flag_series,
        SeriesLabelPosition::UpperLeft,
    )?;
    if let Some(other) = compare {
        let o = read(other)?;
        let mut series = per_wheel("this log", &s.cmd, false, 1.0);
        series.extend(per_wheel(
            &format!(
                "{}",
                other
                    .file_name()
                    .map_or("other".into(), |n| n.to_string_lossy())
            ),
            &o.cmd,
            true,
            1.0,
        ));
        chart(
            "compare-commands",
            "Commanded wheel velocities: this log (dark) and the other (light)",
            "wheel surface speed (m/s)",
            series,
            SeriesLabelPosition::UpperRight,
        )?;
    }
    Ok((files, skipped))
}
