//! The event loop: one wake-up of the rig task ([`Core::step`]) handles an e-stop, a
//! frame, the timers (SYNC, heartbeat, heartbeat watch, SDO timeouts, jog dead-man, the
//! stop enforcement) or a command, and operations wait through it.

use std::time::Duration;

use super::{Class, Core, Wake, secs};
use crate::can::{CanError, Frame, FrameKind};
use crate::canopen::epos::StreamInput;
use crate::canopen::heartbeat::HeartbeatEvent;
use crate::canopen::sdo::SdoEvent;
use crate::rig::{Cmd, JOG_TIMEOUT_MS, RigError, RigEvent, RigFault};

impl Core {
    pub(super) fn next_deadline(&self) -> Duration {
        let now = self.now();
        let hb_lost = self
            .watching
            .then(|| self.hb_consumer.next_deadline())
            .flatten()
            // The consumer reports a loss only strictly after the timeout.
            .map(|d| d + Duration::from_millis(1));
        [
            self.sync.as_ref().and_then(|s| s.next_deadline()),
            self.hb_producer.as_ref().and_then(|h| h.next_deadline()),
            hb_lost,
            self.jog.as_ref().map(|j| j.deadline),
            self.pending_disable,
            self.stop_enforce.map(|(next, _)| next),
            self.op_deadline,
        ]
        .into_iter()
        .flatten()
        .chain(self.axes.iter().filter_map(|a| a.sdo.deadline()))
        .min()
        .unwrap_or(now + Duration::from_secs(1))
        .max(now)
    }

    /// Waits for one thing to happen and handles it. Returns a command only when no
    /// operation is running; during one, commands are answered here (stop is noted,
    /// the rest refused as busy). A fault trips the rig and comes back as `Err`.
    pub(super) async fn step(&mut self) -> Result<Option<Cmd>, RigError> {
        if let Some(f) = self.pending_trip.take() {
            return Err(self.trip(f, false).await);
        }
        let deadline = self.clock + self.next_deadline();
        let wake = {
            let sleep = tokio::time::sleep_until(deadline);
            tokio::select! {
                biased;
                r = self.estop_rx.recv(), if !self.estop_closed => Wake::Estop(r),
                r = self.transport.recv(), if !self.transport_dead => Wake::Frame(r),
                _ = sleep => Wake::Timer,
                c = self.cmd_rx.recv(), if !self.cmd_closed => Wake::Cmd(c),
            }
        };
        let mut out = None;
        match wake {
            Wake::Estop(Some(reason)) => {
                let f = RigFault {
                    node: 0,
                    axis: "console".into(),
                    reason: format!("e-stop: {reason}"),
                    code: None,
                };
                return Err(self.trip(f, true).await);
            }
            Wake::Estop(None) => self.estop_closed = true,
            Wake::Frame(Ok(f)) => self.on_frame(f).await,
            Wake::Frame(Err(e)) => {
                if e.is_disconnected() {
                    self.transport_dead = true;
                }
                let f = self.bus_fault(format!("receive failed: {e}"));
                self.raise(f);
            }
            Wake::Timer => {}
            Wake::Cmd(Some(c)) if self.busy => self.on_busy_cmd(c),
            Wake::Cmd(Some(c)) => out = Some(c),
            Wake::Cmd(None) => self.cmd_closed = true,
        }
        // Timers run on every step so a busy bus cannot starve them.
        self.on_timers().await;
        if let Some(f) = self.pending_trip.take() {
            return Err(self.trip(f, false).await);
        }
        Ok(out)
    }

    pub(super) fn on_busy_cmd(&mut self, c: Cmd) {
        let busy = || RigError::Refused(format!("busy ({}): wait, stop or e-stop", self.state));
        match c {
            Cmd::Stop(r) => self.stop_req.push(r),
            Cmd::Disconnect(r) => self.disconnect_req = Some(r),
            Cmd::Home(r) | Cmd::JogStop(r) | Cmd::FaultReset(r) => {
                let _ = r.send(Err(busy()));
            }
            Cmd::Jog { reply, .. } | Cmd::MoveTo { reply, .. } => {
                let _ = reply.send(Err(busy()));
            }
            Cmd::Execute { reply, .. } => {
                let _ = reply.send(Err(busy()));
            }
        }
    }

    pub(super) fn stop_requested(&self) -> bool {
        !self.stop_req.is_empty() || self.disconnect_req.is_some()
    }

    pub(super) async fn on_timers(&mut self) {
        let now = self.now();
        if let Some(f) = self.sync.as_mut().and_then(|s| s.poll(now)) {
            if self.sample_pending {
                self.emit_sample();
            }
            let _ = self.send(f, Class::Service).await;
            self.last_sync = now;
            self.tpdo2_seen = [false; 6];
            self.sample_pending = true;
            self.stream_input(None, StreamInput::Sync).await;
        }
        if let Some(f) = self.hb_producer.as_mut().and_then(|h| h.poll(now)) {
            let _ = self.send(f, Class::Service).await;
        }
        if self.watching {
            for ev in self.hb_consumer.poll(now) {
                if let HeartbeatEvent::Lost { node, after } = ev
                    && let Some(i) = self.axis_of_node(node.get())
                {
                    let f = self.axis_fault(
                        i,
                        format!("heartbeat lost (none for {} ms)", after.as_millis()),
                        None,
                    );
                    self.raise(f);
                }
            }
        }
        for i in 0..6 {
            if let Some(SdoEvent::Aborted(a)) = self.axes[i].sdo.poll(now) {
                if let Some(f) = a.send
                    && !self.tripped
                {
                    let _ = self.send(f, Class::Normal).await;
                }
                self.axes[i].sdo_result = Some(Err(a));
            }
        }
        if let Some(j) = &self.jog
            && now >= j.deadline
        {
            let axis = j.axis;
            let reason = format!(
                "{}: jog dead-man, no jog command for {JOG_TIMEOUT_MS} ms",
                self.axis(axis).label()
            );
            let _ = self.jog_halt(axis, reason).await;
        }
        if let Some(d) = self.pending_disable
            && now >= d
        {
            self.disable_all().await;
        }
        if let Some((next, until)) = self.stop_enforce
            && now >= next
        {
            self.enforce_stop(now, until).await;
        }
    }

    pub(super) async fn on_frame(&mut self, f: Frame) {
        let now = self.now();
        self.emit(RigEvent::Frame {
            tx: false,
            frame: f,
            at_s: secs(now),
        });
        match f.kind() {
            FrameKind::Error(CanError::BusOff) => {
                let fault = self.bus_fault("bus-off reported by the CAN controller".into());
                self.raise(fault);
                return;
            }
            // Error passive: this controller has counted so many errors that its frames may
            // no longer get through; a trajectory cannot be trusted to arrive, so stop.
            FrameKind::Error(CanError::ErrorPassive) if self.watching => {
                let fault = self.bus_fault(
                    "error passive reported by the CAN controller (too many bus errors)".into(),
                );
                self.raise(fault);
                return;
            }
            FrameKind::Error(e) => {
                self.log(format!("bus {}: {e}", self.uri));
                return;
            }
            FrameKind::Remote => return,
            FrameKind::Data => {}
        }
        let id = f.id();
        let node = (id & 0x7F) as u8;
        let Some(i) = self.axis_of_node(node) else {
            return;
        };
        match id & !0x7F {
            0x080 => self.on_emcy(i, &f),
            0x180 => self.on_tpdo1(i, &f).await,
            0x280 => self.on_tpdo2(i, &f),
            0x580 => self.on_sdo(i, &f, now).await,
            0x700 => self.on_heartbeat(i, &f, now),
            _ => {}
        }
    }

    /// Steps until `cond` holds; `Timeout` naming `what` after `timeout`.
    pub(super) async fn wait_for(
        &mut self,
        timeout: Duration,
        what: impl Fn(&Core) -> String,
        cond: impl Fn(&Core) -> bool,
    ) -> Result<(), RigError> {
        let until = self.now() + timeout;
        loop {
            if cond(self) {
                return Ok(());
            }
            if self.now() >= until {
                return Err(RigError::Timeout {
                    what: what(self),
                    timeout_ms: timeout.as_millis() as u64,
                });
            }
            self.op_deadline = Some(until);
            let r = self.step().await;
            self.op_deadline = None;
            r?;
        }
    }
}
