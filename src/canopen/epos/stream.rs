//! Trajectory streaming, sans-I/O, shared by EPOS2 (IPM: PVT records refilled from
//! the buffer status) and EPOS4 (CSP: one target position per SYNC).

use super::ipm::{BufferStatus, PvtError, PvtRecord};
use crate::can::Frame;

/// One point of a joint trajectory in drive units, at `t_ms` from the start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrivePoint {
    pub t_ms: u32,
    pub position_qc: i32,
    pub velocity_rpm: i32,
}

/// A trajectory in drive units: at least two points, strictly increasing times,
/// starting at t = 0.
///
/// For IPM, point k becomes a PVT record whose time byte is `t[k+1] - t[k]` (the
/// duration of the segment it starts) and the last point a record with time 0, which
/// ends the motion without an underflow error (EPOS2 IPM application note).
#[derive(Clone, Debug, PartialEq)]
pub struct DriveTrajectory {
    points: Vec<DrivePoint>,
}

/// Why a trajectory cannot be streamed, or streaming failed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum StreamError {
    #[error("trajectory needs at least 2 points, has {0}")]
    TooFewPoints(usize),
    #[error("trajectory must start at t = 0 ms, starts at {0} ms")]
    StartTime(u32),
    #[error("trajectory time does not increase at point {index}")]
    TimeNotIncreasing { index: usize },
    #[error("point {index}: {source}")]
    Pvt { index: usize, source: PvtError },
    #[error("IPM buffer error: {0}")]
    Buffer(BufferStatus),
    #[error("drive left IP mode with {remaining} records still to send")]
    IpStopped { remaining: usize },
    #[error("CSP period must be positive")]
    ZeroPeriod,
    #[error("CSP sample at {t_ms} ms is outside the i32 position range")]
    PositionOverflow { t_ms: u32 },
}

impl DriveTrajectory {
    pub fn new(points: Vec<DrivePoint>) -> Result<DriveTrajectory, StreamError> {
        if points.len() < 2 {
            return Err(StreamError::TooFewPoints(points.len()));
        }
        if points[0].t_ms != 0 {
            return Err(StreamError::StartTime(points[0].t_ms));
        }
        if let Some(i) = points.windows(2).position(|w| w[1].t_ms <= w[0].t_ms) {
            return Err(StreamError::TimeNotIncreasing { index: i + 1 });
        }
        Ok(DriveTrajectory { points })
    }

    pub fn points(&self) -> &[DrivePoint] {
        &self.points
    }

    pub fn duration_ms(&self) -> u32 {
        self.points.last().map_or(0, |p| p.t_ms)
    }

    /// The PVT records for IPM (range-checked: velocity i24, segment time <= 255 ms).
    pub fn pvt_records(&self) -> Result<Vec<PvtRecord>, StreamError> {
        let n = self.points.len();
        (0..n)
            .map(|i| {
                let p = self.points[i];
                let dt = if i + 1 < n {
                    self.points[i + 1].t_ms - p.t_ms
                } else {
                    0
                };
                PvtRecord::new(p.position_qc, p.velocity_rpm, dt)
                    .map_err(|source| StreamError::Pvt { index: i, source })
            })
            .collect()
    }

    /// The PVT spline's position (qc), velocity (qc/s) and acceleration (qc/s^2) at `t_ms`:
    /// what a drive that follows its records by the cubic Hermite demands there (at rest
    /// before the start and after the end).
    pub fn state_at(&self, t_ms: f64, qc_per_rev: f64) -> [f64; 3] {
        let pts = &self.points;
        let last = pts[pts.len() - 1];
        if t_ms >= f64::from(last.t_ms) {
            return [f64::from(last.position_qc), 0.0, 0.0];
        }
        if t_ms < 0.0 {
            return [f64::from(pts[0].position_qc), 0.0, 0.0];
        }
        let k = pts.partition_point(|p| f64::from(p.t_ms) <= t_ms) - 1;
        let (a, b) = (pts[k], pts[k + 1]);
        let h = f64::from(b.t_ms - a.t_ms) / 1000.0;
        let s = (t_ms - f64::from(a.t_ms)) / 1000.0 / h;
        let to_qc_s = qc_per_rev / 60.0;
        let (p0, p1) = (f64::from(a.position_qc), f64::from(b.position_qc));
        let (m0, m1) = (
            f64::from(a.velocity_rpm) * to_qc_s * h,
            f64::from(b.velocity_rpm) * to_qc_s * h,
        );
        let (s2, s3) = (s * s, s * s * s);
        let p = (2.0 * s3 - 3.0 * s2 + 1.0) * p0
            + (s3 - 2.0 * s2 + s) * m0
            + (-2.0 * s3 + 3.0 * s2) * p1
            + (s3 - s2) * m1;
        let dp = (6.0 * s2 - 6.0 * s) * (p0 - p1)
            + (3.0 * s2 - 4.0 * s + 1.0) * m0
            + (3.0 * s2 - 2.0 * s) * m1;
        let ddp = (12.0 * s - 6.0) * (p0 - p1) + (6.0 * s - 4.0) * m0 + (6.0 * s - 2.0) * m1;
        [p, dp / h, ddp / (h * h)]
    }

    /// Cubic Hermite interpolation (the PVT spline of IPM) at `t_ms`, in qc.
    /// `qc_per_rev` converts the rpm velocities to qc/ms.
    pub fn position_at(&self, t_ms: f64, qc_per_rev: f64) -> f64 {
        let pts = &self.points;
        let last = pts[pts.len() - 1];
        if t_ms >= f64::from(last.t_ms) {
            return f64::from(last.position_qc);
        }
        if t_ms <= 0.0 {
            return f64::from(pts[0].position_qc);
        }
        let k = pts.partition_point(|p| f64::from(p.t_ms) <= t_ms) - 1;
        let (a, b) = (pts[k], pts[k + 1]);
        let h = f64::from(b.t_ms - a.t_ms);
        let s = (t_ms - f64::from(a.t_ms)) / h;
        let to_qc_per_ms = qc_per_rev / 60_000.0;
        let (p0, p1) = (f64::from(a.position_qc), f64::from(b.position_qc));
        let (v0, v1) = (
            f64::from(a.velocity_rpm) * to_qc_per_ms * h,
            f64::from(b.velocity_rpm) * to_qc_per_ms * h,
        );
        let (s2, s3) = (s * s, s * s * s);
        (2.0 * s3 - 3.0 * s2 + 1.0) * p0
            + (s3 - 2.0 * s2 + s) * v0
            + (-2.0 * s3 + 3.0 * s2) * p1
            + (s3 - s2) * v1
    }
}

/// What the rig tells a streamer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StreamInput {
    /// A TPDO carried the IPM buffer status (and, if mapped, 0x60C4 sub4 used entries).
    BufferStatus {
        status: BufferStatus,
        used_entries: Option<u16>,
    },
    /// The SYNC producer just sent a SYNC.
    Sync,
}

/// Streams one axis' trajectory to its drive as RPDO frames.
pub trait TrajectoryStreamer {
    /// Frames to send before the start command (IPM: fill the buffer; CSP: the first target).
    fn prime(&mut self) -> Vec<Frame>;
    /// Frames to send in reaction to `input`.
    fn on_input(&mut self, input: StreamInput) -> Result<Vec<Frame>, StreamError>;
    /// Frames not yet sent.
    fn remaining(&self) -> usize;
    /// Everything has been sent.
    fn is_finished(&self) -> bool {
        self.remaining() == 0
    }
    /// The stream that brings the axis to rest from where this one has taken it, at
    /// `decel_qc_per_ms2`, for a drive that follows its targets and so has no halt of its
    /// own (CSP); `None` where the drive halts by itself (IPM: the halt bit).
    fn halted(&self, _decel_qc_per_ms2: f64) -> Option<Box<dyn TrajectoryStreamer + Send>> {
        None
    }
}

/// IPM buffer levels (0x60C4 sub1, 0x20C4 sub2/sub3); EPOS2 defaults 64, 4, 60.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IpmLevels {
    pub underflow_warning: u16,
    pub overflow_warning: u16,
}

impl Default for IpmLevels {
    fn default() -> Self {
        IpmLevels {
            underflow_warning: 4,
            overflow_warning: 60,
        }
    }
}

/// EPOS2 IPM: PVT records on an RPDO that maps only 0x20C1 (64 bits, type 255).
#[derive(Clone, Debug)]
pub struct IpmStreamer {
    cob_id: u16,
    records: Vec<PvtRecord>,
    next: usize,
    levels: IpmLevels,
    /// Refill on the underflow warning only once per warning episode.
    armed: bool,
    seen_active: bool,
}

impl IpmStreamer {
    pub fn new(
        cob_id: u16,
        trajectory: &DriveTrajectory,
        levels: IpmLevels,
    ) -> Result<IpmStreamer, StreamError> {
        Ok(IpmStreamer {
            cob_id,
            records: trajectory.pvt_records()?,
            next: 0,
            levels,
            armed: true,
            seen_active: false,
        })
    }

    fn take(&mut self, n: usize) -> Vec<Frame> {
        let end = (self.next + n).min(self.records.len());
        let frames = self.records[self.next..end]
            .iter()
            .map(|r| Frame::data(self.cob_id, &r.to_bytes()))
            .collect();
        self.next = end;
        frames
    }
}

impl TrajectoryStreamer for IpmStreamer {
    /// Up to the overflow warning level (the buffer is empty after 0x60C4 sub6 = 0, 1).
    fn prime(&mut self) -> Vec<Frame> {
        self.take(usize::from(self.levels.overflow_warning))
    }

    fn on_input(&mut self, input: StreamInput) -> Result<Vec<Frame>, StreamError> {
        let StreamInput::BufferStatus {
            status,
            used_entries,
        } = input
        else {
            return Ok(Vec::new());
        };
        if status.has_error() {
            return Err(StreamError::Buffer(status));
        }
        if status.ip_active() {
            self.seen_active = true;
        } else if self.seen_active && !self.is_finished() {
            return Err(StreamError::IpStopped {
                remaining: self.remaining(),
            });
        }
        if status.overflow_warning() {
            return Ok(Vec::new());
        }
        let room = match used_entries {
            Some(used) => self.levels.overflow_warning.saturating_sub(used),
            None if status.underflow_warning() && self.armed => {
                self.armed = false;
                self.levels
                    .overflow_warning
                    .saturating_sub(self.levels.underflow_warning)
            }
            None => {
                if !status.underflow_warning() {
                    self.armed = true;
                }
                0
            }
        };
        Ok(self.take(usize::from(room)))
    }

    fn remaining(&self) -> usize {
        self.records.len() - self.next
    }
}

/// Integer targets within a qc of the nearest to `x` whose second differences follow
/// those of `x`.
///
/// The drive moves linearly from target to target, so each second difference of the
/// targets is a step of its speed at a SYNC, which its position loop follows with an
/// acceleration spike. Rounding every sample on its own adds up to +-1 qc to each
/// difference: at a 10 ms cycle +-100 qc/s of speed steps, as large as those of the
/// trajectory's own acceleration on the prototype's arms, and independent from axis to
/// axis, so the closed chains see motions that do not quite agree. So the rounding is
/// chosen for the whole stream at once (a shortest path over nearest-1, nearest,
/// nearest+1): least squared second difference of the rounding error, some of the error
/// itself to keep it centred. The first and the last target are the nearest (start and
/// end exact). What is left is the resolution of integer targets: the EPOS2's PVT records,
/// 50 ms apart and carrying their velocity, do better (see `rig::trajectory`).
fn quantise_targets(x: &[f64]) -> Vec<i32> {
    let n = x.len();
    if n <= 2 {
        return x.iter().map(|v| v.round() as i32).collect();
    }
    // Measured on the prototype's paper line at a 10 ms cycle: +-1 qc takes a sixth off
    // the peak torque the arms see from the rounding; +-2 qc no more.
    const SPREAD: usize = 1;
    const CANDIDATES: usize = 2 * SPREAD + 1;
    const CENTRE_WEIGHT: f64 = 0.1;
    let fixed = |k: usize| k == 0 || k == n - 1;
    let count = |k: usize| if fixed(k) { 1 } else { CANDIDATES };
    let value = |k: usize, j: usize| {
        x[k].round()
            + if fixed(k) {
                0.0
            } else {
                j as f64 - SPREAD as f64
            }
    };
    let err = |k: usize, j: usize| value(k, j) - x[k];
    // cost[k][a][b]: the least cost of targets 0..=k with candidate a at k-1, b at k.
    let mut cost = vec![[[f64::INFINITY; CANDIDATES]; CANDIDATES]; n];
    let mut from = vec![[[0usize; CANDIDATES]; CANDIDATES]; n];
    for (b, c) in cost[1][0].iter_mut().enumerate().take(count(1)) {
        *c = CENTRE_WEIGHT * (err(0, 0).powi(2) + err(1, b).powi(2));
    }
    for k in 2..n {
        for a in 0..count(k - 1) {
            for b in 0..count(k) {
                for z in 0..count(k - 2) {
                    let c = cost[k - 1][z][a];
                    let d2 = err(k, b) - 2.0 * err(k - 1, a) + err(k - 2, z);
                    let total = c + d2 * d2 + CENTRE_WEIGHT * err(k, b).powi(2);
                    if total < cost[k][a][b] {
                        cost[k][a][b] = total;
                        from[k][a][b] = z;
                    }
                }
            }
        }
    }
    let (mut a, mut b) = (0, 0);
    for i in 0..count(n - 2) {
        if cost[n - 1][i][0] < cost[n - 1][a][b] {
            a = i;
        }
    }
    let mut picks = vec![0usize; n];
    picks[n - 1] = b;
    for k in (1..n).rev() {
        picks[k - 1] = a;
        let z = from[k][a][b];
        b = a;
        a = z;
    }
    picks
        .iter()
        .enumerate()
        .map(|(k, &j)| value(k, j) as i32)
        .collect()
}

/// EPOS4 CSP: one 0x607A target per SYNC on a synchronous RPDO mapping only 0x607A.
#[derive(Clone, Debug)]
pub struct CspStreamer {
    cob_id: u16,
    targets: Vec<i32>,
    next: usize,
    period_ms: u32,
}

impl CspStreamer {
    /// Samples `trajectory` every `period_ms` (0x60C2) from t = 0 to its end inclusive,
    /// `lead_ms` ahead: a target sent after one SYNC applies at the next and is reached a
    /// cycle later, so the drive stands where the trajectory is when sampled that far ahead
    /// (past the end, the end). The targets are integers chosen for their second
    /// differences (see `quantise_targets`).
    pub fn new(
        cob_id: u16,
        trajectory: &DriveTrajectory,
        period_ms: u32,
        qc_per_rev: f64,
        lead_ms: f64,
    ) -> Result<CspStreamer, StreamError> {
        if period_ms == 0 {
            return Err(StreamError::ZeroPeriod);
        }
        let end = trajectory.duration_ms();
        let mut samples = Vec::with_capacity((end / period_ms + 2) as usize);
        let mut t = 0u32;
        loop {
            let t_eff = t.min(end);
            let p = trajectory.position_at(f64::from(t_eff) + lead_ms.max(0.0), qc_per_rev);
            // One qc of room either side for the choice of integers.
            if !(f64::from(i32::MIN) + 2.0..=f64::from(i32::MAX) - 2.0).contains(&p) {
                return Err(StreamError::PositionOverflow { t_ms: t_eff });
            }
            samples.push(p);
            if t >= end {
                break;
            }
            t += period_ms;
        }
        Ok(CspStreamer {
            cob_id,
            targets: quantise_targets(&samples),
            next: 0,
            period_ms,
        })
    }

    /// Streams these targets as given, one per SYNC of `period_ms`.
    pub fn from_targets(cob_id: u16, targets: Vec<i32>, period_ms: u32) -> CspStreamer {
        CspStreamer {
            cob_id,
            targets,
            next: 0,
            period_ms: period_ms.max(1),
        }
    }

    pub fn targets(&self) -> &[i32] {
        &self.targets
    }

    fn take(&mut self) -> Vec<Frame> {
        match self.targets.get(self.next) {
            Some(p) => {
                self.next += 1;
                vec![Frame::data(self.cob_id, &p.to_le_bytes())]
            }
            None => Vec::new(),
        }
    }
}

impl TrajectoryStreamer for CspStreamer {
    fn prime(&mut self) -> Vec<Frame> {
        self.take()
    }

    fn on_input(&mut self, input: StreamInput) -> Result<Vec<Frame>, StreamError> {
        Ok(match input {
            StreamInput::Sync => self.take(),
            StreamInput::BufferStatus { .. } => Vec::new(),
        })
    }

    fn remaining(&self) -> usize {
        self.targets.len() - self.next
    }

    /// From the last target sent, on at the speed of the last two, slowing down by
    /// `decel_qc_per_ms2` every cycle until at rest.
    fn halted(&self, decel_qc_per_ms2: f64) -> Option<Box<dyn TrajectoryStreamer + Send>> {
        let sent = &self.targets[..self.next];
        let Some(&last) = sent.last() else {
            return Some(Box::new(CspStreamer::from_targets(
                self.cob_id,
                Vec::new(),
                self.period_ms,
            )));
        };
        let h = f64::from(self.period_ms);
        let mut v = match sent {
            [.., a, b] => f64::from(b - a) / h,
            _ => 0.0,
        };
        let dv = decel_qc_per_ms2.abs().max(f64::MIN_POSITIVE) * h;
        let mut p = f64::from(last);
        let mut ramp = Vec::new();
        while v != 0.0 {
            let v1 = if v.abs() <= dv {
                0.0
            } else {
                v - dv * v.signum()
            };
            p += 0.5 * (v + v1) * h;
            v = v1;
            ramp.push(p.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32);
        }
        Some(Box::new(CspStreamer::from_targets(
            self.cob_id,
            ramp,
            self.period_ms,
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t_ms: u32, position_qc: i32, velocity_rpm: i32) -> DrivePoint {
        DrivePoint {
            t_ms,
            position_qc,
            velocity_rpm,
        }
    }

    /// 100 points 10 ms apart, constant 60 rpm with 2000 qc/rev = 2 qc/ms.
    fn ramp(n: u32) -> DriveTrajectory {
        DriveTrajectory::new((0..n).map(|i| pt(i * 10, (i * 20) as i32, 60)).collect()).unwrap()
    }

    fn status(bits: u16) -> StreamInput {
        StreamInput::BufferStatus {
            status: BufferStatus(bits),
            used_entries: None,
        }
    }

    #[test]
    fn trajectory_validation() {
        assert_eq!(
            DriveTrajectory::new(vec![pt(0, 0, 0)]),
            Err(StreamError::TooFewPoints(1))
        );
        assert_eq!(
            DriveTrajectory::new(vec![pt(5, 0, 0), pt(6, 0, 0)]),
            Err(StreamError::StartTime(5))
        );
        assert_eq!(
            DriveTrajectory::new(vec![pt(0, 0, 0), pt(10, 0, 0), pt(10, 0, 0)]),
            Err(StreamError::TimeNotIncreasing { index: 2 })
        );
    }

    #[test]
    fn pvt_records_carry_segment_times_and_end_with_zero_time() {
        let t = DriveTrajectory::new(vec![pt(0, 0, 0), pt(10, 100, 600), pt(30, 300, 0)]).unwrap();
        let r = t.pvt_records().unwrap();
        assert_eq!(
            r.iter().map(|r| r.time_ms()).collect::<Vec<_>>(),
            [10, 20, 0]
        );
        let long = DriveTrajectory::new(vec![pt(0, 0, 0), pt(300, 0, 0)]).unwrap();
        assert_eq!(
            long.pvt_records(),
            Err(StreamError::Pvt {
                index: 0,
                source: PvtError::TimeOutOfRange(300)
            })
        );
        let fast = DriveTrajectory::new(vec![pt(0, 0, 9_000_000), pt(1, 0, 0)]).unwrap();
        assert!(matches!(
            fast.pvt_records(),
            Err(StreamError::Pvt { index: 0, .. })
        ));
    }

    #[test]
    fn ipm_primes_to_overflow_level_and_sends_rpdo_bytes() {
        let mut s = IpmStreamer::new(0x401, &ramp(100), IpmLevels::default()).unwrap();
        let f = s.prime();
        assert_eq!(f.len(), 60);
        assert_eq!(f[0].id(), 0x401);
        // point 1: 20 qc, 60 rpm, 10 ms
        assert_eq!(f[1].payload(), [20, 0, 0, 0, 60, 0, 0, 10]);
        assert_eq!(s.remaining(), 40);
    }

    #[test]
    fn ipm_refills_once_per_underflow_warning_and_stops_at_overflow() {
        let mut s = IpmStreamer::new(0x401, &ramp(200), IpmLevels::default()).unwrap();
        s.prime();
        assert!(
            s.on_input(status(0xC000)).unwrap().is_empty(),
            "no warning: wait"
        );
        assert_eq!(s.on_input(status(0xC001)).unwrap().len(), 56, "60 - 4");
        assert!(
            s.on_input(status(0xC001)).unwrap().is_empty(),
            "same episode"
        );
        assert!(
            s.on_input(status(0xC002)).unwrap().is_empty(),
            "overflow: stop"
        );
        assert!(s.on_input(status(0xC000)).unwrap().is_empty());
        assert_eq!(s.on_input(status(0xC001)).unwrap().len(), 56, "re-armed");
        assert!(s.on_input(StreamInput::Sync).unwrap().is_empty());
    }

    #[test]
    fn ipm_uses_used_entries_when_mapped_and_ends_with_zero_time_record() {
        let mut s = IpmStreamer::new(0x401, &ramp(100), IpmLevels::default()).unwrap();
        s.prime();
        let f = s
            .on_input(StreamInput::BufferStatus {
                status: BufferStatus(0xC000),
                used_entries: Some(30),
            })
            .unwrap();
        assert_eq!(f.len(), 30);
        let f = s
            .on_input(StreamInput::BufferStatus {
                status: BufferStatus(0xC000),
                used_entries: Some(10),
            })
            .unwrap();
        assert_eq!(f.len(), 10);
        assert!(s.is_finished());
        assert_eq!(f.last().unwrap().payload()[7], 0, "final record has time 0");
        // drive leaves IP mode after the end: fine
        assert!(s.on_input(status(0x4000)).is_ok());
    }

    #[test]
    fn ipm_reports_buffer_errors_and_premature_stop() {
        let mut s = IpmStreamer::new(0x401, &ramp(100), IpmLevels::default()).unwrap();
        s.prime();
        assert_eq!(
            s.on_input(status(0xC100)),
            Err(StreamError::Buffer(BufferStatus(0xC100)))
        );
        let mut s = IpmStreamer::new(0x401, &ramp(100), IpmLevels::default()).unwrap();
        s.prime();
        assert!(
            s.on_input(status(0x4000)).unwrap().is_empty(),
            "not started yet"
        );
        s.on_input(status(0xC000)).unwrap();
        assert_eq!(
            s.on_input(status(0x4000)),
            Err(StreamError::IpStopped { remaining: 40 })
        );
    }

    #[test]
    fn csp_sends_one_target_per_sync_on_the_pvt_spline() {
        // 2000 qc/rev: 60 rpm = 2 qc/ms, so constant-velocity points lie on a line
        let mut s = CspStreamer::new(0x301, &ramp(11), 2, 2000.0, 0.0).unwrap();
        assert_eq!(s.targets().len(), 51);
        assert_eq!(s.targets()[..4], [0, 4, 8, 12]);
        assert_eq!(*s.targets().last().unwrap(), 200);
        let f = s.prime();
        assert_eq!((f[0].id(), f[0].payload()), (0x301, &[0u8, 0, 0, 0][..]));
        let f = s.on_input(StreamInput::Sync).unwrap();
        assert_eq!(f[0].payload(), 4i32.to_le_bytes());
        assert!(s.on_input(status(0x0001)).unwrap().is_empty());
        while !s.is_finished() {
            assert_eq!(s.on_input(StreamInput::Sync).unwrap().len(), 1);
        }
        assert!(s.on_input(StreamInput::Sync).unwrap().is_empty());
    }

    #[test]
    fn csp_halts_by_a_ramp_of_targets_and_ipm_by_the_drive() {
        // 2 qc/ms after 11 targets 4 qc apart (2 ms period); 0.5 qc/ms^2: 2 cycles to rest
        let mut s = CspStreamer::new(0x301, &ramp(100), 2, 2000.0, 0.0).unwrap();
        s.prime();
        for _ in 0..10 {
            s.on_input(StreamInput::Sync).unwrap();
        }
        let mut h = s.halted(0.5).unwrap();
        let f: Vec<i32> = std::iter::from_fn(|| h.on_input(StreamInput::Sync).unwrap().pop())
            .map(|f| i32::from_le_bytes(f.payload().try_into().unwrap()))
            .collect();
        // 40 qc, then +3 (2 -> 1 qc/ms over 2 ms), +1 (1 -> 0)
        assert_eq!(f, [43, 44]);
        let ipm = IpmStreamer::new(0x401, &ramp(100), IpmLevels::default()).unwrap();
        assert!(ipm.halted(0.5).is_none());
    }

    #[test]
    fn csp_targets_are_rounded_for_smooth_second_differences() {
        // A constant acceleration of 0.0246 qc/cycle^2 from a fractional start.
        let x: Vec<f64> = (0..200)
            .map(|k| 0.3 + 4.37 * f64::from(k) + 0.0123 * f64::from(k * k))
            .collect();
        let worst = |c: &[i32]| {
            c.windows(3)
                .zip(x.windows(3))
                .map(|(c, x)| {
                    let dc = f64::from(c[2] - 2 * c[1] + c[0]);
                    (dc - (x[2] - 2.0 * x[1] + x[0])).powi(2)
                })
                .sum::<f64>()
        };
        let nearest: Vec<i32> = x.iter().map(|v| v.round() as i32).collect();
        let chosen = quantise_targets(&x);
        assert!(
            worst(&chosen) < 0.5 * worst(&nearest),
            "{} vs {}",
            worst(&chosen),
            worst(&nearest)
        );
        assert_eq!(chosen[0], nearest[0]);
        assert_eq!(chosen[199], nearest[199]);
        for (c, v) in chosen.iter().zip(&x) {
            assert!((f64::from(*c) - v).abs() <= 1.5, "{c} for {v}");
        }
    }

    #[test]
    fn spline_velocity_and_acceleration_are_the_derivatives_of_its_position() {
        let t =
            DriveTrajectory::new(vec![pt(0, 0, 0), pt(40, 300, 120), pt(100, 1000, 0)]).unwrap();
        let qpr = 2000.0;
        for ms in [1.0, 13.5, 39.0, 41.0, 70.0, 99.0] {
            let [p, v, a] = t.state_at(ms, qpr);
            let d = 1e-3;
            // Per ms to per s.
            let num_v = (t.position_at(ms + d, qpr) - t.position_at(ms - d, qpr)) / (2.0 * d) * 1e3;
            let [_, v_plus, _] = t.state_at(ms + d, qpr);
            let [_, v_minus, _] = t.state_at(ms - d, qpr);
            assert!((p - t.position_at(ms, qpr)).abs() < 1e-9, "{ms} ms");
            assert!((v - num_v).abs() < 1e-3, "{ms} ms: {v} vs {num_v}");
            assert!(
                (a - (v_plus - v_minus) / (2.0 * d) * 1e3).abs() < 1e-2,
                "{ms} ms"
            );
        }
        // At the knots the velocity is the record's: 120 rpm = 4000 qc/s at 2000 qc/rev.
        assert!((t.state_at(40.0, qpr)[1] - 4000.0).abs() < 1e-6);
        assert_eq!(t.state_at(100.0, qpr), [1000.0, 0.0, 0.0]);
    }

    #[test]
    fn hermite_matches_endpoints_and_velocities() {
        // rest to rest over 100 ms, 1000 qc: midpoint of the cubic is 500
        let t = DriveTrajectory::new(vec![pt(0, 0, 0), pt(100, 1000, 0)]).unwrap();
        assert_eq!(t.position_at(50.0, 2000.0), 500.0);
        assert_eq!(t.position_at(100.0, 2000.0), 1000.0);
        assert_eq!(t.position_at(-1.0, 2000.0), 0.0);
        assert!(
            t.position_at(10.0, 2000.0) < 100.0,
            "starts slowly from rest"
        );
        assert_eq!(
            CspStreamer::new(0x301, &t, 0, 2000.0, 0.0).unwrap_err(),
            StreamError::ZeroPeriod
        );
        // a period that does not divide the duration still ends on the last point
        let s = CspStreamer::new(0x301, &t, 30, 2000.0, 0.0).unwrap();
        assert_eq!(s.targets().len(), 5);
        assert_eq!(*s.targets().last().unwrap(), 1000);
    }
}
