//! Runs the truetrack profile's step over the step benchmark's inputs for
//! a few seconds, for a sampling profiler:
//! `perf record -g target/release/examples/profile_step`, or fewer steps
//! under an instruction counter:
//! `valgrind --tool=callgrind target/release/examples/profile_step 100000`.
//! `profile_step N noisy` steps the attitudes with 0.1° of noise instead
//! (where the ground set is followed over time), `profile_step N median`
//! those with each step's median alone (`estimator.hypotheses.enabled =
//! false`), and `profile_step N paper` the paper
//! profile. A third argument, `baseline` or `avx`, runs that copy of the
//! step (`truetrack_core::instruction_set`; the fastest this CPU has
//! unless told).

use truetrack_core::{Controller, InstructionSet};

#[path = "../benches/common/mod.rs"]
mod common;

fn main() {
    let name = std::env::args()
        .nth(2)
        .unwrap_or_else(|| "truetrack".into());
    let (cfg, inputs) = common::variant(&name)
        .unwrap_or_else(|| panic!("unknown variant `{name}` (one of {:?})", common::VARIANTS));
    let mut ctl = Controller::new(cfg).unwrap();
    if let Some(isa) = std::env::args().nth(3) {
        let isa = InstructionSet::from_name(&isa)
            .unwrap_or_else(|| panic!("unknown instruction set `{isa}` (baseline or avx)"));
        assert!(
            ctl.set_instruction_set(isa),
            "this CPU has no {}",
            isa.name()
        );
    }
    let mut acc = 0.0;
    let t = std::time::Instant::now();
    let n: i64 = match std::env::args().nth(1) {
        Some(a) => a.parse().expect("a number of steps"),
        None => 10_000_000,
    };
    for k in 1..=n {
        let s = common::sample(&inputs, k);
        acc += ctl.step(&s).unwrap().wheel_velocity[0];
    }
    println!(
        "{:.0} ns/step ({acc:.3})",
        t.elapsed().as_secs_f64() * 1e9 / n as f64
    );
}
