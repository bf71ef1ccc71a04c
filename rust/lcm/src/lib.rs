//! # lcm
//!
//! Safe Rust over Debian's liblcm (through `lcm-sys`): [`Lcm`] owns the
//! handle and its subscriptions and frees them on drop; subscriptions are
//! typed ([`lcm_codec::Message`]) and get a raised receive queue
//! ([`DEFAULT_QUEUE`]); panics in callbacks are caught at the C boundary;
//! every failure is one [`Error`]. [`EventLog`] reads and writes the log
//! files of lcm-logger and lcm-logplayer through liblcm; [`LogReader`]
//! reads them natively, the same events with no system call per record,
//! and says where a damaged log is damaged.
#![warn(missing_docs)]

mod error;
mod eventlog;
mod handle;
mod logfile;

pub use error::{Error, Result};
pub use eventlog::{Event, EventLog, Mode};
pub use handle::{Channel, Lcm, Received, SubscriptionId, DEFAULT_QUEUE};
pub use lcm_codec::{DecodeError, EncodeError, Message};
pub use logfile::{LogError, LogReader, LogWriter, Record, SYNC};
