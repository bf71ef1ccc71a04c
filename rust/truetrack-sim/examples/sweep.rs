//! Parameter sweep of the truetrack profile over the demo's scenarios:
//! `cargo run --release -p truetrack-sim --example sweep`. Prints one line a
//! setting, sorted by the realistic trapezoid's mean |end yaw|. This is how
//! the profile's defaults were chosen; expect no setting to win everywhere.
//! It runs on the tuning seeds (`truetrack_sim::seeds::TUNING`); judge a
//! chosen setting again on the evaluation seeds (the demo, `tests/sim.rs`).

use truetrack_core::{ControllerConfig, EstimatorKind};
use truetrack_sim::seeds::TUNING;
use truetrack_sim::{ControllerChoice, Scenario};

fn mean_abs_end_yaw(name: &str, c: ControllerChoice, seeds: u64) -> f64 {
    truetrack_sim::mean_abs_end_yaw(
        &Scenario::builtin(name).expect("built-in"),
        c,
        TUNING.start..TUNING.start + seeds,
    )
    .unwrap()
}

fn main() {
    let suite = ["pit", "bumps", "step", "turning-trapezoid"];
    let off: Vec<f64> = suite
        .iter()
        .map(|n| mean_abs_end_yaw(n, ControllerChoice::Off, 1))
        .collect();
    let mut rows = Vec::new();
    for kind in EstimatorKind::ALL {
        for window_s in [0.1, 0.15, 0.2] {
            for pred in [0.0, 0.035, 0.07] {
                for lead in [0.0, 0.05, 0.1] {
                    for baseline in [0.01, 0.03, 0.06] {
                        let mut c = ControllerConfig::truetrack();
                        c.estimator.kind = kind;
                        c.derivative.window_s = window_s;
                        c.prediction.enabled = pred > 0.0;
                        c.prediction.horizon_s = pred;
                        c.preview.lead_s = lead;
                        c.preview.baseline_m = baseline;
                        let ch = ControllerChoice::Custom("sweep", c);
                        let ideal = mean_abs_end_yaw("paper-trapezoid", ch, 1);
                        let real = mean_abs_end_yaw("paper-trapezoid-realistic", ch, 10);
                        let worst = suite
                            .iter()
                            .zip(&off)
                            .map(|(n, o)| mean_abs_end_yaw(n, ch, 1) / o)
                            .fold(0.0, f64::max);
                        let rough = mean_abs_end_yaw("rough", ch, 10);
                        let name = format!(
                            "{:<10} window {window_s:.2} s prediction {pred:.3} s lead {lead:.2} s baseline {baseline:.2} m",
                            kind.name()
                        );
                        rows.push((real, ideal, worst, rough, name));
                    }
                }
            }
        }
    }
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!("realistic  ideal  suite-worst/off  rough  setting");
    for (real, ideal, worst, rough, name) in rows {
        println!("{real:9.3} {ideal:6.3} {worst:16.3} {rough:6.3}  {name}");
    }
}
