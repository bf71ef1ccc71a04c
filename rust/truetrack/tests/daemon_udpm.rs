//! The daemon over real UDP multicast, each test in its own network
//! namespace: determinism against the golden log and `truetrack replay`
//! with lcm-logplayer at -s 1 and -s 10, bad messages on the wire, shutdown,
//! the RT thread's system calls under strace, and when each status goes
//! out against its command.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::rc::Rc;
use std::time::{Duration, Instant};

use lcm::{Channel, EventLog, Lcm, Message, Mode, DEFAULT_QUEUE};
use testnet::{isolate, LCM_URL};
use truetrack_msgs::truetrack::{DriveCmdT, FfStatusT, GyroT, ImuT, RockerT, WheelCmdT};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn golden() -> PathBuf {
    root().join("tests/golden/trapezoid-realistic.lcmlog")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("truetrack-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn daemon(extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_truetrack"))
        .args(["run", "--lcm-url", LCM_URL])
        .args(extra)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn stop(child: Child, signal: &str) -> String {
    Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    finish(child)
}

fn finish(mut child: Child) -> String {
    let st = child.wait().unwrap();
    assert!(st.success(), "daemon exit {st}");
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    err
}

/// Pairs each command with the status published with it (same `utime`,
/// next on the status channel) and keeps the steps the IMU triggered: the
/// watchdog's, which the daemon makes on its own clock while no IMU sample
/// comes (before and after a log plays), are left out. The shutdown zero
/// stays.
#[derive(Default)]
struct Pairer {
    pending: Option<(i64, [u64; 4])>,
    out: Vec<(i64, [u64; 4])>,
}

impl Pairer {
    fn cmd(&mut self, c: &WheelCmdT) {
        if let Some(p) = self.pending.take() {
            self.out.push(p); // no status followed: the shutdown zero
        }
        self.pending = Some((c.utime, c.velocity.map(f64::to_bits)));
    }
    fn status(&mut self, st: &FfStatusT) {
        if let Some(p) = self.pending.take() {
            if st.utime != p.0 || st.flags as u32 & truetrack_core::flags::WATCHDOG == 0 {
                self.out.push(p);
            }
        }
    }
    fn finish(mut self) -> Vec<(i64, [u64; 4])> {
        if let Some(p) = self.pending.take() {
            self.out.push(p);
        }
        self.out
    }
}

/// The IMU-triggered wheel commands of a log, as exact bits.
fn commands(log: &Path) -> Vec<(i64, [u64; 4])> {
    let mut p = Pairer::default();
    for e in EventLog::open(log, Mode::Read).unwrap() {
        if e.channel == "ROVER_WHEEL_CMD" {
            p.cmd(&WheelCmdT::decode(&e.data).unwrap());
        } else if e.channel == "ROVER_FF_STATUS" {
            p.status(&FfStatusT::decode(&e.data).unwrap());
        }
    }
    p.finish()
}

type Cmds = Rc<RefCell<Pairer>>;

fn collect(lcm: &mut Lcm) -> Cmds {
    let got: Cmds = Rc::default();
    let g = got.clone();
    lcm.subscribe::<WheelCmdT, _>("ROVER_WHEEL_CMD", DEFAULT_QUEUE, move |_, m| {
        g.borrow_mut().cmd(&m.unwrap());
    })
    .unwrap();
    let g = got.clone();
    lcm.subscribe::<FfStatusT, _>("ROVER_FF_STATUS", DEFAULT_QUEUE, move |_, m| {
        g.borrow_mut().status(&m.unwrap());
    })
    .unwrap();
    got
}

fn taken(c: Cmds) -> Vec<(i64, [u64; 4])> {
    Rc::try_unwrap(c)
        .map(|p| p.into_inner().finish())
        .unwrap_or_else(|c| std::mem::take(&mut *c.borrow_mut()).finish())
}

fn pump(lcm: &mut Lcm, dur: Duration) {
    let start = Instant::now();
    while start.elapsed() < dur {
        lcm.handle_timeout(Duration::from_millis(20)).unwrap();
    }
}

/// Largest difference in m/s between the commands the golden log's live
/// daemon recorded and those replay gives now. The log was recorded by an
/// earlier build: a restructured step may differ in float order, far
/// below this, and in nothing else.
const GOLDEN_TOLERANCE: f64 = 1e-12;

/// The golden log's inputs replayed by this build, into `dir`.
/// Every `ff_status_t` the daemon publishes, as it comes.
fn statuses(lcm: &mut Lcm) -> Rc<RefCell<Vec<FfStatusT>>> {
    let status: Rc<RefCell<Vec<FfStatusT>>> = Rc::default();
    let s = status.clone();
    lcm.subscribe::<FfStatusT, _>("ROVER_FF_STATUS", DEFAULT_QUEUE, move |_, m| {
        s.borrow_mut().push(m.unwrap())
    })
    .unwrap();
    status
}

/// The daemon's inputs for one sample at `1 s + k × 50 ms` on the sensor
/// clock: a drive command of 0.13 m/s and a level rocker, then (after
/// anything the caller publishes between) the IMU sample.
struct Inputs {
    imu: Channel,
    rocker: Channel,
    drive: Channel,
}

impl Inputs {
    fn new() -> Self {
        Self {
            imu: Channel::new("ROVER_IMU").unwrap(),
            rocker: Channel::new("ROVER_ROCKER").unwrap(),
            drive: Channel::new("ROVER_DRIVE").unwrap(),
        }
    }

    fn utime(k: i64) -> i64 {
        1_000_000 + k * 50_000
    }

    fn drive_and_rocker(&self, lcm: &Lcm, k: i64) {
        let utime = Self::utime(k);
        let d = DriveCmdT {
            utime,
            forward_velocity: 0.13,
            yaw_rate: 0.0,
        };
        lcm.publish_message(&self.drive, &d).unwrap();
        lcm.publish_message(&self.rocker, &RockerT { utime, angle: 0.0 })
            .unwrap();
    }

    fn imu(&self, lcm: &Lcm, k: i64, roll: f64, yaw: f64) {
        let m = ImuT {
            utime: Self::utime(k),
            roll,
            pitch: 0.0,
            yaw,
        };
        lcm.publish_message(&self.imu, &m).unwrap();
    }

    fn sample(&self, lcm: &Lcm, k: i64, roll: f64) {
        self.drive_and_rocker(lcm, k);
        self.imu(lcm, k, roll, 0.0);
    }
}

/// Of the statuses of samples `0..phases × len` (by their `utime`), how
/// many each phase of `len` samples has, and how many carry `flag`.
fn per_phase(
    status: &[FfStatusT],
    len: usize,
    phases: usize,
    flag: u32,
) -> (Vec<usize>, Vec<usize>) {
    let (mut seen, mut with) = (vec![0; phases], vec![0; phases]);
    for st in status.iter().filter(|st| st.utime >= 1_000_000) {
        let k = ((st.utime - 1_000_000) / 50_000) as usize;
        if k >= phases * len {
            continue;
        }
        seen[k / len] += 1;
        if st.flags as u32 & flag != 0 {
            with[k / len] += 1;
        }
    }
    (seen, with)
}

fn replayed_golden(dir: &Path) -> Vec<(i64, [u64; 4])> {
    let out = dir.join("replayed.lcmlog");
    let o = Command::new(env!("CARGO_BIN_EXE_truetrack"))
        .args(["replay", "--log"])
        .arg(golden())
        .arg("--out")
        .arg(&out)
        .args(["--check", "--tolerance", &GOLDEN_TOLERANCE.to_string()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("check: all 280 commands within"), "{err}");
    commands(&out)
}

#[test]
fn replay_reproduces_the_golden_log() {
    let replayed = replayed_golden(&tmp("replay"));
    let live = commands(&golden());
    assert_eq!(replayed.len(), 280);
    assert_eq!(live.len(), 281, "280 steps and the shutdown zero");
    let mut worst = 0.0f64;
    for (k, (l, r)) in live[..280].iter().zip(&replayed).enumerate() {
        assert_eq!(l.0, r.0, "step {k}: time");
        for w in 0..4 {
            let d = (f64::from_bits(l.1[w]) - f64::from_bits(r.1[w])).abs();
            assert!(d <= GOLDEN_TOLERANCE, "step {k} wheel {w}: {d:e} m/s");
            worst = worst.max(d);
        }
    }
    println!("golden log: 280 steps, largest difference {worst:e} m/s");
    assert_eq!(
        live[280].1,
        [0f64.to_bits(); 4],
        "the last command recorded is zero"
    );
}

#[test]
fn a_check_outside_its_tolerance_fails() {
    // The paper profile's commands are millimetres per second off the
    // recorded truetrack ones: far outside 1e-12 m/s, inside 1 m/s.
    let dir = tmp("check-tolerance");
    let run = |tol: &str| {
        Command::new(env!("CARGO_BIN_EXE_truetrack"))
            .args(["replay", "--profile", "paper", "--log"])
            .arg(golden())
            .arg("--out")
            .arg(dir.join("paper.lcmlog"))
            .arg("--check")
            .arg(format!("--tolerance={tol}"))
            .output()
            .unwrap()
    };
    let o = run("1e-12");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("check failed"));
    assert!(run("1").status.success());
    let o = run("-1");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("non-negative"));
}

#[test]
fn live_runs_fed_by_lcm_logplayer_match_replay_bit_for_bit() {
    if isolate("live_runs_fed_by_lcm_logplayer_match_replay_bit_for_bit") {
        return;
    }
    // Live against this build's replay, bit for bit: the same code fed
    // the same inputs by lcm-logplayer at any speed.
    let want = replayed_golden(&tmp("logplayer-want"));
    // At -s 10 lcm-logplayer delivers the 20 Hz log at about 400 Hz, above
    // the default step-rate cap (250 Hz, which keeps the CAN bus under 40 %
    // load): raised here, since this is about determinism, not the cap.
    let cfg = tmp("logplayer").join("fast.toml");
    std::fs::write(&cfg, "[trigger]\nmax_rate_hz = 2000.0\n").unwrap();
    for speed in ["1", "10"] {
        let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
        let got = collect(&mut lcm);
        let d = daemon(&["--config", cfg.to_str().unwrap()]);
        pump(&mut lcm, Duration::from_millis(400));
        let mut player = Command::new("/usr/bin/lcm-logplayer")
            .args([
                "-s",
                speed,
                "-e",
                "^ROVER_(IMU|ROCKER|DRIVE|WHEEL_STATE)$",
                "-l",
                LCM_URL,
            ])
            .arg(golden())
            .spawn()
            .unwrap();
        while player.try_wait().unwrap().is_none() {
            lcm.handle_timeout(Duration::from_millis(20)).unwrap();
        }
        pump(&mut lcm, Duration::from_millis(300));
        stop(d, "-INT");
        pump(&mut lcm, Duration::from_millis(200));
        let got = taken(got);
        assert_eq!(got.len(), 281, "-s {speed}: 280 steps and a final zero");
        if let Some(i) = (0..280).find(|&i| got[i] != want[i]) {
            panic!(
                "-s {speed}: live commands differ from replay from step {i}: live {:?}, \
                 replay {:?}",
                &got[i..(i + 3).min(280)],
                &want[i..(i + 3).min(280)]
            );
        }
        assert_eq!(got[280].1, [0f64.to_bits(); 4]);
    }
}

#[test]
fn bad_messages_are_survived_counted_and_shutdown_ends_on_zero() {
    if isolate("bad_messages_are_survived_counted_and_shutdown_ends_on_zero") {
        return;
    }
    let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let got = collect(&mut lcm);
    let status = statuses(&mut lcm);
    // Under strace, to see the RT thread's system calls.
    let trace = tmp("strace").join("futex.txt");
    let d = Command::new("strace")
        .args(["-f", "-qq", "-e", "trace=futex", "-o"])
        .arg(&trace)
        .arg(env!("CARGO_BIN_EXE_truetrack"))
        .args(["run", "--lcm-url", LCM_URL])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    pump(&mut lcm, Duration::from_millis(600));
    let inputs = Inputs::new();
    let imu = inputs.imu.clone();
    for k in 0..200 {
        match k {
            100 => lcm
                .publish_message(
                    &imu,
                    &RockerT {
                        utime: 1,
                        angle: 0.0,
                    },
                )
                .unwrap(), // wrong fingerprint
            101 => lcm.publish(&imu, &[1, 2, 3]).unwrap(), // truncated
            102 => inputs.sample(&lcm, k, f64::NAN),
            103 => inputs.sample(&lcm, k, 2.0), // 115° of roll
            _ => inputs.sample(&lcm, k, 0.0),
        }
        pump(&mut lcm, Duration::from_millis(10));
    }
    pump(&mut lcm, Duration::from_millis(300));
    // SIGTERM goes to the daemon, strace's child, not to strace.
    Command::new("pkill")
        .args(["-TERM", "-P", &d.id().to_string()])
        .status()
        .unwrap();
    let err = finish(d);
    pump(&mut lcm, Duration::from_millis(300));
    let got = taken(got);
    let status = status.borrow();
    assert!(
        got.len() >= 199,
        "the daemon kept publishing: {}",
        got.len()
    );
    assert_eq!(
        got.last().unwrap().1,
        [0f64.to_bits(); 4],
        "the last command is zero"
    );
    assert!(got
        .iter()
        .all(|(_, v)| v.iter().all(|b| f64::from_bits(*b).abs() <= 0.13 + 1e-9)));
    let rejected = status.iter().map(|s| s.rejected_inputs).max().unwrap();
    assert_eq!(
        rejected, 4,
        "wrong fingerprint, truncated, NaN, out of range"
    );
    let flagged = status
        .iter()
        .filter(|s| s.flags as u32 & truetrack_core::flags::INPUT_REJECTED != 0)
        .count();
    assert!(flagged >= 2, "rejections flagged in ff_status: {flagged}");
    assert!(
        err.contains("stopped after") && err.contains("last command zero"),
        "{err}"
    );
    // The RT thread's tid, and its futex calls (a contended lock or a
    // blocking wait in userspace would show here).
    let tid: String = err
        .lines()
        .find_map(|l| l.strip_prefix("truetrack: rt thread tid "))
        .expect("the daemon prints its RT thread's tid")
        .to_string();
    let text = std::fs::read_to_string(&trace).unwrap();
    let rt_futex: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with(&format!("{tid} ")) && l.contains("futex("))
        .collect();
    assert!(
        text.lines().count() > 0,
        "strace saw the other threads' futex calls"
    );
    assert!(
        rt_futex.is_empty(),
        "the RT thread made futex calls:\n{}",
        rt_futex.join("\n")
    );
}

/// The optional gyro over the wire: its rates are fused when they belong
/// to the IMU sample (same `utime`), and a step uses the angles alone when
/// they do not, when they are NaN or beyond range (rejected and counted),
/// or when none come. Never a stop or a fault: the gyro is optional.
#[test]
fn gyro_rates_are_used_only_when_they_belong_to_the_sample() {
    if isolate("gyro_rates_are_used_only_when_they_belong_to_the_sample") {
        return;
    }
    let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let status = statuses(&mut lcm);
    let d = daemon(&[]);
    pump(&mut lcm, Duration::from_millis(600));
    let inputs = Inputs::new();
    let gyro = Channel::new("ROVER_GYRO").unwrap();
    // Phases of 40 samples: rates of the sample; rates 1 s old; NaN
    // rates; none; 100 rad/s; rates of the sample again.
    let phase = |k: i64| k / 40;
    for k in 0..240i64 {
        let utime = Inputs::utime(k);
        inputs.drive_and_rocker(&lcm, k);
        let rate = 0.02 * (k as f64 * 0.1).sin();
        let g = |utime, x| GyroT {
            utime,
            rate_x: x,
            rate_y: 0.0,
            rate_z: 0.0,
        };
        match phase(k) {
            0 | 5 => lcm.publish_message(&gyro, &g(utime, rate)).unwrap(),
            1 => lcm
                .publish_message(&gyro, &g(utime - 1_000_000, rate))
                .unwrap(),
            2 => lcm.publish_message(&gyro, &g(utime, f64::NAN)).unwrap(),
            4 => lcm.publish_message(&gyro, &g(utime, 100.0)).unwrap(),
            _ => {}
        }
        inputs.imu(&lcm, k, 0.002 * (k as f64 * 0.1).cos(), 0.0);
        pump(&mut lcm, Duration::from_millis(10));
    }
    pump(&mut lcm, Duration::from_millis(300));
    let err = stop(d, "-INT");
    pump(&mut lcm, Duration::from_millis(200));
    let status = status.borrow();
    // The samples' steps (the watchdog's zeros before the first and
    // after the last are not theirs).
    let samples = Inputs::utime(0)..Inputs::utime(240);
    for st in status.iter().filter(|st| samples.contains(&st.utime)) {
        assert_eq!(
            st.flags as u32 & truetrack_core::flags::STOPPED,
            0,
            "no stop for a gyro fault: {st:?}"
        );
    }
    let (seen, used) = per_phase(&status, 40, 6, truetrack_core::flags::GYRO);
    assert!(seen.iter().all(|&n| n >= 38), "steps per phase: {seen:?}");
    // The first step of a phase with rates has no fused attitude yet.
    assert!(used[0] >= 38 && used[5] >= 38, "used: {used:?}");
    assert_eq!(&used[1..5], &[0, 0, 0, 0], "used: {used:?}");
    let rejected = status.iter().map(|s| s.rejected_inputs).max().unwrap();
    assert_eq!(rejected, 80, "NaN and out-of-range rates are rejected");
    assert!(err.contains("stopped after"), "{err}");
}

/// Heading hold switched on and off while running: SIGHUP re-reads the
/// config file; a file that does not load is refused and the running
/// configuration kept.
#[test]
fn sighup_reloads_heading_hold() {
    if isolate("sighup_reloads_heading_hold") {
        return;
    }
    let dir = tmp("reload");
    let cfg = dir.join("daemon.toml");
    std::fs::write(&cfg, "[controller.heading]\nenabled = false\n").unwrap();
    let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let status = statuses(&mut lcm);
    let d = daemon(&["--config", cfg.to_str().unwrap()]);
    pump(&mut lcm, Duration::from_millis(600));
    let inputs = Inputs::new();
    let hup = |child: &Child| {
        Command::new("kill")
            .args(["-HUP", &child.id().to_string()])
            .status()
            .unwrap();
    };
    // Phases of 30 samples: as started (off); after a reload that turns
    // it on; after a bad file (still on); after a reload that turns it off.
    for k in 0..120i64 {
        match k {
            30 => {
                std::fs::write(&cfg, "[controller.heading]\nenabled = true\n").unwrap();
                hup(&d);
            }
            60 => {
                std::fs::write(&cfg, "[controller.heading]\nenabled = 3\n").unwrap();
                hup(&d);
            }
            90 => {
                std::fs::write(&cfg, "[controller.heading]\nenabled = false\n").unwrap();
                hup(&d);
            }
            _ => {}
        }
        if k % 30 == 0 {
            // The signal is handled between two samples.
            pump(&mut lcm, Duration::from_millis(150));
        }
        inputs.drive_and_rocker(&lcm, k);
        // Drifting left: heading hold steers right.
        inputs.imu(&lcm, k, 0.0, 0.001 * k as f64);
        pump(&mut lcm, Duration::from_millis(10));
    }
    pump(&mut lcm, Duration::from_millis(300));
    let err = stop(d, "-INT");
    let status = status.borrow();
    let (seen, on) = per_phase(&status, 30, 4, truetrack_core::flags::HEADING);
    assert!(seen.iter().all(|&n| n >= 29), "{seen:?}");
    assert_eq!(on[0], 0, "{on:?}");
    assert!(on[1] >= 29 && on[2] >= 29, "{on:?}\n{err}");
    assert_eq!(on[3], 0, "{on:?}");
    assert!(err.contains("heading hold on"), "{err}");
    assert!(err.contains("reload refused"), "{err}");
    assert!(err.contains("heading hold off"), "{err}");
}

#[test]
fn a_timer_trigger_config_replays_its_ticks() {
    let dir = tmp("timer-replay");
    let cfg = dir.join("timer.toml");
    std::fs::write(&cfg, "[trigger]\nmode = \"timer\"\nrate_hz = 50.0\n").unwrap();
    let out = dir.join("replayed.lcmlog");
    let o = Command::new(env!("CARGO_BIN_EXE_truetrack"))
        .args(["replay", "--log"])
        .arg(golden())
        .arg("--out")
        .arg(&out)
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let n = commands(&out).len();
    // Ticks at 50 Hz on the log's clock, from its first input to its last.
    let span_s = {
        let ts: Vec<i64> = EventLog::open(&golden(), Mode::Read)
            .unwrap()
            .filter(|e| {
                [
                    "ROVER_IMU",
                    "ROVER_ROCKER",
                    "ROVER_DRIVE",
                    "ROVER_WHEEL_STATE",
                ]
                .contains(&e.channel.as_str())
            })
            .map(|e| e.timestamp)
            .collect();
        (ts[ts.len() - 1] - ts[0]) as f64 * 1e-6
    };
    let want = span_s * 50.0;
    assert!(
        (n as f64 - want).abs() <= 2.0,
        "{n} ticks replayed over {span_s:.2} s at 50 Hz"
    );
}

/// What arrived on the command and status channels, in arrival order:
/// (is a status, its `utime`, liblcm's receive time in µs).
fn outputs(lcm: &mut Lcm) -> Rc<RefCell<Vec<(bool, i64, i64)>>> {
    let seen: Rc<RefCell<Vec<(bool, i64, i64)>>> = Rc::default();
    for (channel, is_status) in [("ROVER_WHEEL_CMD", false), ("ROVER_FF_STATUS", true)] {
        let s = seen.clone();
        lcm.subscribe_raw(channel, DEFAULT_QUEUE, move |r| {
            let utime = if is_status {
                FfStatusT::decode(r.data).unwrap().utime
            } else {
                WheelCmdT::decode(r.data).unwrap().utime
            };
            s.borrow_mut().push((is_status, utime, r.recv_utime));
        })
        .unwrap();
    }
    seen
}

/// A step's status goes out `rt.status_delay_us` after its command, and
/// never after the next step's command: with the delay shorter than the
/// samples' period, and with it longer (each status then goes out just
/// before the next command), every command is followed by its own status
/// and by nothing else first, down to the shutdown's zero.
#[test]
fn each_status_follows_its_command_and_comes_before_the_next() {
    if isolate("each_status_follows_its_command_and_comes_before_the_next") {
        return;
    }
    let dir = tmp("status-delay");
    let inputs = Inputs::new();
    for (delay_us, period_ms) in [(2000u32, 50u64), (10_000, 5), (0, 5)] {
        let cfg = dir.join(format!("delay{delay_us}.toml"));
        std::fs::write(&cfg, format!("[rt]\nstatus_delay_us = {delay_us}\n")).unwrap();
        let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
        let seen = outputs(&mut lcm);
        let d = daemon(&["--config", cfg.to_str().unwrap()]);
        pump(&mut lcm, Duration::from_millis(600));
        // Samples on a steady grid: handled in between, 1 ms at a time.
        let start = Instant::now();
        for k in 0..60u32 {
            inputs.sample(&lcm, i64::from(k), 0.0);
            let next = start + Duration::from_millis(period_ms) * (k + 1);
            while Instant::now() < next {
                lcm.handle_timeout(Duration::from_millis(1)).unwrap();
            }
        }
        let err = stop(d, "-TERM");
        pump(&mut lcm, Duration::from_millis(300));
        // From the first sample's command on (a watchdog step's status
        // before it may still have been pending when the sample came).
        let all = seen.borrow();
        let first = all
            .iter()
            .position(|&(status, utime, _)| !status && utime == Inputs::utime(0))
            .expect("the first sample's command");
        let seen = &all[first..];
        let what = |i: usize| {
            format!(
                "delay {delay_us} µs, every {period_ms} ms: {:?}",
                &seen[i.saturating_sub(3)..(i + 3).min(seen.len())]
            )
        };
        assert!(seen.len() >= 2 * 55, "{} outputs; {err}", seen.len());
        // Pairs: a command, then the status of the same step.
        assert_eq!(
            seen.len() % 2,
            0,
            "delay {delay_us} µs: an unpaired output; {seen:?}"
        );
        let mut gaps = Vec::new();
        for (i, pair) in seen.chunks(2).enumerate() {
            let (c, s) = (pair[0], pair[1]);
            assert!(
                !c.0 && s.0,
                "output {}: not a command then a status: {}",
                2 * i,
                what(2 * i)
            );
            assert_eq!(
                c.1,
                s.1,
                "output {}: a status of another step: {}",
                2 * i,
                what(2 * i)
            );
            gaps.push(s.2 - c.2);
        }
        gaps.sort_unstable();
        let median = gaps[gaps.len() / 2];
        if delay_us == 2000 {
            // Received at least half the delay apart (the two datagrams'
            // own delivery times differ by far less).
            assert!(median >= 1000, "median gap {median} µs with a 2 ms delay");
        }
    }
}

/// The CPUs a thread of process `pid` may run on, as the kernel lists
/// them (`0-1`, `1`).
fn cpus_allowed(pid: u32, tid: u32) -> String {
    std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/status"))
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .unwrap()
        .trim()
        .to_string()
}

/// The daemon's RT thread, by its name.
fn rt_tid(pid: u32) -> u32 {
    std::fs::read_dir(format!("/proc/{pid}/task"))
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .find(|tid: &u32| {
            std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/comm"))
                .is_ok_and(|c| c.trim() == "truetrack-rt")
        })
        .expect("the RT thread")
}

/// `rt.pin_while_anticipating` (the default): samples at 200 Hz, which the
/// RT thread anticipates, pin it to the last CPU and the I/O thread (the
/// main thread) to the one before; at 1 kHz, which it does not
/// anticipate, both run on every CPU again. On one CPU nothing is pinned.
#[test]
fn the_threads_are_pinned_only_while_anticipating() {
    if isolate("the_threads_are_pinned_only_while_anticipating") {
        return;
    }
    // The step-rate cap (250 Hz by default) above the 1 kHz samples, so
    // that each is stepped.
    let cfg = tmp("pinning").join("fast.toml");
    std::fs::write(&cfg, "[trigger]\nmax_rate_hz = 5000.0\n").unwrap();
    let lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let d = daemon(&["--config", cfg.to_str().unwrap()]);
    std::thread::sleep(Duration::from_millis(600));
    let pid = d.id();
    let rt = rt_tid(pid);
    let every = cpus_allowed(pid, pid);
    let inputs = Inputs::new();
    // The sender above the host's other work (as root; otherwise as it
    // is), so that its pacing holds while other tests run.
    let param = libc::sched_param { sched_priority: 10 };
    // SAFETY: sets this thread's own scheduling from a valid parameter.
    let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    // Paced on a steady grid, `period_us` apart, for `n` samples from `k0`.
    // Every 25 samples of the second half, both threads' CPUs, and whether
    // the 60 samples before went out on time (each within 1.5 periods of
    // the last).
    let drive = |k0: i64, n: i64, period_us: u64| {
        let start = Instant::now();
        let period = Duration::from_micros(period_us);
        let mut seen = Vec::new();
        let (mut last, mut late_at) = (None::<Instant>, -1i64);
        for k in 0..n {
            inputs.sample(&lcm, k0 + k, 0.0);
            let now = Instant::now();
            if last.is_some_and(|l| now - l > period * 3 / 2) {
                late_at = k;
            }
            last = Some(now);
            if 2 * k >= n && (n - 1 - k) % 25 == 0 {
                let cpus = (cpus_allowed(pid, rt), cpus_allowed(pid, pid));
                seen.push((cpus, k - late_at > 60));
            }
            let next = start + period * (k + 1) as u32;
            while Instant::now() < next {
                std::thread::sleep(Duration::from_micros(100));
            }
        }
        seen
    };
    let at_200 = drive(0, 100, 5000).pop().unwrap().0;
    // At 1 kHz the daemon anticipates nothing, so it unpins. A sender held
    // up for 2 ms or more (a loaded host) shows it a longer period, which
    // it anticipates, pinned, and it unpins only after 50 samples without
    // (`UNPIN_AFTER`); so only readings after 60 samples on time count,
    // and most of them must be unpinned (all, on a quiet host). A daemon
    // that never unpins fails.
    let mut at_1000 = Vec::new();
    for round in 0..6 {
        at_1000.extend(
            drive(100 + 500 * round, 500, 1000)
                .into_iter()
                .filter(|r| r.1),
        );
        if at_1000.len() >= 5 {
            break;
        }
    }
    let err = stop(d, "-TERM");
    // The kernel's list (`0-3,6`) expanded, highest last.
    let listed: Vec<usize> = every
        .split(',')
        .flat_map(|r| {
            let (a, b) = r.split_once('-').unwrap_or((r, r));
            a.parse().unwrap()..=b.parse().unwrap()
        })
        .collect();
    if listed.len() < 2 {
        assert_eq!(at_200, (every.clone(), every.clone()), "{err}");
    } else {
        let n = listed.len();
        assert_eq!(
            at_200,
            (listed[n - 1].to_string(), listed[n - 2].to_string()),
            "pinned at 200 Hz (every CPU: {every}); {err}"
        );
        assert!(
            err.contains("while it anticipates the IMU, the RT thread runs on CPU"),
            "{err}"
        );
    }
    assert!(
        !at_1000.is_empty(),
        "this host could not send 60 samples in a row at 1 kHz in 3000 tries; {err}"
    );
    let unpinned = (every.clone(), every);
    let n_unpinned = at_1000.iter().filter(|r| r.0 == unpinned).count();
    assert!(
        2 * n_unpinned > at_1000.len(),
        "unpinned at 1 kHz in {n_unpinned} of {} readings ({at_1000:?}); {err}",
        at_1000.len()
    );
}
