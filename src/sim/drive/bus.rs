//! The drive on the bus: NMT, SDO, RPDOs (event and synchronous), SYNC, TPDOs (on
//! SYNC, on change with inhibit time, event timer), heartbeat; the statusword and the
//! actual values it reports, in its family's objects.

use super::{Motion, RPDOS, SimDrive, TPDOS};
use crate::can::Frame;
use crate::canopen::cia402::{DriveStateMachine, State};
use crate::canopen::emcy::{codes, error_register as register};
use crate::canopen::epos::objects as obj;
use crate::canopen::heartbeat::{HeartbeatConsumer, HeartbeatEvent, HeartbeatProducer};
use crate::canopen::nmt::{NmtReaction, NmtState};
use crate::canopen::pdo::{MappingEntry, PdoMapping, sign_extend};
use crate::canopen::sdo::{AbortCode, ObjectDictionary};
use crate::canopen::sync::SYNC_COB_ID;
use crate::sim::od::{self};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

impl SimDrive {
    /// Handles one bus frame. Never panics on any frame.
    pub fn on_frame(&mut self, frame: &Frame, now: Duration) {
        if !self.booted || frame.is_remote() {
            return;
        }
        // The master's heartbeat (and anyone's) feeds the consumer.
        if let Some(HeartbeatEvent::Rebooted { .. }) = self.consumer.on_frame(frame, now) {
            // A master that reboots keeps being watched; nothing to do.
        }
        let id = frame.id();
        if id == 0x000 {
            self.on_nmt(frame, now);
            return;
        }
        if self.nmt.state() == NmtState::Stopped {
            // Stopped: NMT and heartbeat only.
            return;
        }
        if id == SYNC_COB_ID {
            self.on_sync(now);
            return;
        }
        if id == 0x600 + u16::from(self.cfg.node.get()) {
            let p = frame.payload();
            if let Some((index, code)) = self.sdo_refused
                && p.len() == 8
                && matches!(p[0] >> 5, 1 | 2)
                && u16::from_le_bytes([p[1], p[2]]) == index
            {
                let mut d = [0x80, p[1], p[2], p[3], 0, 0, 0, 0];
                d[4..].copy_from_slice(&code.to_le_bytes());
                self.outbox
                    .push(Frame::data(0x580 + u16::from(self.cfg.node.get()), &d));
                return;
            }
            if let Some(reply) = self.refuse_pdo_write(frame) {
                self.outbox.push(reply);
                return;
            }
            self.refresh_od();
            if let Some(out) = self.sdo.on_frame(frame, &mut self.od) {
                if let Some(f) = out.reply {
                    self.outbox.push(f);
                }
                if let Some((index, sub)) = out.written {
                    if let Some((pi, ps, value)) = &self.pinned
                        && (*pi, *ps) == (index, sub)
                    {
                        let _ = self.od.set_raw(index, sub, value);
                    }
                    self.on_written(index, sub, now);
                }
            }
            return;
        }
        if self.nmt.state() == NmtState::Operational {
            for n in 0..RPDOS {
                let comm = 0x1400 + n as u16;
                let cob = self.od.get_u32(comm, 1).unwrap_or(1 << 31);
                if cob & (1 << 31) != 0 || (cob & 0x7FF) as u16 != id {
                    continue;
                }
                let ttype = self.od.get_u8(comm, 2).unwrap_or(255);
                if ttype <= 240 {
                    self.pending_rpdo.push((n, *frame));
                } else {
                    self.apply_rpdo(n, frame, now);
                }
            }
        }
    }

    /// The PDO rules of CiA 301 an EPOS2/EPOS4 holds a master to, checked before the SDO
    /// server takes a download (the drive's answer is an abort, the object stays):
    /// - the mapping (0x1600-0x1603, 0x1A00-0x1A03) changes in pre-operational only:
    ///   maxon 0x0F00FFC0 "wrong NMT state" while operational;
    /// - a mapping count whose entries exceed the 64 bits of a frame: 0x06040042;
    /// - the CAN-ID of a valid PDO (bit 31 clear) changes only by way of invalid:
    ///   0x06090030.
    fn refuse_pdo_write(&self, frame: &Frame) -> Option<Frame> {
        let p = frame.payload();
        // Initiate download (ccs 1), expedited or segmented.
        if p.len() != 8 || p[0] >> 5 != 1 {
            return None;
        }
        let (index, sub) = (u16::from_le_bytes([p[1], p[2]]), p[3]);
        let value = u32::from_le_bytes([p[4], p[5], p[6], p[7]]);
        // Counts and COB-IDs are short: a master sends them expedited (data in bytes 4-7).
        let expedited = p[0] & 0x02 != 0;
        let mapping = matches!(index, 0x1600..=0x1603 | 0x1A00..=0x1A03);
        let code = if mapping && self.nmt.state() == NmtState::Operational {
            AbortCode::EPOS_WRONG_NMT_STATE
        } else if mapping && expedited && sub == 0 && self.mapped_bits(index, p[4]) > 64 {
            AbortCode::PDO_LENGTH
        } else if matches!(index, 0x1400..=0x1403 | 0x1800..=0x1803)
            && expedited
            && sub == 1
            && value & (1 << 31) == 0
            && self
                .od
                .get_u32(index, 1)
                .is_ok_and(|cur| cur & (1 << 31) == 0 && cur & 0x7FF != value & 0x7FF)
        {
            AbortCode::INVALID_VALUE
        } else {
            return None;
        };
        let mut d = [0x80, p[1], p[2], p[3], 0, 0, 0, 0];
        d[4..].copy_from_slice(&code.0.to_le_bytes());
        Some(Frame::data(0x580 + u16::from(self.cfg.node.get()), &d))
    }

    /// The bits the first `count` entries of mapping object `index` take.
    fn mapped_bits(&self, index: u16, count: u8) -> u32 {
        (1..=count.min(8))
            .filter_map(|s| self.od.get_u32(index, s).ok())
            .map(|e| e & 0xFF)
            .sum()
    }

    pub(super) fn on_nmt(&mut self, frame: &Frame, now: Duration) {
        let Ok(Some(reaction)) = self.nmt.on_frame(frame) else {
            return;
        };
        match reaction {
            NmtReaction::State(s) => {
                self.hb.set_state(s);
                if s != NmtState::Operational {
                    self.pending_rpdo.clear();
                }
            }
            NmtReaction::ResetNode { bootup } => {
                self.reset_application();
                self.after_boot(bootup);
            }
            NmtReaction::ResetCommunication { bootup } => {
                let fresh = od::build(
                    &Self::od_params(&self.cfg),
                    Arc::new(AtomicBool::new(false)),
                );
                od::reset_communication(&mut self.od, &fresh);
                self.after_boot(bootup);
            }
        }
        let _ = now;
    }

    pub(super) fn reset_application(&mut self) {
        let enabled = self.ipm.enabled.clone();
        enabled.store(false, Ordering::Relaxed);
        self.od = od::build(&Self::od_params(&self.cfg), enabled);
        self.dsm = DriveStateMachine::new();
        self.dsm.init_complete();
        self.ipm.buf.clear();
        self.ipm.active = false;
        self.ipm.errors = 0;
        self.motion = Motion::Hold;
        self.hold_here();
        self.homing_attained = false;
        self.homing_error = false;
        self.target_reached = false;
        self.following_error_flag = false;
        self.tpdo = Default::default();
        self.pending_rpdo.clear();
    }

    pub(super) fn after_boot(&mut self, bootup: Frame) {
        self.outbox.push(bootup);
        self.hb = HeartbeatProducer::new(self.cfg.node, NmtState::PreOperational, Duration::ZERO);
        self.consumer = HeartbeatConsumer::new();
    }

    pub(super) fn apply_rpdo(&mut self, n: usize, frame: &Frame, now: Duration) {
        let Some(map) = self.mapping(0x1600 + n as u16) else {
            return;
        };
        let values = match map.decode(frame) {
            Ok(v) => v,
            Err(_) => {
                // CiA 301: a PDO shorter than its mapping is a PDO length error.
                let reg = self.error_register() | register::GENERIC | register::COMMUNICATION;
                self.emcy(codes::PDO_LENGTH, reg);
                return;
            }
        };
        for (m, v) in map.entries().iter().zip(values) {
            let n_bytes = usize::from(m.bits).div_ceil(8);
            let bytes = v.to_le_bytes();
            // The firmware checks a value from a PDO as from an SDO (a mode it lacks is
            // not taken); a refused value is dropped.
            if self.od.sdo_write(m.index, m.sub, &bytes[..n_bytes]).is_ok() {
                self.on_written(m.index, m.sub, now);
            }
        }
    }

    pub(super) fn mapping(&self, index: u16) -> Option<PdoMapping> {
        let count = self.od.get_u8(index, 0).ok()?;
        let entries: Vec<MappingEntry> = (1..=count.min(8))
            .filter_map(|s| self.od.get_u32(index, s).ok())
            .map(MappingEntry::from_u32)
            .collect();
        PdoMapping::new(entries).ok()
    }

    pub(super) fn on_sync(&mut self, now: Duration) {
        if self.nmt.state() != NmtState::Operational {
            return;
        }
        for (n, f) in std::mem::take(&mut self.pending_rpdo) {
            self.apply_rpdo(n, &f, now);
        }
        if self.mode() == 8 {
            self.csp_on_sync();
        }
        self.refresh_od();
        for n in 0..TPDOS {
            let comm = 0x1800 + n as u16;
            let cob = self.od.get_u32(comm, 1).unwrap_or(1 << 31);
            if cob & (1 << 31) != 0 {
                continue;
            }
            let ttype = self.od.get_u8(comm, 2).unwrap_or(255);
            let send = match ttype {
                0 => {
                    let data = self.tpdo_data(n);
                    data.is_some() && data != self.tpdo[n].last
                }
                1..=240 => {
                    self.tpdo[n].syncs += 1;
                    if self.tpdo[n].syncs >= u32::from(ttype) {
                        self.tpdo[n].syncs = 0;
                        true
                    } else {
                        false
                    }
                }
                _ => false,
            };
            if send {
                self.send_tpdo(n, cob, now);
            }
        }
    }

    pub(super) fn tpdo_data(&self, n: usize) -> Option<Vec<u8>> {
        let map = self.mapping(0x1A00 + n as u16)?;
        let values: Vec<u64> = map
            .entries()
            .iter()
            .map(|m| {
                let raw = self.od.get_raw(m.index, m.sub).unwrap_or(&[]);
                let mut b = [0u8; 8];
                let k = raw.len().min(8);
                b[..k].copy_from_slice(&raw[..k]);
                let v = u64::from_le_bytes(b);
                if m.bits >= 64 {
                    v
                } else {
                    v & ((1u64 << m.bits) - 1)
                }
            })
            .collect();
        map.encode(&values).ok()
    }

    pub(super) fn send_tpdo(&mut self, n: usize, cob: u32, now: Duration) {
        if let Some(data) = self.tpdo_data(n) {
            self.outbox.push(Frame::data((cob & 0x7FF) as u16, &data));
            self.tpdo[n].last = Some(data);
            self.tpdo[n].last_sent = Some(now);
        }
    }

    /// After [`step`](Self::step) and the rig's current update: boot-up, heartbeat,
    /// event-driven TPDOs (on change, respecting inhibit time; event timer).
    pub fn publish(&mut self, now: Duration) {
        if !self.booted {
            self.booted = true;
            self.dsm.init_complete();
            let f = self.nmt.boot();
            self.after_boot(f);
        }
        if !self.heartbeat_muted
            && let Some(f) = self.hb.poll(now)
        {
            self.outbox.push(f);
        }
        self.refresh_od();
        if self.nmt.state() != NmtState::Operational {
            return;
        }
        for n in 0..TPDOS {
            let comm = 0x1800 + n as u16;
            let cob = self.od.get_u32(comm, 1).unwrap_or(1 << 31);
            let ttype = self.od.get_u8(comm, 2).unwrap_or(255);
            if cob & (1 << 31) != 0 || ttype < 254 {
                continue;
            }
            let inhibit =
                Duration::from_micros(100 * u64::from(self.od.get_u16(comm, 3).unwrap_or(0)));
            let timer = Duration::from_millis(u64::from(self.od.get_u16(comm, 5).unwrap_or(0)));
            let run = &self.tpdo[n];
            if run.last_sent.is_some_and(|t| now < t + inhibit) {
                continue;
            }
            let data = self.tpdo_data(n);
            let changed = data.is_some() && data != run.last;
            let timer_due = !timer.is_zero() && run.last_sent.is_none_or(|t| now >= t + timer);
            if changed || timer_due {
                self.send_tpdo(n, cob, now);
            }
        }
    }

    pub(super) fn compose_statusword(&self) -> u16 {
        let mut extra = 0u16;
        if self.dsm.is_power_enabled() {
            extra |= 1 << 4; // voltage enabled
        }
        extra |= 1 << 9; // remote
        if self.target_reached {
            extra |= 1 << 10;
        }
        let mode = self.mode();
        match mode {
            7 if self.ipm.active => extra |= 1 << 12,
            6 => {
                if self.homing_attained {
                    extra |= 1 << 12;
                }
                if self.homing_error {
                    extra |= 1 << 13;
                }
            }
            // PVM bit 12: speed is zero.
            3 if self.vel.abs() < 1.0 => extra |= 1 << 12,
            // CSP bit 12: the drive follows the target.
            8 if self.dsm.state() == State::OperationEnabled => extra |= 1 << 12,
            _ => {}
        }
        if matches!(mode, 7 | 8) && self.following_error_flag {
            extra |= 1 << 13;
        }
        if self.referenced {
            extra |= 1 << 15;
        }
        self.dsm.statusword(extra)
    }

    pub(super) fn refresh_od(&mut self) {
        let sw = self.compose_statusword();
        let od = &mut self.od;
        let _ = od.set_u16(obj::STATUSWORD, 0, sw);
        let clamp32 = |v: f64| v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        let pos = self.pos + self.offset;
        let _ = od.set_i32(obj::POSITION_ACTUAL, 0, clamp32(pos));
        let rpm = self.vel * 60.0 / self.cfg.qc_per_rev;
        let _ = od.set_i32(obj::VELOCITY_ACTUAL, 0, clamp32(rpm));
        let actual = self.cfg.family.firmware().actual;
        for (m, v) in [
            (actual.velocity_averaged, self.vel_avg),
            (actual.current, self.current_ma),
            (actual.current_averaged, self.current_avg_ma),
            (actual.following_error, self.demand.p - pos),
        ] {
            set_integer(od, m, v);
        }
        // The IPM buffer, where the drive has one.
        let bs = self.buffer_status();
        let used = self.ipm.buf.len() as u16;
        let od = &mut self.od;
        let _ = od.set_u16(obj::IPM_BUFFER_STATUS, 1, bs);
        let _ = od.set_u16(
            obj::INTERPOLATION_DATA_CONFIG,
            obj::IPM_USED_ENTRIES_SUB,
            used,
        );
        if let Some(t) = actual.torque {
            let rated = f64::from(od.get_u32(obj::RATED_TORQUE_EPOS4, 0).unwrap_or(1).max(1));
            let torque_mnm = self.current_ma * self.cfg.torque_constant_nm_per_a;
            set_integer(od, t, torque_mnm / rated * 1000.0);
        }
    }

    /// A signed actual value of the family (`m`) as the drive reports it, before scaling.
    pub(super) fn reported(&self, m: MappingEntry) -> f64 {
        let raw = self.od.get_raw(m.index, m.sub).unwrap_or(&[]);
        let mut b = [0u8; 8];
        let k = raw.len().min(8);
        b[..k].copy_from_slice(&raw[..k]);
        sign_extend(u64::from_le_bytes(b), m.bits) as f64
    }
}

/// Stores `v` rounded and saturated into the signed integer object `m`.
fn set_integer(od: &mut ObjectDictionary, m: MappingEntry, v: f64) {
    let max = ((1i64 << (m.bits - 1)) - 1) as f64;
    let x = v.round().clamp(-max - 1.0, max) as i64;
    let n = usize::from(m.bits / 8);
    let _ = od.set_raw(m.index, m.sub, &x.to_le_bytes()[..n]);
}

#[cfg(test)]
mod tests {
    use super::super::{DriveConfig, SimDrive};
    use crate::can::Frame;
    use crate::canopen::NodeId;
    use crate::canopen::epos::DriveFamily;
    use std::time::Duration;

    const NODE: u8 = 2;

    /// A booted EPOS2, pre-operational.
    fn drive() -> SimDrive {
        let mut d = SimDrive::new(DriveConfig::new(
            NodeId::new(NODE).unwrap(),
            DriveFamily::Epos2,
        ));
        d.publish(Duration::ZERO);
        d.drain_outbox();
        d
    }

    fn nmt(d: &mut SimDrive, command: u8) {
        d.on_frame(&Frame::data(0x000, &[command, NODE]), Duration::ZERO);
        d.drain_outbox();
    }

    /// An expedited download of `data` (1-4 bytes): the abort code, if the drive aborts.
    fn download(d: &mut SimDrive, index: u16, sub: u8, data: &[u8]) -> Option<u32> {
        let n = data.len();
        let [lo, hi] = index.to_le_bytes();
        let mut p = [0x23 | (((4 - n) as u8) << 2), lo, hi, sub, 0, 0, 0, 0];
        p[4..4 + n].copy_from_slice(data);
        d.on_frame(&Frame::data(0x600 + u16::from(NODE), &p), Duration::ZERO);
        let reply = d
            .drain_outbox()
            .into_iter()
            .find(|f| f.id() == 0x580 + u16::from(NODE))
            .expect("an SDO reply");
        let r = reply.payload();
        match r[0] {
            0x60 => None,
            0x80 => Some(u32::from_le_bytes([r[4], r[5], r[6], r[7]])),
            c => panic!("reply 0x{c:02X} to a download"),
        }
    }

    fn value(d: &SimDrive, index: u16, sub: u8) -> Vec<u8> {
        d.od().get_raw(index, sub).unwrap().to_vec()
    }

    /// Operational, the mapping objects abort "wrong NMT state" (maxon 0x0F00FFC0) and
    /// stay; pre-operational again, the same write is taken.
    #[test]
    fn pdo_mapping_changes_only_in_pre_operational() {
        let mut d = drive();
        nmt(&mut d, 0x01);
        let before = value(&d, 0x1A00, 1);
        for (index, sub, data) in [
            (0x1A00u16, 0u8, vec![0u8]),
            (0x1A00, 1, 0x6064_0020u32.to_le_bytes().to_vec()),
            (0x1603, 0, vec![0]),
        ] {
            let code = download(&mut d, index, sub, &data);
            assert_eq!(code, Some(0x0F00_FFC0), "0x{index:04X}:{sub}");
        }
        assert_eq!(value(&d, 0x1A00, 0), [1]);
        assert_eq!(value(&d, 0x1A00, 1), before);
        nmt(&mut d, 0x80);
        assert_eq!(download(&mut d, 0x1A00, 0, &[0]), None);
        assert_eq!(value(&d, 0x1A00, 0), [0]);
    }

    /// A mapping count whose entries exceed the 64 bits of a frame aborts 0x06040042 and
    /// the count stays.
    #[test]
    fn a_mapping_beyond_64_bits_is_refused() {
        let mut d = drive();
        let w = |v: u32| v.to_le_bytes();
        assert_eq!(download(&mut d, 0x1401, 1, &w(0x8000_0302)), None);
        assert_eq!(download(&mut d, 0x1601, 0, &[0]), None);
        assert_eq!(download(&mut d, 0x1601, 1, &w(0x20C1_0040)), None);
        assert_eq!(download(&mut d, 0x1601, 2, &w(0x6040_0010)), None);
        assert_eq!(download(&mut d, 0x1601, 0, &[2]), Some(0x0604_0042));
        assert_eq!(value(&d, 0x1601, 0), [0]);
        assert_eq!(download(&mut d, 0x1601, 0, &[1]), None);
    }

    /// The CAN-ID of a valid PDO changes only by way of invalid (CiA 301: 0x06090030);
    /// writing the same valid COB-ID again is taken.
    #[test]
    fn the_can_id_of_a_valid_pdo_changes_only_by_way_of_invalid() {
        let mut d = drive();
        let w = |v: u32| v.to_le_bytes();
        assert_eq!(download(&mut d, 0x1800, 1, &w(0x182)), None);
        assert_eq!(download(&mut d, 0x1800, 1, &w(0x192)), Some(0x0609_0030));
        assert_eq!(value(&d, 0x1800, 1), w(0x182));
        assert_eq!(download(&mut d, 0x1800, 1, &w(0x8000_0192)), None);
        assert_eq!(download(&mut d, 0x1800, 1, &w(0x192)), None);
        assert_eq!(value(&d, 0x1800, 1), w(0x192));
    }
}
