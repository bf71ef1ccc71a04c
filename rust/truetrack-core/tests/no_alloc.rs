//! The controller allocates nothing after construction. A counting global
//! allocator wraps the system one; a long run of every profile and
//! estimator must leave the count unchanged.
//!
//! Only the measuring thread is counted: libtest's main thread keeps its
//! own books while the test runs, and on a loaded machine those
//! allocations land inside the measured window.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use truetrack_core::{Controller, ControllerConfig, EstimatorKind, InstructionSet, Sample};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static MEASURED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    // `try_with`: the allocator may run while thread-locals are torn down.
    if MEASURED.try_with(|m| m.get()).unwrap_or(false) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards every call to the system allocator unchanged; the
// counting uses an atomic and a const-initialised thread-local, neither of
// which allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `alloc` above with the same layout.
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

#[test]
fn long_run_allocates_nothing() {
    let mut configs = vec![ControllerConfig::paper(), ControllerConfig::truetrack()];
    for kind in EstimatorKind::ALL {
        let mut c = ControllerConfig::truetrack();
        c.estimator.kind = kind;
        configs.push(c);
    }
    // Each step's median alone (the default follows the ground set over
    // time under a noisy attitude).
    let mut c = ControllerConfig::truetrack();
    c.estimator.hypotheses.enabled = false;
    configs.push(c);
    // Each in both copies of the step (the baseline and, where this CPU
    // has it, AVX: `truetrack_core::instruction_set`).
    let mut controllers: Vec<Controller> = Vec::new();
    for c in configs {
        let detected = Controller::new(c).unwrap();
        let mut baseline = detected.clone();
        assert!(baseline.set_instruction_set(InstructionSet::Baseline));
        controllers.push(detected);
        controllers.push(baseline);
    }
    // The counter is live: one allocation on this thread must show.
    MEASURED.with(|m| m.set(true));
    let probe = ALLOCS.load(Ordering::SeqCst);
    drop(std::hint::black_box(Box::new(1u64)));
    assert_eq!(
        ALLOCS.load(Ordering::SeqCst) - probe,
        1,
        "counter is not live"
    );
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut sum = 0.0;
    let mut noisy = 0;
    for c in controllers.iter_mut() {
        for k in 0..100_000i64 {
            let x = k as f64 * 0.003;
            // About 0.1° of attitude noise on alternate stretches: the
            // consensus estimator with its hypotheses on then follows its
            // ground set over time.
            let n = if (k / 3000) % 2 == 1 {
                let u = |a: f64| ((k as f64 * a).sin() * 43_758.545).fract();
                [0.003 * u(12.9898), 0.003 * u(78.233)]
            } else {
                [0.0; 2]
            };
            let s = Sample {
                utime: k * 50_000,
                roll: 0.1 * x.sin() + n[0],
                pitch: 0.08 * (0.7 * x).cos() + n[1],
                rocker: 0.12 * (1.3 * x).sin(),
                forward: 0.13,
                yaw_rate: 0.05 * (0.1 * x).sin(),
                yaw: None,
            };
            // The gyro's rates on half the steps: both attitude paths.
            if (k / 1000) % 2 == 1 {
                c.set_body_rates([0.01 * x.cos(), -0.02 * x.sin(), 0.05]);
            }
            match c.step(&s) {
                Ok(o) => {
                    sum += o.wheel_velocity[1];
                    noisy += usize::from(o.angle_noise_rad > 0.05f64.to_radians());
                }
                Err(e) => panic!("{e}"),
            }
            if k % 10_000 == 5_000 {
                // Errors and resets are part of steady state too.
                let _ = c.step(&Sample {
                    roll: f64::NAN,
                    ..s
                });
                c.reset();
                c.ramp_to_zero(s.utime + 1);
                c.command_base(s.utime + 2, 0.1, 0.0);
            }
        }
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    MEASURED.with(|m| m.set(false));
    assert!(sum.is_finite());
    assert!(
        noisy > 100_000,
        "the noisy stretches were measured as such: {noisy}"
    );
    assert_eq!(after - before, 0, "allocations in the hot loop");
}
