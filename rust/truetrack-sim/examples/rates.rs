//! The controllers at other control rates: `cargo run --release -p
//! truetrack-sim --example rates`. The paper asks for 20 Hz or faster; the
//! sensors are sampled at the control rate, and the realistic scenario's
//! transport delay stays one step.

use truetrack_core::Profile;
use truetrack_sim::seeds::evaluation;
use truetrack_sim::{mean_abs_end_yaw, ControllerChoice, Scenario};

fn main() {
    println!("mean |end yaw|, degrees (realistic: 50 evaluation seeds)");
    println!(
        "{:<28} {:>5} {:>8} {:>8} {:>10}",
        "scenario", "Hz", "off", "paper", "truetrack"
    );
    for (name, seeds) in [("paper-trapezoid", 1u64), ("paper-trapezoid-realistic", 50)] {
        for hz in [10u32, 20, 50, 100, 200] {
            let mut sc = Scenario::builtin(name).expect("built-in");
            sc.control_hz = hz;
            let by = |c| mean_abs_end_yaw(&sc, c, evaluation(seeds)).unwrap();
            println!(
                "{name:<28} {hz:>5} {:8.3} {:8.3} {:10.3}",
                by(ControllerChoice::Off),
                by(ControllerChoice::Profile(Profile::Paper)),
                by(ControllerChoice::Profile(Profile::Truetrack))
            );
        }
    }
}
