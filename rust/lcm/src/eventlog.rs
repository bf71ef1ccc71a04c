//! LCM event logs (the files lcm-logger writes and lcm-logplayer reads),
//! through liblcm's `lcm_eventlog_*`.

use std::ffi::CString;
use std::path::Path;
use std::ptr::NonNull;

use lcm_sys as sys;

use crate::error::{Error, Result};

/// One logged message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Event {
    /// Sequence number in the log.
    pub eventnum: i64,
    /// Receive time, µs since the epoch.
    pub timestamp: i64,
    /// Channel.
    pub channel: String,
    /// The message bytes.
    pub data: Vec<u8>,
}

/// How to open a log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Read from the start.
    Read,
    /// Create or truncate, then write.
    Write,
    /// Append.
    Append,
}

/// An open event log. Closed on drop.
pub struct EventLog {
    raw: NonNull<sys::lcm_eventlog_t>,
}

// SAFETY: the log is a FILE* with no thread affinity; `EventLog` is not
// `Sync`, so it is used by one thread at a time.
unsafe impl Send for EventLog {}

impl EventLog {
    /// Open `path`.
    pub fn open(path: &Path, mode: Mode) -> Result<Self> {
        let p = path
            .to_str()
            .ok_or_else(|| Error::LogOpen(path.display().to_string()))?;
        let cp = CString::new(p).map_err(|_| Error::Nul(p.to_string()))?;
        let m = match mode {
            Mode::Read => c"r",
            Mode::Write => c"w",
            Mode::Append => c"a",
        };
        // SAFETY: both strings are NUL-terminated and outlive the call.
        let raw = unsafe { sys::lcm_eventlog_create(cp.as_ptr(), m.as_ptr()) };
        let raw = NonNull::new(raw).ok_or_else(|| Error::LogOpen(path.display().to_string()))?;
        // liblcm reads and writes each record with several stdio calls, and
        // glibc locks the FILE on every one. This log has one owner at a
        // time (`EventLog` is not `Sync`), so let the caller own the
        // locking, and give stdio a larger buffer: replay is then bound by
        // the controller, not by locks.
        // SAFETY: `f` is the open FILE* liblcm keeps in its public struct;
        // nothing else uses it concurrently, and setvbuf runs before any I/O.
        unsafe {
            let f = (*raw.as_ptr()).f as *mut libc::FILE;
            libc::setvbuf(f, std::ptr::null_mut(), libc::_IOFBF, 1 << 20);
            fsetlocking(f);
        }
        Ok(Self { raw })
    }

    /// The next event, or `None` at the end of the log (or at a damaged
    /// record, which liblcm does not tell apart).
    pub fn read_next(&mut self) -> Option<Event> {
        // SAFETY: the log is open.
        let ev = unsafe { sys::lcm_eventlog_read_next_event(self.raw.as_ptr()) };
        if ev.is_null() {
            return None;
        }
        // SAFETY: liblcm returned a valid event whose channel and data
        // buffers hold `channellen` and `datalen` bytes.
        let out = unsafe {
            let e = &*ev;
            let channel =
                std::slice::from_raw_parts(e.channel as *const u8, e.channellen.max(0) as usize);
            let data = if e.data.is_null() {
                Vec::new()
            } else {
                std::slice::from_raw_parts(e.data as *const u8, e.datalen.max(0) as usize).to_vec()
            };
            Event {
                eventnum: e.eventnum,
                timestamp: e.timestamp,
                channel: String::from_utf8_lossy(channel).into_owned(),
                data,
            }
        };
        // SAFETY: the event came from read_next_event and is freed once.
        unsafe { sys::lcm_eventlog_free_event(ev) };
        Some(out)
    }

    /// Append an event. liblcm numbers events itself as it writes.
    pub fn write(&mut self, timestamp: i64, channel: &str, data: &[u8]) -> Result<()> {
        let c = CString::new(channel).map_err(|_| Error::Nul(channel.to_string()))?;
        let mut ev = sys::lcm_eventlog_event_t {
            eventnum: 0,
            timestamp,
            channellen: i32::try_from(channel.len()).map_err(|_| Error::TooLarge(channel.len()))?,
            datalen: i32::try_from(data.len()).map_err(|_| Error::TooLarge(data.len()))?,
            channel: c.as_ptr() as *mut _,
            data: data.as_ptr() as *mut _,
        };
        // SAFETY: the log is open; `ev` points at buffers valid for the
        // call, which liblcm only reads.
        let rc = unsafe { sys::lcm_eventlog_write_event(self.raw.as_ptr(), &mut ev) };
        if rc == 0 {
            Ok(())
        } else {
            Err(Error::LogWrite)
        }
    }
}

impl Iterator for EventLog {
    type Item = Event;
    fn next(&mut self) -> Option<Event> {
        self.read_next()
    }
}

impl Drop for EventLog {
    fn drop(&mut self) {
        // SAFETY: the log is open and closed exactly once.
        unsafe { sys::lcm_eventlog_destroy(self.raw.as_ptr()) };
    }
}

extern "C" {
    fn __fsetlocking(f: *mut libc::FILE, kind: libc::c_int) -> libc::c_int;
}

/// `__fsetlocking(f, FSETLOCKING_BYCALLER)` (glibc's stdio_ext.h).
///
/// # Safety
/// `f` must be a valid, open FILE* used by one thread at a time.
unsafe fn fsetlocking(f: *mut libc::FILE) {
    const FSETLOCKING_BYCALLER: libc::c_int = 2;
    // SAFETY: the caller guarantees `f` is valid and single-threaded.
    unsafe { __fsetlocking(f, FSETLOCKING_BYCALLER) };
}
