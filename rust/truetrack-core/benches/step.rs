//! One full controller step (kinematics + estimator + compensation) per
//! profile and estimator, on smooth attitudes; and the truetrack profile
//! on attitudes with 0.1° of noise (`profile/truetrack-noisy`); and both
//! profiles in the baseline copy of the step (`baseline/...`), beside the
//! one this CPU runs (AVX where it has it; `truetrack_core::instruction_set`).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use truetrack_core::{Controller, ControllerConfig, EstimatorKind, InstructionSet};

mod common;

fn bench(c: &mut Criterion) {
    let mut cases = vec![
        ("profile/paper".to_string(), ControllerConfig::paper()),
        (
            "profile/truetrack".to_string(),
            ControllerConfig::truetrack(),
        ),
        (
            "profile/truetrack-noisy".to_string(),
            ControllerConfig::truetrack(),
        ),
        // The baseline copy of the step beside the one this CPU runs
        // (AVX where it has it), in the same run.
        ("baseline/paper".to_string(), ControllerConfig::paper()),
        (
            "baseline/truetrack".to_string(),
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
        if name.starts_with("baseline/") {
            ctl.set_instruction_set(InstructionSet::Baseline);
        }
        // Inputs are made before timing, so only the step is measured.
        let inputs = if name.ends_with("-noisy") {
            common::noisy_attitudes()
        } else {
            common::attitudes()
        };
        let mut k: i64 = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                let s = common::sample(&inputs, k);
                black_box(ctl.step(black_box(&s)).unwrap().wheel_velocity)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
