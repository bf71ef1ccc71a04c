//! The truetrack profile with and without the anchored preview, per
//! estimator, on the demo's figures:
//! `cargo run --release -p truetrack-sim --example anchor`. A tuning study:
//! it runs on the tuning seeds.

use truetrack_core::{ControllerConfig, EstimatorKind};
use truetrack_sim::seeds::TUNING;
use truetrack_sim::{mean_abs_end_yaw, ControllerChoice, Scenario};

fn mean(name: &str, c: ControllerChoice, seeds: u64) -> f64 {
    mean_abs_end_yaw(
        &Scenario::builtin(name).unwrap(),
        c,
        TUNING.start..TUNING.start + seeds,
    )
    .unwrap()
}

fn main() {
    let suite = ["pit", "bumps", "step", "turning-trapezoid"];
    let off: Vec<f64> = suite
        .iter()
        .map(|n| mean(n, ControllerChoice::Off, 1))
        .collect();
    let rough_off = mean("rough", ControllerChoice::Off, 10);
    println!("ideal  realistic  suite-worst  rough/off  setting");
    for kind in EstimatorKind::ALL {
        for anchor in [false, true] {
            for window_s in [0.1, 0.15, 0.2] {
                let mut c = ControllerConfig::truetrack();
                c.estimator.kind = kind;
                c.preview.anchor = anchor;
                c.derivative.window_s = window_s;
                let ch = ControllerChoice::Custom("anchor", c);
                let worst = suite
                    .iter()
                    .zip(&off)
                    .map(|(n, o)| mean(n, ch, 1) / o)
                    .fold(0.0, f64::max);
                println!(
                    "{:5.3} {:9.3} {:11.1}% {:9.1}%  {} anchor {anchor} window {window_s} s",
                    mean("paper-trapezoid", ch, 1),
                    mean("paper-trapezoid-realistic", ch, 10),
                    100.0 * worst,
                    100.0 * mean("rough", ch, 10) / rough_off,
                    kind.name()
                );
            }
        }
    }
}
