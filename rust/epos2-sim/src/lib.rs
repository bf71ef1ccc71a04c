//! An emulator of Maxon EPOS2 drives on SocketCAN, good enough to test a
//! CANopen master against. Its object dictionary is data, loaded from an
//! EDS ([`eds`]; the committed `config/eds/epos2-70-10.eds` by default):
//! the expedited SDO server serves and aborts exactly what the dictionary
//! allows. On top of it: NMT with boot-up, heartbeat producer and
//! consumers, PDOs mapped as the master configures them (synchronous or
//! change-driven with an inhibit time), the CiA 402 state machine in
//! Profile Velocity Mode, velocity that follows the target at the profile
//! acceleration, the fault reaction, and EMCY.
//!
//! [`eds`], [`canopen`] and [`drive`] are pure (text or frames in, frames
//! out); the binary `epos2-sim` puts them on a CAN interface and adds fault
//! injection.

pub mod canopen;
pub mod drive;
pub mod eds;
pub mod inject;
