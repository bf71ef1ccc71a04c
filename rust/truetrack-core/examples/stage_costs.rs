//! What each stage of the `truetrack` step costs: the step benchmark's
//! inputs through the profile with one stage turned off at a time, and the
//! `paper` profile, best of five runs of 2 M steps each, side by side in
//! one run: `cargo run --release -p truetrack-core --example stage_costs`.
//!
//! A stage turned off also takes away the work that depends on it (no
//! preview: no terrain memory, no fits), so the differences are what a
//! config saves, not a profile of the step (for that, `profile_step` under
//! perf).

use truetrack_core::{Controller, ControllerConfig};

#[path = "../benches/common/mod.rs"]
mod common;

/// ns per step, best of five.
fn time(cfg: ControllerConfig, inputs: &[(f64, f64, f64)]) -> f64 {
    let mut best = f64::MAX;
    for _ in 0..5 {
        let mut ctl = Controller::new(cfg).unwrap();
        let n = 2_000_000i64;
        let mut acc = 0.0;
        let t = std::time::Instant::now();
        for k in 1..=n {
            let s = common::sample(inputs, k);
            acc += ctl.step(&s).unwrap().wheel_velocity[0];
        }
        std::hint::black_box(acc);
        best = best.min(t.elapsed().as_secs_f64() * 1e9 / n as f64);
    }
    best
}

fn main() {
    let inputs = common::attitudes();
    let base = ControllerConfig::truetrack();
    let mut cases = vec![("truetrack", base)];
    let mut c = base;
    c.preview.enabled = false;
    cases.push(("without preview", c));
    let mut c = base;
    c.preview.anchor = false;
    cases.push(("without anchor", c));
    let mut c = base;
    c.prediction.enabled = false;
    cases.push(("without prediction", c));
    let mut c = base;
    c.compensation.rocker_swing = false;
    cases.push(("without rocker swing", c));
    let mut c = base;
    c.derivative.window = 2;
    c.derivative.window_s = 0.0;
    cases.push(("two-point derivative", c));
    cases.push(("paper", ControllerConfig::paper()));
    let full = time(base, &inputs);
    for (name, c) in cases {
        let ns = time(c, &inputs);
        println!("{name:>22}: {ns:5.0} ns ({:+4.0} ns)", ns - full);
    }
}
