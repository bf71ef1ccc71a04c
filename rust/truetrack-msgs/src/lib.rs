//! # truetrack-msgs
//!
//! Every truetrack LCM message, generated from `lcmtypes/*.lcm` (the single
//! source of truth) when this crate is built. Each type implements
//! [`lcm_codec::Message`] and serde's traits. Units and conventions are in
//! the `.lcm` files and the field docs.
//!
//! ```
//! use lcm_codec::Message;
//! use truetrack_msgs::truetrack::ImuT;
//! let imu = ImuT { utime: 1, roll: 0.1, pitch: -0.05, yaw: 0.0 };
//! let bytes = imu.encode().unwrap();
//! assert_eq!(ImuT::decode(&bytes).unwrap(), imu);
//! ```
#![allow(missing_docs)]

include!(concat!(env!("OUT_DIR"), "/lcmtypes.rs"));

pub use lcm_codec::{DecodeError, EncodeError, Message};

/// Default channel names (all configurable).
pub mod channels {
    /// `imu_t`
    pub const IMU: &str = "ROVER_IMU";
    /// `rocker_t`
    pub const ROCKER: &str = "ROVER_ROCKER";
    /// `drive_cmd_t`
    pub const DRIVE: &str = "ROVER_DRIVE";
    /// `wheel_cmd_t`
    pub const WHEEL_CMD: &str = "ROVER_WHEEL_CMD";
    /// `wheel_state_t`
    pub const WHEEL_STATE: &str = "ROVER_WHEEL_STATE";
    /// `gyro_t`
    pub const GYRO: &str = "ROVER_GYRO";
    /// `drive_status_t`
    pub const DRIVE_STATUS: &str = "ROVER_DRIVE_STATUS";
    /// `ff_status_t`
    pub const FF_STATUS: &str = "ROVER_FF_STATUS";
    /// `fault_reset_t`
    pub const FAULT_RESET: &str = "ROVER_FAULT_RESET";
    /// `arm_estimate_t`
    pub const ARM: &str = "ROVER_ARM";
}

/// The test schema of `tests/lcmtypes` (nested and variable-length
/// members), generated the same way; for tests against lcm-gen.
#[doc(hidden)]
pub mod testschema {
    include!(concat!(env!("OUT_DIR"), "/testschema.rs"));
}
