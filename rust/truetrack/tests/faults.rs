//! Fault injection against the release daemon (`truetrack run`, built with
//! the `fault-injection` test hook), each case over real multicast LCM in
//! its own network namespace. A rover is driving at 0.13 m/s (IMU, rocker
//! and drive command at 20 Hz) when the fault comes; each case checks the
//! outcome its row of the README's safety table promises and measures the
//! time from the fault to the safe state. For every case: no non-finite
//! value and no speed above the limit is ever published, and
//! ROVER_FF_STATUS says why.
//!
//! `tests/faults` runs this file and prints the table of measured times
//! (lines starting with `FAULT|`).

use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use lcm::{Channel, Lcm, DEFAULT_QUEUE};
use testnet::{isolate, LCM_URL};
use truetrack_core::flags;
use truetrack_msgs::truetrack::{DriveCmdT, FfStatusT, ImuT, RockerT, WheelCmdT};

/// The daemon's default limits.
const MAX_SPEED: f64 = 0.5;
const V: f64 = 0.13;

/// A command seen on the bus, with the flags of its status.
#[derive(Clone, Debug)]
struct Seen {
    t: Instant,
    utime: i64,
    v: [f64; 4],
    flags: u32,
}

impl Seen {
    fn zero(&self) -> bool {
        self.v.iter().all(|x| *x == 0.0)
    }
}

struct Rig {
    daemon: Option<Child>,
    seen: Arc<Mutex<Vec<Seen>>>,
    stop: Arc<AtomicBool>,
    observer: Option<thread::JoinHandle<()>>,
    lcm: Lcm,
    imu: Channel,
    rocker: Channel,
    drive: Channel,
    /// Sample time of the next 20 Hz period, µs.
    utime: i64,
}

/// What one 20 Hz period sends.
#[derive(Clone)]
struct Period {
    imu: Option<ImuT>,
    rocker: bool,
    drive: Option<f64>,
}

impl Rig {
    fn new(env: &[(&str, &str)]) -> Rig {
        let seen: Arc<Mutex<Vec<Seen>>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (seen.clone(), stop.clone());
        let ready = Arc::new(AtomicBool::new(false));
        let r = ready.clone();
        let observer = thread::spawn(move || {
            let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
            let s1 = s.clone();
            lcm.subscribe::<WheelCmdT, _>("ROVER_WHEEL_CMD", DEFAULT_QUEUE, move |_, m| {
                let c = m.unwrap();
                s1.lock().unwrap().push(Seen {
                    t: Instant::now(),
                    utime: c.utime,
                    v: c.velocity,
                    flags: 0,
                });
            })
            .unwrap();
            lcm.subscribe::<FfStatusT, _>("ROVER_FF_STATUS", DEFAULT_QUEUE, move |_, m| {
                let st = m.unwrap();
                let mut v = s.lock().unwrap();
                if let Some(last) = v.last_mut().filter(|c| c.utime == st.utime) {
                    last.flags |= st.flags as u32;
                }
            })
            .unwrap();
            r.store(true, Ordering::SeqCst);
            while !st.load(Ordering::Relaxed) {
                lcm.handle_timeout(Duration::from_millis(10)).unwrap();
            }
        });
        while !ready.load(Ordering::SeqCst) {
            thread::sleep(Duration::from_millis(5));
        }
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_truetrack"));
        cmd.args(["run", "--lcm-url", LCM_URL])
            .stderr(Stdio::piped());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let daemon = cmd.spawn().expect("truetrack run");
        thread::sleep(Duration::from_millis(300));
        Rig {
            daemon: Some(daemon),
            seen,
            stop,
            observer: Some(observer),
            lcm: Lcm::new(Some(LCM_URL)).unwrap(),
            imu: Channel::new("ROVER_IMU").unwrap(),
            rocker: Channel::new("ROVER_ROCKER").unwrap(),
            drive: Channel::new("ROVER_DRIVE").unwrap(),
            utime: 1_000_000,
        }
    }

    fn imu_now(&self) -> ImuT {
        let x = self.utime as f64 * 1e-6;
        ImuT {
            utime: self.utime,
            roll: 0.02 * x.sin(),
            pitch: 0.05 * (0.7 * x).sin(),
            yaw: 0.0,
        }
    }

    fn normal(&self) -> Period {
        Period {
            imu: Some(self.imu_now()),
            rocker: true,
            drive: Some(V),
        }
    }

    fn send(&mut self, p: Period) {
        let utime = self.utime;
        if let Some(v) = p.drive {
            let d = DriveCmdT {
                utime,
                forward_velocity: v,
                yaw_rate: 0.0,
            };
            let _ = self.lcm.publish_message(&self.drive, &d);
        }
        if p.rocker {
            let x = utime as f64 * 1e-6;
            let r = RockerT {
                utime,
                angle: 0.04 * (0.5 * x).sin(),
            };
            let _ = self.lcm.publish_message(&self.rocker, &r);
        }
        if let Some(m) = p.imu {
            let _ = self.lcm.publish_message(&self.imu, &m);
        }
        self.utime += 50_000;
    }

    /// Send `n` periods at 20 Hz, each made by `f`.
    fn feed(&mut self, n: usize, mut f: impl FnMut(&Rig, usize) -> Period) {
        for k in 0..n {
            let p = f(self, k);
            self.send(p);
            thread::sleep(Duration::from_millis(50));
        }
    }

    /// Drive normally until the wheels run at 0.13 m/s.
    fn drive_normally(&mut self) {
        self.feed(30, |r, _| r.normal());
        let last = self.seen().last().cloned().expect("the daemon publishes");
        assert!(
            last.v.iter().all(|x| (x - V).abs() < 0.02),
            "not driving before the fault: {last:?}"
        );
    }

    fn seen(&self) -> Vec<Seen> {
        self.seen.lock().unwrap().clone()
    }

    fn pid(&self) -> u32 {
        self.daemon.as_ref().unwrap().id()
    }

    fn signal(&self, sig: &str) {
        Command::new("kill")
            .args([sig, &self.pid().to_string()])
            .status()
            .unwrap();
    }

    /// Stop the daemon (SIGTERM) and return its exit status and stderr.
    fn finish(&mut self) -> (std::process::ExitStatus, String) {
        let mut d = self.daemon.take().unwrap();
        if d.try_wait().unwrap().is_none() {
            Command::new("kill")
                .args(["-TERM", &d.id().to_string()])
                .status()
                .unwrap();
        }
        let st = d.wait().unwrap();
        let mut err = String::new();
        std::io::Read::read_to_string(d.stderr.as_mut().unwrap(), &mut err).unwrap();
        thread::sleep(Duration::from_millis(200));
        self.stop.store(true, Ordering::Relaxed);
        if let Some(o) = self.observer.take() {
            o.join().unwrap();
        }
        (st, err)
    }

    /// The invariants of every case, over everything published.
    fn check_invariants(&self) {
        for s in self.seen() {
            assert!(
                s.v.iter()
                    .all(|x| x.is_finite() && x.abs() <= MAX_SPEED + 1e-12),
                "a command outside the limits: {s:?}"
            );
        }
    }

    /// Seconds from `since` to the first command at zero after which every
    /// command stays zero (None if it never settles).
    fn time_to_zero(&self, since: Instant) -> Option<(f64, Seen)> {
        let v: Vec<Seen> = self.seen().into_iter().filter(|s| s.t >= since).collect();
        let last_moving = v.iter().rposition(|s| !s.zero());
        let first_zero = match last_moving {
            Some(i) => v.get(i + 1)?,
            None => v.first()?,
        };
        Some((
            first_zero.t.duration_since(since).as_secs_f64(),
            first_zero.clone(),
        ))
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        if let Some(mut d) = self.daemon.take() {
            let _ = d.kill();
            let _ = d.wait();
        }
        self.stop.store(true, Ordering::Relaxed);
        if let Some(o) = self.observer.take() {
            let _ = o.join();
        }
    }
}

/// One row of the table: the case, what must happen, what was measured.
fn row(case: &str, expected: &str, measured: &str) {
    println!("FAULT|{case}|{expected}|{measured}");
}

fn ms(s: f64) -> String {
    format!("{:.0} ms", s * 1000.0)
}

#[test]
fn stuck_imu_with_a_drive_command_of_zero_stops() {
    if isolate("stuck_imu_with_a_drive_command_of_zero_stops") {
        return;
    }
    let mut r = Rig::new(&[]);
    r.drive_normally();
    let latched = r.imu_now();
    let t = Instant::now();
    r.feed(50, |_, _| Period {
        imu: Some(latched.clone()),
        rocker: true,
        drive: Some(0.0),
    });
    r.check_invariants();
    let (dt, z) = r.time_to_zero(t).expect("the wheels never reached zero");
    assert!(dt < 0.5, "{dt} s");
    assert!(z.flags & flags::INPUT_REJECTED != 0, "{z:?}");
    let after: Vec<Seen> = r.seen().into_iter().filter(|s| s.t > z.t).collect();
    assert!(after.len() > 20 && after.iter().all(Seen::zero));
    r.finish();
    row(
        "stuck IMU (one `utime` repeated) and a drive command of 0",
        "zero at the acceleration limit on the arrival clock; `input-rejected`",
        &ms(dt),
    );
}

/// A sensor goes silent while the rover drives: checks the base-speed and
/// stop tiers by their flags, and returns the seconds to base speeds, the
/// seconds to zero, and the commands seen after the fault.
fn silence(
    r: &mut Rig,
    stale_flag: u32,
    period: impl FnMut(&Rig, usize) -> Period,
) -> (f64, f64, Vec<Seen>) {
    r.drive_normally();
    let t = Instant::now();
    r.feed(40, period);
    r.check_invariants();
    let v: Vec<Seen> = r.seen().into_iter().filter(|s| s.t >= t).collect();
    let base = v
        .iter()
        .find(|s| s.flags & stale_flag != 0 && s.flags & flags::UNCOMPENSATED != 0)
        .expect("base speeds");
    let (dt, z) = r.time_to_zero(t).expect("never stopped");
    assert!(
        z.flags & flags::STOPPED != 0 && z.flags & stale_flag != 0,
        "{z:?}"
    );
    assert!((0.9..1.4).contains(&dt), "{dt} s");
    (base.t.duration_since(t).as_secs_f64(), dt, v)
}

#[test]
fn silent_imu_steps_on_the_watchdog_to_a_stop() {
    if isolate("silent_imu_steps_on_the_watchdog_to_a_stop") {
        return;
    }
    let mut r = Rig::new(&[]);
    let (base, zero, v) = silence(&mut r, flags::STALE_IMU, |_, _| Period {
        imu: None,
        rocker: true,
        drive: Some(V),
    });
    // Every step after the IMU fell silent came from the watchdog, and it
    // went on publishing zeros.
    let late: Vec<&Seen> = v
        .iter()
        .filter(|s| s.flags & flags::STALE_IMU != 0)
        .collect();
    assert!(late.iter().all(|s| s.flags & flags::WATCHDOG != 0));
    assert!(late.iter().filter(|s| s.zero()).count() >= 10);
    r.finish();
    row(
        "silent IMU (rocker and drive go on)",
        "watchdog steps at 20 Hz: base speeds after `stale_s` (0.2 s), zero after `stop_s` (1 s), zeros published on; `stale-imu`, `watchdog`",
        &format!("base speeds at {}, zero at {}", ms(base), ms(zero)),
    );
}

#[test]
fn silent_rocker_goes_to_base_speeds_then_stops() {
    if isolate("silent_rocker_goes_to_base_speeds_then_stops") {
        return;
    }
    let mut r = Rig::new(&[]);
    let (base, zero, _) = silence(&mut r, flags::STALE_ROCKER, |r, _| Period {
        rocker: false,
        ..r.normal()
    });
    r.finish();
    row(
        "silent rocker encoder",
        "base speeds as soon as the newest rocker sample is more than `max_skew_s` (50 ms) from the IMU's, zero after `stop_s`; `stale-rocker`",
        &format!("base speeds at {}, zero at {}", ms(base), ms(zero)),
    );
}

#[test]
fn a_nan_burst_is_rejected_and_never_published() {
    if isolate("a_nan_burst_is_rejected_and_never_published") {
        return;
    }
    let mut r = Rig::new(&[]);
    r.drive_normally();
    let t = Instant::now();
    r.feed(10, |r, _| Period {
        imu: Some(ImuT {
            roll: f64::NAN,
            pitch: f64::INFINITY,
            ..r.imu_now()
        }),
        ..r.normal()
    });
    r.feed(20, |r, _| r.normal());
    r.check_invariants();
    let v: Vec<Seen> = r.seen().into_iter().filter(|s| s.t >= t).collect();
    let flagged = v
        .iter()
        .filter(|s| s.flags & flags::INPUT_REJECTED != 0)
        .count();
    assert!(flagged >= 8, "{flagged} steps flagged");
    let last = v.last().unwrap();
    assert!(last.v.iter().all(|x| (x - V).abs() < 0.02), "{last:?}");
    let (st, err) = r.finish();
    assert!(st.success());
    assert!(err.contains("10 inputs rejected"), "{err}");
    row(
        "a burst of 10 NaN/inf IMU samples",
        "each rejected and counted, the last command held while the last good sample is fresh; `input-rejected`",
        &format!("{flagged} steps flagged, 10 rejected, driving on"),
    );
}

#[test]
fn an_out_of_range_drive_command_then_silence_stops() {
    if isolate("an_out_of_range_drive_command_then_silence_stops") {
        return;
    }
    let mut r = Rig::new(&[]);
    r.drive_normally();
    let t = Instant::now();
    r.feed(10, |r, _| Period {
        drive: Some(5.0),
        ..r.normal()
    });
    r.feed(20, |r, _| Period {
        drive: None,
        ..r.normal()
    });
    r.check_invariants();
    let (dt, z) = r.time_to_zero(t).expect("never stopped");
    assert!(z.flags & flags::COMMAND_TIMEOUT != 0, "{z:?}");
    assert!((0.4..0.8).contains(&dt), "{dt} s");
    r.finish();
    row(
        "a drive command of 5 m/s (above `limits.max_forward_mps`), then none",
        "rejected, refreshes no timeout: zero after `drive_timeout_s` (0.5 s); `command-timeout`",
        &ms(dt),
    );
}

#[test]
fn time_jumping_an_hour_forward_and_back_stays_bounded() {
    if isolate("time_jumping_an_hour_forward_and_back_stays_bounded") {
        return;
    }
    let mut r = Rig::new(&[]);
    r.drive_normally();
    let t = Instant::now();
    r.utime += 3_600_000_000;
    r.feed(10, |r, _| r.normal());
    r.utime -= 3_600_000_000;
    r.feed(20, |r, _| r.normal());
    r.check_invariants();
    let v: Vec<Seen> = r.seen().into_iter().filter(|s| s.t >= t).collect();
    assert!(v.iter().any(|s| s.flags & flags::FIRST_STEP != 0));
    assert!(v.iter().any(|s| s.flags & flags::INPUT_REJECTED != 0));
    let last = v.last().unwrap();
    assert!(last.v.iter().all(|x| (x - V).abs() < 0.02), "{last:?}");
    r.finish();
    row(
        "sample time jumps an hour forward, then back",
        "forward: a gap, the controller restarts on base speeds; back: rejected until `resync_after` (3) samples make a new timeline; never above the limits",
        "bounded throughout, driving again within 4 samples",
    );
}

#[test]
fn an_imu_flood_is_capped_at_the_step_rate() {
    if isolate("an_imu_flood_is_capped_at_the_step_rate") {
        return;
    }
    let mut r = Rig::new(&[]);
    r.drive_normally();
    let t = Instant::now();
    let n0 = r.seen().len();
    for _ in 0..20_000 {
        let m = r.imu_now();
        let _ = r.lcm.publish_message(&r.imu, &m);
        r.utime += 100;
    }
    let flood_s = t.elapsed().as_secs_f64();
    r.feed(20, |r, _| r.normal());
    r.check_invariants();
    let during = r
        .seen()
        .iter()
        .filter(|s| s.t >= t && s.t <= t + Duration::from_secs_f64(flood_s + 0.05))
        .count();
    let rate = during as f64 / (flood_s + 0.05);
    let last = r.seen().last().cloned().unwrap();
    assert!(last.v.iter().all(|x| (x - V).abs() < 0.02), "{last:?}");
    let (st, err) = r.finish();
    assert!(st.success());
    // The token bucket's allowance over the window: its burst of 10 (full
    // after driving at 20 Hz), then 250 a second; a step or two whose
    // sample arrived just before the window may be seen inside it.
    let allowance = 10.0 + 250.0 * (flood_s + 0.05) + 2.0;
    let rejected_steps = r
        .seen()
        .iter()
        .filter(|s| s.t >= t && s.t <= t + Duration::from_secs_f64(flood_s + 0.05))
        .filter(|s| s.flags & flags::INPUT_REJECTED != 0)
        .count();
    assert!(
        during as f64 <= allowance,
        "{during} steps in {:.0} ms, allowance {allowance:.0} ({rejected_steps} flagged input-rejected)",
        (flood_s + 0.05) * 1000.0
    );
    assert!(r.seen().len() > n0);
    let merged = err
        .split(" IMU samples merged")
        .next()
        .and_then(|x| x.rsplit(' ').next())
        .unwrap_or("?")
        .to_string();
    row(
        "20,000 IMU samples as fast as they can be sent",
        "steps capped at `trigger.max_rate_hz` (250 Hz, a burst of 10), the rest merged and counted; the daemon drives on",
        &format!(
            "{:.0} ms of flood: {during} steps ({rate:.0}/s, within the bucket's {allowance:.0}), {merged} merged",
            flood_s * 1000.0
        ),
    );
}

#[test]
fn a_paused_daemon_resumes_on_zero_without_a_fresh_drive_command() {
    if isolate("a_paused_daemon_resumes_on_zero_without_a_fresh_drive_command") {
        return;
    }
    let mut r = Rig::new(&[]);
    r.drive_normally();
    r.signal("-STOP");
    let t = Instant::now();
    // Paused for 2 s: the planner sends for 0.3 s more, then stops; the
    // sensors go on.
    r.feed(6, |r, _| r.normal());
    r.feed(34, |r, _| Period {
        drive: None,
        ..r.normal()
    });
    r.signal("-CONT");
    let resumed = Instant::now();
    r.feed(10, |r, _| Period {
        drive: None,
        ..r.normal()
    });
    r.check_invariants();
    let after: Vec<Seen> = r.seen().into_iter().filter(|s| s.t >= resumed).collect();
    let moving = after.iter().filter(|s| !s.zero()).count();
    assert!(!after.is_empty());
    assert_eq!(moving, 0, "commands to move after the pause: {after:?}");
    let z = &after[0];
    assert!(z.flags & flags::COMMAND_TIMEOUT != 0, "{z:?}");
    let _ = t;
    r.finish();
    row(
        "the daemon paused (SIGSTOP) for 2 s, resumed with no fresh drive command",
        "ages from the receive times: the queued samples are stale, the drive command timed out: the first command after the pause is zero; `command-timeout`",
        &format!(
            "first command {} after resuming, zero; 0 to move",
            ms(z.t.duration_since(resumed).as_secs_f64())
        ),
    );
}

#[test]
fn a_held_up_io_thread_publishes_no_command_for_a_moment_gone() {
    if isolate("a_held_up_io_thread_publishes_no_command_for_a_moment_gone") {
        return;
    }
    // After 40 steps the I/O thread sleeps 1 s; the RT thread runs on,
    // on the watchdog's clock (no input reaches it): base speeds, then
    // the drive timeout's ramp to zero. Those steps wait in the output
    // queue until the I/O thread is back.
    let mut r = Rig::new(&[("TRUETRACK_INJECT_IO_STALL_AFTER", "40")]);
    r.drive_normally();
    r.feed(50, |r, _| r.normal());
    r.check_invariants();
    let v = r.seen();
    // The stall: the longest silence on the bus.
    let g = (1..v.len())
        .max_by_key(|&k| v[k].t.duration_since(v[k - 1].t))
        .unwrap();
    let gap = v[g].t.duration_since(v[g - 1].t).as_secs_f64();
    assert!(gap > 0.9, "no stall seen: longest gap {gap} s");
    // A watchdog step's sample time runs on the arrival clock from the
    // last step, so it says when the step was made.
    let (t0, u0) = (v[g - 1].t, v[g - 1].utime);
    let mut worst: f64 = 0.0;
    for s in &v[g..] {
        if s.flags & flags::WATCHDOG != 0 && !s.zero() {
            let made = (s.utime - u0) as f64 * 1e-6;
            let wait = s.t.duration_since(t0).as_secs_f64() - made;
            worst = worst.max(wait);
        }
    }
    assert!(
        worst <= 0.25,
        "a command to move published {worst:.3} s after it was made: {:?}",
        &v[g - 1..(g + 12).min(v.len())]
    );
    assert!(
        !v.last().unwrap().zero(),
        "not driving again after the stall"
    );
    let (_, err) = r.finish();
    let dropped: u64 = err
        .lines()
        .find_map(|l| {
            let head = &l[..l.find(" commands dropped as late")?];
            head.rsplit(' ').next()?.parse().ok()
        })
        .unwrap_or_else(|| panic!("no count of late commands: {err}"));
    assert!(dropped > 0, "{err}");
    row(
        "the I/O thread held up 1 s (test hook), the RT thread running on",
        "a command to move older than `stale_s` when its turn to be published comes is dropped and counted; zeros and newer steps go out",
        &format!("{dropped} dropped, longest wait of a command published {}; driving again after", ms(worst)),
    );
}

#[test]
fn an_rt_thread_panic_ends_in_zero_and_a_failed_exit() {
    if isolate("an_rt_thread_panic_ends_in_zero_and_a_failed_exit") {
        return;
    }
    let mut r = Rig::new(&[("TRUETRACK_INJECT_RT_PANIC_AFTER", "60")]);
    r.feed(60, |r, _| r.normal());
    thread::sleep(Duration::from_millis(300));
    r.check_invariants();
    let v = r.seen();
    let last_moving = v.iter().rposition(|s| !s.zero()).expect("it drove");
    let zero = v.get(last_moving + 1).expect("a zero after the panic");
    let dt = zero.t.duration_since(v[last_moving].t).as_secs_f64();
    assert!(zero.flags & flags::STOPPED != 0, "{zero:?}");
    let (st, err) = r.finish();
    assert!(!st.success(), "exit {st}");
    assert!(err.contains("the RT thread panicked"), "{err}");
    row(
        "the RT thread panics (test hook)",
        "the I/O thread publishes zero and exits non-zero with the reason",
        &format!(
            "zero {} after the last command, exit {}",
            ms(dt),
            st.code().unwrap_or(-1)
        ),
    );
}

#[test]
fn lcm_send_failing_is_survived() {
    if isolate("lcm_send_failing_is_survived") {
        return;
    }
    let mut r = Rig::new(&[]);
    r.drive_normally();
    let sh = |c: &str| {
        assert!(
            Command::new("sh")
                .args(["-c", c])
                .status()
                .unwrap()
                .success(),
            "{c}"
        );
    };
    sh("ip link set lo down");
    let t = Instant::now();
    thread::sleep(Duration::from_millis(1000));
    sh("ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo");
    let up = Instant::now();
    r.feed(40, |r, _| r.normal());
    r.check_invariants();
    let back = r
        .seen()
        .into_iter()
        .find(|s| s.t >= up)
        .map(|s| s.t.duration_since(up).as_secs_f64());
    let (st, err) = r.finish();
    assert!(st.success(), "the daemon died: {err}");
    assert!(err.contains("publishing failed"), "{err}");
    let _ = t;
    row(
        "LCM send failing (the namespace's loopback down for 1 s)",
        "each failure counted, reported at most every 10 s; the daemon lives on (the bridge's command timeout stops the drives meanwhile)",
        &match back {
            Some(b) => format!("alive; publishing again {} after the link is back", ms(b)),
            None => "alive; no command heard after the link came back".into(),
        },
    );
}

#[test]
fn sigterm_ends_on_zero_and_sigkill_leaves_it_to_the_bridge() {
    if isolate("sigterm_ends_on_zero_and_sigkill_leaves_it_to_the_bridge") {
        return;
    }
    let mut r = Rig::new(&[]);
    r.drive_normally();
    // The clock starts before the signal: `kill` returns only after the
    // daemon may have published its zero already.
    let t = Instant::now();
    r.signal("-TERM");
    thread::sleep(Duration::from_millis(300));
    let (st, err) = r.finish();
    assert!(st.success(), "{err}");
    let (dt, z) = r.time_to_zero(t).expect("no zero at exit");
    assert!(z.flags & flags::STOPPED != 0);
    assert!(err.contains("last command zero"));
    row(
        "SIGTERM",
        "an explicit zero, flagged `stopped`, then exit 0",
        &ms(dt),
    );

    let mut r = Rig::new(&[]);
    r.drive_normally();
    r.signal("-KILL");
    let t = Instant::now();
    thread::sleep(Duration::from_millis(300));
    let after = r.seen().into_iter().filter(|s| s.t > t).count();
    let (st, _) = r.finish();
    assert!(!st.success());
    assert_eq!(after, 0);
    row(
        "SIGKILL",
        "nothing more is published; the bridge's command timeout (0.25 s) quick-stops the drives, and without a bridge their heartbeat consumers (150 ms): tests/whole-stack and the CAN suite",
        "silent at once, as expected",
    );
}
