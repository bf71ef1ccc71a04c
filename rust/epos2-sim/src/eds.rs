//! Electronic Data Sheets (CiA 306): the object dictionary of a CANopen
//! device as data. The emulator serves whatever dictionary its EDS lists,
//! with the types, access rights, defaults and limits the file gives, so
//! swapping the file is all it takes to emulate another drive's dictionary.
//!
//! The parser reads the subset of CiA 306 that device EDS files use:
//! `[DeviceInfo]`, one section per object (`[6040]`) and per sub-index
//! (`[1018sub2]`), with `ObjectType`, `DataType`, `AccessType`,
//! `DefaultValue` (including `$NODEID+` offsets), `LowLimit`, `HighLimit`
//! and `PDOMapping`. Keys and hex digits are case-insensitive; `;` starts a
//! comment.

use std::collections::BTreeMap;
use std::path::Path;

use thiserror::Error;

/// The EDS committed with the project: a Maxon EPOS2 70/10, firmware 0x2122.
pub const EPOS2_EDS: &str = include_str!("../../../config/eds/epos2-70-10.eds");

/// A malformed EDS; `line` is 1-based (0: the file as a whole).
#[derive(Debug, Error, PartialEq)]
#[error("{origin}:{line}: {msg}")]
pub struct EdsError {
    pub origin: String,
    pub line: usize,
    pub msg: String,
}

/// CiA 301 basic data types (the `DataType` codes of CiA 306).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DataType {
    Boolean,
    Integer8,
    Integer16,
    Integer32,
    Unsigned8,
    Unsigned16,
    Unsigned32,
    Unsigned64,
    Integer64,
    VisibleString,
    OctetString,
    Domain,
}

impl DataType {
    fn from_code(code: u32) -> Option<DataType> {
        Some(match code {
            0x01 => DataType::Boolean,
            0x02 => DataType::Integer8,
            0x03 => DataType::Integer16,
            0x04 => DataType::Integer32,
            0x05 => DataType::Unsigned8,
            0x06 => DataType::Unsigned16,
            0x07 => DataType::Unsigned32,
            0x09 => DataType::VisibleString,
            0x0A => DataType::OctetString,
            0x0F => DataType::Domain,
            0x15 => DataType::Integer64,
            0x1B => DataType::Unsigned64,
            _ => return None,
        })
    }

    /// Size in bytes of a fixed-size type; `None` for strings and domains.
    pub fn size(self) -> Option<u8> {
        match self {
            DataType::Boolean | DataType::Integer8 | DataType::Unsigned8 => Some(1),
            DataType::Integer16 | DataType::Unsigned16 => Some(2),
            DataType::Integer32 | DataType::Unsigned32 => Some(4),
            DataType::Integer64 | DataType::Unsigned64 => Some(8),
            DataType::VisibleString | DataType::OctetString | DataType::Domain => None,
        }
    }

    /// Whether values are two's-complement signed.
    pub fn signed(self) -> bool {
        matches!(
            self,
            DataType::Integer8 | DataType::Integer16 | DataType::Integer32 | DataType::Integer64
        )
    }

    /// The number a raw little-endian value of this type stands for.
    pub fn interpret(self, raw: u64) -> i128 {
        let bits = 8 * self.size().unwrap_or(8) as u32;
        let raw = if bits >= 64 {
            raw
        } else {
            raw & ((1u64 << bits) - 1)
        };
        if self.signed() && bits < 128 {
            let shift = 64 - bits;
            ((raw << shift) as i64 >> shift) as i128
        } else {
            raw as i128
        }
    }

    /// The raw value of a number of this type (two's complement, cut to
    /// the type's size).
    pub fn raw(self, v: i128) -> u64 {
        let bits = 8 * self.size().unwrap_or(8) as u32;
        let r = v as u64;
        if bits >= 64 {
            r
        } else {
            r & ((1u64 << bits) - 1)
        }
    }
}

/// Access rights (CiA 306 `AccessType`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Read only; may change (a measured value).
    Ro,
    /// Write only.
    Wo,
    /// Read and write.
    Rw,
    /// Read and write, mappable on a TPDO (process input).
    Rwr,
    /// Read and write, mappable on an RPDO (process output).
    Rww,
    /// Read only, never changes.
    Const,
}

impl Access {
    fn parse(s: &str) -> Option<Access> {
        Some(match s.to_ascii_lowercase().as_str() {
            "ro" => Access::Ro,
            "wo" => Access::Wo,
            "rw" => Access::Rw,
            "rwr" => Access::Rwr,
            "rww" => Access::Rww,
            "const" => Access::Const,
            _ => return None,
        })
    }
    /// An SDO upload is allowed.
    pub fn readable(self) -> bool {
        self != Access::Wo
    }
    /// An SDO download is allowed.
    pub fn writable(self) -> bool {
        matches!(self, Access::Wo | Access::Rw | Access::Rwr | Access::Rww)
    }
}

/// A value that may be relative to the node ID (`$NODEID+0x180`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Value {
    pub node_relative: bool,
    pub value: i128,
}

impl Value {
    /// The value on node `node`.
    pub fn on(self, node: u8) -> i128 {
        self.value + if self.node_relative { node as i128 } else { 0 }
    }
}

/// One sub-index of the dictionary.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub name: String,
    pub data_type: DataType,
    pub access: Access,
    /// Power-on value; 0 where the EDS gives none.
    pub default: Value,
    pub low: Option<i128>,
    pub high: Option<i128>,
    /// May be mapped into a PDO.
    pub pdo_mapping: bool,
}

impl Entry {
    /// The raw power-on value on node `node`.
    pub fn default_raw(&self, node: u8) -> u64 {
        self.data_type.raw(self.default.on(node))
    }
}

/// What `[DeviceInfo]` says of the device.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DeviceInfo {
    pub vendor_name: String,
    pub vendor_number: u32,
    pub product_name: String,
    pub product_number: u32,
    pub revision_number: u32,
}

/// A parsed EDS: the device and its dictionary, keyed by (index, sub).
#[derive(Clone, Debug, PartialEq)]
pub struct Eds {
    pub device: DeviceInfo,
    pub entries: BTreeMap<(u16, u8), Entry>,
}

fn number(s: &str) -> Option<i128> {
    let s = s.trim();
    let (neg, body) = match s.strip_prefix('-') {
        Some(b) => (true, b),
        None => (false, s),
    };
    let v = match body.strip_prefix("0x").or_else(|| body.strip_prefix("0X")) {
        Some(h) => i128::from_str_radix(h, 16).ok()?,
        None => body.parse::<i128>().ok()?,
    };
    Some(if neg { -v } else { v })
}

fn value(s: &str) -> Option<Value> {
    let t = s.trim();
    let upper = t.to_ascii_uppercase();
    if let Some(rest) = upper.strip_prefix("$NODEID") {
        let rest = rest.trim();
        let v = if rest.is_empty() {
            0
        } else {
            number(rest.strip_prefix('+')?)?
        };
        return Some(Value {
            node_relative: true,
            value: v,
        });
    }
    // "0x180+$NODEID" is also seen in the wild.
    if let Some(base) = upper.strip_suffix("$NODEID") {
        let base = base.trim().strip_suffix('+')?;
        return Some(Value {
            node_relative: true,
            value: number(base)?,
        });
    }
    Some(Value {
        node_relative: false,
        value: number(t)?,
    })
}

/// A section header: an object `[XXXX]` or a sub-index `[XXXXsubN]`.
fn object_section(name: &str) -> Option<(u16, Option<u8>)> {
    let lower = name.to_ascii_lowercase();
    let (idx, sub) = match lower.split_once("sub") {
        Some((i, s)) => (i, Some(s)),
        None => (lower.as_str(), None),
    };
    if idx.len() != 4 || !idx.chars().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    let index = u16::from_str_radix(idx, 16).ok()?;
    let sub = match sub {
        Some(s) => Some(u8::from_str_radix(s, 16).ok()?),
        None => None,
    };
    Some((index, sub))
}

struct Section {
    line: usize,
    keys: BTreeMap<String, (usize, String)>,
}

impl Eds {
    /// The committed EPOS2 70/10 dictionary.
    pub fn epos2() -> Eds {
        Eds::parse(EPOS2_EDS, "config/eds/epos2-70-10.eds").expect("the committed EDS parses")
    }

    /// Read and parse an EDS file.
    pub fn load(path: &Path) -> Result<Eds, EdsError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| EdsError {
            origin: origin.clone(),
            line: 0,
            msg: format!("cannot read: {e}"),
        })?;
        Eds::parse(&text, &origin)
    }

    /// Parse EDS text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Eds, EdsError> {
        let err = |line: usize, msg: String| EdsError {
            origin: origin.to_string(),
            line,
            msg,
        };
        let mut sections: BTreeMap<String, Section> = BTreeMap::new();
        let mut current: Option<String> = None;
        for (n, raw) in text.lines().enumerate() {
            let line = n + 1;
            let l = raw.split(';').next().unwrap_or("").trim();
            if l.is_empty() {
                continue;
            }
            if let Some(rest) = l.strip_prefix('[') {
                let name = rest
                    .strip_suffix(']')
                    .ok_or_else(|| err(line, "unterminated section header".into()))?
                    .trim()
                    .to_ascii_lowercase();
                if sections.contains_key(&name) {
                    return Err(err(line, format!("section [{name}] appears twice")));
                }
                sections.insert(
                    name.clone(),
                    Section {
                        line,
                        keys: BTreeMap::new(),
                    },
                );
                current = Some(name);
                continue;
            }
            let (k, v) = l
                .split_once('=')
                .ok_or_else(|| err(line, format!("expected key=value, got {l:?}")))?;
            let s = current
                .as_ref()
                .and_then(|c| sections.get_mut(c))
                .ok_or_else(|| err(line, "a key before any section".into()))?;
            s.keys
                .insert(k.trim().to_ascii_lowercase(), (line, v.trim().to_string()));
        }

        let text_key = |s: &Section, k: &str| s.keys.get(k).map(|(_, v)| v.clone());
        let num_key = |s: &Section, k: &str| -> Result<Option<i128>, EdsError> {
            match s.keys.get(k) {
                None => Ok(None),
                Some((l, v)) if v.is_empty() => {
                    let _ = l;
                    Ok(None)
                }
                Some((l, v)) => number(v)
                    .map(Some)
                    .ok_or_else(|| err(*l, format!("{k}={v} is not a number"))),
            }
        };

        let mut device = DeviceInfo::default();
        if let Some(s) = sections.get("deviceinfo") {
            device.vendor_name = text_key(s, "vendorname").unwrap_or_default();
            device.product_name = text_key(s, "productname").unwrap_or_default();
            device.vendor_number = num_key(s, "vendornumber")?.unwrap_or(0) as u32;
            device.product_number = num_key(s, "productnumber")?.unwrap_or(0) as u32;
            device.revision_number = num_key(s, "revisionnumber")?.unwrap_or(0) as u32;
        }

        // Which objects have sub-index sections.
        let mut with_subs: BTreeMap<u16, ()> = BTreeMap::new();
        for name in sections.keys() {
            if let Some((i, Some(_))) = object_section(name) {
                with_subs.insert(i, ());
            }
        }
        let mut entries = BTreeMap::new();
        for (name, s) in &sections {
            let Some((index, sub)) = object_section(name) else {
                continue;
            };
            let object_type = num_key(s, "objecttype")?.unwrap_or(7);
            let sub = match sub {
                Some(sub) => {
                    if !sections.contains_key(&format!("{index:04x}")) {
                        return Err(err(
                            s.line,
                            format!("[{name}] has no object section [{index:04X}]"),
                        ));
                    }
                    sub
                }
                // An ARRAY or RECORD header: its entries are its sub-index
                // sections.
                None if object_type == 8 || object_type == 9 || with_subs.contains_key(&index) => {
                    continue
                }
                None => 0,
            };
            let dt_code = num_key(s, "datatype")?
                .ok_or_else(|| err(s.line, format!("[{name}] has no DataType")))?;
            let data_type = DataType::from_code(dt_code as u32).ok_or_else(|| {
                err(
                    s.line,
                    format!("[{name}]: data type 0x{dt_code:04X} is not supported"),
                )
            })?;
            let acc = text_key(s, "accesstype")
                .ok_or_else(|| err(s.line, format!("[{name}] has no AccessType")))?;
            let access = Access::parse(&acc)
                .ok_or_else(|| err(s.line, format!("[{name}]: AccessType={acc} is not known")))?;
            let default = match s.keys.get("defaultvalue") {
                Some((l, v)) if !v.is_empty() && data_type.size().is_some() => {
                    value(v).ok_or_else(|| err(*l, format!("DefaultValue={v} is not a number")))?
                }
                _ => Value {
                    node_relative: false,
                    value: 0,
                },
            };
            let low = num_key(s, "lowlimit")?;
            let high = num_key(s, "highlimit")?;
            if let (Some(lo), Some(hi)) = (low, high) {
                if lo > hi {
                    return Err(err(
                        s.line,
                        format!("[{name}]: LowLimit {lo} is above HighLimit {hi}"),
                    ));
                }
            }
            let pdo_mapping = num_key(s, "pdomapping")?.unwrap_or(0) != 0;
            entries.insert(
                (index, sub),
                Entry {
                    name: text_key(s, "parametername").unwrap_or_default(),
                    data_type,
                    access,
                    default,
                    low,
                    high,
                    pdo_mapping,
                },
            );
        }
        if entries.is_empty() {
            return Err(err(0, "no objects: is this an EDS file?".into()));
        }
        Ok(Eds { device, entries })
    }

    /// The entry at `index:sub`.
    pub fn get(&self, index: u16, sub: u8) -> Option<&Entry> {
        self.entries.get(&(index, sub))
    }

    /// Whether the dictionary has object `index` (any sub-index).
    pub fn has_object(&self, index: u16) -> bool {
        self.entries
            .range((index, 0)..=(index, 255))
            .next()
            .is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_epos2_dictionary_has_what_the_drive_has() {
        let e = Eds::epos2();
        assert_eq!(e.device.vendor_number, 0xFB);
        assert_eq!(e.device.product_number, 0x6420_0000);
        // 157 objects as Maxon lists them (3 mandatory, 79 optional, 75
        // manufacturer-specific).
        let objects: std::collections::BTreeSet<u16> = e.entries.keys().map(|k| k.0).collect();
        assert_eq!(objects.len(), 157);
        // TPDO communication: COB-ID, transmission type, inhibit time only.
        for i in 0x1800..=0x1803u16 {
            assert_eq!(
                e.entries
                    .range((i, 0)..=(i, 255))
                    .map(|(k, _)| k.1)
                    .collect::<Vec<_>>(),
                vec![0, 1, 2, 3]
            );
        }
        for i in 0x1400..=0x1403u16 {
            assert!(e.get(i, 2).is_some() && e.get(i, 3).is_none());
        }
        assert!(e.get(0x1016, 2).is_some() && e.get(0x1016, 3).is_none());
        // TPDO 2-4 start invalid; TPDO1 valid with no RTR.
        assert_eq!(e.get(0x1800, 1).unwrap().default_raw(3), 0x4000_0183);
        for i in 0x1801..=0x1803u16 {
            assert_ne!(e.get(i, 1).unwrap().default_raw(3) & 0x8000_0000, 0);
        }
        let mode = e.get(0x6060, 0).unwrap();
        assert_eq!(mode.data_type, DataType::Integer8);
        assert_eq!(mode.access, Access::Rww);
        assert_eq!(e.get(0x607F, 0).unwrap().high, Some(25_000));
        assert_eq!(e.get(0x6410, 4).unwrap().default_raw(1), 25_000);
        assert_eq!(e.get(0x608C, 0).unwrap().default_raw(1), 0xA4);
        assert!(e.get(0x60F9, 3).is_none() && e.get(0x60F9, 4).is_some());
        assert_eq!(e.get(0x607D, 1).unwrap().default.value, -2_147_483_648);
    }

    #[test]
    fn values_node_ids_and_types() {
        assert_eq!(
            value("$NODEID+0x180"),
            Some(Value {
                node_relative: true,
                value: 0x180
            })
        );
        assert_eq!(value("0x180+$NODEID").unwrap().on(2), 0x182);
        assert_eq!(value("$NODEID").unwrap().on(5), 5);
        assert_eq!(value("-3").unwrap().value, -3);
        assert_eq!(value("nope"), None);
        assert_eq!(DataType::Integer8.interpret(0xFD), -3);
        assert_eq!(DataType::Integer8.raw(-3), 0xFD);
        assert_eq!(DataType::Unsigned16.interpret(0x1_FFFF), 0xFFFF);
        assert_eq!(DataType::Integer32.interpret(0xFFFF_FFFF), -1);
    }

    #[test]
    fn malformed_files_name_the_line() {
        let e = Eds::parse("[1000]\nDataType=0x7\nAccessType=maybe\n", "x.eds").unwrap_err();
        assert_eq!(e.line, 1);
        assert!(e.msg.contains("AccessType=maybe"), "{e}");
        let e = Eds::parse(
            "[6060]\nDataType=0x2\nAccessType=rw\nDefaultValue=zz\n",
            "x.eds",
        )
        .unwrap_err();
        assert_eq!(e.line, 4);
        let e = Eds::parse("[1018sub1]\nDataType=7\nAccessType=ro\n", "x.eds").unwrap_err();
        assert!(e.msg.contains("no object section"), "{e}");
        assert!(Eds::parse("[FileInfo]\nA=1\n", "x.eds").is_err());
        let e = Eds::parse("[1000\n", "x.eds").unwrap_err();
        assert_eq!((e.line, e.msg.as_str()), (1, "unterminated section header"));
    }

    #[test]
    fn a_var_with_comments_and_odd_spacing() {
        let e = Eds::parse(
            "; a comment\n[60FF]   \nparametername=Target\nDATATYPE=0x0004\t \naccesstype=RWW ; x\nPDOMapping=1\n",
            "x.eds",
        )
        .unwrap();
        let t = e.get(0x60FF, 0).unwrap();
        assert_eq!(
            (t.data_type, t.access, t.pdo_mapping),
            (DataType::Integer32, Access::Rww, true)
        );
    }
}
