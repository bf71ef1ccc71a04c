//! What attitude noise does to the heading, signed, and where it comes
//! from: the realistic trapezoid at each noise level (degrees RMS, not
//! told to the controller) against the same seed without noise, for the
//! median of each step alone (`estimator.hypotheses.enabled = false`) and
//! the ground set followed over time up to 0.35° of measured noise (the
//! default follows it up to 0.2°, so at 0.1° it is this row and at 0.3°
//! mostly the median's). Per estimator: mean |end
//! yaw|, the signed mean end yaw (± one standard error), and each wheel's
//! extra commanded distance over the run (mm; what noise adds to a wheel's
//! path through the convexity of `sqrt(vz² + v²)`), with the left-right
//! difference that turns the rover (positive: the left side went further,
//! a turn to the right, a negative yaw).
//!
//! `cargo run --release -p truetrack-sim --example noise_bias [-- SEEDS NOISE...]`
//! (defaults: 200 evaluation seeds; 0.1 and 0.3°).

use truetrack_core::config::ControllerConfig;
use truetrack_core::geometry::WHEELS;
use truetrack_sim::seeds::{evaluation, Spread};
use truetrack_sim::{run, ControllerChoice, RunOptions, Scenario};

/// End yaw (degrees) and each wheel's commanded distance (m) of one run.
fn commanded(sc: &Scenario, cfg: &ControllerConfig, seed: u64) -> (f64, [f64; WHEELS]) {
    let choice = ControllerChoice::Custom("truetrack", *cfg);
    let opts = RunOptions {
        seed,
        record: true,
        ..Default::default()
    };
    let r = run(sc, choice, opts).expect("the built-in scenario runs");
    let mut d = [0.0; WHEELS];
    for w in r.trace.windows(2) {
        let dt = w[1].t_s - w[0].t_s;
        for (i, di) in d.iter_mut().enumerate() {
            *di += w[0].command[i] * dt;
        }
    }
    (r.metrics.end_yaw_deg, d)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: u64 = args
        .next()
        .map_or(200, |s| s.parse().expect("a seed count"));
    let mut noises: Vec<f64> = args.map(|s| s.parse().expect("a noise, degrees")).collect();
    if noises.is_empty() {
        noises = vec![0.1, 0.3];
    }
    let mut median = ControllerConfig::truetrack();
    median.estimator.hypotheses.enabled = false;
    let mut followed = ControllerConfig::truetrack();
    followed.estimator.hypotheses.max_noise_deg = 0.35;
    println!("paper-trapezoid-realistic, {n} evaluation seeds; extra distance against the same seed without noise, mm");
    println!(
        "{:>6} {:<20} {:>9} {:>17} {:>7} {:>7} {:>7} {:>7} {:>7}",
        "noise", "ground set", "|end|", "end yaw (signed)", "FL", "FR", "RL", "RR", "L − R"
    );
    for noise in noises {
        let mut sc = Scenario::builtin("paper-trapezoid-realistic").unwrap();
        let mut quiet = sc.clone();
        quiet.realism.imu_noise_deg = 0.0;
        sc.realism.imu_noise_deg = noise;
        for (name, cfg) in [("median", &median), ("followed over time", &followed)] {
            let (mut ends, mut extra) = (Vec::new(), [0.0; WHEELS]);
            for seed in evaluation(n) {
                let (end, d) = commanded(&sc, cfg, seed);
                let (_, d0) = commanded(&quiet, cfg, seed);
                ends.push(end);
                for i in 0..WHEELS {
                    extra[i] += 1000.0 * (d[i] - d0[i]) / n as f64;
                }
            }
            let abs: Vec<f64> = ends.iter().map(|e| e.abs()).collect();
            let signed = Spread::of(&ends);
            let lr = (extra[0] + extra[2]) - (extra[1] + extra[3]);
            println!(
                "{noise:>5}° {name:<20} {:>8.3}° {:>+9.3}° ± {:.3} {:>+7.1} {:>+7.1} {:>+7.1} {:>+7.1} {:>+7.1}",
                Spread::of(&abs).mean,
                signed.mean,
                signed.standard_error(),
                extra[0],
                extra[1],
                extra[2],
                extra[3],
                lr
            );
        }
    }
}
