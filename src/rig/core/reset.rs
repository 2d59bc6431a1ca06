//! Fault reset, and the shutdown at disconnect.

use std::time::Duration;

use super::{Class, Core, ENABLE_TIMEOUT, drive_state};
use crate::canopen::cia402::{State, controlword as cw};
use crate::canopen::epos::objects as obj;
use crate::canopen::nmt::{NmtCommand, NmtTarget, nmt_frame};
use crate::rig::{RigError, RigState};

/// How long the goodbye waits for the drives to report their power stages off.
const GOODBYE_TIMEOUT: Duration = Duration::from_millis(500);

impl Core {
    /// The goodbye: every drive disabled, then its heartbeat consumer disarmed (0x1016 sub1
    /// = 0), and only then the console's own heartbeat stops. A drive left watching a
    /// master that went away faults (EMCY 0x8130) and meets the next connect in fault.
    pub(super) async fn shutdown(&mut self) {
        self.busy = true;
        self.jog = None;
        self.motion = None;
        self.disable_all().await;
        let off = |c: &Core| {
            c.axes.iter().all(|a| {
                !matches!(
                    drive_state(a.statusword),
                    Some(State::OperationEnabled | State::QuickStopActive) | None
                )
            })
        };
        if self.watching
            && let Err(e) = self
                .wait_for(GOODBYE_TIMEOUT, |_| "disable at disconnect".into(), off)
                .await
        {
            self.log(format!("disconnect: {e}"));
        }
        if self.watching {
            for i in 0..6 {
                let node = self.axis(i).node;
                if self.hb_consumer.is_lost(node) || self.axes[i].rebooted {
                    // Nothing answers, or nothing is armed any more.
                    continue;
                }
                let r = self
                    .sdo_as(
                        i,
                        obj::CONSUMER_HEARTBEAT_TIME,
                        1,
                        Some(&0u32.to_le_bytes()),
                        Class::Safety,
                    )
                    .await;
                if let Err(e) = r {
                    self.log(format!(
                        "{}: heartbeat consumer not disarmed at disconnect ({e}): it faults once the console's heartbeat stops",
                        self.axis(i).label()
                    ));
                }
            }
        }
        self.watching = false;
        let _ = self
            .send(
                nmt_frame(NmtCommand::EnterPreOperational, NmtTarget::All),
                Class::Safety,
            )
            .await;
        self.sync = None;
        self.hb_producer = None;
        self.beat.stop();
        self.set_state(RigState::Disconnected);
    }

    pub(super) async fn fault_reset(&mut self) -> Result<(), RigError> {
        if self.transport_dead {
            return Err(RigError::Refused(format!(
                "transport {} is disconnected: connect again",
                self.uri
            )));
        }
        if let Some(i) = (0..6).find(|&i| self.axes[i].rebooted) {
            return Err(RigError::Refused(format!(
                "{} rebooted and lost its configuration: disconnect and connect again",
                self.axis(i).label()
            )));
        }
        if let Some(i) = (0..6).find(|&i| self.hb_consumer.is_lost(self.axis(i).node)) {
            return Err(RigError::Refused(format!(
                "{}: heartbeat still lost",
                self.axis(i).label()
            )));
        }
        self.tripped = false;
        self.pending_trip = None;
        self.pending_disable = None;
        self.stop_enforce = None;
        for i in 0..6 {
            let mode = self.axes[i].mode;
            self.controlword(i, cw::DISABLE_VOLTAGE, mode).await?;
        }
        for i in 0..6 {
            let mode = self.axes[i].mode;
            self.controlword(i, cw::FAULT_RESET_CMD, mode).await?;
        }
        let r = self
            .wait_for(
                ENABLE_TIMEOUT,
                |c| {
                    let names: Vec<String> = (0..6)
                        .filter(|&i| {
                            matches!(
                                drive_state(c.axes[i].statusword),
                                Some(State::Fault | State::FaultReactionActive)
                            )
                        })
                        .map(|i| c.axis(i).label())
                        .collect();
                    format!("fault reset of {}", names.join(", "))
                },
                |c| {
                    c.axes.iter().all(|a| {
                        !matches!(
                            drive_state(a.statusword),
                            Some(State::Fault | State::FaultReactionActive)
                        )
                    })
                },
            )
            .await;
        for i in 0..6 {
            let mode = self.axes[i].mode;
            let _ = self.controlword(i, cw::DISABLE_VOLTAGE, mode).await;
        }
        r?;
        self.faults.clear();
        let s = self.idle_state();
        self.set_state(s);
        self.log("fault reset".into());
        Ok(())
    }
}
