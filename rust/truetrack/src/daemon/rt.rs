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
    /// Latest-value slots for drive commands and wheel states that found
    /// the input queue full, read after it at each drain.
    pub drive: Latest<Input>,
    /// See `drive`.
    pub wheel_state: Latest<Input>,
    /// Faults to inject (tests only; all off in a normal run).
    pub inject: Inject,
    /// Sensor trigger: busy-wait this long for an input before sleeping,
    /// ns (0: sleep at once). Saves the RT thread's wake-up when it has a
    /// core of its own.
    pub spin_ns: i64,
}

/// Faults a test can inject into the RT thread: a panic (the fault
/// injection suite, through a `fault-injection` build), an allocation (the
/// positive control of the no-allocation test).
#[derive(Debug, Clone, Copy, Default)]
pub struct Inject {
    /// Panic once this many steps have run.
    pub panic_after_steps: Option<u64>,
    /// Allocate on every step once this many have run.
    pub alloc_after_steps: Option<u64>,
}

/// A latest-value slot between two threads (as ros2_controllers'
/// RealtimeBuffer): `put` never blocks and replaces a value not yet taken;
/// `take` never blocks. A one-place crossbeam queue, so no lock on either
/// side.
#[derive(Debug, Clone)]
pub struct Latest<T> {
    tx: Sender<T>,
    rx: Receiver<T>,
}

impl<T> Default for Latest<T> {
    fn default() -> Self {
        let (tx, rx) = crossbeam_channel::bounded(1);
        Self { tx, rx }
    }
}

impl<T> Latest<T> {
    /// Store `v`, replacing a value not yet taken.
    pub fn put(&self, mut v: T) {
        loop {
            match self.tx.try_send(v) {
                Ok(()) => return,
                Err(TrySendError::Full(back)) => {
                    let _ = self.rx.try_recv();
                    v = back;
                }
                Err(TrySendError::Disconnected(_)) => return,
            }
        }
    }
    /// The newest value, if one came since the last `take`.
    pub fn take(&self) -> Option<T> {
        self.rx.try_recv().ok()
    }
}

impl RtLoop {
    fn send(&mut self, mut step: Step, started: i64) {
        let steps = self.counters.steps.load(Ordering::Relaxed);
        if self.inject.panic_after_steps.is_some_and(|n| steps >= n) {
            panic!("injected RT-thread panic after {steps} steps");
        }
        if self.inject.alloc_after_steps.is_some_and(|n| steps >= n) {
            std::hint::black_box(Box::new(steps));
        }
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

    /// Drain every waiting input through the supervisor, in arrival
    /// order, then the newest drive command and wheel state that found the
    /// queue full.
    pub fn drain(&mut self) {
        let overflow = self.counters.input_overflow.swap(0, Ordering::Relaxed);
        self.sup.count_rejected(overflow as i64);
        while let Ok(input) = self.rx.try_recv() {
            let t0 = monotonic_ns();
            if self.sup.is_late(&input, t0) {
                self.sup.absorb(&input);
            } else if let Some(step) = self.sup.input(&input) {
                self.send(step, t0);
            }
        }
        for input in [self.drive.take(), self.wheel_state.take()]
            .into_iter()
            .flatten()
        {
            // Drive commands and wheel states never trigger a step.
            let _ = self.sup.input(&input);
        }
    }

    /// Run until stopped.
    pub fn run(mut self) -> Supervisor {
        let mut deadline = monotonic_ns() + self.period_ns;
        while !self.stop.load(Ordering::Acquire) {
            match self.mode {
                TriggerMode::Sensor => {
                    // Wait for inputs, but no longer than the watchdog's
                    // next deadline: with the IMU silent, the supervisor
                    // steps the stale and stop tiers on this clock.
                    let now = monotonic_ns();
                    let timeout_ms = self.sup.watchdog_due().map_or(100, |due| {
                        ((due.saturating_sub(now)) / 1_000_000).clamp(0, 100) as i32
                    });
                    // With a core of its own, look for an input before
                    // sleeping (the wake-up is most of the hand-over's
                    // latency); the eventfd's count is read at the next
                    // wait, which then returns at once. Never past the
                    // watchdog's deadline.
                    let until = self
                        .sup
                        .watchdog_due()
                        .map_or(now + self.spin_ns, |due| due.min(now + self.spin_ns));
                    let mut arrived = false;
                    while self.spin_ns > 0 && monotonic_ns() < until {
                        if !self.rx.is_empty() {
                            arrived = true;
                            break;
                        }
                        std::hint::spin_loop();
                    }
                    if !arrived {
                        self.wake_rt.wait_timeout(timeout_ms);
                    }
                    self.drain();
                    let now = monotonic_ns();
                    if let Some(step) = self.sup.input(&Input::Watchdog(now)) {
                        self.send(step, now);
                    }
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
