//! The step's two copies, the x86-64 baseline and AVX
//! (`truetrack_core::instruction_set`), compute the same bits: every
//! output field of every step, over each variant of the step benchmark's
//! inputs (the truetrack profile on smooth and on noisy attitudes, with
//! each step's median alone, and the paper's), and through the errors
//! and resets of a running controller.

use truetrack_core::{Controller, InstructionSet, Output};

#[path = "../benches/common/mod.rs"]
mod common;

/// Every field of an output as bits (the shortest round-trip form of each
/// float tells every value apart, and −0 from 0).
fn bits(o: &Result<Output, truetrack_core::StepError>) -> String {
    format!("{o:?}")
}

#[test]
fn both_copies_of_the_step_compute_the_same_bits() {
    if !InstructionSet::Avx.available() {
        // Nothing to compare against: the baseline is the only copy here.
        eprintln!("this CPU has no AVX: only the baseline copy runs");
        return;
    }
    for variant in common::VARIANTS {
        let (cfg, inputs) = common::variant(variant).expect("a known variant");
        let mut avx = Controller::new(cfg).unwrap();
        assert!(avx.set_instruction_set(InstructionSet::Avx));
        let mut baseline = Controller::new(cfg).unwrap();
        assert!(baseline.set_instruction_set(InstructionSet::Baseline));
        for k in 1..=20_000i64 {
            let mut s = common::sample(&inputs, k);
            // A turn, a heading, a bad sample and a reset now and then: the
            // paths a running controller takes besides the steady one.
            s.yaw_rate = 0.05 * (k as f64 * 0.001).sin();
            s.yaw = Some(0.01 * (k as f64 * 0.002).cos());
            if k % 5000 == 2500 {
                s.pitch = f64::NAN;
            }
            if k % 7000 == 0 {
                avx.reset();
                baseline.reset();
            }
            let (a, b) = (avx.step(&s), baseline.step(&s));
            assert_eq!(bits(&a), bits(&b), "{variant}, step {k}");
        }
        assert_eq!(avx.instruction_set(), InstructionSet::Avx);
        assert_eq!(baseline.instruction_set(), InstructionSet::Baseline);
    }
}

#[test]
fn a_set_the_cpu_lacks_is_refused() {
    let (cfg, _) = common::variant("truetrack").unwrap();
    let mut c = Controller::new(cfg).unwrap();
    assert_eq!(c.instruction_set(), InstructionSet::detect());
    assert!(c.set_instruction_set(InstructionSet::Baseline));
    assert_eq!(c.instruction_set(), InstructionSet::Baseline);
    let avx = InstructionSet::Avx.available();
    assert_eq!(c.set_instruction_set(InstructionSet::Avx), avx);
    let expected = if avx {
        InstructionSet::Avx
    } else {
        InstructionSet::Baseline
    };
    assert_eq!(c.instruction_set(), expected);
}
