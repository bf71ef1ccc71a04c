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

use super::arrival::{ArrivalCheck, HELD_UP_NS};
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

/// A receive stamp and how to check it ([`ArrivalCheck::arrival`]).
#[derive(Debug, Clone, Copy)]
struct Stamp {
    at: i64,
    limit_ns: i64,
    held_up: bool,
}

fn decode<M: Message>(
    st: Stamp,
    data: &[u8],
    src: Source,
    make: fn(i64, M) -> Input,
    sent: fn(&M) -> i64,
    check: &mut ArrivalCheck,
) -> Input {
    match M::decode(data) {
        Ok(m) => make(check.arrival(st.at, sent(&m), st.limit_ns, st.held_up), m),
        Err(_) => Input::Undecodable(st.at, src),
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
/// channel's bytes, as the log holds them); `held_up`: read after its
/// reader was held up ([`held_up_spans`]).
pub fn to_input(
    cfg: &DaemonConfig,
    arrivals: &mut Arrivals,
    channel: &[u8],
    timestamp_us: i64,
    data: &[u8],
    held_up: bool,
) -> Option<Input> {
    let st = Stamp {
        at: timestamp_us * 1000,
        limit_ns: arrivals.limit_ns,
        held_up,
    };
    let k = &mut arrivals.checks;
    let src = source_of(cfg, channel)?;
    Some(match src {
        Source::Imu => decode::<ImuT>(st, data, src, Input::Imu, |m| m.utime, &mut k[0]),
        Source::Rocker => decode::<RockerT>(st, data, src, Input::Rocker, |m| m.utime, &mut k[1]),
        Source::Drive => decode::<DriveCmdT>(st, data, src, Input::Drive, |m| m.utime, &mut k[2]),
        Source::WheelState => {
            let make = Input::WheelState;
            decode::<WheelStateT>(st, data, src, make, |m| m.utime, &mut k[3])
        }
        Source::Gyro => decode::<GyroT>(st, data, src, Input::Gyro, |m| m.utime, &mut k[4]),
    })
}

/// Which of the daemon's inputs `channel` (as the log holds it) carries.
fn source_of(cfg: &DaemonConfig, channel: &[u8]) -> Option<Source> {
    let c = &cfg.channels;
    [
        (&c.imu, Source::Imu),
        (&c.rocker, Source::Rocker),
        (&c.drive, Source::Drive),
        (&c.wheel_state, Source::WheelState),
        (&c.gyro, Source::Gyro),
    ]
    .into_iter()
    .find_map(|(name, src)| (name.as_bytes() == channel).then_some(src))
}

/// Messages read within this of each other (µs) are one burst.
const BURST_US: i64 = 1_000;

/// The receive-stamp spans (µs, inclusive) in which a log shows its reader
/// held up: after nothing on any input channel for longer than
/// [`HELD_UP_NS`], a burst of messages read within [`BURST_US`] of each
/// other whose senders' times span more than `stale_s` (a backlog, read at
/// once). The live daemon sees its own hold-ups; a log shows them only so.
/// A lockstep simulator slower than real time leaves gaps too, but its
/// bursts are one sample's messages, of one sender time.
pub fn held_up_spans(cfg: &DaemonConfig, input: &Path) -> Result<Vec<(i64, i64)>> {
    let limit_us = (cfg.safety.stale_s * 1e6) as i64;
    let mut log = crate::logs::events(input)?;
    let mut spans = Vec::new();
    // The last input's stamp, and the burst being read: its first and
    // last stamps and its senders' earliest and latest times.
    let mut last: Option<i64> = None;
    let mut burst: Option<(i64, i64, i64, i64)> = None;
    while let Some(ev) = log.next_record() {
        let t = ev.timestamp;
        // Only a burst's messages are decoded: the rest need their stamps.
        let sent = || {
            let mut unchecked = Arrivals::new(cfg);
            to_input(cfg, &mut unchecked, ev.channel, t, ev.data, false)?.sent_us()
        };
        if let Some(b) = burst {
            if t - b.1 <= BURST_US {
                if let Some(u) = sent() {
                    burst = Some((b.0.min(t), b.1.max(t), b.2.min(u), b.3.max(u)));
                    last = Some(t);
                }
                continue;
            }
            if b.3 - b.2 > limit_us {
                spans.push((b.0, b.1));
            }
            burst = None;
        }
        if source_of(cfg, ev.channel).is_none() {
            continue;
        }
        if last.is_some_and(|l| (t - l).saturating_mul(1000) > HELD_UP_NS) {
            if let Some(u) = sent() {
                burst = Some((t, t, u, u));
            }
        }
        last = Some(t);
    }
    if let Some(b) = burst.filter(|b| b.3 - b.2 > limit_us) {
        spans.push((b.0, b.1));
    }
    Ok(spans)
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
    let held = held_up_spans(cfg, input)?;
    let mut next_held = 0;
    // Records borrowed from the (mapped) log: no copy before the output's.
    while let Some(ev) = log.next_record() {
        stats.events += 1;
        if ev.channel == cmd_ch.as_bytes() || ev.channel == st_ch.as_bytes() {
            continue;
        }
        out.write_bytes(ev.timestamp, ev.channel, ev.data)?;
        while held.get(next_held).is_some_and(|s| s.1 < ev.timestamp) {
            next_held += 1;
        }
        let held_up = held
            .get(next_held)
            .is_some_and(|s| s.0 <= ev.timestamp && ev.timestamp <= s.1);
        let Some(input) = to_input(
            cfg,
            &mut arrivals,
            ev.channel,
            ev.timestamp,
            ev.data,
            held_up,
        ) else {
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
