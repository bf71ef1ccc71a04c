//! A native reader and writer of LCM event logs, in Rust: the files
//! lcm-logger writes.
//!
//! Each record is, big-endian: the sync word `0xEDA1DA01` (u32), the event
//! number (i64), the timestamp (i64, µs), the channel's length (i32) and
//! the data's length (i32), then the channel's bytes and the data's.
//! [`LogReader`] reads them through one large buffer, with no seek and no
//! system call per record, and gives exactly the events liblcm 1.3's
//! `lcm_eventlog_read_next_event` gives, in order. Like liblcm it skips
//! bytes before the first sync word it finds; it stops at a record whose
//! channel length is not in 1..1000 or whose data length is negative, at a
//! record the file ends inside, and at a record followed by four bytes that
//! are not a sync word (liblcm drops that record too, and reads no
//! further). Where liblcm only stops, [`LogReader`] says why and where: a
//! [`LogError`] naming the byte offset.
//!
//! A regular file is read through a read-only memory mapping of the bytes
//! it holds when opened (the kernel copies nothing; bytes appended later,
//! by a logger still writing, are not seen), and can be read again from
//! any record's offset ([`LogReader::seek_mapped`]). Anything else, or a
//! file the kernel will not map, is read through the buffer.
//!
//! [`LogWriter`] writes the records liblcm's `lcm_eventlog_write_event`
//! writes, byte for byte, through buffers that a thread of its own writes
//! to the file.

use std::fs::File;
use std::io::{self, Read};
use std::path::Path;

use crate::eventlog::Event;

/// The sync word that begins every record.
pub const SYNC: u32 = 0xEDA1_DA01;

/// Bytes of a record's header after the sync word.
const HEADER: usize = 8 + 8 + 4 + 4;

/// The reader's buffer and each of the writer's, bytes.
const BUFFER: usize = 1 << 20;

/// Why a log could not be read on.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: io::Error,
    },
    /// The file ends inside a record.
    #[error("{path}: truncated record at byte {offset}: the file ends {missing} bytes short")]
    Truncated {
        /// The file.
        path: String,
        /// Offset of the record's sync word.
        offset: u64,
        /// Bytes missing to complete it.
        missing: u64,
    },
    /// A record's channel length is not in 1..1000 (liblcm's limit).
    #[error("{path}: corrupt record at byte {offset}: channel length {len} (must be 1 to 999)")]
    ChannelLength {
        /// The file.
        path: String,
        /// Offset of the record's sync word.
        offset: u64,
        /// The length read.
        len: i32,
    },
    /// A record's data length is negative.
    #[error("{path}: corrupt record at byte {offset}: data length {len}")]
    DataLength {
        /// The file.
        path: String,
        /// Offset of the record's sync word.
        offset: u64,
        /// The length read.
        len: i32,
    },
    /// A record is followed by bytes that do not begin the next one: one of
    /// its lengths is wrong, or the bytes after it are damaged.
    #[error(
        "{path}: corrupt record at byte {offset}: the bytes after it (byte {next}) do not begin a record"
    )]
    NoSyncAfter {
        /// The file.
        path: String,
        /// Offset of the record's sync word.
        offset: u64,
        /// Offset where the next sync word should be.
        next: u64,
    },
}

/// A read-only, private mapping of a file's first `len` bytes, unmapped on
/// drop.
struct Mapping {
    ptr: *mut libc::c_void,
    len: usize,
}

impl Mapping {
    /// Map all of `f` (a regular, non-empty file), or None.
    fn new(f: &File) -> Option<Self> {
        use std::os::fd::AsRawFd;
        let meta = f.metadata().ok()?;
        let len = usize::try_from(meta.len()).ok()?;
        if !meta.is_file() || len == 0 {
            return None;
        }
        // SAFETY: a fresh read-only private mapping of an open descriptor;
        // the kernel checks the descriptor and the length, and the result
        // is checked for MAP_FAILED before use.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ,
                libc::MAP_PRIVATE,
                f.as_raw_fd(),
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            return None;
        }
        // SAFETY: the range is the mapping just made. The advice only
        // tunes read-ahead; its failure changes nothing.
        unsafe { libc::madvise(ptr, len, libc::MADV_SEQUENTIAL) };
        Some(Self { ptr, len })
    }

    fn bytes(&self) -> &[u8] {
        // SAFETY: `ptr` is a live mapping of `len` readable bytes, unmapped
        // only when `self` drops. The file's bytes are not changed in
        // place by the programs that write logs (lcm-logger appends; a
        // shorter file is a new one), which is the mapping's one hazard.
        unsafe { std::slice::from_raw_parts(self.ptr as *const u8, self.len) }
    }
}

impl Drop for Mapping {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `new`, unmapped once.
        unsafe { libc::munmap(self.ptr, self.len) };
    }
}

// SAFETY: the mapping is read-only and owned: nothing aliases it mutably.
unsafe impl Send for Mapping {}

/// An event log opened for reading.
pub struct LogReader<R = File> {
    src: R,
    path: String,
    /// The file's bytes, mapped: then `pos` and `end` index them, and `buf`
    /// is unused.
    map: Option<Mapping>,
    buf: Box<[u8]>,
    /// A buffered record's channel and data bytes.
    channel: Vec<u8>,
    data: Vec<u8>,
    /// `buf[pos..end]` holds the bytes read but not used.
    pos: usize,
    end: usize,
    /// File offset of `buf[0]`.
    base: u64,
    eof: bool,
    /// Bytes skipped looking for a sync word.
    skipped: u64,
    done: bool,
}

impl LogReader<File> {
    /// Open `path`: mapped if it is a regular file that can be, buffered
    /// if not.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let f = Self::file(path)?;
        let map = Mapping::new(&f);
        let mut r = Self::new(f, &path.display().to_string());
        if let Some(m) = map {
            r.end = m.len;
            r.eof = true;
            r.buf = Box::new([]);
            r.map = Some(m);
        }
        Ok(r)
    }

    /// Open `path` through the buffer, never mapped.
    pub fn open_buffered(path: &Path) -> Result<Self, LogError> {
        Ok(Self::new(Self::file(path)?, &path.display().to_string()))
    }

    fn file(path: &Path) -> Result<File, LogError> {
        File::open(path).map_err(|source| LogError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// Whether the file is read through a memory mapping.
    pub fn is_mapped(&self) -> bool {
        self.map.is_some()
    }

    /// Go to byte `offset` of a mapped log (a [`LogReader::offset`] of a
    /// reader of the same file, before or after this one's), to read on
    /// from there as from the start: `false`, and nothing moved, when the
    /// log is not mapped or `offset` is past its end.
    pub fn seek_mapped(&mut self, offset: u64) -> bool {
        match (&self.map, usize::try_from(offset)) {
            (Some(m), Ok(o)) if o <= m.len => {
                self.pos = o;
                self.done = false;
                true
            }
            _ => false,
        }
    }
}

impl<R: Read> LogReader<R> {
    /// Read a log from `src`; `name` names it in errors.
    pub fn new(src: R, name: &str) -> Self {
        Self {
            src,
            path: name.to_string(),
            map: None,
            buf: vec![0; BUFFER].into_boxed_slice(),
            channel: Vec::new(),
            data: Vec::new(),
            pos: 0,
            end: 0,
            base: 0,
            eof: false,
            skipped: 0,
            done: false,
        }
    }

    /// Bytes skipped before a sync word so far (liblcm skips them silently).
    pub fn skipped_bytes(&self) -> u64 {
        self.skipped
    }

    /// Byte offset of the next byte to read.
    pub fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    fn io(&self, source: io::Error) -> LogError {
        LogError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn truncated(&self, offset: u64, missing: usize) -> LogError {
        LogError::Truncated {
            path: self.path.clone(),
            offset,
            missing: missing as u64,
        }
    }

    /// Make `n` (at most [`BUFFER`]) bytes available at `pos`, unless the
    /// file ends first; the bytes available.
    fn ensure(&mut self, n: usize) -> Result<usize, LogError> {
        while self.end - self.pos < n && !self.eof {
            if self.pos > 0 {
                self.buf.copy_within(self.pos..self.end, 0);
                self.base += self.pos as u64;
                self.end -= self.pos;
                self.pos = 0;
            }
            match self.src.read(&mut self.buf[self.end..]) {
                Ok(0) => self.eof = true,
                Ok(k) => self.end += k,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.io(e)),
            }
        }
        Ok(self.end - self.pos)
    }

    /// The bytes `pos` and `end` index: the mapping's or the buffer's.
    #[inline]
    fn bytes(&self) -> &[u8] {
        match &self.map {
            Some(m) => m.bytes(),
            None => &self.buf,
        }
    }

    fn word(&self) -> u32 {
        u32::from_be_bytes(
            self.bytes()[self.pos..self.pos + 4]
                .try_into()
                .expect("4 bytes"),
        )
    }

    /// Read the next event into `ev`, reusing its buffers: `Ok(true)`, or
    /// `Ok(false)` at the end of the log. After an error, every later call
    /// gives `Ok(false)`.
    pub fn read_into(&mut self, ev: &mut Event) -> Result<bool, LogError> {
        let Some(r) = self.next_record()? else {
            return Ok(false);
        };
        let (eventnum, timestamp, channel, data) = (r.eventnum, r.timestamp, r.channel, r.data);
        // All the channel's bytes, invalid UTF-8 replaced, as
        // [`crate::EventLog`] gives them.
        if ev.channel.as_bytes() != channel {
            ev.channel.clear();
            match std::str::from_utf8(channel) {
                Ok(c) => ev.channel.push_str(c),
                Err(_) => ev.channel.push_str(&String::from_utf8_lossy(channel)),
            }
        }
        ev.data.clear();
        ev.data.extend_from_slice(data);
        ev.eventnum = eventnum;
        ev.timestamp = timestamp;
        Ok(true)
    }

    /// The next record, borrowed from the reader until the next call: no
    /// copy of its bytes when the file is mapped. `Ok(None)` at the end of
    /// the log; after an error, every later call gives `Ok(None)`. The
    /// same records as [`LogReader::read_into`], with the channel's bytes
    /// as the file holds them.
    pub fn next_record(&mut self) -> Result<Option<Record<'_>>, LogError> {
        if self.done {
            return Ok(None);
        }
        let next = match self.mapped_record() {
            Some(r) => Ok(Some(r)),
            None => self.read_record(),
        };
        match next {
            Ok(Some((eventnum, timestamp, at))) => {
                let (channel, data) = match at {
                    Some((c, d)) => {
                        let b = self.bytes();
                        (&b[c.0..c.1], &b[d.0..d.1])
                    }
                    None => (&self.channel[..], &self.data[..]),
                };
                Ok(Some(Record {
                    eventnum,
                    timestamp,
                    channel,
                    data,
                }))
            }
            Ok(None) => {
                self.done = true;
                Ok(None)
            }
            Err(e) => {
                self.done = true;
                Err(e)
            }
        }
    }

    /// The common case of a mapped log, in one pass over the bytes: a
    /// well-formed record right at `pos`, followed by the next one's sync
    /// word or the end of the file. Anything else (bytes to skip, a bad
    /// length, a record cut short) is left to [`LogReader::read_record`],
    /// which then finds exactly what it always found.
    #[inline]
    fn mapped_record(&mut self) -> Option<(i64, i64, Option<Spans>)> {
        let b = self.map.as_ref()?.bytes();
        let p = self.pos;
        let h = b.get(p..p + 4 + HEADER)?;
        let be32 = |o: usize| u32::from_be_bytes(h[o..o + 4].try_into().expect("4 bytes"));
        let be64 = |o: usize| i64::from_be_bytes(h[o..o + 8].try_into().expect("8 bytes"));
        let (clen, dlen) = (be32(20) as i32, be32(24) as i32);
        if be32(0) != SYNC || !(1..1000).contains(&clen) || dlen < 0 {
            return None;
        }
        let c = p + 4 + HEADER;
        let d = c + clen as usize;
        let next = d + dlen as usize;
        match b.get(next..next + 4) {
            Some(w) if w != SYNC.to_be_bytes() => return None,
            None if next > b.len() => return None,
            _ => {}
        }
        let r = (be64(4), be64(12), Some(((c, d), (d, next))));
        self.pos = next;
        Some(r)
    }

    /// Read one record: its event number and timestamp, and where its
    /// channel's and data's bytes are in [`LogReader::bytes`] (mapped), or
    /// None when they were copied to `channel` and `data` (buffered).
    fn read_record(&mut self) -> Result<Option<(i64, i64, Option<Spans>)>, LogError> {
        // The sync word: a window sliding one byte at a time, as liblcm's.
        loop {
            if self.ensure(4)? < 4 {
                self.skipped += (self.end - self.pos) as u64;
                self.pos = self.end;
                return Ok(None);
            }
            if self.word() == SYNC {
                break;
            }
            self.pos += 1;
            self.skipped += 1;
        }
        let at = self.offset();
        self.pos += 4;
        let have = self.ensure(HEADER)?;
        if have < HEADER {
            self.pos = self.end;
            return Err(self.truncated(at, HEADER - have));
        }
        let h = &self.bytes()[self.pos..self.pos + HEADER];
        let i64_at = |o: usize| i64::from_be_bytes(h[o..o + 8].try_into().expect("8 bytes"));
        let i32_at = |o: usize| i32::from_be_bytes(h[o..o + 4].try_into().expect("4 bytes"));
        let (eventnum, timestamp, clen, dlen) = (i64_at(0), i64_at(8), i32_at(16), i32_at(20));
        self.pos += HEADER;
        if !(1..1000).contains(&clen) {
            return Err(LogError::ChannelLength {
                path: self.path.clone(),
                offset: at,
                len: clen,
            });
        }
        if dlen < 0 {
            return Err(LogError::DataLength {
                path: self.path.clone(),
                offset: at,
                len: dlen,
            });
        }
        let (clen, dlen) = (clen as usize, dlen as usize);
        let have = self.ensure(clen)?;
        if have < clen {
            self.pos = self.end;
            return Err(self.truncated(at, clen - have + dlen));
        }
        let spans = if self.map.is_some() {
            // Mapped: every byte the file held is there, in place.
            let c = (self.pos, self.pos + clen);
            self.pos += clen;
            if self.end - self.pos < dlen {
                let missing = dlen - (self.end - self.pos);
                self.pos = self.end;
                return Err(self.truncated(at, missing));
            }
            let d = (self.pos, self.pos + dlen);
            self.pos += dlen;
            Some((c, d))
        } else {
            self.channel.clear();
            self.channel
                .extend_from_slice(&self.buf[self.pos..self.pos + clen]);
            self.pos += clen;
            // The data: from the buffer, and past it straight from the
            // file, grown as the bytes arrive (a corrupt length costs no
            // more memory than the file holds).
            self.data.clear();
            let from_buf = dlen.min(self.end - self.pos);
            self.data
                .extend_from_slice(&self.buf[self.pos..self.pos + from_buf]);
            self.pos += from_buf;
            if from_buf < dlen {
                let rest = (dlen - from_buf) as u64;
                let got = (&mut self.src)
                    .take(rest)
                    .read_to_end(&mut self.data)
                    .map_err(|e| self.io(e))? as u64;
                self.base += got;
                if got < rest {
                    self.eof = true;
                    return Err(self.truncated(at, (rest - got) as usize));
                }
            }
            None
        };
        // liblcm 1.3 looks at the next four bytes: unless the file ends
        // first, they must be a sync word, or it drops this record and
        // stops.
        if self.ensure(4)? >= 4 && self.word() != SYNC {
            return Err(LogError::NoSyncAfter {
                path: self.path.clone(),
                offset: at,
                next: self.offset(),
            });
        }
        Ok(Some((eventnum, timestamp, spans)))
    }
}

/// Where a mapped record's channel and data are: `(start, end)` byte
/// offsets of each.
type Spans = ((usize, usize), (usize, usize));

/// One record of a log, borrowed from its [`LogReader`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record<'a> {
    /// The event number the logger gave it.
    pub eventnum: i64,
    /// Receive time, µs since the epoch.
    pub timestamp: i64,
    /// The channel's bytes (UTF-8 in any log LCM wrote).
    pub channel: &'a [u8],
    /// The message's bytes.
    pub data: &'a [u8],
}

/// Buffers of a [`LogWriter`]: one filling, the others with its writer
/// thread or waiting to be filled again.
const BUFFERS: usize = 3;

/// An event log opened for writing, natively: the records liblcm's
/// `lcm_eventlog_write_event` writes, byte for byte, numbered from 0,
/// through large buffers that a thread of its own writes to the file, so
/// that the kernel's copy of each buffer overlaps the filling of the next.
/// A failure to write is reported by a later `write` or by
/// [`LogWriter::finish`] (on drop, where an error can only be lost,
/// everything is still written if it can be).
pub struct LogWriter {
    /// Records not yet handed to the writer thread; handed over when
    /// they pass [`BUFFER`] bytes.
    buf: Vec<u8>,
    path: String,
    next: i64,
    /// Full buffers to the writer thread (None once closed).
    full: Option<std::sync::mpsc::SyncSender<Vec<u8>>>,
    /// Written buffers back from it, emptied.
    empty: std::sync::mpsc::Receiver<Vec<u8>>,
    /// The writer thread: what it ended with.
    thread: Option<std::thread::JoinHandle<io::Result<()>>>,
    /// A write has failed (and was reported): `finish` reports it again.
    failed: bool,
}

impl LogWriter {
    /// Create (or truncate) `path`, and start its writer thread.
    pub fn create(path: &Path) -> Result<Self, LogError> {
        let io_err = |source| LogError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut file = File::create(path).map_err(io_err)?;
        let (full, full_rx) = std::sync::mpsc::sync_channel::<Vec<u8>>(BUFFERS);
        let (empty_tx, empty) = std::sync::mpsc::sync_channel(BUFFERS);
        for _ in 1..BUFFERS {
            // Capacity for all of them: this never blocks.
            let _ = empty_tx.send(Vec::with_capacity(2 * BUFFER));
        }
        let thread = std::thread::Builder::new()
            .name("lcm-log-writer".into())
            .spawn(move || -> io::Result<()> {
                use std::io::Write;
                // Until the writer closes (or a write fails: then the
                // channels close, and the writer asks for this result).
                for mut b in full_rx {
                    file.write_all(&b)?;
                    b.clear();
                    // The channel holds every buffer: this never blocks.
                    let _ = empty_tx.send(b);
                }
                Ok(())
            })
            .map_err(io_err)?;
        Ok(Self {
            buf: Vec::with_capacity(2 * BUFFER),
            path: path.display().to_string(),
            next: 0,
            full: Some(full),
            empty,
            thread: Some(thread),
            failed: false,
        })
    }

    fn io(&self, source: io::Error) -> LogError {
        LogError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// Close the channel to the writer thread and wait for it: what it
    /// ended with (nothing to wait for once joined).
    fn join(&mut self) -> io::Result<()> {
        self.full = None;
        match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(io::Error::other("the log's writer thread panicked")),
            None => Ok(()),
        }
    }

    /// The writer thread's end after a hand-over failed: its error, or one
    /// saying it stopped.
    fn stopped(&mut self) -> LogError {
        self.failed = true;
        let e = self
            .join()
            .err()
            .unwrap_or_else(|| io::Error::other("the log's writer thread stopped"));
        self.io(e)
    }

    /// Append an event, numbered after the last.
    pub fn write(&mut self, timestamp: i64, channel: &str, data: &[u8]) -> Result<(), LogError> {
        self.write_bytes(timestamp, channel.as_bytes(), data)
    }

    /// [`LogWriter::write`] with the channel as bytes (a [`Record`]'s).
    pub fn write_bytes(
        &mut self,
        timestamp: i64,
        channel: &[u8],
        data: &[u8],
    ) -> Result<(), LogError> {
        let (Ok(clen), Ok(dlen)) = (i32::try_from(channel.len()), i32::try_from(data.len())) else {
            return Err(self.io(io::Error::new(
                io::ErrorKind::InvalidInput,
                "a channel or message over 2 GiB",
            )));
        };
        let mut h = [0u8; 4 + HEADER];
        h[..4].copy_from_slice(&SYNC.to_be_bytes());
        h[4..12].copy_from_slice(&self.next.to_be_bytes());
        h[12..20].copy_from_slice(&timestamp.to_be_bytes());
        h[20..24].copy_from_slice(&clen.to_be_bytes());
        h[24..28].copy_from_slice(&dlen.to_be_bytes());
        // Appended to the buffer (three copies of a few dozen bytes, with
        // no call into the writer's machinery per part), which goes to the
        // file in pieces of about a megabyte.
        self.buf.extend_from_slice(&h);
        self.buf.extend_from_slice(channel);
        self.buf.extend_from_slice(data);
        self.next += 1;
        if self.buf.len() >= BUFFER {
            self.flush()?;
        }
        Ok(())
    }

    /// Hand the buffer to the writer thread and take an empty one,
    /// waiting for one while all the others are being written.
    fn flush(&mut self) -> Result<(), LogError> {
        let Ok(fresh) = self.empty.recv() else {
            return Err(self.stopped());
        };
        let full = std::mem::replace(&mut self.buf, fresh);
        match self.full.as_ref().map(|tx| tx.send(full)) {
            Some(Ok(())) => Ok(()),
            _ => Err(self.stopped()),
        }
    }

    /// Hand over what is left, close, and wait for the writer thread.
    fn close(&mut self) -> Result<(), LogError> {
        if self.thread.is_none() {
            return match self.failed {
                true => Err(self.io(io::Error::other("an earlier write to the log failed"))),
                false => Ok(()),
            };
        }
        if !self.buf.is_empty() {
            let rest = std::mem::take(&mut self.buf);
            if self
                .full
                .as_ref()
                .map(|tx| tx.send(rest))
                .is_none_or(|r| r.is_err())
            {
                return Err(self.stopped());
            }
        }
        self.join().map_err(|e| {
            self.failed = true;
            self.io(e)
        })
    }

    /// Write what is left and close, reporting any failure to write.
    pub fn finish(mut self) -> Result<(), LogError> {
        self.close()
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        // What `finish` was not called for (an error elsewhere): written
        // if it can be; a failure here has nobody to tell.
        self.close().ok();
    }
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = Result<Event, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        let mut ev = Event {
            eventnum: 0,
            timestamp: 0,
            channel: String::new(),
            data: Vec::new(),
        };
        match self.read_into(&mut ev) {
            Ok(true) => Some(Ok(ev)),
            Ok(false) => None,
            Err(e) => Some(Err(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(out: &mut Vec<u8>, num: i64, ts: i64, ch: &str, data: &[u8]) {
        out.extend_from_slice(&SYNC.to_be_bytes());
        out.extend_from_slice(&num.to_be_bytes());
        out.extend_from_slice(&ts.to_be_bytes());
        out.extend_from_slice(&(ch.len() as i32).to_be_bytes());
        out.extend_from_slice(&(data.len() as i32).to_be_bytes());
        out.extend_from_slice(ch.as_bytes());
        out.extend_from_slice(data);
    }

    fn read(bytes: &[u8]) -> (Vec<Event>, Option<String>, u64) {
        let mut r = LogReader::new(bytes, "t.lcmlog");
        let mut evs = Vec::new();
        let mut err = None;
        for e in r.by_ref() {
            match e {
                Ok(e) => evs.push(e),
                Err(e) => err = Some(e.to_string()),
            }
        }
        (evs, err, r.skipped_bytes())
    }

    #[test]
    fn a_failed_write_is_reported_with_its_path() {
        // /dev/full takes the open and refuses every write (ENOSPC): the
        // writer thread's error comes back through a later write or
        // finish, and a writer dropped without finish neither hangs nor
        // panics.
        let full = Path::new("/dev/full");
        if !full.exists() {
            return;
        }
        let data = [7u8; 1000];
        let mut w = LogWriter::create(full).unwrap();
        let mut failed = None;
        for k in 0..5000 {
            if let Err(e) = w.write(k, "CH", &data) {
                failed = Some(e);
                break;
            }
        }
        let e = match failed {
            Some(e) => {
                // And finish, after a failed write, says so again.
                assert!(w.finish().is_err());
                e
            }
            None => w.finish().unwrap_err(),
        };
        let text = e.to_string();
        assert!(text.contains("/dev/full"), "{text}");
        assert!(
            matches!(e, LogError::Io { ref source, .. }
            if source.raw_os_error() == Some(28)),
            "{text}"
        );
        let mut w = LogWriter::create(full).unwrap();
        for k in 0..3000 {
            let _ = w.write(k, "CH", &data);
        }
        drop(w);
        // A writer that fails nothing writes every byte, across buffers.
        let dir = std::env::temp_dir().join(format!("lcm-writer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("log");
        let mut w = LogWriter::create(&p).unwrap();
        let mut expected = Vec::new();
        for k in 0..5000i64 {
            let d = [(k % 251) as u8; 700];
            w.write(k * 10, "CHANNEL", &d).unwrap();
            record(&mut expected, k, k * 10, "CHANNEL", &d);
        }
        w.finish().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), expected);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_mapped_log_is_read_again_from_an_offset() {
        // Each record's offset, and garbage before the first (which is
        // skipped; between records it would be damage): a reader sent back
        // (or ahead) to an offset reads on as from there, after its end
        // too; a buffered reader is not moved.
        let mut b = Vec::new();
        let mut offsets = Vec::new();
        for k in 0..6i64 {
            if k == 0 {
                b.extend_from_slice(b"junk");
            }
            offsets.push(b.len() as u64);
            record(&mut b, k, 100 + k, "CH", &[k as u8; 5]);
        }
        let dir = std::env::temp_dir().join(format!("lcm-seek-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("log");
        std::fs::write(&p, &b).unwrap();
        let mut r = LogReader::open(&p).unwrap();
        assert!(r.is_mapped());
        let mut starts = Vec::new();
        loop {
            let at = r.offset();
            let Some(ev) = r.next_record().unwrap() else {
                break;
            };
            starts.push((at, ev.eventnum));
        }
        for &(at, num) in starts.iter().rev() {
            assert!(r.seek_mapped(at));
            let rest: Vec<i64> =
                std::iter::from_fn(|| r.next_record().unwrap().map(|e| e.eventnum)).collect();
            assert_eq!(rest, (num..6).collect::<Vec<_>>(), "from offset {at}");
        }
        // The offset before the garbage finds the record after it, and a
        // record's own offset that record.
        assert!(r.seek_mapped(0));
        assert_eq!(r.next_record().unwrap().unwrap().eventnum, 0);
        assert!(r.seek_mapped(offsets[3]));
        assert_eq!(r.next_record().unwrap().unwrap().eventnum, 3);
        assert!(r.seek_mapped(b.len() as u64));
        assert!(r.next_record().unwrap().is_none());
        assert!(!r.seek_mapped(b.len() as u64 + 1));
        let mut buffered = LogReader::open_buffered(&p).unwrap();
        assert!(!buffered.seek_mapped(0));
        assert_eq!(buffered.next_record().unwrap().unwrap().eventnum, 0);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn records_garbage_and_ends() {
        let mut b = Vec::new();
        b.extend_from_slice(b"\x00\xED\xA1junk");
        record(&mut b, 0, 10, "A", b"xyz");
        record(&mut b, 1, 20, "BB", b"");
        let (evs, err, skipped) = read(&b);
        assert_eq!(evs.len(), 2);
        assert_eq!(
            (evs[0].channel.as_str(), &evs[0].data[..]),
            ("A", &b"xyz"[..])
        );
        assert_eq!((evs[1].eventnum, evs[1].timestamp), (1, 20));
        assert_eq!(err, None);
        assert_eq!(skipped, 7, "bytes before the first record are skipped");
        // Between records they end the log, with the record before them.
        let mut g = Vec::new();
        record(&mut g, 0, 10, "A", b"xyz");
        g.extend_from_slice(b"junk");
        record(&mut g, 1, 20, "BB", b"");
        let (evs, err, _) = read(&g);
        assert!(evs.is_empty());
        assert_eq!(
            err.unwrap(),
            "t.lcmlog: corrupt record at byte 0: the bytes after it (byte 32) do not begin a record"
        );
        // Cut inside the second record's data: the first, then an error
        // naming the second's offset.
        let mut c = Vec::new();
        record(&mut c, 0, 10, "A", b"xyz");
        let second = c.len();
        record(&mut c, 1, 20, "BB", b"12345");
        c.truncate(c.len() - 2);
        let (evs, err, _) = read(&c);
        assert_eq!(evs.len(), 1);
        assert_eq!(
            err.unwrap(),
            format!("t.lcmlog: truncated record at byte {second}: the file ends 2 bytes short")
        );
        // A channel length liblcm refuses.
        let mut d = Vec::new();
        record(&mut d, 0, 10, "A", b"");
        d[20..24].copy_from_slice(&1000i32.to_be_bytes());
        let (evs, err, _) = read(&d);
        assert!(evs.is_empty());
        assert!(err.unwrap().contains("channel length 1000"));
        let (evs, err, _) = read(b"");
        assert!(evs.is_empty() && err.is_none());
    }
}
