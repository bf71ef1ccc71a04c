//! One full controller step (kinematics + estimator + compensation) per
//! profile and estimator.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use truetrack_core::{Controller, ControllerConfig, EstimatorKind, Sample};

fn bench(c: &mut Criterion) {
    let mut cases = vec![
        ("profile/paper".to_string(), ControllerConfig::paper()),
        (
            "profile/truetrack".to_string(),
            ControllerConfig::truetrack(),
        ),
    ];
    for kind in EstimatorKind::ALL {
        let mut cfg = ControllerConfig::truetrack();
        cfg.estimator.kind = kind;
        cases.push((format!("truetrack-with-estimator/{}", kind.name()), cfg));
    }
    let mut g = c.benchmark_group("step");
    for (name, cfg) in cases {
        let mut ctl = Controller::new(cfg).unwrap();
        // Inputs are made before timing, so only the step is measured.
        let inputs: Vec<(f64, f64, f64)> = (0..4096)
            .map(|k| {
                let x = k as f64 * 0.003;
                (0.1 * x.sin(), 0.08 * x.cos(), 0.12 * (1.3 * x).sin())
            })
            .collect();
        let mut k: i64 = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                let (roll, pitch, rocker) = inputs[(k as usize) & 4095];
                let s = Sample {
                    utime: k * 50_000,
                    roll,
                    pitch,
                    rocker,
                    forward: 0.13,
                    yaw_rate: 0.0,
                };
                black_box(ctl.step(black_box(&s)).unwrap().wheel_velocity)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
