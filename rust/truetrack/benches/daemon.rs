//! Daemon benchmarks; each prints its figures.
//!
//!   cargo bench -p truetrack --bench daemon -- latency   IMU publish -> WHEEL_CMD receive over udpm
//!   cargo bench -p truetrack --bench daemon -- jitter    1 kHz timer lateness, idle and loaded
//!   cargo bench -p truetrack --bench daemon -- replay    `truetrack replay` on a 1-hour 20 Hz log
//!
//! With no argument, all three. `latency` runs in a private network
//! namespace (needs root) and compares (a) the truetrack daemon with its
//! defaults, (b) a C
//! echo on Debian's liblcm that republishes each IMU message at once (the
//! floor), (c) the paper's controller as a plain Python node on the PyPI
//! `lcm` wheel, (d) the daemon with both threads spinning for the
//! hand-over (`rt.rt_spin_us`, `rt.io_spin_us`) and (e) the daemon with
//! both sleeping (`rt.anticipate_us = 0`, `rt.io_spin_us = 0`) and (f) the
//! defaults with the RT and I/O threads pinned to two cores (`rt.cpu`,
//! `rt.io_cpu`), and the peers of other defaults ((g)-(h) the status's
//! delay, (i) pinning while anticipating, (j) the arm's watch), at 20 Hz,
//! 200 Hz and 1 kHz, in four interleaved rounds per rate. With
//! `TRUETRACK_PEER_BIN` naming another build's `truetrack`, (k) runs that
//! build's defaults among them: a change's peer in the same run.
//! `TRUETRACK_BENCH_TARGETS` (letters), `TRUETRACK_BENCH_RATES` (Hz) and
//! `TRUETRACK_BENCH_ROUNDS` narrow or lengthen the run.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use lcm::{Channel, EventLog, Lcm, Message, Mode};
use truetrack::daemon::config::DaemonConfig;
use truetrack::daemon::os::{apply_rt, monotonic_ns, sleep_until};
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT, WheelCmdT, WheelStateT};

const URL: &str = testnet::LCM_URL;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i]
}

/// Publish drive, rocker and IMU at `rate_hz` for `n` samples; return the
/// latency, µs, of each reply that matches an IMU sample's utime.
fn measure(
    rate_hz: u32,
    n: i64,
    reply: &'static str,
    utime_of: fn(&[u8]) -> Option<i64>,
) -> (Vec<f64>, i64) {
    let sent: Arc<Mutex<Vec<i64>>> = Arc::new(Mutex::new(vec![0; n as usize]));
    let got: Arc<Mutex<Vec<(i64, i64)>>> = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let (g, st) = (got.clone(), stop.clone());
    let rx = std::thread::spawn(move || {
        let mut lcm = Lcm::new(Some(URL)).unwrap();
        lcm.subscribe_raw(reply, 100_000, move |r| {
            let t = monotonic_ns();
            if let Some(u) = utime_of(r.data) {
                g.lock().unwrap().push((u, t));
            }
        })
        .unwrap();
        while !st.load(Ordering::Relaxed) {
            lcm.handle_timeout(Duration::from_millis(20)).unwrap();
        }
    });
    std::thread::sleep(Duration::from_millis(200));
    let lcm = Lcm::new(Some(URL)).unwrap();
    let (imu, rocker, drive) = (
        Channel::new("ROVER_IMU").unwrap(),
        Channel::new("ROVER_ROCKER").unwrap(),
        Channel::new("ROVER_DRIVE").unwrap(),
    );
    let period_us = 1_000_000 / i64::from(rate_hz);
    let start = monotonic_ns() + 10_000_000;
    let mut buf = [0u8; 256];
    for k in 0..n {
        sleep_until(start + k * period_us * 1000);
        let utime = 1_000_000 + k * period_us;
        let x = k as f64 * 0.01;
        lcm.publish_into(
            &drive,
            &DriveCmdT {
                utime,
                forward_velocity: 0.13,
                yaw_rate: 0.0,
            },
            &mut buf,
        )
        .unwrap();
        lcm.publish_into(
            &rocker,
            &RockerT {
                utime,
                angle: 0.05 * x.sin(),
            },
            &mut buf,
        )
        .unwrap();
        let m = ImuT {
            utime,
            roll: 0.03 * x.cos(),
            pitch: 0.02 * x.sin(),
            yaw: 0.0,
        };
        let n = m.encode_into(&mut buf).unwrap();
        let t = monotonic_ns();
        lcm.publish(&imu, &buf[..n]).unwrap();
        sent.lock().unwrap()[k as usize] = t;
    }
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::Relaxed);
    rx.join().unwrap();
    let sent = sent.lock().unwrap();
    // The first reply to each sample is its step's. A later one with the
    // same sample time is not a reply: the watchdog's stop after the last
    // sample names that sample too.
    let mut got = got.lock().unwrap().clone();
    got.sort_unstable();
    got.dedup_by_key(|&mut (u, _)| u);
    let mut lat: Vec<f64> = got
        .iter()
        .filter_map(|&(u, t)| {
            let k = (u - 1_000_000) / period_us;
            (0..n)
                .contains(&k)
                .then(|| (t - sent[k as usize]) as f64 * 1e-3)
        })
        .collect();
    lat.sort_by(f64::total_cmp);
    (lat, n)
}

fn spawn(cmd: &mut Command) -> Child {
    cmd.stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// CPU time a process has used so far, all its threads, s
/// (`/proc/PID/stat`'s utime and stime).
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // The fields after the command's closing parenthesis: state is the
    // first, utime the 12th, stime the 13th.
    let after = stat.rsplit_once(')').map_or("", |(_, a)| a);
    let ticks: u64 = after
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|f| f.parse::<u64>().ok())
        .sum();
    // SAFETY: sysconf reads a constant of the system and has no
    // preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1);
    ticks as f64 / hz as f64
}

/// Stop a target politely (SIGTERM) and read what it said: for the
/// daemon, its shutdown line's count of IMU samples the RT thread met
/// awake, as a share of its steps.
fn stop_target(child: Child) -> Option<(u64, u64)> {
    Command::new("kill")
        .arg(child.id().to_string())
        .status()
        .ok();
    let out = child.wait_with_output().ok()?;
    let text = String::from_utf8_lossy(&out.stderr);
    let line = text.lines().rev().find(|l| l.contains("met awake"))?;
    let number_before = |key: &str| -> Option<u64> {
        let head = &line[..line.find(key)?];
        head.split_whitespace().last()?.parse().ok()
    };
    let steps = line
        .split("stopped after ")
        .nth(1)?
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    Some((number_before(" met awake")?, steps))
}

fn latency() {
    if !testnet::inside() {
        let exe = std::env::current_exe().unwrap();
        let st = Command::new("unshare")
            .args(["--net", "--", "sh", "-c", "ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; exec \"$0\" latency"])
            .arg(exe)
            .env("TESTNET_INSIDE", "1")
            .status()
            .unwrap();
        assert!(st.success());
        return;
    }
    let tmp = std::env::temp_dir().join(format!("truetrack-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let echo = tmp.join("echo");
    assert!(Command::new("cc")
        .arg("-O2")
        .arg(root().join("tests/bench/echo.c"))
        .arg("-o")
        .arg(&echo)
        .arg("-llcm")
        .status()
        .unwrap()
        .success());
    let types = tmp.join("types");
    assert!(Command::new(root().join("tools/build-lcmtypes"))
        .arg(&types)
        .stdout(Stdio::null())
        .status()
        .unwrap()
        .success());
    let truetrack = root().join("target/release/truetrack");
    assert!(
        truetrack.exists(),
        "build it first: cargo build --release -p truetrack"
    );
    fn cmd_utime(b: &[u8]) -> Option<i64> {
        WheelCmdT::decode(b).ok().map(|c| c.source_utime)
    }
    fn imu_utime(b: &[u8]) -> Option<i64> {
        ImuT::decode(b).ok().map(|c| c.utime)
    }
    type Target = (
        &'static str,
        Box<dyn Fn() -> Child>,
        &'static str,
        fn(&[u8]) -> Option<i64>,
    );
    // A daemon target: `truetrack run` with the config `toml`, written to
    // `file`. Every one raises the step-rate cap (250 Hz by default, for
    // the CAN bus's sake) above the 1 kHz run's rate.
    let daemon_of = |exe: PathBuf, name: &'static str, file: &str, toml: String| -> Target {
        let cfg = tmp.join(file);
        std::fs::write(&cfg, format!("[trigger]\nmax_rate_hz = 5000.0\n{toml}")).unwrap();
        let start = move || {
            spawn(
                Command::new(&exe)
                    .args(["run", "--lcm-url", URL, "--config"])
                    .arg(&cfg),
            )
        };
        (name, Box::new(start), "ROVER_WHEEL_CMD", cmd_utime)
    };
    let daemon = |name: &'static str, file: &str, toml: String| {
        daemon_of(truetrack.clone(), name, file, toml)
    };
    // Another build of truetrack, with the defaults, as the peer of this
    // one in the same run (`TRUETRACK_PEER_BIN`: a change's figure is then
    // a paired difference, not two days' medians).
    let peer_bin = std::env::var_os("TRUETRACK_PEER_BIN").map(PathBuf::from);
    // The defaults with each thread pinned to a core of its own (the RT
    // thread to the last, the I/O thread to the one before): the
    // anticipating RT thread then never holds the core the I/O thread
    // needs when the sample comes.
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let pinned = format!(
        "[rt]\ncpu = {}\nio_cpu = {}\n",
        cpus.saturating_sub(1),
        cpus.saturating_sub(2)
    );
    let mut targets: Vec<Target> = vec![
        daemon("(a) truetrack run", "plain.toml", String::new()),
        // Both threads busy-waiting for each other's hand-over instead of
        // sleeping (`rt.rt_spin_us`, `rt.io_spin_us`): what an RT thread on
        // a core of its own can give.
        daemon(
            "(d) truetrack run, spinning",
            "spin.toml",
            "[rt]\nrt_spin_us = 1000000\nio_spin_us = 2000\n".into(),
        ),
        // The defaults before the RT thread anticipated the IMU and the
        // I/O thread waited for the step: two thread wake-ups per
        // hand-over.
        daemon(
            "(e) truetrack run, sleeping",
            "sleep.toml",
            "[rt]\nanticipate_us = 0\nio_spin_us = 0\n".into(),
        ),
        (
            "(b) C echo, liblcm",
            Box::new(move || spawn(Command::new(&echo).arg(URL))),
            "ECHO_ROVER_IMU",
            imu_utime,
        ),
        (
            "(c) Python node, PyPI lcm",
            Box::new(move || {
                spawn(
                    Command::new("python3")
                        .arg(root().join("tests/bench/paper_node.py"))
                        .arg(types.join("python"))
                        .arg(URL),
                )
            }),
            "ROVER_WHEEL_CMD",
            cmd_utime,
        ),
        daemon("(f) truetrack run, pinned", "pinned.toml", pinned),
        // The peers of the status's delay (`rt.status_delay_us`): each
        // step's status right behind its command, with the defaults and
        // with both threads spinning.
        daemon(
            "(g) defaults, status at once",
            "status-at-once.toml",
            "[rt]\nstatus_delay_us = 0\n".into(),
        ),
        daemon(
            "(h) spinning, status at once",
            "spin-status-at-once.toml",
            "[rt]\nrt_spin_us = 1000000\nio_spin_us = 2000\nstatus_delay_us = 0\n".into(),
        ),
        // The peer of pinning while anticipating: the defaults with both
        // threads free to run on any CPU throughout.
        daemon(
            "(i) defaults, never pinned",
            "never-pinned.toml",
            "[rt]\npin_while_anticipating = false\n".into(),
        ),
        // The peer of the arm's watch (`watch.arm`, on by default): the
        // defaults without its thread and the I/O thread's try-send.
        daemon(
            "(j) defaults, no arm's watch",
            "no-watch.toml",
            "[watch]\narm = false\n".into(),
        ),
        // The peer of the linger (`rt.linger_us`): the defaults' RT thread
        // asleep as soon as it has made the step.
        daemon(
            "(l) defaults, no linger",
            "no-linger.toml",
            "[rt]\nlinger_us = 0\n".into(),
        ),
        // And a shorter one: a third of the CPU time it costs.
        daemon(
            "(m) defaults, linger 300 µs",
            "linger-300us.toml",
            "[rt]\nlinger_us = 300\n".into(),
        ),
    ];
    if let Some(bin) = &peer_bin {
        assert!(bin.exists(), "TRUETRACK_PEER_BIN: no {}", bin.display());
        targets.push(daemon_of(
            bin.clone(),
            "(k) the peer build, defaults",
            "peer.toml",
            String::new(),
        ));
    }
    // `TRUETRACK_BENCH_TARGETS=k` (letters, comma-separated): only these,
    // beside (a) the defaults and (b) the echo, every line's peers. With
    // `TRUETRACK_BENCH_RATES` (Hz) and `TRUETRACK_BENCH_ROUNDS`, a paired
    // comparison of two targets can be run longer at one rate.
    if let Ok(only) = std::env::var("TRUETRACK_BENCH_TARGETS") {
        let keep: Vec<String> = only
            .split(',')
            .map(|l| format!("({})", l.trim()))
            .chain(["(a)".into(), "(b)".into()])
            .collect();
        targets.retain(|t| keep.iter().any(|k| t.0.starts_with(k.as_str())));
    }
    let env_list = |name: &str, default: &[i64]| -> Vec<i64> {
        std::env::var(name).map_or(default.to_vec(), |v| {
            v.split(',')
                .map(|x| x.trim().parse().unwrap_or_else(|_| panic!("{name}: {x:?}")))
                .collect()
        })
    };
    let rates = env_list("TRUETRACK_BENCH_RATES", &[20, 200, 1000]);
    let rounds = env_list("TRUETRACK_BENCH_ROUNDS", &[4])[0].max(1);
    // Where each target is in `targets`, for the summary lines.
    let at = |letter: &str| {
        let tag = format!("({letter})");
        targets.iter().position(|t| t.0.starts_with(tag.as_str()))
    };
    let (defaults, spinning, sleeping, echo) = (at("a"), at("d"), at("e"), at("b"));
    let (pinned, status_at_once, spinning_status_at_once) = (at("f"), at("g"), at("h"));
    let (never_pinned, no_watch, peer_build) = (at("i"), at("j"), at("k"));
    let (no_linger, linger_300us) = (at("l"), at("m"));
    println!("End-to-end latency, IMU publish -> reply receive, udpm on loopback in a network namespace, µs");
    println!(
        "{:<28} {:>7} {:>8} {:>9} {:>9} {:>9} {:>7} {:>7} {:>6}",
        "target", "rate", "samples", "median", "p99", "p99.9", "lost", "awake", "cpu"
    );
    println!("(awake: the steps whose IMU sample the RT thread was busy-waiting for in its anticipation window, rt.anticipate_us, from the daemon's shutdown line; a thread that spins throughout, rt.rt_spin_us, counts none. cpu: the target's CPU time while measured, all its threads, as a share of one core)");
    // Each rate runs in rounds, every target once a round, in turn: this
    // machine's speed drifts over minutes, and interleaving shares the
    // drift out, so that a difference between two targets is measured
    // round by round (paired), not between two stretches of time.
    for rate in rates {
        // Samples a round: 5 s at 20 Hz, 2.5 s at the faster rates.
        let per_round = if rate < 100 { 5 * rate } else { 5 * rate / 2 };
        let mut all: Vec<Vec<f64>> = vec![Vec::new(); targets.len()];
        let mut lost = vec![0i64; targets.len()];
        let mut round_medians: Vec<Vec<f64>> = vec![Vec::new(); targets.len()];
        let mut awake = vec![(0u64, 0u64); targets.len()];
        // CPU time the target used while measured, and the time, s.
        let mut cpu = vec![(0.0f64, 0.0f64); targets.len()];
        for _ in 0..rounds {
            for (i, (_, start, reply, f)) in targets.iter().enumerate() {
                let child = start();
                std::thread::sleep(Duration::from_millis(900));
                let (c0, t0) = (cpu_s(child.id()), Instant::now());
                let (lat, sent) = measure(rate as u32, per_round, reply, *f);
                cpu[i].0 += cpu_s(child.id()) - c0;
                cpu[i].1 += t0.elapsed().as_secs_f64();
                if let Some((a, s)) = stop_target(child) {
                    awake[i].0 += a;
                    awake[i].1 += s;
                }
                round_medians[i].push(percentile(&lat, 0.5));
                lost[i] += sent - lat.len() as i64;
                all[i].extend(lat);
            }
        }
        for (i, (name, ..)) in targets.iter().enumerate() {
            all[i].sort_by(f64::total_cmp);
            let lat = &all[i];
            let (a, st) = awake[i];
            let met = if st > 0 {
                format!("{:.0} %", 100.0 * a as f64 / st as f64)
            } else {
                "-".to_string()
            };
            println!(
                "{:<28} {:>5}Hz {:>8} {:>9.1} {:>9.1} {:>9.1} {:>7} {:>7} {:>5.1}%",
                name,
                rate,
                lat.len(),
                percentile(lat, 0.5),
                percentile(lat, 0.99),
                percentile(lat, 0.999),
                lost[i],
                met,
                100.0 * cpu[i].0 / cpu[i].1.max(1e-9)
            );
        }
        // Against a peer, round by round: the median of the rounds'
        // differences of medians, and their range ("-": not run).
        let over = |i: Option<usize>, peer: Option<usize>| {
            let (Some(i), Some(peer)) = (i, peer) else {
                return "-".to_string();
            };
            let mut d: Vec<f64> = (0..rounds as usize)
                .map(|r| round_medians[i][r] - round_medians[peer][r])
                .collect();
            d.sort_by(f64::total_cmp);
            format!(
                "{:+.1} ({:+.1} to {:+.1})",
                percentile(&d, 0.5),
                d[0],
                d[d.len() - 1]
            )
        };
        let over_echo = |i: Option<usize>| over(i, echo);
        println!(
            "{:<28} {:>5}Hz  over the C echo, median of {rounds} rounds' differences (range), µs: defaults {}, pinned {}, spinning {}, sleeping {}",
            "",
            rate,
            over_echo(defaults),
            over_echo(pinned),
            over_echo(spinning),
            over_echo(sleeping)
        );
        if status_at_once.is_some() || spinning_status_at_once.is_some() {
            println!(
                "{:<28} {:>5}Hz  the status right behind its command (rt.status_delay_us = 0), over the C echo: defaults {}, spinning {}; its cost over the defaults' {}, over spinning's {}",
                "",
                rate,
                over_echo(status_at_once),
                over_echo(spinning_status_at_once),
                over(status_at_once, defaults),
                over(spinning_status_at_once, spinning)
            );
        }
        if never_pinned.is_some() {
            println!(
                "{:<28} {:>5}Hz  the threads never pinned (rt.pin_while_anticipating = false), over the C echo: {}; over the defaults' {}",
                "",
                rate,
                over_echo(never_pinned),
                over(never_pinned, defaults)
            );
        }
        if no_watch.is_some() {
            println!(
                "{:<28} {:>5}Hz  without the arm's watch (watch.arm = false), over the C echo: {}; the watch's cost, the defaults over it: {}",
                "",
                rate,
                over_echo(no_watch),
                over(defaults, no_watch)
            );
        }
        if no_linger.is_some() || linger_300us.is_some() {
            println!(
                "{:<28} {:>5}Hz  the RT thread asleep at once (rt.linger_us = 0), over the C echo: {}; the defaults over it: {}; awake 300 µs (rt.linger_us = 300) over the C echo: {}, over the defaults: {}",
                "",
                rate,
                over_echo(no_linger),
                over(defaults, no_linger),
                over_echo(linger_300us),
                over(linger_300us, defaults)
            );
        }
        if let (Some(bin), Some(_)) = (&peer_bin, peer_build) {
            println!(
                "{:<28} {:>5}Hz  the peer build ({}), over the C echo: {}; this build over it: {}",
                "",
                rate,
                bin.display(),
                over_echo(peer_build),
                over(defaults, peer_build)
            );
        }
    }
}

fn jitter_run(load: bool, rt: bool, seconds: f64) -> (f64, f64, f64) {
    let stop = Arc::new(AtomicBool::new(false));
    let loader = load.then(|| {
        let s = stop.clone();
        std::thread::spawn(move || {
            apply_rt(0, Some(1), false);
            let mut v = vec![0u64; 1 << 20];
            let mut k = 0usize;
            while !s.load(Ordering::Relaxed) {
                k = k.wrapping_mul(6364136223846793005).wrapping_add(1);
                let i = k % v.len();
                v[i] = v[i].wrapping_add(k as u64);
            }
            std::hint::black_box(v);
        })
    });
    let n = (seconds * 1000.0) as usize;
    let h = std::thread::spawn(move || {
        let warnings = apply_rt(if rt { 80 } else { 0 }, Some(0), false);
        for w in warnings {
            eprintln!("jitter: {w}");
        }
        let mut late = Vec::with_capacity(n);
        let mut deadline = monotonic_ns() + 1_000_000;
        for _ in 0..n {
            sleep_until(deadline);
            late.push((monotonic_ns() - deadline) as f64 * 1e-3);
            deadline += 1_000_000;
        }
        late
    });
    let mut late = h.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    if let Some(l) = loader {
        l.join().unwrap();
    }
    late.sort_by(f64::total_cmp);
    (
        percentile(&late, 0.5),
        percentile(&late, 0.99),
        *late.last().unwrap(),
    )
}

fn jitter() {
    println!("Timer lateness at 1 kHz (clock_nanosleep, absolute deadlines, pinned to CPU 0), µs");
    println!("{:<36} {:>8} {:>8} {:>9}", "case", "median", "p99", "max");
    for (rt, load) in [(false, false), (false, true), (true, false), (true, true)] {
        let (m, p99, max) = jitter_run(load, rt, 10.0);
        let name = format!(
            "{}, {}",
            if rt { "SCHED_FIFO 80" } else { "normal" },
            if load { "CPU 1 loaded" } else { "idle" }
        );
        println!("{name:<36} {m:>8.1} {p99:>8.1} {max:>9.1}");
    }
}

fn replay() {
    let tmp = std::env::temp_dir().join(format!("truetrack-replay-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let log = tmp.join("hour.lcmlog");
    let steps = 20 * 3600i64;
    {
        let mut w = EventLog::open(&log, Mode::Write).unwrap();
        let mut buf = [0u8; 256];
        for k in 0..steps {
            let utime = 1_000_000 + k * 50_000;
            let ts = 1_700_000_000_000_000 + k * 50_000;
            let x = k as f64 * 0.01;
            let mut put = |ch: &str, n: usize, buf: &[u8]| w.write(ts, ch, &buf[..n]).unwrap();
            let n = DriveCmdT {
                utime,
                forward_velocity: 0.13,
                yaw_rate: 0.0,
            }
            .encode_into(&mut buf)
            .unwrap();
            put("ROVER_DRIVE", n, &buf);
            let n = WheelStateT {
                utime,
                velocity: [0.13; 4],
                ..Default::default()
            }
            .encode_into(&mut buf)
            .unwrap();
            put("ROVER_WHEEL_STATE", n, &buf);
            let n = RockerT {
                utime,
                angle: 0.05 * x.sin(),
            }
            .encode_into(&mut buf)
            .unwrap();
            put("ROVER_ROCKER", n, &buf);
            let n = ImuT {
                utime,
                roll: 0.03 * x.cos(),
                pitch: 0.02 * x.sin(),
                yaw: 0.0,
            }
            .encode_into(&mut buf)
            .unwrap();
            put("ROVER_IMU", n, &buf);
        }
    }
    let size = std::fs::metadata(&log).unwrap().len();
    // The readers alone, side by side: liblcm's (the peer) and the native
    // one that replay uses, each over the whole log, best of five (the least disturbed run).
    let best = |f: &dyn Fn() -> usize| {
        (0..5)
            .map(|_| {
                let t = Instant::now();
                let n = f();
                (t.elapsed().as_secs_f64(), n)
            })
            .fold((f64::MAX, 0), |a, b| if b.0 < a.0 { b } else { a })
    };
    let (t_lib, n_lib) = best(&|| {
        EventLog::open(&log, Mode::Read)
            .unwrap()
            .map(|e| e.data.len())
            .sum()
    });
    let (t_nat, n_nat) = best(&|| {
        let mut r = lcm::LogReader::open(&log).unwrap();
        let mut ev = lcm::Event {
            eventnum: 0,
            timestamp: 0,
            channel: String::new(),
            data: Vec::new(),
        };
        let mut n = 0;
        while r.read_into(&mut ev).unwrap() {
            n += ev.data.len();
        }
        n
    });
    assert_eq!(n_lib, n_nat, "the readers disagree");
    let events = (steps * 4) as f64;
    println!(
        "Reading it: liblcm {:.3} s ({:.2} M events/s), native {:.3} s ({:.2} M events/s), {:.1}x",
        t_lib,
        events / t_lib / 1e6,
        t_nat,
        events / t_nat / 1e6,
        t_lib / t_nat
    );
    // Replay, best of five like the readers.
    let cfg = DaemonConfig::default();
    let (secs, stats) = (0..5)
        .map(|_| {
            // The last run's output is removed first, untimed: truncating
            // its 46 MB in the page cache is not this run's work.
            let out = tmp.join("out.lcmlog");
            std::fs::remove_file(&out).ok();
            let t = Instant::now();
            let stats = truetrack::daemon::replay::replay(&cfg, &log, &out, |_| {}).unwrap();
            (t.elapsed().as_secs_f64(), stats)
        })
        .fold((f64::MAX, Default::default()), |a, b| {
            if b.0 < a.0 {
                b
            } else {
                a
            }
        });
    println!(
        "Replay of a 1-hour 20 Hz log ({} events, {:.1} MB): {} steps in {:.3} s = {:.0} steps/s ({:.0} events/s)",
        stats.events,
        size as f64 / 1e6,
        stats.steps,
        secs,
        stats.steps as f64 / secs,
        stats.events as f64 / secs
    );
    if std::env::var_os("KEEP_LOG").is_some() {
        println!("kept {}", log.display());
    } else {
        std::fs::remove_dir_all(&tmp).ok();
    }
}

fn main() {
    let what: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let all = what.is_empty();
    let has = |w: &str| all || what.iter().any(|a| a == w);
    if has("replay") {
        replay();
    }
    if has("jitter") {
        jitter();
    }
    if has("latency") {
        latency();
    }
}
