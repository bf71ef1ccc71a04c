//! Simulated control steps per second on `paper-trapezoid` (one core).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use truetrack_core::geometry::Geometry;
use truetrack_core::Profile;
use truetrack_sim::{run, run_sim, ControllerChoice, RunOptions, Scenario, Sim};

fn bench(c: &mut Criterion) {
    let sc = Scenario::builtin("paper-trapezoid").unwrap();
    let steps = (sc.duration_s * f64::from(sc.control_hz)).round() as u64;
    let mut g = c.benchmark_group("sim-paper-trapezoid");
    g.throughput(Throughput::Elements(steps));
    for choice in [
        ControllerChoice::Off,
        ControllerChoice::Profile(Profile::Paper),
        ControllerChoice::Profile(Profile::Truetrack),
    ] {
        g.bench_function(choice.name(), |b| {
            b.iter(|| run(&sc, choice, RunOptions::default()).unwrap().metrics)
        });
    }
    g.finish();
    // Stepping alone: the world (terrain, wheel paths) built once and cloned.
    let world = Sim::new(&sc, Geometry::ORYX2, 0).unwrap();
    let mut g = c.benchmark_group("sim-paper-trapezoid-stepping");
    g.throughput(Throughput::Elements(steps));
    for choice in [
        ControllerChoice::Off,
        ControllerChoice::Profile(Profile::Paper),
        ControllerChoice::Profile(Profile::Truetrack),
    ] {
        g.bench_function(choice.name(), |b| {
            b.iter(|| {
                run_sim(world.clone(), choice, RunOptions::default())
                    .unwrap()
                    .metrics
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
