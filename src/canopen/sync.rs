//! SYNC producer (CiA 301 §7.2.5): COB-ID 0x080, no data (no counter).

use crate::can::Frame;
use std::time::Duration;

/// SYNC COB-ID (CiA 301 §7.3.3, table 71).
pub const SYNC_COB_ID: u16 = 0x080;

/// The SYNC frame `080#`.
pub fn sync_frame() -> Frame {
    Frame::data(SYNC_COB_ID, &[])
}

/// A zero SYNC period.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("SYNC period must be positive")]
pub struct ZeroPeriod;

/// Periodic SYNC producer (0x1006 communication cycle period).
#[derive(Clone, Debug)]
pub struct SyncProducer {
    period: Duration,
    next: Option<Duration>,
}

impl SyncProducer {
    pub fn new(period: Duration) -> Result<SyncProducer, ZeroPeriod> {
        if period.is_zero() {
            return Err(ZeroPeriod);
        }
        Ok(SyncProducer { period, next: None })
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    /// When the next SYNC is due (`None` before the first poll).
    pub fn next_deadline(&self) -> Option<Duration> {
        self.next
    }

    /// The SYNC to send now, if due: the first poll sends at once, then one per period
    /// on a fixed grid; missed periods after a stall are skipped, not sent in a burst.
    pub fn poll(&mut self, now: Duration) -> Option<Frame> {
        if let Some(next) = self.next
            && now < next
        {
            return None;
        }
        let mut next = self.next.unwrap_or(now) + self.period;
        while next <= now {
            next += self.period;
        }
        self.next = Some(next);
        Some(sync_frame())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn sync_is_cob_080_without_data_per_cia301_7_2_5() {
        let f = sync_frame();
        assert_eq!(f.id(), 0x080);
        assert!(f.payload().is_empty());
    }

    #[test]
    fn producer_keeps_a_fixed_grid_and_skips_missed_periods() {
        let mut s = SyncProducer::new(ms(10)).unwrap();
        assert!(s.poll(ms(3)).is_some());
        assert_eq!(s.poll(ms(12)), None);
        assert!(s.poll(ms(14)).is_some());
        assert_eq!(s.next_deadline(), Some(ms(23)));
        assert!(s.poll(ms(57)).is_some());
        assert_eq!(s.poll(ms(62)), None, "no burst after a stall");
        assert_eq!(s.next_deadline(), Some(ms(63)), "grid kept");
    }

    #[test]
    fn zero_period_is_rejected() {
        assert_eq!(SyncProducer::new(Duration::ZERO).unwrap_err(), ZeroPeriod);
    }
}
