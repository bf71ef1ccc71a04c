//! The daemon's decisions, tested on the pure supervisor: timeouts, stale
//! sensors, bad input, time going backwards, the trigger modes, and the
//! shipped config files.

use truetrack::daemon::config::{DaemonConfig, TriggerMode};
use truetrack::daemon::supervisor::{Input, Source, Step, Supervisor};
use truetrack_core::flags;
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT};

const MS: i64 = 1_000_000;

struct Rig {
    sup: Supervisor,
    t: i64,
    utime: i64,
}

impl Rig {
    fn new(cfg: &DaemonConfig) -> Self {
        Self {
            sup: Supervisor::new(cfg).unwrap(),
            t: 1_000 * MS,
            utime: 5_000_000,
        }
    }
    fn drive(&mut self, v: f64) {
        self.sup.input(&Input::Drive(
            self.t,
            DriveCmdT {
                utime: self.utime,
                forward_velocity: v,
                yaw_rate: 0.0,
            },
        ));
    }
    fn rocker(&mut self) {
        self.sup.input(&Input::Rocker(
            self.t,
            // Level ground (with a rocker angle the wheels would stand at
            // different heights, which the anchored preview reads as
            // terrain to climb; these tests are about the supervisor).
            RockerT {
                utime: self.utime,
                angle: 0.0,
            },
        ));
    }
    fn imu(&mut self, roll: f64) -> Step {
        self.sup
            .input(&Input::Imu(
                self.t,
                ImuT {
                    utime: self.utime,
                    roll,
                    pitch: 0.0,
                    yaw: 0.0,
                },
            ))
            .expect("sensor trigger steps")
    }
    /// One 20 Hz period: drive, rocker, IMU.
    fn period(&mut self) -> Step {
        self.t += 50 * MS;
        self.utime += 50_000;
        self.drive(0.13);
        self.rocker();
        self.imu(0.02)
    }
}

fn has(s: &Step, f: u32) -> bool {
    s.status.flags as u32 & f != 0
}

#[test]
fn normal_steps_command_the_drive_speed() {
    let mut r = Rig::new(&DaemonConfig::default());
    let mut last = None;
    for _ in 0..40 {
        last = Some(r.period());
    }
    let s = last.unwrap();
    assert_eq!(s.cmd.velocity, [0.13; 4]);
    assert_eq!(s.cmd.source_utime, r.utime);
    assert_eq!(
        s.cmd.utime, r.utime,
        "sensor trigger: the IMU sample's utime"
    );
    assert_eq!(
        s.status.flags as u32 & !(flags::PREVIEW | flags::LIMITED),
        0,
        "{:#x}",
        s.status.flags
    );
}

#[test]
fn no_drive_command_yet_means_zero() {
    let mut r = Rig::new(&DaemonConfig::default());
    r.rocker();
    let s = r.imu(0.0);
    assert_eq!(s.cmd.velocity, [0.0; 4]);
    assert!(has(&s, flags::COMMAND_TIMEOUT) && has(&s, flags::STOPPED));
}

#[test]
fn drive_timeout_ramps_to_zero_keeps_publishing_and_resumes() {
    let mut r = Rig::new(&DaemonConfig::default());
    for _ in 0..40 {
        r.period();
    }
    // The operator goes silent; sensors keep coming.
    let mut steps = Vec::new();
    for _ in 0..30 {
        r.t += 50 * MS;
        r.utime += 50_000;
        r.rocker();
        steps.push(r.imu(0.02));
    }
    // Within 0.5 s nothing changes; then 2 m/s² down to zero, and zeros
    // keep coming every step.
    assert_eq!(steps[8].cmd.velocity, [0.13; 4]);
    assert!(has(&steps[10], flags::COMMAND_TIMEOUT));
    assert!(
        (steps[10].cmd.velocity[0] - 0.03).abs() < 1e-12,
        "{:?}",
        steps[10].cmd.velocity
    );
    for s in &steps[11..] {
        assert_eq!(s.cmd.velocity, [0.0; 4]);
        assert!(has(s, flags::COMMAND_TIMEOUT));
    }
    // A fresh command resumes, ramping up again.
    let s = r.period();
    assert!(!has(&s, flags::COMMAND_TIMEOUT));
    assert!(s.cmd.velocity[0] > 0.0);
    let mut last = s;
    for _ in 0..5 {
        last = r.period();
    }
    assert_eq!(last.cmd.velocity, [0.13; 4]);
}

#[test]
fn zero_timeout_disables_it() {
    let mut cfg = DaemonConfig::default();
    cfg.safety.drive_timeout_s = 0.0;
    let mut r = Rig::new(&cfg);
    for _ in 0..20 {
        r.period();
    }
    for _ in 0..100 {
        r.t += 50 * MS;
        r.utime += 50_000;
        r.rocker();
        assert_eq!(r.imu(0.02).cmd.velocity, [0.13; 4]);
    }
}

#[test]
fn stale_rocker_goes_uncompensated_then_stops() {
    let mut r = Rig::new(&DaemonConfig::default());
    for _ in 0..40 {
        r.period();
    }
    let mut steps = Vec::new();
    for _ in 0..30 {
        r.t += 50 * MS;
        r.utime += 50_000;
        r.drive(0.13);
        steps.push(r.imu(0.3)); // a big roll, which would be compensated
    }
    // The last rocker sample is 50 ms older than the first IMU sample here
    // (within the 50 ms skew), 100 ms older than the next: from then on base
    // speeds (no compensation from an old rocker sample), and after 1 s of
    // silence a stop.
    assert!(!has(&steps[0], flags::STALE_ROCKER));
    assert!(has(&steps[1], flags::STALE_ROCKER) && has(&steps[1], flags::UNCOMPENSATED));
    assert_eq!(steps[5].cmd.velocity, [0.13; 4]);
    assert!(!has(&steps[17], flags::STOPPED));
    assert!(has(&steps[25], flags::STOPPED));
    assert_eq!(steps[29].cmd.velocity, [0.0; 4]);
    // The rocker comes back: compensation resumes.
    let s = r.period();
    assert!(!has(&s, flags::STALE_ROCKER | flags::STOPPED));
}

#[test]
fn rocker_too_far_from_the_imu_sample_is_not_used() {
    let mut r = Rig::new(&DaemonConfig::default());
    for _ in 0..20 {
        r.period();
    }
    r.t += 50 * MS;
    r.utime += 50_000;
    r.drive(0.13);
    // Arrives now, but stamped 0.2 s earlier than the IMU sample.
    r.sup.input(&Input::Rocker(
        r.t,
        RockerT {
            utime: r.utime - 200_000,
            angle: 0.2,
        },
    ));
    let s = r.imu(0.0);
    assert!(
        has(&s, flags::STALE_ROCKER) && has(&s, flags::UNCOMPENSATED),
        "{:#x}",
        s.status.flags
    );
}

#[test]
fn bad_input_is_rejected_counted_and_never_moves_the_rover() {
    let mut r = Rig::new(&DaemonConfig::default());
    // Nothing valid yet: NaN everywhere, no motion.
    r.sup.input(&Input::Drive(
        r.t,
        DriveCmdT {
            utime: 1,
            forward_velocity: f64::NAN,
            yaw_rate: 0.0,
        },
    ));
    r.sup.input(&Input::Rocker(
        r.t,
        RockerT {
            utime: 1,
            angle: f64::INFINITY,
        },
    ));
    let s = r
        .sup
        .input(&Input::Imu(
            r.t,
            ImuT {
                utime: 1,
                roll: f64::NAN,
                pitch: 0.0,
                yaw: 0.0,
            },
        ))
        .unwrap();
    assert_eq!(s.cmd.velocity, [0.0; 4]);
    assert!(has(&s, flags::INPUT_REJECTED));
    assert_eq!(r.sup.rejected(), 3);
    for _ in 0..40 {
        r.period();
    }
    // A NaN or out-of-range IMU sample mid-run: the previous command holds
    // for that step, flagged; the next good sample carries on.
    let before = r.period();
    r.t += 50 * MS;
    r.utime += 50_000;
    let s = r.imu(f64::NAN);
    assert!(has(&s, flags::INPUT_REJECTED));
    assert_eq!(s.cmd.velocity, before.cmd.velocity);
    r.utime += 50_000;
    r.t += 50 * MS;
    let s = r.imu(1.2); // 69° of roll
    assert!(has(&s, flags::INPUT_REJECTED));
    assert!(s.cmd.velocity.iter().all(|v| v.abs() <= 0.13 + 1e-12));
    // Undecodable messages (wrong fingerprint, truncated) count too.
    r.sup.input(&Input::Undecodable(r.t, Source::Imu));
    let s = r.period();
    assert!(has(&s, flags::INPUT_REJECTED));
    assert_eq!(s.status.rejected_inputs, 6);
    let s = r.period();
    assert!(
        !has(&s, flags::INPUT_REJECTED),
        "the flag clears once inputs are good"
    );
}

#[test]
fn time_going_backwards_is_rejected_then_resynchronised() {
    let mut r = Rig::new(&DaemonConfig::default());
    for _ in 0..40 {
        r.period();
    }
    let before = r.sup.rejected();
    // The IMU restarts: its clock goes back 4 s and counts up again.
    r.utime -= 4_000_000;
    let mut accepted = None;
    for k in 0..6 {
        let s = r.period();
        if !has(&s, flags::INPUT_REJECTED) && accepted.is_none() {
            accepted = Some(k);
        }
    }
    assert_eq!(
        accepted,
        Some(2),
        "the third sample of the new timeline is accepted"
    );
    assert_eq!(r.sup.rejected() - before, 2);
    let s = r.period();
    assert_eq!(s.cmd.velocity, [0.13; 4]);
}

#[test]
fn timer_trigger_steps_on_ticks_with_the_latest_samples() {
    let mut cfg = DaemonConfig::default();
    cfg.trigger.mode = TriggerMode::Timer;
    let mut r = Rig::new(&cfg);
    r.drive(0.13);
    r.rocker();
    assert!(
        r.sup
            .input(&Input::Imu(
                r.t,
                ImuT {
                    utime: r.utime,
                    ..Default::default()
                }
            ))
            .is_none(),
        "IMU does not trigger"
    );
    let mut last = None;
    for k in 1..=20 {
        // 100 Hz ticks, samples at 20 Hz.
        let now = r.t + k * 10 * MS;
        if k % 5 == 0 {
            r.utime += 50_000;
            r.sup.input(&Input::Drive(
                now,
                DriveCmdT {
                    utime: r.utime,
                    forward_velocity: 0.13,
                    yaw_rate: 0.0,
                },
            ));
            r.sup.input(&Input::Rocker(
                now,
                RockerT {
                    utime: r.utime,
                    angle: 0.0,
                },
            ));
            r.sup.input(&Input::Imu(
                now,
                ImuT {
                    utime: r.utime,
                    ..Default::default()
                },
            ));
        }
        let s = r.sup.input(&Input::Tick(now)).expect("every tick steps");
        assert_eq!(s.cmd.utime, now / 1000, "timer trigger: the tick's time");
        last = Some(s);
    }
    assert_eq!(last.unwrap().cmd.velocity, [0.13; 4]);
    assert!(
        r.sup.input(&Input::Tick(r.t)).is_none(),
        "a tick from the past is ignored"
    );
}

#[test]
fn shipped_configs_load() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
    let oryx = DaemonConfig::load(&root.join("oryx2.toml")).unwrap();
    assert_eq!(
        oryx.controller,
        truetrack_core::ControllerConfig::truetrack()
    );
    assert_eq!(oryx.safety, DaemonConfig::default().safety);
    assert_eq!(oryx.trigger, DaemonConfig::default().trigger);
    let paper = DaemonConfig::load(&root.join("paper.toml")).unwrap();
    assert_eq!(paper.controller, truetrack_core::ControllerConfig::paper());
}

#[test]
fn bad_configs_name_the_file_key_and_reason() {
    let e = DaemonConfig::parse("[safety]\nstale = 1\n", "a.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("a.toml: ") && e.contains("unknown field `stale`"),
        "{e}"
    );
    let e = DaemonConfig::parse("[controller.geometry]\narm_m = -1\n", "b.toml")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "b.toml: invalid `controller.geometry.arm_m`: -1 must be a positive length of at most 10 m"
    );
    let e = DaemonConfig::parse("[controller.estimator]\nkind = \"median\"\n", "c.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("c.toml: in [controller]") && e.contains("unknown variant `median`"),
        "{e}"
    );
    let e = DaemonConfig::parse("[safety]\nstale_s = 2.0\nstop_s = 1.0\n", "d.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("`safety.stop_s`"), "{e}");
    let e = DaemonConfig::parse("[trigger]\nrate_hz = 5000\n", "e.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("`trigger.rate_hz`"), "{e}");
    let e = DaemonConfig::parse("profile = \"fast\"\n", "f.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown variant `fast`"), "{e}");
    // Both threads' CPUs are checked against the kernel's CPU set.
    for key in ["cpu", "io_cpu"] {
        let e = DaemonConfig::parse(&format!("[rt]\n{key} = 100000\n"), "h.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            format!(
                "h.toml: invalid `rt.{key}`: 100000 must be below {}",
                libc::CPU_SETSIZE
            )
        );
    }
    let e = DaemonConfig::parse("[rt]\nstatus_delay_us = 20000\n", "j.toml")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "j.toml: invalid `rt.status_delay_us`: 20000 must be at most 10000"
    );
    let e = DaemonConfig::parse("[rt]\nlinger_us = 10001\n", "l.toml")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "l.toml: invalid `rt.linger_us`: 10001 must be at most 10000"
    );
    let c = DaemonConfig::parse("[rt]\nlinger_us = 10000\n", "l.toml").unwrap();
    assert_eq!(c.rt.linger_us, 10_000);
    let c = DaemonConfig::parse("[rt]\ncpu = 1\nio_cpu = 0\n", "i.toml").unwrap();
    assert_eq!((c.rt.cpu, c.rt.io_cpu), (Some(1), Some(0)));
    // Called directly, an impossible CPU is an error, not a panic.
    let e = truetrack::daemon::os::pin_to(libc::CPU_SETSIZE as usize).unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{e}");
    // Overrides merge over the profile.
    let c = DaemonConfig::parse(
        "profile = \"paper\"\n[controller.compensation]\nmax_speed_mps = 1.0\n",
        "g",
    )
    .unwrap();
    assert_eq!(c.controller.compensation.max_speed_mps, 1.0);
    assert_eq!(
        c.controller.estimator,
        truetrack_core::ControllerConfig::paper().estimator
    );
}

#[test]
fn a_latched_imu_and_a_zero_drive_command_ramp_to_zero_on_the_arrival_clock() {
    let mut r = Rig::new(&DaemonConfig::default());
    for _ in 0..40 {
        r.period();
    }
    // The IMU repeats its last `utime` (a latched driver) and the planner
    // says stop: each step may change a wheel by at most 2 m/s² x 50 ms.
    let mut prev = 0.13;
    let mut zero_after = None;
    for k in 0..10 {
        r.t += 50 * MS;
        r.drive(0.0);
        r.rocker();
        let s = r.imu(0.02);
        let v = s.cmd.velocity[0];
        assert!(has(&s, flags::INPUT_REJECTED), "{:?}", s.status);
        assert!(
            (prev - v) <= 2.0 * 0.05 + 1e-12 && v <= prev,
            "{prev} -> {v}"
        );
        prev = v;
        if v == 0.0 && zero_after.is_none() {
            zero_after = Some(k + 1);
        }
    }
    assert_eq!(
        zero_after,
        Some(2),
        "0.13 m/s at 2 m/s² takes two 50 ms steps"
    );
}

#[test]
fn the_guard_holds_every_profile_to_the_limits() {
    // The paper profile has no acceleration limit of its own; the daemon's
    // guard applies one, and a non-finite output would ramp to zero.
    let cfg = DaemonConfig::for_profile(truetrack_core::Profile::Paper);
    let mut r = Rig::new(&cfg);
    let mut prev = [0.0f64; 4];
    for _ in 0..60 {
        let s = r.period();
        for (v, p) in s.cmd.velocity.iter().zip(prev) {
            assert!(v.abs() <= cfg.safety.max_speed_mps);
            assert!((v - p).abs() <= cfg.safety.max_accel_mps2 * 0.05 + 1e-12);
        }
        prev = s.cmd.velocity;
    }
    assert!(prev.iter().all(|v| (v - 0.13).abs() < 0.01), "{prev:?}");
}

#[test]
fn the_watchdog_steps_when_the_imu_goes_quiet() {
    let mut r = Rig::new(&DaemonConfig::default());
    for _ in 0..40 {
        r.period();
    }
    let last_imu = r.t;
    // Not due while the IMU is fresh.
    assert!(r.sup.input(&Input::Watchdog(last_imu + 100 * MS)).is_none());
    let due = r.sup.watchdog_due().unwrap();
    assert_eq!(due, last_imu + 200 * MS + 1);
    let mut seen = Vec::new();
    let mut t = due;
    while t < last_imu + 1_500 * MS {
        r.drive(0.13);
        if let Some(s) = r.sup.input(&Input::Watchdog(t)) {
            seen.push((t, s));
        }
        r.t = t;
        t += 10 * MS;
    }
    // 20 Hz from 0.2 s: base speeds, then a stop after 1 s.
    let first = &seen[0].1;
    assert!(has(first, flags::WATCHDOG) && has(first, flags::STALE_IMU));
    assert!(has(first, flags::UNCOMPENSATED));
    let stopped = seen
        .iter()
        .find(|(_, s)| has(s, flags::STOPPED))
        .expect("stopped");
    assert!(stopped.0 > last_imu + 1_000 * MS && stopped.0 <= last_imu + 1_060 * MS);
    let gaps: Vec<i64> = seen.windows(2).map(|w| w[1].0 - w[0].0).collect();
    assert!(gaps.iter().all(|g| *g == 50 * MS), "{gaps:?}");
    // Sample times go on increasing.
    assert!(seen.windows(2).all(|w| w[1].1.cmd.utime > w[0].1.cmd.utime));
}

#[test]
fn out_of_range_drive_commands_refresh_no_timeout() {
    let mut r = Rig::new(&DaemonConfig::default());
    for _ in 0..20 {
        r.period();
    }
    let mut last = None;
    for _ in 0..20 {
        r.t += 50 * MS;
        r.utime += 50_000;
        r.drive(5.0);
        r.rocker();
        last = Some(r.imu(0.02));
    }
    let s = last.unwrap();
    assert!(has(&s, flags::COMMAND_TIMEOUT) && has(&s, flags::STOPPED));
    assert_eq!(s.cmd.velocity, [0.0; 4]);
    assert!(s.status.rejected_inputs >= 20);
}

#[test]
fn a_late_sample_is_absorbed_without_a_step() {
    let mut r = Rig::new(&DaemonConfig::default());
    for _ in 0..20 {
        r.period();
    }
    let old = Input::Imu(
        r.t + 10 * MS,
        ImuT {
            utime: r.utime + 10_000,
            roll: 0.0,
            pitch: 0.0,
            yaw: 0.0,
        },
    );
    assert!(r.sup.is_late(&old, r.t + 500 * MS));
    assert!(!r.sup.is_late(&old, r.t + 100 * MS));
    let merged = r.sup.merged();
    r.sup.absorb(&old);
    assert_eq!(r.sup.merged(), merged + 1);
}

#[test]
fn the_rate_cap_counts_no_interval_twice_when_arrivals_jitter() {
    // 2,000 samples over 0.2 s of arrival time whose stamps step back and
    // forth by 80 µs (a receive clock that is not strictly monotone): the
    // bucket lets through its burst of 10 and 250 a second, no more.
    let mut r = Rig::new(&DaemonConfig::default());
    r.drive(0.13);
    r.rocker();
    let t0 = r.t;
    let mut steps = 0;
    for k in 0..2_000i64 {
        let jitter = if k % 2 == 0 { 80_000 } else { -80_000 };
        let at = t0 + k * 100_000 + jitter;
        let s = r.sup.input(&Input::Imu(
            at,
            ImuT {
                utime: r.utime + k * 100,
                roll: 0.0,
                pitch: 0.0,
                yaw: 0.0,
            },
        ));
        steps += s.is_some() as usize;
    }
    let allowance = 10.0 + 250.0 * 0.2 + 1.0;
    assert!(steps as f64 <= allowance, "{steps} steps");
    assert!(steps >= 50, "{steps} steps");
    assert!(r.sup.merged() as usize >= 2_000 - steps);
}
