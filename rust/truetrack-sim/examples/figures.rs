//! The home simulator's side of the README's figure table: the paper's
//! trapezoid under each realism preset, and with the simulated rover on
//! its true 0.76 m wheel track (the controller assumes the pivots' 0.861 m),
//! for off, the paper's method, truetrack (feedforward only, and with
//! heading hold on) and an oracle that commands the
//! true path length under each wheel at the control rate. Mean |end yaw|
//! (± one standard error) and mean max |yaw| over the evaluation seeds:
//! `cargo run --release -p truetrack-sim --example figures [-- SEEDS]`.

use truetrack_core::geometry::Geometry;
use truetrack_sim::scenario::FIELD;
use truetrack_sim::seeds::{evaluation, Spread};
use truetrack_sim::{run, ControllerChoice, RunOptions, Scenario, Sim};

/// (|end yaw|, max |yaw|), degrees, of the oracle at the control rate.
fn oracle(sc: &Scenario, seed: u64) -> (f64, f64) {
    let mut sim = Sim::new(sc, Geometry::ORYX2, seed).unwrap();
    let base = [sc.forward_mps; 4];
    let dt = 1.0 / f64::from(sc.control_hz);
    for _ in 0..(sc.duration_s / dt).round() as u64 {
        let c = sim.oracle_command(base, dt);
        sim.command(c);
        sim.advance(dt);
    }
    let m = sim.metrics();
    (m.end_yaw_deg.abs(), m.max_abs_yaw_deg)
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .map_or(200, |s| s.parse().expect("a seed count"));
    let mut cases: Vec<(String, Scenario, bool)> = Vec::new();
    for name in [
        "paper-trapezoid",
        "paper-trapezoid-realistic",
        "paper-trapezoid-field",
    ] {
        let sc = Scenario::builtin(name).unwrap();
        let noisy = name != "paper-trapezoid";
        let mut track = sc.clone();
        track.truth.wheel_track_m = Some(0.76);
        cases.push((name.to_string(), sc, noisy));
        cases.push((format!("{name}, 0.76 m track"), track, noisy));
    }
    let mut slippery = Scenario::builtin("paper-trapezoid-field").unwrap();
    slippery.realism = truetrack_sim::Realism {
        friction: 0.8,
        ..FIELD
    };
    cases.push(("paper-trapezoid-field, friction 0.8".into(), slippery, true));
    // Noise the controller is not told (it measures it), and the gyro.
    for noise in [0.3, 0.5] {
        let mut sc = Scenario::builtin("paper-trapezoid-realistic").unwrap();
        sc.realism.imu_noise_deg = noise;
        cases.push((
            format!("paper-trapezoid-realistic, {noise}° noise"),
            sc,
            true,
        ));
    }
    let gyro = Scenario::builtin("paper-trapezoid-gyro").unwrap();
    let mut track = gyro.clone();
    track.truth.wheel_track_m = Some(0.76);
    cases.push(("paper-trapezoid-gyro".into(), gyro, true));
    cases.push(("paper-trapezoid-gyro, 0.76 m track".into(), track, true));
    println!(
        "mean |end yaw| ± standard error (mean max |yaw|), degrees; noisy rows over {n} evaluation seeds"
    );
    println!(
        "{:<42} {:>24} {:>24} {:>24} {:>24} {:>24}",
        "scenario", "off", "paper", "truetrack", "truetrack + hold", "oracle"
    );
    for (name, sc, noisy) in cases {
        let seeds = if noisy { evaluation(n) } else { evaluation(1) };
        print!("{name:<42}");
        for c in ["off", "paper", "truetrack", "hold", "oracle"] {
            let (ends, maxes): (Vec<f64>, Vec<f64>) = seeds
                .clone()
                .map(|seed| {
                    if c == "oracle" {
                        return oracle(&sc, seed);
                    }
                    let o = RunOptions {
                        seed,
                        ..Default::default()
                    };
                    let choice = if c == "hold" {
                        let mut cfg = truetrack_core::ControllerConfig::truetrack();
                        cfg.heading.enabled = true;
                        ControllerChoice::Custom("truetrack-hold", cfg)
                    } else {
                        ControllerChoice::from_name(c).unwrap()
                    };
                    let m = run(&sc, choice, o).unwrap().metrics;
                    (m.end_yaw_deg.abs(), m.max_abs_yaw_deg)
                })
                .unzip();
            let (e, m) = (Spread::of(&ends), Spread::of(&maxes));
            print!(
                " {:>7.3} ±{:<5.3} ({:>6.3})",
                e.mean,
                e.standard_error(),
                m.mean
            );
        }
        println!();
    }
}
