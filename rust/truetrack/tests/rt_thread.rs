//! The RT thread allocates nothing in steady state. A counting global
//! allocator counts only allocations made on the RT thread once warm-up is
//! over, while the real `RtLoop` runs with the real crossbeam queues and
//! eventfds, fed by this thread as the I/O thread would be, through the
//! sensor trigger and then the timer trigger.
//!
//! (Locks: the loop only calls `try_recv`/`try_send` on bounded crossbeam
//! queues whose other ends never block in crossbeam, so their lock-free
//! paths run; eventfd `read`/`write`; `clock_nanosleep`; and the pure
//! controller. `tests/daemon_udpm.rs` checks under strace that the live RT
//! thread makes no futex call.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use crossbeam_channel::bounded;
use truetrack::daemon::config::{DaemonConfig, TriggerMode};
use truetrack::daemon::os::{monotonic_ns, Wake};
use truetrack::daemon::rt::{Counters, RtLoop};
use truetrack::daemon::supervisor::{Input, Supervisor};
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

fn run(mode: TriggerMode) -> (usize, u64) {
    let mut cfg = DaemonConfig::default();
    cfg.trigger.mode = mode;
    cfg.trigger.rate_hz = 1000.0;
    let (in_tx, in_rx) = bounded(1024);
    let (out_tx, out_rx) = bounded(1024);
    let wake_rt = Arc::new(Wake::new().unwrap());
    let wake_io = Arc::new(Wake::new().unwrap());
    let stop = Arc::new(AtomicBool::new(false));
    let counters = Arc::new(Counters::default());
    let rt = RtLoop {
        sup: Supervisor::new(&cfg).unwrap(),
        rx: in_rx,
        tx: out_tx,
        wake_rt: wake_rt.clone(),
        wake_io: wake_io.clone(),
        stop: stop.clone(),
        counters: counters.clone(),
        mode,
        period_ns: 1_000_000,
    };
    let handle = std::thread::spawn(move || {
        IS_RT.with(|c| c.set(true));
        rt.run()
    });
    RT_ALLOCS.store(0, Ordering::SeqCst);
    let mut published = 0u64;
    let n = 20_000i64;
    for k in 0..n {
        if k == 2_000 {
            COUNTING.store(true, Ordering::SeqCst); // warm-up over
        }
        let at = monotonic_ns();
        let utime = 1_000_000 + k * 1_000;
        let x = k as f64 * 1e-3;
        for input in [
            Input::Drive(
                at,
                DriveCmdT {
                    utime,
                    forward_velocity: 0.13,
                    yaw_rate: 0.01,
                },
            ),
            Input::WheelState(
                at,
                WheelStateT {
                    utime,
                    velocity: [0.13; 4],
                    ..Default::default()
                },
            ),
            Input::Rocker(
                at,
                RockerT {
                    utime,
                    angle: 0.05 * x.sin(),
                },
            ),
            Input::Imu(
                at,
                ImuT {
                    utime,
                    roll: 0.05 * x.cos(),
                    pitch: 0.03 * x.sin(),
                    yaw: 0.0,
                },
            ),
        ] {
            while in_tx.try_send(input.clone()).is_err() {
                std::thread::yield_now();
            }
            wake_rt.notify();
        }
        if k % 16 == 0 {
            if k % 1000 == 0 {
                // A bad message now and then is part of steady state too.
                in_tx
                    .try_send(Input::Imu(
                        at,
                        ImuT {
                            utime,
                            roll: f64::NAN,
                            ..Default::default()
                        },
                    ))
                    .ok();
            }
            while let Ok(_o) = out_rx.try_recv() {
                published += 1;
            }
        }
        if mode == TriggerMode::Timer && k % 8 == 0 {
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    }
    COUNTING.store(false, Ordering::SeqCst);
    stop.store(true, Ordering::SeqCst);
    wake_rt.notify();
    handle.join().unwrap();
    while out_rx.try_recv().is_ok() {
        published += 1;
    }
    (RT_ALLOCS.load(Ordering::SeqCst), published)
}

#[test]
fn rt_thread_allocates_nothing_in_steady_state() {
    let (allocs, published) = run(TriggerMode::Sensor);
    assert!(published >= 19_000, "the loop ran: {published} steps");
    assert_eq!(allocs, 0, "allocations on the RT thread (sensor trigger)");
    let (allocs, published) = run(TriggerMode::Timer);
    assert!(published > 100, "the timer loop ran: {published} steps");
    assert_eq!(allocs, 0, "allocations on the RT thread (timer trigger)");
}
