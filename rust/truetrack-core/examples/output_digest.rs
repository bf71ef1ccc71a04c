//! A digest of every output field of the step benchmark's inputs, per
//! variant (`common::VARIANTS`: `truetrack` on smooth and on noisy
//! attitudes, `median` with each step's median alone, and `paper`): two
//! builds that print the same digests computed the same bits, step for
//! step. Each variant runs in each copy of the step this CPU has
//! (`truetrack_core::instruction_set`), which must print the same digest
//! too. For checking that a change made for speed changed nothing else:
//! `cargo run --release -p truetrack-core --example output_digest [STEPS]`
//! on each build (300,000 steps unless told).

use truetrack_core::{Controller, Output};

#[path = "../benches/common/mod.rs"]
mod common;

/// FNV-1a, 64-bit, over 64-bit words.
struct Digest(u64);

impl Digest {
    fn word(&mut self, x: u64) {
        for b in x.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    fn output(&mut self, o: &Output) {
        let arrays = [
            o.wheel_velocity,
            o.base_velocity,
            o.kinematic_height,
            o.pseudo_height,
            o.vertical_velocity,
            o.slope,
        ];
        for x in arrays.iter().flatten() {
            self.word(x.to_bits());
        }
        let scalars = [
            o.dt_s,
            o.angle_noise_rad,
            o.window_s,
            o.rate_noise_rad_s,
            o.attitude[0],
            o.attitude[1],
            o.yaw_correction,
            o.heading_error,
            o.odometry_m[0],
            o.odometry_m[1],
            o.rocker_zero_learned,
        ];
        for x in scalars {
            self.word(x.to_bits());
        }
        self.word(u64::from(o.flags));
        self.word(u64::from(o.reference) << 8 | u64::from(o.ground_set));
        self.word(o.estimator as u64);
    }
}

fn main() {
    let steps: i64 = match std::env::args().nth(1) {
        Some(a) => a.parse().expect("a number of steps"),
        None => 300_000,
    };
    for variant in common::VARIANTS {
        let (cfg, inputs) = common::variant(variant).expect("a known variant");
        for isa in common::instruction_sets() {
            let mut ctl = Controller::new(cfg).expect("the profile is valid");
            assert!(ctl.set_instruction_set(isa));
            let mut d = Digest(0xcbf2_9ce4_8422_2325);
            for k in 1..=steps {
                let out = ctl
                    .step(&common::sample(&inputs, k))
                    .expect("the inputs are valid");
                d.output(&out);
            }
            println!("{variant:16} {:8} {steps} steps  {:016x}", isa.name(), d.0);
        }
    }
}
