//! The native log reader against liblcm's: the same events, field for
//! field, on the golden log (recorded by Debian's lcm-logger), on a log
//! liblcm wrote with every size of record, and on thousands of damaged
//! copies of both (cut at any byte, bytes flipped, garbage inserted), where
//! it must also never panic and end with an error naming the offset when
//! liblcm stops early; and on a length liblcm itself crashes on.

use std::path::{Path, PathBuf};

use lcm::{Event, EventLog, LogReader, Mode};

const GOLDEN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/golden/trapezoid-realistic.lcmlog"
);

fn liblcm(path: &Path) -> Vec<Event> {
    EventLog::open(path, Mode::Read).unwrap().collect()
}

/// The native reader's events, and its error (if any) as text. The file
/// is read three ways, which must agree: mapped (`open`), buffered
/// (`open_buffered`), and as borrowed records (`next_record`).
fn native(path: &Path) -> (Vec<Event>, Option<String>) {
    let read = |mut r: LogReader| {
        let mut evs = Vec::new();
        let mut err = None;
        for e in r.by_ref() {
            match e {
                Ok(e) => evs.push(e),
                Err(e) => {
                    assert!(err.is_none(), "a second error after {err:?}");
                    err = Some(e.to_string());
                }
            }
        }
        (evs, err)
    };
    let mapped = LogReader::open(path).unwrap();
    let len = std::fs::metadata(path).unwrap().len();
    assert_eq!(mapped.is_mapped(), len > 0, "a non-empty file is mapped");
    let a = read(mapped);
    let b = read(LogReader::open_buffered(path).unwrap());
    assert_eq!(a, b, "mapped and buffered reads differ");
    let mut r = LogReader::open(path).unwrap();
    let mut records = Vec::new();
    let err = loop {
        match r.next_record() {
            Ok(Some(rec)) => records.push(Event {
                eventnum: rec.eventnum,
                timestamp: rec.timestamp,
                channel: String::from_utf8_lossy(rec.channel).into_owned(),
                data: rec.data.to_vec(),
            }),
            Ok(None) => break None,
            Err(e) => break Some(e.to_string()),
        }
    };
    assert!(matches!(r.next_record(), Ok(None)), "nothing after the end");
    assert_eq!((&records, &err), (&a.0, &a.1), "records differ from events");
    a
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tt-logfile-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// A small deterministic generator (xorshift), so that every run damages
/// the logs the same way.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

#[test]
fn the_golden_log_reads_the_same() {
    let path = Path::new(GOLDEN);
    let a = liblcm(path);
    let (b, err) = native(path);
    assert!(a.len() > 1000, "{} events", a.len());
    assert_eq!(err, None);
    assert_eq!(a, b);
}

#[test]
fn every_record_size_reads_the_same() {
    let path = tmp("sizes.lcmlog");
    {
        let mut w = EventLog::open(&path, Mode::Write).unwrap();
        let mut rng = Rng(42);
        for k in 0..2000i64 {
            let clen = 1 + rng.below(120);
            let ch: String = (0..clen)
                .map(|i| (b'A' + ((k as usize + i) % 26) as u8) as char)
                .collect();
            let dlen = match k % 10 {
                // A few larger than the reader's 1 MiB buffer.
                _ if k % 400 == 3 => (1 << 20) + rng.below(2 << 20),
                0 => 0,
                1 => 65_536 + rng.below(70_000),
                _ => rng.below(600),
            };
            let data: Vec<u8> = (0..dlen).map(|_| rng.next() as u8).collect();
            w.write(k * 1000 + rng.below(999) as i64, &ch, &data)
                .unwrap();
        }
    }
    let a = liblcm(&path);
    let (b, err) = native(&path);
    assert_eq!(a.len(), 2000);
    assert_eq!(err, None);
    assert_eq!(a, b);
}

/// Compare on one damaged file: the native reader's events are liblcm's;
/// if liblcm stopped before the end of the file, the native reader says
/// where.
fn same_on(bytes: &[u8], name: &str) -> bool {
    let path = tmp(name);
    std::fs::write(&path, bytes).unwrap();
    let a = liblcm(&path);
    let (b, err) = native(&path);
    assert_eq!(a, b, "{name}: events differ");
    if let Some(e) = &err {
        assert!(e.contains(" at byte "), "{name}: {e}");
    }
    err.is_some()
}

#[test]
fn damaged_logs_read_the_same_and_say_where() {
    let golden = std::fs::read(GOLDEN).unwrap();
    let mut rng = Rng(7);
    let mut errors = 0;
    let mut cases = 0;
    // Cut at every byte of the first three records, and at random bytes.
    for cut in (0..200).chain((0..300).map(|_| rng.below(golden.len()))) {
        errors += usize::from(same_on(&golden[..cut], "cut.lcmlog"));
        cases += 1;
    }
    // One to eight bytes flipped, anywhere.
    for _ in 0..600 {
        let mut b = golden.clone();
        for _ in 0..1 + rng.below(8) {
            let i = rng.below(b.len());
            b[i] ^= 1 << rng.below(8);
        }
        errors += usize::from(same_on(&b, "flip.lcmlog"));
        cases += 1;
    }
    // Garbage inserted between or inside records, and a length field set to
    // something absurd (liblcm must neither allocate it nor hang).
    for _ in 0..300 {
        let mut b = golden.clone();
        let at = rng.below(b.len());
        let junk: Vec<u8> = (0..1 + rng.below(40)).map(|_| rng.next() as u8).collect();
        b.splice(at..at, junk);
        errors += usize::from(same_on(&b, "junk.lcmlog"));
        cases += 1;
    }
    // A data length of i32::MAX: liblcm 1.3.1 crashes on it (its
    // `calloc(datalen + 1)` overflows, and it reads into the null pointer),
    // so the native reader alone is asked, and must say where.
    let mut b = golden.clone();
    let channel_len = u32::from_be_bytes(b[20..24].try_into().unwrap()) as usize;
    b[24..28].copy_from_slice(&i32::MAX.to_be_bytes());
    let path = tmp("huge.lcmlog");
    std::fs::write(&path, &b).unwrap();
    let (evs, err) = native(&path);
    assert!(evs.is_empty());
    assert_eq!(
        err.as_deref()
            .map(|e| e.split(": ").skip(1).collect::<Vec<_>>().join(": ")),
        Some(format!(
            "truncated record at byte 0: the file ends {} bytes short",
            i32::MAX as usize - (b.len() - 28 - channel_len)
        ))
    );
    println!("{cases} damaged logs read the same as liblcm; {errors} ended with an error naming the offset");
    assert!(errors > 100, "damage should usually be reported: {errors}");
}

/// The native writer writes what liblcm's writes, byte for byte.
#[test]
fn the_native_writer_writes_liblcms_bytes() {
    let (a, b) = (tmp("w-liblcm.lcmlog"), tmp("w-native.lcmlog"));
    {
        let mut la = EventLog::open(&a, Mode::Write).unwrap();
        let mut lb = lcm::LogWriter::create(&b).unwrap();
        let mut rng = Rng(99);
        for k in 0..3000i64 {
            let ch = format!("CH_{}", rng.below(50));
            // Now and then a record larger than the writer's buffer.
            let n = if k % 700 == 5 {
                (1 << 20) + rng.below(1 << 21)
            } else {
                rng.below(300)
            };
            let data: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
            la.write(k * 7, &ch, &data).unwrap();
            lb.write(k * 7, &ch, &data).unwrap();
        }
        lb.finish().unwrap();
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    // Dropped without `finish`, a writer still writes what it holds.
    let c = tmp("w-dropped.lcmlog");
    {
        let mut lc = lcm::LogWriter::create(&c).unwrap();
        lc.write(1, "A", b"xyz").unwrap();
        assert_eq!(std::fs::metadata(&c).unwrap().len(), 0, "still buffered");
    }
    let evs = liblcm(&c);
    assert_eq!(evs.len(), 1);
    assert_eq!(
        (evs[0].channel.as_str(), &evs[0].data[..]),
        ("A", &b"xyz"[..])
    );
}
