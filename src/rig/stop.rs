//! The stop path: a thread of its own that waits for nothing but an e-stop and then writes
//! every drive's quick-stop frame straight to the transport (no async runtime, no rig
//! task, no allocation). The frames are encoded in advance by the rig task, which keeps
//! each one in the drive's current mode of operation. Where the machine allows it, the
//! thread runs at real-time priority and the process's memory is locked, so a busy
//! machine cannot delay the stop; where it does not, that is said once.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock, mpsc};
use std::time::{Duration, Instant};

use crate::can::{DirectSend, Frame};

/// SCHED_FIFO priority of the stop thread: above every normal thread, below the
/// kernel's own interrupt threads (50).
const STOP_PRIORITY: i32 = 40;

/// The six quick-stop frames, packed ([`pack_frame`]) so the rig task can replace one
/// without a lock. With them, the e-stop requests: whoever claims a request first (the
/// stop thread, or the rig task where there is none or it is late) sends the frames, so
/// each e-stop puts exactly one set on the bus.
#[derive(Debug, Default)]
pub struct StopFrames {
    packed: [AtomicU64; 6],
    requested: AtomicU64,
    claimed: AtomicU64,
    sent: AtomicU64,
}

const PRESENT: u64 = 1 << 63;

impl StopFrames {
    /// Encodes `frame` (an RPDO1 quick stop of at most 3 bytes) for axis `i`.
    pub fn set(&self, i: usize, frame: Frame) {
        if let Some(slot) = self.packed.get(i) {
            slot.store(pack_frame(frame), Ordering::Release);
        }
    }

    /// A new e-stop request (from the handle).
    pub fn request(&self) {
        self.requested.fetch_add(1, Ordering::SeqCst);
    }

    /// Claims every request not yet claimed: `Some(n)` if the caller must now send the
    /// frames (then [`sent`](Self::sent) with `n`).
    pub fn claim(&self) -> Option<u64> {
        let r = self.requested.load(Ordering::SeqCst);
        let mut c = self.claimed.load(Ordering::SeqCst);
        while c < r {
            match self
                .claimed
                .compare_exchange(c, r, Ordering::SeqCst, Ordering::SeqCst)
            {
                Ok(_) => return Some(r),
                Err(now) => c = now,
            }
        }
        None
    }

    /// The frames of claim `n` are on the bus.
    pub fn sent(&self, n: u64) {
        self.sent.fetch_max(n, Ordering::SeqCst);
    }

    /// Waits, spinning for at most `limit`, until every claimed request has been sent;
    /// false if the claimant did not finish in time.
    pub fn wait_sent(&self, limit: Duration) -> bool {
        let claimed = self.claimed.load(Ordering::SeqCst);
        let t0 = Instant::now();
        while self.sent.load(Ordering::SeqCst) < claimed {
            if t0.elapsed() > limit {
                return false;
            }
            std::thread::yield_now();
        }
        true
    }

    /// The frame of axis `i`, if one was set.
    pub fn get(&self, i: usize) -> Option<Frame> {
        unpack_frame(self.packed.get(i)?.load(Ordering::Acquire))
    }
}

/// A frame of at most 3 data bytes in one word, for an atomic slot: bit 63 set, COB-ID in
/// bits 32..43, the length in bits 24..26, the bytes in bits 0..24.
pub(super) fn pack_frame(frame: Frame) -> u64 {
    let p = frame.payload();
    let mut v = PRESENT | (u64::from(frame.id()) << 32) | ((p.len().min(3) as u64) << 24);
    for (k, b) in p.iter().take(3).enumerate() {
        v |= u64::from(*b) << (8 * k);
    }
    v
}

/// The frame of [`pack_frame`]; `None` for an empty slot.
pub(super) fn unpack_frame(v: u64) -> Option<Frame> {
    if v & PRESENT == 0 {
        return None;
    }
    let len = ((v >> 24) & 0x3) as usize;
    let bytes = [
        (v & 0xFF) as u8,
        ((v >> 8) & 0xFF) as u8,
        ((v >> 16) & 0xFF) as u8,
    ];
    Some(Frame::data(((v >> 32) & 0x7FF) as u16, &bytes[..len]))
}

/// The handle that triggers the stop thread. The thread ends with the last handle.
#[derive(Clone, Debug)]
pub struct StopPath {
    trigger: mpsc::SyncSender<()>,
    frames: Arc<StopFrames>,
}

impl StopPath {
    /// Starts the stop thread writing `frames` through `direct`.
    pub fn spawn(
        uri: &str,
        direct: Arc<dyn DirectSend>,
        frames: Arc<StopFrames>,
    ) -> std::io::Result<StopPath> {
        // Room for a burst of e-stops; more than that changes nothing.
        let (trigger, rx) = mpsc::sync_channel::<()>(16);
        let uri = uri.to_owned();
        let thread_frames = frames.clone();
        std::thread::Builder::new()
            .name("pkmctl-estop".into())
            .spawn(move || {
                let frames = thread_frames;
                prepare_realtime(&uri);
                while rx.recv().is_ok() {
                    let Some(n) = frames.claim() else { continue };
                    for i in 0..6 {
                        if let Some(f) = frames.get(i) {
                            // A refused write is the rig task's to repeat (stop enforcement).
                            let _ = direct.send_direct(f);
                        }
                    }
                    frames.sent(n);
                }
            })?;
        Ok(StopPath { trigger, frames })
    }

    /// Requests the stop and wakes the stop thread; never blocks.
    pub fn trigger(&self) {
        self.frames.request();
        let _ = self.trigger.try_send(());
    }
}

/// What the machine granted the stop path, decided once per process.
static MEMORY_LOCK: OnceLock<Result<(), String>> = OnceLock::new();

/// Real-time priority for this thread and locked memory for the process, where allowed;
/// a warning (once) where not.
fn prepare_realtime(uri: &str) {
    let memory = MEMORY_LOCK.get_or_init(lock_memory);
    let priority = set_fifo_priority(STOP_PRIORITY);
    static SAID: OnceLock<()> = OnceLock::new();
    SAID.get_or_init(|| match (memory, &priority) {
        (Ok(()), Ok(())) => tracing::info!(
            target: "pkmctl::rig",
            %uri,
            "e-stop thread at real-time priority (SCHED_FIFO {STOP_PRIORITY}), memory locked"
        ),
        _ => {
            let mut why = Vec::new();
            if let Err(e) = &priority {
                why.push(format!("no real-time priority ({e})"));
            }
            if let Err(e) = memory {
                why.push(format!("memory not locked ({e})"));
            }
            tracing::warn!(
                target: "pkmctl::rig",
                %uri,
                "e-stop thread runs without its guarantees: {}; a busy machine can delay the stop",
                why.join(", ")
            );
        }
    });
}

/// SCHED_FIFO at `priority` for the calling thread, where the machine allows it.
pub(super) fn set_fifo_priority(priority: i32) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: plain syscall wrapper on the calling thread with a valid parameter.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::from_raw_os_error(rc).to_string())
    }
}

/// Locks current and future pages (as they are touched) where the lock limit cannot make
/// a later allocation fail: unlimited RLIMIT_MEMLOCK, or root (CAP_IPC_LOCK).
fn lock_memory() -> Result<(), String> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/geteuid/mlockall are plain syscalls with valid arguments.
    let unlimited = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } == 0
        && lim.rlim_cur == libc::RLIM_INFINITY;
    let root = unsafe { libc::geteuid() } == 0;
    if !unlimited && !root {
        return Err(format!(
            "RLIMIT_MEMLOCK is {} KiB; locking the whole process could make allocations fail",
            lim.rlim_cur / 1024
        ));
    }
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE | libc::MCL_ONFAULT) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stop_frames_round_trip_the_rpdo1_quick_stop() {
        let frames = StopFrames::default();
        assert_eq!(frames.get(0), None);
        // RPDO1 of node 3: mode 7 (IPM), controlword 0x0002 (quick stop).
        let qs = Frame::data(0x203, &[0x07, 0x02, 0x00]);
        frames.set(2, qs);
        assert_eq!(frames.get(2), Some(qs));
        let homing = Frame::data(0x206, &[0x06, 0x02, 0x00]);
        frames.set(5, homing);
        assert_eq!(frames.get(5), Some(homing));
        assert_eq!(frames.get(6), None);
    }

    #[test]
    fn the_stop_thread_writes_every_frame_when_triggered() {
        struct Sink(std::sync::Mutex<Vec<Frame>>, mpsc::SyncSender<()>);
        impl DirectSend for Sink {
            fn send_direct(&self, f: Frame) -> Result<(), crate::can::TransportError> {
                let mut v = self.0.lock().unwrap();
                v.push(f);
                if v.len() == 6 {
                    let _ = self.1.try_send(());
                }
                Ok(())
            }
        }
        let frames = Arc::new(StopFrames::default());
        for i in 0..6u16 {
            frames.set(i as usize, Frame::data(0x201 + i, &[0x01, 0x02, 0x00]));
        }
        let (done_tx, done_rx) = mpsc::sync_channel(1);
        let sink = Arc::new(Sink(std::sync::Mutex::new(Vec::new()), done_tx));
        let path = StopPath::spawn("test", sink.clone(), frames.clone()).unwrap();
        path.trigger();
        done_rx.recv().unwrap();
        assert!(frames.wait_sent(Duration::from_secs(5)));
        let got = sink.0.lock().unwrap().clone();
        let ids: Vec<u16> = got.iter().map(|f| f.id()).collect();
        assert_eq!(ids, vec![0x201, 0x202, 0x203, 0x204, 0x205, 0x206]);
        // The request is the thread's: nobody else sends it again.
        assert_eq!(frames.claim(), None);
    }

    #[test]
    fn each_request_is_claimed_once() {
        let frames = StopFrames::default();
        assert_eq!(frames.claim(), None);
        frames.request();
        frames.request();
        assert_eq!(frames.claim(), Some(2));
        assert_eq!(frames.claim(), None);
        assert!(!frames.wait_sent(Duration::ZERO));
        frames.sent(2);
        assert!(frames.wait_sent(Duration::ZERO));
        frames.request();
        assert_eq!(frames.claim(), Some(3));
    }
}
