//! The fixed `truetrack sim` interface, as other tools call it.

use std::process::Command;

fn truetrack(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_truetrack"))
        .args(args)
        .output()
        .expect("runs")
}

#[test]
fn sim_json_has_the_fixed_fields() {
    let out = truetrack(&[
        "sim",
        "--scenario",
        "paper-trapezoid",
        "--controller",
        "off",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for key in [
        "scenario",
        "controller",
        "seed",
        "end_yaw_deg",
        "max_abs_yaw_deg",
        "lateral_offset_m",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["scenario"], "paper-trapezoid");
    assert_eq!(v["controller"], "off");
    let yaw = v["end_yaw_deg"].as_f64().unwrap().abs();
    assert!((7.0..=9.0).contains(&yaw), "uncompensated end yaw {yaw}");
}

#[test]
fn sim_writes_csv_and_plots() {
    let dir = std::env::temp_dir().join(format!("truetrack-cli-{}", std::process::id()));
    let csv = dir.join("trace.csv");
    std::fs::create_dir_all(&dir).unwrap();
    let out = truetrack(&[
        "sim",
        "--scenario",
        "step",
        "--controller",
        "truetrack",
        "--seed",
        "3",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("t_s,x_m,y_m,yaw_err_deg"));
    assert_eq!(lines.count(), 200, "10 s at 20 Hz");
    for f in [
        "step-truetrack-heights.png",
        "step-truetrack-velocities.png",
        "step-yaw.png",
    ] {
        let bytes = std::fs::read(dir.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
        assert!(bytes.len() > 10_000, "{f} has a real picture");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_arguments_fail_clearly() {
    let out = truetrack(&["sim", "--scenario", "nowhere"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown scenario `nowhere`"), "{err}");
    let out = truetrack(&["sim", "--scenario", "pit", "--controller", "magic"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown controller `magic`"));
}
