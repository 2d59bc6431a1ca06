//! Connect: boot-up of every drive, identity and family, fault left from before, the
//! configuration, NMT start, then the bus services.

use std::time::Duration;

use super::{Class, Core, drive_state};
use crate::canopen::cia402::{State, controlword as cw};
use crate::canopen::epos::objects as obj;
use crate::canopen::epos::{DriveFamily, IPM_PROBE, MAXON_VENDOR_ID};
use crate::canopen::heartbeat::HeartbeatProducer;
use crate::canopen::nmt::{NmtCommand, NmtState, NmtTarget, nmt_frame};
use crate::canopen::sync::SyncProducer;
use crate::rig::layout::configuration_writes;
use crate::rig::{BOOT_TIMEOUT_MS, RigError, RigState};

impl Core {
    /// Defence in depth: the drive's own limits (software position limits, maximum
    /// acceleration, current limits), written and read back. A drive that does not hold
    /// what was written refuses the connect, naming the object and both values.
    async fn write_limits(&mut self, i: usize) -> Result<(), RigError> {
        let a = self.axis(i).clone();
        let writes = a.drive.limit_writes(
            a.position_limits_qc,
            self.cfg.max_acceleration_rpm_s,
            self.cfg.continuous_current_ma,
            self.cfg.output_current_ma,
        );
        for w in &writes {
            self.sdo_write(i, w.index, w.sub, &w.data).await?;
            let back = self.sdo(i, w.index, w.sub, None).await?;
            // 0x607D is signed, the others unsigned.
            let signed = w.index == obj::SOFTWARE_POSITION_LIMIT;
            let value = |b: &[u8]| {
                let mut x = [0u8; 8];
                let n = b.len().min(8);
                x[..n].copy_from_slice(&b[..n]);
                let v = u64::from_le_bytes(x);
                if signed && n > 0 && n < 8 && b[n - 1] & 0x80 != 0 {
                    (v | (u64::MAX << (8 * n))) as i64
                } else {
                    v as i64
                }
            };
            if back != w.data {
                return Err(RigError::Limit {
                    axis: a.name.clone(),
                    node: a.node.get(),
                    index: w.index,
                    sub: w.sub,
                    wrote: value(&w.data),
                    read: value(&back),
                });
            }
        }
        Ok(())
    }

    pub(super) async fn connect(&mut self) -> Result<(), RigError> {
        self.set_state(RigState::Connecting);
        // Drives that are already up reboot their communication; drives still powering
        // up send their boot-up on their own. Either way we wait for every boot-up.
        self.send(
            nmt_frame(NmtCommand::ResetCommunication, NmtTarget::All),
            Class::Normal,
        )
        .await?;
        let boot = Duration::from_millis(BOOT_TIMEOUT_MS);
        self.wait_for(
            boot,
            |c| {
                let missing: Vec<String> = (0..6)
                    .filter(|&i| !c.axes[i].booted)
                    .map(|i| c.axis(i).label())
                    .collect();
                format!("no boot-up from {}", missing.join(", "))
            },
            |c| c.axes.iter().all(|a| a.booted),
        )
        .await?;
        // The master heartbeat runs before the drives' consumers (0x1016) are written.
        let hb = Duration::from_millis(u64::from(self.cfg.heartbeat_period_ms.max(1)));
        self.hb_producer = Some(HeartbeatProducer::new(
            self.master,
            NmtState::PreOperational,
            hb,
        ));
        for i in 0..6 {
            let v = self.sdo(i, obj::IDENTITY, 1, None).await?;
            let vendor = v
                .get(..4)
                .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            if vendor != Some(MAXON_VENDOR_ID) {
                let a = self.axis(i);
                return Err(RigError::Identity {
                    axis: a.name.clone(),
                    node: a.node.get(),
                    reason: match vendor {
                        Some(v) => {
                            format!("vendor id 0x{v:08X}, expected 0x{MAXON_VENDOR_ID:08X} (maxon)")
                        }
                        None => format!("vendor id of {} bytes", v.len()),
                    },
                });
            }
        }
        // The family the profile names, against the drive's: only an EPOS2 has the IPM
        // buffer status. Streaming records a drive does not understand would fault it.
        for i in 0..6 {
            let (index, sub) = IPM_PROBE;
            let probe = match self.sdo(i, index, sub, None).await {
                Ok(v) => Ok(v),
                Err(RigError::Sdo { abort, .. }) => Err(abort),
                Err(e) => return Err(e),
            };
            let found = DriveFamily::from_ipm_probe(probe.as_deref().map_err(|c| *c));
            let a = self.axis(i);
            if let Some(f) = found
                && f != a.drive
            {
                return Err(RigError::Identity {
                    axis: a.name.clone(),
                    node: a.node.get(),
                    reason: format!(
                        "the profile names an {}, the drive answers as an {} (SDO upload of 0x{index:04X}:{sub})",
                        a.drive.name(),
                        f.name()
                    ),
                });
            }
        }
        // A drive still in fault from before this connection (typically the heartbeat of a
        // console that went away) is reset once, and says so; a fault that stays is reported.
        for i in 0..6 {
            let v = self.sdo(i, obj::STATUSWORD, 0, None).await?;
            let Some(b) = v.get(..2) else { continue };
            let sw = u16::from_le_bytes([b[0], b[1]]);
            if matches!(drive_state(Some(sw)), Some(State::Fault)) {
                self.log(format!(
                    "{}: in fault before this connection (statusword 0x{sw:04X}): fault reset",
                    self.axis(i).label()
                ));
                self.sdo_write(i, obj::CONTROLWORD, 0, &cw::FAULT_RESET_CMD.to_le_bytes())
                    .await?;
                self.sdo_write(i, obj::CONTROLWORD, 0, &0u16.to_le_bytes())
                    .await?;
            }
        }
        for i in 0..6 {
            let writes = configuration_writes(&self.cfg, &self.cfg.axes[i].clone())
                .map_err(|e| RigError::Refused(format!("{}: {e}", self.axis(i).label())))?;
            self.sdo_writes(i, &writes).await?;
            self.write_limits(i).await?;
        }
        self.send(nmt_frame(NmtCommand::Start, NmtTarget::All), Class::Normal)
            .await?;
        if let Some(h) = self.hb_producer.as_mut() {
            h.set_state(NmtState::Operational);
        }
        let now = self.now();
        let timeout = Duration::from_millis(u64::from(self.cfg.heartbeat_timeout_ms.max(1)));
        for a in &self.cfg.axes {
            self.hb_consumer.watch(a.node, timeout, now);
        }
        self.watching = true;
        let period = Duration::from_millis(u64::from(self.cfg.sync_period_ms));
        self.sync = SyncProducer::new(period).ok();
        for i in 0..6 {
            let v = self.sdo(i, obj::STATUSWORD, 0, None).await?;
            if let Some(b) = v.get(..2)
                && self.axes[i].statusword.is_none()
            {
                self.axes[i].statusword = Some(u16::from_le_bytes([b[0], b[1]]));
            }
        }
        self.log(format!(
            "connected: six drives on {}, {} unlocked",
            self.uri,
            self.cfg.unlocked.machine_name()
        ));
        self.set_state(RigState::Connected);
        Ok(())
    }
}
