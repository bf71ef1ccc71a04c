//! `truetrack run`: the I/O thread owns the LCM handle, decodes messages
//! into the input queue, and publishes what the RT thread computes.
//!
//! Publishing happens here, not on the RT thread: liblcm's `lcm_publish`
//! takes a mutex and makes a `sendto` call, which the RT thread must not.
//! The RT thread hands each step over a bounded crossbeam queue and an
//! eventfd; the latency this adds is measured by `truetrack-bench latency`.

use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use crossbeam_channel::bounded;
use lcm::{Channel, Lcm, Message, DEFAULT_QUEUE};
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT, WheelStateT};

use super::config::DaemonConfig;
use super::os::{apply_rt, monotonic_ns, poll_readable, Wake};
use super::rt::{Counters, Outgoing, RtLoop};
use super::supervisor::{Input, Source, Step, Supervisor};

/// Encode and publish one step (no allocation: fixed buffers).
pub struct Publisher {
    cmd: Channel,
    status: Channel,
    buf: [u8; 512],
}

impl Publisher {
    /// For the configured channels.
    pub fn new(cfg: &DaemonConfig) -> Result<Self> {
        Ok(Self {
            cmd: Channel::new(&cfg.channels.wheel_cmd)?,
            status: Channel::new(&cfg.channels.ff_status)?,
            buf: [0; 512],
        })
    }

    /// Publish the command, then the status.
    pub fn publish(&mut self, lcm: &Lcm, step: &Step) -> Result<()> {
        lcm.publish_into(&self.cmd, &step.cmd, &mut self.buf)?;
        lcm.publish_into(&self.status, &step.status, &mut self.buf)?;
        Ok(())
    }
}

fn subscribe<M: Message + 'static>(
    lcm: &mut Lcm,
    channel: &str,
    tx: &crossbeam_channel::Sender<Input>,
    wake: &Arc<Wake>,
    counters: &Arc<Counters>,
    source: Source,
    make: fn(i64, M) -> Input,
) -> Result<()> {
    let (tx, wake, counters) = (tx.clone(), wake.clone(), counters.clone());
    lcm.subscribe::<M, _>(channel, DEFAULT_QUEUE, move |_, m| {
        let at = monotonic_ns();
        let input = match m {
            Ok(m) => make(at, m),
            Err(_) => Input::Undecodable(at, source),
        };
        // On overflow the newest input is dropped and counted; the RT
        // thread adds the count to `rejected_inputs` and flags it.
        if tx.try_send(input).is_err() {
            counters.input_overflow.fetch_add(1, Ordering::Relaxed);
        }
        wake.notify();
    })
    .with_context(|| format!("subscribing to {channel}"))?;
    Ok(())
}

/// Run the daemon until SIGINT or SIGTERM.
pub fn run(cfg: DaemonConfig) -> Result<()> {
    let mut lcm = Lcm::new(cfg.lcm_url.as_deref())?;
    let cap = cfg.rt.queue_capacity;
    let (in_tx, in_rx) = bounded::<Input>(cap);
    let (out_tx, out_rx) = bounded::<Outgoing>(cap);
    let wake_rt = Arc::new(Wake::new()?);
    let wake_io = Arc::new(Wake::new()?);
    let counters = Arc::new(Counters::default());
    let stop = Arc::new(AtomicBool::new(false));
    let c = &cfg.channels;
    subscribe::<ImuT>(
        &mut lcm,
        &c.imu,
        &in_tx,
        &wake_rt,
        &counters,
        Source::Imu,
        Input::Imu,
    )?;
    // Set on each IMU message, only when the I/O thread is to spin-wait for
    // the step it triggers.
    let imu_seen = Arc::new(AtomicBool::new(false));
    if cfg.rt.io_spin_us > 0 {
        let seen = imu_seen.clone();
        lcm.subscribe_raw(&c.imu, 16, move |_| seen.store(true, Ordering::Relaxed))?;
    }
    subscribe::<RockerT>(
        &mut lcm,
        &c.rocker,
        &in_tx,
        &wake_rt,
        &counters,
        Source::Rocker,
        Input::Rocker,
    )?;
    subscribe::<DriveCmdT>(
        &mut lcm,
        &c.drive,
        &in_tx,
        &wake_rt,
        &counters,
        Source::Drive,
        Input::Drive,
    )?;
    subscribe::<WheelStateT>(
        &mut lcm,
        &c.wheel_state,
        &in_tx,
        &wake_rt,
        &counters,
        Source::WheelState,
        Input::WheelState,
    )?;

    let (sig_r, sig_w) = std::os::unix::net::UnixStream::pair()?;
    sig_r.set_nonblocking(true)?;
    for s in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::low_level::pipe::register(s, sig_w.try_clone()?)?;
    }

    let sup = Supervisor::new(&cfg)
        .map_err(|e| anyhow::anyhow!("invalid `controller.{}`: {}", e.key, e.reason))?;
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
    };
    let rtc = cfg.rt;
    // The RT thread never writes to stderr (its lock could contend with
    // this thread's): it leaves its tid and its warnings here, and this
    // thread prints them.
    let started: Arc<std::sync::OnceLock<(i64, Vec<String>)>> = Arc::default();
    let st = started.clone();
    let rt_thread = std::thread::Builder::new()
        .name("truetrack-rt".into())
        .spawn(move || {
            // Set once at start, before steady state.
            let warnings = apply_rt(rtc.priority, rtc.cpu, rtc.mlockall);
            // SAFETY: gettid has no preconditions.
            let tid = unsafe { libc::syscall(libc::SYS_gettid) };
            let _ = st.set((tid, warnings));
            rt.run()
        })?;
    let (tid, warnings) = loop {
        if let Some(v) = started.get() {
            break v.clone();
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    for w in warnings {
        eprintln!("truetrack: warning: {w}");
    }
    eprintln!("truetrack: rt thread tid {tid}");

    let mut publisher = Publisher::new(&cfg)?;
    eprintln!(
        "truetrack: running ({} profile, {:?} trigger) on {} -> {}",
        cfg.profile.name(),
        cfg.trigger.mode,
        c.imu,
        c.wheel_cmd
    );
    let mut last_report = Instant::now();
    let spin_ns = i64::from(cfg.rt.io_spin_us) * 1000;
    let mut last_utime = 0;
    loop {
        let [lcm_ready, io_ready, sig] =
            poll_readable([lcm.fileno(), wake_io.fd(), sig_r.as_raw_fd()], 1000);
        if lcm_ready {
            lcm.handle_timeout(Duration::ZERO)?;
            // An IMU sample went to the RT thread: rather than sleep in
            // poll and pay a second wake-up, wait a little for its step
            // and publish it at once (bounded by `rt.io_spin_us`).
            if spin_ns > 0 && imu_seen.swap(false, Ordering::Relaxed) {
                let until = monotonic_ns() + spin_ns;
                while monotonic_ns() < until {
                    if let Ok(o) = out_rx.try_recv() {
                        last_utime = o.step.cmd.utime;
                        publisher.publish(&lcm, &o.step)?;
                        break;
                    }
                    std::hint::spin_loop();
                }
            }
        }
        if io_ready {
            wake_io.wait();
            while let Ok(o) = out_rx.try_recv() {
                last_utime = o.step.cmd.utime;
                publisher.publish(&lcm, &o.step)?;
            }
        }
        if sig {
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
    eprintln!("truetrack: stopping");
    stop.store(true, Ordering::Release);
    wake_rt.notify();
    let sup = rt_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the RT thread panicked"))?;
    while let Ok(o) = out_rx.try_recv() {
        last_utime = o.step.cmd.utime;
        publisher.publish(&lcm, &o.step)?;
    }
    // The last command the drives hear is an explicit zero.
    publisher.publish(&lcm, &sup.final_zero(last_utime))?;
    eprintln!(
        "truetrack: stopped after {} steps, {} inputs rejected; last command zero",
        counters.steps.load(Ordering::Relaxed),
        sup.rejected()
    );
    Ok(())
}
