//! Status flag bits, shared by the core and the daemon. They are the values
//! of `ff_status_t.flags` on the wire.

/// The IMU sample is older than the stale threshold.
pub const STALE_IMU: u32 = 1 << 0;
/// The rocker sample is older than the stale threshold.
pub const STALE_ROCKER: u32 = 1 << 1;
/// An input was rejected (NaN, out of range, time going backwards,
/// malformed message).
pub const INPUT_REJECTED: u32 = 1 << 2;
/// A speed or acceleration limit changed a command.
pub const LIMITED: u32 = 1 << 3;
/// The drive command timed out; the wheels ramp to zero.
pub const COMMAND_TIMEOUT: u32 = 1 << 4;
/// The slope clamp acted on at least one wheel.
pub const SLOPE_CLAMPED: u32 = 1 << 5;
/// First step after start, a reset or a gap: base speeds, no compensation.
pub const FIRST_STEP: u32 = 1 << 6;
/// At least one trailing wheel used the terrain preview.
pub const PREVIEW: u32 = 1 << 7;
/// Compensation is off because a sensor is stale; base speeds only.
pub const UNCOMPENSATED: u32 = 1 << 8;
/// Stopped: stale for longer than the stop threshold, or shutting down.
pub const STOPPED: u32 = 1 << 9;
/// The daemon's output guard changed the command: it was not finite (the
/// wheels then ramp to zero), or beyond the daemon's configured speed or
/// acceleration limit (which hold for every profile).
pub const GUARDED: u32 = 1 << 10;
/// Published by the watchdog: no IMU sample has arrived for the stale
/// threshold, so the daemon steps on its own clock.
pub const WATCHDOG: u32 = 1 << 11;
/// Roll and pitch were fused with the gyro's body rates.
pub const GYRO: u32 = 1 << 12;
/// Heading hold is on and the rover is moving: the drive's yaw rate has
/// its correction.
pub const HEADING: u32 = 1 << 13;
/// The ground set was followed over time this step (the attitude's
/// measured noise is inside `estimator.hypotheses`' band) and the
/// compensation took its noise shares; without the flag, each step's
/// median decided it (or, with `FIRST_STEP`, nothing was compensated).
pub const GROUND_SET_FOLLOWED: u32 = 1 << 14;

/// Every flag with its name, for printing.
pub const NAMES: [(u32, &str); 15] = [
    (STALE_IMU, "stale-imu"),
    (STALE_ROCKER, "stale-rocker"),
    (INPUT_REJECTED, "input-rejected"),
    (LIMITED, "limited"),
    (COMMAND_TIMEOUT, "command-timeout"),
    (SLOPE_CLAMPED, "slope-clamped"),
    (FIRST_STEP, "first-step"),
    (PREVIEW, "preview"),
    (UNCOMPENSATED, "uncompensated"),
    (STOPPED, "stopped"),
    (GUARDED, "guarded"),
    (WATCHDOG, "watchdog"),
    (GYRO, "gyro"),
    (HEADING, "heading"),
    (GROUND_SET_FOLLOWED, "ground-set-followed"),
];
