//! The step gives the commands recorded from the demo's scenarios (closed
//! loop, in the home simulator) to 1e-12 m/s. The recordings
//! (`cargo run --release -p truetrack-sim --example record_outputs`) were
//! made when the controller learned to measure its attitude noise and to
//! use a gyro, and the step has been restructured for speed against them
//! since; those whose commands the ground set followed over time changed
//! (on by default from then on: the noisy trapezoids, rough ground and
//! the step) were made again then. Any change in float order stays far
//! below 1e-12, any change in behaviour does not.

use std::path::{Path, PathBuf};

use truetrack_core::{Controller, ControllerConfig, EstimatorKind, Sample};

/// Largest difference allowed, m/s.
const TOLERANCE: f64 = 1e-12;
/// f64 values after the utime in each record.
const VALUES: usize = 16;
const RECORD: usize = 8 + 8 * VALUES;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden/controller")
}

fn config(label: &str) -> ControllerConfig {
    if label == "paper" {
        return ControllerConfig::paper();
    }
    let mut c = ControllerConfig::truetrack();
    if let Some(name) = label.strip_prefix("truetrack-") {
        c.estimator.kind = EstimatorKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .unwrap_or_else(|| panic!("unknown estimator `{name}`"));
    } else {
        assert_eq!(label, "truetrack", "unknown controller `{label}`");
    }
    c
}

fn field<'a>(header: &'a str, key: &str) -> &'a str {
    header
        .split(' ')
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
        .unwrap_or_else(|| panic!("no `{key}` in `{header}`"))
}

/// Largest |difference| over the run, m/s, and the step count.
fn replay(path: &Path) -> (f64, usize) {
    let bytes = std::fs::read(path).unwrap();
    let nl = bytes.iter().position(|&b| b == b'\n').expect("header");
    let header = std::str::from_utf8(&bytes[..nl]).unwrap();
    assert!(header.starts_with("truetrack controller outputs v2 "));
    let rows: usize = field(header, "rows").parse().unwrap();
    let body = &bytes[nl + 1..];
    assert_eq!(body.len(), rows * RECORD, "{}: truncated", path.display());
    let mut c = Controller::new(config(field(header, "controller"))).unwrap();
    let mut worst = 0.0f64;
    for (k, r) in body.chunks_exact(RECORD).enumerate() {
        let utime = i64::from_le_bytes(r[..8].try_into().unwrap());
        let v: [f64; VALUES] = std::array::from_fn(|i| {
            f64::from_le_bytes(r[8 + 8 * i..16 + 8 * i].try_into().unwrap())
        });
        let measured = [v[5], v[6], v[7], v[8]];
        if measured.iter().all(|m| m.is_finite()) {
            c.set_measured_wheel_speeds(measured);
        }
        let rates = [v[9], v[10], v[11]];
        if rates.iter().all(|r| r.is_finite()) {
            c.set_body_rates(rates);
        }
        let s = Sample {
            utime,
            roll: v[0],
            pitch: v[1],
            rocker: v[2],
            forward: v[3],
            yaw_rate: v[4],
            yaw: None,
        };
        let out = c
            .step(&s)
            .unwrap_or_else(|e| panic!("{} step {k}: {e}", path.display()));
        for w in 0..4 {
            let d = (out.wheel_velocity[w] - v[12 + w]).abs();
            assert!(
                d <= TOLERANCE,
                "{} step {k} wheel {w}: {} against the recorded {} ({d:e} m/s)",
                path.display(),
                out.wheel_velocity[w],
                v[12 + w]
            );
            worst = worst.max(d);
        }
    }
    (worst, rows)
}

#[test]
fn the_demo_scenarios_give_the_recorded_commands() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    files.sort();
    // 9 scenarios × 2 profiles, 4 estimators, one 200 Hz run.
    assert_eq!(files.len(), 23, "recordings missing: {files:?}");
    let mut steps = 0;
    let mut worst = 0.0f64;
    for f in &files {
        let (d, n) = replay(f);
        println!(
            "{}: {n} steps, largest difference {d:e} m/s",
            f.file_name().unwrap().to_string_lossy()
        );
        steps += n;
        worst = worst.max(d);
    }
    println!("all: {steps} steps, largest difference {worst:e} m/s");
    assert!(steps > 8000);
}
