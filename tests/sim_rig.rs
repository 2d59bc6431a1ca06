//! The simulated rig through the bus, with a tiny test-side master (SdoClient, raw
//! NMT/SYNC/PDO frames). Paused tokio time: deterministic and fast. The motions stay
//! where the chains assemble (from the start pose one arm alone binds them after about
//! 0.14-0.44 rad one way, a carriage after 28-100 mm forwards): beyond, the simulated
//! mechanism jams.

use pkmctl::can::{CanTransport, Frame, SimBus, SimPort};
use pkmctl::canopen::NodeId;
use pkmctl::canopen::cia402::State;
use pkmctl::canopen::emcy::Emergency;
use pkmctl::canopen::epos::PvtRecord;
use pkmctl::canopen::sdo::{SdoClient, SdoDone, SdoEvent};
use pkmctl::model::{
    DeltaRates, Manipulator, Task, UnlockSet, Workspace, generalised_forces, inverse_kinematics,
    motor_torques,
};
use pkmctl::profile::{DriveFamily, Profile, TaskFile};
use pkmctl::sim::{CURRENT_AVG_STAGE_S, InjectedFault, SimRig};
use std::path::Path;
use std::time::Duration;
use tokio::time::{Instant, timeout};

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap()
}

/// qc per rad of a revolute axis of the prototype (gear 3.5, 4096 qc/rev).
const QC_PER_RAD: f64 = 3.5 * 4096.0 / std::f64::consts::TAU;

struct Master {
    port: SimPort,
    start: Instant,
    log: Vec<Frame>,
}

impl Master {
    fn new(bus: &SimBus) -> Master {
        Master {
            port: bus.connect("master"),
            start: Instant::now(),
            log: Vec::new(),
        }
    }

    fn now(&self) -> Duration {
        self.start.elapsed()
    }

    fn send(&self, f: Frame) {
        self.port.send_now(f).unwrap();
    }

    /// Receives for `d`, logging everything.
    async fn pump(&mut self, d: Duration) {
        let end = Instant::now() + d;
        while let Ok(Ok(r)) = tokio::time::timeout_at(end, self.port.recv()).await {
            self.log.push(r.frame);
        }
    }

    async fn sdo(
        &mut self,
        node: u8,
        first: impl FnOnce(&mut SdoClient, Duration) -> Frame,
    ) -> Result<SdoDone, String> {
        let mut c = SdoClient::new(NodeId::new(node).unwrap(), Duration::from_millis(100));
        let f = first(&mut c, self.now());
        self.send(f);
        loop {
            let f = timeout(Duration::from_millis(200), self.port.recv())
                .await
                .map_err(|_| "timeout".to_string())?
                .unwrap()
                .frame;
            self.log.push(f);
            match c.on_frame(&f, self.now()) {
                Some(SdoEvent::Send(f)) => self.send(f),
                Some(SdoEvent::Done(d)) => return Ok(d),
                Some(SdoEvent::Aborted(a)) => return Err(a.to_string()),
                None => {}
            }
        }
    }

    async fn write(&mut self, node: u8, index: u16, sub: u8, data: &[u8]) {
        let data = data.to_vec();
        self.sdo(node, |c, now| {
            c.start_download(index, sub, &data, now).unwrap()
        })
        .await
        .unwrap_or_else(|e| panic!("write 0x{index:04X}:{sub} to {node}: {e}"));
    }

    async fn read(&mut self, node: u8, index: u16, sub: u8) -> Vec<u8> {
        match self
            .sdo(node, |c, now| c.start_upload(index, sub, now).unwrap())
            .await
        {
            Ok(SdoDone::Uploaded(v)) => v,
            other => panic!("read 0x{index:04X}:{sub} of {node}: {other:?}"),
        }
    }

    async fn read_i32(&mut self, node: u8, index: u16, sub: u8) -> i32 {
        let v = self.read(node, index, sub).await;
        let mut b = [0u8; 4];
        b[..v.len().min(4)].copy_from_slice(&v[..v.len().min(4)]);
        i32::from_le_bytes(b)
    }

    async fn statusword(&mut self, node: u8) -> u16 {
        self.read_i32(node, 0x6041, 0).await as u16
    }

    async fn enable(&mut self, node: u8) {
        for cw in [0x0006u16, 0x0007, 0x000F] {
            self.write(node, 0x6040, 0, &cw.to_le_bytes()).await;
        }
    }

    fn emcy_codes(&self, node: u8) -> Vec<u16> {
        self.log
            .iter()
            .filter(|f| f.id() == 0x080 + u16::from(node))
            .filter_map(|f| Emergency::parse(f).ok())
            .map(|e| e.code)
            .collect()
    }
}

fn state_of(sw: u16) -> State {
    State::from_statusword(sw).unwrap()
}

#[tokio::test(start_paused = true)]
async fn all_six_drives_send_boot_up_then_answer_identity_over_sdo() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let _rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(10)).await;
    for node in 1..=6u16 {
        assert!(
            m.log
                .iter()
                .any(|f| f.id() == 0x700 + node && f.payload() == [0]),
            "no boot-up from {node}: {:?}",
            m.log
        );
    }
    let vendor = m.read(3, 0x1018, 1).await;
    assert_eq!(vendor, 0xFBu32.to_le_bytes());
    // Segmented upload of the device name.
    let name = m.read(5, 0x1008, 0).await;
    assert!(String::from_utf8(name).unwrap().starts_with("EPOS2"));
    // EPOS2: IPM objects exist.
    assert_eq!(m.read(1, 0x20C4, 1).await.len(), 2);
}

#[tokio::test(start_paused = true)]
async fn cia402_enable_sequence_reaches_operation_enabled() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let _rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    assert_eq!(state_of(m.statusword(2).await), State::SwitchOnDisabled);
    m.write(2, 0x6040, 0, &6u16.to_le_bytes()).await;
    assert_eq!(state_of(m.statusword(2).await), State::ReadyToSwitchOn);
    m.write(2, 0x6040, 0, &7u16.to_le_bytes()).await;
    assert_eq!(state_of(m.statusword(2).await), State::SwitchedOn);
    m.write(2, 0x6040, 0, &0xFu16.to_le_bytes()).await;
    assert_eq!(state_of(m.statusword(2).await), State::OperationEnabled);
}

#[tokio::test(start_paused = true)]
async fn remapped_tpdo_carries_the_position_on_every_sync() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let _rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let node = 4u8;
    let cob = 0x280u32 + u32::from(node);
    m.write(node, 0x1801, 1, &(cob | 1 << 31).to_le_bytes())
        .await;
    m.write(node, 0x1801, 2, &[1]).await;
    m.write(node, 0x1A01, 0, &[0]).await;
    m.write(node, 0x1A01, 1, &0x6064_0020u32.to_le_bytes())
        .await;
    m.write(node, 0x1A01, 2, &0x6041_0010u32.to_le_bytes())
        .await;
    m.write(node, 0x1A01, 0, &[2]).await;
    m.write(node, 0x1801, 1, &cob.to_le_bytes()).await;
    let pos = m.read_i32(node, 0x6064, 0).await;
    // Not mappable: refused with 0x06040041.
    let err = m
        .sdo(node, |c, now| {
            c.start_download(0x1A01, 3, &0x1018_0120u32.to_le_bytes(), now)
                .unwrap()
        })
        .await
        .unwrap_err();
    assert!(err.contains("06040041"), "{err}");
    // PDOs only in operational.
    m.send(Frame::data(0x080, &[]));
    m.pump(Duration::from_millis(3)).await;
    assert!(!m.log.iter().any(|f| u32::from(f.id()) == cob));
    m.send(Frame::data(0x000, &[0x01, node]));
    m.pump(Duration::from_millis(3)).await;
    m.log.clear();
    for _ in 0..3 {
        m.send(Frame::data(0x080, &[]));
        m.pump(Duration::from_millis(2)).await;
    }
    let tpdos: Vec<&Frame> = m.log.iter().filter(|f| u32::from(f.id()) == cob).collect();
    assert_eq!(tpdos.len(), 3, "{:?}", m.log);
    let p = tpdos[0].payload();
    assert_eq!(p.len(), 6);
    assert_eq!(i32::from_le_bytes([p[0], p[1], p[2], p[3]]), pos);
    assert_eq!(
        state_of(u16::from_le_bytes([p[4], p[5]])),
        State::SwitchOnDisabled
    );
}

/// A quintic move of `dq` rad from `q0_qc` over `t_s`, as PVT records every 10 ms with a
/// final zero-time record.
fn quintic_records(q0_qc: f64, dq_rad: f64, t_s: f64) -> Vec<PvtRecord> {
    let n = (t_s / 0.01).round() as usize;
    (0..=n)
        .map(|k| {
            let u = k as f64 / n as f64;
            let s = 10.0 * u.powi(3) - 15.0 * u.powi(4) + 6.0 * u.powi(5);
            let sd = (30.0 * u.powi(2) - 60.0 * u.powi(3) + 30.0 * u.powi(4)) / t_s;
            let p = q0_qc + dq_rad * s * QC_PER_RAD;
            let rpm = dq_rad * sd * 3.5 * 60.0 / std::f64::consts::TAU;
            let t = if k == n { 0 } else { 10 };
            PvtRecord::new(p.round() as i32, rpm.round() as i32, t).unwrap()
        })
        .collect()
}

async fn setup_ipm(m: &mut Master, node: u8) {
    m.write(node, 0x6060, 0, &[7]).await;
    m.enable(node).await;
    m.write(node, 0x60C4, 6, &[0]).await;
    m.write(node, 0x60C4, 6, &[1]).await;
    m.send(Frame::data(0x000, &[0x01, node]));
}

#[tokio::test(start_paused = true)]
async fn ipm_follows_streamed_pvt_records_and_ends_with_target_reached() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let node = 1u8;
    setup_ipm(&mut m, node).await;
    let q0 = f64::from(m.read_i32(node, 0x6064, 0).await);
    // Backwards: forwards theta1 binds the chains after about 0.44 rad.
    let recs = quintic_records(q0, -0.5, 1.0);
    let rpdo4 = 0x500 + u16::from(node);
    for r in &recs[..50] {
        m.send(Frame::data(rpdo4, &r.to_bytes()));
    }
    m.pump(Duration::from_millis(2)).await;
    assert_eq!(m.read_i32(node, 0x60C4, 4).await, 50);
    m.write(node, 0x6040, 0, &0x1Fu16.to_le_bytes()).await;
    let sw = m.statusword(node).await;
    assert!(sw & (1 << 12) != 0, "IP mode active: 0x{sw:04X}");
    // Refill one record per 10 ms segment.
    let mut max_err = 0.0f64;
    for r in &recs[50..] {
        m.send(Frame::data(rpdo4, &r.to_bytes()));
        m.pump(Duration::from_millis(10)).await;
        let h = rig.drive(node).unwrap();
        let e = h.with_drive(|d| (d.demand_qc() - d.position_qc()).abs());
        max_err = max_err.max(e);
    }
    // The buffer held 50 records (500 ms) when the last one went.
    m.pump(Duration::from_millis(600)).await;
    let sw = m.statusword(node).await;
    assert_eq!(state_of(sw), State::OperationEnabled, "0x{sw:04X}");
    assert!(sw & (1 << 10) != 0, "target reached: 0x{sw:04X}");
    assert!(sw & (1 << 12) == 0, "IP mode no longer active: 0x{sw:04X}");
    let end = f64::from(m.read_i32(node, 0x6064, 0).await);
    let target = f64::from(recs.last().unwrap().position_qc());
    assert!(
        (end - target).abs() / QC_PER_RAD < 1e-3,
        "{end} vs {target}"
    );
    assert!(max_err / QC_PER_RAD < 1e-3, "following error {max_err} qc");
    assert!(m.emcy_codes(node).is_empty());
}

#[tokio::test(start_paused = true)]
async fn ipm_buffer_underflow_sends_emcy_ff0c_and_faults() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let _rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let node = 2u8;
    setup_ipm(&mut m, node).await;
    let q0 = f64::from(m.read_i32(node, 0x6064, 0).await);
    for r in &quintic_records(q0, 0.2, 1.0)[..3] {
        m.write(node, 0x20C1, 0, &r.to_bytes()).await;
    }
    m.write(node, 0x6040, 0, &0x1Fu16.to_le_bytes()).await;
    m.pump(Duration::from_millis(60)).await;
    assert_eq!(m.emcy_codes(node), vec![0xFF0C]);
    assert_eq!(state_of(m.statusword(node).await), State::Fault);
    let bs = m.read_i32(node, 0x20C4, 1).await as u16;
    assert!(bs & 0x3F00 != 0, "error bit in 0x{bs:04X}");
    // Fault reset: EMCY 0x0000, switch on disabled.
    m.write(node, 0x6040, 0, &0u16.to_le_bytes()).await;
    m.write(node, 0x6040, 0, &0x80u16.to_le_bytes()).await;
    m.pump(Duration::from_millis(2)).await;
    assert_eq!(m.emcy_codes(node), vec![0xFF0C, 0x0000]);
    assert_eq!(state_of(m.statusword(node).await), State::SwitchOnDisabled);
    assert_eq!(m.read(node, 0x1001, 0).await, vec![0]);
}

async fn jog(m: &mut Master, node: u8, rpm: i32) {
    m.write(node, 0x6060, 0, &[3]).await;
    m.write(node, 0x6083, 0, &10_000u32.to_le_bytes()).await;
    m.write(node, 0x6084, 0, &10_000u32.to_le_bytes()).await;
    m.write(node, 0x60FF, 0, &rpm.to_le_bytes()).await;
    m.enable(node).await;
}

#[tokio::test(start_paused = true)]
async fn stalled_axis_trips_following_error_emcy_8611() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let node = 3u8;
    rig.drive(node).unwrap().set_stalled(true);
    jog(&mut m, node, 500).await;
    m.pump(Duration::from_millis(200)).await;
    assert_eq!(m.emcy_codes(node), vec![0x8611]);
    assert_eq!(state_of(m.statusword(node).await), State::Fault);
}

#[tokio::test(start_paused = true)]
async fn master_heartbeat_loss_quick_stops_with_emcy_8130() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let _rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    // delta2: under 20 mm of travel at 1000 rpm here (an arm would turn more than once).
    let node = 5u8;
    m.write(node, 0x6007, 0, &3i16.to_le_bytes()).await;
    m.write(node, 0x1016, 1, &((127u32 << 16) | 100).to_le_bytes())
        .await;
    jog(&mut m, node, 1000).await;
    for _ in 0..10 {
        m.send(Frame::data(0x77F, &[0x05]));
        m.pump(Duration::from_millis(20)).await;
    }
    assert!(m.emcy_codes(node).is_empty());
    let v = m.read_i32(node, 0x606C, 0).await;
    assert!((v - 1000).abs() < 5, "jogging at {v} rpm");
    // The master falls silent: after 100 ms the drive stops (1000 rpm at 10000 rpm/s = 0.1 s).
    m.pump(Duration::from_millis(300)).await;
    assert_eq!(m.emcy_codes(node), vec![0x8130]);
    assert_eq!(state_of(m.statusword(node).await), State::Fault);
    assert_eq!(m.read_i32(node, 0x606C, 0).await, 0);
}

#[tokio::test(start_paused = true)]
async fn profile_velocity_jog_then_halt() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let _rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let node = 5u8;
    jog(&mut m, node, 600).await;
    m.pump(Duration::from_millis(150)).await;
    let v = m.read_i32(node, 0x606C, 0).await;
    assert!((v - 600).abs() <= 3, "{v}");
    let sw = m.statusword(node).await;
    assert!(sw & (1 << 10) != 0, "velocity reached: 0x{sw:04X}");
    m.write(node, 0x6040, 0, &0x010Fu16.to_le_bytes()).await;
    m.pump(Duration::from_millis(100)).await;
    assert_eq!(m.read_i32(node, 0x606C, 0).await, 0);
    assert_eq!(state_of(m.statusword(node).await), State::OperationEnabled);
}

#[tokio::test(start_paused = true)]
async fn quick_stop_stops_within_the_deceleration_time() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let _rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    // delta3: under 10 mm of travel at 1000 rpm here (an arm would turn most of a turn).
    let node = 6u8;
    m.write(node, 0x6085, 0, &20_000u32.to_le_bytes()).await;
    jog(&mut m, node, 1000).await;
    m.pump(Duration::from_millis(150)).await;
    m.write(node, 0x6040, 0, &0x0002u16.to_le_bytes()).await;
    let t0 = Instant::now();
    // 1000 rpm at 20000 rpm/s: 50 ms.
    loop {
        let v = m.read_i32(node, 0x606C, 0).await;
        if v == 0 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_millis(70), "still at {v} rpm");
    }
    assert!(t0.elapsed() >= Duration::from_millis(40));
    m.pump(Duration::from_millis(10)).await;
    assert_eq!(state_of(m.statusword(node).await), State::SwitchOnDisabled);
}

#[tokio::test(start_paused = true)]
async fn homing_on_actual_position_and_on_the_negative_guide_end() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    // Method 35 on theta1: the position becomes the home position at once.
    m.write(1, 0x6060, 0, &[6]).await;
    m.write(1, 0x6098, 0, &[35]).await;
    m.write(1, 0x2081, 0, &12_345i32.to_le_bytes()).await;
    m.enable(1).await;
    m.write(1, 0x6040, 0, &0x1Fu16.to_le_bytes()).await;
    m.pump(Duration::from_millis(2)).await;
    let sw = m.statusword(1).await;
    assert!(sw & (1 << 12) != 0, "attained: 0x{sw:04X}");
    assert_eq!(m.read_i32(1, 0x6064, 0).await, 12_345);
    // Method -4 on delta1: drive to the -0.3 m end, then 0x6064 = home position.
    let node = 4u8;
    m.write(node, 0x6060, 0, &[6]).await;
    m.write(node, 0x6098, 0, &(-4i8).to_le_bytes()).await;
    m.write(node, 0x6099, 1, &12_000u32.to_le_bytes()).await;
    m.write(node, 0x609A, 0, &100_000u32.to_le_bytes()).await;
    m.write(node, 0x2081, 0, &(-430_080i32).to_le_bytes()).await;
    m.enable(node).await;
    m.write(node, 0x6040, 0, &0x1Fu16.to_le_bytes()).await;
    m.pump(Duration::from_millis(700)).await;
    let sw = m.statusword(node).await;
    assert!(
        sw & (1 << 12) != 0 && sw & (1 << 13) == 0,
        "attained: 0x{sw:04X}"
    );
    assert_eq!(m.read_i32(node, 0x6064, 0).await, -430_080);
    let delta1 = rig.joint_state()[3].pos;
    assert!((delta1 + 0.3).abs() < 1e-5, "{delta1}");
}

#[tokio::test(start_paused = true)]
async fn forced_fault_and_reboot_are_seen_on_the_bus() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    rig.drive(6)
        .unwrap()
        .inject_fault(InjectedFault::OverCurrent);
    m.pump(Duration::from_millis(3)).await;
    assert_eq!(m.emcy_codes(6), vec![0x2310]);
    assert_eq!(state_of(m.statusword(6).await), State::Fault);
    m.write(6, 0x1017, 0, &20u16.to_le_bytes()).await;
    m.write(6, 0x1800, 2, &1u8.to_le_bytes()).await;
    m.pump(Duration::from_millis(50)).await;
    assert!(m.log.iter().filter(|f| f.id() == 0x706).count() >= 2);
    rig.drive(6).unwrap().reboot();
    m.log.clear();
    m.pump(Duration::from_millis(50)).await;
    let from6: Vec<&Frame> = m.log.iter().filter(|f| f.id() == 0x706).collect();
    assert_eq!(
        from6.len(),
        1,
        "boot-up, then no heartbeat (0x1017 back to 0)"
    );
    assert_eq!(from6[0].payload(), [0]);
    assert_eq!(m.read(6, 0x1800, 2).await, vec![255]);
    assert_eq!(state_of(m.statusword(6).await), State::SwitchOnDisabled);
}

#[tokio::test(start_paused = true)]
async fn currents_along_the_paper_line_match_the_model_torques() {
    let p = profile();
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let rig = SimRig::spawn(&p, &bus);
    m.pump(Duration::from_millis(5)).await;
    let task_file = TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap();
    let task = Task::from_file(&task_file);
    let model = Manipulator::new(&p, UnlockSet::from_chains(&[1, 2, 3]).unwrap());
    let mut ws = Workspace::new();
    let d = DeltaRates::default();
    // Joint trajectories and predicted torques every 10 ms (records) and 1 ms (check).
    let sample = |t: f64, ws: &mut Workspace| {
        let x = task.at(t);
        inverse_kinematics(&model, &x, &d, ws).unwrap();
        generalised_forces(&model, &x, ws);
        motor_torques(&model, ws);
        let q: [(f64, f64, f64); 3] = std::array::from_fn(|i| {
            (
                ws.chains[i].theta_rad(),
                ws.chains[i].theta_dot,
                ws.tau_nm[i],
            )
        });
        q
    };
    let n = (task.duration_s / 0.01).round() as usize;
    // The drives count from 0 at power-on (unhomed): their frame's origin, in qc.
    let mut origin_qc = [0.0f64; 3];
    for (i, o) in origin_qc.iter_mut().enumerate() {
        let reported = f64::from(m.read_i32(i as u8 + 1, 0x6064, 0).await);
        *o = reported - rig.joint_state()[i].pos * QC_PER_RAD;
    }
    let mut recs: Vec<Vec<PvtRecord>> = vec![Vec::new(); 3];
    for k in 0..=n {
        let q = sample(k as f64 * 0.01, &mut ws);
        for i in 0..3 {
            let rpm = q[i].1 * 3.5 * 60.0 / std::f64::consts::TAU;
            let t = if k == n { 0 } else { 10 };
            let qc = q[i].0 * QC_PER_RAD + origin_qc[i];
            recs[i].push(PvtRecord::new(qc.round() as i32, rpm.round() as i32, t).unwrap());
        }
    }
    for node in 1..=3u8 {
        setup_ipm(&mut m, node).await;
    }
    for (i, r) in recs.iter().enumerate() {
        for rec in &r[..50] {
            m.send(Frame::data(0x501 + i as u16, &rec.to_bytes()));
        }
    }
    m.pump(Duration::from_millis(2)).await;
    // Start all three back to back on RPDO1 (controlword).
    for node in 1..=3u16 {
        m.send(Frame::data(0x200 + node, &0x1Fu16.to_le_bytes()));
    }
    let t0 = Instant::now();
    let mut worst = 0.0f64;
    let mut peak = 0.0f64;
    let mut next = 50;
    let mut filt = [[0.0f64; 2]; 3];
    let mut smooth = [[0.0f64; 4]; 3];
    for (i, f) in filt.iter_mut().enumerate() {
        *f = [sample(0.0, &mut ws)[i].2; 2];
        smooth[i] = [f[0]; 4];
    }
    while t0.elapsed() < Duration::from_millis(1000) {
        m.pump(Duration::from_millis(1)).await;
        let t = t0.elapsed().as_secs_f64();
        if t > (next - 49) as f64 * 0.01 && next <= n {
            for (i, r) in recs.iter().enumerate() {
                m.send(Frame::data(0x501 + i as u16, &r[next].to_bytes()));
            }
            next += 1;
        }
        let js = rig.joint_state();
        // EPOS2 units (1 qc, 1 rpm) put steps in the PVT spline's acceleration at every
        // knot, so the instantaneous current is rough; the master measures torque from the
        // averaged current 0x2027, and the prediction goes through the same average.
        let predicted = sample(t, &mut ws);
        let k = 0.001 / CURRENT_AVG_STAGE_S;
        for i in 0..3 {
            filt[i][0] += k * (predicted[i].2 - filt[i][0]);
            filt[i][1] += k * (filt[i][0] - filt[i][1]);
            let implied =
                p.motor.torque_constant_nm_per_a * js[i].current_avg_a * p.motor.gear_ratio;
            // PVT records in 1 qc and 1 rpm every 10 ms leave acceleration noise of tens of
            // rad/s^2 between knots (on the real drive too): compare after two more 25 ms
            // stages on both sides, as a torque display would.
            let k2 = 0.001 / 0.025;
            smooth[i][0] += k2 * (implied - smooth[i][0]);
            smooth[i][1] += k2 * (smooth[i][0] - smooth[i][1]);
            smooth[i][2] += k2 * (filt[i][1] - smooth[i][2]);
            smooth[i][3] += k2 * (smooth[i][2] - smooth[i][3]);
            let e = (smooth[i][1] - smooth[i][3]).abs();
            worst = worst.max(e);
            peak = peak.max(predicted[i].2.abs());
        }
    }
    m.pump(Duration::from_millis(50)).await;
    assert!(peak > 0.1, "peak {peak}");
    eprintln!("worst {worst:.4} N.m, peak {peak:.4} N.m");
    assert!(worst < 0.1 * peak, "worst {worst} N.m vs peak {peak} N.m");
    for node in 1..=3 {
        assert!(m.emcy_codes(node).is_empty(), "{:?}", m.emcy_codes(node));
        assert!(m.statusword(node).await & (1 << 10) != 0);
    }
    assert!(rig.platform_pose().is_some());
}

/// The profile with node 1 an EPOS4.
fn profile_with_epos4_on_node_1() -> Profile {
    let mut p = profile();
    for a in &mut p.axis {
        if a.node_id == 1 {
            a.drive = DriveFamily::Epos4;
        }
    }
    p
}

async fn refused(m: &mut Master, node: u8, index: u16, sub: u8, data: &[u8]) -> String {
    let data = data.to_vec();
    m.sdo(node, |c, now| {
        c.start_download(index, sub, &data, now).unwrap()
    })
    .await
    .expect_err("refused")
}

async fn missing(m: &mut Master, node: u8, index: u16, sub: u8) -> String {
    m.sdo(node, |c, now| c.start_upload(index, sub, now).unwrap())
        .await
        .expect_err("no such object")
}

#[tokio::test(start_paused = true)]
async fn a_simulated_epos4_has_the_objects_of_an_epos4_and_refuses_what_it_lacks() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let _rig = SimRig::spawn(&profile_with_epos4_on_node_1(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let name = m.read(1, 0x1008, 0).await;
    assert!(String::from_utf8(name).unwrap().starts_with("EPOS4"));
    // No IPM: the buffer status, the PVT record, the submode are not there; the family
    // probe of the rig reads exactly this abort.
    // Nor the CSP offsets 0x60B0-0x60B2: what the EPOS4 does with them in CSP was not read
    // in maxon's specification (sim::drive::csp), so the console cannot rely on them.
    for (index, sub) in [
        (0x20C4, 1),
        (0x20C1, 0),
        (0x60C0, 0),
        (0x60C4, 6),
        (0x60B0, 0),
        (0x60B1, 0),
        (0x60B2, 0),
    ] {
        let e = missing(&mut m, 1, index, sub).await;
        assert!(e.contains("0x06020000"), "0x{index:04X}: {e}");
    }
    // Nor the EPOS2's actual values and homing objects: the EPOS4 has them elsewhere.
    for (index, sub) in [
        (0x6078, 0),
        (0x2027, 0),
        (0x2080, 0),
        (0x2081, 0),
        (0x20F4, 0),
    ] {
        let e = missing(&mut m, 1, index, sub).await;
        assert!(e.contains("0x06020000"), "0x{index:04X}: {e}");
    }
    assert_eq!(
        m.read(1, 0x30D1, 2).await.len(),
        4,
        "current actual, i32 mA"
    );
    assert_eq!(m.read(1, 0x30B0, 0).await.len(), 4, "home position");
    assert_eq!(m.read(1, 0x30B2, 0).await.len(), 4, "current threshold");
    // 0x60C2 starts at 0 (no interpolation): the master sets the CSP cycle.
    assert_eq!(m.read(1, 0x60C2, 1).await, vec![0]);
    // IPM is not a mode of the EPOS4, nor 35 a homing method (37 is); CSP is.
    let e = refused(&mut m, 1, 0x6060, 0, &[7]).await;
    assert!(e.contains("0x06090030"), "{e}");
    let e = refused(&mut m, 1, 0x6098, 0, &[35]).await;
    assert!(e.contains("0x06090030"), "{e}");
    m.write(1, 0x6098, 0, &[37]).await;
    m.write(1, 0x6060, 0, &[8]).await;
    // 0x6007: the EPOS4 offers 2 and 3 only (default 3).
    assert_eq!(m.read(1, 0x6007, 0).await, 3i16.to_le_bytes());
    let e = refused(&mut m, 1, 0x6007, 0, &1i16.to_le_bytes()).await;
    assert!(e.contains("0x06090030"), "{e}");
    // An EPOS2 beside it: no CSP, no homing method 37.
    let e = refused(&mut m, 2, 0x6060, 0, &[8]).await;
    assert!(e.contains("0x06090030"), "{e}");
    let e = refused(&mut m, 2, 0x6098, 0, &[37]).await;
    assert!(e.contains("0x06090030"), "{e}");
    let e = missing(&mut m, 2, 0x30D1, 2).await;
    assert!(e.contains("0x06020000"), "{e}");
}

#[tokio::test(start_paused = true)]
async fn a_simulated_epos4_follows_targets_in_csp_interpolating_over_its_cycle_locked_to_sync() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let rig = SimRig::spawn(&profile_with_epos4_on_node_1(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let node = 1u8;
    let p0 = m.read_i32(node, 0x6064, 0).await;
    // RPDO2 at 0x301: the target, applied at the next SYNC; a 10 ms cycle.
    m.write(node, 0x1401, 1, &(0x8000_0301u32).to_le_bytes())
        .await;
    m.write(node, 0x1401, 2, &[1]).await;
    m.write(node, 0x1601, 0, &[0]).await;
    m.write(node, 0x1601, 1, &0x607A_0020u32.to_le_bytes())
        .await;
    m.write(node, 0x1601, 0, &[1]).await;
    m.write(node, 0x1401, 1, &(0x0000_0301u32).to_le_bytes())
        .await;
    m.write(node, 0x60C2, 1, &[10]).await;
    m.write(node, 0x607A, 0, &p0.to_le_bytes()).await;
    m.write(node, 0x6060, 0, &[8]).await;
    m.enable(node).await;
    m.send(Frame::data(0x000, &[0x01, 0x00]));
    // 0.1 rad of theta1 in ten targets, one per 10 ms SYNC. The first SYNC sets the drive's
    // cycle: it starts towards each target half a cycle after the SYNC that latched it.
    let step = (0.01 * QC_PER_RAD).round() as i32;
    for k in 1..=10 {
        m.send(Frame::data(0x301, &(p0 + k * step).to_le_bytes()));
        m.pump(Duration::from_millis(1)).await;
        m.send(Frame::data(0x080, &[]));
        m.pump(Duration::from_millis(5)).await;
        // Half a cycle after SYNC k the drive is on target k - 1, moving on.
        let demand = rig.drive(node).unwrap().with_drive(|d| d.demand_qc());
        let on = f64::from(p0 + (k - 1) * step);
        assert!(
            (demand - on).abs() < 0.15 * f64::from(step),
            "{k}: {demand} vs {on}"
        );
        m.pump(Duration::from_millis(4)).await;
        // 4 ms on, linearly 0.4 of the way to target k.
        let demand = rig.drive(node).unwrap().with_drive(|d| d.demand_qc());
        let mid = on + 0.4 * f64::from(step);
        assert!(
            (demand - mid).abs() < 0.15 * f64::from(step),
            "{k}: {demand} vs {mid}"
        );
    }
    m.send(Frame::data(0x080, &[]));
    m.pump(Duration::from_millis(100)).await;
    let p = m.read_i32(node, 0x6064, 0).await;
    assert!(
        (p - (p0 + 10 * step)).abs() <= 2,
        "{p} vs {}",
        p0 + 10 * step
    );
    let sw = m.statusword(node).await;
    assert!(sw & (1 << 12) != 0, "follows the command value: 0x{sw:04X}");
}

/// A real EPOS2 watches its master's heartbeat in every state once 0x1016 is armed: a
/// master that goes away leaves a disabled, pre-operational drive in fault (EMCY 0x8130).
#[tokio::test(start_paused = true)]
async fn a_drive_left_watching_a_silent_master_faults_even_disabled_and_pre_operational() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let node = 2u8;
    m.write(node, 0x1016, 1, &((127u32 << 16) | 100).to_le_bytes())
        .await;
    for _ in 0..5 {
        m.send(Frame::data(0x77F, &[0x7F]));
        m.pump(Duration::from_millis(20)).await;
    }
    assert!(m.emcy_codes(node).is_empty());
    m.pump(Duration::from_millis(300)).await;
    assert_eq!(m.emcy_codes(node), vec![0x8130]);
    assert_eq!(state_of(m.statusword(node).await), State::Fault);
    assert_eq!(
        rig.drive(node).unwrap().nmt_state(),
        pkmctl::canopen::nmt::NmtState::PreOperational
    );
    // Disarmed (0x1016 sub1 = 0) after a fault reset, the drive stays out of fault.
    m.write(node, 0x1016, 1, &0u32.to_le_bytes()).await;
    m.write(node, 0x6040, 0, &0x80u16.to_le_bytes()).await;
    m.pump(Duration::from_millis(500)).await;
    assert_eq!(state_of(m.statusword(node).await), State::SwitchOnDisabled);
}

/// The software position limits 0x607D are the drive's own: a PVT stream whose demand
/// leaves them faults it (EMCY 0xFF09, software position limit) and it stops there,
/// whatever records keep coming.
#[tokio::test(start_paused = true)]
async fn an_ipm_stream_past_the_software_position_limit_faults_the_drive() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let node = 1u8;
    let q0 = f64::from(m.read_i32(node, 0x6064, 0).await);
    let limit = q0 - 0.1 * QC_PER_RAD;
    m.write(node, 0x607D, 1, &(limit as i32).to_le_bytes())
        .await;
    setup_ipm(&mut m, node).await;
    let recs = quintic_records(q0, -0.3, 1.0);
    let rpdo4 = 0x500 + u16::from(node);
    for r in &recs[..60] {
        m.send(Frame::data(rpdo4, &r.to_bytes()));
    }
    m.write(node, 0x6040, 0, &0x1Fu16.to_le_bytes()).await;
    for r in &recs[60..] {
        m.send(Frame::data(rpdo4, &r.to_bytes()));
        m.pump(Duration::from_millis(10)).await;
    }
    m.pump(Duration::from_millis(300)).await;
    assert_eq!(m.emcy_codes(node), vec![0xFF09]);
    assert_eq!(state_of(m.statusword(node).await), State::Fault);
    let p = m.read_i32(node, 0x6064, 0).await;
    // Past the limit by no more than the quick stop ramp from the speed it had there.
    assert!(
        f64::from(p) > limit - 0.05 * QC_PER_RAD,
        "{p} vs limit {limit}"
    );
    let _ = rig;
}

/// A real EPOS2 counts from 0 at power-on (an incremental encoder) and reports its homed
/// position in the order it produces it: the statusword with "homing attained" on change
/// (TPDO1), the new position only at the next SYNC (TPDO2).
#[tokio::test(start_paused = true)]
async fn homing_attained_is_reported_before_the_homed_position() {
    let bus = SimBus::new();
    let mut m = Master::new(&bus);
    let rig = SimRig::spawn(&profile(), &bus);
    m.pump(Duration::from_millis(5)).await;
    let node = 1u8;
    assert!(
        rig.joint_state()[0].pos.abs() > 0.01,
        "the arm stands off zero"
    );
    assert_eq!(m.read_i32(node, 0x6064, 0).await, 0, "power-on count");
    // TPDO2 (statusword + position) on every SYNC.
    m.write(node, 0x1801, 1, &(0x281u32).to_le_bytes()).await;
    m.write(node, 0x6060, 0, &[6]).await;
    m.write(node, 0x6098, 0, &[35]).await;
    m.write(node, 0x2081, 0, &12_345i32.to_le_bytes()).await;
    m.enable(node).await;
    m.send(Frame::data(0x000, &[0x01, node]));
    m.pump(Duration::from_millis(3)).await;
    m.log.clear();
    m.write(node, 0x6040, 0, &0x1Fu16.to_le_bytes()).await;
    for _ in 0..3 {
        m.pump(Duration::from_millis(5)).await;
        m.send(Frame::data(0x080, &[]));
    }
    m.pump(Duration::from_millis(5)).await;
    let attained = m
        .log
        .iter()
        .position(|f| f.id() == 0x181 && f.payload().len() >= 2 && f.payload()[1] & 0x10 != 0)
        .expect("TPDO1 with homing attained");
    let homed = m
        .log
        .iter()
        .position(|f| f.id() == 0x281 && f.payload()[2..6] == 12_345i32.to_le_bytes())
        .expect("TPDO2 with the home position");
    assert!(
        attained < homed,
        "attained at {attained}, position at {homed}"
    );
}
