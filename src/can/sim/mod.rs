//! The in-process simulated bus: the console and every simulated drive get a
//! [`SimPort`]; a frame sent on one port is received by every other port, as on
//! a real CAN bus. Faults (drop, delay, corruption, bus-off, error passive,
//! unplugged nodes) are injected through the [`SimBus`] handle. All timing uses
//! `tokio::time`, so tests run under paused time.
//!
//! Every frame carries the time it went on the wire: the sender's clock (now, or for a
//! simulated node that keeps its own time, the time the frame was due). Such a node holds
//! a [`BusClock`]: the bus time ([`CanTransport::bus_time`]) never runs ahead of it, so a
//! watchdog does not judge a stretch of time the simulated nodes have not yet lived.

use std::ops::RangeInclusive;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Weak};

use pi_mutex::{PiGuard, PiMutex};
use std::time::Duration;

use tokio::sync::{broadcast, mpsc};
use tokio::time::Instant;

use super::prng::SplitMix64;
use super::transport::{BoxFuture, CanTransport, DirectSend, Received, TransportError};
use super::{CanError, Frame, FrameKind};

/// Frames a port can hold unread before the bus drops new ones for it (an RX overrun).
pub const DEFAULT_QUEUE_CAPACITY: usize = 4096;
/// Frames the tap buffers before a slow recorder sees `Lagged`.
const TAP_CAPACITY: usize = 16384;
const DEFAULT_SEED: u64 = 0x5EED_CA4B_0000_0001;

/// Identifies a port on one bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PortId(pub u32);

/// Faults applied to frames as they are sent. The default is a perfect bus.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Faults {
    /// Fraction of frames lost, 0.0..=1.0.
    pub drop_fraction: f64,
    /// Fraction of data frames with one payload bit flipped, 0.0..=1.0.
    pub corrupt_fraction: f64,
    /// Time between send and delivery. Order is kept (a delayed frame delays the next).
    pub delay: Duration,
    /// If set, faults apply only to frames whose id is in this range.
    pub ids: Option<RangeInclusive<u16>>,
}

/// A snapshot of the bus counters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct BusCounters {
    /// Frames accepted for transmission (including those later dropped by a fault).
    pub sent: u64,
    /// Frame receptions (one frame received by three ports counts three).
    pub delivered: u64,
    /// Frames lost to the drop fault or to `drop_next`.
    pub dropped: u64,
    /// Frames with a flipped bit.
    pub corrupted: u64,
    /// Receptions lost because a port's queue was full.
    pub overruns: u64,
    /// Sends refused because the bus was off.
    pub refused: u64,
    /// Frames sent by unplugged ports (lost).
    pub unplugged_sends: u64,
}

/// What the tap sees: every frame put on the wire (after faults), with its time (the
/// sender's stamp, as every receiver sees it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TappedFrame {
    pub at: Instant,
    /// The sending port; `None` for error frames injected by the bus.
    pub from: Option<PortId>,
    pub frame: Frame,
}

/// A handle on a simulated bus. Cheap to clone; all clones are the same bus.
#[derive(Clone)]
pub struct SimBus {
    inner: Arc<BusInner>,
}

struct BusInner {
    /// Priority-inheriting: the stop thread sends through it (see pi_mutex.rs).
    state: PiMutex<BusState>,
    counters: Counters,
    tap: broadcast::Sender<TappedFrame>,
    queue_capacity: usize,
}

#[derive(Default)]
struct Counters {
    sent: AtomicU64,
    delivered: AtomicU64,
    dropped: AtomicU64,
    corrupted: AtomicU64,
    overruns: AtomicU64,
    refused: AtomicU64,
    unplugged_sends: AtomicU64,
}

struct BusState {
    ports: Vec<PortSlot>,
    next_port: u32,
    faults: Faults,
    drop_next: u32,
    bus_off: bool,
    prng: SplitMix64,
    /// Feeds the delay line task, spawned on the first delayed frame.
    delay_line: Option<mpsc::UnboundedSender<DelayedFrame>>,
    /// The time each held [`BusClock`] has reached.
    clocks: Vec<(u64, Instant)>,
    next_clock: u64,
}

struct PortSlot {
    id: PortId,
    name: String,
    tx: mpsc::Sender<Received>,
    plugged: bool,
}

struct DelayedFrame {
    /// Delivery time, and the frame's stamp: a receiver sees it then.
    due: Instant,
    from: Option<PortId>,
    frame: Frame,
}

impl Default for SimBus {
    fn default() -> Self {
        SimBus::new()
    }
}

impl std::fmt::Debug for SimBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let st = self.inner.lock();
        f.debug_struct("SimBus")
            .field(
                "ports",
                &st.ports.iter().map(|p| &p.name).collect::<Vec<_>>(),
            )
            .field("faults", &st.faults)
            .field("bus_off", &st.bus_off)
            .finish()
    }
}

impl SimBus {
    pub fn new() -> SimBus {
        SimBus::with_options(DEFAULT_SEED, DEFAULT_QUEUE_CAPACITY)
    }

    /// A bus whose fault PRNG starts from `seed` and whose ports hold up to
    /// `queue_capacity` unread frames each.
    pub fn with_options(seed: u64, queue_capacity: usize) -> SimBus {
        let (tap, _) = broadcast::channel(TAP_CAPACITY);
        SimBus {
            inner: Arc::new(BusInner {
                state: PiMutex::new(BusState {
                    ports: Vec::new(),
                    next_port: 0,
                    faults: Faults::default(),
                    drop_next: 0,
                    bus_off: false,
                    prng: SplitMix64::new(seed),
                    delay_line: None,
                    clocks: Vec::new(),
                    next_clock: 0,
                }),
                counters: Counters::default(),
                tap,
                queue_capacity: queue_capacity.max(1),
            }),
        }
    }

    /// Connect a new node to the bus. `name` is for messages (`sim:name` is its URI).
    pub fn connect(&self, name: &str) -> SimPort {
        let (tx, rx) = mpsc::channel(self.inner.queue_capacity);
        let mut st = self.inner.lock();
        let id = PortId(st.next_port);
        st.next_port += 1;
        st.ports.push(PortSlot {
            id,
            name: name.to_owned(),
            tx,
            plugged: true,
        });
        drop(st);
        SimPort {
            bus: self.inner.clone(),
            id,
            uri: format!("sim:{name}"),
            rx: tokio::sync::Mutex::new(rx),
        }
    }

    /// The id of the first connected port with this name.
    pub fn find_port(&self, name: &str) -> Option<PortId> {
        self.inner
            .lock()
            .ports
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.id)
    }

    /// Replace the fault settings.
    pub fn set_faults(&self, faults: Faults) {
        self.inner.lock().faults = faults;
    }

    pub fn faults(&self) -> Faults {
        self.inner.lock().faults.clone()
    }

    pub fn set_drop_fraction(&self, fraction: f64) {
        self.inner.lock().faults.drop_fraction = fraction;
    }

    pub fn set_corrupt_fraction(&self, fraction: f64) {
        self.inner.lock().faults.corrupt_fraction = fraction;
    }

    pub fn set_delay(&self, delay: Duration) {
        self.inner.lock().faults.delay = delay;
    }

    /// Lose exactly the next `n` frames (within the fault id range, if set):
    /// for tests that need one precise loss rather than a fraction.
    pub fn drop_next(&self, n: u32) {
        self.inner.lock().drop_next = n;
    }

    /// Bus-off: every send fails with [`TransportError::BusOff`] until cleared.
    /// Entering bus-off delivers `Frame::error(CanError::BusOff)` to every plugged port.
    pub fn set_bus_off(&self, off: bool) {
        let entered = {
            let mut st = self.inner.lock();
            let entered = off && !st.bus_off;
            st.bus_off = off;
            entered
        };
        if entered {
            self.inject_error(CanError::BusOff);
        }
    }

    pub fn is_bus_off(&self) -> bool {
        self.inner.lock().bus_off
    }

    /// Deliver an error frame (error passive, warning, no ack...) to every plugged
    /// port, as if each controller reported it.
    pub fn inject_error(&self, err: CanError) {
        let st = self.inner.lock();
        self.inner
            .deliver(&st, None, Frame::error(err), Instant::now());
    }

    /// Error passive: every controller reports it; frames still flow.
    pub fn set_error_passive(&self) {
        self.inject_error(CanError::ErrorPassive);
    }

    /// Disconnect a node: its frames are neither sent nor received until replugged.
    /// Returns false if no such port.
    pub fn unplug(&self, port: PortId) -> bool {
        self.set_plugged(port, false)
    }

    pub fn replug(&self, port: PortId) -> bool {
        self.set_plugged(port, true)
    }

    fn set_plugged(&self, port: PortId, plugged: bool) -> bool {
        let mut st = self.inner.lock();
        match st.ports.iter_mut().find(|p| p.id == port) {
            Some(slot) => {
                slot.plugged = plugged;
                true
            }
            None => false,
        }
    }

    pub fn counters(&self) -> BusCounters {
        let c = &self.inner.counters;
        BusCounters {
            sent: c.sent.load(Ordering::Relaxed),
            delivered: c.delivered.load(Ordering::Relaxed),
            dropped: c.dropped.load(Ordering::Relaxed),
            corrupted: c.corrupted.load(Ordering::Relaxed),
            overruns: c.overruns.load(Ordering::Relaxed),
            refused: c.refused.load(Ordering::Relaxed),
            unplugged_sends: c.unplugged_sends.load(Ordering::Relaxed),
        }
    }

    /// Every frame that goes on the wire from now on, with its time: for recorders.
    pub fn tap(&self) -> broadcast::Receiver<TappedFrame> {
        self.inner.tap.subscribe()
    }

    /// A clock for a simulated node that stamps its frames with the time they were due:
    /// until it is dropped, the bus time is never later than the time it has reached
    /// (starting at `at`).
    pub fn hold_clock(&self, at: Instant) -> BusClock {
        let mut st = self.inner.lock();
        let id = st.next_clock;
        st.next_clock += 1;
        st.clocks.push((id, at));
        BusClock {
            bus: Arc::downgrade(&self.inner),
            id,
        }
    }

    /// The bus time: now, or the earliest time a held [`BusClock`] has reached.
    pub fn bus_time(&self) -> Instant {
        self.inner.bus_time()
    }
}

/// A simulated node's hold on the bus time (see [`SimBus::hold_clock`]). Dropping it
/// lets the bus time run with the clock again.
#[derive(Debug)]
pub struct BusClock {
    bus: Weak<BusInner>,
    id: u64,
}

impl BusClock {
    /// Everything this node had to send up to `to` is on the bus.
    pub fn advance(&self, to: Instant) {
        let Some(bus) = self.bus.upgrade() else {
            return;
        };
        let mut st = bus.lock();
        if let Some(c) = st.clocks.iter_mut().find(|c| c.0 == self.id) {
            c.1 = c.1.max(to);
        }
    }
}

impl Drop for BusClock {
    fn drop(&mut self) {
        if let Some(bus) = self.bus.upgrade() {
            bus.lock().clocks.retain(|c| c.0 != self.id);
        }
    }
}

impl BusInner {
    fn lock(&self) -> PiGuard<'_, BusState> {
        // A panic while holding this lock cannot leave the state half-updated in a
        // way that matters to a simulation; the guard unlocks while unwinding.
        self.state.lock()
    }

    fn bus_time(&self) -> Instant {
        let now = Instant::now();
        let st = self.lock();
        st.clocks.iter().map(|c| c.1).fold(now, Instant::min)
    }

    fn send_from(
        self: &Arc<Self>,
        from: PortId,
        uri: &str,
        frame: Frame,
        at: Instant,
    ) -> Result<(), TransportError> {
        if let FrameKind::Error(_) = frame.kind() {
            return Err(TransportError::Unsendable {
                uri: uri.to_owned(),
                frame,
                reason: "error frames are generated by controllers, not sent",
            });
        }
        let mut st = self.lock();
        if st.bus_off {
            self.counters.refused.fetch_add(1, Ordering::Relaxed);
            return Err(TransportError::BusOff {
                uri: uri.to_owned(),
            });
        }
        self.counters.sent.fetch_add(1, Ordering::Relaxed);
        if !st.ports.iter().any(|p| p.id == from && p.plugged) {
            self.counters
                .unplugged_sends
                .fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        let mut frame = frame;
        let in_scope = st
            .faults
            .ids
            .as_ref()
            .is_none_or(|r| r.contains(&frame.id()));
        if in_scope {
            if st.drop_next > 0 {
                st.drop_next -= 1;
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                return Ok(());
            }
            let drop_fraction = st.faults.drop_fraction;
            if st.prng.chance(drop_fraction) {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                return Ok(());
            }
            let corrupt_fraction = st.faults.corrupt_fraction;
            if !frame.payload().is_empty() && st.prng.chance(corrupt_fraction) {
                let bit = (st.prng.next_u64() % (frame.len() as u64 * 8)) as usize;
                frame = frame.with_bit_flipped(bit);
                self.counters.corrupted.fetch_add(1, Ordering::Relaxed);
            }
        }
        let delay = if in_scope {
            st.faults.delay
        } else {
            Duration::ZERO
        };
        if delay.is_zero() && st.delay_line.is_none() {
            self.deliver(&st, Some(from), frame, at);
            return Ok(());
        }
        // Once a delay line exists, every frame goes through it so order is kept
        // even when the delay is later set back to zero.
        let line = match &st.delay_line {
            Some(line) if !line.is_closed() => line.clone(),
            _ => match spawn_delay_line(Arc::downgrade(self)) {
                Some(line) => {
                    st.delay_line = Some(line.clone());
                    line
                }
                None => {
                    // No tokio runtime to time the delay: deliver now rather than panic.
                    self.deliver(&st, Some(from), frame, at);
                    return Ok(());
                }
            },
        };
        drop(st);
        let _ = line.send(DelayedFrame {
            due: at.max(Instant::now()) + delay,
            from: Some(from),
            frame,
        });
        Ok(())
    }

    /// Put a frame in the queue of every plugged port but the sender.
    fn deliver(&self, st: &BusState, from: Option<PortId>, frame: Frame, at: Instant) {
        if from.is_some_and(|id| !st.ports.iter().any(|p| p.id == id && p.plugged)) {
            // Unplugged while the frame was in the delay line.
            return;
        }
        for slot in st.ports.iter().filter(|p| p.plugged && Some(p.id) != from) {
            match slot.tx.try_send(Received { frame, at }) {
                Ok(()) => {
                    self.counters.delivered.fetch_add(1, Ordering::Relaxed);
                }
                Err(mpsc::error::TrySendError::Full(_)) => {
                    self.counters.overruns.fetch_add(1, Ordering::Relaxed);
                }
                // The port is being dropped; its slot goes with it.
                Err(mpsc::error::TrySendError::Closed(_)) => {}
            }
        }
        if self.tap.receiver_count() > 0 {
            let _ = self.tap.send(TappedFrame { at, from, frame });
        }
    }
}

/// The task that releases delayed frames in send order at their due time. It
/// holds the bus weakly so that dropping every handle ends it.
fn spawn_delay_line(bus: Weak<BusInner>) -> Option<mpsc::UnboundedSender<DelayedFrame>> {
    let runtime = tokio::runtime::Handle::try_current().ok()?;
    let (tx, mut rx) = mpsc::unbounded_channel::<DelayedFrame>();
    runtime.spawn(async move {
        while let Some(d) = rx.recv().await {
            tokio::time::sleep_until(d.due).await;
            let Some(bus) = bus.upgrade() else { return };
            let st = bus.lock();
            bus.deliver(&st, d.from, d.frame, d.due);
        }
    });
    Some(tx)
}

/// One node's connection to a [`SimBus`]. Dropping it disconnects the node.
pub struct SimPort {
    bus: Arc<BusInner>,
    id: PortId,
    uri: String,
    rx: tokio::sync::Mutex<mpsc::Receiver<Received>>,
}

impl std::fmt::Debug for SimPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimPort")
            .field("id", &self.id)
            .field("uri", &self.uri)
            .finish()
    }
}

impl SimPort {
    pub fn id(&self) -> PortId {
        self.id
    }

    /// A handle on the bus this port is connected to.
    pub fn bus(&self) -> SimBus {
        SimBus {
            inner: self.bus.clone(),
        }
    }

    /// Send without awaiting, stamped now: the simulated bus never blocks a sender.
    pub fn send_now(&self, frame: Frame) -> Result<(), TransportError> {
        self.bus
            .send_from(self.id, &self.uri, frame, Instant::now())
    }

    /// Send stamped `at`: a simulated node that keeps its own time stamps what it
    /// produces with the time it was due, however late its task got round to it.
    pub fn send_at(&self, frame: Frame, at: Instant) -> Result<(), TransportError> {
        self.bus.send_from(self.id, &self.uri, frame, at)
    }

    /// A frame already queued for this port, if any (for polling simulated drives).
    /// Returns `None` while another task is inside `recv`.
    pub fn try_recv(&self) -> Option<Frame> {
        self.try_recv_stamped().map(|r| r.frame)
    }

    /// [`try_recv`](Self::try_recv) with the frame's stamp.
    pub fn try_recv_stamped(&self) -> Option<Received> {
        self.rx.try_lock().ok()?.try_recv().ok()
    }
}

/// The stop thread's path onto the simulated bus: a direct send, no runtime involved.
struct SimDirect {
    bus: Arc<BusInner>,
    id: PortId,
    uri: String,
    /// The runtime the bus lives on: its clock stamps the frame (paused in tests).
    runtime: Option<tokio::runtime::Handle>,
}

impl DirectSend for SimDirect {
    fn send_direct(&self, frame: Frame) -> Result<(), TransportError> {
        let _clock = self.runtime.as_ref().map(|r| r.enter());
        self.bus
            .send_from(self.id, &self.uri, frame, Instant::now())
    }

    fn now(&self) -> Instant {
        let _clock = self.runtime.as_ref().map(|r| r.enter());
        Instant::now()
    }
}

impl Drop for SimPort {
    fn drop(&mut self) {
        let mut st = self.bus.lock();
        st.ports.retain(|p| p.id != self.id);
    }
}

impl CanTransport for SimPort {
    fn send(&self, frame: Frame) -> BoxFuture<'_, Result<(), TransportError>> {
        let result = self.send_now(frame);
        Box::pin(async move { result })
    }

    fn recv(&self) -> BoxFuture<'_, Result<Received, TransportError>> {
        Box::pin(async move {
            // The sender lives in the bus slot, which exists as long as this port.
            self.rx
                .lock()
                .await
                .recv()
                .await
                .ok_or_else(|| TransportError::Disconnected {
                    uri: self.uri.clone(),
                    reason: "simulated bus closed".into(),
                })
        })
    }

    fn uri(&self) -> &str {
        &self.uri
    }

    fn bus_time(&self) -> Instant {
        self.bus.bus_time()
    }

    fn direct_sender(&self) -> Option<Arc<dyn DirectSend>> {
        Some(Arc::new(SimDirect {
            bus: self.bus.clone(),
            id: self.id,
            uri: self.uri.clone(),
            runtime: tokio::runtime::Handle::try_current().ok(),
        }))
    }
}

mod pi_mutex;

#[cfg(test)]
mod tests;
