//! Which part of the realistic trapezoid costs a controller what: each
//! realism switch alone, for the truetrack profile with and without the
//! anchored preview: `cargo run --release -p truetrack-sim --example realism`.

use truetrack_core::ControllerConfig;
use truetrack_sim::{mean_abs_end_yaw, ControllerChoice, Scenario};

fn main() {
    let full = Scenario::builtin("paper-trapezoid-realistic").unwrap();
    let ideal = Scenario::builtin("paper-trapezoid").unwrap();
    let mut cases: Vec<(&str, Scenario)> = vec![("ideal", ideal.clone()), ("all", full.clone())];
    let mut one = |name, f: &dyn Fn(&mut Scenario)| {
        let mut s = ideal.clone();
        f(&mut s);
        cases.push((name, s));
    };
    one("imu noise", &|s| {
        s.realism.imu_noise_deg = full.realism.imu_noise_deg
    });
    one("imu bias", &|s| {
        s.realism.imu_bias_deg = full.realism.imu_bias_deg
    });
    one("encoder", &|s| {
        s.realism.rocker_bits = full.realism.rocker_bits
    });
    one("lag", &|s| {
        s.realism.actuator_tau_s = full.realism.actuator_tau_s
    });
    one("delay", &|s| {
        s.realism.delay_steps = full.realism.delay_steps
    });
    println!(
        "{:<10} {:>9} {:>9}   (mean |end yaw| over 10 seeds)",
        "realism", "plain", "anchored"
    );
    for (name, sc) in cases {
        let m = |anchor: bool| {
            let mut c = ControllerConfig::truetrack();
            c.preview.anchor = anchor;
            mean_abs_end_yaw(&sc, ControllerChoice::Custom("x", c), 0..10).unwrap()
        };
        println!("{name:<10} {:8.3}° {:8.3}°", m(false), m(true));
    }
}
