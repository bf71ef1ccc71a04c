//! The real-time thread: drains the inputs, runs the supervisor, hands the
//! steps to the I/O thread. In steady state it allocates nothing, takes no
//! lock and writes no log line: it only uses `try_recv`, `try_send`, eventfd
//! wake-ups and the monotonic clock (tested in `tests/rt_thread.rs`).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use crossbeam_channel::{Receiver, Sender, TrySendError};

use super::config::TriggerMode;
use super::os::{self, monotonic_ns, one_cpu, set_cpus, sleep_until, Wake};
use super::supervisor::{Input, Step, Supervisor};

/// A step on its way to be published, with how long it took.
#[derive(Debug, Clone)]
pub struct Outgoing {
    /// The step.
    pub step: Step,
    /// When the RT thread made it, ns on CLOCK_MONOTONIC.
    pub made_ns: i64,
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
    /// IMU samples the RT thread was awake and waiting for (see
    /// [`Anticipation`]).
    pub anticipated: AtomicU64,
    /// The RT thread is busy-waiting for an input: a step handed over now
    /// comes back within microseconds, worth the I/O thread waiting for.
    pub rt_awake: AtomicBool,
    /// Times the two threads were pinned while anticipating.
    pub pins: AtomicU64,
    /// Pinning them failed (and is no longer tried).
    pub pin_failed: AtomicBool,
    /// The RT thread's timer slack could not be set to the least.
    pub slack_failed: AtomicBool,
}

/// When the next IMU sample should arrive, from the last ones, so that the
/// RT thread can be awake and busy-waiting for it: the hand-over then costs
/// no thread wake-up (most of its latency).
///
/// The samples come on a grid (the IMU's clock) with arrival jitter. A
/// phase-locked estimate follows the grid: each arrival corrects the
/// predicted time by a quarter of its error and the period by a
/// sixteenth, so the prediction's error is about the jitter itself, not
/// twice it as `last + period` would be. The window is three mean
/// errors each side (at least 50 µs, at most `max` and an eighth of the
/// period). An arrival off by more than half a period (a lost sample, a
/// new rate) restarts the grid on it.
///
/// A timed sleep ends late (a virtual machine's timer: 150-200 µs here;
/// the RT loop sets its own timer slack to the least at start), so the
/// thread also learns by how much its own wake-ups overshoot and asks for
/// that much earlier: from the sleeps its timer ended, and from those a
/// sample ended after the time asked (see [`Anticipation::waited`]).
#[derive(Debug, Clone, Copy)]
pub struct Anticipation {
    max_ns: i64,
    last_ns: Option<i64>,
    /// The predicted arrival of the next sample, ns.
    next_ns: i64,
    /// 0: not known yet.
    period_ns: i64,
    /// Mean |arrival - prediction|, ns.
    jitter_ns: i64,
    /// How late a timed wake-up comes, ns (running average).
    late_ns: i64,
    /// From a sample's arrival (its receive time) to its reaching this
    /// thread, ns (running average): the I/O thread's own wake-up.
    delay_ns: i64,
    /// The inputs being drained were seen while busy-waiting for them.
    caught: bool,
}

/// The narrowest window, each side of the prediction, ns.
const MIN_WINDOW_NS: i64 = 50_000;

/// Periods shorter than this get no anticipation: the window (an eighth of
/// the period) is then narrower than the wake-ups' jitter, and the short
/// sleeps cost more than they save (measured at 1 kHz).
const MIN_PERIOD_NS: i64 = 2_000_000;

impl Anticipation {
    /// Be awake at most `max_ns` either side of each expected sample (0:
    /// never).
    pub fn new(max_ns: i64) -> Self {
        Self {
            max_ns: max_ns.max(0),
            last_ns: None,
            next_ns: 0,
            period_ns: 0,
            jitter_ns: 0,
            late_ns: 0,
            delay_ns: 0,
            caught: false,
        }
    }

    /// An IMU sample that arrived at `at_ns` (monotonic clock) reached
    /// this thread at `seen_ns`. Returns whether the thread was awake for
    /// it.
    pub fn arrived(&mut self, at_ns: i64, seen_ns: i64) -> bool {
        self.follow(at_ns);
        let d = (seen_ns - at_ns).clamp(0, self.period_ns / 4);
        self.delay_ns += (d - self.delay_ns) / 8;
        self.caught
    }

    /// The samples' period as followed, ns (0: not known yet).
    pub fn period_ns(&self) -> i64 {
        self.period_ns
    }

    /// Follow the samples' grid with one more arrival.
    fn follow(&mut self, at_ns: i64) {
        let Some(last) = self.last_ns.replace(at_ns) else {
            return;
        };
        let d = at_ns - last;
        let p = self.period_ns;
        let err = at_ns - self.next_ns;
        if p == 0 || err.abs() > p / 2 {
            // No grid yet, or lost: start one on this sample.
            if d > 0 {
                self.period_ns = d;
                self.next_ns = at_ns + d;
            }
            return;
        }
        self.period_ns = (p + err / 16).max(1);
        self.next_ns += err / 4 + self.period_ns;
        self.jitter_ns += (err.abs() - self.jitter_ns) / 8;
    }

    /// The time span to be awake in for the next sample, ns, if one is
    /// expected: from before it is due to after it should have reached
    /// this thread.
    pub fn window(&self) -> Option<(i64, i64)> {
        self.last_ns?;
        if self.max_ns == 0 || self.period_ns < MIN_PERIOD_NS {
            return None;
        }
        let g = (3 * self.jitter_ns)
            .max(MIN_WINDOW_NS)
            .min(self.max_ns)
            .min(self.period_ns / 8);
        Some((self.next_ns - g, self.next_ns + g + self.delay_ns))
    }

    /// When to ask to be woken, to be awake at `from`: earlier by the
    /// wake-ups' usual lateness.
    pub fn sleep_until(&self, from: i64) -> i64 {
        from - self.late_ns
    }

    /// A timed sleep asked to end at `asked` ended at `woke`, by an input
    /// (`by_input`) or by its timeout. A timeout gives the timer's
    /// lateness; an input after `asked` a lower bound of it (the timer
    /// had not fired yet). Counting timeouts only would never learn a
    /// lateness that lets every sample come first: the thread would then
    /// never be awake for one.
    pub fn waited(&mut self, asked: i64, woke: i64, by_input: bool) {
        if !by_input || woke > asked {
            self.woke(asked, woke);
        }
    }

    /// A timed sleep asked for `asked` was late until `woke`.
    fn woke(&mut self, asked: i64, woke: i64) {
        let cap = self.period_ns / 4;
        let late = (woke - asked).clamp(0, cap);
        self.late_ns = (self.late_ns + (late - self.late_ns) / 8).clamp(0, cap);
    }
}

/// Each of the two threads on a CPU of its own while the RT thread
/// anticipates the IMU samples (`rt.pin_while_anticipating`). An
/// anticipating RT thread busy-waits on its core; on few cores the I/O
/// thread, woken by the sample, was then often queued behind it, which
/// made the defaults' p99 at 200 Hz over a millisecond. Pinned, each keeps
/// a core. Without anticipation (periods under 2 ms) a hand-over then
/// wakes a thread on the other core, which costs more than it saves, so
/// the threads go back to every CPU they may use.
#[derive(Clone, Copy)]
pub struct PinWhileAnticipating {
    io_tid: libc::pid_t,
    /// The RT thread's CPU: the last the process may use.
    pub rt_cpu: usize,
    /// The I/O thread's: the one before it.
    pub io_cpu: usize,
    all: libc::cpu_set_t,
    pinned: bool,
    /// Turns of the RT thread's loop without anticipation while pinned.
    idle: u32,
}

/// Turns of the RT thread's loop without anticipation before the threads
/// are unpinned: a rate near the anticipation's 2 ms limit (a lockstep
/// simulation) would otherwise pin and unpin them at every other sample.
const UNPIN_AFTER: u32 = 50;

impl PinWhileAnticipating {
    /// For the I/O thread `io_tid` and the CPUs the process may use
    /// (`all`), if there are two or more.
    pub fn new(io_tid: libc::pid_t, all: libc::cpu_set_t) -> Option<Self> {
        let mut cpus = super::os::cpus_of(&all);
        let (rt_cpu, io_cpu) = (cpus.next()?, cpus.next()?);
        Some(Self {
            io_tid,
            rt_cpu,
            io_cpu,
            all,
            pinned: false,
            idle: 0,
        })
    }

    /// Pin both threads (from the RT thread) when `anticipating` starts,
    /// unpin them when it has been off for [`UNPIN_AFTER`] turns;
    /// `Ok(true)` when this pinned them.
    fn follow(&mut self, anticipating: bool) -> std::io::Result<bool> {
        self.idle = if anticipating || !self.pinned {
            0
        } else {
            self.idle + 1
        };
        if anticipating == self.pinned || (self.pinned && self.idle < UNPIN_AFTER) {
            return Ok(false);
        }
        let (rt, io) = if anticipating {
            (one_cpu(self.rt_cpu), one_cpu(self.io_cpu))
        } else {
            (self.all, self.all)
        };
        set_cpus(0, &rt)?;
        set_cpus(self.io_tid, &io)?;
        self.pinned = anticipating;
        Ok(anticipating)
    }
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
    /// Sensor trigger: be awake for the next IMU sample.
    pub anticipation: Anticipation,
    /// Sensor trigger: each thread on a CPU of its own while anticipating.
    pub pin: Option<PinWhileAnticipating>,
    /// Sensor trigger: stay awake this long after a sample the thread was
    /// awake for, ns (`rt.linger_us`), and at most a quarter period.
    pub linger_ns: i64,
    /// Until when to stay awake, ns on CLOCK_MONOTONIC (see `linger_ns`).
    pub linger_until: i64,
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
        let made_ns = monotonic_ns();
        step.status.compute_time_us = ((made_ns - started) as f64 * 1e-3) as f32;
        match self.tx.try_send(Outgoing { step, made_ns }) {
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

    /// Busy-wait for an input until `to` (ns on CLOCK_MONOTONIC), and
    /// never past the watchdog's deadline, saying so in
    /// [`Counters::rt_awake`] meanwhile. Returns whether one came.
    fn awake_until(&self, to: i64) -> bool {
        let to = self.sup.watchdog_due().map_or(to, |due| due.min(to));
        if monotonic_ns() >= to {
            return false;
        }
        self.counters.rt_awake.store(true, Ordering::Relaxed);
        let mut arrived = false;
        while !arrived && monotonic_ns() < to {
            arrived = !self.rx.is_empty();
            std::hint::spin_loop();
        }
        self.counters.rt_awake.store(false, Ordering::Relaxed);
        arrived
    }

    /// Drain every waiting input through the supervisor, in arrival
    /// order, then the newest drive command and wheel state that found the
    /// queue full.
    pub fn drain(&mut self) {
        let overflow = self.counters.input_overflow.swap(0, Ordering::Relaxed);
        self.sup.count_rejected(overflow as i64);
        while let Ok(input) = self.rx.try_recv() {
            let t0 = monotonic_ns();
            if let Input::Imu(at, _) = input {
                if self.anticipation.arrived(at, t0) {
                    // At most a quarter period: with the window (an
                    // eighth either side), awake for half of it at most.
                    let cap = self.anticipation.period_ns() / 4;
                    self.linger_until = t0 + self.linger_ns.min(cap);
                    self.counters.anticipated.fetch_add(1, Ordering::Relaxed);
                }
            }
            if self.sup.is_late(&input, t0) {
                self.sup.absorb(&input);
            } else if let Some(step) = self.sup.input(&input) {
                self.send(step, t0);
            }
        }
        self.anticipation.caught = false;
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
        // The timed waits (the timer trigger's period, the anticipation's
        // wake-up) end when asked, not up to the inherited slack later.
        if os::set_least_timer_slack().is_err() {
            self.counters.slack_failed.store(true, Ordering::Relaxed);
        }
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
                    // Asleep until shortly before the next IMU sample is
                    // due (woken early by any input), then awake for it.
                    // (A thread that spins anyway, `rt.rt_spin_us`, does
                    // that first and needs none of this.)
                    let window = if self.spin_ns > 0 {
                        None
                    } else {
                        self.anticipation.window()
                    };
                    if let Some(p) = self.pin.as_mut() {
                        // A system call at each start and end of the
                        // anticipation only; on a failure, never again.
                        match p.follow(window.is_some()) {
                            Ok(true) => {
                                self.counters.pins.fetch_add(1, Ordering::Relaxed);
                            }
                            Ok(false) => {}
                            Err(_) => {
                                self.pin = None;
                                self.counters.pin_failed.store(true, Ordering::Relaxed);
                            }
                        }
                    }
                    // After a sample met awake, awake a little longer: the
                    // step's command goes out now, and its consumers wake
                    // on a core that is still running.
                    let mut arrived = self.awake_until(self.linger_until);
                    if let Some((from, to)) = window.filter(|_| !arrived) {
                        let asked = self.anticipation.sleep_until(from);
                        // Timed from now: after a linger, the loop's `now`
                        // is up to a millisecond old.
                        let now = monotonic_ns();
                        if now < asked {
                            arrived = self.wake_rt.wait_timeout_ns(asked - now) > 0;
                            self.anticipation.waited(asked, monotonic_ns(), arrived);
                        }
                        if !arrived && self.awake_until(to) {
                            arrived = true;
                            self.anticipation.caught = true;
                        }
                    }
                    // With a core of its own, look for an input before
                    // sleeping (the wake-up is most of the hand-over's
                    // latency); the eventfd's count is read at the next
                    // wait, which then returns at once.
                    if !arrived && self.spin_ns > 0 {
                        arrived = self.awake_until(now + self.spin_ns);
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

#[cfg(test)]
mod tests {
    use super::{Anticipation, PinWhileAnticipating};
    use crate::daemon::os::{allowed_cpus, cpus_of, gettid as tid, thread_cpus};

    fn cpus(tid: libc::pid_t) -> Vec<usize> {
        cpus_of(&thread_cpus(tid).unwrap()).collect()
    }

    /// Pinned when the anticipation starts (the RT thread, the caller, on
    /// the last CPU, the I/O thread on the one before), back on every CPU
    /// once it has been off for `UNPIN_AFTER` turns in a row, and no
    /// system call while nothing changes.
    #[test]
    fn pinning_follows_the_anticipation() {
        let all = allowed_cpus().unwrap();
        let every: Vec<usize> = cpus_of(&all).collect();
        // A stand-in for the I/O thread, alive while it is checked.
        let (tid_tx, tid_rx) = std::sync::mpsc::channel();
        let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
        let io = std::thread::spawn(move || {
            tid_tx.send(tid()).unwrap();
            let _ = done_rx.recv();
        });
        let io_tid = tid_rx.recv().unwrap();
        let Some(mut p) = PinWhileAnticipating::new(io_tid, all) else {
            assert!(every.len() < 2, "{every:?}");
            return;
        };
        assert_eq!((p.rt_cpu, p.io_cpu), (every[0], every[1]));
        // The RT thread: a thread of its own, so the test's is untouched.
        std::thread::spawn(move || {
            assert!(!p.follow(false).unwrap(), "not pinned: nothing to undo");
            assert!(p.follow(true).unwrap());
            assert_eq!(cpus(0), [p.rt_cpu]);
            assert_eq!(cpus(io_tid), [p.io_cpu]);
            assert!(!p.follow(true).unwrap(), "already pinned");
            for _ in 1..super::UNPIN_AFTER {
                assert!(!p.follow(false).unwrap());
            }
            assert_eq!(cpus(0), [p.rt_cpu], "still pinned");
            assert!(!p.follow(true).unwrap(), "anticipating again");
            for _ in 0..super::UNPIN_AFTER {
                assert!(!p.follow(false).unwrap());
            }
            assert_eq!(cpus(0), every);
            assert_eq!(cpus(io_tid), every);
        })
        .join()
        .unwrap();
        done_tx.send(()).unwrap();
        io.join().unwrap();
    }

    /// A grid of `period` from `t0`, with a deterministic jitter of up to
    /// ±`j` ns.
    fn feed(a: &mut Anticipation, t0: i64, period: i64, j: i64, n: i64) -> i64 {
        let mut t = t0;
        for k in 0..n {
            t = t0 + k * period;
            let e = ((k * 7919) % 201 - 100) * j / 100;
            a.arrived(t + e, t + e);
        }
        t
    }

    #[test]
    fn the_window_locks_onto_the_grid() {
        let mut a = Anticipation::new(1_000_000);
        assert_eq!(a.window(), None, "no sample yet");
        a.arrived(1_000_000, 1_000_000);
        assert_eq!(a.window(), None, "no period yet");
        // 200 Hz with no jitter: the narrowest window, centred.
        let t = feed(&mut a, 1_000_000, 5_000_000, 0, 50);
        let (from, to) = a.window().unwrap();
        assert_eq!((from + to) / 2, t + 5_000_000);
        assert_eq!(to - from, 100_000);
        // ±400 µs of jitter: the window widens to hold it, but no more
        // than an eighth of the period a side.
        let mut a = Anticipation::new(1_000_000);
        let t = feed(&mut a, 0, 50_000_000, 400_000, 200);
        let (from, to) = a.window().unwrap();
        let mid = (from + to) / 2;
        assert!((mid - (t + 50_000_000)).abs() < 150_000, "{}", mid - t);
        assert!(
            (500_000..=1_000_000).contains(&((to - from) / 2)),
            "{}",
            to - from
        );
        let mut a = Anticipation::new(1_000_000);
        feed(&mut a, 0, 2_500_000, 400_000, 200);
        let (from, to) = a.window().unwrap();
        assert!(to - from <= 625_000, "400 Hz: at most ±312 µs");
        let mut a = Anticipation::new(1_000_000);
        feed(&mut a, 0, 1_000_000, 0, 20);
        assert_eq!(a.window(), None, "1 kHz: none");
        assert_eq!(Anticipation::new(0).window(), None);
    }

    #[test]
    fn a_new_rate_or_a_lost_sample_restarts_the_grid() {
        let mut a = Anticipation::new(1_000_000);
        let t = feed(&mut a, 0, 5_000_000, 0, 50);
        // 200 Hz to 100 Hz.
        for k in 1..=5 {
            a.arrived(t + k * 10_000_000, t + k * 10_000_000);
        }
        let (from, to) = a.window().unwrap();
        assert_eq!((from + to) / 2, t + 60_000_000);
        // One sample lost: back on the grid two samples later.
        let t = t + 50_000_000;
        a.arrived(t + 20_000_000, t + 20_000_000);
        a.arrived(t + 30_000_000, t + 30_000_000);
        a.arrived(t + 40_000_000, t + 40_000_000);
        let (from, to) = a.window().unwrap();
        assert_eq!((from + to) / 2, t + 50_000_000);
    }

    #[test]
    fn the_window_stays_open_for_the_hand_over() {
        let mut a = Anticipation::new(1_000_000);
        let mut t = feed(&mut a, 0, 50_000_000, 0, 20);
        // Each sample reaches the thread 200 µs after it arrived.
        for _ in 0..100 {
            t += 50_000_000;
            a.arrived(t, t + 200_000);
        }
        let (from, to) = a.window().unwrap();
        let next = t + 50_000_000;
        assert_eq!(from, next - 50_000);
        assert!(
            (next + 240_000..=next + 250_000).contains(&to),
            "{}",
            to - next
        );
    }

    /// A timer that always fires `late_ns` after the time asked, samples
    /// on a 200 Hz grid reaching the thread 60 µs after they arrive, and
    /// the RT loop's wait: asleep until its timer or the sample, whichever
    /// is first. Returns how many of `n` samples found it awake.
    fn awake_for(a: &mut Anticipation, mut t: i64, late_ns: i64, n: usize) -> usize {
        let mut awake = 0;
        for _ in 0..n {
            t += 5_000_000;
            let (from, to) = a.window().unwrap();
            let asked = a.sleep_until(from);
            let timer = asked + late_ns;
            let input = t + 60_000;
            a.waited(asked, timer.min(input), input < timer);
            let caught = timer < input && input <= to;
            awake += usize::from(caught);
            a.caught = caught;
            a.arrived(t, input);
        }
        awake
    }

    #[test]
    fn a_timer_late_enough_for_every_sample_to_come_first_is_learned() {
        // 600 µs late: past the window's far end (±50 µs and the 60 µs
        // hand-over), so at first each sample ends the sleep.
        let mut a = Anticipation::new(1_000_000);
        let t = feed(&mut a, 0, 5_000_000, 0, 20);
        let first = awake_for(&mut a, t, 600_000, 40);
        let then = awake_for(&mut a, t + 40 * 5_000_000, 600_000, 200);
        assert!(first < 40, "awake at once: {first}");
        assert_eq!(then, 200, "learned: awake for every sample");
        let early = 1_000 - a.sleep_until(1_000);
        assert!((550_000..=610_000).contains(&early), "{early}");
        // Samples that always come before the time asked tell nothing.
        let mut b = Anticipation::new(1_000_000);
        feed(&mut b, 0, 5_000_000, 0, 20);
        for _ in 0..100 {
            b.waited(1_000_000, 900_000, true);
        }
        assert_eq!(b.sleep_until(1_000), 1_000);
    }

    #[test]
    fn late_wake_ups_are_asked_for_earlier() {
        let mut a = Anticipation::new(250_000);
        feed(&mut a, 0, 5_000_000, 0, 10);
        assert_eq!(a.sleep_until(1_000), 1_000);
        for _ in 0..100 {
            a.waited(0, 170_000, false);
        }
        let early = 1_000 - a.sleep_until(1_000);
        assert!((160_000..=170_000).contains(&early), "{early}");
        // Never more than a quarter of the period, however late.
        for _ in 0..100 {
            a.waited(0, 1_000_000_000, false);
        }
        let early = 1_000 - a.sleep_until(1_000);
        assert!((1_240_000..=1_250_000).contains(&early), "{early}");
    }
}
