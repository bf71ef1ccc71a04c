//! `truetrack replay`: the same supervisor, fed from an event log with no
//! threads. Arrival times are the log's receive times. The output log holds
//! every input event and the new commands and statuses (the log's own
//! outputs on those channels are dropped). Logs are read and written
//! natively (`lcm::LogReader`, `lcm::LogWriter`: liblcm's records, with no
//! system call per record).

use std::path::Path;

use anyhow::{Context, Result};
use lcm::{LogWriter, Message};
use truetrack_msgs::truetrack::{DriveCmdT, GyroT, ImuT, RockerT, WheelStateT};

use super::arrival::ArrivalCheck;
use super::config::{DaemonConfig, TriggerMode};
use super::os::monotonic_ns;
use super::supervisor::{Input, Source, Step, Supervisor};

/// What a replay did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReplayStats {
    /// Events read.
    pub events: u64,
    /// Steps computed.
    pub steps: u64,
    /// Inputs rejected.
    pub rejected: i64,
}

fn decode<M: Message>(
    at: i64,
    data: &[u8],
    src: Source,
    make: fn(i64, M) -> Input,
    sent: fn(&M) -> i64,
    check: &mut ArrivalCheck,
    limit_ns: i64,
) -> Input {
    match M::decode(data) {
        Ok(m) => make(check.arrival(at, sent(&m), limit_ns), m),
        Err(_) => Input::Undecodable(at, src),
    }
}

/// The receive stamps of each input channel, checked against their
/// senders' clocks as the live daemon checks them ([`ArrivalCheck`]).
#[derive(Debug, Clone, Default)]
pub struct Arrivals {
    checks: [ArrivalCheck; 5],
    limit_ns: i64,
}

impl Arrivals {
    /// The checks `cfg`'s daemon makes.
    pub fn new(cfg: &DaemonConfig) -> Self {
        Self {
            checks: [ArrivalCheck::new(); 5],
            limit_ns: (cfg.safety.stale_s * 1e9) as i64,
        }
    }
}

/// Turn one log event into an input, if it is on an input channel (the
/// channel's bytes, as the log holds them).
pub fn to_input(
    cfg: &DaemonConfig,
    arrivals: &mut Arrivals,
    channel: &[u8],
    timestamp_us: i64,
    data: &[u8],
) -> Option<Input> {
    let at = timestamp_us * 1000;
    let c = &cfg.channels;
    let (k, l) = (&mut arrivals.checks, arrivals.limit_ns);
    Some(if channel == c.imu.as_bytes() {
        decode::<ImuT>(at, data, Source::Imu, Input::Imu, |m| m.utime, &mut k[0], l)
    } else if channel == c.rocker.as_bytes() {
        decode::<RockerT>(
            at,
            data,
            Source::Rocker,
            Input::Rocker,
            |m| m.utime,
            &mut k[1],
            l,
        )
    } else if channel == c.drive.as_bytes() {
        decode::<DriveCmdT>(
            at,
            data,
            Source::Drive,
            Input::Drive,
            |m| m.utime,
            &mut k[2],
            l,
        )
    } else if channel == c.wheel_state.as_bytes() {
        let make = Input::WheelState;
        decode::<WheelStateT>(
            at,
            data,
            Source::WheelState,
            make,
            |m| m.utime,
            &mut k[3],
            l,
        )
    } else if channel == c.gyro.as_bytes() {
        decode::<GyroT>(
            at,
            data,
            Source::Gyro,
            Input::Gyro,
            |m| m.utime,
            &mut k[4],
            l,
        )
    } else {
        return None;
    })
}

fn write_step(
    out: &mut LogWriter,
    timestamp: i64,
    cmd_ch: &str,
    st_ch: &str,
    step: &Step,
    buf: &mut [u8],
) -> Result<()> {
    let n = step.cmd.encode_into(buf)?;
    out.write(timestamp, cmd_ch, &buf[..n])?;
    let n = step.status.encode_into(buf)?;
    out.write(timestamp, st_ch, &buf[..n])?;
    Ok(())
}

/// Replay `input` into `output`, calling `on_step` with each step. With
/// the sensor trigger, the watchdog's steps (the IMU quiet for `stale_s`)
/// are replayed at the times they fall due; the live daemon makes them a
/// little later (its wake-up), so a log that crosses the threshold replays
/// those steps, and the guard's ramp after them, only approximately. A
/// timer-trigger config replays ticks at its rate on the log's clock.
pub fn replay(
    cfg: &DaemonConfig,
    input: &Path,
    output: &Path,
    mut on_step: impl FnMut(&Step),
) -> Result<ReplayStats> {
    let mut sup = Supervisor::new(cfg)
        .map_err(|e| anyhow::anyhow!("invalid `controller.{}`: {}", e.key, e.reason))?;
    let mut log = crate::logs::events(input)?;
    let mut out =
        LogWriter::create(output).with_context(|| format!("writing {}", output.display()))?;
    let (cmd_ch, st_ch) = (
        cfg.channels.wheel_cmd.as_str(),
        cfg.channels.ff_status.as_str(),
    );
    let mut stats = ReplayStats::default();
    let mut buf = [0u8; 512];
    let mut first_at: Option<i64> = None;
    let period_ns = (1e9 / cfg.trigger.rate_hz).round() as i64;
    let mut next_tick = 1i64;
    let mut arrivals = Arrivals::new(cfg);
    // Records borrowed from the (mapped) log: no copy before the output's.
    while let Some(ev) = log.next_record() {
        stats.events += 1;
        if ev.channel == cmd_ch.as_bytes() || ev.channel == st_ch.as_bytes() {
            continue;
        }
        out.write_bytes(ev.timestamp, ev.channel, ev.data)?;
        let Some(input) = to_input(cfg, &mut arrivals, ev.channel, ev.timestamp, ev.data) else {
            continue;
        };
        // What the live daemon's own clock would have done before this
        // input: the watchdog's steps (sensor trigger, the IMU quiet for
        // `stale_s`) when they fall due, or the timer's ticks.
        let at = ev.timestamp * 1000;
        let first = *first_at.get_or_insert(at);
        loop {
            let t = match cfg.trigger.mode {
                TriggerMode::Sensor => match sup.watchdog_due().filter(|&d| d <= at) {
                    Some(due) => due.max(first),
                    None => break,
                },
                TriggerMode::Timer => {
                    let t = first + next_tick * period_ns;
                    if t > at {
                        break;
                    }
                    next_tick += 1;
                    t
                }
            };
            let input = match cfg.trigger.mode {
                TriggerMode::Sensor => Input::Watchdog(t),
                TriggerMode::Timer => Input::Tick(t),
            };
            match sup.input(&input) {
                Some(step) => {
                    write_step(&mut out, t / 1000, cmd_ch, st_ch, &step, &mut buf)?;
                    stats.steps += 1;
                    on_step(&step);
                }
                None if cfg.trigger.mode == TriggerMode::Sensor => break,
                None => {}
            }
        }
        // A sample that waited longer than `stale_s` (its sender's clock
        // says) is taken without a step, as the RT thread takes it.
        if sup.is_late(&input, at) {
            sup.absorb(&input);
            continue;
        }
        // Only an IMU sample steps (the others are stored): the clock is
        // read for those alone, two reads per step rather than per event.
        let t0 = if matches!(input, Input::Imu(..)) {
            monotonic_ns()
        } else {
            0
        };
        if let Some(mut step) = sup.input(&input) {
            step.status.compute_time_us = ((monotonic_ns() - t0) as f64 * 1e-3) as f32;
            write_step(&mut out, ev.timestamp, cmd_ch, st_ch, &step, &mut buf)?;
            stats.steps += 1;
            on_step(&step);
        }
    }
    stats.rejected = sup.rejected();
    out.finish()?;
    Ok(stats)
}
