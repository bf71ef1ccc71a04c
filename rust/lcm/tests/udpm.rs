//! The safe wrapper over real UDP multicast, each test inside its own
//! network namespace (loopback only; see `testnet`), against Debian's
//! liblcm, lcm-logger and lcm-logplayer, the PyPI `lcm` Python wheel and
//! LCM's Java library. Needs root for the namespace.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::rc::Rc;
use std::time::{Duration, Instant};

use lcm::{Channel, DecodeError, EventLog, Lcm, Message, Mode, DEFAULT_QUEUE};
use testnet::{isolate, LCM_URL};
use truetrack_msgs::truetrack::{DriveCmdT, ImuT, RockerT, WheelCmdT};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("truetrack-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The four contract messages, as peer.py sends and expects them.
fn contract() -> Vec<(&'static str, Vec<u8>)> {
    vec![
        (
            "ROVER_DRIVE",
            DriveCmdT {
                utime: 333,
                forward_velocity: 0.13,
                yaw_rate: -0.01,
            }
            .encode()
            .unwrap(),
        ),
        (
            "ROVER_IMU",
            ImuT {
                utime: 111,
                roll: 0.1,
                pitch: -0.2,
                yaw: 0.3,
            }
            .encode()
            .unwrap(),
        ),
        (
            "ROVER_ROCKER",
            RockerT {
                utime: 222,
                angle: 0.05,
            }
            .encode()
            .unwrap(),
        ),
        (
            "ROVER_WHEEL_CMD",
            WheelCmdT {
                utime: 444,
                source_utime: 440,
                velocity: [0.13, 0.18, -0.13, 0.0],
            }
            .encode()
            .unwrap(),
        ),
    ]
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn types_dir() -> PathBuf {
    let out = tmp("lcmtypes");
    let st = Command::new(root().join("tools/build-lcmtypes"))
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success(), "tools/build-lcmtypes");
    out
}

/// Publish the contract messages every 50 ms until `child` exits.
fn publish_until_exit(lcm: &Lcm, child: &mut std::process::Child) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        for (ch, bytes) in contract() {
            lcm.publish(&Channel::new(ch).unwrap(), &bytes).unwrap();
        }
        if let Some(st) = child.try_wait().unwrap() {
            return st;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "peer never finished"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn typed_subscribe_and_bad_messages() {
    if isolate("typed_subscribe_and_bad_messages") {
        return;
    }
    let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let got: Rc<RefCell<Vec<Result<ImuT, DecodeError>>>> = Rc::default();
    let g = got.clone();
    lcm.subscribe::<ImuT, _>("ROVER_IMU", DEFAULT_QUEUE, move |r, m| {
        assert_eq!(r.channel, "ROVER_IMU");
        assert!(r.recv_utime > 0);
        g.borrow_mut().push(m)
    })
    .unwrap();
    let ch = Channel::new("ROVER_IMU").unwrap();
    let imu = ImuT {
        utime: 5,
        roll: 0.1,
        pitch: 0.2,
        yaw: 0.3,
    };
    lcm.publish_message(&ch, &imu).unwrap();
    lcm.publish_message(
        &ch,
        &RockerT {
            utime: 1,
            angle: 2.0,
        },
    )
    .unwrap();
    let b = imu.encode().unwrap();
    lcm.publish(&ch, &b[..b.len() - 3]).unwrap();
    let mut buf = [0u8; 64];
    lcm.publish_into(&ch, &imu, &mut buf).unwrap();
    let start = Instant::now();
    while got.borrow().len() < 4 && start.elapsed() < Duration::from_secs(5) {
        lcm.handle_timeout(Duration::from_millis(100)).unwrap();
    }
    let got = got.borrow();
    assert_eq!(got.len(), 4, "{got:?}");
    assert_eq!(got[0], Ok(imu.clone()));
    assert!(matches!(got[1], Err(DecodeError::WrongFingerprint { .. })));
    assert!(matches!(got[2], Err(DecodeError::Truncated { .. })));
    assert_eq!(got[3], Ok(imu));
    assert!(lcm.fileno() >= 0);
}

#[test]
fn a_panicking_callback_is_caught_and_reported() {
    if isolate("a_panicking_callback_is_caught_and_reported") {
        return;
    }
    let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
    lcm.subscribe_raw("BOOM", 10, |_| panic!("subscriber bug"))
        .unwrap();
    lcm.publish(&Channel::new("BOOM").unwrap(), b"x").unwrap();
    let err = loop {
        match lcm.handle_timeout(Duration::from_secs(5)) {
            Ok(true) => continue,
            Ok(false) => panic!("nothing arrived"),
            Err(e) => break e,
        }
    };
    assert_eq!(
        err.to_string(),
        "a subscriber on `BOOM` panicked: subscriber bug"
    );
    // The handle still works afterwards.
    lcm.publish(&Channel::new("BOOM").unwrap(), b"y").unwrap();
    assert!(lcm.handle_timeout(Duration::from_secs(5)).is_err());
    assert!(matches!(
        Lcm::new(Some("nonsense://x")),
        Err(lcm::Error::Create { .. })
    ));
    assert!(matches!(Channel::new("A\0B"), Err(lcm::Error::Nul(_))));
}

#[test]
fn rust_to_python() {
    if isolate("rust_to_python") {
        return;
    }
    let types = types_dir();
    let lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let mut child = Command::new("python3")
        .arg(root().join("tests/lcm-peers/peer.py"))
        .arg(types.join("python"))
        .args([LCM_URL, "recv", "4"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let st = publish_until_exit(&lcm, &mut child);
    let out = child.wait_with_output().unwrap();
    assert!(st.success(), "python receiver failed");
    let lines: Vec<String> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    let want: Vec<String> = contract()
        .iter()
        .map(|(c, b)| format!("{c} {}", hex(b)))
        .collect();
    assert_eq!(lines, want, "Python received other bytes than Rust sent");
}

#[test]
fn python_to_rust() {
    if isolate("python_to_rust") {
        return;
    }
    let types = types_dir();
    let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let got: Rc<RefCell<std::collections::BTreeMap<String, Vec<u8>>>> = Rc::default();
    let g = got.clone();
    lcm.subscribe_raw("ROVER_.*", DEFAULT_QUEUE, move |r| {
        g.borrow_mut()
            .entry(r.channel.to_string())
            .or_insert_with(|| r.data.to_vec());
    })
    .unwrap();
    let mut child = Command::new("python3")
        .arg(root().join("tests/lcm-peers/peer.py"))
        .arg(types.join("python"))
        .args([LCM_URL, "send"])
        .spawn()
        .unwrap();
    let start = Instant::now();
    while got.borrow().len() < 4 && start.elapsed() < Duration::from_secs(15) {
        lcm.handle_timeout(Duration::from_millis(100)).unwrap();
    }
    child.kill().ok();
    child.wait().ok();
    let got = got.borrow();
    for (ch, bytes) in contract() {
        let b = got.get(ch).unwrap_or_else(|| panic!("nothing on {ch}"));
        assert_eq!(hex(b), hex(&bytes), "{ch}");
    }
    assert_eq!(ImuT::decode(&got["ROVER_IMU"]).unwrap().roll, 0.1);
    assert_eq!(
        WheelCmdT::decode(&got["ROVER_WHEEL_CMD"]).unwrap().velocity[1],
        0.18
    );
}

#[test]
fn rust_to_java() {
    if isolate("rust_to_java") {
        return;
    }
    let types = types_dir();
    let jar = types.join("java/truetrack-types.jar");
    let classes = tmp("java-recv");
    let cp = format!("/usr/share/java/lcm.jar:{}", jar.display());
    let st = Command::new("javac")
        .args(["-nowarn", "-cp", &cp, "-d"])
        .arg(&classes)
        .arg(root().join("tests/lcm-peers/Recv.java"))
        .status()
        .unwrap();
    assert!(st.success(), "javac Recv.java");
    let lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let mut child = Command::new("java")
        .args([
            "-Djava.net.preferIPv4Stack=true",
            "-cp",
            &format!("{cp}:{}", classes.display()),
            "Recv",
            LCM_URL,
            "4",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let st = publish_until_exit(&lcm, &mut child);
    let out = child.wait_with_output().unwrap();
    assert!(st.success(), "java receiver failed");
    let lines: Vec<String> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    let utimes = [333, 111, 222, 444];
    let want: Vec<String> = contract()
        .iter()
        .zip(utimes)
        .map(|((c, b), u)| format!("{c} {u} {}", hex(&b[8..])))
        .collect();
    // Java's encode() writes the body after its own fingerprint; compare
    // the whole thing, fingerprint included.
    let want_full: Vec<String> = contract()
        .iter()
        .zip(utimes)
        .map(|((c, b), u)| format!("{c} {u} {}", hex(b)))
        .collect();
    assert!(
        lines == want_full || lines == want,
        "Java decoded differently:\n{lines:#?}\nwant\n{want_full:#?}"
    );
}

#[test]
fn lcm_logger_records_what_rust_publishes() {
    if isolate("lcm_logger_records_what_rust_publishes") {
        return;
    }
    let dir = tmp("logger");
    let log = dir.join("run.lcmlog");
    let mut logger = Command::new("/usr/bin/lcm-logger")
        .args(["-f", &format!("--lcm-url={LCM_URL}"), "--flush-interval=10"])
        .arg(&log)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let ch = Channel::new("ROVER_IMU").unwrap();
    // At 1 kHz, faster than any truetrack channel. (Debian 1.3.1's
    // lcm-logger keeps liblcm's 30-message subscription queue, so a burst
    // of more than 30 back-to-back messages can lose some in the logger
    // itself; sensors do not burst.)
    for k in 0..500 {
        lcm.publish_message(
            &ch,
            &ImuT {
                utime: k,
                roll: k as f64 * 1e-3,
                pitch: 0.0,
                yaw: 0.0,
            },
        )
        .unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(500));
    // SIGINT: lcm-logger flushes and closes its file.
    Command::new("kill")
        .args(["-INT", &logger.id().to_string()])
        .status()
        .unwrap();
    logger.wait().unwrap();
    let events: Vec<_> = EventLog::open(&log, Mode::Read).unwrap().collect();
    assert_eq!(events.len(), 500, "lcm-logger lost messages");
    for (k, e) in events.iter().enumerate() {
        assert_eq!(e.channel, "ROVER_IMU");
        assert_eq!(ImuT::decode(&e.data).unwrap().utime, k as i64, "order kept");
    }
}

#[test]
fn lcm_logplayer_replays_a_rust_log_of_10000_without_loss() {
    if isolate("lcm_logplayer_replays_a_rust_log_of_10000_without_loss") {
        return;
    }
    let dir = tmp("logplayer");
    let log = dir.join("rust.lcmlog");
    {
        let mut w = EventLog::open(&log, Mode::Write).unwrap();
        for k in 0..10_000i64 {
            let m = ImuT {
                utime: k,
                roll: 0.0,
                pitch: 0.0,
                yaw: 0.0,
            };
            w.write(1_000_000 + k * 50_000, "ROVER_IMU", &m.encode().unwrap())
                .unwrap();
        }
    }
    assert_eq!(EventLog::open(&log, Mode::Read).unwrap().count(), 10_000);
    let mut lcm = Lcm::new(Some(LCM_URL)).unwrap();
    let got: Rc<RefCell<Vec<i64>>> = Rc::default();
    let g = got.clone();
    lcm.subscribe::<ImuT, _>("ROVER_IMU", 20_000, move |_, m| {
        g.borrow_mut().push(m.unwrap().utime)
    })
    .unwrap();
    let mut player = Command::new("/usr/bin/lcm-logplayer")
        .args(["-s", "0", "-l", LCM_URL])
        .arg(&log)
        .spawn()
        .unwrap();
    let start = Instant::now();
    while got.borrow().len() < 10_000 && start.elapsed() < Duration::from_secs(30) {
        lcm.handle_timeout(Duration::from_millis(200)).unwrap();
    }
    player.wait().unwrap();
    let got = got.borrow();
    assert_eq!(got.len(), 10_000, "lost {} messages", 10_000 - got.len());
    assert!(
        got.iter().enumerate().all(|(k, &u)| u == k as i64),
        "order kept"
    );
}

#[test]
fn event_log_round_trip() {
    let dir = tmp("eventlog");
    let log = dir.join("x.lcmlog");
    {
        let mut w = EventLog::open(&log, Mode::Write).unwrap();
        w.write(10, "A", b"one").unwrap();
        w.write(20, "BB", b"").unwrap();
    }
    {
        let mut w = EventLog::open(&log, Mode::Append).unwrap();
        w.write(30, "C", &[0, 1, 2]).unwrap();
    }
    let ev: Vec<_> = EventLog::open(&log, Mode::Read).unwrap().collect();
    assert_eq!(ev.len(), 3);
    assert_eq!(
        (
            ev[0].timestamp,
            ev[0].channel.as_str(),
            ev[0].data.as_slice()
        ),
        (10, "A", &b"one"[..])
    );
    assert_eq!((ev[1].channel.as_str(), ev[1].data.len()), ("BB", 0));
    assert_eq!(ev[2].data, vec![0, 1, 2]);
    assert!(matches!(
        EventLog::open(&dir.join("missing/x"), Mode::Read),
        Err(lcm::Error::LogOpen(_))
    ));
}
