//! Fault injection: what a test can do to the emulated drives, from the
//! command line (`--inject 2.5:3:fault:0x2310`) or as a line on the control
//! FIFO (`3 fault 0x2310`).

use thiserror::Error;

/// One injected fault or repair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// Raise an EMCY with this code and go to Fault.
    Fault(u16),
    /// Stop or restart the heartbeat producer.
    HeartbeatStop,
    HeartbeatStart,
    /// Stop or restart answering SDOs.
    SdoMute,
    SdoUnmute,
    /// Leave the bus entirely (a dead drive).
    Silent,
    /// Undo `HeartbeatStop`, `SdoMute` and `Silent`.
    Recover,
    /// Power-cycle: boot-up again with power-on values.
    Reboot,
    /// Set a dictionary value as the vendor's tool would (no SDO checks):
    /// `set INDEX SUB VALUE`.
    Set {
        index: u16,
        sub: u8,
        value: u32,
    },
    /// Flood the bus with high-priority frames for this many seconds.
    Flood(f64),
    /// Put an error frame on the bus: controller error-passive.
    ErrorPassive,
    /// Put an error frame on the bus: bus-off.
    BusOff,
}

/// An action for a node (0: every node, or the bus).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Injection {
    pub node: u8,
    pub action: Action,
}

#[derive(Debug, Error, PartialEq)]
pub enum InjectError {
    #[error("unknown fault kind {0:?} (fault CODE, heartbeat-stop, heartbeat-start, sdo-mute, sdo-unmute, silent, recover, reboot, set INDEX SUB VALUE, flood SECONDS, error-passive, bus-off)")]
    Kind(String),
    #[error("bad number {0:?}")]
    Number(String),
    #[error("expected NODE KIND [ARG...], got {0:?}")]
    Shape(String),
}

fn number(s: &str) -> Result<u32, InjectError> {
    let r = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u32::from_str_radix(h, 16),
        None => s.parse(),
    };
    r.map_err(|_| InjectError::Number(s.into()))
}

/// Every whole line the control FIFO holds now, each given to `f`
/// without its newline; stops at `WouldBlock` (a non-blocking FIFO with
/// nothing more) or at the end of input. A writer may deliver a line in
/// pieces (`writeln!` writes the text and its newline apart), so a line
/// whose newline has not come yet stays in `pending` for the next call
/// instead of being dropped. Any other error is returned.
pub fn read_lines<R: std::io::BufRead>(
    r: &mut R,
    pending: &mut String,
    mut f: impl FnMut(&str),
) -> std::io::Result<()> {
    loop {
        match r.read_line(pending) {
            Ok(_) if pending.ends_with('\n') => {
                f(pending.trim_end_matches(['\n', '\r']));
                pending.clear();
            }
            // The end of input, or a line without its newline yet.
            Ok(_) => return Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(()),
            Err(e) => return Err(e),
        }
    }
}

/// Parse `NODE KIND [ARG...]` (words separated by spaces or colons).
pub fn parse(line: &str) -> Result<Injection, InjectError> {
    let w: Vec<&str> = line.split([' ', ':']).filter(|s| !s.is_empty()).collect();
    if w.len() < 2 || w.len() > 5 {
        return Err(InjectError::Shape(line.into()));
    }
    let node = u8::try_from(number(w[0])?).map_err(|_| InjectError::Number(w[0].into()))?;
    if w[1] == "set" {
        let [_, _, i, s, v] = w[..] else {
            return Err(InjectError::Shape(line.into()));
        };
        let index = u16::try_from(number(i)?).map_err(|_| InjectError::Number(i.into()))?;
        let sub = u8::try_from(number(s)?).map_err(|_| InjectError::Number(s.into()))?;
        return Ok(Injection {
            node,
            action: Action::Set {
                index,
                sub,
                value: number(v)?,
            },
        });
    }
    if w.len() > 3 {
        return Err(InjectError::Shape(line.into()));
    }
    let arg = w.get(2).copied();
    let action = match (w[1], arg) {
        ("fault", Some(c)) => {
            Action::Fault(u16::try_from(number(c)?).map_err(|_| InjectError::Number(c.into()))?)
        }
        ("heartbeat-stop", None) => Action::HeartbeatStop,
        ("heartbeat-start", None) => Action::HeartbeatStart,
        ("sdo-mute", None) => Action::SdoMute,
        ("sdo-unmute", None) => Action::SdoUnmute,
        ("silent", None) => Action::Silent,
        ("recover", None) => Action::Recover,
        ("reboot", None) => Action::Reboot,
        ("flood", Some(s)) => Action::Flood(s.parse().map_err(|_| InjectError::Number(s.into()))?),
        ("error-passive", None) => Action::ErrorPassive,
        ("bus-off", None) => Action::BusOff,
        (k, _) => return Err(InjectError::Kind(k.into())),
    };
    Ok(Injection { node, action })
}

/// Parse a timed injection `SECONDS:NODE:KIND[:ARG]`.
pub fn parse_timed(s: &str) -> Result<(f64, Injection), InjectError> {
    let (t, rest) = s
        .split_once(':')
        .ok_or_else(|| InjectError::Shape(s.into()))?;
    let t: f64 = t.parse().map_err(|_| InjectError::Number(t.into()))?;
    Ok((t, parse(rest)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reader that hands out its pieces one `read` at a time, with
    /// `WouldBlock` between them, as a non-blocking FIFO does while its
    /// writer is between two writes.
    struct Pieces(Vec<Option<&'static str>>);

    impl std::io::Read for Pieces {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.0.is_empty() {
                return Err(std::io::ErrorKind::WouldBlock.into());
            }
            match self.0.remove(0) {
                None => Err(std::io::ErrorKind::WouldBlock.into()),
                Some(p) => {
                    buf[..p.len()].copy_from_slice(p.as_bytes());
                    Ok(p.len())
                }
            }
        }
    }

    #[test]
    fn a_line_written_in_pieces_is_read_whole() {
        // `writeln!` on a FIFO: the text, then its newline, with the
        // reader polling in between; then two lines in one write.
        let mut r = std::io::BufReader::new(Pieces(vec![
            Some("2 heartbeat-start"),
            None,
            Some("\n"),
            Some("1 fault 0x2310\n3 reboot\n"),
            None,
        ]));
        let mut pending = String::new();
        let mut got = Vec::new();
        read_lines(&mut r, &mut pending, |l| got.push(l.to_string())).unwrap();
        assert!(got.is_empty(), "{got:?}");
        assert_eq!(pending, "2 heartbeat-start");
        read_lines(&mut r, &mut pending, |l| got.push(l.to_string())).unwrap();
        assert_eq!(got, ["2 heartbeat-start", "1 fault 0x2310", "3 reboot"]);
        assert!(pending.is_empty());
        for l in &got {
            parse(l).unwrap();
        }
    }

    #[test]
    fn parses_lines_and_timed_specs() {
        assert_eq!(
            parse("3 fault 0x2310").unwrap(),
            Injection {
                node: 3,
                action: Action::Fault(0x2310)
            }
        );
        assert_eq!(
            parse_timed("2.5:1:silent").unwrap(),
            (
                2.5,
                Injection {
                    node: 1,
                    action: Action::Silent
                }
            )
        );
        assert_eq!(parse("0 flood 1.5").unwrap().action, Action::Flood(1.5));
        assert!(matches!(parse("1 explode"), Err(InjectError::Kind(_))));
        assert!(matches!(parse("1 fault"), Err(InjectError::Kind(_))));
        assert!(matches!(parse("300 reboot"), Err(InjectError::Number(_))));
        assert_eq!(
            parse("2 set 0x608B 0 0xFD").unwrap().action,
            Action::Set {
                index: 0x608B,
                sub: 0,
                value: 0xFD
            }
        );
        assert!(matches!(
            parse("2 set 0x608B 0"),
            Err(InjectError::Shape(_))
        ));
        assert!(matches!(parse("2 reboot 1 2"), Err(InjectError::Shape(_))));
    }
}
