//! How far can feedforward go? Runs each demo scenario with an oracle that
//! knows the true slope under every wheel (`Sim::oracle_command`), at the
//! scenario's control rate and at 1 kHz, next to `off` and the
//! truetrack profile: `cargo run --release -p truetrack-sim --example oracle`.
//! Noisy and random scenarios run over the first 20 evaluation seeds.

use truetrack_core::geometry::Geometry;
use truetrack_core::Profile;
use truetrack_sim::seeds::evaluation;
use truetrack_sim::{mean_abs_end_yaw, ControllerChoice, Scenario, Sim};

fn oracle(sc: &Scenario, seed: u64, every_physics_step: bool) -> f64 {
    let mut sim = Sim::new(sc, Geometry::ORYX2, seed).unwrap();
    let base =
        truetrack_core::compensation::base_speeds(&Geometry::ORYX2, sc.forward_mps, sc.yaw_rate);
    let hz = if every_physics_step {
        1000
    } else {
        sc.control_hz
    };
    let dt = 1.0 / f64::from(hz);
    let total = (sc.duration_s * f64::from(hz)).round() as u64;
    for _ in 0..total {
        let c = sim.oracle_command(base, dt);
        sim.command(c);
        sim.advance(dt);
    }
    sim.metrics().end_yaw_deg.abs()
}

fn main() {
    println!(
        "{:<28} {:>8} {:>10} {:>14} {:>14}",
        "scenario (mean |end yaw|)", "off", "truetrack", "oracle 20 Hz", "oracle 1 kHz"
    );
    for (name, seeds) in [
        ("paper-trapezoid", 1u64),
        ("paper-trapezoid-realistic", 20),
        ("pit", 1),
        ("bumps", 1),
        ("step", 1),
        ("rough", 20),
        ("turning-trapezoid", 1),
    ] {
        let sc = Scenario::builtin(name).unwrap();
        let mean = |f: &dyn Fn(u64) -> f64| evaluation(seeds).map(f).sum::<f64>() / seeds as f64;
        let by = |c: ControllerChoice| mean_abs_end_yaw(&sc, c, evaluation(seeds)).unwrap();
        let off = by(ControllerChoice::Off);
        let tt = by(ControllerChoice::Profile(Profile::Truetrack));
        let o20 = mean(&|s| oracle(&sc, s, false));
        let o1k = mean(&|s| oracle(&sc, s, true));
        println!(
            "{name:<28} {off:7.3}° {tt:9.3}° {o20:8.3}° {:3.0}% {o1k:8.3}° {:3.0}%",
            100.0 * o20 / off,
            100.0 * o1k / off
        );
    }
}
