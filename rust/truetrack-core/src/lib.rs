//! # truetrack-core
//!
//! The kinematic feedforward controller of Carlone et al., "Kinematic
//! Control of a Planetary Exploration Rover over Rough Terrain" (ORYX 2.0),
//! as a pure library: no I/O, no threads, no clock and no allocation after
//! construction. Daemons, simulators and replay tools are adapters around
//! [`Controller::step`].
//!
//! Where to find the paper:
//! - eqs. 1-4, the kinematic model: [`kinematics`] (eq. 4 is fixed there);
//! - Algorithm 1, the ground plane: [`estimator`];
//! - eq. 5, the compensation: [`compensation`];
//! - the limitations and how they are beaten: [`derivative`] (noise),
//!   [`preview`] (rear-wheel preview), [`config::PredictionConfig`] (delay),
//!   [`config::CompensationMode::Slope`] (forward progress).
#![warn(missing_docs)]

pub mod attitude;
pub mod compensation;
pub mod config;
pub mod controller;
pub mod derivative;
pub mod estimator;
pub mod flags;
pub mod geometry;
pub mod heading;
pub mod kinematics;
pub mod noise;
pub mod preview;

pub use config::{CompensationMode, ConfigError, ControllerConfig, Profile};
pub use controller::{Controller, Output, Sample, StepError};
pub use estimator::{EstimatorConfig, EstimatorKind};
pub use geometry::{Geometry, Wheel, WHEELS};
pub use kinematics::KinematicModel;
