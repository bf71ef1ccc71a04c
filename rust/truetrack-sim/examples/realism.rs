//! What each realism switch costs each controller on the paper's trapezoid:
//! the ideal run, each switch of `paper-trapezoid-realistic` and of
//! `paper-trapezoid-field` alone on the ideal run, and both scenarios
//! whole. Mean |end yaw| (± one standard error) over the evaluation seeds:
//! `cargo run --release -p truetrack-sim --example realism [-- SEEDS]`.

use truetrack_sim::scenario::FIELD;
use truetrack_sim::seeds::{evaluation, Spread};
use truetrack_sim::{abs_end_yaw_spread, ControllerChoice, Realism, Scenario};

fn spread(sc: &Scenario, c: ControllerChoice, seeds: std::ops::Range<u64>) -> Spread {
    abs_end_yaw_spread(sc, c, seeds).unwrap()
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .map_or(100, |s| s.parse().expect("a seed count"));
    let ideal = Scenario::builtin("paper-trapezoid").unwrap();
    let f = FIELD;
    type Switch = (&'static str, fn(&mut Realism, &Realism));
    let switches: [Switch; 13] = [
        ("imu noise 0.1°", |r, _| r.imu_noise_deg = 0.1),
        ("imu noise 0.3°", |r, f| r.imu_noise_deg = f.imu_noise_deg),
        ("noise 0.3°, 50 ms corr.", |r, f| {
            r.imu_noise_deg = f.imu_noise_deg;
            r.imu_noise_corr_s = f.imu_noise_corr_s
        }),
        ("imu bias 0.2°/-0.1°", |r, f| {
            r.imu_bias_deg = f.imu_bias_deg
        }),
        ("bias walk 0.05°/√s", |r, f| {
            r.imu_bias_walk_deg = f.imu_bias_walk_deg
        }),
        ("ahrs low-pass 30 ms", |r, f| {
            r.imu_lowpass_s = f.imu_lowpass_s
        }),
        ("imu latency 20 ms", |r, f| {
            r.imu_latency_s = f.imu_latency_s
        }),
        ("rocker 12 bit", |r, f| r.rocker_bits = f.rocker_bits),
        ("drive lag 0.1 s", |r, f| {
            r.actuator_tau_s = f.actuator_tau_s
        }),
        ("delay 1 step", |r, f| r.delay_steps = f.delay_steps),
        ("wheel speed noise", |r, f| {
            r.wheel_speed_noise_mps = f.wheel_speed_noise_mps
        }),
        ("slip, friction 1.0", |r, f| {
            r.friction = f.friction;
            r.slip_at_half_traction = f.slip_at_half_traction;
            r.slip_load_sharing = f.slip_load_sharing
        }),
        ("slip, friction 0.8", |r, f| {
            r.friction = 0.8;
            r.slip_at_half_traction = f.slip_at_half_traction;
            r.slip_load_sharing = f.slip_load_sharing
        }),
    ];
    let mut cases = vec![("ideal".to_string(), ideal.clone())];
    for (name, set) in switches {
        let mut s = ideal.clone();
        set(&mut s.realism, &f);
        cases.push((name.to_string(), s));
    }
    for name in ["paper-trapezoid-realistic", "paper-trapezoid-field"] {
        cases.push((name.to_string(), Scenario::builtin(name).unwrap()));
    }
    println!(
        "mean |end yaw|, degrees ± standard error, over {n} evaluation seeds (from {})",
        evaluation(n).start
    );
    println!(
        "{:<27} {:>14} {:>14} {:>14}",
        "realism", "off", "paper", "truetrack"
    );
    for (name, sc) in cases {
        print!("{name:<27}");
        for c in ["off", "paper", "truetrack"] {
            let s = spread(&sc, ControllerChoice::from_name(c).unwrap(), evaluation(n));
            print!(" {:>7.3} ±{:<5.3}", s.mean, s.standard_error());
        }
        println!();
    }
}
