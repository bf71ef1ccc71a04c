//! One emulated EPOS2 node: object dictionary, NMT, SDO server, PDOs,
//! heartbeat producer and consumer, EMCY and the CiA 402 state machine in
//! Profile Velocity Mode. Pure: frames in, frames out, time passed in.
//!
//! Units are the EPOS2's own: velocities in motor rpm, accelerations in
//! rpm/s, current in mA, position in quadcounts, times in ms.

use std::collections::BTreeMap;

use crate::canopen::{
    self, abort, cob, controlword as cw, Cia402State, MapEntry, Msg, NmtCommand, NmtState,
    SdoRequest,
};

/// EPOS2 identity and defaults (EPOS2 firmware specification; Maxon's
/// CANopen vendor ID is 0x000000FB).
pub const VENDOR_ID: u32 = 0x0000_00FB;
/// Product code the emulator reports (an EPOS2 24/5).
pub const PRODUCT_CODE: u32 = 0x0000_0002;
/// Device type 0x1000: CiA 402 drive (0x0192), servo (0x0002 in the
/// upper word).
pub const DEVICE_TYPE: u32 = 0x0002_0192;
/// Profile Velocity Mode in 0x6060.
pub const MODE_PROFILE_VELOCITY: i8 = 3;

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
    pub const FOLLOWING_ERROR: u16 = 0x8611;
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Access {
    Ro,
    Rw,
}

#[derive(Clone, Copy, Debug)]
struct Entry {
    value: u32,
    /// Size in bytes (1, 2 or 4).
    size: u8,
    access: Access,
    /// May be mapped into an RPDO (w) or TPDO (r).
    mappable: bool,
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
    nmt: NmtState,
    state: Cia402State,
    od: BTreeMap<(u16, u8), Entry>,
    last_controlword: u16,
    actual_rpm: f64,
    position_qc: f64,
    current_ma: f64,
    /// Quadcounts per motor revolution.
    qc_per_rev: f64,
    fault_code: Option<u16>,
    last_hb_sent: f64,
    /// Time the master's heartbeat was last seen; None until the first.
    master_hb_seen: Option<f64>,
    tpdo_last: [f64; 2],
    sync_count: [u32; 2],
    /// RPDO values received with a synchronous transmission type, applied
    /// at the next SYNC.
    pending_rpdo: [Option<Msg>; 2],
    pub injected: Injected,
    /// Counters, for the emulator's report.
    pub rpdos_received: u64,
}

impl Drive {
    /// A drive that has just been powered: it sends its boot-up message at
    /// the first `step`.
    pub fn new(id: u8, encoder_counts: u32) -> Drive {
        let mut d = Drive {
            id,
            nmt: NmtState::BootUp,
            state: Cia402State::NotReadyToSwitchOn,
            od: BTreeMap::new(),
            last_controlword: 0,
            actual_rpm: 0.0,
            position_qc: 0.0,
            current_ma: 0.0,
            qc_per_rev: 4.0 * encoder_counts as f64,
            fault_code: None,
            last_hb_sent: f64::NEG_INFINITY,
            master_hb_seen: None,
            tpdo_last: [f64::NEG_INFINITY; 2],
            sync_count: [0; 2],
            pending_rpdo: [None; 2],
            injected: Injected::default(),
            rpdos_received: 0,
        };
        d.reset_od();
        d
    }

    fn put(&mut self, index: u16, sub: u8, value: u32, size: u8, access: Access, mappable: bool) {
        self.od.insert(
            (index, sub),
            Entry {
                value,
                size,
                access,
                mappable,
            },
        );
    }

    /// Power-on values of the object dictionary.
    fn reset_od(&mut self) {
        use Access::*;
        let id = self.id as u32;
        self.od.clear();
        self.put(0x1000, 0, DEVICE_TYPE, 4, Ro, false);
        self.put(0x1001, 0, 0, 1, Ro, false);
        self.put(0x1003, 0, 0, 1, Rw, false);
        for s in 1..=5 {
            self.put(0x1003, s, 0, 4, Ro, false);
        }
        self.put(0x1005, 0, 0x80, 4, Rw, false);
        self.put(0x1014, 0, 0x80 + id, 4, Rw, false);
        self.put(0x1016, 0, 1, 1, Ro, false);
        self.put(0x1016, 1, 0, 4, Rw, false);
        self.put(0x1017, 0, 0, 2, Rw, false);
        self.put(0x1018, 0, 4, 1, Ro, false);
        self.put(0x1018, 1, VENDOR_ID, 4, Ro, false);
        self.put(0x1018, 2, PRODUCT_CODE, 4, Ro, false);
        self.put(0x1018, 3, 0x2126_0000, 4, Ro, false);
        self.put(0x1018, 4, 0x1000 + id, 4, Ro, false);
        for (n, (rcob, tcob)) in [(cob::RPDO1, cob::TPDO1), (cob::RPDO2, cob::TPDO2)]
            .into_iter()
            .enumerate()
        {
            let n = n as u16;
            self.put(0x1400 + n, 0, 2, 1, Ro, false);
            self.put(0x1400 + n, 1, rcob as u32 + id, 4, Rw, false);
            self.put(0x1400 + n, 2, 255, 1, Rw, false);
            self.put(0x1600 + n, 0, 0, 1, Rw, false);
            self.put(0x1800 + n, 0, 5, 1, Ro, false);
            self.put(0x1800 + n, 1, tcob as u32 + id, 4, Rw, false);
            self.put(0x1800 + n, 2, 255, 1, Rw, false);
            self.put(0x1800 + n, 3, 0, 2, Rw, false);
            self.put(0x1800 + n, 5, 0, 2, Rw, false);
            self.put(0x1A00 + n, 0, 0, 1, Rw, false);
            for s in 1..=8 {
                self.put(0x1600 + n, s, 0, 4, Rw, false);
                self.put(0x1A00 + n, s, 0, 4, Rw, false);
            }
        }
        // Factory mapping, which the bridge must not trust: RPDO1 =
        // controlword only, TPDO1 = statusword only.
        self.od.get_mut(&(0x1600, 1)).unwrap().value = 0x6040_0010;
        self.od.get_mut(&(0x1600, 0)).unwrap().value = 1;
        self.od.get_mut(&(0x1A00, 1)).unwrap().value = 0x6041_0010;
        self.od.get_mut(&(0x1A00, 0)).unwrap().value = 1;
        self.put(0x6040, 0, 0, 2, Rw, true);
        self.put(0x6041, 0, 0, 2, Ro, true);
        self.put(0x6060, 0, 0, 1, Rw, true);
        self.put(0x6061, 0, 0, 1, Ro, true);
        self.put(0x6064, 0, 0, 4, Ro, true);
        self.put(0x606C, 0, 0, 4, Ro, true);
        self.put(0x6078, 0, 0, 2, Ro, true);
        self.put(0x607F, 0, 25_000, 4, Rw, false);
        self.put(0x6083, 0, 10_000, 4, Rw, false);
        self.put(0x6084, 0, 10_000, 4, Rw, false);
        self.put(0x6085, 0, 10_000, 4, Rw, false);
        self.put(0x60FF, 0, 0, 4, Rw, true);
        self.put(0x6502, 0, 0x0000_0025, 4, Ro, false);
    }

    fn get(&self, index: u16, sub: u8) -> u32 {
        self.od.get(&(index, sub)).map_or(0, |e| e.value)
    }
    fn set(&mut self, index: u16, sub: u8, value: u32) {
        if let Some(e) = self.od.get_mut(&(index, sub)) {
            e.value = value;
        }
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

    /// Power-cycle: everything back to its power-on value.
    pub fn reboot(&mut self) {
        let injected = self.injected;
        *self = Drive::new(self.id, (self.qc_per_rev / 4.0) as u32);
        self.injected = injected;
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
        for s in (2..=5).rev() {
            let v = self.get(0x1003, s - 1);
            self.set(0x1003, s, v);
        }
        self.set(0x1003, 1, code as u32);
        let n = (self.get(0x1003, 0) + 1).min(5);
        self.set(0x1003, 0, n);
        self.state = Cia402State::FaultReactionActive;
        out.push(canopen::emcy(self.id, code, reg));
    }

    /// Handle one received frame.
    pub fn receive(&mut self, m: &Msg, now: f64, out: &mut Vec<Msg>) {
        if self.injected.silent {
            return;
        }
        let id = self.id as u16;
        if m.id == cob::NMT && m.len >= 2 {
            if m.data[1] == 0 || m.data[1] == self.id {
                if let Some(c) = NmtCommand::from_byte(m.data[0]) {
                    self.nmt_command(c, out);
                }
            }
        } else if m.id == cob::SYNC && m.len == 0 {
            self.sync(out);
        } else if m.id == cob::SDO_RX + id {
            if !self.injected.sdo_mute {
                self.sdo(m, out);
            }
        } else if m.function() == cob::HEARTBEAT {
            let consumer = self.get(0x1016, 1);
            if consumer != 0 && m.node() as u32 == (consumer >> 16) & 0x7F {
                self.master_hb_seen = Some(now);
            }
        } else if self.nmt == NmtState::Operational {
            for n in 0..2u16 {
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

    fn nmt_command(&mut self, c: NmtCommand, out: &mut Vec<Msg>) {
        match c {
            NmtCommand::Start => self.nmt = NmtState::Operational,
            NmtCommand::Stop => self.nmt = NmtState::Stopped,
            NmtCommand::PreOperational => self.nmt = NmtState::PreOperational,
            NmtCommand::ResetNode => {
                self.reboot();
            }
            NmtCommand::ResetCommunication => {
                // Communication objects (0x1000-0x1FFF) back to power-on;
                // the drive state and its fault stay.
                let keep: Vec<_> = self
                    .od
                    .iter()
                    .filter(|(k, _)| k.0 >= 0x2000)
                    .map(|(k, v)| (*k, *v))
                    .collect();
                // The error register and history describe the drive, not
                // its communication: they stay too.
                let err: Vec<_> = (0..=5).map(|s| self.get(0x1003, s)).collect();
                let reg = self.get(0x1001, 0);
                self.reset_od();
                for (k, v) in keep {
                    self.od.insert(k, v);
                }
                self.set(0x1001, 0, reg);
                for (s, v) in err.into_iter().enumerate() {
                    self.set(0x1003, s as u8, v);
                }
                self.nmt = NmtState::BootUp;
                self.master_hb_seen = None;
                self.last_hb_sent = f64::NEG_INFINITY;
            }
        }
        let _ = out;
    }

    fn sdo(&mut self, m: &Msg, out: &mut Vec<Msg>) {
        let id = self.id;
        let Some(req) = canopen::sdo_request(m) else {
            return;
        };
        match req {
            SdoRequest::Upload { index, sub } => match self.od.get(&(index, sub)) {
                Some(e) => {
                    let v = if (index, sub) == (0x6041, 0) {
                        self.statusword() as u32
                    } else {
                        e.value
                    };
                    out.push(canopen::sdo_upload_response(id, index, sub, v, e.size));
                }
                None => out.push(canopen::sdo_abort(id, index, sub, self.missing(index))),
            },
            SdoRequest::Download {
                index,
                sub,
                value,
                len,
            } => {
                let r = self.write(index, sub, value, len, out);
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
        if self.od.keys().any(|k| k.0 == index) {
            abort::NO_SUBINDEX
        } else {
            abort::NO_OBJECT
        }
    }

    /// An SDO write, with the checks an EPOS2 makes.
    fn write(
        &mut self,
        index: u16,
        sub: u8,
        value: u32,
        len: u8,
        out: &mut Vec<Msg>,
    ) -> Result<(), u32> {
        let e = *self
            .od
            .get(&(index, sub))
            .ok_or_else(|| self.missing(index))?;
        if e.access == Access::Ro {
            return Err(abort::READ_ONLY);
        }
        if len != e.size {
            return Err(abort::LENGTH);
        }
        let is_pdo_param = (0x1400..0x1C00).contains(&index);
        if is_pdo_param && self.nmt == NmtState::Operational {
            return Err(abort::STATE);
        }
        if (0x1600..0x1800).contains(&index) || (0x1A00..0x1C00).contains(&index) {
            let rx = index < 0x1800;
            if sub == 0 {
                if value > 8 {
                    return Err(abort::RANGE);
                }
                let mut bits = 0u32;
                for s in 1..=value as u8 {
                    let me = MapEntry::from_u32(self.get(index, s));
                    let Some(target) = self.od.get(&(me.index, me.sub)) else {
                        return Err(abort::NOT_MAPPABLE);
                    };
                    if !target.mappable
                        || me.bits as u32 != 8 * target.size as u32
                        || (rx && target.access == Access::Ro)
                    {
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
            (0x6060, 0) if value as i8 != MODE_PROFILE_VELOCITY => return Err(abort::RANGE),
            (0x6083..=0x6085, 0) if value == 0 => return Err(abort::RANGE),
            _ => {}
        }
        self.set(index, sub, value);
        match (index, sub) {
            (0x6060, 0) => self.set(0x6061, 0, value),
            (0x6040, 0) => self.controlword(value as u16, out),
            (0x1003, 0) if value == 0 => {
                for s in 1..=5 {
                    self.set(0x1003, s, 0);
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn apply_rpdo(&mut self, n: u16, m: &Msg, out: &mut Vec<Msg>) {
        let count = self.get(0x1600 + n, 0) as u8;
        let mut bit = 0usize;
        for s in 1..=count {
            let me = MapEntry::from_u32(self.get(0x1600 + n, s));
            let bytes = me.bits as usize / 8;
            let at = bit / 8;
            if at + bytes > m.len as usize {
                // EPOS2: "CAN PDO length error".
                self.raise_fault(0x8210, out);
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

    fn tpdo(&self, n: u16) -> Msg {
        let count = self.get(0x1A00 + n, 0) as u8;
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
        Msg::new((self.get(0x1800 + n, 1) & 0x7FF) as u16, &data[..at])
    }

    fn sync(&mut self, out: &mut Vec<Msg>) {
        if self.nmt != NmtState::Operational {
            return;
        }
        for n in 0..2u16 {
            if let Some(m) = self.pending_rpdo[n as usize].take() {
                self.apply_rpdo(n, &m, out);
            }
            let t = self.get(0x1800 + n, 2);
            if (1..=240).contains(&t)
                && self.get(0x1800 + n, 1) & 0x8000_0000 == 0
                && self.get(0x1A00 + n, 0) > 0
            {
                self.sync_count[n as usize] += 1;
                if self.sync_count[n as usize] >= t {
                    self.sync_count[n as usize] = 0;
                    out.push(self.tpdo(n));
                }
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
        let _ = out;
        if self.state == Fault {
            if c & cw::FAULT_RESET != 0 && prev & cw::FAULT_RESET == 0 {
                self.fault_code = None;
                self.set(0x1001, 0, 0);
                self.state = SwitchOnDisabled;
                out.push(canopen::emcy(self.id, emcy::ERROR_RESET, 0));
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
        // Motion: Profile Velocity Mode ramps to the target with the
        // profile acceleration or deceleration; quick stop and the fault
        // reaction ramp to zero with the quick-stop deceleration; a
        // disabled power stage lets the motor run down at that rate too.
        let halt = self.last_controlword & cw::HALT != 0;
        let (target, rate) = match self.state {
            OperationEnabled if !halt => {
                let max = self.get(0x607F, 0) as f64;
                let t = (self.target_rpm() as f64).clamp(-max, max);
                let accel = t.abs() > self.actual_rpm.abs() && t * self.actual_rpm >= 0.0;
                (t, self.get(if accel { 0x6083 } else { 0x6084 }, 0) as f64)
            }
            OperationEnabled => (0.0, self.get(0x6084, 0) as f64),
            _ => (0.0, self.get(0x6085, 0) as f64),
        };
        let before = self.actual_rpm;
        let dv = (target - self.actual_rpm).clamp(-rate * dt, rate * dt);
        self.actual_rpm += dv;
        self.position_qc += (before + self.actual_rpm) * 0.5 / 60.0 * self.qc_per_rev * dt;
        // A toy current: friction plus a term in acceleration, in mA.
        let enabled = matches!(
            self.state,
            OperationEnabled | QuickStopActive | FaultReactionActive
        );
        self.current_ma = if enabled {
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

        // Heartbeat producer.
        let hb_ms = self.get(0x1017, 0) as f64;
        if hb_ms > 0.0
            && !self.injected.heartbeat_stopped
            && now - self.last_hb_sent >= hb_ms / 1000.0 - 1e-9
        {
            out.push(canopen::heartbeat(self.id, self.nmt));
            self.last_hb_sent = now;
        }
        // Heartbeat consumer: armed by the first heartbeat it receives.
        let consumer = self.get(0x1016, 1);
        let limit_ms = (consumer & 0xFFFF) as f64;
        if limit_ms > 0.0 {
            if let Some(seen) = self.master_hb_seen {
                if now - seen > limit_ms / 1000.0 {
                    self.master_hb_seen = None;
                    self.raise_fault(emcy::HEARTBEAT, out);
                }
            }
        }
        // Event-driven TPDOs.
        if self.nmt == NmtState::Operational {
            for n in 0..2u16 {
                let t = self.get(0x1800 + n, 2);
                let period_ms = self.get(0x1800 + n, 5) as f64;
                if t >= 254
                    && period_ms > 0.0
                    && self.get(0x1800 + n, 1) & 0x8000_0000 == 0
                    && self.get(0x1A00 + n, 0) > 0
                    && now - self.tpdo_last[n as usize] >= period_ms / 1000.0 - 1e-9
                {
                    self.tpdo_last[n as usize] = now;
                    out.push(self.tpdo(n));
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

    #[test]
    fn boots_with_a_bootup_message() {
        let (d, out) = boot();
        assert_eq!(out, vec![Msg::new(0x702, &[0])]);
        assert_eq!(d.nmt(), NmtState::PreOperational);
        assert_eq!(d.state(), Cia402State::SwitchOnDisabled);
    }

    #[test]
    fn sdo_reads_identity_and_aborts_unknown_objects() {
        let (mut d, _) = boot();
        let r = sdo(&mut d, ul(2, 0x1018, 1));
        assert_eq!(r.id, 0x582);
        assert_eq!(
            u32::from_le_bytes(r.data[4..8].try_into().unwrap()),
            VENDOR_ID
        );
        let r = sdo(&mut d, ul(2, 0x2345, 0));
        assert_eq!(r.data[0], 0x80);
        assert_eq!(
            u32::from_le_bytes(r.data[4..8].try_into().unwrap()),
            abort::NO_OBJECT
        );
        let r = sdo(&mut d, dl(2, 0x6041, 0, 1, 2));
        assert_eq!(
            u32::from_le_bytes(r.data[4..8].try_into().unwrap()),
            abort::READ_ONLY
        );
        let r = sdo(&mut d, dl(2, 0x6083, 0, 1, 2));
        assert_eq!(
            u32::from_le_bytes(r.data[4..8].try_into().unwrap()),
            abort::LENGTH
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
            assert_eq!(sdo(&mut d, m).data[0], 0x60);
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
    fn heartbeat_consumer_faults_when_the_master_goes_quiet() {
        let (mut d, _) = boot();
        assert_eq!(sdo(&mut d, dl(2, 0x1016, 1, 0x007F_0064, 4)).data[0], 0x60);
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
}
