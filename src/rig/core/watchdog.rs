//! The watchdogs' reaction: a fault quick-stops every axis at once and disables after the
//! ramp, repeating the stop until every power stage is off; EMCY and heartbeat faults.

use std::time::Duration;

use super::{Class, Core, DISABLE_MARGIN, STOP_ENFORCE_FOR, STOP_RESEND};
use crate::can::Frame;
use crate::canopen::cia402::{State, controlword as cw};
use crate::canopen::emcy::Emergency;
use crate::canopen::heartbeat::HeartbeatEvent;
use crate::canopen::nmt::NmtState;
use crate::canopen::sdo::AbortCode;
use crate::rig::{QUICK_STOP_DECELERATION_RPM_S, RigError, RigEvent, RigFault, RigState};

/// How long the rig task waits for the stop thread to finish writing a claimed e-stop
/// before it writes the quick stops itself (the thread needs microseconds).
const STOP_THREAD_GRACE: Duration = Duration::from_millis(5);

impl Core {
    /// Queues a fault for the next step (used where a trip cannot run inline).
    pub(super) fn raise(&mut self, f: RigFault) {
        if self.pending_trip.is_none() {
            self.pending_trip = Some(f);
        }
    }

    /// Quick stop on every axis back to back, disable after the ramp, record the fault.
    pub(super) async fn trip(&mut self, fault: RigFault, estop: bool) -> RigError {
        let first = !self.tripped;
        self.tripped = true;
        self.jog = None;
        self.motion = None;
        for a in &mut self.axes {
            let _ = a.sdo.abort(AbortCode::GENERAL);
            a.sdo_result = None;
            a.hold = None;
        }
        // An e-stop from the handle is claimed once: by the stop thread (which has then
        // written the quick stops, or is writing them: wait the moment it takes), or here.
        let mut claim = None;
        let mut thread_sent = false;
        if std::mem::take(&mut self.estop_from_handle) {
            claim = self.stop_frames.claim();
            thread_sent = claim.is_none() && self.stop_frames.wait_sent(STOP_THREAD_GRACE);
        }
        if first || estop {
            for i in 0..6 {
                if thread_sent {
                    // (A frame the thread could not write is repeated by the enforcement.)
                    self.axes[i].last_cw = cw::QUICK_STOP_CMD;
                    continue;
                }
                let mode = self.axes[i].mode;
                let f = self.layouts[i].controlword_frame(cw::QUICK_STOP_CMD, mode);
                if self.send(f, Class::Safety).await.is_ok() {
                    self.axes[i].last_cw = cw::QUICK_STOP_CMD;
                }
            }
            if let Some(n) = claim {
                self.stop_frames.sent(n);
            }
            // The slowest axis needs |v| / deceleration to stop.
            let max_rpm = (0..6)
                .map(|i| self.axis(i).units.to_rpm(self.axes[i].velocity).abs())
                .fold(0.0, f64::max);
            let ramp = Duration::from_secs_f64(max_rpm / f64::from(QUICK_STOP_DECELERATION_RPM_S));
            self.pending_disable = Some(self.now() + ramp + DISABLE_MARGIN);
            let now = self.now();
            self.stop_enforce = Some((now + STOP_RESEND, now + STOP_ENFORCE_FOR));
        }
        if !self.faults.iter().any(|f| f.reason == fault.reason) {
            self.faults.push(fault.clone());
            self.emit(RigEvent::Fault(fault.clone()));
        }
        if first || estop {
            self.emit(RigEvent::Stopped {
                reason: fault.reason.clone(),
            });
        }
        let state = if estop || self.state == RigState::EStopped {
            RigState::EStopped
        } else {
            RigState::Faulted
        };
        self.set_state(state);
        tracing::warn!(target: "pkmctl::rig", "stopped every axis: {}", fault.reason);
        RigError::Faulted(fault)
    }

    pub(super) async fn disable_all(&mut self) {
        self.pending_disable = None;
        for i in 0..6 {
            let mode = self.axes[i].mode;
            let f = self.layouts[i].controlword_frame(cw::DISABLE_VOLTAGE, mode);
            if self.send(f, Class::Safety).await.is_ok() {
                self.axes[i].last_cw = cw::DISABLE_VOLTAGE;
            }
        }
    }

    /// Sends the quick stop (during the ramp) or the disable (after it) again to every drive
    /// whose last statusword still shows its power stage on.
    pub(super) async fn enforce_stop(&mut self, now: Duration, until: Duration) {
        let ramping = self.pending_disable.is_some();
        let mut all_off = true;
        for i in 0..6 {
            let state = self.axes[i]
                .statusword
                .and_then(|sw| State::from_statusword(sw).ok());
            // Unknown counts as on; a fault reaction is the drive's own stop.
            let on = match state {
                Some(State::OperationEnabled) | None => true,
                Some(State::QuickStopActive | State::SwitchedOn) => !ramping,
                Some(_) => false,
            };
            if !on {
                continue;
            }
            all_off = false;
            let word = if ramping {
                cw::QUICK_STOP_CMD
            } else {
                cw::DISABLE_VOLTAGE
            };
            let mode = self.axes[i].mode;
            let f = self.layouts[i].controlword_frame(word, mode);
            if self.send(f, Class::Safety).await.is_ok() {
                self.axes[i].last_cw = word;
            }
        }
        self.stop_enforce = (!all_off && now < until).then_some((now + STOP_RESEND, until));
    }

    pub(super) fn on_emcy(&mut self, i: usize, f: &Frame) {
        let Ok(e) = Emergency::parse(f) else {
            self.log(format!("{}: malformed EMCY {f}", self.axis(i).label()));
            return;
        };
        if e.is_reset() {
            self.log(format!("{}: EMCY error reset", self.axis(i).label()));
            return;
        }
        let mut fault = self.axis_fault(
            i,
            format!(
                "EMCY 0x{:04X} {}",
                e.code,
                self.axis(i).drive.error_name(e.code)
            ),
            Some(e.code),
        );
        fault.error_register = Some(e.register);
        self.raise(fault);
    }

    pub(super) fn on_heartbeat(&mut self, i: usize, f: &Frame, now: Duration) {
        if f.payload() == [0x00] {
            if self.watching {
                self.axes[i].rebooted = true;
            }
            self.axes[i].booted = true;
        }
        if !self.watching {
            return;
        }
        match self.hb_consumer.on_frame(f, now) {
            Some(HeartbeatEvent::Rebooted { .. }) => {
                let fault = self.axis_fault(
                    i,
                    "rebooted (boot-up): its configuration is lost".into(),
                    None,
                );
                self.raise(fault);
            }
            Some(HeartbeatEvent::StateChanged { from, to, .. }) if to != NmtState::Operational => {
                let fault = self.axis_fault(i, format!("NMT state {from} -> {to}"), None);
                self.raise(fault);
            }
            Some(ev) => self.log(ev.to_string()),
            None => {}
        }
    }
}
