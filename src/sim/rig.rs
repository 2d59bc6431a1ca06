//! The simulated rig: the profile's six drives on a simulated bus, ticked with the
//! manipulator by one tokio task.
//!
//! The rig keeps its own time honestly under load: tick k lives at `start + k * tick`,
//! whenever the task gets round to it. A late tick handles only the frames stamped up to
//! its time and stamps what the drives produce with that time (a burst after a stall
//! catches up tick by tick), and the rig holds the bus clock at the time it has reached,
//! so no master judges a stretch of time the drives have not yet lived.

use super::drive::{DriveConfig, InjectedFault, SimDrive};
use super::plant::{AxisScale, Plant};
use crate::can::{BusClock, Received, SimBus, SimPort};
use crate::canopen::NodeId;
use crate::canopen::cia402::State;
use crate::canopen::nmt::NmtState;
use crate::model::{
    DeltaRates, ForwardError, Manipulator, PoseRates, UnlockSet, Workspace, inverse_kinematics,
};
use crate::profile::{AxisKind, Profile};
use std::f64::consts::PI;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::task::JoinHandle;
use tokio::time::{Instant, MissedTickBehavior};

/// Whether the drives move the manipulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mechanism {
    /// The motors drive the arms and carriages of the closed chains: the plant gives each
    /// its current, and joints driven where the chains cannot assemble jam.
    Attached,
    /// The links are off (the drives on a test bench): each motor turns its own axis alone,
    /// draws no load current (unless forced), nothing can bind and there is no platform.
    Detached,
}

/// How the simulated rig starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Prismatic axes that move the manipulator; the others stand at the profile's
    /// locked delta whatever their drive does.
    pub unlocked: UnlockSet,
    /// Platform pose at power-on; the revolute joints start at its inverse kinematics.
    pub start_pose: [f64; 3],
    /// Prismatic axes at power-on, m.
    pub start_delta_m: [f64; 3],
    /// The tick of drives and plant.
    pub tick: Duration,
    /// Position-loop bandwidth, Hz.
    pub bandwidth_hz: f64,
    pub mechanism: Mechanism,
}

impl SimOptions {
    /// All prismatic axes unlocked, at the profile's locked delta; the platform at the
    /// start of the paper's line (-0.0208, 0.1182, 0); 1 ms tick; the loops at the profile's
    /// `motor.position_loop_bandwidth_hz` (default 60 Hz); the mechanism attached.
    pub fn from_profile(profile: &Profile) -> SimOptions {
        SimOptions {
            unlocked: UnlockSet::from_chains(&[1, 2, 3]).expect("chains 1-3"),
            start_pose: [-0.0208, 0.1182, 0.0],
            start_delta_m: profile.geometry.locked_delta_m,
            tick: Duration::from_millis(1),
            bandwidth_hz: profile.motor.position_loop_bandwidth_hz,
            mechanism: Mechanism::Attached,
        }
    }
}

/// One joint as the simulated rig sees it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointSample {
    /// rad or m (model sense).
    pub pos: f64,
    pub vel: f64,
    pub acc: f64,
    /// The model's torque at the actual motion (N.m; at the screw for prismatic axes).
    pub torque_nm: f64,
    /// The current the drive reports (A, motor sense), noise included.
    pub current_a: f64,
    /// The averaged current the drive reports (A): two 5 ms first-order stages.
    pub current_avg_a: f64,
}

struct Slot {
    drive: SimDrive,
    port: SimPort,
    /// A frame received stamped later than the tick that found it: for a later tick.
    early: Option<Received>,
    /// Joint index: theta1..3 = 0..2, delta1..3 = 3..5.
    joint: usize,
    scale: AxisScale,
}

struct Inner {
    slots: Vec<Slot>,
    plant: Plant,
    mechanism: Mechanism,
    start: Instant,
    /// Ticks lived: the rig's time is `start + ticks * tick`.
    ticks: u64,
    /// The rig's hold on the bus time (none once shut down).
    clock: Option<BusClock>,
    /// Motor torque per A of motor current, times the gear ratio: N.m of joint per A.
    torque_per_a: f64,
    noise: f64,
    rng: u64,
    joints: [JointSample; 6],
    /// Physical motor positions (qc, slot order) after the last tick, if the chains
    /// assembled there: where a jam holds the motors.
    assembled_qc: Option<Vec<f64>>,
    /// While the mechanism binds: per slot, whether the jam stalled it (a drive stalled
    /// before the jam stays stalled when the jam is released).
    jam: Option<Vec<bool>>,
    /// Jam onsets since spawn.
    jam_count: u64,
}

/// The simulated rig. Dropping it (or [`shutdown`](Self::shutdown)) stops its task.
pub struct SimRig {
    inner: Arc<Mutex<Inner>>,
    task: Option<JoinHandle<()>>,
    nodes: Vec<NodeId>,
}

/// A handle on one simulated drive, for fault injection and inspection.
#[derive(Clone)]
pub struct DriveHandle {
    inner: Arc<Mutex<Inner>>,
    slot: usize,
}

fn lock(inner: &Mutex<Inner>) -> MutexGuard<'_, Inner> {
    // A panic in a tick leaves nothing half-done that matters to a simulation.
    inner.lock().unwrap_or_else(|e| e.into_inner())
}

impl SimRig {
    /// Spawns the rig of `profile` on `bus` with [`SimOptions::from_profile`].
    pub fn spawn(profile: &Profile, bus: &SimBus) -> SimRig {
        SimRig::spawn_with(profile, bus, SimOptions::from_profile(profile))
    }

    /// Spawns the drives (node ids and EPOS2/EPOS4 from the profile's axes) and the tick
    /// task on the current tokio runtime. The drives send their boot-up messages on the
    /// first tick.
    pub fn spawn_with(profile: &Profile, bus: &SimBus, opts: SimOptions) -> SimRig {
        let m = Manipulator::new(profile, opts.unlocked);
        let mut ws = Workspace::new();
        let pose = PoseRates {
            x: opts.start_pose,
            ..PoseRates::default()
        };
        let d = DeltaRates {
            delta_m: opts.start_delta_m,
            ..DeltaRates::default()
        };
        // An unreachable start pose leaves the arms at 0; the plant then reports no pose.
        let theta0: [f64; 3] = match inverse_kinematics(&m, &pose, &d, &mut ws) {
            Ok(()) => std::array::from_fn(|i| ws.chains[i].theta_rad()),
            Err(_) => [0.0; 3],
        };
        let mut slots = Vec::new();
        let mut nodes = Vec::new();
        for axis in &profile.axis {
            let Ok(node) = NodeId::new(axis.node_id) else {
                continue;
            };
            let chain = usize::from(axis.chain.clamp(1, 3)) - 1;
            let scale = AxisScale::new(profile, axis.kind, axis.direction);
            let (joint, start, ends, window, hard) = match axis.kind {
                AxisKind::Revolute => (
                    chain,
                    theta0[chain],
                    [-PI, PI],
                    profile.limits.following_error_rad,
                    false,
                ),
                AxisKind::Prismatic => (
                    3 + chain,
                    opts.start_delta_m[chain],
                    profile.geometry.stroke_m,
                    profile.limits.following_error_m,
                    true,
                ),
            };
            let (a, b) = (scale.to_qc(ends[0]), scale.to_qc(ends[1]));
            let mut cfg = DriveConfig::new(node, axis.drive);
            cfg.qc_per_rev = f64::from(profile.motor.encoder_qc_per_rev);
            cfg.ends_qc = [a.min(b), a.max(b)];
            cfg.hard_stops = hard;
            cfg.following_error_window_qc = scale.to_qc(window).abs().round().max(1.0) as u32;
            cfg.bandwidth_hz = opts.bandwidth_hz;
            cfg.initial_qc = scale.to_qc(start);
            cfg.rated_torque_mnm = (profile.motor.nominal_torque_nm / profile.motor.gear_ratio
                * 1000.0)
                .round() as u32;
            cfg.torque_constant_nm_per_a = profile.motor.torque_constant_nm_per_a;
            let port = bus.connect(&format!("drive{}", axis.node_id));
            nodes.push(node);
            slots.push(Slot {
                drive: SimDrive::new(cfg),
                port,
                early: None,
                joint,
                scale,
            });
        }
        let start = Instant::now();
        let inner = Arc::new(Mutex::new(Inner {
            slots,
            // The plant the drives move: `[sim.plant]` may make it differ from the profile.
            plant: Plant::new(&profile.plant_profile(), opts.unlocked, opts.start_pose),
            mechanism: opts.mechanism,
            start,
            ticks: 0,
            clock: Some(bus.hold_clock(start)),
            torque_per_a: profile.motor.torque_constant_nm_per_a * profile.motor.gear_ratio,
            noise: profile.sim.current_noise,
            rng: profile.sim.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            joints: [JointSample::default(); 6],
            assembled_qc: None,
            jam: None,
            jam_count: 0,
        }));
        let tick = opts.tick.max(Duration::from_micros(100));
        let task_inner = inner.clone();
        let task = tokio::spawn(async move {
            let mut interval = tokio::time::interval(tick);
            interval.set_missed_tick_behavior(MissedTickBehavior::Burst);
            loop {
                interval.tick().await;
                lock(&task_inner).tick(tick);
            }
        });
        SimRig {
            inner,
            task: Some(task),
            nodes,
        }
    }

    /// Node ids of the drives, in profile order.
    pub fn nodes(&self) -> &[NodeId] {
        &self.nodes
    }

    /// The drive of `node`, if there is one.
    pub fn drive(&self, node: u8) -> Option<DriveHandle> {
        let slot = lock(&self.inner)
            .slots
            .iter()
            .position(|s| s.drive.node().get() == node)?;
        Some(DriveHandle {
            inner: self.inner.clone(),
            slot,
        })
    }

    /// theta1..3, delta1..3 (a joint without a drive reads zero).
    pub fn joint_state(&self) -> [JointSample; 6] {
        lock(&self.inner).joints
    }

    /// The platform pose [x, y, alpha], `None` where the joints do not assemble (or the
    /// mechanism is detached).
    pub fn platform_pose(&self) -> Option<[f64; 3]> {
        let g = lock(&self.inner);
        match g.mechanism {
            Mechanism::Attached => g.plant.pose(),
            Mechanism::Detached => None,
        }
    }

    /// Whether the mechanism binds: the joints were driven where the chains do not
    /// assemble, and every motor stands stalled at the last assembled configuration until
    /// no power stage is on any more.
    pub fn jammed(&self) -> bool {
        lock(&self.inner).jam.is_some()
    }

    /// How many times the mechanism has jammed since spawn.
    pub fn jam_count(&self) -> u64 {
        lock(&self.inner).jam_count
    }

    /// Stops the tick task; the drives fall silent (and the bus time runs on without them).
    pub fn shutdown(&mut self) {
        if let Some(t) = self.task.take() {
            t.abort();
        }
        lock(&self.inner).clock = None;
    }
}

impl Drop for SimRig {
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl Inner {
    fn tick(&mut self, dt: Duration) {
        // Tick k lives at k * dt (the first at the start), however late it runs.
        let now = Duration::from_nanos((dt.as_nanos() as u64).saturating_mul(self.ticks));
        self.ticks += 1;
        let due = self.start + now;
        for s in &mut self.slots {
            // Frames stamped after this tick's time wait for their tick.
            while let Some(r) = s.early.take().or_else(|| s.port.try_recv_stamped()) {
                if r.at > due {
                    s.early = Some(r);
                    break;
                }
                s.drive.on_frame(&r.frame, now);
            }
            flush(s, due);
            s.drive.step(now, dt);
        }
        let mut q = self.joint_motion();
        let mut torque = [0.0; 6];
        if self.mechanism == Mechanism::Attached {
            torque = self.plant.update(&q);
            self.bind_or_release();
            if self.jam.is_some() {
                // The held joints: the pose and torques of the configuration the sim stays in.
                q = self.joint_motion();
                torque = self.plant.update(&q);
            }
            self.assembled_qc = self
                .plant
                .pose()
                .map(|_| self.slots.iter().map(|s| s.drive.motor_state().0).collect());
        }
        for s in &mut self.slots {
            let tau = torque[s.joint];
            let sense = s.scale.qc_per_unit.signum();
            // Relative noise, uniform in +-noise.
            self.rng ^= self.rng << 13;
            self.rng ^= self.rng >> 7;
            self.rng ^= self.rng << 17;
            let u = (self.rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
            let amps = tau / self.torque_per_a * sense * (1.0 + self.noise * u);
            s.drive.set_current_ma(amps * 1000.0);
            s.drive.publish(now);
            flush(s, due);
            let reported = s.drive.current_reported_ma();
            self.joints[s.joint] = JointSample {
                pos: q[s.joint][0],
                vel: q[s.joint][1],
                acc: q[s.joint][2],
                torque_nm: tau,
                current_a: reported / 1000.0,
                current_avg_a: s.drive.current_averaged_reported_ma() / 1000.0,
            };
        }
        // Everything due up to this tick is on the bus.
        if let Some(c) = &self.clock {
            c.advance(due);
        }
    }

    /// theta1..3, delta1..3: (position, velocity, acceleration) in joint units.
    fn joint_motion(&self) -> [[f64; 3]; 6] {
        let mut q = [[0.0; 3]; 6];
        for s in &self.slots {
            let (p, v, a) = s.drive.motor_state();
            q[s.joint] = [
                s.scale.to_joint(p),
                s.scale.to_joint(v),
                s.scale.to_joint(a),
            ];
        }
        q
    }

    /// The chains are one closed linkage: joints that stop assembling under power bind
    /// the mechanism, so every motor stays at the last assembled configuration and
    /// stalls (its following error then trips); the jam lets go once no power stage is
    /// on. Joints that never assembled (an unreachable start pose) do not bind.
    fn bind_or_release(&mut self) {
        let powered = self.slots.iter().any(|s| s.drive.is_power_enabled());
        if let Some(stalled_by_jam) = &self.jam {
            if !powered {
                for (s, &ours) in self.slots.iter_mut().zip(stalled_by_jam) {
                    if ours {
                        s.drive.set_stalled(false);
                    }
                }
                self.jam = None;
                tracing::info!(target: "pkmctl::sim", "the mechanism is free again: every power stage is off");
            }
            return;
        }
        if !powered || self.plant.pose().is_some() {
            return;
        }
        let Some(held) = &self.assembled_qc else {
            return;
        };
        let why = self.plant.assembly_error().map_or_else(
            || "the chains do not assemble".to_owned(),
            |e| jam_cause(&e),
        );
        let mut stalled_by_jam = Vec::with_capacity(self.slots.len());
        for (s, &qc) in self.slots.iter_mut().zip(held) {
            stalled_by_jam.push(!s.drive.is_stalled());
            s.drive.hold_stalled_at(qc);
        }
        self.jam = Some(stalled_by_jam);
        self.jam_count += 1;
        tracing::warn!(target: "pkmctl::sim", "the mechanism jams: {why}; every motor stalls at the last assembled configuration");
    }
}

/// Which chain fails to assemble, as far as forward kinematics tells.
fn jam_cause(e: &ForwardError) -> String {
    match *e {
        ForwardError::Unreachable {
            chain_a, chain_b, ..
        } => format!("chains {chain_a} and {chain_b} cannot both reach the platform"),
        ForwardError::NotConverged {
            worst_chain,
            residual_m,
            ..
        } => format!(
            "the chains do not assemble, chain {worst_chain} worst (off by {residual_m:.3e} m)"
        ),
        ForwardError::Singular { .. } => {
            "the chains do not assemble (Type-II singularity)".to_owned()
        }
        ForwardError::NonFinite => "the joint positions are not finite".to_owned(),
    }
}

/// Puts the drive's frames on the bus stamped `at`, the time they were due.
fn flush(s: &mut Slot, at: Instant) {
    for f in s.drive.drain_outbox() {
        // A bus-off or unplugged port loses the frame, as on a real bus.
        let _ = s.port.send_at(f, at);
    }
}

impl DriveHandle {
    fn with<R>(&self, f: impl FnOnce(&mut SimDrive) -> R) -> R {
        let mut g = lock(&self.inner);
        let now = Instant::now();
        let s = &mut g.slots[self.slot];
        let r = f(&mut s.drive);
        flush(s, now);
        r
    }

    pub fn node(&self) -> NodeId {
        self.with(|d| d.node())
    }
    pub fn state(&self) -> State {
        self.with(|d| d.state())
    }
    pub fn nmt_state(&self) -> NmtState {
        self.with(|d| d.nmt_state())
    }
    pub fn statusword(&self) -> u16 {
        self.with(|d| d.statusword())
    }
    /// Reported position 0x6064, qc.
    pub fn position_qc(&self) -> f64 {
        self.with(|d| d.position_qc())
    }
    /// Forces a fault (EMCY now, fault reaction, fault).
    pub fn inject_fault(&self, fault: InjectedFault) {
        self.with(|d| d.inject_fault(fault));
    }
    /// See [`SimDrive::refuse_sdo`].
    pub fn refuse_sdo(&self, refused: Option<(u16, u32)>) {
        self.with(|d| d.refuse_sdo(refused));
    }
    /// Stops (or resumes) the drive's heartbeat: the master sees the drive lost.
    pub fn set_heartbeat_muted(&self, muted: bool) {
        self.with(|d| d.set_heartbeat_muted(muted));
    }
    /// Power-cycles the drive: boot-up frame now, pre-operational, defaults restored.
    pub fn reboot(&self) {
        self.with(|d| d.reboot());
    }
    /// Blocks (or frees) the axis: the position loop stops moving it.
    pub fn set_stalled(&self, stalled: bool) {
        self.with(|d| d.set_stalled(stalled));
    }
    /// See [`SimDrive::force_current_ma`].
    pub fn force_current_ma(&self, ma: Option<f64>) {
        self.with(|d| d.force_current_ma(ma));
    }
    /// See [`SimDrive::set_vendor_id`].
    pub fn set_vendor_id(&self, vendor_id: u32) {
        self.with(|d| d.set_vendor_id(vendor_id));
    }
    /// Any other inspection or manipulation of the drive.
    pub fn with_drive<R>(&self, f: impl FnOnce(&mut SimDrive) -> R) -> R {
        self.with(f)
    }
}
