//! The step benchmark's inputs, shared by `benches/step.rs` and the
//! `profile_step` and `stage_costs` examples, so that their figures are of
//! the same work: 4096 attitudes along slow sinusoids (±0.1 rad roll, ±0.08
//! pitch, ±0.12 rocker), stepped at 20 Hz and 0.13 m/s; and the same
//! with 0.1° RMS of white noise on roll and pitch, the realistic IMU,
//! under which no two wheels' motions agree (and `consensus` follows its
//! ground set over time, unless `estimator.hypotheses.enabled` is unset).

use truetrack_core::{ControllerConfig, InstructionSet, Sample};

/// Attitudes (roll, pitch, rocker), rad.
pub type Attitudes = Vec<(f64, f64, f64)>;

/// The attitudes, made before timing.
pub fn attitudes() -> Attitudes {
    (0..4096)
        .map(|k| {
            let x = k as f64 * 0.003;
            (0.1 * x.sin(), 0.08 * x.cos(), 0.12 * (1.3 * x).sin())
        })
        .collect()
}

/// The attitudes with 0.1° RMS of white noise on roll and pitch (a fixed
/// generator: the same noise in every run). `stage_costs` steps only the
/// smooth ones.
#[allow(dead_code)]
pub fn noisy_attitudes() -> Attitudes {
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let sigma = 0.1f64.to_radians();
    let mut gauss = move || {
        let (a, b) = (uniform(), uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    attitudes()
        .into_iter()
        .map(|(r, p, k)| (r + sigma * gauss(), p + sigma * gauss(), k))
        .collect()
}

/// Step `k`'s sample.
#[inline]
pub fn sample(attitudes: &[(f64, f64, f64)], k: i64) -> Sample {
    let (roll, pitch, rocker) = attitudes[(k as usize) & 4095];
    Sample {
        utime: k * 50_000,
        roll,
        pitch,
        rocker,
        forward: 0.13,
        yaw_rate: 0.0,
        yaw: None,
    }
}

/// The variants `profile_step` and `output_digest` step, by name: the
/// truetrack profile on the smooth attitudes (`truetrack`) and on the noisy
/// ones (`noisy`, where it follows the ground set over time), on the noisy
/// ones with each step's median alone (`median`:
/// `estimator.hypotheses.enabled = false`), and the paper profile
/// (`paper`).
#[allow(dead_code)]
pub const VARIANTS: [&str; 4] = ["truetrack", "noisy", "median", "paper"];

/// The config and the attitudes of a variant of [`VARIANTS`], or None for
/// any other name.
#[allow(dead_code)]
pub fn variant(name: &str) -> Option<(ControllerConfig, Attitudes)> {
    let mut cfg = match name {
        "paper" => ControllerConfig::paper(),
        "truetrack" | "noisy" | "median" => ControllerConfig::truetrack(),
        _ => return None,
    };
    if name == "median" {
        cfg.estimator.hypotheses.enabled = false;
    }
    let inputs = match name {
        "noisy" | "median" => noisy_attitudes(),
        _ => attitudes(),
    };
    Some((cfg, inputs))
}

/// The instruction sets this CPU runs the step in, the baseline first
/// (`truetrack_core::instruction_set`).
#[allow(dead_code)]
pub fn instruction_sets() -> Vec<InstructionSet> {
    [InstructionSet::Baseline, InstructionSet::Avx]
        .into_iter()
        .filter(|i| i.available())
        .collect()
}
