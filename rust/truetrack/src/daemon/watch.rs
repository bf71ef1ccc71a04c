//! The arm's online estimate in the daemon ([`ArmWatch`], `watch.arm`),
//! off the real-time path. The I/O thread hands each step it publishes
//! to a thread of its own through a bounded queue that it only try-sends
//! to (a full queue drops the step and counts it) and that the watch
//! empties every 100 ms (so no send wakes it). The watch says what each
//! crossing gave as it is found; at the stop the I/O thread says what
//! they give together. A replay feeds the same watch in line.

use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, Result};
use crossbeam_channel::{bounded, Sender, TryRecvError, TrySendError};
use truetrack_core::{flags, Geometry};

use super::supervisor::Step;
use crate::calibrate::arm::{ArmError, ArmEstimate, Crossing};
use crate::calibrate::arm_watch::{crossing_line, summary_line, ArmWatch, Observation};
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

/// Queue between the I/O thread and the watch's thread, steps: 16 s at
/// the trigger's 250 Hz ceiling.
const QUEUE: usize = 4096;

/// How often the watch's thread empties the queue.
const POLL: Duration = Duration::from_millis(100);

/// The watch's thread, fed by the I/O thread.
pub struct ArmFeed {
    tx: Sender<Seen>,
    thread: JoinHandle<Result<ArmEstimate, ArmError>>,
    configured_m: f64,
    /// Steps the full queue dropped.
    dropped: u64,
}

impl ArmFeed {
    /// Start the thread for a rover of geometry `g`. It inherits the
    /// calling thread's scheduling and CPUs: start it before either is
    /// changed.
    pub fn start(g: Geometry) -> Result<Self> {
        let (tx, rx) = bounded::<Seen>(QUEUE);
        let configured_m = g.arm_m;
        let thread = std::thread::Builder::new()
            .name("truetrack-arm".into())
            .spawn(move || {
                let mut w = ArmWatch::new(g);
                // Polled, never waited on: a receiver blocked on the queue
                // would have every try-send wake it (a futex call on the I/O
                // thread, and a thread taking a core just as the command's
                // consumer wakes for it).
                loop {
                    std::thread::sleep(POLL);
                    loop {
                        match rx.try_recv() {
                            Ok(s) => {
                                for c in apply(&mut w, s) {
                                    eprintln!("truetrack: {}", crossing_line(&c, configured_m));
                                }
                            }
                            Err(TryRecvError::Empty) => break,
                            Err(TryRecvError::Disconnected) => return w.finish(),
                        }
                    }
                }
            })
            .context("starting the arm's watch")?;
        Ok(Self {
            tx,
            thread,
            configured_m,
            dropped: 0,
        })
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

    /// Stop the thread; what every crossing gives, as lines for the log.
    pub fn finish(self) -> Vec<String> {
        let Self {
            tx,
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
        match thread.join() {
            Ok(Ok(est)) => lines.push(summary_line(&est, configured_m, ARM_SE)),
            Ok(Err(_)) => {}
            Err(_) => lines.push("warning: the arm's watch stopped (it panicked)".into()),
        }
        lines
    }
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
}
