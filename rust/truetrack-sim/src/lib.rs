//! # truetrack-sim
//!
//! A quasi-static simulator of a 4-wheel skid-steer rover with an averaging
//! suspension, for testing and comparing truetrack's controllers without
//! hardware: terrain under each wheel's track, rolling-circle wheel contact,
//! the rover's own body and a Newton pose solver (not the controller's
//! kinematic model), skid-steer motion, and switchable imperfections of the
//! sensors (noise, correlated noise, drifting bias, AHRS low-pass, latency,
//! quantisation), the drives (lag, delay, measurement noise) and the ground
//! (slip that grows with slope and torque demand). Deterministic for a
//! given seed.
#![warn(missing_docs)]

pub mod body;
pub mod pose;
pub mod rng;
pub mod scenario;
pub mod seeds;
pub mod sim;
pub mod terrain;

pub use scenario::{Realism, Scenario};
pub use seeds::Spread;
pub use sim::{
    abs_end_yaw_spread, mean_abs_end_yaw, run, run_sim, ControllerChoice, Metrics, RunOptions,
    RunResult, SensorSample, Sim, TraceRow,
};

/// Why a scenario cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// No built-in scenario has this name.
    #[error("unknown scenario `{0}` (built-ins: {list})", list = scenario::BUILTIN.join(", "))]
    UnknownScenario(String),
    /// A scenario value is out of range.
    #[error("invalid scenario `{key}`: {reason}")]
    Scenario {
        /// The key.
        key: &'static str,
        /// Why.
        reason: String,
    },
    /// A file could not be read.
    #[error("{path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        reason: String,
    },
    /// A scenario file is not valid TOML for a scenario.
    #[error("{path}: {reason}")]
    Toml {
        /// The file.
        path: String,
        /// The parser's message, with line and key.
        reason: String,
    },
    /// A terrain CSV row is malformed.
    #[error("{path}:{line}: {reason}")]
    Csv {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// Why.
        reason: String,
    },
}
