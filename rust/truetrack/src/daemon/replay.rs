//! `truetrack replay`: the same supervisor, fed from an event log with no
//! threads. Arrival times are the log's receive times. The output log holds
//! every input event and the new commands and statuses (the log's own
//! outputs on those channels are dropped).

use std::path::Path;

use anyhow::{Context, Result};
use lcm::{EventLog, Message, Mode};
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT, WheelStateT};

use super::config::DaemonConfig;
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

fn decode<M: Message>(at: i64, data: &[u8], src: Source, make: fn(i64, M) -> Input) -> Input {
    match M::decode(data) {
        Ok(m) => make(at, m),
        Err(_) => Input::Undecodable(at, src),
    }
}

/// Turn one log event into an input, if it is on an input channel.
pub fn to_input(
    cfg: &DaemonConfig,
    channel: &str,
    timestamp_us: i64,
    data: &[u8],
) -> Option<Input> {
    let at = timestamp_us * 1000;
    let c = &cfg.channels;
    Some(if channel == c.imu {
        decode::<ImuT>(at, data, Source::Imu, Input::Imu)
    } else if channel == c.rocker {
        decode::<RockerT>(at, data, Source::Rocker, Input::Rocker)
    } else if channel == c.drive {
        decode::<DriveCmdT>(at, data, Source::Drive, Input::Drive)
    } else if channel == c.wheel_state {
        decode::<WheelStateT>(at, data, Source::WheelState, Input::WheelState)
    } else {
        return None;
    })
}

/// Replay `input` into `output`; `progress` is called with (bytes read
/// so far) now and then, for a progress bar.
pub fn replay(
    cfg: &DaemonConfig,
    input: &Path,
    output: &Path,
    mut on_step: impl FnMut(&Step),
) -> Result<ReplayStats> {
    let mut sup = Supervisor::new(cfg)
        .map_err(|e| anyhow::anyhow!("invalid `controller.{}`: {}", e.key, e.reason))?;
    let log = EventLog::open(input, Mode::Read)
        .with_context(|| format!("reading {}", input.display()))?;
    let mut out = EventLog::open(output, Mode::Write)
        .with_context(|| format!("writing {}", output.display()))?;
    let (cmd_ch, st_ch) = (
        cfg.channels.wheel_cmd.as_str(),
        cfg.channels.ff_status.as_str(),
    );
    let mut stats = ReplayStats::default();
    let mut buf = [0u8; 512];
    for ev in log {
        stats.events += 1;
        if ev.channel == cmd_ch || ev.channel == st_ch {
            continue;
        }
        out.write(ev.timestamp, &ev.channel, &ev.data)?;
        let Some(input) = to_input(cfg, &ev.channel, ev.timestamp, &ev.data) else {
            continue;
        };
        let t0 = monotonic_ns();
        if let Some(mut step) = sup.input(&input) {
            step.status.compute_time_us = ((monotonic_ns() - t0) as f64 * 1e-3) as f32;
            let n = step.cmd.encode_into(&mut buf)?;
            out.write(ev.timestamp, cmd_ch, &buf[..n])?;
            let n = step.status.encode_into(&mut buf)?;
            out.write(ev.timestamp, st_ch, &buf[..n])?;
            stats.steps += 1;
            on_step(&step);
        }
    }
    stats.rejected = sup.rejected();
    Ok(stats)
}
