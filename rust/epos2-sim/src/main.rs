//! `epos2-sim --can IFACE --nodes 1,2,3,4`: emulated EPOS2 drives on a
//! SocketCAN interface, with fault injection from the command line and a
//! control FIFO.

use std::fs::File;
use std::io::{BufReader, ErrorKind};
use std::os::unix::fs::OpenOptionsExt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;
use epos2_sim::canopen::Msg;
use epos2_sim::drive::Drive;
use epos2_sim::eds::Eds;
use epos2_sim::inject::{self, Action, Injection};
use socketcan::{CanErrorFrame, CanFrame, CanSocket, EmbeddedFrame, Socket, StandardId};

#[derive(Parser, Debug)]
#[command(
    version,
    about = "Emulated Maxon EPOS2 drives on SocketCAN (CANopen, CiA 402 profile velocity)"
)]
struct Args {
    /// CAN interface, e.g. vcan0.
    #[arg(long)]
    can: String,
    /// Node IDs to emulate, comma separated (1..=127).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,4")]
    nodes: Vec<u8>,
    /// Encoder counts per motor turn (quadcounts are four times this).
    #[arg(long, default_value_t = 500)]
    encoder_counts: u32,
    /// The drives' object dictionary, an EDS file (CiA 306). Default: the
    /// committed EPOS2 70/10 dictionary (config/eds/epos2-70-10.eds).
    #[arg(long)]
    eds: Option<PathBuf>,
    /// Timed fault injection, SECONDS:NODE:KIND[:ARG], e.g.
    /// 3.0:2:fault:0x2310 (repeatable). NODE 0 means every node.
    #[arg(long)]
    inject: Vec<String>,
    /// A FIFO to create and read injection lines from ("NODE KIND [ARG]").
    #[arg(long)]
    control: Option<PathBuf>,
    /// Print every state change and injection on stderr.
    #[arg(long, short)]
    verbose: bool,
    /// Exit after this many seconds (0: run until SIGINT or SIGTERM).
    #[arg(long, default_value_t = 0.0)]
    duration: f64,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

fn to_frame(m: &Msg) -> CanFrame {
    // An 11-bit ID always fits StandardId, and 8 bytes fit a frame.
    let id = StandardId::new(m.id).expect("11-bit id");
    CanFrame::new(id, m.payload()).expect("at most 8 bytes")
}

fn open_control(path: &PathBuf) -> Result<BufReader<File>> {
    let _ = std::fs::remove_file(path);
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes())?;
    // SAFETY: `c` is a valid NUL-terminated path for the duration of the call.
    if unsafe { libc::mkfifo(c.as_ptr(), 0o600) } != 0 {
        bail!(
            "cannot create the control FIFO {}: {}",
            path.display(),
            std::io::Error::last_os_error()
        );
    }
    // Read-write, so that the FIFO never reports end-of-file when a writer
    // closes, and non-blocking, so the loop never waits on it.
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    Ok(BufReader::new(f))
}

fn main() -> Result<()> {
    let a = Args::parse();
    if a.nodes.is_empty() || a.nodes.iter().any(|&n| n == 0 || n > 127) {
        bail!("--nodes: node IDs must be 1..=127");
    }
    let mut timed: Vec<(f64, Injection)> = a
        .inject
        .iter()
        .map(|s| inject::parse_timed(s).with_context(|| format!("--inject {s}")))
        .collect::<Result<_>>()?;
    timed.sort_by(|x, y| x.0.total_cmp(&y.0));
    let sock =
        CanSocket::open(&a.can).with_context(|| format!("opening CAN interface {}", a.can))?;
    // The loop waits for frames at most this long before advancing time.
    sock.set_read_timeout(Duration::from_micros(500))?;
    let mut control = a.control.as_ref().map(open_control).transpose()?;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }

    let eds = std::sync::Arc::new(match &a.eds {
        Some(p) => Eds::load(p)?,
        None => Eds::epos2(),
    });
    let mut drives: Vec<Drive> = a
        .nodes
        .iter()
        .map(|&n| Drive::with_eds(n, a.encoder_counts, eds.clone()))
        .collect();
    let t0 = Instant::now();
    let mut last = 0.0f64;
    let mut out: Vec<Msg> = Vec::with_capacity(64);
    let mut flood_until = f64::NEG_INFINITY;
    let mut flood_sent = 0u64;
    let mut line = String::new();
    let mut states: Vec<_> = drives.iter().map(|d| (d.nmt(), d.state())).collect();
    eprintln!(
        "epos2-sim: nodes {:?} on {}, {} ({} entries)",
        a.nodes,
        a.can,
        eds.device.product_name,
        eds.entries.len()
    );

    while !STOP.load(Ordering::Relaxed) {
        let now = t0.elapsed().as_secs_f64();
        if a.duration > 0.0 && now >= a.duration {
            break;
        }
        // Injections due now, from the command line and the FIFO.
        let mut due: Vec<Injection> = Vec::new();
        while timed.first().is_some_and(|(t, _)| *t <= now) {
            due.push(timed.remove(0).1);
        }
        if let Some(c) = control.as_mut() {
            inject::read_lines(c, &mut line, |l| match inject::parse(l.trim()) {
                Ok(i) => due.push(i),
                Err(e) => eprintln!("epos2-sim: control: {e}"),
            })
            .context("control FIFO")?;
        }
        for i in due {
            eprintln!(
                "epos2-sim: t={now:.3} inject node {} {:?}",
                i.node, i.action
            );
            match i.action {
                Action::Flood(s) => flood_until = now + s,
                Action::ErrorPassive | Action::BusOff => {
                    // linux/can/error.h: CAN_ERR_CRTL (0x4) with
                    // CAN_ERR_CRTL_RX_PASSIVE | TX_PASSIVE, or CAN_ERR_BUSOFF (0x40).
                    let f = if i.action == Action::BusOff {
                        CanErrorFrame::new_error(0x40, &[])
                    } else {
                        CanErrorFrame::new_error(0x04, &[0, 0x30])
                    }
                    .expect("empty error frame");
                    sock.write_frame(&f).context("writing an error frame")?;
                }
                act => {
                    for d in drives.iter_mut().filter(|d| i.node == 0 || d.id == i.node) {
                        match act {
                            Action::Fault(code) => d.raise_fault(code, &mut out),
                            Action::HeartbeatStop => d.injected.heartbeat_stopped = true,
                            Action::HeartbeatStart => d.injected.heartbeat_stopped = false,
                            Action::SdoMute => d.injected.sdo_mute = true,
                            Action::SdoUnmute => d.injected.sdo_mute = false,
                            Action::Silent => d.injected.silent = true,
                            Action::Recover => d.injected = Default::default(),
                            Action::Reboot => d.reboot(),
                            Action::Set { index, sub, value } if !d.force(index, sub, value) => {
                                eprintln!(
                                    "epos2-sim: node {}: no object 0x{index:04X}:{sub}",
                                    d.id
                                );
                            }
                            _ => {}
                        }
                    }
                }
            }
        }
        // Frames in: until the bus is quiet for the read timeout, and at
        // most a burst's worth, so that time still advances in a flood.
        for _ in 0..256 {
            match sock.read_raw_frame() {
                Ok(f) => {
                    if f.can_id & (libc::CAN_ERR_FLAG | libc::CAN_RTR_FLAG | libc::CAN_EFF_FLAG)
                        != 0
                    {
                        continue;
                    }
                    let len = f.can_dlc.min(8) as usize;
                    let m = Msg::new((f.can_id & 0x7FF) as u16, &f.data[..len]);
                    let t = t0.elapsed().as_secs_f64();
                    for d in drives.iter_mut() {
                        d.receive(&m, t, &mut out);
                    }
                    send(&sock, &mut out)?;
                }
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => break,
                Err(e) => bail!("reading {}: {e}", a.can),
            }
        }
        // Time.
        let now = t0.elapsed().as_secs_f64();
        let dt = (now - last).clamp(0.0, 0.05);
        last = now;
        for d in drives.iter_mut() {
            d.step(now, dt, &mut out);
        }
        send(&sock, &mut out)?;
        if now < flood_until {
            // Highest-priority non-NMT identifier, back to back.
            let f = to_frame(&Msg::new(0x001, &[0xFF; 8]));
            for _ in 0..64 {
                if sock.write_frame(&f).is_ok() {
                    flood_sent += 1;
                }
            }
        }
        if a.verbose {
            for (d, s) in drives.iter().zip(states.iter_mut()) {
                let n = (d.nmt(), d.state());
                if n != *s {
                    eprintln!(
                        "epos2-sim: t={now:.3} node {} {:?} {:?} target {} rpm",
                        d.id,
                        n.0,
                        n.1,
                        d.target_rpm()
                    );
                    *s = n;
                }
            }
        }
    }
    for d in &drives {
        eprintln!(
            "epos2-sim: node {} {:?} {:?} actual {:.0} rpm, {} RPDOs received",
            d.id,
            d.nmt(),
            d.state(),
            d.actual_rpm(),
            d.rpdos_received
        );
    }
    if flood_sent > 0 {
        eprintln!("epos2-sim: {flood_sent} flood frames sent");
    }
    Ok(())
}

fn send(sock: &CanSocket, out: &mut Vec<Msg>) -> Result<()> {
    for m in out.drain(..) {
        let f = to_frame(&m);
        // A full transmit queue is retried briefly, as a CAN controller
        // would keep arbitrating; a dead interface is an error.
        let mut tries = 0;
        loop {
            match sock.write_frame(&f) {
                Ok(()) => break,
                Err(e) if e.raw_os_error() == Some(libc::ENOBUFS) && tries < 100 => {
                    tries += 1;
                    std::thread::sleep(Duration::from_micros(100));
                }
                Err(e) => return Err(e).context("writing a CAN frame"),
            }
        }
    }
    Ok(())
}
