//! A daemon stopped for 2 s (SIGSTOP, a paused VM), replayed from a log of
//! what it read: while it was stopped the planner sent one last drive
//! command and went quiet, and the sensors went on. liblcm can stamp a
//! message that waited in the socket with the time it was read, so the
//! last command's receive stamp says it came at the end of the stall. Its
//! sender's clock says it came 50 ms after the one before: the daemon
//! takes that, the command has timed out, and the rover stays stopped. The
//! same log with a planner still sending after the stall drives on.

use std::path::{Path, PathBuf};

use lcm::{LogWriter, Message};
use truetrack::daemon::config::DaemonConfig;
use truetrack::daemon::replay::replay;
use truetrack_core::flags;
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT};

/// The rover's speed, m/s.
const V: f64 = 0.13;
/// The sensors' and the planner's period, µs.
const PERIOD: i64 = 50_000;
/// The stall, µs.
const STALL: i64 = 2_000_000;

/// A step replayed: its sample time (µs), command and flags.
#[derive(Debug)]
struct Cmd {
    utime: i64,
    v: [f64; 4],
    flags: u32,
}

impl Cmd {
    fn moving(&self) -> bool {
        self.v.iter().any(|v| *v != 0.0)
    }
}

struct Log {
    out: LogWriter,
}

impl Log {
    fn put<M: Message>(&mut self, recv_us: i64, channel: &str, m: &M) {
        self.out
            .write(recv_us, channel, &m.encode().unwrap())
            .unwrap();
    }
    /// One period's sensors, sent at `utime` and received at `recv_us`.
    fn sensors(&mut self, utime: i64, recv_us: i64) {
        let x = utime as f64 * 1e-6;
        self.put(
            recv_us,
            "ROVER_IMU",
            &ImuT {
                utime,
                roll: 0.0,
                pitch: 0.02 * (x * 1.3).sin(),
                yaw: 0.0,
            },
        );
        self.put(recv_us + 1, "ROVER_ROCKER", &RockerT { utime, angle: 0.0 });
    }
    fn drive(&mut self, utime: i64, recv_us: i64) {
        self.put(
            recv_us,
            "ROVER_DRIVE",
            &DriveCmdT {
                utime,
                forward_velocity: V,
                yaw_rate: 0.0,
            },
        );
    }
}

/// Write the log: 2 s of driving, then the stall and what was read after
/// it (each message 100 µs after it was sent, except those the stall held:
/// all read, and stamped, at its end), then 1 s more of sensors, with the
/// planner still sending if `planner_after`.
fn write_log(path: &Path, planner_after: bool) {
    let mut log = Log {
        out: LogWriter::create(path).unwrap(),
    };
    let t0 = 10_000_000;
    let mut u = t0;
    while u < t0 + 2_000_000 {
        log.drive(u, u + 100);
        log.sensors(u, u + 110);
        u += PERIOD;
    }
    let stop = u;
    let resume = stop + STALL;
    // Held by the stall: read at `resume`, in the order sent, 10 µs apart.
    let mut read = resume;
    let mut stamp = || {
        read += 10;
        read
    };
    log.drive(u, stamp());
    while u < resume {
        let at = stamp();
        log.sensors(u, at);
        u += PERIOD;
    }
    while u < resume + 1_000_000 {
        if planner_after {
            log.drive(u, u + 100);
        }
        log.sensors(u, u + 110);
        u += PERIOD;
    }
    log.out.finish().unwrap();
}

fn run(name: &str, planner_after: bool) -> Vec<Cmd> {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("replay_stall");
    std::fs::create_dir_all(&dir).unwrap();
    let (input, output) = (
        dir.join(format!("{name}.lcmlog")),
        dir.join(format!("{name}-out.lcmlog")),
    );
    write_log(&input, planner_after);
    let mut cmds = Vec::new();
    replay(&DaemonConfig::default(), &input, &output, |s| {
        cmds.push(Cmd {
            utime: s.cmd.utime,
            v: s.cmd.velocity,
            flags: s.status.flags as u32,
        })
    })
    .unwrap();
    cmds
}

/// The steps on samples read after the stall. (Replay also steps the
/// watchdog through the stall, as a daemon that had kept running would:
/// base speeds while the command is fresh, then zero. The stopped daemon
/// made none of those.)
fn after_stall(cmds: &[Cmd]) -> Vec<&Cmd> {
    let stop = 10_000_000 + 2_000_000;
    cmds.iter()
        .filter(|c| c.utime >= stop && c.flags & flags::WATCHDOG == 0)
        .collect()
}

#[test]
fn a_command_read_late_after_a_stall_has_timed_out() {
    let cmds = run("quiet-planner", false);
    let before: Vec<&Cmd> = cmds
        .iter()
        .filter(|c| c.utime < 12_000_000 && c.flags & flags::WATCHDOG == 0)
        .collect();
    assert_eq!(before.len(), 40);
    assert!(before[5..].iter().all(|c| c.moving()), "{before:?}");
    let after = after_stall(&cmds);
    // The backlog's last three samples (newer than `stale_s`), then the
    // twenty after the stall.
    assert_eq!(after.len(), 23, "{after:?}");
    assert!(
        after.iter().all(|c| !c.moving()),
        "moving after the stall: {after:?}"
    );
    // The steps after the stall say why: the command timed out.
    let last = after.last().unwrap();
    assert!(last.flags & flags::COMMAND_TIMEOUT != 0, "{last:?}");
}

#[test]
fn a_planner_still_sending_after_a_stall_drives_on() {
    let cmds = run("live-planner", true);
    let after = after_stall(&cmds);
    // The backlog is older than `stale_s`: taken without a step. The
    // samples after the stall drive again once the compensation has
    // a fresh history.
    assert_eq!(after.len(), 23, "{after:?}");
    assert!(after[3..].iter().all(|c| c.moving()), "{after:?}");
}

/// A lockstep simulator twelve times slower than real time (50 ms of its
/// clock every 600 ms, each sample's messages read together): its stamps
/// fall behind its senders' clocks by 550 ms at every sample, yet nothing
/// waited anywhere, and no reader was held up. Every sample steps on a
/// fresh command, and the rover drives: judged against its senders'
/// intervals alone, every sample after the first would have been late.
#[test]
fn a_slow_lockstep_sender_is_never_taken_for_late() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("replay_stall");
    std::fs::create_dir_all(&dir).unwrap();
    let (input, output) = (dir.join("lockstep.lcmlog"), dir.join("lockstep-out.lcmlog"));
    let mut log = Log {
        out: LogWriter::create(&input).unwrap(),
    };
    let (t0, n) = (10_000_000, 100);
    for k in 0..n {
        let (u, at) = (t0 + k * PERIOD, t0 + k * 600_000);
        log.drive(u, at);
        log.sensors(u, at + 10);
    }
    log.out.finish().unwrap();
    let mut steps = Vec::new();
    replay(&DaemonConfig::default(), &input, &output, |s| {
        if s.status.flags as u32 & flags::WATCHDOG == 0 {
            steps.push(Cmd {
                utime: s.cmd.utime,
                v: s.cmd.velocity,
                flags: s.status.flags as u32,
            });
        }
    })
    .unwrap();
    assert_eq!(steps.len(), n as usize, "{steps:?}");
    assert!(steps[5..].iter().all(|c| c.moving()), "{steps:?}");
}
