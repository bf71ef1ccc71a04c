//! lcmgen against lcm-gen itself: fingerprints and encoded bytes of the
//! same values must equal lcm-gen's C and Python output, for every
//! truetrack type and for a test schema with nested and variable-length
//! members. Needs `lcm-gen`, a C compiler and python3 (tools/setup
//! installs them).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use lcm_codec::Message;
use truetrack_msgs::testschema::tttest::{InnerT, OuterT};
use truetrack_msgs::truetrack::*;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// type name -> (fingerprint, bytes as hex)
fn parse(text: &str) -> BTreeMap<String, (u64, String)> {
    text.lines()
        .map(|l| {
            let mut f = l.split_whitespace();
            let name = f.next().unwrap().to_string();
            let fp = u64::from_str_radix(f.next().unwrap(), 16).unwrap();
            (name, (fp, f.next().unwrap().to_string()))
        })
        .collect()
}

fn rust_side() -> BTreeMap<String, (u64, String)> {
    fn emit<M: Message>(out: &mut BTreeMap<String, (u64, String)>, m: &M) {
        let hex: String = m
            .encode()
            .unwrap()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        out.insert(M::TYPE_NAME.to_string(), (M::FINGERPRINT, hex));
    }
    let mut out = BTreeMap::new();
    emit(
        &mut out,
        &ImuT {
            utime: 1700000000123456,
            roll: 0.1,
            pitch: -0.25,
            yaw: 3.0,
        },
    );
    emit(
        &mut out,
        &RockerT {
            utime: -5,
            angle: 0.0625,
        },
    );
    emit(
        &mut out,
        &DriveCmdT {
            utime: 42,
            forward_velocity: 0.13,
            yaw_rate: -0.05,
        },
    );
    emit(
        &mut out,
        &WheelCmdT {
            utime: 7,
            source_utime: 6,
            velocity: [0.13, 0.1838, -0.5, 1e-9],
        },
    );
    emit(
        &mut out,
        &WheelStateT {
            utime: 9,
            velocity: [1.0, 2.0, 3.0, 4.0],
            current: [0.5, -0.5, 1.25, 0.0],
            position: [-100000, 0, 7, 2147483647],
            statusword: [0x0637, 0x0027, -1, 8],
        },
    );
    emit(
        &mut out,
        &DriveStatusT {
            utime: 11,
            node_id: [1, 2, 3, 4],
            state: [5, 5, 8, 2],
            emcy_code: [0, 0, 0x3210, -32768],
            error_register: [0, 1, 2, -128],
            heartbeat_age: [0.01, 0.02, -1.0, 1.5],
            bus_state: 1,
            tx_frames: 123456789,
            rx_frames: 987654321,
            error_frames: 3,
            fault: "FR: overcurrent (0x2310)".into(),
        },
    );
    emit(
        &mut out,
        &FfStatusT {
            utime: 13,
            kinematic_height: [-0.05, -0.04, -0.05, -0.06],
            pseudo_height: [0.0, 0.01, 0.0, -0.01],
            vertical_velocity: [0.0, 0.13, 0.0, 0.0],
            wheel_velocity: [0.13, 0.1838, 0.13, 0.13],
            reference_wheel: 2,
            estimator: 3,
            flags: 0x88,
            compute_time_us: 0.25,
            rejected_inputs: 17,
            angle_noise_deg: 0.3,
            rate_noise_dps: 0.05,
            window_s: 0.35,
            odometry_m: [12.5, -0.25],
        },
    );
    emit(
        &mut out,
        &GyroT {
            utime: 19,
            rate_x: 0.01,
            rate_y: -0.125,
            rate_z: 2.5,
        },
    );
    emit(
        &mut out,
        &FaultResetT {
            utime: 15,
            wheel_mask: 15,
        },
    );
    emit(
        &mut out,
        &ArmEstimateT {
            utime: 21,
            side: 1,
            relief_m: 0.08,
            crossing_arm_m: 0.3197,
            crossing_arm_se_m: 0.0003,
            crossings: 2,
            arm_m: 0.3201,
            arm_se_m: 0.0002,
            configured_arm_m: 0.33,
            suggested: true,
        },
    );
    emit(&mut out, &outer());
    out
}

fn outer() -> OuterT {
    let inner = |a, name: &str, v| InnerT {
        a,
        name: name.into(),
        v,
    };
    OuterT {
        utime: 99,
        n: 2,
        items: vec![
            inner(-2, "first", [1.5, -2.5]),
            inner(300, "", [0.0, 1e300]),
        ],
        m: 2,
        grid: [vec![1, -1], vec![2, -2], vec![3, -3]],
        flags: [true, false],
        raw: vec![0xde, 0xad],
        tags: ["alpha".into(), "beta".into()],
        f: -0.75,
        single: inner(5, "one", [0.25, 0.5]),
        big: (0..40).map(|i| (i * 1000 - 20000) as i16).collect(),
    }
}

fn generate(lang: &str, dir: &Path) {
    for src in ["lcmtypes", "tests/lcmtypes"] {
        let files: Vec<PathBuf> = std::fs::read_dir(root().join(src))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
            .collect();
        // Debian's lcm-gen, not the one the PyPI lcm wheel puts on PATH.
        let mut cmd = Command::new("/usr/bin/lcm-gen");
        match lang {
            "c" => cmd
                .args(["-c", "--c-cpath"])
                .arg(dir)
                .arg("--c-hpath")
                .arg(dir),
            _ => cmd.args(["-p", "--ppath"]).arg(dir),
        };
        run(cmd.args(&files));
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("truetrack-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn fingerprints_and_bytes_equal_lcm_gen_c() {
    let dir = tmp("lcmgen-c");
    generate("c", &dir);
    let mut sources: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "c"))
        .collect();
    sources.push(root().join("tests/lcmgen-compat/encode.c"));
    let exe = dir.join("encode");
    run(Command::new("cc")
        .arg("-O1")
        .arg("-I")
        .arg(&dir)
        .args(&sources)
        .arg("-o")
        .arg(&exe)
        .arg("-llcm"));
    let c = parse(&run(&mut Command::new(&exe)));
    let rust = rust_side();
    assert_eq!(c.len(), 11);
    for (name, want) in &c {
        assert_eq!(
            rust.get(name),
            Some(want),
            "{name}: Rust differs from lcm-gen C"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn fingerprints_and_bytes_equal_lcm_gen_python() {
    let dir = tmp("lcmgen-py");
    generate("python", &dir);
    let py = parse(&run(Command::new("python3")
        .arg(root().join("tests/lcmgen-compat/encode.py"))
        .arg(&dir)));
    let rust = rust_side();
    assert_eq!(py.len(), 11);
    for (name, want) in &py {
        assert_eq!(
            rust.get(name),
            Some(want),
            "{name}: Rust differs from lcm-gen Python"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn round_trips_and_any_message() {
    let o = outer();
    let b = o.encode().unwrap();
    assert_eq!(b.len(), o.encoded_size());
    assert_eq!(OuterT::decode(&b).unwrap(), o);
    let any = truetrack_msgs::testschema::AnyMessage::decode(&b)
        .unwrap()
        .unwrap();
    assert_eq!(any.type_name(), "tttest.outer_t");
    let imu = ImuT {
        utime: 3,
        roll: 0.5,
        pitch: 0.25,
        yaw: -1.0,
    };
    let any = truetrack_msgs::AnyMessage::decode(&imu.encode().unwrap())
        .unwrap()
        .unwrap();
    assert_eq!(any, truetrack_msgs::AnyMessage::TruetrackImuT(imu));
    assert_eq!(
        serde_json::to_string(&any).unwrap(),
        r#"{"utime":3,"roll":0.5,"pitch":0.25,"yaw":-1.0}"#
    );
    assert!(truetrack_msgs::AnyMessage::decode(&[0u8; 16])
        .unwrap()
        .is_none());
    assert_eq!(truetrack_msgs::AnyMessage::TYPES.len(), 10);
}

#[test]
fn encode_checks_array_lengths() {
    let mut o = outer();
    o.n = 3;
    assert!(matches!(
        o.encode(),
        Err(lcm_codec::EncodeError::LengthMismatch {
            member: "items",
            expected: 3,
            actual: 2
        })
    ));
    let mut o = outer();
    o.big.pop();
    assert!(matches!(
        o.encode(),
        Err(lcm_codec::EncodeError::LengthMismatch { member: "big", .. })
    ));
    let imu = ImuT::default();
    let mut small = [0u8; 10];
    assert!(matches!(
        imu.encode_into(&mut small),
        Err(lcm_codec::EncodeError::BufferTooSmall { .. })
    ));
}

#[test]
fn flag_constants_match_the_core() {
    use truetrack_core::flags;
    // Every flag the core raises, in its order, has its constant.
    let wire = [
        FfStatusT::FLAG_STALE_IMU,
        FfStatusT::FLAG_STALE_ROCKER,
        FfStatusT::FLAG_INPUT_REJECTED,
        FfStatusT::FLAG_LIMITED,
        FfStatusT::FLAG_COMMAND_TIMEOUT,
        FfStatusT::FLAG_SLOPE_CLAMPED,
        FfStatusT::FLAG_FIRST_STEP,
        FfStatusT::FLAG_PREVIEW,
        FfStatusT::FLAG_UNCOMPENSATED,
        FfStatusT::FLAG_STOPPED,
        FfStatusT::FLAG_GUARDED,
        FfStatusT::FLAG_WATCHDOG,
        FfStatusT::FLAG_GYRO,
        FfStatusT::FLAG_HEADING,
        FfStatusT::FLAG_GROUND_SET_FOLLOWED,
    ];
    let core: Vec<u32> = flags::NAMES.iter().map(|&(f, _)| f).collect();
    let wire: Vec<u32> = wire.iter().map(|&f| f as u32).collect();
    assert_eq!(wire, core);
    assert_eq!(FfStatusT::FLAG_HEADING as u32, flags::HEADING);
    assert_eq!(
        FfStatusT::FLAG_GROUND_SET_FOLLOWED as u32,
        flags::GROUND_SET_FOLLOWED
    );
    for k in truetrack_core::EstimatorKind::ALL {
        let code = match k {
            truetrack_core::EstimatorKind::Paper => FfStatusT::ESTIMATOR_PAPER,
            truetrack_core::EstimatorKind::Lowest => FfStatusT::ESTIMATOR_LOWEST,
            truetrack_core::EstimatorKind::Hysteresis => FfStatusT::ESTIMATOR_HYSTERESIS,
            truetrack_core::EstimatorKind::Consensus => FfStatusT::ESTIMATOR_CONSENSUS,
        };
        assert_eq!(k.code() as i8, code);
    }
    assert_eq!(OuterT::K, 7);
    assert_eq!(OuterT::L, -3);
    assert_eq!(OuterT::SCALE, 1.5e-3);
}

#[test]
fn cpp_headers_from_tools_encode_the_same_bytes() {
    let out = tmp("lcmtypes-cpp");
    run(Command::new(root().join("tools/build-lcmtypes")).arg(&out));
    let exe = out.join("encode-cpp");
    run(Command::new("g++")
        .args(["-std=c++11", "-Wall", "-Werror", "-I"])
        .arg(out.join("cpp"))
        .arg(root().join("tests/lcmgen-compat/encode.cpp"))
        .arg("-o")
        .arg(&exe));
    let text = run(&mut Command::new(&exe));
    let rust = rust_side();
    let mut n = 0;
    for l in text.lines() {
        let (name, hex) = l.split_once(' ').unwrap();
        assert_eq!(rust[name].1, hex, "{name}: Rust differs from lcm-gen C++");
        n += 1;
    }
    assert_eq!(n, 5);
    // The same run built the Python module and the Java jar.
    assert!(out.join("python/truetrack/imu_t.py").exists());
    assert!(
        out.join("java/truetrack-types.jar")
            .metadata()
            .unwrap()
            .len()
            > 1000
    );
    std::fs::remove_dir_all(&out).ok();
}
