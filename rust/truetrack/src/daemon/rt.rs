//! The real-time thread: drains the inputs, runs the supervisor, hands the
//! steps to the I/O thread. In steady state it allocates nothing, takes no
//! lock and writes no log line: it only uses `try_recv`, `try_send`, eventfd
//! wake-ups and the monotonic clock (tested in `tests/rt_thread.rs`).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use crossbeam_channel::{Receiver, Sender, TrySendError};

use super::config::TriggerMode;
use super::os::{monotonic_ns, sleep_until, Wake};
use super::supervisor::{Input, Step, Supervisor};

/// A step on its way to be published, with how long it took.
#[derive(Debug, Clone)]
pub struct Outgoing {
    /// The step.
    pub step: Step,
}

/// Shared counters, readable by the I/O thread for its reports.
#[derive(Debug, Default)]
pub struct Counters {
    /// Inputs dropped because the input queue was full.
    pub input_overflow: AtomicU64,
    /// Steps dropped because the output queue was full.
    pub output_overflow: AtomicU64,
    /// Steps run.
    pub steps: AtomicU64,
}

/// Everything the RT thread owns.
pub struct RtLoop {
    /// The supervisor.
    pub sup: Supervisor,
    /// Inputs from the I/O thread.
    pub rx: Receiver<Input>,
    /// Steps to the I/O thread.
    pub tx: Sender<Outgoing>,
    /// Woken by the I/O thread when inputs wait.
    pub wake_rt: Arc<Wake>,
    /// Wakes the I/O thread when steps wait.
    pub wake_io: Arc<Wake>,
    /// Set to stop.
    pub stop: Arc<AtomicBool>,
    /// Counters.
    pub counters: Arc<Counters>,
    /// Trigger and timer period.
    pub mode: TriggerMode,
    /// Timer period, ns.
    pub period_ns: i64,
}

impl RtLoop {
    fn send(&mut self, mut step: Step, started: i64) {
        step.status.compute_time_us = ((monotonic_ns() - started) as f64 * 1e-3) as f32;
        match self.tx.try_send(Outgoing { step }) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.counters
                    .output_overflow
                    .fetch_add(1, Ordering::Relaxed);
            }
        }
        self.counters.steps.fetch_add(1, Ordering::Relaxed);
        self.wake_io.notify();
    }

    /// Drain every waiting input through the supervisor.
    pub fn drain(&mut self) {
        let overflow = self.counters.input_overflow.swap(0, Ordering::Relaxed);
        self.sup.count_rejected(overflow as i64);
        while let Ok(input) = self.rx.try_recv() {
            let t0 = monotonic_ns();
            if let Some(step) = self.sup.input(&input) {
                self.send(step, t0);
            }
        }
    }

    /// Run until stopped.
    pub fn run(mut self) -> Supervisor {
        let mut deadline = monotonic_ns() + self.period_ns;
        while !self.stop.load(Ordering::Acquire) {
            match self.mode {
                TriggerMode::Sensor => {
                    self.wake_rt.wait();
                    self.drain();
                }
                TriggerMode::Timer => {
                    sleep_until(deadline);
                    self.drain();
                    let now = monotonic_ns();
                    if let Some(step) = self.sup.input(&Input::Tick(deadline)) {
                        self.send(step, now);
                    }
                    deadline += self.period_ns;
                    // After a long stall, skip the missed periods instead of
                    // running them back to back.
                    if deadline < now {
                        deadline = now + self.period_ns;
                    }
                }
            }
        }
        self.sup
    }
}
