//! `truetrack run`: the I/O thread owns the LCM handle, decodes messages
//! into the RT thread's inputs, publishes what the RT thread computes, and
//! watches the RT thread.
//!
//! Publishing happens here, not on the RT thread: liblcm's `lcm_publish`
//! takes a mutex and makes a `sendto` call, which the RT thread must not.
//! The RT thread hands each step over a bounded crossbeam queue and an
//! eventfd; the latency this adds is measured by `truetrack-bench latency`.
//!
//! Inputs go in arrival order through a bounded queue (so that a replay of
//! the log gives the same commands). When it is full, a sample is dropped
//! and counted, but a drive command or wheel state goes to a latest-value
//! slot instead (a newer one replaces one not yet used), so the newest
//! command is never the one lost. Each input's arrival time is liblcm's
//! receive time, moved onto the monotonic clock, not the time this thread
//! got round to it. Every message waiting in liblcm is dispatched at each
//! wake-up, so its queues do not fill behind a burst.
//!
//! Failures end in a stop: a publish error is counted and survived; if the
//! RT thread dies, this thread publishes zero and exits with the reason.

use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use crossbeam_channel::{bounded, Sender};
use lcm::{Channel, Lcm, Message};
use truetrack_core::flags;
use truetrack_msgs::truetrack::{
    DriveCmdT, FfStatusT, GyroT, ImuT, RockerT, WheelCmdT, WheelStateT,
};

use super::arrival::{ArrivalCheck, HoldUps, POLL_MS};
use super::config::{DaemonConfig, TriggerMode};
use super::os::{
    allowed_cpus, apply_rt, arrival_ns, block_stop_signals, gettid, monotonic_ns, pin_to,
    poll_readable_ns, Wake,
};
use super::rt::{Anticipation, Counters, Inject, Latest, Outgoing, PinWhileAnticipating, RtLoop};
use super::supervisor::{Input, Source, Step, Supervisor};
use super::watch::ArmFeed;

/// liblcm receive queues, messages: half a second of sensors at 200 Hz
/// (older samples would be stale anyway); a command channel needs only
/// its newest messages.
const SENSOR_QUEUE: usize = 100;
const CONTROL_QUEUE: usize = 10;
/// Messages dispatched from liblcm at most per wake-up, so that a flood
/// cannot hold off publishing.
const DISPATCH_BURST: usize = 1000;

/// Encode and publish one step (no allocation: fixed buffers).
///
/// The command goes out at once; the status, by default, a little later
/// (`rt.status_delay_us`). Each datagram on the group wakes every member
/// socket's receiving thread, the daemon's own among them, and a status
/// sent right behind its command takes the cores the command's consumer
/// (the CAN bridge) needs to wake for it. The status still follows its
/// own command and comes before the next one.
pub struct Publisher {
    cmd: Channel,
    status: Channel,
    buf: [u8; 512],
    /// Publish calls that failed, and when one was last reported.
    pub errors: u64,
    reported: Option<Instant>,
    /// A command to move older than this when it comes to be published
    /// is dropped, ns (`safety.stale_s`).
    max_wait_ns: i64,
    /// Commands dropped for that, and when that was last reported.
    pub late: u64,
    late_reported: Option<Instant>,
    /// How long after its command a status goes out, ns.
    status_delay_ns: i64,
    /// The last command's status, not yet published, and when it is due
    /// (monotonic clock, ns).
    pending: Option<(i64, FfStatusT)>,
    /// The arm's watch, handed every step published (`watch.arm`).
    pub watch: Option<ArmFeed>,
}

impl Publisher {
    /// For the configured channels.
    pub fn new(cfg: &DaemonConfig) -> Result<Self> {
        Ok(Self {
            cmd: Channel::new(&cfg.channels.wheel_cmd)?,
            status: Channel::new(&cfg.channels.ff_status)?,
            buf: [0; 512],
            errors: 0,
            reported: None,
            max_wait_ns: (cfg.safety.stale_s * 1e9) as i64,
            late: 0,
            late_reported: None,
            status_delay_ns: i64::from(cfg.rt.status_delay_us) * 1000,
            pending: None,
            watch: None,
        })
    }

    /// Publish a step from the RT thread, unless it is a command to move
    /// that waited longer than `stale_s` since it was made (this thread
    /// was stalled, or the whole daemon stopped between the two): a
    /// command for a moment long gone is dropped and counted, never sent
    /// after the fact, and a newer step follows it. A zero is always sent.
    pub fn publish_outgoing(&mut self, lcm: &Lcm, o: &Outgoing) {
        let moving = o.step.cmd.velocity.iter().any(|v| *v != 0.0);
        if moving && monotonic_ns() - o.made_ns > self.max_wait_ns {
            self.late += 1;
            if !matches!(self.late_reported, Some(t) if t.elapsed() <= Duration::from_secs(10)) {
                self.late_reported = Some(Instant::now());
                eprintln!(
                    "truetrack: warning: {} commands dropped: older than `stale_s` when their \
                     turn to be published came (this thread was held up)",
                    self.late
                );
            }
            return;
        }
        self.publish(lcm, &o.step);
    }

    /// Publish the command, and its status after `rt.status_delay_us`
    /// (the status still pending from the step before goes first). A
    /// failure (no route, a full socket buffer) is counted and reported at
    /// most every 10 s; the daemon carries on, and the drives' own
    /// timeouts cover the gap.
    pub fn publish(&mut self, lcm: &Lcm, step: &Step) {
        self.flush_status(lcm);
        let r = lcm.publish_into(&self.cmd, &step.cmd, &mut self.buf);
        self.count(r);
        if let Some(w) = &mut self.watch {
            w.see(step);
        }
        if self.status_delay_ns > 0 {
            self.pending = Some((monotonic_ns() + self.status_delay_ns, step.status.clone()));
        } else {
            let r = lcm.publish_into(&self.status, &step.status, &mut self.buf);
            self.count(r);
            self.publish_found(lcm);
        }
    }

    /// Publish the pending status if it is due by `now_ns`.
    pub fn status_due(&mut self, lcm: &Lcm, now_ns: i64) {
        if self.pending.as_ref().is_some_and(|(due, _)| *due <= now_ns) {
            self.flush_status(lcm);
        }
    }

    /// Publish the pending status now, if there is one.
    pub fn flush_status(&mut self, lcm: &Lcm) {
        if let Some((_, status)) = self.pending.take() {
            let r = lcm.publish_into(&self.status, &status, &mut self.buf);
            self.count(r);
            self.publish_found(lcm);
        }
    }

    /// Publish what the arm's watch found (rarely anything), after a
    /// status rather than beside a command.
    fn publish_found(&mut self, lcm: &Lcm) {
        if let Some(r) = self.watch.as_mut().map(|w| w.publish_found(lcm)) {
            self.count(r);
        }
    }

    /// How long this thread may sleep before a status is due, ns (at
    /// most `max_ns`).
    pub fn sleep_ns(&self, now_ns: i64, max_ns: i64) -> i64 {
        self.pending
            .as_ref()
            .map_or(max_ns, |(due, _)| (due - now_ns).clamp(0, max_ns))
    }

    fn count<T>(&mut self, r: lcm::Result<T>) {
        if let Err(e) = r {
            self.errors += 1;
            if !matches!(self.reported, Some(t) if t.elapsed() <= Duration::from_secs(10)) {
                self.reported = Some(Instant::now());
                eprintln!(
                    "truetrack: warning: publishing failed ({e}); {} failures so far",
                    self.errors
                );
            }
        }
    }
}

/// `rt.pin_while_anticipating`, for the calling (I/O) thread and the RT
/// thread it starts: when it is on, no CPU is configured, anticipation is
/// on and the process may use two CPUs or more.
fn pin_while_anticipating(cfg: &DaemonConfig) -> Option<PinWhileAnticipating> {
    let rt = &cfg.rt;
    if !rt.pin_while_anticipating
        || rt.cpu.is_some()
        || rt.io_cpu.is_some()
        || rt.anticipate_us == 0
        || rt.rt_spin_us > 0
        || cfg.trigger.mode != TriggerMode::Sensor
    {
        return None;
    }
    PinWhileAnticipating::new(gettid(), allowed_cpus().ok()?)
}

/// A channel name as a liblcm subscription pattern that matches only it
/// (liblcm subscribes by POSIX regular expression).
pub fn exact_pattern(channel: &str) -> String {
    let mut p = String::with_capacity(channel.len() + 8);
    p.push('^');
    for c in channel.chars() {
        if ".^$*+?()[]{}|\\".contains(c) {
            p.push('\\');
        }
        p.push(c);
    }
    p.push('$');
    p
}

/// Where an input goes: the ordered queue, and when it is full, for
/// commands, a latest-value slot.
#[derive(Clone)]
struct Sink {
    queue: Sender<Input>,
    overflow: Option<Latest<Input>>,
}

/// What a subscription checks its receive stamps with ([`ArrivalCheck`]):
/// the limit (ns) and whether this thread was held up before reading.
#[derive(Clone)]
struct Stamps {
    limit_ns: i64,
    held_up: Arc<AtomicBool>,
}

#[allow(clippy::too_many_arguments)]
fn subscribe<M: Message + 'static>(
    lcm: &mut Lcm,
    channel: &str,
    queue: usize,
    sink: Sink,
    wake: &Arc<Wake>,
    counters: &Arc<Counters>,
    source: Source,
    make: fn(i64, M) -> Input,
    sent: fn(&M) -> i64,
    stamps: Stamps,
) -> Result<()> {
    let (wake, counters) = (wake.clone(), counters.clone());
    let name = channel.to_string();
    let mut reported = false;
    let mut check = ArrivalCheck::new();
    lcm.subscribe::<M, _>(&exact_pattern(channel), queue, move |r, m| {
        let at = arrival_ns(r.recv_utime);
        let input = match m {
            // The receive stamp, checked against the sender's clock after
            // a hold-up (a message read late after a stall is as old as
            // it says).
            Ok(m) => {
                let held = stamps.held_up.load(Ordering::Relaxed);
                make(check.arrival(at, sent(&m), stamps.limit_ns, held), m)
            }
            Err(e) => {
                // A stale types jar or a peer on another version is the
                // common cause: say so once per channel, with the
                // fingerprints.
                if !reported {
                    reported = true;
                    eprintln!(
                        "truetrack: warning: {name}: a message does not decode: {e} \
                         (rejected and counted; reported once per channel)"
                    );
                }
                Input::Undecodable(at, source)
            }
        };
        if let Err(e) = sink.queue.try_send(input) {
            // Full: a sample is dropped and counted (the RT thread adds the
            // count to `rejected_inputs`); a command waits in its slot.
            match &sink.overflow {
                Some(slot) => slot.put(e.into_inner()),
                None => {
                    counters.input_overflow.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        wake.notify();
    })
    .with_context(|| format!("subscribing to {channel}"))?;
    Ok(())
}

/// A zero command flagged stopped, for when no supervisor is left to make
/// one (the RT thread died).
fn emergency_zero(utime: i64) -> Step {
    Step {
        cmd: WheelCmdT {
            utime,
            source_utime: utime,
            velocity: [0.0; 4],
        },
        status: FfStatusT {
            utime,
            flags: (flags::STOPPED | flags::GUARDED) as i32,
            ..FfStatusT::default()
        },
        drive: None,
    }
}

/// Where a running daemon re-reads its configuration on SIGHUP: the file,
/// and the command line's overrides.
#[derive(Debug, Clone)]
pub struct Reload {
    /// The config file.
    pub path: std::path::PathBuf,
    /// `--profile`, if given.
    pub profile: Option<truetrack_core::Profile>,
    /// `--lcm-url`, if given.
    pub lcm_url: Option<String>,
}

/// Re-read the config for `reload` against the one in use: the new
/// heading-hold settings if they changed, and a line saying what else
/// changed (which needs a restart) or why the file was refused.
fn reread(
    current: &DaemonConfig,
    reload: &Reload,
) -> (Option<truetrack_core::heading::HeadingConfig>, String) {
    let mut next = match DaemonConfig::load_with_profile(&reload.path, reload.profile) {
        Ok(c) => c,
        Err(e) => {
            return (
                None,
                format!("reload refused, the configuration in use is kept: {e}"),
            )
        }
    };
    if reload.lcm_url.is_some() {
        next.lcm_url = reload.lcm_url.clone();
    }
    let heading = next.controller.heading;
    let changed = heading != current.controller.heading;
    next.controller.heading = current.controller.heading;
    let rest = if next == *current {
        String::new()
    } else {
        " (other changes in the file need a restart)".to_string()
    };
    let what = if changed {
        format!(
            "reloaded {}: heading hold {}{rest}",
            reload.path.display(),
            if heading.enabled { "on" } else { "off" }
        )
    } else {
        format!("reloaded {}: nothing to apply{rest}", reload.path.display())
    };
    (changed.then_some(heading), what)
}

/// Run the daemon until SIGINT or SIGTERM. With `reload`, SIGHUP re-reads
/// the config file and applies heading hold's settings while running.
pub fn run(mut cfg: DaemonConfig, reload: Option<Reload>) -> Result<()> {
    let mut lcm = Lcm::new(cfg.lcm_url.as_deref())?;
    let cap = cfg.rt.queue_capacity;
    let (in_tx, in_rx) = bounded::<Input>(cap);
    let (out_tx, out_rx) = bounded::<Outgoing>(cap);
    let wake_rt = Arc::new(Wake::new()?);
    let wake_io = Arc::new(Wake::new()?);
    let counters = Arc::new(Counters::default());
    let stop = Arc::new(AtomicBool::new(false));
    let drive_slot = Latest::default();
    let wheel_slot = Latest::default();
    let c = &cfg.channels;
    // After a hold-up of this thread, a message stamped later than its
    // sender's clock allows by more than `stale_s` is taken as received
    // when its sender says (`arrival`).
    let stamps = Stamps {
        limit_ns: (cfg.safety.stale_s * 1e9) as i64,
        held_up: Arc::new(AtomicBool::new(false)),
    };
    let held_up = stamps.held_up.clone();
    let q = Sink {
        queue: in_tx.clone(),
        overflow: None,
    };
    // Set on an IMU message that found the RT thread awake for it: the
    // I/O thread then spin-waits for the step rather than sleep in poll
    // and pay a wake-up. (With the RT thread asleep, its own wake-up would
    // be spent spinning, taking a core it may need.) Subscribed before the
    // typed handler, which hands the sample over: liblcm calls handlers in
    // subscription order, and the RT thread stops being awake once it has
    // the sample.
    let imu_seen = Arc::new(AtomicBool::new(false));
    if cfg.rt.io_spin_us > 0 {
        let seen = imu_seen.clone();
        let awake = counters.clone();
        lcm.subscribe_raw(&exact_pattern(&c.imu), 16, move |_| {
            if awake.rt_awake.load(Ordering::Relaxed) {
                seen.store(true, Ordering::Relaxed)
            }
        })?;
    }
    subscribe::<ImuT>(
        &mut lcm,
        &c.imu,
        SENSOR_QUEUE,
        q.clone(),
        &wake_rt,
        &counters,
        Source::Imu,
        Input::Imu,
        |m: &ImuT| m.utime,
        stamps.clone(),
    )?;
    // The gyro's rates go on the sensor queue, ahead of the IMU sample
    // they belong to when published first (as every truetrack publisher
    // does).
    subscribe::<GyroT>(
        &mut lcm,
        &c.gyro,
        SENSOR_QUEUE,
        q.clone(),
        &wake_rt,
        &counters,
        Source::Gyro,
        Input::Gyro,
        |m: &GyroT| m.utime,
        stamps.clone(),
    )?;
    subscribe::<RockerT>(
        &mut lcm,
        &c.rocker,
        SENSOR_QUEUE,
        q,
        &wake_rt,
        &counters,
        Source::Rocker,
        Input::Rocker,
        |m: &RockerT| m.utime,
        stamps.clone(),
    )?;
    subscribe::<DriveCmdT>(
        &mut lcm,
        &c.drive,
        CONTROL_QUEUE,
        Sink {
            queue: in_tx.clone(),
            overflow: Some(drive_slot.clone()),
        },
        &wake_rt,
        &counters,
        Source::Drive,
        Input::Drive,
        |m: &DriveCmdT| m.utime,
        stamps.clone(),
    )?;
    subscribe::<WheelStateT>(
        &mut lcm,
        &c.wheel_state,
        CONTROL_QUEUE,
        Sink {
            queue: in_tx.clone(),
            overflow: Some(wheel_slot.clone()),
        },
        &wake_rt,
        &counters,
        Source::WheelState,
        Input::WheelState,
        |m: &WheelStateT| m.utime,
        stamps.clone(),
    )?;

    let (sig_r, sig_w) = std::os::unix::net::UnixStream::pair()?;
    sig_r.set_nonblocking(true)?;
    for s in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::low_level::pipe::register(s, sig_w.try_clone()?)?;
    }
    let (hup_r, hup_w) = std::os::unix::net::UnixStream::pair()?;
    hup_r.set_nonblocking(true)?;
    signal_hook::low_level::pipe::register(signal_hook::consts::SIGHUP, hup_w)?;
    let mut pending_heading = None;

    let sup = Supervisor::new(&cfg)
        .map_err(|e| anyhow::anyhow!("invalid `controller.{}`: {}", e.key, e.reason))?;
    // Before the RT thread and this one change their scheduling and CPUs,
    // which a thread inherits.
    let watch = if cfg.watch.arm {
        Some(ArmFeed::start(cfg.controller.geometry, &cfg.channels.arm)?)
    } else {
        None
    };
    #[cfg(feature = "fault-injection")]
    let panic_after_steps = std::env::var("TRUETRACK_INJECT_RT_PANIC_AFTER")
        .ok()
        .and_then(|v| v.parse().ok());
    #[cfg(not(feature = "fault-injection"))]
    let panic_after_steps = None;
    let pin = pin_while_anticipating(&cfg);
    let pin_cpus = pin.as_ref().map(|p| (p.rt_cpu, p.io_cpu));
    if let Some(p) = &pin {
        eprintln!(
            "truetrack: while it anticipates the IMU, the RT thread runs on CPU {} and the I/O \
             thread on CPU {} (rt.pin_while_anticipating)",
            p.rt_cpu, p.io_cpu
        );
    }
    let rt = RtLoop {
        sup,
        rx: in_rx,
        tx: out_tx,
        wake_rt: wake_rt.clone(),
        wake_io: wake_io.clone(),
        stop: stop.clone(),
        counters: counters.clone(),
        mode: cfg.trigger.mode,
        period_ns: (1e9 / cfg.trigger.rate_hz).round() as i64,
        drive: drive_slot,
        wheel_state: wheel_slot,
        inject: Inject {
            panic_after_steps,
            alloc_after_steps: None,
        },
        spin_ns: i64::from(cfg.rt.rt_spin_us) * 1000,
        anticipation: Anticipation::new(i64::from(cfg.rt.anticipate_us) * 1000),
        pin,
        linger_ns: i64::from(cfg.rt.linger_us) * 1000,
        linger_until: 0,
    };
    let rtc = cfg.rt;
    // The RT thread never writes to stderr (its lock could contend with
    // this thread's): it leaves its tid and its warnings here, and this
    // thread prints them.
    let started: Arc<std::sync::OnceLock<(i64, Vec<String>)>> = Arc::default();
    let st = started.clone();
    // Cleared, and this thread woken, when the RT thread ends for any
    // reason (a panic included: the guard drops while it unwinds).
    let rt_alive = Arc::new(AtomicBool::new(true));
    let guard = RtGuard {
        alive: rt_alive.clone(),
        wake: wake_io.clone(),
    };
    let rt_thread = std::thread::Builder::new()
        .name("truetrack-rt".into())
        .spawn(move || {
            let _guard = guard;
            // SIGINT and SIGTERM are the I/O thread's to handle.
            block_stop_signals();
            // Set once at start, before steady state.
            let warnings = apply_rt(rtc.priority, rtc.cpu, rtc.mlockall);
            let tid = gettid();
            let _ = st.set((i64::from(tid), warnings));
            rt.run()
        })
        .context("starting the RT thread")?;
    let (tid, warnings) = loop {
        if let Some(v) = started.get() {
            break v.clone();
        }
        if rt_thread.is_finished() {
            let why = match rt_thread.join() {
                Err(p) => panic_text(&p),
                Ok(_) => "it returned".into(),
            };
            bail!("the RT thread died during start-up: {why}");
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    for w in warnings {
        eprintln!("truetrack: warning: {w}");
    }
    if let Some(cpu) = cfg.rt.io_cpu {
        if let Err(e) = pin_to(cpu) {
            eprintln!("truetrack: warning: cannot pin the I/O thread to CPU {cpu} ({e})");
        }
    }
    eprintln!("truetrack: rt thread tid {tid}");

    let mut publisher = Publisher::new(&cfg)?;
    publisher.watch = watch;
    eprintln!(
        "truetrack: running, {} profile (its step in {}), {:?} trigger, on {}: in {} {} {} {}, out {} {}",
        cfg.profile.name(),
        truetrack_core::InstructionSet::detect().name(),
        cfg.trigger.mode,
        {
            let (url, from) = cfg.url_in_use();
            format!("{url} ({from})")
        },
        c.imu,
        c.rocker,
        c.drive,
        c.wheel_state,
        c.wheel_cmd,
        c.ff_status
    );
    let mut last_report = Instant::now();
    let spin_ns = i64::from(cfg.rt.io_spin_us) * 1000;
    let mut last_utime = 0;
    let mut failure: Option<String> = None;
    #[cfg(feature = "fault-injection")]
    let mut stall_after_steps: Option<u64> = std::env::var("TRUETRACK_INJECT_IO_STALL_AFTER")
        .ok()
        .and_then(|v| v.parse().ok());
    // Hold-ups of this thread (stopped, or not scheduled): after one, what
    // it reads is checked against the senders' clocks for a while.
    let mut hold_ups = HoldUps::new(monotonic_ns());
    let mut ran = || held_up.store(hold_ups.ran(monotonic_ns()), Ordering::Relaxed);
    loop {
        // Test hook: this thread held up for a second, once, while the RT
        // thread runs on.
        #[cfg(feature = "fault-injection")]
        if stall_after_steps.is_some_and(|n| counters.steps.load(Ordering::Relaxed) >= n) {
            stall_after_steps = None;
            std::thread::sleep(Duration::from_secs(1));
        }
        ran();
        // Asleep until an input, or the pending status is due.
        let [lcm_ready, io_ready, sig, hup] = poll_readable_ns(
            [
                lcm.fileno(),
                wake_io.fd(),
                sig_r.as_raw_fd(),
                hup_r.as_raw_fd(),
            ],
            publisher.sleep_ns(monotonic_ns(), i64::from(POLL_MS) * 1_000_000),
        );
        // Longer in poll than it sleeps: held up inside it.
        ran();
        publisher.status_due(&lcm, monotonic_ns());
        if hup {
            let mut b = [0u8; 16];
            while std::io::Read::read(&mut &hup_r, &mut b).is_ok_and(|n| n > 0) {}
            match &reload {
                Some(r) => {
                    let (heading, what) = reread(&cfg, r);
                    eprintln!("truetrack: {what}");
                    if let Some(h) = heading {
                        cfg.controller.heading = h;
                        pending_heading = Some(h);
                    }
                }
                None => eprintln!(
                    "truetrack: SIGHUP: no config file to reload (started without --config)"
                ),
            }
        }
        if let Some(h) = pending_heading {
            // Through the input queue, as any input; retried while full.
            if in_tx.try_send(Input::Heading(h)).is_ok() {
                pending_heading = None;
                wake_rt.notify();
            }
        }
        if lcm_ready {
            let mut handled = 0;
            let mut err = None;
            while handled < DISPATCH_BURST {
                ran();
                match lcm.handle_timeout(Duration::ZERO) {
                    Ok(true) => handled += 1,
                    Ok(false) => break,
                    Err(e) => {
                        err = Some(e);
                        break;
                    }
                }
            }
            if let Some(e) = err {
                failure = Some(format!("receiving from LCM failed: {e}"));
                break;
            }
            // An IMU sample went to the RT thread: rather than sleep in
            // poll and pay a second wake-up, wait a little for its step
            // and publish it at once (bounded by `rt.io_spin_us`).
            if spin_ns > 0 && imu_seen.swap(false, Ordering::Relaxed) {
                let until = monotonic_ns() + spin_ns;
                while monotonic_ns() < until {
                    if let Ok(o) = out_rx.try_recv() {
                        last_utime = o.step.cmd.utime;
                        publisher.publish_outgoing(&lcm, &o);
                        break;
                    }
                    std::hint::spin_loop();
                }
            }
        }
        if io_ready {
            wake_io.wait();
        }
        while let Ok(o) = out_rx.try_recv() {
            last_utime = o.step.cmd.utime;
            publisher.publish_outgoing(&lcm, &o);
        }
        if sig {
            break;
        }
        if !rt_alive.load(Ordering::Acquire) || rt_thread.is_finished() {
            failure = Some("the RT thread stopped".into());
            break;
        }
        if last_report.elapsed() > Duration::from_secs(10) {
            last_report = Instant::now();
            let o = counters.output_overflow.load(Ordering::Relaxed);
            if o > 0 {
                eprintln!("truetrack: warning: {o} steps dropped (output queue full)");
            }
        }
    }
    stop.store(true, Ordering::Release);
    wake_rt.notify();
    let joined = rt_thread.join();
    while let Ok(o) = out_rx.try_recv() {
        last_utime = o.step.cmd.utime;
        publisher.publish_outgoing(&lcm, &o);
    }
    // The last command the drives hear is an explicit zero.
    let (last, sup) = match joined {
        Ok(sup) => (sup.final_zero(last_utime), Some(sup)),
        Err(p) => {
            failure = Some(format!("the RT thread panicked: {}", panic_text(&p)));
            (emergency_zero(last_utime), None)
        }
    };
    publisher.publish(&lcm, &last);
    publisher.flush_status(&lcm);
    if let Some(w) = publisher.watch.take() {
        for line in w.finish(&lcm) {
            eprintln!("truetrack: {line}");
        }
    }
    let (rejected, merged) = sup.as_ref().map_or((-1, 0), |s| (s.rejected(), s.merged()));
    if let Some(s) = &sup {
        let zero = s.rocker_zero_deg();
        if (zero - cfg.controller.sensors.rocker_zero_deg).abs() >= 0.05 {
            eprintln!(
                "truetrack: the rocker encoder's zero was learned at {zero:+.2}° (configured \
                 {:+.2}°); `rocker_zero_deg = {zero:.2}` in [controller.sensors] starts from it",
                cfg.controller.sensors.rocker_zero_deg
            );
        }
    }
    eprintln!(
        "truetrack: stopped after {} steps, {} inputs rejected, {} IMU samples merged \
         (above trigger.max_rate_hz), {} met awake (rt.anticipate_us), {} publish failures, \
         {} commands dropped as late; last command zero",
        counters.steps.load(Ordering::Relaxed),
        rejected,
        merged,
        counters.anticipated.load(Ordering::Relaxed),
        publisher.errors,
        publisher.late
    );
    if let Some(p) = &pin_cpus {
        eprintln!(
            "truetrack: the threads were pinned to CPUs {} and {} {} times while anticipating",
            p.0,
            p.1,
            counters.pins.load(Ordering::Relaxed)
        );
    }
    if counters.pin_failed.load(Ordering::Relaxed) {
        eprintln!(
            "truetrack: warning: pinning the threads while anticipating failed, and was not \
             tried again (rt.pin_while_anticipating)"
        );
    }
    if counters.slack_failed.load(Ordering::Relaxed) {
        eprintln!(
            "truetrack: warning: the RT thread's timer slack could not be lowered: its timed \
             wake-ups may come late"
        );
    }
    match failure {
        Some(why) => bail!("{why}; published zero and stopped"),
        None => Ok(()),
    }
}

/// Marks the RT thread gone and wakes the I/O thread, on drop.
struct RtGuard {
    alive: Arc<AtomicBool>,
    wake: Arc<Wake>,
}

impl Drop for RtGuard {
    fn drop(&mut self) {
        self.alive.store(false, Ordering::Release);
        self.wake.notify();
    }
}

fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

#[cfg(test)]
mod tests {
    use super::exact_pattern;

    #[test]
    fn channel_names_are_escaped_for_the_regex_subscribe() {
        assert_eq!(exact_pattern("ROVER_IMU"), "^ROVER_IMU$");
        assert_eq!(exact_pattern("a.b*c"), "^a\\.b\\*c$");
        assert_eq!(exact_pattern("x(y)|[z]"), "^x\\(y\\)\\|\\[z\\]$");
    }
}
