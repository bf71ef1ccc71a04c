//! `truetrack simnode`: the simulated rover as an LCM node. It publishes
//! the IMU and rocker (and, as the operator, the drive command) at the
//! scenario's sensor rate in real time, and drives its wheels from
//! `ROVER_WHEEL_CMD` or, with `--wheel-state`, from the measured speeds on
//! `ROVER_WHEEL_STATE` (when real or emulated drives are in the loop). At
//! the end it prints the run's figures. Closing the loop on the commands,
//! it also stands in for the drives and publishes their measured speeds on
//! `ROVER_WHEEL_STATE`, as a CAN bridge would.

use std::cell::Cell;
use std::rc::Rc;
use std::time::Duration;

use anyhow::Result;
use clap::Args;
use lcm::{Channel, Lcm, DEFAULT_QUEUE};
use truetrack_core::geometry::Geometry;
use truetrack_msgs::truetrack::{DriveCmdT, GyroT, ImuT, RockerT, WheelCmdT, WheelStateT};
use truetrack_sim::{Scenario, Sim};

use super::os::{monotonic_ns, sleep_until};

#[derive(Args, Debug, Clone)]
pub struct SimNodeArgs {
    /// A built-in scenario name, or a scenario TOML file.
    #[arg(long)]
    pub scenario: String,
    /// Close the loop on the measured speeds of ROVER_WHEEL_STATE instead
    /// of the commands on ROVER_WHEEL_CMD.
    #[arg(long)]
    pub wheel_state: bool,
    /// Do not publish ROVER_DRIVE (someone else is the operator).
    #[arg(long)]
    pub no_drive: bool,
    /// LCM URL (overrides the config file's).
    #[arg(long)]
    pub lcm_url: Option<String>,
    /// A daemon config file (as `truetrack run --config`): its LCM URL and
    /// channel names are used, so the sim node talks to that daemon.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Seed for noise and random terrain.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run this many times faster than real time.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Wait this long before the first sample, s (lets the stack start).
    #[arg(long, default_value_t = 0.5)]
    pub lead_in: f64,
    /// Print the figures as JSON.
    #[arg(long)]
    pub json: bool,
    /// Be the "controller off" baseline as well: publish v_d to every wheel
    /// on ROVER_WHEEL_CMD at each step (run without `truetrack run`).
    #[arg(long)]
    pub off: bool,
}

pub fn run(a: SimNodeArgs) -> Result<()> {
    anyhow::ensure!(
        a.speed > 0.0 && a.speed <= 100.0,
        "--speed must be in (0, 100]"
    );
    let sc = Scenario::load(&a.scenario)?;
    let mut sim = Sim::new(&sc, Geometry::ORYX2, a.seed)?;
    let cfg = match &a.config {
        Some(p) => super::config::DaemonConfig::load(p)?,
        None => super::config::DaemonConfig::default(),
    };
    let ch = &cfg.channels;
    let url = a.lcm_url.clone().or(cfg.lcm_url.clone());
    let mut lcm = Lcm::new(url.as_deref())?;
    let latest: Rc<Cell<Option<[f64; 4]>>> = Rc::default();
    let l = latest.clone();
    if a.wheel_state {
        let pattern = super::io::exact_pattern(&ch.wheel_state);
        lcm.subscribe::<WheelStateT, _>(&pattern, DEFAULT_QUEUE, move |_, m| {
            if let Ok(m) = m {
                l.set(Some(m.velocity));
            }
        })?;
    } else {
        let pattern = super::io::exact_pattern(&ch.wheel_cmd);
        lcm.subscribe::<WheelCmdT, _>(&pattern, DEFAULT_QUEUE, move |_, m| {
            if let Ok(m) = m {
                l.set(Some(m.velocity));
            }
        })?;
    }
    let (imu_ch, rocker_ch, drive_ch) = (
        Channel::new(&ch.imu)?,
        Channel::new(&ch.rocker)?,
        Channel::new(&ch.drive)?,
    );
    let state_ch = Channel::new(&ch.wheel_state)?;
    let gyro_ch = Channel::new(&ch.gyro)?;
    let rate = sc.sensor_hz();
    let dt = 1.0 / f64::from(rate);
    let steps = (sc.duration_s * f64::from(rate)).round() as u64;
    let period_ns = (1e9 * dt / a.speed) as i64;
    // Sample times start at one second, on the simulator's clock.
    let epoch_us = 1_000_000;
    let mut deadline = monotonic_ns() + (a.lead_in * 1e9) as i64;
    // Before the lead-in ends, let subscribers see the operator's command.
    let cmd_ch = Channel::new(&ch.wheel_cmd)?;
    let drive = |utime: i64| DriveCmdT {
        utime,
        forward_velocity: sc.forward_mps,
        yaw_rate: sc.yaw_rate,
    };
    if !a.no_drive {
        lcm.publish_message(&drive_ch, &drive(epoch_us))?;
    }
    sleep_until(deadline);
    let mut commanded = 0u64;
    for _ in 0..steps {
        let s = sim.sense();
        let utime = epoch_us + s.utime;
        if !a.no_drive {
            lcm.publish_message(&drive_ch, &drive(utime))?;
        }
        if a.off {
            let c = WheelCmdT {
                utime,
                source_utime: utime,
                velocity: [sc.forward_mps; 4],
            };
            lcm.publish_message(&cmd_ch, &c)?;
        }
        if !a.wheel_state {
            let state = WheelStateT {
                utime,
                velocity: sim.measured_wheel_speeds(),
                ..WheelStateT::default()
            };
            lcm.publish_message(&state_ch, &state)?;
        }
        lcm.publish_message(
            &rocker_ch,
            &RockerT {
                utime,
                angle: s.rocker,
            },
        )?;
        // The gyro's rates before the IMU sample they belong to: the
        // daemon steps on the IMU sample.
        if let Some([x, y, z]) = s.rates {
            lcm.publish_message(
                &gyro_ch,
                &GyroT {
                    utime,
                    rate_x: x,
                    rate_y: y,
                    rate_z: z,
                },
            )?;
        }
        lcm.publish_message(
            &imu_ch,
            &ImuT {
                utime,
                roll: s.roll,
                pitch: s.pitch,
                yaw: s.yaw,
            },
        )?;
        deadline += period_ns;
        loop {
            let left = deadline - monotonic_ns();
            if left <= 0 {
                break;
            }
            lcm.handle_timeout(Duration::from_nanos(left as u64).max(Duration::from_millis(1)))?;
        }
        if let Some(v) = latest.get() {
            commanded += 1;
            if a.wheel_state {
                sim.set_wheel_speeds(v);
            } else {
                sim.command(v);
            }
        }
        sim.advance(dt);
    }
    let m = sim.metrics();
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "scenario": sc.name, "seed": a.seed, "steps": steps, "commanded_steps": commanded,
                "end_yaw_deg": m.end_yaw_deg, "max_abs_yaw_deg": m.max_abs_yaw_deg,
                "lateral_offset_m": m.lateral_offset_m, "distance_m": m.distance_m,
            })
        );
    } else {
        println!(
            "simnode {}: end yaw {:+.3}°, max |yaw| {:.3}°, lateral offset {:+.4} m ({commanded}/{steps} steps commanded)",
            sc.name, m.end_yaw_deg, m.max_abs_yaw_deg, m.lateral_offset_m
        );
    }
    Ok(())
}
