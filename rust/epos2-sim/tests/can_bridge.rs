//! The C++ bridge against the emulated drives over SocketCAN.
//!
//! `can_suite` is the only test that runs by itself: it builds the bridge
//! (CMake) and runs the other tests of this file inside `tools/canvm`, so
//! on a machine whose kernel has no CAN they run in a qemu guest with
//! vcan0, and on a machine with vcan they run directly in a network
//! namespace. The emulated drives load the committed EPOS2 dictionary
//! (`config/eds/epos2-70-10.eds`). Everything is real: SocketCAN frames on vcan0, LCM over UDP
//! multicast on the guest's loopback. A `candump -L` log of the run is kept
//! in `target/can-artifacts/`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU16, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use lcm::{Channel, Lcm};
use socketcan::{CanSocket, Socket};
use truetrack_msgs::truetrack::{DriveStatusT, FaultResetT, WheelCmdT, WheelStateT};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

fn bridge_bin() -> PathBuf {
    repo().join("target/cpp-bridge/truetrack-can-bridge")
}

#[test]
fn can_suite() {
    if std::env::var_os("CANVM").is_some() {
        return; // already inside: the ignored tests are the suite
    }
    let r = repo();
    let ok = Command::new("cmake")
        .args([
            "-S",
            "cpp-bridge",
            "-B",
            "target/cpp-bridge",
            "-DCMAKE_BUILD_TYPE=RelWithDebInfo",
        ])
        .current_dir(&r)
        .stdout(Stdio::null())
        .status()
        .expect("cmake")
        .success()
        && Command::new("cmake")
            .args(["--build", "target/cpp-bridge", "-j2"])
            .current_dir(&r)
            .stdout(Stdio::null())
            .status()
            .expect("cmake --build")
            .success();
    assert!(ok, "building cpp-bridge failed");
    std::fs::create_dir_all(r.join("target/can-artifacts")).unwrap();
    let exe = std::env::current_exe().unwrap();
    let script = format!(
        "candump -L vcan0 > target/can-artifacts/candump-vcan0.log & d=$!; \
         {} --ignored --test-threads=1 --nocapture; rc=$?; sleep 0.2; kill $d; exit $rc",
        exe.display()
    );
    let status = Command::new(r.join("tools/canvm"))
        .args(["--timeout", "1200", "--", "sh", "-c", &script])
        .current_dir(&r)
        .status()
        .expect("tools/canvm");
    assert!(
        status.success(),
        "the CAN tests failed inside tools/canvm ({status})"
    );
    let log = std::fs::read_to_string(r.join("target/can-artifacts/candump-vcan0.log")).unwrap();
    assert!(
        log.lines().count() > 1000,
        "the candump artifact is nearly empty"
    );
    eprintln!(
        "candump artifact: target/can-artifacts/candump-vcan0.log, {} frames",
        log.lines().count()
    );
}

// ------------------------------------------------------------------ harness

static PORT: AtomicU16 = AtomicU16::new(7700);

/// A frame seen on the bus, with the time it was seen.
#[derive(Clone, Copy, Debug)]
struct Seen {
    t: Instant,
    id: u16,
    len: u8,
    data: [u8; 8],
}

#[derive(Default)]
struct Observed {
    frames: Vec<Seen>,
    status: Option<DriveStatusT>,
    state: Option<WheelStateT>,
    statuses: usize,
}

struct Stack {
    url: String,
    sim: Child,
    bridge: Option<Child>,
    obs: Arc<Mutex<Observed>>,
    stop: Arc<AtomicBool>,
    speed: Arc<Mutex<Option<[f64; 4]>>>,
    fifo: PathBuf,
    threads: Vec<thread::JoinHandle<()>>,
}

fn s16(d: &[u8]) -> u16 {
    u16::from_le_bytes([d[0], d[1]])
}
fn s32(d: &[u8]) -> i32 {
    i32::from_le_bytes([d[0], d[1], d[2], d[3]])
}

impl Stack {
    fn new(sim_args: &[&str]) -> Stack {
        let port = PORT.fetch_add(1, Ordering::Relaxed);
        let url = format!("udpm://239.255.76.67:{port}?ttl=0");
        let dir = repo().join("target/can-artifacts");
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = std::env::temp_dir().join(format!("epos2-sim-control-{port}"));
        let obs: Arc<Mutex<Observed>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        // The bus, watched independently of bridge and emulator.
        {
            let (obs, stop) = (obs.clone(), stop.clone());
            let sock = CanSocket::open("vcan0").expect("vcan0");
            sock.set_read_timeout(Duration::from_millis(20)).unwrap();
            threads.push(thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(f) = sock.read_raw_frame() {
                        if f.can_id & libc::CAN_ERR_FLAG == 0 {
                            obs.lock().unwrap().frames.push(Seen {
                                t: Instant::now(),
                                id: (f.can_id & 0x7FF) as u16,
                                len: f.can_dlc,
                                data: f.data,
                            });
                        }
                    }
                }
            }));
        }
        // LCM: what the bridge publishes.
        {
            let (obs, stop, url) = (obs.clone(), stop.clone(), url.clone());
            threads.push(thread::spawn(move || {
                let mut lcm = Lcm::new(Some(&url)).unwrap();
                let o = obs.clone();
                lcm.subscribe::<DriveStatusT, _>("ROVER_DRIVE_STATUS", 1000, move |_, m| {
                    let mut o = o.lock().unwrap();
                    o.status = Some(m.unwrap());
                    o.statuses += 1;
                })
                .unwrap();
                let o = obs.clone();
                lcm.subscribe::<WheelStateT, _>("ROVER_WHEEL_STATE", 1000, move |_, m| {
                    o.lock().unwrap().state = Some(m.unwrap());
                })
                .unwrap();
                while !stop.load(Ordering::Relaxed) {
                    lcm.handle_timeout(Duration::from_millis(20)).unwrap();
                }
            }));
        }
        // The controller's stand-in: wheel commands at 20 Hz while set.
        let speed: Arc<Mutex<Option<[f64; 4]>>> = Arc::default();
        {
            let (speed, stop, url) = (speed.clone(), stop.clone(), url.clone());
            threads.push(thread::spawn(move || {
                let lcm = Lcm::new(Some(&url)).unwrap();
                let ch = Channel::new("ROVER_WHEEL_CMD").unwrap();
                let mut n = 0i64;
                while !stop.load(Ordering::Relaxed) {
                    let v = *speed.lock().unwrap();
                    if let Some(v) = v {
                        n += 1;
                        let m = WheelCmdT {
                            utime: n,
                            source_utime: n,
                            velocity: v,
                        };
                        lcm.publish_message(&ch, &m).unwrap();
                    }
                    thread::sleep(Duration::from_millis(50));
                }
            }));
        }
        let sim = Command::new(env!("CARGO_BIN_EXE_epos2-sim"))
            .args(["--can", "vcan0", "--nodes", "1,2,3,4", "-v", "--control"])
            .arg(&fifo)
            .args(sim_args)
            .spawn()
            .expect("epos2-sim");
        let t0 = Instant::now();
        while !fifo.exists() {
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "epos2-sim did not create its control FIFO"
            );
            thread::sleep(Duration::from_millis(20));
        }
        thread::sleep(Duration::from_millis(200));
        Stack {
            url,
            sim,
            bridge: None,
            obs,
            stop,
            speed,
            fifo,
            threads,
        }
    }

    /// Emulator and bridge up, all four drives enabled and the wheels
    /// turning at 0.13 m/s.
    fn driving() -> Stack {
        let mut s = Stack::new(&[]);
        s.bridge();
        s.wait_enabled(START_S);
        s.drive(Some(FWD));
        s.wait_speed(0.13, 10.0);
        s
    }

    /// Ask the bridge to reset the drives of `mask` (bit i: wheel i).
    fn fault_reset(&self, mask: i8) {
        let lcm = Lcm::new(Some(&self.url)).unwrap();
        let m = FaultResetT {
            utime: 1,
            wheel_mask: mask,
        };
        lcm.publish_message(&Channel::new("ROVER_FAULT_RESET").unwrap(), &m)
            .unwrap();
    }

    fn start_bridge(&mut self, config: &Path) -> &mut Child {
        self.start_bridge_with(config, &[])
    }

    fn start_bridge_with(&mut self, config: &Path, extra: &[&str]) -> &mut Child {
        // What an earlier bridge published says nothing of this one.
        {
            let mut o = self.obs.lock().unwrap();
            o.status = None;
            o.state = None;
        }
        let c = Command::new(bridge_bin())
            .args(["--can", "vcan0", "--lcm-url", &self.url, "--config"])
            .arg(config)
            .args(extra)
            .stderr(Stdio::piped())
            .spawn()
            .expect("bridge");
        self.bridge = Some(c);
        self.bridge.as_mut().unwrap()
    }

    fn bridge(&mut self) -> &mut Child {
        self.start_bridge(&repo().join("cpp-bridge/config/oryx2.toml"))
    }

    fn inject(&self, line: &str) {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .open(&self.fifo)
            .unwrap();
        writeln!(f, "{line}").unwrap();
    }

    fn drive(&self, v: Option<[f64; 4]>) {
        *self.speed.lock().unwrap() = v;
    }

    fn status(&self) -> Option<DriveStatusT> {
        self.obs.lock().unwrap().status.clone()
    }

    fn wait<F: FnMut(&Observed) -> bool>(&self, what: &str, secs: f64, mut f: F) {
        let t0 = Instant::now();
        while t0.elapsed().as_secs_f64() < secs {
            if f(&self.obs.lock().unwrap()) {
                return;
            }
            thread::sleep(Duration::from_millis(10));
        }
        let (status, state) = {
            let o = self.obs.lock().unwrap();
            (o.status.clone(), o.state.clone())
        };
        panic!("timed out after {secs} s waiting for {what}; last status {status:?}; last wheel state {state:?}");
    }

    fn wait_enabled(&self, secs: f64) {
        self.wait("all four drives in Operation Enabled", secs, |o| {
            o.status.as_ref().is_some_and(|s| {
                s.state
                    .iter()
                    .all(|&x| x == DriveStatusT::STATE_OPERATION_ENABLED)
            })
        });
    }

    /// Recovered: all four enabled with no fault, then wheel states (fresh
    /// ones) at the commanded speed.
    /// Wait until the published fault names `text`.
    fn wait_fault(&self, text: &str, secs: f64) {
        self.wait(&format!("the fault {text:?}"), secs, |o| {
            o.status.as_ref().is_some_and(|st| st.fault.contains(text))
        });
    }

    fn wait_running(&self, secs: f64) {
        self.wait("all four enabled and no fault", secs, |o| {
            o.status.as_ref().is_some_and(|s| {
                s.fault.is_empty()
                    && s.state
                        .iter()
                        .all(|&x| x == DriveStatusT::STATE_OPERATION_ENABLED)
            })
        });
        self.obs.lock().unwrap().state = None;
        self.wait_speed(0.13, 10.0);
    }

    fn wait_speed(&self, v: f64, secs: f64) {
        self.wait(&format!("wheel speeds of {v} m/s"), secs, |o| {
            o.state
                .as_ref()
                .is_some_and(|s| s.velocity.iter().all(|&x| (x - v).abs() < 0.005))
        });
    }

    fn frames(&self) -> Vec<Seen> {
        self.obs.lock().unwrap().frames.clone()
    }

    /// RPDO1 frames of `node` seen after `since`: (controlword, target rpm).
    fn rpdos(&self, node: u16, since: Instant) -> Vec<(u16, i32)> {
        self.frames()
            .iter()
            .filter(|f| f.t >= since && f.id == 0x200 + node && f.len == 6)
            .map(|f| (s16(&f.data), s32(&f.data[2..])))
            .collect()
    }

    fn stop_bridge(&mut self, sig: i32) -> (std::process::ExitStatus, String) {
        let mut c = self.bridge.take().unwrap();
        // SAFETY: signalling our own child process by its pid.
        unsafe { libc::kill(c.id() as i32, sig) };
        let out = wait_output(&mut c);
        eprintln!("--- bridge stderr\n{}", out.1);
        out
    }
}

/// A bridge configuration: the shipped one with `changes` appended to
/// their sections (as whole `[section]\nkey = value` blocks).
fn config_with(name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(repo().join("cpp-bridge/config/oryx2.toml")).unwrap();
    for (key, value) in edits {
        let k = key.rsplit('.').next().unwrap();
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{k} ")))
            .unwrap_or_else(|| panic!("no key {key}"))
            .to_string();
        text = text.replacen(&line, &format!("{k} = {value}"), 1);
    }
    let p = repo().join(format!("target/can-artifacts/{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// SDO downloads to `node` seen in `f`: (index, sub, value).
fn sdo_writes(f: &[Seen], node: u16) -> Vec<(u16, u8, u32)> {
    f.iter()
        .filter(|x| x.id == 0x600 + node && x.len == 8 && x.data[0] & 0xE0 == 0x20)
        .map(|x| (s16(&x.data[1..]), x.data[3], s32(&x.data[4..]) as u32))
        .collect()
}

/// EMCY frames with `code` from any drive in `f`.
fn emcys(f: &[Seen], code: u16) -> usize {
    f.iter()
        .filter(|x| x.id & 0x780 == 0x080 && x.id != 0x080 && x.len == 8 && s16(&x.data) == code)
        .count()
}

fn wait_output(c: &mut Child) -> (std::process::ExitStatus, String) {
    let mut err = String::new();
    if let Some(mut e) = c.stderr.take() {
        std::io::Read::read_to_string(&mut e, &mut err).unwrap();
    }
    (c.wait().unwrap(), err)
}

impl Drop for Stack {
    fn drop(&mut self) {
        if let Some(mut b) = self.bridge.take() {
            let _ = b.kill();
            let out = wait_output(&mut b);
            eprintln!(
                "--- bridge stderr (killed at the end of the test)\n{}",
                out.1
            );
        }
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.sim.id() as i32, libc::SIGTERM) };
        let _ = self.sim.wait();
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        let _ = std::fs::remove_file(&self.fifo);
    }
}

const FWD: [f64; 4] = [0.13; 4];
/// 0.13 m/s on a 0.16 m wheel behind 100:1 is 775.9 motor rpm.
const RPM: i32 = 776;
/// Start-up under TCG: SDO round trips are slow there.
const START_S: f64 = 60.0;

// ------------------------------------------------------------------ tests

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn enable_sequence_configures_and_enables_every_drive() {
    let mut s = Stack::new(&[]);
    s.bridge();
    s.wait_enabled(START_S);
    let f = s.frames();
    for node in 1..=4u16 {
        let pos = |pred: &dyn Fn(&Seen) -> bool| f.iter().position(pred);
        let reset = pos(&|x| x.id == 0 && x.data[..2] == [0x82, node as u8])
            .expect("NMT reset communication");
        let boot = reset
            + f[reset..]
                .iter()
                .position(|x| x.id == 0x700 + node && x.len == 1 && x.data[0] == 0)
                .expect("boot-up after the reset");
        // SDO writes of the RPDO mapping: controlword and target velocity.
        let sdo = |idx: u16, sub: u8, v: u32| {
            pos(&|x| {
                x.id == 0x600 + node
                    && x.data[0] & 0xE0 == 0x20
                    && s16(&x.data[1..]) == idx
                    && x.data[3] == sub
                    && s32(&x.data[4..]) as u32 == v
            })
        };
        let map = sdo(0x1600, 2, 0x60FF_0020).expect("RPDO1 maps 0x60FF");
        let tmap = sdo(0x1A00, 2, 0x606C_0020).expect("TPDO1 maps 0x606C");
        let hb = sdo(0x1016, 1, 0x007F_0096).expect("heartbeat consumer on the bridge, 150 ms");
        let mode = sdo(0x6060, 0, 3).expect("profile velocity mode");
        let start = pos(&|x| x.id == 0 && x.data[..2] == [0x01, node as u8]).expect("NMT start");
        let cw6 = sdo(0x6040, 0, 6).expect("shutdown");
        let cw7 = sdo(0x6040, 0, 7).expect("switch on");
        let cwf = sdo(0x6040, 0, 0xF).expect("enable operation");
        // The mapping is read back.
        assert!(
            pos(&|x| x.id == 0x600 + node && x.data[0] == 0x40 && s16(&x.data[1..]) == 0x1600)
                .is_some()
        );
        assert!(
            reset < boot && boot < map && map < start && tmap < start && hb < start && mode < start
        );
        assert!(
            start < cw6 && cw6 < cw7 && cw7 < cwf,
            "node {node}: enable order"
        );
    }
    let st = s.status().unwrap();
    assert_eq!(st.node_id, [1, 2, 3, 4]);
    assert_eq!(st.bus_state, DriveStatusT::BUS_ERROR_ACTIVE);
    assert_eq!(st.fault, "");
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn commanded_speed_reaches_each_node_with_its_sign_and_comes_back() {
    let mut s = Stack::new(&[]);
    s.bridge();
    s.wait_enabled(START_S);
    let t = Instant::now();
    s.drive(Some(FWD));
    s.wait_speed(0.13, 10.0);
    for (node, sign) in [(1, 1), (2, -1), (3, 1), (4, -1)] {
        let r = s.rpdos(node, t);
        assert!(
            r.contains(&(0x000F, sign * RPM)),
            "node {node}: RPDOs {r:?}"
        );
    }
    // SYNC follows the RPDOs.
    assert!(s
        .frames()
        .iter()
        .any(|f| f.t >= t && f.id == 0x080 && f.len == 0));
    let st = s.obs.lock().unwrap().state.clone().unwrap();
    assert!(
        st.statusword.iter().all(|&w| w as u16 & 0x6F == 0x27),
        "{:?}",
        st.statusword
    );
    assert!(st.current.iter().all(|&a| a > 0.0), "{:?}", st.current);
    // Positions advance forward on both sides.
    thread::sleep(Duration::from_millis(500));
    let p2 = s.obs.lock().unwrap().state.clone().unwrap().position;
    assert!(
        p2.iter().zip(st.position).all(|(b, a)| *b > a),
        "{:?} then {:?}",
        st.position,
        p2
    );
    // A turn: different speeds per side.
    s.drive(Some([0.05, 0.10, 0.05, 0.10]));
    s.wait("a left turn", 10.0, |o| {
        o.state.as_ref().is_some_and(|w| {
            (w.velocity[0] - 0.05).abs() < 0.005 && (w.velocity[1] - 0.10).abs() < 0.005
        })
    });
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn no_command_quick_stops_and_commands_resume() {
    let s = Stack::driving();
    let t = Instant::now();
    s.drive(None);
    s.wait("a command-timeout quick stop", 5.0, |o| {
        o.status
            .as_ref()
            .is_some_and(|st| st.fault.contains("no wheel command"))
            && o.frames
                .iter()
                .any(|f| f.t >= t && f.id == 0x201 && s16(&f.data) == 0x0002)
    });
    s.wait_speed(0.0, 5.0);
    s.wait("quick stop active", 5.0, |o| {
        o.status.as_ref().is_some_and(|st| {
            st.state
                .iter()
                .all(|&x| x == DriveStatusT::STATE_QUICK_STOP_ACTIVE)
        })
    });
    s.drive(Some(FWD));
    s.wait_speed(0.13, 10.0);
    assert_eq!(s.status().unwrap().fault, "");
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn lost_drive_heartbeat_faults_and_stops_the_others() {
    let s = Stack::driving();
    let t = Instant::now();
    s.inject("2 silent");
    s.wait("a heartbeat-lost fault on node 2", 5.0, |o| {
        o.status.as_ref().is_some_and(|st| {
            st.fault.contains("node 2 (FR): heartbeat lost")
                && st.state[1] == DriveStatusT::STATE_UNKNOWN
        })
    });
    for node in [1, 3, 4] {
        s.wait("quick stop of the others", 5.0, |o| {
            o.frames
                .iter()
                .any(|f| f.t >= t && f.id == 0x200 + node && s16(&f.data) == 0x0002)
        });
    }
    s.wait("the other wheels at rest", 5.0, |o| {
        o.state
            .as_ref()
            .is_some_and(|w| [0, 2, 3].iter().all(|&i| w.velocity[i].abs() < 0.001))
    });
    // Commands do not move anything while faulted.
    let t2 = Instant::now();
    thread::sleep(Duration::from_millis(500));
    assert!(s.rpdos(1, t2).iter().all(|&(c, v)| c == 0x0002 && v == 0));
    let st = s.status().unwrap();
    assert!(st.heartbeat_age[1] > 0.2, "{:?}", st.heartbeat_age);
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn emcy_fault_is_decoded_stops_all_and_resets_on_request() {
    let s = Stack::driving();
    s.inject("3 fault 0x2310");
    s.wait("the EMCY decoded", 5.0, |o| {
        o.status.as_ref().is_some_and(|st| {
            st.emcy_code[2] as u16 == 0x2310
                && st.fault.contains("node 3 (RL): EMCY 0x2310 (over current)")
                && st.state[2] == DriveStatusT::STATE_FAULT
        })
    });
    s.wait_speed(0.0, 5.0);
    // Reset wheel RL (bit 2) over LCM.
    s.fault_reset(0b0100);
    s.wait_running(START_S);
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn can_error_frames_are_reported_and_bus_off_recovers() {
    let s = Stack::driving();
    s.inject("0 error-passive");
    s.wait("error-passive reported", 5.0, |o| {
        o.status.as_ref().is_some_and(|st| {
            st.bus_state == DriveStatusT::BUS_ERROR_PASSIVE && st.error_frames >= 1
        })
    });
    s.wait("error-active again", 10.0, |o| {
        o.status
            .as_ref()
            .is_some_and(|st| st.bus_state == DriveStatusT::BUS_ERROR_ACTIVE)
    });
    s.inject("0 bus-off");
    s.wait("bus-off reported", 5.0, |o| {
        o.status
            .as_ref()
            .is_some_and(|st| st.bus_state == DriveStatusT::BUS_OFF)
    });
    // Silent during bus-off, the bridge lets the drives' heartbeat
    // consumers stop them; then it re-initialises and they run again.
    s.wait("drives stopped by their heartbeat consumer", 10.0, |o| {
        o.frames
            .iter()
            .filter(|f| f.id & 0x780 == 0x080 && f.id != 0x080 && s16(&f.data) == 0x8130)
            .count()
            >= 4
    });
    s.wait("error-active after the re-initialisation", 10.0, |o| {
        o.status
            .as_ref()
            .is_some_and(|st| st.bus_state == DriveStatusT::BUS_ERROR_ACTIVE)
    });
    s.wait_running(START_S);
    let st = s.status().unwrap();
    assert_eq!(st.bus_state, DriveStatusT::BUS_ERROR_ACTIVE);
    assert!(st.error_frames >= 2);
    // The bridge took nothing from the bus while it was off it (vcan still
    // delivers; a real controller would not): the drives' faults were
    // found, and reset, at the re-initialisation.
    let mut s = s;
    let (status, err) = s.stop_bridge(libc::SIGTERM);
    assert!(status.success());
    let dropped: u64 = err
        .split(" frames dropped while bus-off")
        .next()
        .and_then(|x| x.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(dropped > 0, "{err}");
    assert!(err.contains("communication faults only"), "{err}");
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn sigterm_zeroes_disables_and_stops_the_nodes() {
    let mut s = Stack::driving();
    let t = Instant::now();
    let (status, err) = s.stop_bridge(libc::SIGTERM);
    assert!(status.success(), "{status}");
    assert!(
        err.contains("LCM receive to last CAN frame written"),
        "{err}"
    );
    let f: Vec<Seen> = s.frames().into_iter().filter(|f| f.t >= t).collect();
    for node in 1..=4u16 {
        let zero = f
            .iter()
            .position(|x| x.id == 0x200 + node && s16(&x.data) == 0x000F && s32(&x.data[2..]) == 0);
        let off = f
            .iter()
            .position(|x| x.id == 0x200 + node && s16(&x.data) == 0x0000);
        let stop = f
            .iter()
            .position(|x| x.id == 0 && x.data[..2] == [0x02, node as u8]);
        let disarm = f.iter().position(|x| {
            x.id == 0x600 + node
                && x.data[0] == 0x23
                && s16(&x.data[1..]) == 0x1016
                && x.data[3] == 1
                && s32(&x.data[4..]) == 0
        });
        assert!(
            zero.is_some() && off.is_some() && disarm.is_some() && stop.is_some(),
            "node {node}: {zero:?} {off:?} {disarm:?} {stop:?}"
        );
        assert!(
            zero < off && off < disarm && disarm < stop,
            "node {node}: order"
        );
    }
    // One RPDO per drive per 20 ms cycle while ramping, not a flood:
    // stop_s = 1 s allows at most 50 cycles.
    let n = f.iter().filter(|x| x.id == 0x201).count();
    assert!(n <= 55, "{n} RPDOs to node 1 while stopping");
    s.drive(None);
    s.wait_speed(0.0, 2.0);
    // Disarmed, the drives stay fault-free while no bridge runs.
    thread::sleep(Duration::from_millis(600));
    let f: Vec<Seen> = s.frames().into_iter().filter(|f| f.t >= t).collect();
    assert_eq!(emcys(&f, 0x8130), 0, "heartbeat faults after a clean exit");
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn drives_stop_on_their_own_within_the_consumer_time_of_the_bridge_dying() {
    let mut s = Stack::driving();
    s.stop_bridge(libc::SIGKILL);
    thread::sleep(Duration::from_millis(800));
    let f = s.frames();
    let last_hb = f
        .iter()
        .rev()
        .find(|x| x.id == 0x77F)
        .expect("bridge heartbeats")
        .t;
    for node in 1..=4u16 {
        let e = f
            .iter()
            .find(|x| x.t > last_hb && x.id == 0x80 + node && s16(&x.data) == 0x8130)
            .unwrap_or_else(|| panic!("node {node}: no heartbeat EMCY after the bridge died"));
        let dt = e.t.duration_since(last_hb).as_secs_f64();
        eprintln!(
            "node {node}: EMCY 0x8130 {:.0} ms after the bridge's last heartbeat",
            dt * 1000.0
        );
        // The consumer time is 150 ms; the emulator's loop and the
        // observer add up to a few ms, and a slow guest more.
        assert!(
            (0.150..=0.150 + 0.050).contains(&dt),
            "node {node}: {dt} s, not the 150 ms consumer time (observation slack 50 ms)"
        );
    }
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn a_drive_that_does_not_answer_sdo_fails_startup_clearly() {
    let mut s = Stack::new(&["--inject", "0:2:sdo-mute"]);
    let out = wait_output(s.bridge());
    s.bridge = None;
    assert_eq!(out.0.code(), Some(3), "{}", out.1);
    assert!(
        out.1
            .contains("node 2 (FR): no SDO answer reading 0x1000:0"),
        "{}",
        out.1
    );
    // Nothing was ever enabled or given a speed.
    for f in s.frames().iter().filter(|f| f.id & 0x780 == 0x200) {
        assert!(
            s16(&f.data) & 0x000F != 0x000F && s32(&f.data[2..]) == 0,
            "{f:?}"
        );
    }
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn bad_config_and_bad_messages_never_move_the_rover() {
    let mut s = Stack::new(&[]);
    let bad = repo().join("target/can-artifacts/bad.toml");
    std::fs::write(&bad, "[wheels]\ndirection = [1, -1, 1, 2]\n").unwrap();
    let out = wait_output(s.start_bridge(&bad));
    s.bridge = None;
    assert_eq!(out.0.code(), Some(2));
    assert!(out.1.contains("wheels.direction"), "{}", out.1);
    assert!(
        s.frames()
            .iter()
            .all(|f| f.id & 0x780 == 0x700 && f.id != 0x77F),
        "a bad config made the bridge send frames"
    );

    s.bridge();
    s.wait_enabled(START_S);
    let lcm = Lcm::new(Some(&s.url)).unwrap();
    let ch = Channel::new("ROVER_WHEEL_CMD").unwrap();
    let t = Instant::now();
    // Garbage, a wrong fingerprint, a NaN.
    lcm.publish(&ch, &[1, 2, 3]).unwrap();
    let mut wrong = vec![0u8; 48];
    wrong[..8].copy_from_slice(&0x0123_4567_89AB_CDEFu64.to_be_bytes());
    lcm.publish(&ch, &wrong).unwrap();
    let nan = WheelCmdT {
        utime: 1,
        source_utime: 1,
        velocity: [f64::NAN, 0.1, 0.1, 0.1],
    };
    lcm.publish_message(&ch, &nan).unwrap();
    thread::sleep(Duration::from_millis(500));
    for node in 1..=4 {
        assert!(
            s.rpdos(node, t).iter().all(|&(_, v)| v == 0),
            "node {node} was commanded to move"
        );
    }
    let (status, err) = s.stop_bridge(libc::SIGTERM);
    assert!(status.success());
    assert!(
        err.contains("does not decode as truetrack.wheel_cmd_t"),
        "{err}"
    );
    assert!(err.contains("2 undecodable messages"), "{err}");
    assert!(err.contains("1 rejected"), "{err}");
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn a_flooded_bus_ends_safe_and_recovers_after_a_reset() {
    let mut s = Stack::driving();
    let rx0 = s.status().unwrap().rx_frames;
    s.inject("0 flood 1.0");
    thread::sleep(Duration::from_millis(2000));
    assert!(
        s.bridge.as_mut().unwrap().try_wait().unwrap().is_none(),
        "the bridge died in the flood"
    );
    let st = s.status().unwrap();
    assert!(st.rx_frames > rx0 + 1000, "{} -> {}", rx0, st.rx_frames);
    // Either the drives kept going or the bridge stopped them safely; a
    // reset brings everything back either way.
    if !st.fault.is_empty() {
        eprintln!("after the flood: {}", st.fault);
        s.fault_reset(0x0F);
        s.wait_enabled(START_S);
    }
    s.wait_speed(0.13, 10.0);
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn restart_after_sigterm_needs_no_person() {
    let mut s = Stack::driving();
    let (status, _) = s.stop_bridge(libc::SIGTERM);
    assert!(status.success());
    thread::sleep(Duration::from_millis(500));
    s.bridge();
    s.wait_running(START_S);
    let (status, err) = s.stop_bridge(libc::SIGTERM);
    assert!(status.success());
    assert!(!err.contains("resetting"), "{err}");
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn on_exit_quick_stop_holds_the_drives_until_the_next_start() {
    let mut s = Stack::new(&[]);
    s.start_bridge(&config_with(
        "quick-stop",
        &[("drive.on_exit", "\"quick-stop\"")],
    ));
    s.wait_enabled(START_S);
    s.drive(Some(FWD));
    s.wait_speed(0.13, 10.0);
    let t = Instant::now();
    let (status, err) = s.stop_bridge(libc::SIGTERM);
    assert!(status.success());
    assert!(err.contains("quick stop held"), "{err}");
    let f: Vec<Seen> = s.frames().into_iter().filter(|f| f.t >= t).collect();
    for node in 1..=4u16 {
        // The last controlword is quick stop, and the drive's last TPDO
        // before NMT Stop shows Quick Stop Active (holding torque).
        let last_cw = f
            .iter()
            .rev()
            .find(|x| x.id == 0x200 + node)
            .map(|x| s16(&x.data));
        assert_eq!(last_cw, Some(0x0002), "node {node}");
        let last_sw = f
            .iter()
            .rev()
            .find(|x| x.id == 0x180 + node && x.len == 8)
            .map(|x| s16(&x.data));
        assert_eq!(
            last_sw.map(|w| w & 0x6F),
            Some(0x07),
            "node {node}: {last_sw:?}"
        );
    }
    thread::sleep(Duration::from_millis(500));
    assert_eq!(emcys(&s.frames(), 0x8130), 0);
    s.bridge();
    s.wait_running(START_S);
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn restart_after_sigkill_resets_the_heartbeat_faults_itself() {
    let mut s = Stack::driving();
    s.stop_bridge(libc::SIGKILL);
    s.wait("every drive faulted on the bridge's silence", 5.0, |o| {
        emcys(&o.frames, 0x8130) >= 4
    });
    s.bridge();
    s.wait_running(START_S);
    let (status, err) = s.stop_bridge(libc::SIGTERM);
    assert!(status.success());
    for n in ["node 1 (FL)", "node 2 (FR)", "node 3 (RL)", "node 4 (RR)"] {
        assert!(
            err.contains(&format!(
                "{n} is in Fault: error register 0x11, errors 0x8130 (CAN heartbeat error (life guard))"
            )),
            "{n}: {err}"
        );
    }
    assert!(
        err.contains("4 automatic resets of communication faults"),
        "{err}"
    );
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn a_power_cycled_drive_is_configured_again() {
    let s = Stack::driving();
    let t = Instant::now();
    s.inject("3 reboot");
    s.wait_fault("node 3 (RL): boot-up message", 5.0);
    // The others were quick-stopped meanwhile.
    s.wait("quick stop of the others", 5.0, |o| {
        o.frames
            .iter()
            .any(|f| f.t >= t && f.id == 0x201 && s16(&f.data) == 0x0002)
    });
    s.wait_running(START_S);
    // Node 3 was configured again: its mapping and heartbeat re-written.
    let f: Vec<Seen> = s.frames().into_iter().filter(|f| f.t >= t).collect();
    let w = sdo_writes(&f, 3);
    assert!(w.contains(&(0x1600, 2, 0x60FF_0020)), "{w:?}");
    assert!(w.contains(&(0x1016, 1, 0x007F_0096)), "{w:?}");
    assert!(sdo_writes(&f, 1).iter().all(|x| x.0 != 0x1600));
    assert_eq!(s.status().unwrap().fault, "");
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn a_drive_that_lost_its_heartbeat_but_hears_is_stopped_then_recovered() {
    let s = Stack::driving();
    let t = Instant::now();
    s.inject("2 heartbeat-stop");
    s.wait_fault("node 2 (FR): heartbeat lost", 5.0);
    // Quick stop to node 2 itself, then NMT Stop, repeated.
    s.wait("quick stop and NMT stop for node 2", 5.0, |o| {
        let qs = o
            .frames
            .iter()
            .filter(|f| f.t >= t && f.id == 0x202 && s16(&f.data) == 0x0002)
            .count();
        let stops = o
            .frames
            .iter()
            .filter(|f| f.t >= t && f.id == 0 && f.data[..2] == [0x02, 0x02])
            .count();
        qs >= 3 && stops >= 2
    });
    // It came to rest before it was stopped: its last TPDO shows 0 rpm.
    let f: Vec<Seen> = s.frames().into_iter().filter(|f| f.t >= t).collect();
    let last = f
        .iter()
        .rev()
        .find(|x| x.id == 0x182 && x.len == 8)
        .expect("TPDO1 of node 2");
    assert_eq!(s32(&last.data[2..]), 0, "{last:?}");
    let first_qs = f
        .iter()
        .position(|x| x.id == 0x202 && s16(&x.data) == 0x0002)
        .unwrap();
    assert!(f[first_qs..]
        .iter()
        .filter(|x| x.id == 0x202)
        .all(|x| s32(&x.data[2..]) == 0));
    s.inject("2 heartbeat-start");
    s.wait_running(START_S);
}

/// Two drives lose their heartbeats and one of them comes back: the
/// recovery that configures it must not enable the rover while the other
/// is still unheard (it would be enabled blind and sent the planner's
/// speed). Only when both are back does the rover drive again.
#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn a_drive_still_unheard_holds_the_recovery_of_another() {
    let s = Stack::driving();
    s.inject("2 heartbeat-stop");
    s.wait_fault("node 2 (FR): heartbeat lost", 5.0);
    s.inject("1 heartbeat-stop");
    s.wait("node 1 unheard too", 5.0, |o| {
        o.status.as_ref().is_some_and(|st| {
            st.heartbeat_age[0] > 0.25 && st.state[0] == DriveStatusT::STATE_UNKNOWN
        })
    });
    let back = Instant::now();
    s.inject("1 heartbeat-start");
    // Node 1's return starts a recovery, which fails on node 2 ...
    s.wait_fault("node 2 (FR): heartbeat still lost", 10.0);
    // ... and is tried again over its backoff, while nothing is told to
    // move (the planner's commands keep coming).
    thread::sleep(Duration::from_secs(2));
    assert!(s.status().unwrap().fault.contains("node 2 (FR)"));
    for node in 1..=4 {
        let moving: Vec<_> = s
            .rpdos(node, back)
            .into_iter()
            .filter(|r| r.1 != 0)
            .collect();
        assert!(
            moving.is_empty(),
            "node {node} was sent {moving:?} while node 2 was unheard"
        );
    }
    s.inject("2 heartbeat-start");
    s.wait_running(START_S);
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn a_real_fault_at_start_holds_the_drives_until_a_reset() {
    let mut s = Stack::new(&["--inject", "0:3:fault:0x2310"]);
    s.bridge();
    s.wait("the fault reported", START_S, |o| {
        o.status.as_ref().is_some_and(|st| {
            st.fault.contains(
                "node 3 (RL) is in Fault: error register 0x03, errors 0x2310 (over current)",
            )
        })
    });
    s.drive(Some(FWD));
    thread::sleep(Duration::from_millis(500));
    assert!(
        s.bridge.as_mut().unwrap().try_wait().unwrap().is_none(),
        "the bridge exited instead of waiting for a reset"
    );
    for f in s.frames().iter().filter(|f| f.id & 0x780 == 0x200) {
        assert!(
            s16(&f.data) & 0x000F != 0x000F && s32(&f.data[2..]) == 0,
            "{f:?}"
        );
    }
    s.fault_reset(0b0100);
    s.wait_running(START_S);
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn reset_faults_on_the_command_line_clears_a_fault_at_start() {
    let mut s = Stack::new(&["--inject", "0:1:fault:0x4210"]);
    s.start_bridge_with(
        &repo().join("cpp-bridge/config/oryx2.toml"),
        &["--reset-faults"],
    );
    s.drive(Some(FWD));
    s.wait_running(START_S);
    let (status, err) = s.stop_bridge(libc::SIGTERM);
    assert!(status.success());
    assert!(
        err.contains("0x4210 (over temperature)") && err.contains("resetting as asked"),
        "{err}"
    );
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn units_and_limits_come_from_the_drive() {
    for (inject, expect) in [
        (
            "0:2:set:0x608C:0:0xA5",
            "node 2 (FR): velocity units are notation index 0x608B = 0 and dimension index 0x608C = 0xA5",
        ),
        (
            "0:1:set:0x60C5:0:15000",
            "node 1 (FL): drive.quickstop_deceleration_rpm_s = 20000 rpm/s (0x6085) is above the drive's max acceleration 0x60C5 = 15000 rpm/s",
        ),
        (
            "0:4:set:0x6410:4:3000",
            "node 4 (RR): drive.max_velocity_mps = 0.600 m/s is 3581 motor rpm (0x607F), above the drive's maximal motor speed 0x6410:04 = 3000 rpm",
        ),
    ] {
        let mut s = Stack::new(&["--inject", inject]);
        let out = wait_output(s.bridge());
        s.bridge = None;
        assert_eq!(out.0.code(), Some(3), "{}", out.1);
        assert!(out.1.contains(expect), "{}", out.1);
        for f in s.frames().iter().filter(|f| f.id & 0x780 == 0x200) {
            assert!(s32(&f.data[2..]) == 0, "{f:?}");
        }
    }
}

#[test]
#[ignore = "run by can_suite inside tools/canvm"]
fn without_sync_the_tpdos_are_change_driven_with_an_inhibit_time() {
    let mut s = Stack::new(&[]);
    s.start_bridge(&config_with("async", &[("bus.sync", "false")]));
    s.wait_enabled(START_S);
    let t = Instant::now();
    s.drive(Some(FWD));
    s.wait_speed(0.13, 10.0);
    thread::sleep(Duration::from_millis(1000));
    // Still reported enabled at constant speed, when nothing changes.
    s.wait_enabled(2.0);
    let f = s.frames();
    for node in 1..=4u16 {
        let w = sdo_writes(&f, node);
        assert!(
            w.contains(&(0x1800, 2, 255)) && w.contains(&(0x1800, 3, 100)),
            "{w:?}"
        );
        assert!(w
            .iter()
            .all(|x| !(0x1800..0x1A00).contains(&x.0) || x.1 != 5));
    }
    let after: Vec<&Seen> = f.iter().filter(|x| x.t >= t).collect();
    assert!(
        after.iter().all(|x| x.id != 0x080),
        "SYNC sent with sync = false"
    );
    // Position (TPDO2) changes all the time: one per inhibit time, 10 ms.
    let n = after.iter().filter(|x| x.id == 0x281).count() as f64;
    let span = t.elapsed().as_secs_f64();
    assert!(
        n / span <= 110.0 && n / span >= 20.0,
        "{n} TPDO2 in {span:.1} s"
    );
}
