//! Fault reset, and the shutdown at disconnect.

use super::{Class, Core, ENABLE_TIMEOUT, drive_state};
use crate::canopen::cia402::{State, controlword as cw};
use crate::canopen::nmt::{NmtCommand, NmtTarget, nmt_frame};
use crate::rig::{RigError, RigState};

impl Core {
    pub(super) async fn shutdown(&mut self) {
        self.jog = None;
        self.motion = None;
        self.disable_all().await;
        let _ = self
            .send(
                nmt_frame(NmtCommand::EnterPreOperational, NmtTarget::All),
                Class::Safety,
            )
            .await;
        self.sync = None;
        self.hb_producer = None;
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
