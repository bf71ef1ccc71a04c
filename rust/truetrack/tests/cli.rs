//! The fixed `truetrack sim` interface, as other tools call it.

use std::process::Command;

fn truetrack(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_truetrack"))
        .args(args)
        .output()
        .expect("runs")
}

/// Run `truetrack ARGS`, which must succeed and print one JSON object.
fn json(args: &[&str]) -> serde_json::Value {
    let out = truetrack(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn sim_json_has_the_fixed_fields() {
    let v = json(&[
        "sim",
        "--scenario",
        "paper-trapezoid",
        "--controller",
        "off",
        "--json",
    ]);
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

fn end_yaw(args: &[&str]) -> f64 {
    json(args)["end_yaw_deg"].as_f64().unwrap()
}

#[test]
fn sim_runs_a_daemon_config() {
    let repo = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    let cfg = format!("{repo}/config/paper.toml");
    let with_config = end_yaw(&[
        "sim",
        "--scenario",
        "paper-trapezoid",
        "--config",
        &cfg,
        "--json",
    ]);
    let paper = end_yaw(&[
        "sim",
        "--scenario",
        "paper-trapezoid",
        "--controller",
        "paper",
        "--json",
    ]);
    assert_eq!(with_config.to_bits(), paper.to_bits());
    // A config's [controller] override changes what is simulated.
    let dir = std::env::temp_dir().join(format!("truetrack-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let own = dir.join("slow-limit.toml");
    std::fs::write(
        &own,
        "profile = \"truetrack\"\n[controller.compensation]\nmax_accel_mps2 = 0.2\n",
    )
    .unwrap();
    let limited = end_yaw(&[
        "sim",
        "--scenario",
        "paper-trapezoid",
        "--config",
        own.to_str().unwrap(),
        "--json",
    ]);
    let default = end_yaw(&["sim", "--scenario", "paper-trapezoid", "--json"]);
    assert_ne!(limited.to_bits(), default.to_bits());
}

#[test]
fn a_scenario_truth_is_a_rover_other_than_the_controller_assumes() {
    let dir = std::env::temp_dir().join(format!("truetrack-truth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = |truth: &str| {
        let p = dir.join(format!("s{}.toml", truth.len()));
        std::fs::write(
            &p,
            format!(
                "name = \"t\"\nduration_s = 14.0\n[terrain]\nkind = \"trapezoid\"\nside = \"right\"\n\
                 start_m = 0.5\nheight_m = 0.18\nramp_deg = 45.0\ntop_m = 0.33\n{truth}"
            ),
        )
        .unwrap();
        p
    };
    let same = scenario("");
    let args = |p: &std::path::Path| {
        vec![
            "sim".to_string(),
            "--scenario".into(),
            p.to_str().unwrap().into(),
            "--controller".into(),
            "off".into(),
            "--json".into(),
        ]
    };
    let run = |p: &std::path::Path| {
        let a = args(p);
        end_yaw(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    // No [truth]: the built-in scenario's figure.
    let builtin = end_yaw(&[
        "sim",
        "--scenario",
        "paper-trapezoid",
        "--controller",
        "off",
        "--json",
    ]);
    assert_eq!(run(&same).to_bits(), builtin.to_bits());
    // The wheels on their true 0.76 m track: another rover, another yaw.
    let track = scenario("[truth]\nwheel_track_m = 0.76\n");
    assert!(
        (run(&track) - builtin).abs() > 0.05,
        "{} vs {builtin}",
        run(&track)
    );
    // A truth that is no rover is refused with its key.
    let bad = scenario("[truth]\narm_m = -0.3\n");
    let a = args(&bad);
    let out = truetrack(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("truth.arm_m"));
}

/// `truetrack config --keys | grep -q KEY` (the README's check): a reader
/// that stops at its match closes the pipe while the keys are still being
/// written, and the command must end quietly and successfully.
#[test]
fn config_keys_into_a_closed_pipe_ends_quietly() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_truetrack"))
        .args(["config", "--keys"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("runs");
    // Closed before anything is read: every write meets a closed pipe.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
