//! One emulated EPOS2 node: its object dictionary (loaded from an EDS), NMT,
//! the SDO server, PDOs, heartbeat producer and consumer, EMCY and the
//! CiA 402 state machine in Profile Velocity Mode. Pure: frames in, frames
//! out, time passed in.
//!
//! The dictionary is data: every index and sub-index, its type, access,
//! default and limits come from the EDS, and an SDO request the dictionary
//! does not allow is aborted as a CiA 301 server aborts it. On top of the
//! data the emulator implements the objects a velocity-mode master uses and
//! the rules the EPOS2 adds (acceleration bounded by 0x60C5, the maximum
//! profile velocity by the motor's maximum speed 0x6410:04).
//!
//! Units are the EPOS2's own: velocities in motor rpm, accelerations in
//! rpm/s, current in mA, position in quadcounts, times in ms (inhibit times
//! in 100 µs).

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::canopen::{
    self, abort, controlword as cw, Cia402State, MapEntry, Msg, NmtCommand, NmtState, SdoRequest,
};
use crate::eds::{Eds, Entry};

/// Profile Velocity Mode in 0x6060.
pub const MODE_PROFILE_VELOCITY: i8 = 3;
/// How fast a motor with its power stage off runs down, rpm/s: friction
/// and the rover's rolling resistance, with no torque from the drive.
pub const COAST_RPM_S: f64 = 2_000.0;
/// CiA 301 signatures of "save" (0x1010) and "load" (0x1011).
const SAVE: u32 = 0x6576_6173;
const LOAD: u32 = 0x6461_6F6C;
/// PDOs per direction the emulator serves (the EPOS2 has four).
const PDOS: usize = 4;

/// EMCY codes the emulator raises (EPOS2 firmware specification, "Device
/// errors").
pub mod emcy {
    pub const ERROR_RESET: u16 = 0x0000;
    pub const GENERIC: u16 = 0x1000;
    pub const OVER_CURRENT: u16 = 0x2310;
    pub const OVER_VOLTAGE: u16 = 0x3210;
    pub const UNDER_VOLTAGE: u16 = 0x3220;
    pub const OVER_TEMPERATURE: u16 = 0x4210;
    pub const HEARTBEAT: u16 = 0x8130;
    pub const PDO_LENGTH: u16 = 0x8210;
    pub const FOLLOWING_ERROR: u16 = 0x8611;
}

/// Faults that tests inject into a node.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Injected {
    /// No heartbeats.
    pub heartbeat_stopped: bool,
    /// No SDO responses.
    pub sdo_mute: bool,
    /// Off the bus entirely: nothing sent, nothing received.
    pub silent: bool,
}

/// One emulated drive.
pub struct Drive {
    pub id: u8,
    eds: Arc<Eds>,
    /// Current raw values (little-endian semantics, cut to the type size).
    values: BTreeMap<(u16, u8), u64>,
    /// Values saved with 0x1010:1, loaded at power-on instead of the
    /// defaults; cleared by 0x1011:1.
    stored: Option<BTreeMap<(u16, u8), u64>>,
    nmt: NmtState,
    state: Cia402State,
    last_controlword: u16,
    actual_rpm: f64,
    position_qc: f64,
    current_ma: f64,
    /// Quadcounts per motor revolution.
    qc_per_rev: f64,
    fault_code: Option<u16>,
    last_hb_sent: f64,
    /// Per consumer entry of 0x1016 (sub 1, 2, ...): when its producer's
    /// heartbeat was last seen; None until the first one arms it.
    consumer_seen: [Option<f64>; 4],
    /// Last TPDO sent (event-driven TPDOs go out when it changes) and when.
    tpdo_sent: [Option<Msg>; PDOS],
    tpdo_at: [f64; PDOS],
    sync_count: [u32; PDOS],
    /// RPDOs received with a synchronous transmission type, applied at the
    /// next SYNC.
    pending_rpdo: [Option<Msg>; PDOS],
    pub injected: Injected,
    /// Counters, for the emulator's report.
    pub rpdos_received: u64,
    pub emcy_suppressed: u64,
}

impl Drive {
    /// A powered EPOS2 (the committed EDS) that sends its boot-up message
    /// at the first `step`.
    pub fn new(id: u8, encoder_counts: u32) -> Drive {
        Drive::with_eds(id, encoder_counts, Arc::new(Eds::epos2()))
    }

    /// A powered drive with the dictionary of `eds`.
    pub fn with_eds(id: u8, encoder_counts: u32, eds: Arc<Eds>) -> Drive {
        let mut d = Drive {
            id,
            eds,
            values: BTreeMap::new(),
            stored: None,
            nmt: NmtState::BootUp,
            state: Cia402State::NotReadyToSwitchOn,
            last_controlword: 0,
            actual_rpm: 0.0,
            position_qc: 0.0,
            current_ma: 0.0,
            qc_per_rev: 4.0 * encoder_counts as f64,
            fault_code: None,
            last_hb_sent: f64::NEG_INFINITY,
            consumer_seen: [None; 4],
            tpdo_sent: [None; PDOS],
            tpdo_at: [f64::NEG_INFINITY; PDOS],
            sync_count: [0; PDOS],
            pending_rpdo: [None; PDOS],
            injected: Injected::default(),
            rpdos_received: 0,
            emcy_suppressed: 0,
        };
        d.load_values(|_| true);
        d
    }

    /// Power-on values (stored, else the EDS defaults) of the objects
    /// `which` selects.
    fn load_values(&mut self, which: impl Fn(u16) -> bool) {
        for (k, e) in self.eds.entries.iter() {
            if !which(k.0) {
                continue;
            }
            let v = self
                .stored
                .as_ref()
                .and_then(|s| s.get(k).copied())
                .unwrap_or_else(|| e.default_raw(self.id));
            self.values.insert(*k, v);
        }
    }

    fn entry(&self, index: u16, sub: u8) -> Option<&Entry> {
        self.eds.get(index, sub)
    }
    fn get(&self, index: u16, sub: u8) -> u32 {
        self.values.get(&(index, sub)).copied().unwrap_or(0) as u32
    }
    fn has(&self, index: u16, sub: u8) -> bool {
        self.values.contains_key(&(index, sub))
    }
    fn set(&mut self, index: u16, sub: u8, value: u32) {
        if let Some(v) = self.values.get_mut(&(index, sub)) {
            *v = value as u64;
        }
    }

    /// Write a value as a technician would with the vendor's tool (no
    /// access or range checks): for tests that start from a drive
    /// configured differently. False if the dictionary has no such entry.
    pub fn force(&mut self, index: u16, sub: u8, value: u32) -> bool {
        let Some(e) = self.entry(index, sub) else {
            return false;
        };
        let raw = e.data_type.raw(value as i128);
        self.values.insert((index, sub), raw);
        if (index, sub) == (0x6060, 0) && self.has(0x6061, 0) {
            self.values.insert((0x6061, 0), raw);
        }
        true
    }

    /// A value in the dictionary, raw.
    pub fn value(&self, index: u16, sub: u8) -> Option<u32> {
        self.values.get(&(index, sub)).map(|v| *v as u32)
    }
    /// The drive's CiA 402 state.
    pub fn state(&self) -> Cia402State {
        self.state
    }
    /// The drive's NMT state.
    pub fn nmt(&self) -> NmtState {
        self.nmt
    }
    /// Velocity actual value, rpm.
    pub fn actual_rpm(&self) -> f64 {
        self.actual_rpm
    }
    /// Target velocity 0x60FF, rpm.
    pub fn target_rpm(&self) -> i32 {
        self.get(0x60FF, 0) as i32
    }
    /// The fault the drive is latched in, if any.
    pub fn fault_code(&self) -> Option<u16> {
        self.fault_code
    }

    /// Power-cycle: everything back to its power-on value (the stored
    /// parameters survive, as in the drive's flash).
    pub fn reboot(&mut self) {
        let injected = self.injected;
        let stored = self.stored.take();
        let eds = self.eds.clone();
        *self = Drive::with_eds(self.id, (self.qc_per_rev / 4.0) as u32, eds);
        self.stored = stored;
        self.load_values(|_| true);
        self.injected = injected;
    }

    /// EMCY is a pre-operational and operational service (CiA 301): a
    /// drive in Stopped latches the fault but sends nothing.
    fn send_emcy(&mut self, code: u16, reg: u8, out: &mut Vec<Msg>) {
        let cob = self.get(0x1014, 0);
        let allowed = matches!(self.nmt, NmtState::PreOperational | NmtState::Operational);
        if !allowed || cob & 0x8000_0000 != 0 || !self.has(0x1014, 0) {
            self.emcy_suppressed += 1;
            return;
        }
        let c = code.to_le_bytes();
        out.push(Msg::new(
            (cob & 0x7FF) as u16,
            &[c[0], c[1], reg, 0, 0, 0, 0, 0],
        ));
    }

    /// Enter the fault reaction with an EMCY.
    pub fn raise_fault(&mut self, code: u16, out: &mut Vec<Msg>) {
        if matches!(
            self.state,
            Cia402State::Fault | Cia402State::FaultReactionActive
        ) {
            return;
        }
        self.fault_code = Some(code);
        // Error register: generic, plus current (bit 1), voltage (2),
        // temperature (3) or communication (4).
        let specific = match code >> 12 {
            0x2 => 0x02,
            0x3 => 0x04,
            0x4 => 0x08,
            0x8 => 0x10,
            _ => 0x00,
        };
        let reg = 0x01 | specific;
        self.set(0x1001, 0, reg as u32);
        // Error history: newest first.
        let depth = (1..=254u8).take_while(|&s| self.has(0x1003, s)).count() as u8;
        for s in (2..=depth).rev() {
            let v = self.get(0x1003, s - 1);
            self.set(0x1003, s, v);
        }
        self.set(0x1003, 1, code as u32);
        let n = (self.get(0x1003, 0) + 1).min(depth as u32);
        self.set(0x1003, 0, n);
        // Fault reaction option 0x605E: 0 cuts the power stage at once (the
        // wheel coasts); 1 ramps on the profile deceleration, 2 (the
        // EPOS2's default) on the quick-stop deceleration.
        self.state = if self.fault_reaction() == 0 {
            Cia402State::Fault
        } else {
            Cia402State::FaultReactionActive
        };
        self.send_emcy(code, reg, out);
    }

    fn fault_reaction(&self) -> i16 {
        if self.has(0x605E, 0) {
            self.get(0x605E, 0) as u16 as i16
        } else {
            2
        }
    }

    /// Handle one received frame.
    pub fn receive(&mut self, m: &Msg, now: f64, out: &mut Vec<Msg>) {
        if self.injected.silent {
            return;
        }
        let id = self.id as u16;
        if m.id == 0 && m.len >= 2 {
            if m.data[1] == 0 || m.data[1] == self.id {
                if let Some(c) = NmtCommand::from_byte(m.data[0]) {
                    self.nmt_command(c);
                }
            }
            return;
        }
        if m.function() == canopen::cob::HEARTBEAT {
            // Heartbeat consumption runs in every NMT state (CiA 301).
            for s in 1..=4u8 {
                let c = self.get(0x1016, s);
                if self.has(0x1016, s) && c & 0xFFFF != 0 && m.node() as u32 == (c >> 16) & 0x7F {
                    self.consumer_seen[s as usize - 1] = Some(now);
                }
            }
            return;
        }
        // Stopped: only NMT and heartbeats (above).
        if self.nmt == NmtState::Stopped {
            return;
        }
        if m.id as u32 == self.get(0x1005, 0) & 0x7FF && m.len == 0 {
            self.sync(out);
        } else if m.id == canopen::cob::SDO_RX + id {
            if !self.injected.sdo_mute {
                self.sdo(m, out);
            }
        } else if self.nmt == NmtState::Operational {
            for n in 0..PDOS as u16 {
                if !self.has(0x1400 + n, 1) {
                    continue;
                }
                let cobid = self.get(0x1400 + n, 1);
                if cobid & 0x8000_0000 == 0 && m.id as u32 == cobid & 0x7FF {
                    self.rpdos_received += 1;
                    if self.get(0x1400 + n, 2) <= 240 {
                        self.pending_rpdo[n as usize] = Some(*m);
                    } else {
                        self.apply_rpdo(n, m, out);
                    }
                }
            }
        }
    }

    fn nmt_command(&mut self, c: NmtCommand) {
        match c {
            NmtCommand::Start => {
                if self.nmt != NmtState::Operational {
                    self.tpdo_sent = [None; PDOS];
                }
                self.nmt = NmtState::Operational
            }
            NmtCommand::Stop => self.nmt = NmtState::Stopped,
            NmtCommand::PreOperational => self.nmt = NmtState::PreOperational,
            NmtCommand::ResetNode => self.reboot(),
            NmtCommand::ResetCommunication => {
                // Communication objects (0x1000-0x1FFF) back to power-on;
                // the drive state and its fault stay. The error register
                // and history describe the drive, not its communication:
                // they stay too.
                let err: Vec<_> = (0..=254u8)
                    .filter(|&s| self.has(0x1003, s))
                    .map(|s| (s, self.get(0x1003, s)))
                    .collect();
                let reg = self.get(0x1001, 0);
                self.load_values(|i| (0x1000..0x2000).contains(&i));
                self.set(0x1001, 0, reg);
                for (s, v) in err {
                    self.set(0x1003, s, v);
                }
                self.nmt = NmtState::BootUp;
                self.consumer_seen = [None; 4];
                self.pending_rpdo = [None; PDOS];
                self.last_hb_sent = f64::NEG_INFINITY;
            }
        }
    }

    fn sdo(&mut self, m: &Msg, out: &mut Vec<Msg>) {
        let id = self.id;
        let Some(req) = canopen::sdo_request(m) else {
            return;
        };
        match req {
            SdoRequest::Upload { index, sub } => {
                out.push(match self.read(index, sub) {
                    Ok((v, len)) => canopen::sdo_upload_response(id, index, sub, v, len),
                    Err(code) => canopen::sdo_abort(id, index, sub, code),
                });
            }
            SdoRequest::Download {
                index,
                sub,
                value,
                len,
                sized,
            } => {
                let r = self.write(index, sub, value, len, sized, out);
                out.push(match r {
                    Ok(()) => canopen::sdo_download_response(id, index, sub),
                    Err(code) => canopen::sdo_abort(id, index, sub, code),
                });
            }
            SdoRequest::Abort { .. } => {}
            SdoRequest::Unsupported { index, sub } => {
                out.push(canopen::sdo_abort(id, index, sub, abort::COMMAND))
            }
        }
    }

    fn missing(&self, index: u16) -> u32 {
        if self.eds.has_object(index) {
            abort::NO_SUBINDEX
        } else {
            abort::NO_OBJECT
        }
    }

    /// An SDO read: the value and its size.
    fn read(&self, index: u16, sub: u8) -> Result<(u32, u8), u32> {
        let e = self.entry(index, sub).ok_or_else(|| self.missing(index))?;
        if !e.access.readable() {
            return Err(abort::WRITE_ONLY);
        }
        // Strings, domains and 64-bit values need a segmented transfer,
        // which this server does not offer.
        let size = match e.data_type.size() {
            Some(n) if n <= 4 => n,
            _ => return Err(abort::UNSUPPORTED_ACCESS),
        };
        let v = if (index, sub) == (0x6041, 0) {
            self.statusword() as u32
        } else {
            self.get(index, sub)
        };
        Ok((v, size))
    }

    /// An SDO write, with the checks of CiA 301 and the EPOS2's own rules.
    fn write(
        &mut self,
        index: u16,
        sub: u8,
        value: u32,
        len: u8,
        sized: bool,
        out: &mut Vec<Msg>,
    ) -> Result<(), u32> {
        let e = self
            .entry(index, sub)
            .cloned()
            .ok_or_else(|| self.missing(index))?;
        if !e.access.writable() {
            return Err(abort::READ_ONLY);
        }
        let size = match e.data_type.size() {
            Some(n) if n <= 4 => n,
            _ => return Err(abort::UNSUPPORTED_ACCESS),
        };
        if sized && len != size {
            return Err(abort::LENGTH);
        }
        let raw = e.data_type.raw(value as i128) as u32;
        let v = e.data_type.interpret(raw as u64);
        if e.low.is_some_and(|lo| v < lo) {
            return Err(abort::TOO_LOW);
        }
        if e.high.is_some_and(|hi| v > hi) {
            return Err(abort::TOO_HIGH);
        }
        self.device_rules(index, sub, raw)?;
        self.set(index, sub, raw);
        match (index, sub) {
            (0x6060, 0) => self.set(0x6061, 0, raw),
            (0x6040, 0) => self.controlword(raw as u16, out),
            (0x1003, 0) => {
                for s in 1..=254u8 {
                    if self.has(0x1003, s) {
                        self.set(0x1003, s, 0);
                    }
                }
            }
            (0x1010, 1) => self.stored = Some(self.values.clone()),
            (0x1011, 1) => self.stored = None,
            (0x1016, s) => self.consumer_seen[(s as usize).clamp(1, 4) - 1] = None,
            _ => {}
        }
        Ok(())
    }

    /// Rules the dictionary's limits do not express.
    fn device_rules(&self, index: u16, sub: u8, raw: u32) -> Result<(), u32> {
        let is_map = (0x1600..0x1800).contains(&index) || (0x1A00..0x1C00).contains(&index);
        let is_comm = (0x1400..0x1600).contains(&index) || (0x1800..0x1A00).contains(&index);
        if is_map && self.nmt == NmtState::Operational {
            // EPOS2: PDO mappings change in pre-operational only.
            return Err(abort::STATE);
        }
        if is_comm && sub == 1 {
            // CiA 301: a valid PDO's COB-ID cannot change; invalidate it
            // (bit 31) first.
            let old = self.get(index, 1);
            if old & 0x8000_0000 == 0 && raw & 0x8000_0000 == 0 && old & 0x7FF != raw & 0x7FF {
                return Err(abort::RANGE);
            }
        }
        if is_map {
            let rx = index < 0x1800;
            if sub == 0 {
                let mut bits = 0u32;
                for s in 1..=raw as u8 {
                    let me = MapEntry::from_u32(self.get(index, s));
                    let Some(target) = self.entry(me.index, me.sub) else {
                        return Err(abort::NOT_MAPPABLE);
                    };
                    let size_ok = target
                        .data_type
                        .size()
                        .is_some_and(|n| me.bits as u32 == 8 * n as u32);
                    let dir_ok = if rx {
                        target.access.writable()
                    } else {
                        target.access.readable()
                    };
                    if !target.pdo_mapping || !size_ok || !dir_ok {
                        return Err(abort::NOT_MAPPABLE);
                    }
                    bits += me.bits as u32;
                }
                if bits > 64 {
                    return Err(abort::PDO_TOO_LONG);
                }
            } else if self.get(index, 0) != 0 {
                // CiA 301: entries change only while sub 0 is 0.
                return Err(abort::INCOMPATIBLE);
            }
        }
        match (index, sub) {
            (0x6060, 0) if raw as u8 as i8 != MODE_PROFILE_VELOCITY => Err(abort::RANGE),
            (0x6083..=0x6085, 0) if raw == 0 => Err(abort::TOO_LOW),
            // EPOS2: accelerations are bounded by the max acceleration.
            (0x6083..=0x6085, 0) if self.has(0x60C5, 0) && raw > self.get(0x60C5, 0) => {
                Err(abort::TOO_HIGH)
            }
            // EPOS2: the max profile velocity by the motor's max speed.
            (0x607F, 0) if self.has(0x6410, 4) && raw > self.get(0x6410, 4) => Err(abort::TOO_HIGH),
            (0x1003, 0) if raw != 0 => Err(abort::RANGE),
            (0x1010, 1) if raw != SAVE => Err(abort::STORE),
            (0x1011, 1) if raw != LOAD => Err(abort::STORE),
            _ => Ok(()),
        }
    }

    fn apply_rpdo(&mut self, n: u16, m: &Msg, out: &mut Vec<Msg>) {
        let count = self.get(0x1600 + n, 0) as u8;
        let mut bit = 0usize;
        for s in 1..=count {
            let me = MapEntry::from_u32(self.get(0x1600 + n, s));
            let bytes = me.bits as usize / 8;
            let at = bit / 8;
            if at + bytes > m.len as usize {
                self.raise_fault(emcy::PDO_LENGTH, out);
                return;
            }
            let mut v = [0u8; 4];
            v[..bytes].copy_from_slice(&m.data[at..at + bytes]);
            let value = u32::from_le_bytes(v);
            self.set(me.index, me.sub, value);
            if (me.index, me.sub) == (0x6040, 0) {
                self.controlword(value as u16, out);
            }
            bit += me.bits as usize;
        }
    }

    /// TPDO `n` as currently mapped, or None when invalid or empty.
    fn tpdo(&self, n: u16) -> Option<Msg> {
        let cob = self.get(0x1800 + n, 1);
        let count = self.get(0x1A00 + n, 0) as u8;
        if !self.has(0x1800 + n, 1) || cob & 0x8000_0000 != 0 || count == 0 {
            return None;
        }
        let mut data = [0u8; 8];
        let mut at = 0usize;
        for s in 1..=count {
            let me = MapEntry::from_u32(self.get(0x1A00 + n, s));
            let bytes = me.bits as usize / 8;
            let v = match (me.index, me.sub) {
                (0x6041, 0) => self.statusword() as u32,
                (i, s) => self.get(i, s),
            };
            data[at..at + bytes].copy_from_slice(&v.to_le_bytes()[..bytes]);
            at += bytes;
        }
        Some(Msg::new((cob & 0x7FF) as u16, &data[..at]))
    }

    fn sync(&mut self, out: &mut Vec<Msg>) {
        if self.nmt != NmtState::Operational {
            return;
        }
        for n in 0..PDOS as u16 {
            if let Some(m) = self.pending_rpdo[n as usize].take() {
                self.apply_rpdo(n, &m, out);
            }
        }
        for n in 0..PDOS as u16 {
            let t = self.get(0x1800 + n, 2);
            let Some(m) = self.tpdo(n) else { continue };
            let i = n as usize;
            let due = match t {
                // Acyclic synchronous: at a SYNC, when the data changed.
                0 => self.tpdo_sent[i] != Some(m),
                1..=240 => {
                    self.sync_count[i] += 1;
                    if self.sync_count[i] >= t {
                        self.sync_count[i] = 0;
                        true
                    } else {
                        false
                    }
                }
                _ => false,
            };
            if due {
                self.tpdo_sent[i] = Some(m);
                out.push(m);
            }
        }
    }

    /// The statusword: the state's bits, plus target reached (bit 10).
    pub fn statusword(&self) -> u16 {
        let mut sw = self.state.statusword();
        if self.state == Cia402State::OperationEnabled
            && (self.actual_rpm - self.target_rpm() as f64).abs() < 1.0
        {
            sw |= 0x0400;
        }
        sw
    }

    /// Apply a controlword (CiA 402 device control state machine).
    fn controlword(&mut self, c: u16, out: &mut Vec<Msg>) {
        use Cia402State::*;
        let prev = self.last_controlword;
        self.last_controlword = c;
        if self.state == Fault {
            if c & cw::FAULT_RESET != 0 && prev & cw::FAULT_RESET == 0 {
                self.fault_code = None;
                self.set(0x1001, 0, 0);
                self.state = SwitchOnDisabled;
                self.send_emcy(emcy::ERROR_RESET, 0, out);
            }
            return;
        }
        if matches!(self.state, FaultReactionActive | NotReadyToSwitchOn) {
            return;
        }
        self.state = if c & 0x82 == 0x00 {
            SwitchOnDisabled // disable voltage
        } else if c & 0x86 == 0x02 {
            // quick stop
            match self.state {
                OperationEnabled => QuickStopActive,
                QuickStopActive => QuickStopActive,
                _ => SwitchOnDisabled,
            }
        } else if c & 0x87 == 0x06 {
            match self.state {
                SwitchOnDisabled | SwitchedOn | OperationEnabled | ReadyToSwitchOn => {
                    ReadyToSwitchOn
                }
                s => s,
            }
        } else if c & 0x8F == 0x07 {
            match self.state {
                ReadyToSwitchOn | OperationEnabled | SwitchedOn => SwitchedOn,
                s => s,
            }
        } else if c & 0x8F == 0x0F {
            match self.state {
                SwitchedOn | QuickStopActive | OperationEnabled => OperationEnabled,
                ReadyToSwitchOn => ReadyToSwitchOn,
                s => s,
            }
        } else {
            self.state
        };
    }

    /// Advance time to `now` (s) by `dt` (s): motion, heartbeats, event
    /// TPDOs and the heartbeat consumer.
    pub fn step(&mut self, now: f64, dt: f64, out: &mut Vec<Msg>) {
        if self.injected.silent {
            return;
        }
        use Cia402State::*;
        if self.nmt == NmtState::BootUp {
            // Boot-up message, then pre-operational; the drive itself is
            // ready for the 402 state machine.
            out.push(canopen::heartbeat(self.id, NmtState::BootUp));
            self.nmt = NmtState::PreOperational;
            if self.state == NotReadyToSwitchOn {
                self.state = SwitchOnDisabled;
            }
            self.last_hb_sent = now;
        }
        // Motion. Profile Velocity Mode ramps to the target with the
        // profile acceleration or deceleration (in another mode the
        // emulator holds zero); quick stop and the fault reaction ramp with
        // the quick-stop (or profile) deceleration and keep the power
        // stage on; with the power stage off the motor coasts.
        let halt = self.last_controlword & cw::HALT != 0;
        let velocity_mode = self.get(0x6061, 0) as u8 as i8 == MODE_PROFILE_VELOCITY;
        let (target, rate, torque) = match self.state {
            OperationEnabled if !halt && velocity_mode => {
                let max = self.get(0x607F, 0) as f64;
                let t = (self.target_rpm() as f64).clamp(-max, max);
                let accel = t.abs() > self.actual_rpm.abs() && t * self.actual_rpm >= 0.0;
                (
                    t,
                    self.get(if accel { 0x6083 } else { 0x6084 }, 0) as f64,
                    true,
                )
            }
            OperationEnabled => (0.0, self.get(0x6084, 0) as f64, true),
            QuickStopActive => (0.0, self.get(0x6085, 0) as f64, true),
            FaultReactionActive if self.fault_reaction() == 1 => {
                (0.0, self.get(0x6084, 0) as f64, true)
            }
            FaultReactionActive => (0.0, self.get(0x6085, 0) as f64, true),
            _ => (0.0, COAST_RPM_S, false),
        };
        let before = self.actual_rpm;
        let dv = (target - self.actual_rpm).clamp(-rate * dt, rate * dt);
        self.actual_rpm += dv;
        self.position_qc += (before + self.actual_rpm) * 0.5 / 60.0 * self.qc_per_rev * dt;
        // A toy current: friction plus a term in acceleration, in mA.
        self.current_ma = if torque {
            120.0 * self.actual_rpm.signum() * (self.actual_rpm.abs() > 0.5) as i32 as f64
                + 0.02 * dv / dt.max(1e-6)
        } else {
            0.0
        };
        if self.state == FaultReactionActive && self.actual_rpm == 0.0 {
            self.state = Fault;
        }
        self.set(0x606C, 0, self.actual_rpm.round() as i32 as u32);
        self.set(0x6064, 0, self.position_qc.round() as i64 as i32 as u32);
        self.set(0x6078, 0, self.current_ma.round() as i16 as u16 as u32);
        self.set(0x6041, 0, self.statusword() as u32);

        // Heartbeat producer (every NMT state but boot-up).
        let hb_ms = self.get(0x1017, 0) as f64;
        if hb_ms > 0.0
            && !self.injected.heartbeat_stopped
            && now - self.last_hb_sent >= hb_ms / 1000.0 - 1e-9
        {
            out.push(canopen::heartbeat(self.id, self.nmt));
            self.last_hb_sent = now;
        }
        // Heartbeat consumers: each armed by the first heartbeat it
        // receives, and running in every NMT state, Stopped included.
        for s in 1..=4u8 {
            if !self.has(0x1016, s) {
                continue;
            }
            let limit_ms = (self.get(0x1016, s) & 0xFFFF) as f64;
            let i = s as usize - 1;
            if let Some(seen) = self.consumer_seen[i] {
                if limit_ms > 0.0 && now - seen > limit_ms / 1000.0 {
                    self.consumer_seen[i] = None;
                    self.raise_fault(emcy::HEARTBEAT, out);
                }
            }
        }
        // Event-driven TPDOs (transmission type 254/255): sent when their
        // data change, no sooner than the inhibit time (0x1800:3, 100 µs)
        // after the last one. The EPOS2 has no event timer.
        if self.nmt == NmtState::Operational {
            for n in 0..PDOS as u16 {
                if self.get(0x1800 + n, 2) < 254 {
                    continue;
                }
                let Some(m) = self.tpdo(n) else { continue };
                let i = n as usize;
                let inhibit = self.get(0x1800 + n, 3) as f64 * 1e-4;
                if self.tpdo_sent[i] != Some(m) && now - self.tpdo_at[i] >= inhibit - 1e-9 {
                    self.tpdo_sent[i] = Some(m);
                    self.tpdo_at[i] = now;
                    out.push(m);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canopen::{sdo_download_request as dl, sdo_upload_request as ul};

    fn boot() -> (Drive, Vec<Msg>) {
        let mut d = Drive::new(2, 500);
        let mut out = Vec::new();
        d.step(0.0, 0.001, &mut out);
        (d, out)
    }

    fn sdo(d: &mut Drive, m: Msg) -> Msg {
        let mut out = Vec::new();
        d.receive(&m, 0.0, &mut out);
        assert_eq!(out.len(), 1, "{out:?}");
        out[0]
    }

    fn abort_code(r: &Msg) -> u32 {
        assert_eq!(r.data[0], 0x80, "not an abort: {r:?}");
        u32::from_le_bytes(r.data[4..8].try_into().unwrap())
    }

    fn ok(d: &mut Drive, m: Msg) {
        let r = sdo(d, m);
        assert_eq!(r.data[0], 0x60, "{m:?} -> {r:?}");
    }

    fn enable(d: &mut Drive) {
        let mut out = Vec::new();
        d.receive(&NmtCommand::Start.frame(0), 0.0, &mut out);
        for c in [cw::SHUTDOWN, cw::SWITCH_ON, cw::ENABLE_OPERATION] {
            ok(d, dl(2, 0x6040, 0, c as u32, 2));
        }
        assert_eq!(d.state(), Cia402State::OperationEnabled);
    }

    #[test]
    fn boots_with_a_bootup_message() {
        let (d, out) = boot();
        assert_eq!(out, vec![Msg::new(0x702, &[0])]);
        assert_eq!(d.nmt(), NmtState::PreOperational);
        assert_eq!(d.state(), Cia402State::SwitchOnDisabled);
    }

    #[test]
    fn aborts_as_a_cia301_server() {
        let (mut d, _) = boot();
        let r = sdo(&mut d, ul(2, 0x1018, 1));
        assert_eq!(r.id, 0x582);
        assert_eq!(u32::from_le_bytes(r.data[4..8].try_into().unwrap()), 0xFB);
        let cases = [
            (ul(2, 0x2345, 0), abort::NO_OBJECT),
            (ul(2, 0x1800, 5), abort::NO_SUBINDEX),
            (dl(2, 0x1800, 5, 20, 2), abort::NO_SUBINDEX),
            (dl(2, 0x6041, 0, 1, 2), abort::READ_ONLY),
            (dl(2, 0x1018, 1, 1, 4), abort::READ_ONLY),
            (dl(2, 0x1000, 0, 1, 4), abort::READ_ONLY),
            (ul(2, 0x2025, 0), abort::WRITE_ONLY),
            (dl(2, 0x6083, 0, 1, 2), abort::LENGTH),
            (dl(2, 0x6060, 0, 3, 2), abort::LENGTH),
            (dl(2, 0x2001, 0, 8, 2), abort::TOO_HIGH),
            (dl(2, 0x1600, 0, 9, 1), abort::TOO_HIGH),
            (dl(2, 0x2210, 1, 15, 4), abort::TOO_LOW),
            (dl(2, 0x6083, 0, 0, 4), abort::TOO_LOW),
            (dl(2, 0x607F, 0, 25_001, 4), abort::TOO_HIGH),
            (dl(2, 0x6060, 0, 1, 1), abort::RANGE),
            (dl(2, 0x1003, 0, 1, 1), abort::RANGE),
            (dl(2, 0x1010, 1, 1, 4), abort::STORE),
            (ul(2, 0x1008, 0), abort::UNSUPPORTED_ACCESS),
        ];
        for (req, code) in cases {
            assert_eq!(abort_code(&sdo(&mut d, req)), code, "{req:?}");
        }
        // Signed limits: 0x60C0 is INTEGER16 fixed at -1.
        ok(&mut d, dl(2, 0x60C0, 0, 0xFFFF, 2));
        assert_eq!(
            abort_code(&sdo(&mut d, dl(2, 0x60C0, 0, 0, 2))),
            abort::TOO_HIGH
        );
        // Size not indicated: taken as the entry's size.
        let mut m = dl(2, 0x6060, 0, 3, 1);
        m.data[0] = 0x22;
        ok(&mut d, m);
    }

    #[test]
    fn accelerations_and_speeds_are_bounded_by_the_drive() {
        let (mut d, _) = boot();
        ok(&mut d, dl(2, 0x6083, 0, 50_000, 4));
        ok(&mut d, dl(2, 0x60C5, 0, 20_000, 4));
        for i in 0x6083..=0x6085 {
            assert_eq!(
                abort_code(&sdo(&mut d, dl(2, i, 0, 20_001, 4))),
                abort::TOO_HIGH
            );
            ok(&mut d, dl(2, i, 0, 20_000, 4));
        }
        ok(&mut d, dl(2, 0x6410, 4, 4_000, 4));
        assert_eq!(
            abort_code(&sdo(&mut d, dl(2, 0x607F, 0, 4_001, 4))),
            abort::TOO_HIGH
        );
        ok(&mut d, dl(2, 0x607F, 0, 4_000, 4));
    }

    #[test]
    fn pdo_cob_ids_change_only_while_invalid() {
        let (mut d, _) = boot();
        assert_eq!(d.value(0x1800, 1), Some(0x4000_0182));
        for n in 1..4 {
            assert_ne!(d.value(0x1800 + n, 1).unwrap() & 0x8000_0000, 0);
        }
        assert_eq!(
            abort_code(&sdo(&mut d, dl(2, 0x1400, 1, 0x210, 4))),
            abort::RANGE
        );
        ok(&mut d, dl(2, 0x1400, 1, 0x8000_0202, 4));
        ok(&mut d, dl(2, 0x1400, 1, 0x210, 4));
        // Mapping entries change only while the count is 0.
        assert_eq!(
            abort_code(&sdo(&mut d, dl(2, 0x1A00, 2, 0x606C_0020, 4))),
            abort::INCOMPATIBLE
        );
        ok(&mut d, dl(2, 0x1A00, 0, 0, 1));
        ok(&mut d, dl(2, 0x1A00, 2, 0x606C_0020, 4));
        ok(&mut d, dl(2, 0x1A00, 0, 2, 1));
        // A read-only object cannot go on an RPDO; a 16-bit one not as 32.
        ok(&mut d, dl(2, 0x1600, 0, 0, 1));
        ok(&mut d, dl(2, 0x1600, 1, 0x6041_0010, 4));
        assert_eq!(
            abort_code(&sdo(&mut d, dl(2, 0x1600, 0, 1, 1))),
            abort::NOT_MAPPABLE
        );
        ok(&mut d, dl(2, 0x1600, 1, 0x6040_0020, 4));
        assert_eq!(
            abort_code(&sdo(&mut d, dl(2, 0x1600, 0, 1, 1))),
            abort::NOT_MAPPABLE
        );
    }

    #[test]
    fn velocity_follows_the_profile_acceleration() {
        let (mut d, _) = boot();
        for m in [
            dl(2, 0x1600, 0, 0, 1),
            dl(2, 0x1600, 1, 0x6040_0010, 4),
            dl(2, 0x1600, 2, 0x60FF_0020, 4),
            dl(2, 0x1600, 0, 2, 1),
            dl(2, 0x6060, 0, 3, 1),
            dl(2, 0x6083, 0, 1000, 4),
        ] {
            ok(&mut d, m);
        }
        let mut out = Vec::new();
        d.receive(&NmtCommand::Start.frame(0), 0.0, &mut out);
        for c in [cw::SHUTDOWN, cw::SWITCH_ON, cw::ENABLE_OPERATION] {
            let mut p = c.to_le_bytes().to_vec();
            p.extend(500i32.to_le_bytes());
            d.receive(&Msg::new(0x202, &p), 0.0, &mut out);
        }
        assert_eq!(d.state(), Cia402State::OperationEnabled);
        let mut t = 0.0;
        for _ in 0..250 {
            t += 0.001;
            d.step(t, 0.001, &mut out);
        }
        // 1000 rpm/s for 0.25 s.
        assert!((d.actual_rpm() - 250.0).abs() < 1.0, "{}", d.actual_rpm());
        for _ in 0..500 {
            t += 0.001;
            d.step(t, 0.001, &mut out);
        }
        assert_eq!(d.actual_rpm(), 500.0);
    }

    #[test]
    fn no_velocity_without_profile_velocity_mode() {
        let (mut d, _) = boot();
        // Power-on mode is 1 (profile position), which the emulator holds
        // at zero: a master that forgets the mode gets no motion.
        assert_eq!(d.value(0x6061, 0), Some(1));
        enable(&mut d);
        ok(&mut d, dl(2, 0x60FF, 0, 500, 4));
        let mut out = Vec::new();
        for k in 1..=200 {
            d.step(k as f64 * 0.001, 0.001, &mut out);
        }
        assert_eq!(d.actual_rpm(), 0.0);
    }

    #[test]
    fn heartbeat_consumer_faults_when_the_master_goes_quiet() {
        let (mut d, _) = boot();
        ok(&mut d, dl(2, 0x1016, 1, 0x007F_0064, 4));
        let mut out = Vec::new();
        d.step(0.0, 0.001, &mut out);
        // Not armed before the first heartbeat.
        d.step(1.0, 0.001, &mut out);
        assert_eq!(d.state(), Cia402State::SwitchOnDisabled);
        d.receive(&Msg::new(0x77F, &[5]), 1.0, &mut out);
        d.step(1.09, 0.001, &mut out);
        assert!(out.is_empty());
        d.step(1.11, 0.001, &mut out);
        assert_eq!(out, vec![canopen::emcy(2, emcy::HEARTBEAT, 0x11)]);
    }

    #[test]
    fn in_stopped_the_consumer_runs_but_no_emcy_and_no_sdo() {
        let (mut d, _) = boot();
        ok(&mut d, dl(2, 0x1016, 1, 0x007F_0096, 4));
        ok(&mut d, dl(2, 0x1017, 0, 50, 2));
        let mut out = Vec::new();
        d.receive(&Msg::new(0x77F, &[5]), 0.0, &mut out);
        d.receive(&NmtCommand::Stop.frame(2), 0.0, &mut out);
        assert_eq!(d.nmt(), NmtState::Stopped);
        d.receive(&ul(2, 0x1000, 0), 0.0, &mut out);
        assert!(out.is_empty(), "SDO answered in Stopped: {out:?}");
        let mut t = 0.0;
        while t < 0.3 {
            t += 0.01;
            d.step(t, 0.01, &mut out);
        }
        // The heartbeat consumer fired: Fault latched, nothing but
        // heartbeats (state 0x04) on the bus.
        assert_eq!(d.state(), Cia402State::Fault);
        assert_eq!(d.fault_code(), Some(emcy::HEARTBEAT));
        assert!(
            out.iter().all(|m| *m == Msg::new(0x702, &[0x04])),
            "{out:?}"
        );
        assert_eq!(d.emcy_suppressed, 1);
        // After reset communication the fault and its history are there.
        d.receive(&NmtCommand::ResetCommunication.frame(2), t, &mut out);
        d.step(t, 0.01, &mut out);
        let r = sdo(&mut d, ul(2, 0x1003, 1));
        assert_eq!(r.data[4..6], 0x8130u16.to_le_bytes());
        assert_eq!(sdo(&mut d, ul(2, 0x1001, 0)).data[4], 0x11);
    }

    #[test]
    fn fault_reaction_zero_cuts_the_power_stage() {
        for (option, coasts) in [(0u32, true), (2, false)] {
            let (mut d, _) = boot();
            ok(&mut d, dl(2, 0x6060, 0, 3, 1));
            ok(&mut d, dl(2, 0x605E, 0, option, 2));
            ok(&mut d, dl(2, 0x6085, 0, 20_000, 4));
            enable(&mut d);
            ok(&mut d, dl(2, 0x60FF, 0, 1000, 4));
            let mut out = Vec::new();
            let mut t = 0.0;
            for _ in 0..200 {
                t += 0.001;
                d.step(t, 0.001, &mut out);
            }
            assert_eq!(d.actual_rpm(), 1000.0);
            d.raise_fault(emcy::OVER_CURRENT, &mut out);
            for _ in 0..20 {
                t += 0.001;
                d.step(t, 0.001, &mut out);
            }
            // 20 ms: coasting loses 40 rpm, the quick-stop ramp 400.
            let lost = 1000.0 - d.actual_rpm();
            if coasts {
                assert_eq!(d.state(), Cia402State::Fault);
                assert!((lost - 40.0).abs() < 1.0, "{lost}");
            } else {
                assert_eq!(d.state(), Cia402State::FaultReactionActive);
                assert!((lost - 400.0).abs() < 1.0, "{lost}");
            }
        }
    }

    #[test]
    fn event_tpdos_respect_the_inhibit_time() {
        let (mut d, _) = boot();
        ok(&mut d, dl(2, 0x6060, 0, 3, 1));
        // TPDO1 (statusword, the default mapping) plus velocity actual.
        ok(&mut d, dl(2, 0x1800, 1, 0xC000_0182, 4));
        ok(&mut d, dl(2, 0x1A00, 0, 0, 1));
        ok(&mut d, dl(2, 0x1A00, 2, 0x606C_0020, 4));
        ok(&mut d, dl(2, 0x1A00, 0, 2, 1));
        ok(&mut d, dl(2, 0x1800, 3, 200, 2)); // 20 ms
        ok(&mut d, dl(2, 0x1800, 1, 0x4000_0182, 4));
        ok(&mut d, dl(2, 0x6083, 0, 1000, 4));
        enable(&mut d);
        ok(&mut d, dl(2, 0x60FF, 0, 100, 4));
        let mut out = Vec::new();
        let mut t = 0.0;
        for _ in 0..1000 {
            t += 0.001;
            d.step(t, 0.001, &mut out);
        }
        let tpdos = out.iter().filter(|m| m.id == 0x182).count();
        // Changing for 0.1 s (ramp to 100 rpm at 1000 rpm/s): at most one
        // per 20 ms, then one more when it settles; then nothing.
        assert!((4..=8).contains(&tpdos), "{tpdos} TPDOs");
        // TPDO2-4 stay invalid.
        assert!(out.iter().all(|m| m.id & 0x780 != 0x280));
    }

    #[test]
    fn stored_parameters_survive_a_power_cycle() {
        let (mut d, _) = boot();
        ok(&mut d, dl(2, 0x6083, 0, 5000, 4));
        d.reboot();
        assert_eq!(d.value(0x6083, 0), Some(10_000));
        ok(&mut d, dl(2, 0x6083, 0, 5000, 4));
        ok(&mut d, dl(2, 0x1010, 1, SAVE, 4));
        d.reboot();
        assert_eq!(d.value(0x6083, 0), Some(5000));
        ok(&mut d, dl(2, 0x1011, 1, LOAD, 4));
        d.reboot();
        assert_eq!(d.value(0x6083, 0), Some(10_000));
    }

    #[test]
    fn another_eds_is_another_dictionary() {
        // A drive whose TPDO has an event timer (sub 5), which the EPOS2
        // lacks: the same write that the EPOS2 aborts is accepted.
        let text = "[1000]\nDataType=0x7\nAccessType=ro\nDefaultValue=0x20192\n\
                    [1800]\nObjectType=0x9\nSubNumber=3\n\
                    [1800sub0]\nDataType=0x5\nAccessType=ro\nDefaultValue=5\n\
                    [1800sub1]\nDataType=0x7\nAccessType=rw\nDefaultValue=$NODEID+0x180\n\
                    [1800sub5]\nDataType=0x6\nAccessType=rw\nDefaultValue=0\n";
        let eds = Arc::new(Eds::parse(text, "other.eds").unwrap());
        let mut d = Drive::with_eds(2, 500, eds);
        let mut out = Vec::new();
        d.step(0.0, 0.001, &mut out);
        ok(&mut d, dl(2, 0x1800, 5, 20, 2));
        assert_eq!(abort_code(&sdo(&mut d, ul(2, 0x6041, 0))), abort::NO_OBJECT);
        let (mut epos2, _) = boot();
        assert_eq!(
            abort_code(&sdo(&mut epos2, dl(2, 0x1800, 5, 20, 2))),
            abort::NO_SUBINDEX
        );
    }
}
