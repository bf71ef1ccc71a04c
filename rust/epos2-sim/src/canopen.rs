//! CANopen (CiA 301) frames as the EPOS2 speaks them: NMT, SYNC, EMCY,
//! PDO, expedited SDO and heartbeat. Pure encoding and decoding, no I/O;
//! the emulator and the CAN tests share it.

/// One classic CAN frame with an 11-bit identifier.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Msg {
    /// The 11-bit COB-ID.
    pub id: u16,
    /// Data length, 0..=8.
    pub len: u8,
    /// Payload; bytes past `len` are zero.
    pub data: [u8; 8],
}

impl Msg {
    /// A frame from an identifier and up to 8 bytes (longer input is cut).
    pub fn new(id: u16, bytes: &[u8]) -> Msg {
        let n = bytes.len().min(8);
        let mut data = [0; 8];
        data[..n].copy_from_slice(&bytes[..n]);
        Msg {
            id: id & 0x7FF,
            len: n as u8,
            data,
        }
    }
    /// The payload.
    pub fn payload(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }
    /// The function code (upper 4 bits of the COB-ID).
    pub fn function(&self) -> u16 {
        self.id & 0x780
    }
    /// The node ID (lower 7 bits of the COB-ID).
    pub fn node(&self) -> u8 {
        (self.id & 0x7F) as u8
    }
}

/// COB-ID function codes (predefined connection set).
pub mod cob {
    pub const NMT: u16 = 0x000;
    pub const SYNC: u16 = 0x080;
    pub const EMCY: u16 = 0x080;
    pub const TPDO1: u16 = 0x180;
    pub const RPDO1: u16 = 0x200;
    pub const TPDO2: u16 = 0x280;
    pub const RPDO2: u16 = 0x300;
    pub const SDO_TX: u16 = 0x580;
    pub const SDO_RX: u16 = 0x600;
    pub const HEARTBEAT: u16 = 0x700;
}

/// NMT commands (byte 0 of a frame on COB-ID 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NmtCommand {
    Start = 0x01,
    Stop = 0x02,
    PreOperational = 0x80,
    ResetNode = 0x81,
    ResetCommunication = 0x82,
}

impl NmtCommand {
    pub fn from_byte(b: u8) -> Option<NmtCommand> {
        Some(match b {
            0x01 => NmtCommand::Start,
            0x02 => NmtCommand::Stop,
            0x80 => NmtCommand::PreOperational,
            0x81 => NmtCommand::ResetNode,
            0x82 => NmtCommand::ResetCommunication,
            _ => return None,
        })
    }
    /// The frame that sends this command to `node` (0 = all nodes).
    pub fn frame(self, node: u8) -> Msg {
        Msg::new(cob::NMT, &[self as u8, node])
    }
}

/// NMT states as a heartbeat reports them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NmtState {
    BootUp = 0x00,
    Stopped = 0x04,
    Operational = 0x05,
    PreOperational = 0x7F,
}

/// A heartbeat (or boot-up) frame from `node`.
pub fn heartbeat(node: u8, state: NmtState) -> Msg {
    Msg::new(cob::HEARTBEAT + node as u16, &[state as u8])
}

/// An EMCY frame: error code, error register, 5 manufacturer bytes.
pub fn emcy(node: u8, code: u16, error_register: u8) -> Msg {
    let c = code.to_le_bytes();
    Msg::new(
        cob::EMCY + node as u16,
        &[c[0], c[1], error_register, 0, 0, 0, 0, 0],
    )
}

/// SDO abort codes used by the emulator (CiA 301, table 22).
pub mod abort {
    pub const TOGGLE: u32 = 0x0503_0000;
    pub const TIMEOUT: u32 = 0x0504_0000;
    pub const COMMAND: u32 = 0x0504_0001;
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    pub const WRITE_ONLY: u32 = 0x0601_0001;
    pub const READ_ONLY: u32 = 0x0601_0002;
    pub const NO_OBJECT: u32 = 0x0602_0000;
    pub const NOT_MAPPABLE: u32 = 0x0604_0041;
    pub const PDO_TOO_LONG: u32 = 0x0604_0042;
    pub const INCOMPATIBLE: u32 = 0x0604_0043;
    pub const LENGTH: u32 = 0x0607_0010;
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    pub const RANGE: u32 = 0x0609_0030;
    pub const TOO_HIGH: u32 = 0x0609_0031;
    pub const TOO_LOW: u32 = 0x0609_0032;
    pub const GENERAL: u32 = 0x0800_0000;
    pub const STORE: u32 = 0x0800_0020;
    pub const STATE: u32 = 0x0800_0022;
}

/// An SDO request, as a server sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SdoRequest {
    /// Initiate upload (read) of `index:sub`.
    Upload { index: u16, sub: u8 },
    /// Expedited download (write) of `len` bytes (1..=4; 4 when the size
    /// is not indicated, and then `sized` is false).
    Download {
        index: u16,
        sub: u8,
        value: u32,
        len: u8,
        sized: bool,
    },
    /// The client aborted.
    Abort { index: u16, sub: u8, code: u32 },
    /// A segmented or block transfer, which the emulator does not serve.
    Unsupported { index: u16, sub: u8 },
}

/// Decode a client request (COB-ID 0x600 + node).
pub fn sdo_request(m: &Msg) -> Option<SdoRequest> {
    if m.len != 8 {
        return None;
    }
    let d = &m.data;
    let index = u16::from_le_bytes([d[1], d[2]]);
    let sub = d[3];
    let value = u32::from_le_bytes([d[4], d[5], d[6], d[7]]);
    Some(match d[0] >> 5 {
        1 if d[0] & 0x02 != 0 => {
            let sized = d[0] & 0x01 != 0;
            let len = if sized { 4 - ((d[0] >> 2) & 0x03) } else { 4 };
            SdoRequest::Download {
                index,
                sub,
                value,
                len,
                sized,
            }
        }
        2 => SdoRequest::Upload { index, sub },
        4 => SdoRequest::Abort {
            index,
            sub,
            code: value,
        },
        _ => SdoRequest::Unsupported { index, sub },
    })
}

/// An SDO frame: command byte, index, subindex, 4 data bytes.
fn sdo_frame(cob_id: u16, cmd: u8, index: u16, sub: u8, data: u32) -> Msg {
    let i = index.to_le_bytes();
    let v = data.to_le_bytes();
    Msg::new(cob_id, &[cmd, i[0], i[1], sub, v[0], v[1], v[2], v[3]])
}

/// The command byte of an expedited transfer of `len` (1..=4) bytes:
/// `base` with e = s = 1 and n = 4 - len unused bytes.
fn expedited(base: u8, len: u8) -> u8 {
    base | 0x03 | ((4 - len.clamp(1, 4)) << 2)
}

/// A client's expedited upload request.
pub fn sdo_upload_request(node: u8, index: u16, sub: u8) -> Msg {
    sdo_frame(cob::SDO_RX + node as u16, 0x40, index, sub, 0)
}

/// A client's expedited download request of `len` (1..=4) bytes.
pub fn sdo_download_request(node: u8, index: u16, sub: u8, value: u32, len: u8) -> Msg {
    sdo_frame(
        cob::SDO_RX + node as u16,
        expedited(0x20, len),
        index,
        sub,
        value,
    )
}

/// The server's expedited upload response with `len` (1..=4) bytes.
pub fn sdo_upload_response(node: u8, index: u16, sub: u8, value: u32, len: u8) -> Msg {
    sdo_frame(
        cob::SDO_TX + node as u16,
        expedited(0x40, len),
        index,
        sub,
        value,
    )
}

/// The server's download confirmation.
pub fn sdo_download_response(node: u8, index: u16, sub: u8) -> Msg {
    sdo_frame(cob::SDO_TX + node as u16, 0x60, index, sub, 0)
}

/// An SDO abort from the server.
pub fn sdo_abort(node: u8, index: u16, sub: u8, code: u32) -> Msg {
    sdo_frame(cob::SDO_TX + node as u16, 0x80, index, sub, code)
}

/// A mapping entry of 0x1600.. / 0x1A00..: object, subindex, bit length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MapEntry {
    pub index: u16,
    pub sub: u8,
    pub bits: u8,
}

impl MapEntry {
    pub fn from_u32(v: u32) -> MapEntry {
        MapEntry {
            index: (v >> 16) as u16,
            sub: (v >> 8) as u8,
            bits: v as u8,
        }
    }
    pub fn to_u32(self) -> u32 {
        (self.index as u32) << 16 | (self.sub as u32) << 8 | self.bits as u32
    }
}

/// CiA 402 drive states, as the EPOS2 statusword shows them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cia402State {
    NotReadyToSwitchOn,
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    FaultReactionActive,
    Fault,
}

impl Cia402State {
    /// The state's statusword bits (EPOS2 firmware specification, table
    /// "Statusword bits"): bit 8 is Maxon's "offset current measured",
    /// set once the drive has booted.
    pub fn statusword(self) -> u16 {
        match self {
            Cia402State::NotReadyToSwitchOn => 0x0000,
            Cia402State::SwitchOnDisabled => 0x0140,
            Cia402State::ReadyToSwitchOn => 0x0121,
            Cia402State::SwitchedOn => 0x0123,
            Cia402State::OperationEnabled => 0x0137,
            Cia402State::QuickStopActive => 0x0117,
            Cia402State::FaultReactionActive => 0x011F,
            Cia402State::Fault => 0x0108,
        }
    }
    /// The state a statusword shows (CiA 402 masks 0x4F / 0x6F).
    pub fn from_statusword(sw: u16) -> Cia402State {
        match (sw & 0x4F, sw & 0x6F) {
            (0x00, _) => Cia402State::NotReadyToSwitchOn,
            (0x40, _) => Cia402State::SwitchOnDisabled,
            (0x0F, _) => Cia402State::FaultReactionActive,
            (0x08, _) => Cia402State::Fault,
            (_, 0x21) => Cia402State::ReadyToSwitchOn,
            (_, 0x23) => Cia402State::SwitchedOn,
            (_, 0x27) => Cia402State::OperationEnabled,
            (_, 0x07) => Cia402State::QuickStopActive,
            _ => Cia402State::NotReadyToSwitchOn,
        }
    }
}

/// Controlword commands (CiA 402).
pub mod controlword {
    pub const SHUTDOWN: u16 = 0x0006;
    pub const SWITCH_ON: u16 = 0x0007;
    pub const ENABLE_OPERATION: u16 = 0x000F;
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    pub const QUICK_STOP: u16 = 0x0002;
    pub const FAULT_RESET: u16 = 0x0080;
    pub const HALT: u16 = 0x0100;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sdo_download_sizes_round_trip() {
        for len in 1..=4u8 {
            let m = sdo_download_request(
                3,
                0x6083,
                0,
                0x0102_0304 & (u32::MAX >> (32 - 8 * len as u32)),
                len,
            );
            assert_eq!(m.id, 0x603);
            match sdo_request(&m).unwrap() {
                SdoRequest::Download {
                    index,
                    sub,
                    value,
                    len: l,
                    sized: true,
                } => {
                    assert_eq!((index, sub, l), (0x6083, 0, len));
                    assert_eq!(value, 0x0102_0304 & (u32::MAX >> (32 - 8 * len as u32)));
                }
                r => panic!("{r:?}"),
            }
        }
        assert_eq!(sdo_download_request(1, 0x1017, 0, 100, 2).data[0], 0x2B);
        assert_eq!(sdo_upload_response(1, 0x6041, 0, 0x237, 2).data[0], 0x4B);
    }

    #[test]
    fn statusword_states_round_trip() {
        use Cia402State::*;
        for s in [
            NotReadyToSwitchOn,
            SwitchOnDisabled,
            ReadyToSwitchOn,
            SwitchedOn,
            OperationEnabled,
            QuickStopActive,
            FaultReactionActive,
            Fault,
        ] {
            assert_eq!(Cia402State::from_statusword(s.statusword()), s);
            // Bits outside the state masks (target reached, remote) do not
            // change the decoded state.
            assert_eq!(Cia402State::from_statusword(s.statusword() | 0x0600), s);
        }
    }

    #[test]
    fn map_entry_packs_like_cia301() {
        let e = MapEntry::from_u32(0x60FF_0020);
        assert_eq!((e.index, e.sub, e.bits), (0x60FF, 0, 32));
        assert_eq!(e.to_u32(), 0x60FF_0020);
    }
}
