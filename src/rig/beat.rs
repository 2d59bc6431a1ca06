//! The heartbeat keeper: a thread of its own that sends the console's heartbeat when the
//! rig task is late with it, so a console starved for a moment by a busy machine does not
//! set off every drive's heartbeat consumer (0x1016, EMCY 0x8130) over a stall the rig task
//! itself survives.
//!
//! It covers for a live rig task only. The rig task renews a lease at every wake-up; the
//! keeper beats only inside it. The lease is the drives' consumer time, the same limit past
//! which the rig task calls its own stall a fault of the console; so a rig task that hangs
//! for good stops being covered, and the drives stop on their own one consumer time later,
//! as CiA 301 means them to.
//!
//! Only the heartbeat moves here, not the SYNC: the SYNC paces the records and targets the
//! rig task streams, so a SYNC sent without them would only hide a stalled streamer.
//!
//! Time is the transport's ([`DirectSend::now`]): on a real bus the monotonic clock, on the
//! simulated bus the runtime's (paused in tests, where the rig task is never late on it and
//! the keeper never fires).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Weak};
use std::time::Duration;

use tokio::time::Instant;

use super::stop::{pack_frame, unpack_frame};
use crate::can::{DirectSend, Frame};

/// SCHED_FIFO priority of the keeper: below the stop thread, above every normal thread.
const BEAT_PRIORITY: i32 = 39;

/// What the rig task and the keeper share. All times in ns since `epoch`, on the
/// transport's clock; a packed frame of 0 means "no heartbeat now" (before the NMT
/// start-up, after a disconnect).
#[derive(Debug)]
pub struct Beat {
    epoch: Instant,
    period_ns: AtomicU64,
    frame: AtomicU64,
    last_ns: AtomicU64,
    lease_ns: AtomicU64,
    covered: AtomicU64,
}

impl Beat {
    pub fn new(epoch: Instant) -> Beat {
        Beat {
            epoch,
            period_ns: AtomicU64::new(0),
            frame: AtomicU64::new(0),
            last_ns: AtomicU64::new(0),
            lease_ns: AtomicU64::new(0),
            covered: AtomicU64::new(0),
        }
    }

    fn ns(&self, t: Instant) -> u64 {
        t.saturating_duration_since(self.epoch).as_nanos() as u64
    }

    /// The rig task sent `frame` (the heartbeat of period `period`) at `at`.
    pub fn sent(&self, frame: Frame, period: Duration, at: Instant) {
        self.period_ns
            .store(period.as_nanos() as u64, Ordering::Release);
        self.frame.store(pack_frame(frame), Ordering::Release);
        self.last_ns.fetch_max(self.ns(at), Ordering::AcqRel);
    }

    /// The rig task is alive at `now`: cover for it until `now + lease`.
    pub fn renew(&self, now: Instant, lease: Duration) {
        self.lease_ns.store(self.ns(now + lease), Ordering::Release);
    }

    /// No more heartbeats (the rig disconnects, or its heartbeat stops).
    pub fn stop(&self) {
        self.frame.store(0, Ordering::Release);
        self.lease_ns.store(0, Ordering::Release);
    }

    /// Heartbeats the keeper has sent for a late rig task so far.
    pub fn covered(&self) -> u64 {
        self.covered.load(Ordering::Acquire)
    }

    /// The frame to send at `now`, if the rig task is alive but late with its heartbeat:
    /// more than one and a half periods since the last.
    fn due(&self, now: Instant) -> Option<Frame> {
        let frame = unpack_frame(self.frame.load(Ordering::Acquire))?;
        let period = self.period_ns.load(Ordering::Acquire);
        let now_ns = self.ns(now);
        if period == 0 || now_ns >= self.lease_ns.load(Ordering::Acquire) {
            return None;
        }
        let last = self.last_ns.load(Ordering::Acquire);
        if now_ns < last.saturating_add(period + period / 2) {
            return None;
        }
        // The rig task may send at the same moment: one of the two claims the slot.
        self.last_ns
            .compare_exchange(last, now_ns, Ordering::AcqRel, Ordering::Acquire)
            .ok()?;
        Some(frame)
    }

    /// Starts the keeper. It looks every fifth of the period (at most every 10 ms) and
    /// ends when the rig task drops its `Beat`.
    pub fn spawn_keeper(
        beat: &Arc<Beat>,
        poll: Duration,
        direct: Arc<dyn DirectSend>,
    ) -> std::io::Result<()> {
        let weak: Weak<Beat> = Arc::downgrade(beat);
        std::thread::Builder::new()
            .name("pkmctl-heartbeat".into())
            .spawn(move || {
                if let Err(e) = super::stop::set_fifo_priority(BEAT_PRIORITY) {
                    tracing::debug!(target: "pkmctl::rig", "heartbeat keeper at normal priority ({e})");
                }
                loop {
                    std::thread::sleep(poll);
                    let Some(beat) = weak.upgrade() else { return };
                    if let Some(f) = beat.due(direct.now())
                        && direct.send_direct(f).is_ok()
                    {
                        beat.covered.fetch_add(1, Ordering::AcqRel);
                    }
                }
            })?;
        Ok(())
    }
}

/// How often the keeper looks for a heartbeat of period `period` that is late.
pub fn keeper_poll(period: Duration) -> Duration {
    (period / 5).clamp(Duration::from_millis(1), Duration::from_millis(10))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(ms: u64) -> Instant {
        EPOCH.with(|e| *e + Duration::from_millis(ms))
    }

    thread_local! {
        static EPOCH: Instant = Instant::now();
    }

    fn hb() -> Frame {
        Frame::data(0x77F, &[0x05])
    }

    #[test]
    fn nothing_is_due_before_the_first_heartbeat_or_after_stop() {
        let b = Beat::new(at(0));
        b.renew(at(0), Duration::from_millis(150));
        assert_eq!(b.due(at(100)), None);
        b.sent(hb(), Duration::from_millis(50), at(0));
        assert_eq!(b.due(at(100)), Some(hb()));
        b.stop();
        assert_eq!(b.due(at(200)), None);
    }

    #[test]
    fn the_keeper_covers_a_late_rig_task_inside_its_lease_only() {
        let b = Beat::new(at(0));
        b.sent(hb(), Duration::from_millis(50), at(0));
        b.renew(at(0), Duration::from_millis(150));
        // On time (within 1.5 periods): the rig task's own.
        assert_eq!(b.due(at(60)), None);
        // Late: the keeper's, once; then not again until 1.5 periods later.
        assert_eq!(b.due(at(80)), Some(hb()));
        assert_eq!(b.due(at(90)), None);
        assert_eq!(b.due(at(140)), None);
        // The lease ran out at 150: a rig task that hangs is no longer covered.
        assert_eq!(b.due(at(155)), None);
        // It wakes, renews and beats: covered again when late.
        b.renew(at(160), Duration::from_millis(150));
        b.sent(hb(), Duration::from_millis(50), at(160));
        assert_eq!(b.due(at(200)), None);
        assert_eq!(b.due(at(240)), Some(hb()));
    }

    #[test]
    fn the_keeper_thread_sends_for_a_silent_rig_task_and_stops_with_its_lease() {
        struct Sink(std::sync::Mutex<Vec<std::time::Instant>>);
        impl DirectSend for Sink {
            fn send_direct(&self, _: Frame) -> Result<(), crate::can::TransportError> {
                self.0.lock().unwrap().push(std::time::Instant::now());
                Ok(())
            }
        }
        let sink = Arc::new(Sink(std::sync::Mutex::new(Vec::new())));
        let now = Instant::now();
        let b = Arc::new(Beat::new(now));
        b.sent(hb(), Duration::from_millis(4), now);
        b.renew(now, Duration::from_millis(40));
        Beat::spawn_keeper(&b, Duration::from_millis(1), sink.clone()).unwrap();
        // The keeper beats for the silent rig task (every 6 ms after the last)...
        let t0 = std::time::Instant::now();
        while b.covered() == 0 {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "the keeper never beat"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        // ... and not once its lease (40 ms) is over: the count stands still.
        while t0.elapsed() < Duration::from_millis(100) {
            std::thread::sleep(Duration::from_millis(5));
        }
        let after_lease = b.covered();
        std::thread::sleep(Duration::from_millis(50));
        assert_eq!(b.covered(), after_lease);
        assert_eq!(sink.0.lock().unwrap().len() as u64, after_lease);
    }
}
