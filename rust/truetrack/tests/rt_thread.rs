//! The RT thread allocates nothing in steady state, nor on the paths a
//! fault takes. A counting global allocator counts only allocations made
//! on the RT thread once warm-up is over, while the real `RtLoop` runs with
//! the real crossbeam queues, latest-value slots and eventfds, fed by this
//! thread as the I/O thread would be. The sensor-trigger run walks steady
//! state, rejected samples, a silent IMU (the watchdog's stale and stop
//! tiers), a drive-command timeout, a sensor restart (resync) and an input
//! queue overflow, and checks by the published flags that each path ran.
//! A positive control injects one allocation per step and must be counted;
//! the timer trigger runs too.
//!
//! (Locks: the loop only calls `try_recv`/`try_send` on bounded crossbeam
//! queues whose other ends never block in crossbeam, so their lock-free
//! paths run; eventfd `read`/`write` and `poll`; `clock_nanosleep`; and the
//! pure controller. `tests/daemon_udpm.rs` checks under strace that the
//! live RT thread makes no futex call.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::bounded;
use truetrack::daemon::config::{DaemonConfig, Rt, TriggerMode};
use truetrack::daemon::os::{monotonic_ns, Wake};
use truetrack::daemon::rt::{Anticipation, Counters, Inject, Latest, RtLoop};
use truetrack::daemon::supervisor::{Input, Supervisor};
use truetrack_core::flags;
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT, WheelStateT};

struct Counting;
static COUNTING: AtomicBool = AtomicBool::new(false);
static RT_ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static IS_RT: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.load(Ordering::Relaxed) && IS_RT.with(|c| c.get()) {
        RT_ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator unchanged; the counting uses an
// atomic and a const-initialised thread-local, neither of which allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `alloc` with this layout.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// What a run saw: RT allocations, steps published, flags seen, rejected
/// inputs in the last status.
struct Seen {
    allocs: usize,
    published: u64,
    flags: u32,
    rejected: i64,
}

struct Feeder {
    in_tx: crossbeam_channel::Sender<Input>,
    drive: Latest<Input>,
    wheel: Latest<Input>,
    wake_rt: Arc<Wake>,
    counters: Arc<Counters>,
    out_rx: crossbeam_channel::Receiver<truetrack::daemon::rt::Outgoing>,
    seen: Seen,
}

impl Feeder {
    fn collect(&mut self) {
        while let Ok(o) = self.out_rx.try_recv() {
            self.seen.published += 1;
            self.seen.flags |= o.step.status.flags as u32;
            self.seen.rejected = o.step.status.rejected_inputs;
        }
    }
    /// As the I/O thread: a command that finds the queue full waits in its
    /// slot.
    fn send_or_slot(&self, input: Input) {
        if let Err(e) = self.in_tx.try_send(input) {
            self.drive.put(e.into_inner());
        }
    }
    fn wheel_or_slot(&self, input: Input) {
        if let Err(e) = self.in_tx.try_send(input) {
            self.wheel.put(e.into_inner());
        }
    }
    fn send(&self, input: Input) {
        // As the I/O thread: a full queue drops the input and counts it.
        if self.in_tx.try_send(input).is_err() {
            self.counters.input_overflow.fetch_add(1, Ordering::Relaxed);
        }
    }
    /// One 1 kHz period of inputs at `utime`.
    fn period(&mut self, utime: i64, imu: bool, drive: bool, roll: f64) {
        self.inputs(utime, imu, drive, roll);
        self.wake_rt.notify();
    }
    /// The inputs of a period, without waking the RT thread.
    fn inputs(&mut self, utime: i64, imu: bool, drive: bool, roll: f64) {
        let at = monotonic_ns();
        let x = utime as f64 * 1e-6;
        if drive {
            self.send_or_slot(Input::Drive(
                at,
                DriveCmdT {
                    utime,
                    forward_velocity: 0.13,
                    yaw_rate: 0.01,
                },
            ));
        }
        self.wheel_or_slot(Input::WheelState(
            at,
            WheelStateT {
                utime,
                velocity: [0.13; 4],
                ..Default::default()
            },
        ));
        self.send(Input::Rocker(
            at,
            RockerT {
                utime,
                angle: 0.05 * x.sin(),
            },
        ));
        if imu {
            self.send(Input::Imu(
                at,
                ImuT {
                    utime,
                    roll,
                    pitch: 0.03 * x.sin(),
                    yaw: 0.0,
                },
            ));
        }
    }
}

/// The daemon's default anticipation, ns.
const ANTICIPATE_NS: i64 = 1_000_000;

/// How late a probe of the RT thread's wakefulness may be read and still
/// count, ns.
const PROBE_LATE_NS: i64 = 50_000;

/// The daemon's default linger after a sample met awake, ns.
fn linger_ns() -> i64 {
    i64::from(Rt::default().linger_us) * 1000
}

/// An RT loop for `cfg` and the feeder that drives it: an input queue of
/// `cap`, the loop's `mode`, `inject`, `spin_ns` and anticipation; and its
/// stop flag.
fn rig(
    cfg: &DaemonConfig,
    cap: usize,
    out_cap: usize,
    (mode, inject, spin_ns, anticipate_ns): (TriggerMode, Inject, i64, i64),
) -> (RtLoop, Feeder, Arc<AtomicBool>) {
    let (in_tx, in_rx) = bounded(cap);
    let (out_tx, out_rx) = bounded(out_cap);
    let wake_rt = Arc::new(Wake::new().unwrap());
    let stop = Arc::new(AtomicBool::new(false));
    let counters = Arc::new(Counters::default());
    let (drive, wheel) = (Latest::default(), Latest::default());
    let rt = RtLoop {
        sup: Supervisor::new(cfg).unwrap(),
        rx: in_rx,
        tx: out_tx,
        wake_rt: wake_rt.clone(),
        wake_io: Arc::new(Wake::new().unwrap()),
        stop: stop.clone(),
        counters: counters.clone(),
        mode,
        period_ns: 1_000_000,
        drive: drive.clone(),
        wheel_state: wheel.clone(),
        inject,
        spin_ns,
        anticipation: Anticipation::new(anticipate_ns),
        pin: None,
        linger_ns: if anticipate_ns > 0 { linger_ns() } else { 0 },
        linger_until: 0,
    };
    let f = Feeder {
        in_tx,
        drive,
        wheel,
        wake_rt,
        counters,
        out_rx,
        seen: Seen {
            allocs: 0,
            published: 0,
            flags: 0,
            rejected: 0,
        },
    };
    (rt, f, stop)
}

fn run(mode: TriggerMode, inject: Inject) -> Seen {
    run_spinning(mode, inject, 0)
}

fn run_spinning(mode: TriggerMode, inject: Inject, spin_ns: i64) -> Seen {
    let mut cfg = DaemonConfig::default();
    cfg.trigger.mode = mode;
    cfg.trigger.rate_hz = 1000.0;
    // Fed as fast as this thread can: no rate cap here (the cap's merging
    // is one more path, but this run wants every sample stepped).
    cfg.trigger.max_rate_hz = 1e9;
    // Short thresholds, so that every tier is reached within a second.
    cfg.safety.stale_s = 0.03;
    cfg.safety.stop_s = 0.06;
    cfg.safety.drive_timeout_s = 0.05;
    cfg.safety.watchdog_hz = 200.0;
    let cap = 64;
    let (rt, mut f, stop) = rig(&cfg, cap, 4096, (mode, inject, spin_ns, ANTICIPATE_NS));
    let handle = std::thread::spawn(move || {
        IS_RT.with(|c| c.set(true));
        rt.run()
    });
    RT_ALLOCS.store(0, Ordering::SeqCst);
    let utime = Cell::new(1_000_000i64);
    let tick = |f: &mut Feeder, imu: bool, drive: bool, roll: f64, pace: bool| {
        utime.set(utime.get() + 1_000);
        f.period(utime.get(), imu, drive, roll);
        if pace {
            std::thread::sleep(Duration::from_micros(500));
        } else {
            while f.in_tx.len() > cap / 2 {
                std::thread::yield_now();
            }
        }
        f.collect();
    };
    // Warm-up: every path once, so that lazily made state is made.
    for k in 0..3000 {
        tick(&mut f, true, true, 0.05 * (k as f64 * 1e-3).cos(), false);
    }
    COUNTING.store(true, Ordering::SeqCst);
    // Steady state, with a NaN now and then.
    for k in 0..5000 {
        let roll = if k % 500 == 0 {
            f64::NAN
        } else {
            0.05 * (k as f64 * 1e-3).cos()
        };
        tick(&mut f, true, true, roll, false);
    }
    if mode == TriggerMode::Sensor {
        // The IMU goes silent: the watchdog steps the stale and stop tiers.
        for _ in 0..200 {
            tick(&mut f, false, true, 0.0, true);
        }
        for k in 0..500 {
            tick(&mut f, true, true, 0.05 * (k as f64 * 1e-3).cos(), false);
        }
        // The drive command stops: its timeout ramps to zero.
        for _ in 0..200 {
            tick(&mut f, true, false, 0.01, true);
        }
        // The IMU restarts 10 s back in time: a new timeline after
        // `resync_after` samples.
        utime.set(utime.get() - 10_000_000);
        for k in 0..500 {
            tick(&mut f, true, true, 0.05 * (k as f64 * 1e-3).cos(), false);
        }
        // A burst larger than the queue, with the RT thread not woken:
        // overflow, counted. (It may still wake on its watchdog timeout.)
        let before = f.counters.input_overflow.load(Ordering::Relaxed);
        for _ in 0..(3 * cap) {
            utime.set(utime.get() + 1_000);
            f.inputs(utime.get(), true, true, 0.02);
        }
        assert!(f.counters.input_overflow.load(Ordering::Relaxed) > before);
        f.wake_rt.notify();
        std::thread::sleep(Duration::from_millis(20));
        for k in 0..500 {
            tick(&mut f, true, true, 0.05 * (k as f64 * 1e-3).cos(), false);
        }
    } else {
        for _ in 0..500 {
            tick(&mut f, true, true, 0.01, true);
        }
    }
    COUNTING.store(false, Ordering::SeqCst);
    stop.store(true, Ordering::SeqCst);
    f.wake_rt.notify();
    handle.join().unwrap();
    f.collect();
    f.seen.allocs = RT_ALLOCS.load(Ordering::SeqCst);
    f.seen
}

/// The tests here load both cores; the paced one measures timing, so they
/// run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn rt_thread_allocates_nothing_in_steady_state_or_on_fault_paths() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let s = run(TriggerMode::Sensor, Inject::default());
    assert!(s.published >= 8_000, "the loop ran: {} steps", s.published);
    for (flag, path) in [
        (flags::INPUT_REJECTED, "rejected samples"),
        (flags::WATCHDOG, "the watchdog"),
        (flags::STALE_IMU, "a stale IMU"),
        (flags::STOPPED, "the stop tier"),
        (flags::COMMAND_TIMEOUT, "the drive timeout"),
        (flags::FIRST_STEP, "a reset (resync)"),
    ] {
        assert!(
            s.flags & flag != 0,
            "{path} never ran (flags {:#x})",
            s.flags
        );
    }
    // Rejected samples (10 NaNs, the resync's old-timeline samples) and the
    // overflow (over half of the 192-sample burst) in `rejected_inputs`.
    assert!(s.rejected >= 100, "overflow not counted: {}", s.rejected);
    assert_eq!(s.allocs, 0, "allocations on the RT thread (sensor trigger)");

    // Busy-waiting for inputs (`rt.rt_spin_us`) walks the same paths, and
    // allocates nothing either.
    let s = run_spinning(TriggerMode::Sensor, Inject::default(), 2_000_000);
    assert!(
        s.published >= 8_000,
        "the spinning loop ran: {} steps",
        s.published
    );
    assert!(
        s.flags & flags::WATCHDOG != 0,
        "the watchdog ran while spinning"
    );
    assert_eq!(s.allocs, 0, "allocations on the RT thread (spinning)");

    let s = run(TriggerMode::Timer, Inject::default());
    assert!(
        s.published > 100,
        "the timer loop ran: {} steps",
        s.published
    );
    assert_eq!(s.allocs, 0, "allocations on the RT thread (timer trigger)");

    // The positive control (in the same test: the counter is global): the
    // same run, with one allocation per step on the RT thread after
    // warm-up, must be seen.
    let s = run(
        TriggerMode::Sensor,
        Inject {
            alloc_after_steps: Some(3_500),
            ..Inject::default()
        },
    );
    assert!(s.allocs >= 1_000, "{} allocations counted", s.allocs);
}

/// Steps and IMU samples caught awake, over `seconds` of paced inputs at
/// `hz` (rocker, drive, wheel state and IMU each period, as from a rover),
/// with the feeder's timer slack at `slack_ns` (the RT thread starts with
/// it too, as a thread inherits its creator's).
/// The RT thread lingers `linger_ns` after a sample it met awake
/// (`rt.linger_us`); whether it is awake is probed `probe_ns` after each
/// step comes back.
fn paced(
    hz: f64,
    seconds: f64,
    anticipate_ns: i64,
    slack_ns: u64,
    (linger_ns, probe_ns): (i64, i64),
) -> Paced {
    let inherited = timer_slack();
    set_timer_slack(slack_ns);
    let mut cfg = DaemonConfig::default();
    cfg.trigger.max_rate_hz = 1e9;
    let sensor = (TriggerMode::Sensor, Inject::default(), 0, anticipate_ns);
    let (mut rt, mut f, stop) = rig(&cfg, 1024, 1 << 16, sensor);
    rt.linger_ns = linger_ns;
    let counters = f.counters.clone();
    let handle = std::thread::spawn(move || {
        rt.run();
        timer_slack()
    });
    let period_ns = (1e9 / hz) as i64;
    let start = truetrack::daemon::os::monotonic_ns();
    let n = (hz * seconds) as i64;
    let mut late = Vec::with_capacity(n as usize);
    let mut awake_after = 0;
    let mut probed = 0;
    for k in 0..n {
        let due = start + k * period_ns;
        truetrack::daemon::os::sleep_until(due);
        late.push(monotonic_ns() - due);
        let before = f.seen.published;
        f.period(1_000_000 + k * period_ns / 1000, true, true, 0.01);
        // The step back (within 2 ms), then `probe_ns` later: is the RT
        // thread still awake?
        let give_up = monotonic_ns() + 2_000_000;
        while f.seen.published == before && monotonic_ns() < give_up {
            f.collect();
            std::hint::spin_loop();
        }
        let probe = monotonic_ns() + probe_ns;
        while monotonic_ns() < probe {
            std::hint::spin_loop();
        }
        let awake = counters.rt_awake.load(Ordering::Relaxed);
        // A probe read more than 50 µs late (the feeder was preempted: a
        // busy host) looked at another moment than the one asked for, as
        // near the next sample as the probe's time allows: not counted.
        if monotonic_ns() - probe <= PROBE_LATE_NS {
            probed += 1;
            awake_after += u64::from(awake);
        }
        f.collect();
    }
    late.sort_unstable();
    std::thread::sleep(Duration::from_millis(50));
    stop.store(true, Ordering::SeqCst);
    f.wake_rt.notify();
    let rt_slack = handle.join().unwrap();
    f.collect();
    set_timer_slack(inherited);
    assert!(!counters.slack_failed.load(Ordering::Relaxed));
    assert_eq!(rt_slack, 1, "the RT thread's timer slack, ns");
    Paced {
        steps: f.seen.published,
        caught: counters.anticipated.load(Ordering::Relaxed),
        awake_after,
        probed,
        feeder_late_ns: late[late.len() / 2],
    }
}

/// What [`paced`] saw.
struct Paced {
    steps: u64,
    /// IMU samples the RT thread was awake for.
    caught: u64,
    /// Steps after which the RT thread was still awake when probed (of
    /// the `probed` probes read on time).
    awake_after: u64,
    /// Probes read within [`PROBE_LATE_NS`] of their time.
    probed: u64,
    /// How late the feeder's own timed wake-ups came, ns (median): this
    /// host's timer, measured beside the RT thread's.
    feeder_late_ns: i64,
}

impl Paced {
    /// Most probes were read on time: what the bounds on `awake_after`
    /// are taken over.
    fn assert_probed(&self) {
        assert!(
            self.probed * 2 >= self.steps,
            "only {} of {} probes read on time",
            self.probed,
            self.steps
        );
    }

    /// At least a third of 2 s of 200 Hz samples met awake, where this
    /// host's timers allow it.
    fn assert_mostly_caught(&self, what: &str) {
        let Paced {
            steps,
            caught,
            feeder_late_ns,
            ..
        } = *self;
        println!(
            "{what}: {caught} of {steps} samples caught awake; the feeder's timed wake-ups \
             {:.0} µs late (median)",
            feeder_late_ns as f64 * 1e-3
        );
        assert!(steps >= 390, "{steps} steps");
        // The thread asks to be woken earlier by its timer's lateness, at
        // most a quarter period (1.25 ms here). On a host whose timers
        // come later than a millisecond there is nothing to anticipate.
        if feeder_late_ns > 1_000_000 {
            println!("{what}: this host's timers are too late to anticipate; not checked");
            return;
        }
        // The first samples set the period, and the feeder's own timer is
        // as late and jittery as the RT thread's: over nine runs here
        // 58-90 % were caught, and 89-99 % over fourteen since the RT
        // thread lowers its timer slack. The bound is well under that.
        assert!(
            caught as f64 >= steps as f64 / 3.0,
            "{caught} of {steps} samples caught awake"
        );
    }
}

/// The calling thread's timer slack, ns.
fn timer_slack() -> u64 {
    // SAFETY: PR_GET_TIMERSLACK takes no argument and touches no memory.
    let rc = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK) };
    assert!(
        rc > 0,
        "PR_GET_TIMERSLACK: {}",
        std::io::Error::last_os_error()
    );
    rc as u64
}

/// Set the calling thread's timer slack, ns.
fn set_timer_slack(ns: u64) {
    // SAFETY: PR_SET_TIMERSLACK takes one integer and touches no memory.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong) };
    assert_eq!(
        rc,
        0,
        "PR_SET_TIMERSLACK: {}",
        std::io::Error::last_os_error()
    );
    assert_eq!(timer_slack(), ns);
}

#[test]
fn at_a_steady_rate_the_rt_thread_is_awake_for_each_imu_sample() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // 200 Hz for 2 s. Awake for a sample: the hand-over costs no wake-up.
    paced(200.0, 2.0, ANTICIPATE_NS, 50_000, (linger_ns(), 100_000))
        .assert_mostly_caught("anticipation on");
    let Paced { steps, caught, .. } = paced(200.0, 1.0, 0, 50_000, (linger_ns(), 100_000));
    assert!(steps >= 190, "{steps} steps");
    assert_eq!(caught, 0, "anticipation off, yet {caught} samples caught");
}

#[test]
fn under_a_coarse_timer_slack_the_rt_thread_is_still_awake_for_the_samples() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // Half a millisecond of slack, inherited by every thread (as from a
    // service manager's setting): each timed wake-up may come up to that
    // late, ten times the window's ±50 µs. The feeder's samples jitter by
    // it; the RT thread lowers its own and learns what lateness is left.
    paced(200.0, 2.0, ANTICIPATE_NS, 500_000, (linger_ns(), 100_000))
        .assert_mostly_caught("0.5 ms of timer slack");
}

#[test]
fn after_a_sample_met_awake_the_rt_thread_stays_awake_a_little() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // 1 ms (the default): probed 100 µs after each step came back, the
    // thread is still awake after most samples it met awake, so the
    // command's consumers wake on a running core.
    let on = paced(200.0, 2.0, ANTICIPATE_NS, 50_000, (linger_ns(), 100_000));
    on.assert_mostly_caught("linger on");
    println!(
        "linger on: awake 100 µs after {} of {} steps probed on time, of {} ({} samples met awake)",
        on.awake_after, on.probed, on.steps, on.caught
    );
    // Without it, asleep at once: awake then only if a host's stall put
    // the probe into the next sample's window.
    let off = paced(200.0, 2.0, ANTICIPATE_NS, 50_000, (0, 100_000));
    println!(
        "linger off: awake 100 µs after {} of {} steps probed on time, of {} ({} samples met awake)",
        off.awake_after, off.probed, off.steps, off.caught
    );
    off.assert_probed();
    assert!(
        off.awake_after * 20 <= off.probed,
        "linger off, yet awake after {} of {} steps probed",
        off.awake_after,
        off.probed
    );
    if on.feeder_late_ns <= 1_000_000 {
        // Of the steps probed on time, the same share met awake as of
        // all: a third of those still awake after them.
        on.assert_probed();
        assert!(
            on.awake_after * 3 * on.steps >= on.caught * on.probed,
            "awake after {} of {} steps probed, {} of {} samples met awake",
            on.awake_after,
            on.probed,
            on.caught,
            on.steps
        );
    }
    // At most a quarter period: at 400 Hz a 2 ms linger ends 625 µs after
    // the sample, so a probe 900 µs after the step finds the thread
    // asleep, before the next window opens (at most 312 µs, and the
    // timer's lateness, ahead of the sample 2.5 ms on).
    let capped = paced(400.0, 1.0, ANTICIPATE_NS, 50_000, (2_000_000, 900_000));
    println!(
        "2 ms linger at 400 Hz: awake 900 µs after {} of {} steps probed on time, of {} ({} samples met awake)",
        capped.awake_after, capped.probed, capped.steps, capped.caught
    );
    assert!(capped.caught * 3 >= capped.steps || capped.feeder_late_ns > 1_000_000);
    capped.assert_probed();
    assert!(
        capped.awake_after * 20 <= capped.probed,
        "a 2 ms linger at 400 Hz, yet awake 900 µs after {} of {} steps probed",
        capped.awake_after,
        capped.probed
    );
}
