//! # truetrack-core
//!
//! The kinematic feedforward controller of Carlone et al., "Kinematic
//! Control of a Planetary Exploration Rover over Rough Terrain" (ORYX 2.0),
//! as a pure library: no I/O, no threads, no clock and no allocation after
//! construction. Daemons, simulators and replay tools are adapters around
//! [`Controller::step`].
//!
//! The step runs its stages in order ([`controller`]), each in the module
//! named after it:
//! 1. the sensors' zeros (the rocker's learned while driving:
//!    [`rocker_zero`]), the attitude's noise ([`noise`]) and the gyro's
//!    fusion ([`attitude`]); heading hold ([`heading`], off by default);
//! 2. eqs. 1-4, the kinematic model: [`kinematics`] (eq. 4 is fixed there);
//! 3. Algorithm 1, the ground plane: [`estimator`] (under a noisy attitude,
//!    its ground set followed over time: [`hypotheses`]);
//! 4. rates: [`derivative`] (a least-squares span that follows the noise);
//! 5. the anchor on recorded ground: [`anchor`];
//! 6. slopes and each side's progress, from the wheels' own speeds
//!    ([`drive_model`]): [`slope`];
//! 7. prediction against the delay: [`prediction`];
//! 8. the rear wheels' preview of the ground the front wheels recorded:
//!    [`preview`] (its memory: [`terrain_memory`]);
//! 9. eq. 5, the compensation: [`compensation`];
//! 10. the speed and rate limits: [`rate_limit`].
//!
//! Each stage's entry point is `#[inline(always)]`: the modules keep the
//! stages apart in the source, and the step runs as one function, its
//! arrays in registers from one stage to the next (220 instructions a
//! step fewer than as calls; docs/benchmarks.md). It is compiled twice,
//! for the x86-64 baseline and with AVX, and runs the AVX copy where the
//! CPU has it, to the same bits ([`instruction_set`]: 13 % fewer
//! instructions). The AVX copy also runs a few kernels written for its
//! 256-bit registers (`avx.rs`: the terrain fits' sums, eq. 5, the path
//! cosines), each the same arithmetic as its portable form.
#![warn(missing_docs)]

pub mod anchor;
pub mod attitude;
mod avx;
mod cold;
pub mod compensation;
pub mod config;
pub mod controller;
pub mod derivative;
pub mod drive_model;
pub mod estimator;
pub mod flags;
pub mod geometry;
pub mod heading;
pub mod hypotheses;
pub mod instruction_set;
pub mod kinematics;
pub mod noise;
pub mod prediction;
pub mod preview;
pub mod rate_limit;
pub mod rocker_zero;
pub mod slope;
mod span_gate;
pub mod terrain_memory;
#[cfg(test)]
mod test_rng;
pub mod trig;

pub use config::{CompensationMode, ConfigError, ControllerConfig, Profile};
pub use controller::{Controller, Output, Sample, StepError};
pub use estimator::{EstimatorConfig, EstimatorKind};
pub use geometry::{Geometry, Wheel, WHEELS};
pub use instruction_set::InstructionSet;
pub use kinematics::KinematicModel;
