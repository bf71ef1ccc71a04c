//! `flags::GROUND_SET_FOLLOWED` says which ground set decided each step:
//! raised on the step benchmark's attitudes with 0.1° of noise (inside the
//! hypotheses' band), never on its smooth ones (below it), never with the
//! hypotheses off, and never at 0.5° (above it).

use truetrack_core::{flags, Controller, ControllerConfig, Sample};

#[path = "../benches/common/mod.rs"]
mod common;

/// Steps (of 2,000, after the first 200) that raised the flag.
fn followed(cfg: ControllerConfig, attitudes: &common::Attitudes) -> usize {
    let mut c = Controller::new(cfg).unwrap();
    let mut n = 0;
    for k in 1..=2200 {
        let s: Sample = common::sample(attitudes, k);
        let o = c.step(&s).unwrap();
        if k > 200 && o.flags & flags::GROUND_SET_FOLLOWED != 0 {
            n += 1;
        }
    }
    n
}

#[test]
fn the_flag_says_which_ground_set_decided() {
    let noisy = common::noisy_attitudes();
    let smooth = common::attitudes();
    let on = ControllerConfig::truetrack();
    let mut off = on;
    off.estimator.hypotheses.enabled = false;
    let n = followed(on, &noisy);
    assert!(n > 1900, "0.1° of noise: followed on {n} of 2000 steps");
    assert_eq!(followed(on, &smooth), 0, "smooth attitudes");
    assert_eq!(followed(off, &noisy), 0, "hypotheses off");
    // 0.5° of noise: the same attitudes' noise five times over.
    let smooth_again = common::attitudes();
    let louder: common::Attitudes = noisy
        .iter()
        .zip(&smooth_again)
        .map(|(&(r, p, k), &(r0, p0, _))| (r0 + 5.0 * (r - r0), p0 + 5.0 * (p - p0), k))
        .collect();
    assert_eq!(followed(on, &louder), 0, "0.5° of noise");
}
