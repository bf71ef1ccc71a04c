//! `truetrack replay`: the same supervisor, fed from an event log with no
//! threads. Arrival times are the log's receive times. The output log holds
//! every input event and the new commands and statuses (the log's own
//! outputs on those channels are dropped). Logs are read and written
//! natively (`lcm::LogReader`, `lcm::LogWriter`: liblcm's records, with no
//! system call per record).

use std::path::Path;

use anyhow::{Context, Result};
use lcm::{LogWriter, Message};
use truetrack_msgs::truetrack::{ArmEstimateT, DriveCmdT, GyroT, ImuT, RockerT, WheelStateT};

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
/// [`HELD_UP_NS`], a burst of messages read within `BURST_US` (1 ms) of each
/// other whose senders' times span more than `stale_s` (a backlog, read at
/// once). The live daemon sees its own hold-ups; a log shows them only so.
/// A lockstep simulator slower than real time leaves gaps too, but its
/// bursts are one sample's messages, of one sender time. Replay finds the
/// same spans on its way through the log (`HoldUps`); this pass over the
/// whole log is what a log that cannot be mapped gets, and their reference.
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
        let sent = || sent_us(cfg, ev.channel, t, ev.data);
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

/// An input's sender time (µs), if it is an input that has one.
fn sent_us(cfg: &DaemonConfig, channel: &[u8], t: i64, data: &[u8]) -> Option<i64> {
    let mut unchecked = Arrivals::new(cfg);
    to_input(cfg, &mut unchecked, channel, t, data, false)?.sent_us()
}

/// The spans of [`held_up_spans`], found as the replay reaches them rather
/// than in a pass of their own: the replay's records are watched for a
/// gap, and only a burst after one is read ahead, from a second reader of
/// the same mapping, to its end. The same spans as the pass over the whole
/// log wherever the log's stamps do not run backwards (a span found later
/// can only matter for a record before it whose stamp is later than the
/// span's first: a log whose clock was set back). A log that is not
/// mapped (a pipe) gets the pass.
struct HoldUps<'c> {
    cfg: &'c DaemonConfig,
    limit_us: i64,
    /// The spans found so far (or all of them, found by the pass).
    spans: Vec<(i64, i64)>,
    /// The first span not yet behind the replay.
    next: usize,
    /// The log again, for reading a burst ahead; None: the spans came
    /// from the pass.
    ahead: Option<lcm::LogReader>,
    /// The last input's stamp (µs), as the pass keeps it.
    last: Option<i64>,
    /// Records that start before this offset were read ahead, as a burst.
    burst_end: u64,
}

impl<'c> HoldUps<'c> {
    fn new(cfg: &'c DaemonConfig, input: &Path) -> Result<Self> {
        let ahead =
            lcm::LogReader::open(input).with_context(|| format!("reading {}", input.display()))?;
        let (spans, ahead) = match ahead.is_mapped() {
            true => (Vec::new(), Some(ahead)),
            false => (held_up_spans(cfg, input)?, None),
        };
        Ok(Self {
            cfg,
            limit_us: (cfg.safety.stale_s * 1e6) as i64,
            spans,
            next: 0,
            ahead,
            last: None,
            burst_end: 0,
        })
    }

    /// The record that starts at `offset` (the replay's next, in order):
    /// whether it was read after its reader was held up.
    fn see(&mut self, offset: u64, channel: &[u8], t: i64, data: &[u8]) -> bool {
        self.find(offset, channel, t, data);
        while self.spans.get(self.next).is_some_and(|s| s.1 < t) {
            self.next += 1;
        }
        self.spans
            .get(self.next)
            .is_some_and(|s| s.0 <= t && t <= s.1)
    }

    /// [`held_up_spans`]'s step for one record, the burst after a gap read
    /// ahead whole.
    fn find(&mut self, offset: u64, channel: &[u8], t: i64, data: &[u8]) {
        let cfg = self.cfg;
        let Some(ahead) = self.ahead.as_mut() else {
            return;
        };
        if offset < self.burst_end || source_of(cfg, channel).is_none() {
            return;
        }
        let gap = self
            .last
            .is_some_and(|l| (t - l).saturating_mul(1000) > HELD_UP_NS);
        let start = if gap {
            sent_us(cfg, channel, t, data)
        } else {
            None
        };
        self.last = Some(t);
        let Some(u) = start else {
            return;
        };
        // The burst, from its first record (this one) to the first record
        // read more than BURST_US after its latest stamp.
        // Should the record not read again where the replay's own reader
        // just read it, the burst is that record alone.
        let (mut b, mut last, mut end) = ((t, t, u, u), t, 0);
        if ahead.seek_mapped(offset) && matches!(ahead.next_record(), Ok(Some(_))) {
            end = u64::MAX;
            loop {
                let at = ahead.offset();
                // Damage ends the burst, as it ends the replay.
                let Ok(Some(ev)) = ahead.next_record() else {
                    break;
                };
                if ev.timestamp - b.1 > BURST_US {
                    end = at;
                    break;
                }
                if let Some(u) = sent_us(cfg, ev.channel, ev.timestamp, ev.data) {
                    let t = ev.timestamp;
                    b = (b.0.min(t), b.1.max(t), b.2.min(u), b.3.max(u));
                    last = t;
                }
            }
        }
        (self.last, self.burst_end) = (Some(last), end);
        if b.3 - b.2 > self.limit_us {
            self.spans.push((b.0, b.1));
        }
    }
}

/// Write a step's command and status, and the arm's watch's messages it
/// completed (`found`), on the command, status and arm channels `ch`.
fn write_step(
    out: &mut LogWriter,
    timestamp: i64,
    ch: [&str; 3],
    step: &Step,
    found: &[ArmEstimateT],
    buf: &mut [u8],
) -> Result<()> {
    let n = step.cmd.encode_into(buf)?;
    out.write(timestamp, ch[0], &buf[..n])?;
    let n = step.status.encode_into(buf)?;
    out.write(timestamp, ch[1], &buf[..n])?;
    write_all(out, timestamp, ch[2], found, buf)
}

/// Write each of `msgs` on `channel` at `timestamp`.
fn write_all<M: Message>(
    out: &mut LogWriter,
    timestamp: i64,
    channel: &str,
    msgs: &[M],
    buf: &mut [u8],
) -> Result<()> {
    for m in msgs {
        let n = m.encode_into(buf)?;
        out.write(timestamp, channel, &buf[..n])?;
    }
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
    replay_watched(cfg, input, output, |step| {
        if let Some(step) = step {
            on_step(step);
        }
        Vec::new()
    })
}

/// [`replay`], with the arm's watch: `on_step` is called with each step
/// and, with `None`, once after the last; the messages it returns (the
/// crossings the arm's watch completed) are written on `channels.arm`
/// after that step's status (the last ones at the last step's time). The
/// log's own messages on `channels.arm`, like its commands and statuses,
/// are the recorded daemon's, and are not copied.
pub fn replay_watched(
    cfg: &DaemonConfig,
    input: &Path,
    output: &Path,
    mut on_step: impl FnMut(Option<&Step>) -> Vec<ArmEstimateT>,
) -> Result<ReplayStats> {
    let mut sup = Supervisor::new(cfg)
        .map_err(|e| anyhow::anyhow!("invalid `controller.{}`: {}", e.key, e.reason))?;
    let mut log = crate::logs::events(input)?;
    let mut out =
        LogWriter::create(output).with_context(|| format!("writing {}", output.display()))?;
    let (cmd_ch, st_ch, arm_ch) = (
        cfg.channels.wheel_cmd.as_str(),
        cfg.channels.ff_status.as_str(),
        cfg.channels.arm.as_str(),
    );
    let outputs = [cmd_ch, st_ch, arm_ch];
    let mut last_at = 0;
    let mut stats = ReplayStats::default();
    let mut buf = [0u8; 512];
    let mut first_at: Option<i64> = None;
    let period_ns = (1e9 / cfg.trigger.rate_hz).round() as i64;
    let mut next_tick = 1i64;
    let mut arrivals = Arrivals::new(cfg);
    let mut hold_ups = HoldUps::new(cfg, input)?;
    // Records borrowed from the (mapped) log: no copy before the output's.
    loop {
        let offset = log.offset();
        let Some(ev) = log.next_record() else {
            break;
        };
        stats.events += 1;
        let held_up = hold_ups.see(offset, ev.channel, ev.timestamp, ev.data);
        let ch = ev.channel;
        if ch == cmd_ch.as_bytes() || ch == st_ch.as_bytes() || ch == arm_ch.as_bytes() {
            continue;
        }
        out.write_bytes(ev.timestamp, ev.channel, ev.data)?;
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
                    last_at = t / 1000;
                    let found = on_step(Some(&step));
                    write_step(&mut out, last_at, outputs, &step, &found, &mut buf)?;
                    stats.steps += 1;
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
            last_at = ev.timestamp;
            let found = on_step(Some(&step));
            write_step(&mut out, last_at, outputs, &step, &found, &mut buf)?;
            stats.steps += 1;
        }
    }
    write_all(&mut out, last_at, arm_ch, &on_step(None), &mut buf)?;
    stats.rejected = sup.rejected();
    out.finish()?;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use truetrack_msgs::truetrack::FfStatusT;

    /// The simulator's seeded random source, for the logs' shapes: a
    /// number in `0..n`.
    fn below(rng: &mut truetrack_sim::rng::Rng, n: u64) -> u64 {
        rng.next_u64() % n
    }

    /// A log at 20 Hz with the daemon's own outputs among the inputs, and
    /// every kind of gap: a reader held up (its backlog read at once,
    /// senders' times spanning up to 2 s), a lockstep simulator's pause
    /// (one sample's messages after it), bursts back to back, a burst at
    /// the very end, an undecodable message inside one; stamps only ever
    /// forward.
    fn write_log(path: &Path, seed: u64) -> usize {
        let rng = &mut truetrack_sim::rng::Rng::new(seed);
        let mut w = LogWriter::create(path).unwrap();
        let (mut u, mut t) = (1_000_000i64, 5_000_000i64);
        let mut n = 0;
        let mut put = |w: &mut LogWriter, t: i64, ch: &str, data: &[u8]| {
            w.write(t, ch, data).unwrap();
            n += 1;
        };
        for _ in 0..400 {
            let imu = ImuT {
                utime: u,
                ..Default::default()
            }
            .encode()
            .unwrap();
            let rocker = RockerT {
                utime: u,
                angle: 0.0,
            }
            .encode()
            .unwrap();
            match below(rng, 10) {
                // Held up: the backlog of `k` periods read within a burst.
                0 | 1 => {
                    let k = 1 + below(rng, 40) as i64;
                    t += 100_000 + below(rng, 300_000) as i64;
                    for j in 0..k {
                        let m = ImuT {
                            utime: u + j * 50_000,
                            ..Default::default()
                        };
                        put(&mut w, t, "ROVER_IMU", &m.encode().unwrap());
                        if below(rng, 4) == 0 {
                            put(
                                &mut w,
                                t + 1,
                                "ROVER_FF_STATUS",
                                &FfStatusT::default().encode().unwrap(),
                            );
                        }
                        if below(rng, 9) == 0 {
                            put(&mut w, t + 2, "ROVER_ROCKER", b"not a message");
                        }
                        // Mostly within a burst's 1 ms, now and then not.
                        t += match below(rng, 20) {
                            0 => 1_000 + below(rng, 500),
                            _ => below(rng, 900),
                        } as i64;
                    }
                    u += k * 50_000;
                    continue;
                }
                // A pause (a lockstep simulator's: one sample's messages
                // after it), about as long as a hold-up's threshold or
                // longer.
                2 => t += 140_000 + below(rng, 40_000) as i64,
                3 => t += 150_000 + below(rng, 400_000) as i64,
                _ => t += 50_000 + below(rng, 2_000) as i64,
            }
            put(&mut w, t, "ROVER_IMU", &imu);
            put(&mut w, t + 5, "ROVER_ROCKER", &rocker);
            if below(rng, 3) == 0 {
                put(&mut w, t + 900, "ROVER_WHEEL_CMD", b"out");
            }
            u += 50_000;
        }
        w.finish().unwrap();
        n
    }

    /// The records' held-up flags as the pass's spans give them.
    fn flags_from_pass(cfg: &DaemonConfig, path: &Path) -> Vec<bool> {
        let held = held_up_spans(cfg, path).unwrap();
        let mut next = 0;
        let mut log = crate::logs::events(path).unwrap();
        let mut flags = Vec::new();
        while let Some(ev) = log.next_record() {
            while held.get(next).is_some_and(|s| s.1 < ev.timestamp) {
                next += 1;
            }
            flags.push(
                held.get(next)
                    .is_some_and(|s| s.0 <= ev.timestamp && ev.timestamp <= s.1),
            );
        }
        flags
    }

    /// The same, found on the way; and the spans found.
    fn flags_on_the_way(cfg: &DaemonConfig, path: &Path) -> (Vec<bool>, Vec<(i64, i64)>) {
        let mut h = HoldUps::new(cfg, path).unwrap();
        assert!(h.ahead.is_some(), "a regular file is read mapped");
        let mut log = crate::logs::events(path).unwrap();
        let mut flags = Vec::new();
        loop {
            let at = log.offset();
            let Some(ev) = log.next_record() else {
                break;
            };
            flags.push(h.see(at, ev.channel, ev.timestamp, ev.data));
        }
        (flags, h.spans)
    }

    #[test]
    fn the_spans_found_on_the_way_are_the_passes() {
        let cfg = DaemonConfig::default();
        let dir = std::env::temp_dir().join(format!("truetrack-holdups-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("log");
        let (mut spans, mut held) = (0, 0);
        for seed in 0..40 {
            let n = write_log(&path, seed);
            let pass = flags_from_pass(&cfg, &path);
            let (found, on_the_way) = flags_on_the_way(&cfg, &path);
            assert_eq!(pass.len(), n);
            assert_eq!(
                on_the_way,
                held_up_spans(&cfg, &path).unwrap(),
                "seed {seed}"
            );
            assert_eq!(found, pass, "seed {seed}");
            spans += on_the_way.len();
            held += pass.iter().filter(|&&f| f).count();
            // Cut short inside the log: both stop at the damage alike.
            let bytes = std::fs::read(&path).unwrap();
            std::fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
            let (found, on_the_way) = flags_on_the_way(&cfg, &path);
            assert_eq!(
                on_the_way,
                held_up_spans(&cfg, &path).unwrap(),
                "seed {seed}, cut"
            );
            assert_eq!(found, flags_from_pass(&cfg, &path), "seed {seed}, cut");
        }
        // The logs have what is compared: hold-ups, and records in them.
        assert!(
            spans >= 40 && held >= 400,
            "{spans} spans, {held} records held up"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
