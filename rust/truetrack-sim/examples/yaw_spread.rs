//! Where the heading's spread over seeds accrues along a run: truetrack
//! (the default profile) on a scenario over many seeds, and at every
//! quarter second the seeds' mean heading error, its standard deviation
//! and that variance's change since the last row, with the rover's
//! distance and each wheel's true height above the start (so a row shows
//! which wheels are on a ramp). The mean |end yaw| of zero-mean errors is
//! about 0.8 standard deviations, so the rows where the variance grows are
//! where the end figure comes from.
//!
//! `cargo run --release -p truetrack-sim --example yaw_spread [-- SCENARIO SEEDS]`
//! (defaults: `paper-trapezoid-realistic`, 200 tuning seeds).

use truetrack_sim::seeds::{Spread, TUNING};
use truetrack_sim::{run, ControllerChoice, RunOptions, Scenario};

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args
        .next()
        .unwrap_or_else(|| "paper-trapezoid-realistic".into());
    let n: u64 = args
        .next()
        .map_or(200, |s| s.parse().expect("a seed count"));
    let sc = Scenario::builtin(&name).expect("a built-in scenario");
    let c = ControllerChoice::from_name("truetrack").expect("the profile");
    let traces: Vec<_> = (TUNING.start..TUNING.start + n)
        .map(|seed| {
            let o = RunOptions {
                seed,
                record: true,
                ..Default::default()
            };
            run(&sc, c, o).expect("the scenario runs").trace
        })
        .collect();
    let steps = traces.iter().map(Vec::len).min().unwrap_or(0);
    let every = (0.25 * f64::from(sc.control_hz)).round().max(1.0) as usize;
    println!("{name}, truetrack, {n} tuning seeds; heading error in degrees");
    println!(
        "{:>6} {:>6} {:>8} {:>6} {:>9}   wheel heights above the start, m (FL FR RL RR)",
        "t s", "x m", "mean", "sd", "Δ var"
    );
    let start = traces[0][0].true_height;
    let mut last = 0.0;
    for k in (0..steps).step_by(every) {
        let yaw: Vec<f64> = traces.iter().map(|t| t[k].yaw_err_deg).collect();
        let s = Spread::of(&yaw);
        let var = s.sd * s.sd;
        let row = &traces[0][k];
        let h: Vec<String> = (0..4)
            .map(|i| format!("{:.3}", row.true_height[i] - start[i]))
            .collect();
        println!(
            "{:>6.2} {:>6.3} {:>+8.3} {:>6.3} {:>+9.5}   {}",
            row.t_s,
            row.x_m,
            s.mean,
            s.sd,
            var - last,
            h.join(" ")
        );
        last = var;
    }
}
