//! Reading event logs for replay, plot and export: the native reader
//! (`lcm::LogReader`, liblcm's events with no system call per record). A
//! damaged log is read up to the damage, as liblcm reads it, and the
//! reason, with its byte offset, is printed once as a warning.

use std::path::Path;

use anyhow::{Context, Result};
use lcm::{Event, LogError, LogReader};

/// The events of a log.
pub struct Events {
    reader: LogReader,
}

/// Open `path`.
pub fn events(path: &Path) -> Result<Events> {
    let reader = LogReader::open(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(Events { reader })
}

/// Print why a log ended early.
pub fn warn(e: &LogError) {
    eprintln!("truetrack: warning: {e}; the events before it are used");
}

impl Events {
    /// The next event into `ev` (its buffers reused): `false` at the end,
    /// or at damage, which is reported.
    pub fn read_into(&mut self, ev: &mut Event) -> bool {
        match self.reader.read_into(ev) {
            Ok(more) => more,
            Err(e) => {
                warn(&e);
                false
            }
        }
    }

    /// The next record, borrowed (no copy of a mapped log's bytes): None
    /// at the end, or at damage, which is reported.
    pub fn next_record(&mut self) -> Option<lcm::Record<'_>> {
        match self.reader.next_record() {
            Ok(r) => r,
            Err(e) => {
                warn(&e);
                None
            }
        }
    }

    /// Bytes read so far.
    pub fn offset(&self) -> u64 {
        self.reader.offset()
    }
}

impl Iterator for Events {
    type Item = Event;
    fn next(&mut self) -> Option<Event> {
        match self.reader.next()? {
            Ok(e) => Some(e),
            Err(e) => {
                warn(&e);
                None
            }
        }
    }
}
