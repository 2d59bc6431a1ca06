//! An idealised EPOS2 on the simulated bus, for the rig's own tests and benches: it
//! follows every setpoint exactly (no dynamics; current 0 unless set), speaks the
//! subset of CANopen the rig uses (NMT, heartbeat, permissive expedited SDO server,
//! the rig's PDO layout, CiA 402, homing, profile velocity, IPM with PVT records) and
//! takes injected faults. The full simulated rig lives in `sim`; this is a test double.

use std::collections::{HashMap, VecDeque};
use std::time::Duration;

use tokio::sync::mpsc;
use tokio::time::Instant;

use crate::can::{CanTransport, Frame, SimBus, SimPort};
use crate::canopen::NodeId;
use crate::canopen::cia402::{DriveStateMachine, State};
use crate::canopen::emcy::{Emergency, codes, error_register};
use crate::canopen::epos::PvtRecord;
use crate::canopen::nmt::{NmtCommand, NmtRequest, NmtState};

/// What a test can do to a running fake drive.
#[derive(Clone, Debug)]
pub enum FakeFault {
    /// Send this EMCY and go to fault.
    Emcy(u16),
    /// Stop sending heartbeats (the drive keeps working otherwise).
    SilenceHeartbeat,
    /// The motor stops following: position freezes, so the following error grows.
    Stall,
    /// Report this motor current (mA) from now on.
    Current(i16),
}

/// Options of one fake drive.
#[derive(Clone, Debug)]
pub struct FakeOptions {
    pub vendor_id: u32,
    pub qc_per_motor_rev: f64,
    /// Homing takes this long.
    pub homing_time: Duration,
    /// Boot-up at spawn (as after power-on); otherwise only after an NMT reset.
    pub boot_at_spawn: bool,
}

impl Default for FakeOptions {
    fn default() -> Self {
        FakeOptions {
            vendor_id: crate::canopen::epos::MAXON_VENDOR_ID,
            qc_per_motor_rev: 4096.0,
            homing_time: Duration::from_millis(20),
            boot_at_spawn: false,
        }
    }
}

/// The handle of a spawned fake drive; dropping it ends the drive.
pub struct FakeDrive {
    tx: mpsc::UnboundedSender<FakeFault>,
    pub node: u8,
}

impl FakeDrive {
    pub fn inject(&self, f: FakeFault) {
        let _ = self.tx.send(f);
    }
}

/// Spawns fake drives for nodes `nodes` on `bus`, each on its own port `drive<N>`.
pub fn spawn_fake_drives(bus: &SimBus, nodes: &[u8], opts: &FakeOptions) -> Vec<FakeDrive> {
    nodes
        .iter()
        .map(|&n| spawn_fake_drive(bus, n, opts.clone()))
        .collect()
}

pub fn spawn_fake_drive(bus: &SimBus, node: u8, opts: FakeOptions) -> FakeDrive {
    let port = bus.connect(&format!("drive{node}"));
    let (tx, rx) = mpsc::unbounded_channel();
    let drive = Drive::new(port, node, opts);
    tokio::spawn(drive.run(rx));
    FakeDrive { tx, node }
}

struct Drive {
    port: SimPort,
    node: u8,
    opts: FakeOptions,
    clock: Instant,
    nmt: NmtState,
    hb_period: Duration,
    hb_next: Duration,
    silent: bool,
    sm: DriveStateMachine,
    mode: i8,
    od: HashMap<(u16, u8), Vec<u8>>,
    position_qc: f64,
    demand_qc: f64,
    current_ma: i16,
    stalled: bool,
    fe_window_qc: f64,
    following_error: bool,
    // IPM
    buffer: VecDeque<PvtRecord>,
    buffer_enabled: bool,
    ip_active: bool,
    seg_start: Duration,
    buffer_error: u16,
    target_reached: bool,
    // homing
    homing_done_at: Option<Duration>,
    homing_attained: bool,
    // profile velocity
    velocity_rpm: f64,
    halted: bool,
    last_t: Duration,
    last_tpdo1: Option<[u8; 4]>,
}

fn hermite(p0: f64, v0: f64, p1: f64, v1: f64, h: f64, s: f64) -> f64 {
    let (s2, s3) = (s * s, s * s * s);
    (2.0 * s3 - 3.0 * s2 + 1.0) * p0
        + (s3 - 2.0 * s2 + s) * v0 * h
        + (-2.0 * s3 + 3.0 * s2) * p1
        + (s3 - s2) * v1 * h
}

impl Drive {
    fn new(port: SimPort, node: u8, opts: FakeOptions) -> Drive {
        Drive {
            port,
            node,
            opts,
            clock: Instant::now(),
            nmt: NmtState::BootUp,
            hb_period: Duration::ZERO,
            hb_next: Duration::ZERO,
            silent: false,
            sm: DriveStateMachine::new(),
            mode: 0,
            od: HashMap::new(),
            position_qc: 0.0,
            demand_qc: 0.0,
            current_ma: 0,
            stalled: false,
            fe_window_qc: f64::INFINITY,
            following_error: false,
            buffer: VecDeque::new(),
            buffer_enabled: false,
            ip_active: false,
            seg_start: Duration::ZERO,
            buffer_error: 0,
            target_reached: false,
            homing_done_at: None,
            homing_attained: false,
            velocity_rpm: 0.0,
            halted: false,
            last_t: Duration::ZERO,
            last_tpdo1: None,
        }
    }

    fn now(&self) -> Duration {
        self.clock.elapsed()
    }

    fn send(&self, f: Frame) {
        let _ = self.port.send_now(f);
    }

    fn boot(&mut self) {
        self.nmt = NmtState::PreOperational;
        self.hb_period = Duration::ZERO;
        self.sm.init_complete();
        self.last_tpdo1 = None;
        self.send(Frame::data(0x700 + u16::from(self.node), &[0x00]));
    }

    async fn run(mut self, mut faults: mpsc::UnboundedReceiver<FakeFault>) {
        if self.opts.boot_at_spawn {
            self.boot();
        }
        loop {
            let wake = if self.hb_period.is_zero() || self.silent {
                self.now() + Duration::from_secs(3600)
            } else {
                self.hb_next
            };
            tokio::select! {
                r = self.port.recv() => match r {
                    Ok(f) => self.on_frame(f),
                    Err(_) => return,
                },
                f = faults.recv() => match f {
                    Some(f) => self.on_fault(f),
                    None => return,
                },
                _ = tokio::time::sleep_until(self.clock + wake) => {}
            }
            let now = self.now();
            if !self.hb_period.is_zero() && !self.silent && now >= self.hb_next {
                self.hb_next = now + self.hb_period;
                let b = self.nmt.heartbeat_byte();
                self.send(Frame::data(0x700 + u16::from(self.node), &[b]));
            }
            self.advance(now);
            self.report_status();
        }
    }

    fn on_fault(&mut self, f: FakeFault) {
        match f {
            FakeFault::Emcy(code) => self.fault(code),
            FakeFault::SilenceHeartbeat => self.silent = true,
            FakeFault::Stall => self.stalled = true,
            FakeFault::Current(ma) => self.current_ma = ma,
        }
    }

    fn fault(&mut self, code: u16) {
        let node = NodeId::new(self.node).expect("valid node");
        self.send(Emergency::new(node, code, error_register::GENERIC).to_frame());
        self.sm.fault();
        self.sm.fault_reaction_complete();
        self.ip_active = false;
        self.velocity_rpm = 0.0;
    }

    fn on_frame(&mut self, f: Frame) {
        let id = f.id();
        let me = u16::from(self.node);
        let p = f.payload();
        if id == 0x000 {
            if let Ok(req) = NmtRequest::parse(&f)
                && req
                    .target
                    .addresses(NodeId::new(self.node).expect("valid node"))
            {
                match req.command {
                    NmtCommand::ResetCommunication | NmtCommand::ResetNode => self.boot(),
                    NmtCommand::Start => self.nmt = NmtState::Operational,
                    NmtCommand::Stop => self.nmt = NmtState::Stopped,
                    NmtCommand::EnterPreOperational => self.nmt = NmtState::PreOperational,
                }
            }
            return;
        }
        if self.nmt == NmtState::BootUp {
            return;
        }
        let now = self.now();
        if id == 0x600 + me {
            self.on_sdo(p);
            return;
        }
        if self.nmt != NmtState::Operational {
            return;
        }
        self.advance(now);
        if id == 0x080 {
            self.report_status();
            let mut b = [0u8; 6];
            b[..4].copy_from_slice(&(self.position_qc.round() as i32).to_le_bytes());
            b[4..].copy_from_slice(&self.current_ma.to_le_bytes());
            self.send(Frame::data(0x280 + me, &b));
        } else if id == 0x200 + me && p.len() == 3 {
            self.mode = p[0] as i8;
            let word = u16::from_le_bytes([p[1], p[2]]);
            let applied = self.sm.apply_controlword(word);
            if applied.to == State::QuickStopActive {
                self.velocity_rpm = 0.0;
                self.ip_active = false;
                self.sm.quick_stop_complete();
            }
            if !self.sm.is_power_enabled() {
                self.ip_active = false;
                self.velocity_rpm = 0.0;
                self.homing_done_at = None;
            }
            if applied.to == State::SwitchOnDisabled && applied.rising & 0x80 != 0 {
                self.buffer_error = 0;
                self.following_error = false;
                let node = NodeId::new(self.node).expect("valid node");
                self.send(Emergency::new(node, codes::RESET, 0).to_frame());
            }
            self.halted = word & 0x0100 != 0;
            let enabled = self.sm.state() == State::OperationEnabled;
            let bit4_rise = applied.rising & 0x10 != 0;
            match self.mode {
                6 if enabled && bit4_rise => {
                    self.homing_attained = false;
                    self.homing_done_at = Some(now + self.opts.homing_time);
                }
                7 if enabled && bit4_rise && self.buffer_enabled => {
                    self.ip_active = true;
                    self.target_reached = false;
                    self.seg_start = now;
                    self.demand_qc = self.position_qc;
                }
                7 if word & 0x10 == 0 => self.ip_active = false,
                _ => {}
            }
        } else if id == 0x300 + me && p.len() == 8 {
            if let Ok(r) = PvtRecord::from_bytes(p)
                && self.buffer_enabled
            {
                if self.buffer.len() >= 64 {
                    self.buffer_error |= 1 << 9;
                } else {
                    self.buffer.push_back(r);
                }
            }
        } else if id == 0x400 + me && p.len() == 4 {
            self.velocity_rpm = f64::from(i32::from_le_bytes([p[0], p[1], p[2], p[3]]));
        }
    }

    fn on_sdo(&mut self, p: &[u8]) {
        if p.len() != 8 {
            return;
        }
        let index = u16::from_le_bytes([p[1], p[2]]);
        let sub = p[3];
        let tx = 0x580 + u16::from(self.node);
        let mut r = [0u8; 8];
        r[1..4].copy_from_slice(&p[1..4]);
        match p[0] {
            0x40 => {
                let v: Vec<u8> = match (index, sub) {
                    (0x1018, 1) => self.opts.vendor_id.to_le_bytes().to_vec(),
                    (0x6041, 0) => self.statusword().to_le_bytes().to_vec(),
                    (0x6064, 0) => (self.position_qc.round() as i32).to_le_bytes().to_vec(),
                    _ => self.od.get(&(index, sub)).cloned().unwrap_or(vec![0; 4]),
                };
                let n = v.len().min(4);
                r[0] = 0x43 | (((4 - n) as u8) << 2);
                r[4..4 + n].copy_from_slice(&v[..n]);
            }
            cmd if cmd & 0xE3 == 0x23 => {
                let n = 4 - usize::from((cmd >> 2) & 3);
                let data = p[4..4 + n].to_vec();
                self.on_write(index, sub, &data);
                self.od.insert((index, sub), data);
                r[0] = 0x60;
            }
            _ => {
                r[0] = 0x80;
                r[4..].copy_from_slice(&0x0504_0001u32.to_le_bytes());
            }
        }
        self.send(Frame::data(tx, &r));
    }

    fn on_write(&mut self, index: u16, sub: u8, d: &[u8]) {
        let u = |d: &[u8]| {
            let mut b = [0u8; 4];
            b[..d.len().min(4)].copy_from_slice(&d[..d.len().min(4)]);
            u32::from_le_bytes(b)
        };
        match (index, sub) {
            (0x1017, 0) => {
                self.hb_period = Duration::from_millis(u64::from(u(d)));
                self.hb_next = self.now();
            }
            (0x6065, 0) => self.fe_window_qc = f64::from(u(d)),
            (0x60C4, 6) => {
                if d.first() == Some(&0) {
                    self.buffer.clear();
                    self.buffer_enabled = false;
                    self.ip_active = false;
                    self.buffer_error = 0;
                } else {
                    self.buffer_enabled = true;
                }
            }
            _ => {}
        }
    }

    fn advance(&mut self, now: Duration) {
        let dt = now.saturating_sub(self.last_t);
        self.last_t = now;
        if self.sm.state() != State::OperationEnabled {
            return;
        }
        if let Some(t) = self.homing_done_at
            && now >= t
        {
            self.homing_done_at = None;
            self.homing_attained = true;
            let hp = self.od.get(&(0x2081, 0)).map_or(0, |v| {
                let mut b = [0u8; 4];
                b[..v.len().min(4)].copy_from_slice(&v[..v.len().min(4)]);
                i32::from_le_bytes(b)
            });
            self.position_qc = f64::from(hp);
        }
        let qc_per_ms = self.opts.qc_per_motor_rev / 60_000.0;
        if self.mode == 3 && !self.halted && !self.stalled {
            self.position_qc += self.velocity_rpm * qc_per_ms * dt.as_secs_f64() * 1000.0;
        }
        if self.mode == 7 && self.ip_active && !self.halted {
            self.advance_ipm(now, qc_per_ms);
            if !self.stalled {
                self.position_qc = self.demand_qc;
            }
            if (self.demand_qc - self.position_qc).abs() > self.fe_window_qc
                && !self.following_error
            {
                self.following_error = true;
                self.fault(codes::FOLLOWING_ERROR);
            }
        }
    }

    fn advance_ipm(&mut self, now: Duration, qc_per_ms: f64) {
        loop {
            let Some(&r0) = self.buffer.front() else {
                self.underflow();
                return;
            };
            if r0.time_ms() == 0 {
                self.demand_qc = f64::from(r0.position_qc());
                self.target_reached = true;
                return;
            }
            let Some(&r1) = self.buffer.get(1) else {
                self.underflow();
                return;
            };
            let h = f64::from(r0.time_ms());
            let t = (now.saturating_sub(self.seg_start)).as_secs_f64() * 1000.0;
            if t < h {
                self.demand_qc = hermite(
                    f64::from(r0.position_qc()),
                    f64::from(r0.velocity_rpm()) * qc_per_ms,
                    f64::from(r1.position_qc()),
                    f64::from(r1.velocity_rpm()) * qc_per_ms,
                    h,
                    t / h,
                );
                return;
            }
            self.seg_start += Duration::from_millis(u64::from(r0.time_ms()));
            self.buffer.pop_front();
        }
    }

    fn underflow(&mut self) {
        self.buffer_error |= 1 << 8;
        self.fault(codes::IPM_BUFFER);
    }

    fn statusword(&self) -> u16 {
        let mut extra = 0x0200; // remote
        if self.sm.is_power_enabled() {
            extra |= 0x0010;
        }
        match self.mode {
            6 if self.homing_attained => extra |= 0x1400,
            7 => {
                if self.ip_active {
                    extra |= 0x1000;
                }
                if self.target_reached {
                    extra |= 0x0400;
                }
                if self.following_error {
                    extra |= 0x2000;
                }
            }
            _ => {}
        }
        self.sm.statusword(extra)
    }

    fn buffer_status(&self) -> u16 {
        let mut b = self.buffer_error;
        if self.buffer_enabled {
            b |= 1 << 14;
        }
        if self.ip_active {
            b |= 1 << 15;
        }
        if self.buffer_enabled && self.buffer.len() < 4 {
            b |= 1;
        }
        if self.buffer.len() >= 60 {
            b |= 2;
        }
        b
    }

    /// TPDO1 (statusword + buffer status) whenever either changes.
    fn report_status(&mut self) {
        if self.nmt != NmtState::Operational {
            return;
        }
        let sw = self.statusword().to_le_bytes();
        let bs = self.buffer_status().to_le_bytes();
        let b = [sw[0], sw[1], bs[0], bs[1]];
        if self.last_tpdo1 != Some(b) {
            self.last_tpdo1 = Some(b);
            self.send(Frame::data(0x180 + u16::from(self.node), &b));
        }
    }
}
