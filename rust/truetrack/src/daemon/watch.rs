//! The arm's online estimate in the daemon ([`ArmWatch`], `watch.arm`),
//! off the real-time path. The I/O thread hands each step it publishes
//! to a thread of its own through a bounded queue that it only try-sends
//! to (a full queue drops the step and counts it) and that the watch
//! empties every 100 ms (so no send wakes it). The watch says what each
//! crossing gave as it is found, in the log and as an `arm_estimate_t`
//! that it hands back for the I/O thread to publish (on
//! `channels.arm`, after a step's status: the I/O thread owns LCM); at
//! the stop the I/O thread says what they give together. A replay feeds
//! the same watch in line.

use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, Result};
use crossbeam_channel::{bounded, Receiver, Sender, TryRecvError, TrySendError};
use lcm::{Channel, Lcm};
use truetrack_core::{flags, Geometry};
use truetrack_msgs::truetrack::ArmEstimateT;

use super::supervisor::Step;
use crate::calibrate::arm::{self, ArmError, ArmEstimate, Crossing};
use crate::calibrate::arm_watch::{
    crossing_line, summary_line, worth_configuring, ArmWatch, Observation,
};
use crate::calibrate::ARM_SE;

/// What a published step says to the watch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Seen {
    /// A step the controller ran.
    Step(Observation),
    /// The first step after a reset (a gap, a stale sensor): it starts a
    /// stretch of its own.
    Restart(Observation),
    /// The controller did not run: stopped, uncompensated or timed out.
    End,
    /// A rejected sample: the command held, and the stretch goes on.
    Nothing,
}

/// What `step` says to the watch.
pub fn seen(step: &Step) -> Seen {
    let f = step.status.flags as u32;
    match step.drive {
        Some(o) if f & flags::FIRST_STEP != 0 => Seen::Restart(o),
        Some(o) => Seen::Step(o),
        None if f
            & (flags::STOPPED
                | flags::UNCOMPENSATED
                | flags::COMMAND_TIMEOUT
                | flags::WATCHDOG)
            != 0 =>
        {
            Seen::End
        }
        None => Seen::Nothing,
    }
}

/// Feed `w` what a step showed; the crossings it completes.
pub fn apply(w: &mut ArmWatch, s: Seen) -> Vec<Crossing> {
    match s {
        Seen::Step(o) => w.step(&o),
        Seen::Restart(o) => {
            let mut c = w.end();
            c.extend(w.step(&o));
            c
        }
        Seen::End => w.end(),
        Seen::Nothing => Vec::new(),
    }
}

/// The message for crossing `c`, the last of `all` (every crossing so
/// far), completed by the step at `utime` (µs), for a rover configured
/// with an arm of `configured_m`.
pub fn message(c: &Crossing, all: &[Crossing], configured_m: f64, utime: i64) -> ArmEstimateT {
    let (arm_m, arm_se_m, suggested) = match arm::combine(all.to_vec(), None) {
        Ok(est) => (
            est.arm_m,
            est.arm_se_m,
            worth_configuring(&est, configured_m, ARM_SE),
        ),
        Err(_) => (f64::NAN, f64::NAN, false),
    };
    ArmEstimateT {
        utime,
        side: c.side as i8,
        relief_m: c.relief_m,
        crossing_arm_m: c.arm_m,
        crossing_arm_se_m: c.arm_se_m(),
        crossings: all.len() as i32,
        arm_m,
        arm_se_m,
        configured_arm_m: configured_m,
        suggested,
    }
}

/// Say in the log what each of `found` (the crossings `w` completed
/// last, at `utime`) gives, each line after `who: `; their messages.
fn announce(
    w: &ArmWatch,
    found: &[Crossing],
    configured_m: f64,
    utime: i64,
    who: &str,
) -> Vec<ArmEstimateT> {
    let all = w.crossings();
    let first = all.len() - found.len();
    found
        .iter()
        .enumerate()
        .map(|(k, c)| {
            eprintln!("{who}: {}", crossing_line(c, configured_m));
            message(c, &all[..=first + k], configured_m, utime)
        })
        .collect()
}

/// The arm's watch over the steps in order: its crossings, their lines
/// and their messages. A replay runs it in line; the daemon on its own
/// thread ([`ArmFeed`]).
pub struct InlineWatch {
    w: ArmWatch,
    configured_m: f64,
    last_utime: i64,
}

impl InlineWatch {
    /// A watch over a rover of geometry `g`.
    pub fn new(g: Geometry) -> Self {
        Self {
            w: ArmWatch::new(g),
            configured_m: g.arm_m,
            last_utime: 0,
        }
    }

    /// A step, or with `None` the end of the steps: the messages for the
    /// crossings it completes, whose lines go to the log after `who: `.
    pub fn see(&mut self, step: Option<&Step>, who: &str) -> Vec<ArmEstimateT> {
        self.take(step.map(seen), who)
    }

    /// [`InlineWatch::see`] of what a step showed.
    fn take(&mut self, s: Option<Seen>, who: &str) -> Vec<ArmEstimateT> {
        let found = match s {
            Some(s) => {
                self.last_utime = utime(&s).unwrap_or(self.last_utime);
                apply(&mut self.w, s)
            }
            None => self.w.end(),
        };
        if found.is_empty() {
            return Vec::new();
        }
        announce(&self.w, &found, self.configured_m, self.last_utime, who)
    }

    /// What every crossing gives.
    fn estimate(self) -> Result<ArmEstimate, ArmError> {
        self.w.finish()
    }

    /// What every crossing gives, as the line for the log, if any.
    pub fn finish(self) -> Option<String> {
        let configured_m = self.configured_m;
        let est = self.estimate().ok()?;
        Some(summary_line(&est, configured_m, ARM_SE))
    }
}

/// The utime of what a step showed, if it has one.
fn utime(s: &Seen) -> Option<i64> {
    match s {
        Seen::Step(o) | Seen::Restart(o) => Some(o.utime),
        Seen::End | Seen::Nothing => None,
    }
}

/// Queue between the I/O thread and the watch's thread, steps: 16 s at
/// the trigger's 250 Hz ceiling.
const QUEUE: usize = 4096;

/// How often the watch's thread empties the queue.
const POLL: Duration = Duration::from_millis(100);

/// Messages the watch's thread holds for the I/O thread (one a crossing;
/// more than this unpublished means the I/O thread is not publishing).
const FOUND: usize = 64;

/// The watch's thread, fed by the I/O thread.
pub struct ArmFeed {
    tx: Sender<Seen>,
    found: Receiver<ArmEstimateT>,
    channel: Channel,
    thread: JoinHandle<Result<ArmEstimate, ArmError>>,
    configured_m: f64,
    /// Steps the full queue dropped.
    dropped: u64,
}

impl ArmFeed {
    /// Start the thread for a rover of geometry `g`, its messages for
    /// `channel`. It inherits the calling thread's scheduling and CPUs:
    /// start it before either is changed.
    pub fn start(g: Geometry, channel: &str) -> Result<Self> {
        let channel = Channel::new(channel)?;
        let (tx, rx) = bounded::<Seen>(QUEUE);
        let (found_tx, found) = bounded::<ArmEstimateT>(FOUND);
        let configured_m = g.arm_m;
        let thread = std::thread::Builder::new()
            .name("truetrack-arm".into())
            .spawn(move || {
                let mut w = InlineWatch::new(g);
                // A full queue: the I/O thread has stopped publishing; the
                // log has the lines.
                let hand_back = |found: Vec<ArmEstimateT>| {
                    for m in found {
                        let _ = found_tx.try_send(m);
                    }
                };
                // Polled, never waited on: a receiver blocked on the queue
                // would have every try-send wake it (a futex call on the I/O
                // thread, and a thread taking a core just as the command's
                // consumer wakes for it).
                loop {
                    std::thread::sleep(POLL);
                    loop {
                        match rx.try_recv() {
                            Ok(s) => hand_back(w.take(Some(s), "truetrack")),
                            Err(TryRecvError::Empty) => break,
                            Err(TryRecvError::Disconnected) => {
                                // The open stretch's crossings, then all.
                                hand_back(w.take(None, "truetrack"));
                                return w.estimate();
                            }
                        }
                    }
                }
            })
            .context("starting the arm's watch")?;
        Ok(Self {
            tx,
            found,
            channel,
            thread,
            configured_m,
            dropped: 0,
        })
    }

    /// Publish what the watch has found since the last call (rarely
    /// anything: one message a crossing), without allocating. Returns the
    /// last publishing failure.
    pub fn publish_found(&mut self, lcm: &Lcm) -> lcm::Result<()> {
        publish_all(lcm, &self.channel, &self.found)
    }

    /// Hand over a published step (never blocks).
    pub fn see(&mut self, step: &Step) {
        match self.tx.try_send(seen(step)) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.dropped += 1,
            // The thread is gone (it panicked): the stop says so.
            Err(TrySendError::Disconnected(_)) => {}
        }
    }

    /// Stop the thread, publish what it found last, and say what every
    /// crossing gives, as lines for the log.
    pub fn finish(self, lcm: &Lcm) -> Vec<String> {
        let Self {
            tx,
            found,
            channel,
            thread,
            configured_m,
            dropped,
        } = self;
        drop(tx);
        let mut lines = Vec::new();
        if dropped > 0 {
            lines.push(format!(
                "warning: the arm's watch missed {dropped} steps (its queue was full)"
            ));
        }
        let joined = thread.join();
        if let Err(e) = publish_all(lcm, &channel, &found) {
            lines.push(format!(
                "warning: publishing the arm's estimate failed ({e})"
            ));
        }
        match joined {
            Ok(Ok(est)) => lines.push(summary_line(&est, configured_m, ARM_SE)),
            Ok(Err(_)) => {}
            Err(_) => lines.push("warning: the arm's watch stopped (it panicked)".into()),
        }
        lines
    }
}

/// Publish every message waiting in `found` on `channel`, without
/// allocating; the last failure.
fn publish_all(lcm: &Lcm, channel: &Channel, found: &Receiver<ArmEstimateT>) -> lcm::Result<()> {
    let mut buf = [0u8; 128];
    let mut result = Ok(());
    while let Ok(m) = found.try_recv() {
        if let Err(e) = lcm.publish_into(channel, &m, &mut buf) {
            result = Err(e);
        }
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::arm::tests::LEVEL;
    use truetrack_msgs::truetrack::FfStatusT;

    fn step(flags: u32, drive: Option<Observation>) -> Step {
        Step {
            status: FfStatusT {
                flags: flags as i32,
                ..FfStatusT::default()
            },
            drive,
            ..Step::default()
        }
    }

    /// A stop ends a stretch, a reset restarts one, a rejected sample
    /// leaves it going.
    #[test]
    fn which_steps_end_a_stretch() {
        let o = Observation {
            utime: 1,
            forward: 0.1,
            yaw_rate: 0.0,
            step: LEVEL,
        };
        assert_eq!(seen(&step(flags::PREVIEW, Some(o))), Seen::Step(o));
        assert_eq!(seen(&step(flags::FIRST_STEP, Some(o))), Seen::Restart(o));
        assert_eq!(seen(&step(flags::STOPPED, None)), Seen::End);
        assert_eq!(seen(&step(flags::UNCOMPENSATED, None)), Seen::End);
        assert_eq!(
            seen(&step(flags::COMMAND_TIMEOUT | flags::STOPPED, None)),
            Seen::End
        );
        assert_eq!(seen(&step(flags::INPUT_REJECTED, None)), Seen::Nothing);
    }

    /// Each crossing's message says what that crossing gives and what all
    /// of them so far give together, as the stop's summary does; whether
    /// the arm is worth configuring follows the summary's rule.
    #[test]
    fn the_message_is_the_crossing_and_the_combination() {
        use crate::calibrate::arm::tests::drive;
        use truetrack_msgs::Message;
        let g = Geometry::ORYX2;
        let mut steps = drive(0.32, 1, 0);
        steps.extend(drive(0.32, 0, 1));
        let est = arm::estimate(&g, &steps).unwrap();
        assert_eq!(est.crossings.len(), 2);
        let (first, second) = (&est.crossings[0], &est.crossings[1]);
        let m1 = message(first, &est.crossings[..1], g.arm_m, 7);
        assert_eq!(
            (m1.utime, i64::from(m1.side), m1.crossings),
            (7, first.side as i64, 1)
        );
        assert_eq!((m1.crossing_arm_m, m1.arm_m), (first.arm_m, first.arm_m));
        assert_eq!(m1.crossing_arm_se_m, first.arm_se_m());
        assert_eq!(m1.arm_se_m, first.arm_se_m());
        assert_eq!(
            (m1.relief_m, m1.configured_arm_m),
            (first.relief_m, g.arm_m)
        );
        let m2 = message(second, &est.crossings, g.arm_m, 9);
        assert_eq!((m2.side as usize, m2.crossings), (second.side, 2));
        assert_eq!(m2.crossing_arm_m, second.arm_m);
        assert_eq!((m2.arm_m, m2.arm_se_m), (est.arm_m, est.arm_se_m));
        // 0.32 m against the config's 0.33 m: far beyond three standard
        // errors, and precise; against itself, not worth a line.
        assert!(m2.suggested, "{m2:?}");
        assert!(!message(second, &est.crossings, est.arm_m, 9).suggested);
        assert_eq!(
            m2.suggested,
            summary_line(&est, g.arm_m, ARM_SE).contains("takes it")
        );
        // The message fits the buffer it is published from.
        assert!(m2.encoded_size() <= 128);
    }
}
