//! When the recorder closes a chunk: an injectable monotonic clock and the pure flush policy
//! the recorder thread follows with it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// A monotonic clock, injectable so that periodic flushing is testable without sleeping.
pub trait MonotonicClock: Send + Sync + 'static {
    fn now(&self) -> Duration;
}

/// The process's monotonic clock.
#[derive(Debug)]
pub struct SystemClock(Instant);

impl Default for SystemClock {
    fn default() -> Self {
        SystemClock(Instant::now())
    }
}

impl MonotonicClock for SystemClock {
    fn now(&self) -> Duration {
        self.0.elapsed()
    }
}

/// A clock that moves only when told to (tests).
#[derive(Debug, Default)]
pub struct ManualClock(AtomicU64);

impl ManualClock {
    pub fn advance(&self, by: Duration) {
        self.0.fetch_add(by.as_nanos() as u64, Ordering::SeqCst);
    }
}

impl MonotonicClock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.0.load(Ordering::SeqCst))
    }
}

/// When to close a chunk: pure logic, driven by the thread with its clock.
#[derive(Clone, Debug)]
pub struct FlushPolicy {
    interval: Duration,
    last_flush: Duration,
    dirty: bool,
}

impl FlushPolicy {
    pub fn new(interval: Duration, now: Duration) -> FlushPolicy {
        FlushPolicy {
            interval,
            last_flush: now,
            dirty: false,
        }
    }

    /// A message was written.
    pub fn on_write(&mut self) {
        self.dirty = true;
    }

    /// A flush happened at `now`.
    pub fn on_flush(&mut self, now: Duration) {
        self.last_flush = now;
        self.dirty = false;
    }

    /// Whether unflushed data has waited a full interval.
    pub fn due(&self, now: Duration) -> bool {
        self.dirty && now.saturating_sub(self.last_flush) >= self.interval
    }

    /// How long the thread may sleep before the next flush could be due.
    pub fn wait(&self, now: Duration) -> Duration {
        if self.dirty {
            self.interval
                .saturating_sub(now.saturating_sub(self.last_flush))
        } else {
            self.interval
        }
    }
}
