//! Homing every active axis with the profile's method, done on fresh statuswords and
//! the positions that follow them.

use std::time::Duration;

use super::{Core, STATUS_SETTLE};
use crate::canopen::cia402::{Mode, Statusword, controlword as cw};
use crate::canopen::epos::objects as obj;
use crate::rig::{HOMING_TIMEOUT_MS, PROFILE_ACCELERATION_RPM_S, RigError, RigState};

/// SYNC periods the homed positions may take after the last homing-attained statusword.
const HOMED_POSITION_SYNCS: u32 = 5;

impl Core {
    pub(super) async fn home(&mut self) -> Result<(), RigError> {
        self.refuse_if_tripped()?;
        self.jog = None;
        self.set_state(RigState::Homing);
        let active = self.active();
        for &i in &active {
            let a = self.axis(i).clone();
            let home_qc = a.units.to_qc(a.home_position).round() as i32;
            let zero_search = (a.homing_speed_rpm / 10).max(1);
            self.sdo_write(i, obj::HOMING_METHOD, 0, &a.homing_method.to_le_bytes())
                .await?;
            self.sdo_write(i, obj::HOMING_SPEEDS, 1, &a.homing_speed_rpm.to_le_bytes())
                .await?;
            self.sdo_write(i, obj::HOMING_SPEEDS, 2, &zero_search.to_le_bytes())
                .await?;
            self.sdo_write(
                i,
                obj::HOMING_ACCELERATION,
                0,
                &PROFILE_ACCELERATION_RPM_S.to_le_bytes(),
            )
            .await?;
            let writes = a.drive.homing_writes(a.homing_current_ma, home_qc);
            self.sdo_writes(i, &writes).await?;
        }
        let mut set: Vec<(usize, Mode)> = active.iter().map(|&i| (i, Mode::Homing)).collect();
        set.extend(self.holds());
        self.enable(&set).await?;
        let mut seq = [0u64; 6];
        for &i in &active {
            seq[i] = self.axes[i].status_seq;
            self.controlword(i, cw::HOMING_START, Mode::Homing).await?;
            self.axes[i].hold = None;
        }
        let act = active.clone();
        // Done when every axis reports attained (or any an error) in a statusword
        // newer than its start command.
        // A statusword sent in the same millisecond as the start may predate it (the drive's
        // periodic TPDO): only later ones tell whether the homing is done.
        let started = self.now();
        let fresh = move |c: &Core, i: usize| {
            c.axes[i].status_seq > seq[i] && c.axes[i].status_at >= started + STATUS_SETTLE
        };
        let res = self
            .wait_for(
                Duration::from_millis(HOMING_TIMEOUT_MS),
                |c| {
                    let names: Vec<String> = act
                        .iter()
                        .filter(|&&i| {
                            !Statusword(c.axes[i].statusword.unwrap_or(0)).homing_attained()
                        })
                        .map(|&i| c.axis(i).label())
                        .collect();
                    format!("homing of {}", names.join(", "))
                },
                |c| {
                    c.stop_requested()
                        || act.iter().any(|&i| {
                            fresh(c, i)
                                && Statusword(c.axes[i].statusword.unwrap_or(0)).homing_error()
                        })
                        || act.iter().all(|&i| {
                            fresh(c, i)
                                && Statusword(c.axes[i].statusword.unwrap_or(0)).homing_attained()
                        })
                },
            )
            .await;
        let failed = active.iter().copied().find(|&i| {
            fresh(self, i) && Statusword(self.axes[i].statusword.unwrap_or(0)).homing_error()
        });
        let stop = self.stop_requested();
        // End homing on every axis either way (bit 4 low holds position).
        if !self.tripped {
            for &i in &active {
                let _ = self
                    .controlword(i, cw::ENABLE_OPERATION_CMD, Mode::Homing)
                    .await;
            }
        }
        res?;
        if let Some(i) = failed {
            let a = self.axis(i);
            return Err(RigError::Homing {
                axis: a.name.clone(),
                node: a.node.get(),
                reason: format!(
                    "statusword 0x{:04X} reports a homing error (bit 13)",
                    self.axes[i].statusword.unwrap_or(0)
                ),
            });
        }
        if stop {
            return Err(RigError::Stopped {
                reason: "homing stopped by operator".into(),
            });
        }
        // Homed only once every drive has said where it is: the attained statusword comes
        // on change (TPDO1), the homed position at the next SYNC (TPDO2). A position whose
        // SYNC went out before the attained statusword arrived may be the old one.
        let attained_at: [Duration; 6] = std::array::from_fn(|i| self.axes[i].status_at);
        let act = active.clone();
        let newer =
            move |c: &Core, i: usize| c.axes[i].feedback_sync.is_some_and(|t| t > attained_at[i]);
        let period = Duration::from_millis(u64::from(self.cfg.sync_period_ms));
        self.wait_for(
            period * HOMED_POSITION_SYNCS,
            |c| {
                let names: Vec<String> = act
                    .iter()
                    .filter(|&&i| !newer(c, i))
                    .map(|&i| c.axis(i).label())
                    .collect();
                format!(
                    "homed position of {} (no position after the homing-attained statusword)",
                    names.join(", ")
                )
            },
            |c| c.stop_requested() || act.iter().all(|&i| newer(c, i)),
        )
        .await?;
        if self.stop_requested() {
            return Err(RigError::Stopped {
                reason: "homing stopped by operator".into(),
            });
        }
        for &i in &active {
            self.axes[i].hold = Some(self.axis(i).home_position);
        }
        self.homed = true;
        self.log("homed".into());
        Ok(())
    }
}
