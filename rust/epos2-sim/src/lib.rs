//! An emulator of Maxon EPOS2 drives on SocketCAN, good enough to test a
//! CANopen master against: NMT with boot-up, heartbeat producer and
//! consumer, an expedited SDO server for the objects a velocity-mode master
//! uses (and aborts for the rest), PDOs mapped as the master configures
//! them, the CiA 402 state machine in Profile Velocity Mode, velocity that
//! follows the target at the profile acceleration, and EMCY.
//!
//! [`canopen`] and [`drive`] are pure (frames in, frames out); the binary
//! `epos2-sim` puts them on a CAN interface and adds fault injection.

pub mod canopen;
pub mod drive;
pub mod inject;
