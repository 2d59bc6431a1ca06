//! The event loop: one wake-up of the rig task ([`Core::step`]) handles an e-stop, a
//! frame, the timers (SYNC, heartbeat, heartbeat watch, SDO timeouts, stale feedback, jog
//! dead-man, the stop enforcement) or a command, and operations wait through it.
//!
//! Two clocks. The rig's own timers (SYNC, its heartbeat, the stop sequence) run on the
//! rig clock. The watchdogs judge the drives by the frames' stamps: silence counts only up
//! to the horizon, the time up to which every frame has been handled (the stamp of the
//! frame just handled, or the bus time when the queue was found empty). So a stall of the
//! rig task itself (frames waiting, stamped on time) is never taken for a silent drive; it
//! is measured as the task's lateness, warned about, and once longer than the drives' own
//! heartbeat-consumer time it is a fault of the console.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use super::{Class, Core, Stall, Wake, secs};
use crate::can::{CanError, Frame, FrameKind};
use crate::canopen::epos::StreamInput;
use crate::canopen::heartbeat::HeartbeatEvent;
use crate::canopen::sdo::SdoEvent;
use crate::rig::{Cmd, JOG_TIMEOUT_MS, RigError, RigEvent, RigFault};

/// When a watchdog deadline has passed on the rig clock but not yet on the horizon (the
/// simulated drives have not lived that far yet), look again this much later.
const RECHECK: Duration = Duration::from_millis(1);
/// Lateness below this is ordinary scheduling noise, not a stall worth a warning.
const STALL_WARN_MIN: Duration = Duration::from_millis(20);

impl Core {
    pub(super) fn next_deadline(&self) -> Duration {
        let now = self.now();
        // Our own timers, on the rig clock.
        let own = [
            self.sync.as_ref().and_then(|s| s.next_deadline()),
            self.hb_producer.as_ref().and_then(|h| h.next_deadline()),
            self.jog.as_ref().map(|j| j.deadline),
            self.pending_disable,
            self.stop_enforce.map(|(next, _)| next),
        ]
        .into_iter()
        .flatten()
        .min();
        // The watchdogs fall due when the horizon passes them.
        let hb_lost = self
            .watching
            .then(|| self.hb_consumer.next_deadline())
            .flatten()
            // The consumer reports a loss only strictly after the timeout.
            .map(|d| d + Duration::from_millis(1));
        let watch = [hb_lost, self.op_deadline, self.feedback_deadline()]
            .into_iter()
            .flatten()
            .chain(self.axes.iter().filter_map(|a| a.sdo.deadline()))
            .min()
            .map(|d| if d > now { d } else { now + RECHECK });
        [own, watch]
            .into_iter()
            .flatten()
            .min()
            .unwrap_or(now + Duration::from_secs(1))
            .max(now)
    }

    /// A frame's stamp on the rig clock.
    fn rig_time(&self, at: tokio::time::Instant) -> Duration {
        at.saturating_duration_since(self.clock)
    }

    /// Lateness at which a stall is warned about: a few SYNC periods.
    fn stall_warn_after(&self) -> Duration {
        (4 * Duration::from_millis(u64::from(self.cfg.sync_period_ms))).max(STALL_WARN_MIN)
    }

    /// Notes how late the task handled this wake-up. A stall is warned about once it is
    /// over; one longer than the drives' heartbeat-consumer time is the console's fault.
    fn note_lateness(&mut self, now: Duration, lateness: Duration) -> Option<RigFault> {
        let limit = Duration::from_millis(u64::from(self.cfg.heartbeat_timeout_ms));
        // The keeper's count as of the wake-up before this one: what it sent during a
        // stall is counted by the time the stall is seen.
        let beat_seen = std::mem::replace(&mut self.beat_seen, self.beat.covered());
        if lateness >= self.stall_warn_after() {
            let covered_before = beat_seen;
            let s = self.stall.get_or_insert(Stall {
                seen_at: now,
                worst: Duration::ZERO,
                covered_before,
            });
            s.worst = s.worst.max(lateness);
            if lateness > limit && self.watching && !self.tripped {
                return Some(RigFault {
                    node: 0,
                    axis: "console".into(),
                    reason: format!(
                        "console stall: the rig task ran {} ms late, longer than the drives' \
                         heartbeat consumer time ({} ms): they will have stopped on their own",
                        lateness.as_millis(),
                        limit.as_millis()
                    ),
                    code: None,
                    error_register: None,
                });
            }
        } else if let Some(s) = self.stall.take() {
            let covered = self.beat.covered().saturating_sub(s.covered_before);
            let kept = if covered > 0 {
                format!("; the heartbeat keeper sent {covered} of the console's heartbeats")
            } else {
                String::new()
            };
            let msg = format!(
                "console stall: the rig task ran up to {} ms late (at {:.3} s); the frames \
                 waited stamped on time, so no drive is blamed{kept}",
                s.worst.as_millis(),
                secs(s.seen_at)
            );
            tracing::warn!(target: "pkmctl::rig", "{msg}");
            self.emit(RigEvent::Log(msg));
        }
        None
    }

    /// The earliest time at which a drive's feedback is overdue (see `check_feedback`).
    pub(super) fn feedback_deadline(&self) -> Option<Duration> {
        let start = self.motion.as_ref().and_then(|m| m.start)?;
        if self.tripped {
            return None;
        }
        let k = usize::from(self.cfg.feedback_timeout_syncs.max(1));
        let period = Duration::from_millis(u64::from(self.cfg.sync_period_ms));
        (0..6)
            .filter_map(|i| {
                let since = self.feedback_at[i].max(start);
                self.sync_sent
                    .iter()
                    .filter(|&&t| t > since)
                    .nth(k - 1)
                    .map(|&t| t + period)
            })
            .min()
    }

    /// During motion, a drive whose feedback TPDO has answered none of the last k SYNCs
    /// (each answer due within a SYNC period, judged on the horizon) stops the rig: its
    /// positions are stale long before its heartbeat would be missed. Only SYNCs that went
    /// out count, so the console's own stall is not taken for stale feedback.
    fn check_feedback(&mut self) {
        let Some(start) = self.motion.as_ref().and_then(|m| m.start) else {
            return;
        };
        if self.tripped {
            return;
        }
        let k = usize::from(self.cfg.feedback_timeout_syncs.max(1));
        let period = Duration::from_millis(u64::from(self.cfg.sync_period_ms));
        for i in 0..6 {
            let since = self.feedback_at[i].max(start);
            let missed = self
                .sync_sent
                .iter()
                .filter(|&&t| t > since && t + period <= self.horizon)
                .count();
            if missed >= k {
                let f = self.axis_fault(
                    i,
                    format!(
                        "stale feedback: no TPDO2 for {missed} SYNCs ({} ms, limit {k} SYNCs)",
                        self.horizon.saturating_sub(since).as_millis()
                    ),
                    None,
                );
                self.raise(f);
                return;
            }
        }
    }

    /// Waits for one thing to happen and handles it. Returns a command only when no
    /// operation is running; during one, commands are answered here (stop is noted,
    /// the rest refused as busy). A fault trips the rig and comes back as `Err`.
    pub(super) async fn step(&mut self) -> Result<Option<Cmd>, RigError> {
        if let Some(f) = self.pending_trip.take() {
            return Err(self.trip(f, false).await);
        }
        let due = self.next_deadline();
        let deadline = self.clock + due;
        let wake = {
            let transport = &self.transport;
            let clock = self.clock;
            // The bus time just before each look at the queue: when the queue is found
            // empty, every frame stamped before it has been handled.
            // (ns since the rig clock's start; an atomic keeps the future Send.)
            let at_ns =
                |t: tokio::time::Instant| t.saturating_duration_since(clock).as_nanos() as u64;
            let observed = AtomicU64::new(at_ns(transport.bus_time()));
            let mut recv = transport.recv();
            let recv = std::future::poll_fn(|cx| {
                observed.store(at_ns(transport.bus_time()), Ordering::Relaxed);
                recv.as_mut().poll(cx)
            });
            let sleep = tokio::time::sleep_until(deadline);
            tokio::select! {
                biased;
                r = self.estop_rx.recv(), if !self.estop_closed => Wake::Estop(r),
                r = recv, if !self.transport_dead => {
                    Wake::Frame(r, Duration::from_nanos(observed.load(Ordering::Relaxed)))
                }
                _ = sleep => Wake::Timer(Duration::from_nanos(observed.load(Ordering::Relaxed))),
                c = self.cmd_rx.recv(), if !self.cmd_closed => Wake::Cmd(c),
            }
        };
        let now = self.now();
        // A frame is late by how far the bus had got past its stamp when the task took it
        // (on a real bus the bus time is now; a simulated rig that lags holds it back, so
        // its own lag is not taken for the console's).
        let lateness = match &wake {
            Wake::Frame(Ok(r), seen) => seen.saturating_sub(self.rig_time(r.at)),
            Wake::Timer(_) => now.saturating_sub(due),
            _ => Duration::ZERO,
        };
        if let Some(f) = self.note_lateness(now, lateness) {
            return Err(self.trip(f, true).await);
        }
        let mut out = None;
        match wake {
            Wake::Estop(Some(reason)) => {
                let f = RigFault {
                    node: 0,
                    axis: "console".into(),
                    reason: format!("e-stop: {reason}"),
                    code: None,
                    error_register: None,
                };
                self.estop_from_handle = true;
                return Err(self.trip(f, true).await);
            }
            Wake::Estop(None) => self.estop_closed = true,
            Wake::Frame(Ok(r), _) => {
                let at = self.rig_time(r.at);
                self.horizon = self.horizon.max(at);
                self.on_frame(r.frame, at).await;
            }
            Wake::Frame(Err(e), _) => {
                if e.is_disconnected() {
                    self.transport_dead = true;
                }
                let f = self.bus_fault(format!("receive failed: {e}"));
                self.raise(f);
            }
            Wake::Timer(observed) => {
                // A dead transport brings nothing more: silence is judged up to now.
                let seen = if self.transport_dead { now } else { observed };
                self.horizon = self.horizon.max(seen);
            }
            // The test seam: the task stalls, frames and timers wait.
            Wake::Cmd(Some(Cmd::Stall(d))) => tokio::time::sleep(d).await,
            Wake::Cmd(Some(Cmd::StallAfterSync(d))) => self.stall_after_sync = Some(d),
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
            Cmd::Stall(_) | Cmd::StallAfterSync(_) => {}
        }
    }

    pub(super) fn stop_requested(&self) -> bool {
        !self.stop_req.is_empty() || self.disconnect_req.is_some()
    }

    pub(super) async fn on_timers(&mut self) {
        let now = self.now();
        let horizon = self.horizon;
        if let Some(f) = self.sync.as_mut().and_then(|s| s.poll(now)) {
            if self.sample_pending {
                self.emit_sample();
            }
            if self.send(f, Class::Service).await.is_ok() {
                let keep = 2 * usize::from(self.cfg.feedback_timeout_syncs) + 2;
                if self.sync_sent.len() >= keep {
                    self.sync_sent.pop_front();
                }
                self.sync_sent.push_back(now);
            }
            self.last_sync = now;
            self.tpdo2_seen = [false; 6];
            self.sample_pending = true;
            self.stream_input(None, StreamInput::Sync).await;
            if let Some(d) = self.stall_after_sync.take() {
                tokio::time::sleep(d).await;
            }
        }
        // Alive: the keeper may cover for this task up to the drives' consumer time.
        let lease = Duration::from_millis(u64::from(self.cfg.heartbeat_timeout_ms.max(1)));
        self.beat.renew(tokio::time::Instant::now(), lease);
        if let Some(h) = self.hb_producer.as_mut()
            && let Some(f) = h.poll(now)
        {
            let period = h.period();
            if self.send(f, Class::Service).await.is_ok() {
                self.beat.sent(f, period, tokio::time::Instant::now());
            }
        }
        if self.watching {
            for ev in self.hb_consumer.poll(horizon) {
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
        self.check_feedback();
        for i in 0..6 {
            if let Some(SdoEvent::Aborted(a)) = self.axes[i].sdo.poll(horizon) {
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

    /// One received frame, stamped `at` (rig clock).
    pub(super) async fn on_frame(&mut self, f: Frame, at: Duration) {
        self.emit(RigEvent::Frame {
            tx: false,
            frame: f,
            at_s: secs(at),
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
            0x180 => self.on_tpdo1(i, &f, at).await,
            0x280 => self.on_tpdo2(i, &f, at),
            0x580 => self.on_sdo(i, &f, at).await,
            0x700 => self.on_heartbeat(i, &f, at),
            _ => {}
        }
    }

    /// Steps until `cond` holds; `Timeout` naming `what` once the horizon is `timeout`
    /// past the start (the drives had that long, whatever the task's own delays).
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
            if self.horizon >= until {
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
