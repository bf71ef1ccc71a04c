//! Runs the truetrack profile's step over the step benchmark's inputs for
//! a few seconds, for a sampling profiler:
//! `perf record -g target/release/examples/profile_step`.

use truetrack_core::{Controller, ControllerConfig, Sample};

fn main() {
    let mut ctl = Controller::new(ControllerConfig::truetrack()).unwrap();
    let inputs: Vec<(f64, f64, f64)> = (0..4096)
        .map(|k| {
            let x = k as f64 * 0.003;
            (0.1 * x.sin(), 0.08 * x.cos(), 0.12 * (1.3 * x).sin())
        })
        .collect();
    let mut acc = 0.0;
    let t = std::time::Instant::now();
    let n = 10_000_000i64;
    for k in 1..=n {
        let (roll, pitch, rocker) = inputs[(k as usize) & 4095];
        let s = Sample {
            utime: k * 50_000,
            roll,
            pitch,
            rocker,
            forward: 0.13,
            yaw_rate: 0.0,
        };
        acc += ctl.step(&s).unwrap().wheel_velocity[0];
    }
    println!(
        "{:.0} ns/step ({acc:.3})",
        t.elapsed().as_secs_f64() * 1e9 / n as f64
    );
}
