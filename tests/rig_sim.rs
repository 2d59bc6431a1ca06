//! The rig against the simulated rig of `sim` (six simulated EPOS2 drives with position
//! loops moving the simulated manipulator), paused tokio time: from connect to a
//! finished execution of the paper's line, and the watchdogs on injected faults.

use std::path::Path;
use std::time::Duration;

use pkmctl::bench::fixtures;
use pkmctl::can::SimBus;
use pkmctl::canopen::cia402::State;
use pkmctl::model::{Manipulator, UnlockSet};
use pkmctl::plan::transfer::transfer_plan;
use pkmctl::plan::{CheckedPlan, Plan};
use pkmctl::profile::{AxisKind, DriveFamily, Profile};
use pkmctl::rig::{self, Rig, RigEvent, RigState};
use pkmctl::sim::{InjectedFault, Mechanism, SimOptions, SimRig};
use tokio::time::Instant;

/// `plan` checked against the rig as it stands (the only thing the rig executes).
fn checked(plan: &Plan, profile: &Profile, rig: &pkmctl::rig::Rig) -> CheckedPlan {
    fixtures::checked(plan, profile, rig).unwrap_or_else(|f| panic!("{f:?}"))
}

/// The prototype's profile, with the revolute homes where the simulated arms stand at
/// power-on (homing method 35 declares the actual position the home: on the rig a
/// fixture puts the arms there) and faster prismatic homing to keep tests short.
fn profile_for(sim_theta: [f64; 3]) -> Profile {
    let mut p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    for a in &mut p.axis {
        match a.kind {
            AxisKind::Revolute => a.home_position = sim_theta[usize::from(a.chain) - 1],
            AxisKind::Prismatic => {
                // Current-threshold homing to the negative guide end.
                a.homing_method = -4;
                a.home_position = -0.3;
                a.homing_speed_rpm = 3000;
            }
        }
    }
    // Records every 10 ms: streams long enough to refill the 64-entry buffer.
    p.bus.ipm_record_ms = 10;
    p
}

struct Setup {
    bus: SimBus,
    sim: SimRig,
    rig: Rig,
    profile: Profile,
}

async fn setup(unlocked: UnlockSet) -> Setup {
    let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let bus = SimBus::new();
    let opts = SimOptions {
        unlocked,
        ..SimOptions::from_profile(&base)
    };
    let sim = SimRig::spawn_with(&base, &bus, opts);
    // joint_state is filled by the first tick
    tokio::time::sleep(Duration::from_millis(2)).await;
    let js = sim.joint_state();
    let profile = profile_for([js[0].pos, js[1].pos, js[2].pos]);
    let rig = rig::connect(&profile, unlocked, Box::new(bus.connect("console")))
        .await
        .unwrap();
    Setup {
        bus,
        sim,
        rig,
        profile,
    }
}

fn plan_3prrr(profile: &Profile) -> Plan {
    // The paper's deltas with the third carriage nearer its stroke centre.
    fixtures::paper_line_plan(
        profile,
        Path::new("profiles/tasks"),
        &[0.036, 0.142, 0.25, 0.0876, 0.0905, 0.25],
    )
    .unwrap()
}

#[tokio::test(start_paused = true)]
async fn connect_and_home_six_simulated_drives() {
    let s = setup(UnlockSet::ALL).await;
    assert_eq!(s.rig.status().state, RigState::Connected);
    s.rig.home().await.unwrap();
    tokio::time::sleep(Duration::from_millis(30)).await;
    let st = s.rig.status();
    assert_eq!(st.state, RigState::Ready);
    for a in &st.axes[3..] {
        assert!((a.position + 0.3).abs() < 1e-3, "{a:?}");
    }
    let js = s.sim.joint_state();
    for (j, (a, sim)) in st.axes.iter().zip(js.iter()).enumerate() {
        assert!(
            (a.position - sim.pos).abs() < 2e-3,
            "axis {j}: rig {} sim {}",
            a.position,
            sim.pos
        );
    }
    assert_eq!(s.sim.jam_count(), 0);
}

/// Homing is done when every drive has said where it is: the statusword with "homing
/// attained" (TPDO1, on change) comes before the homed position (TPDO2, at the next SYNC),
/// so the rig waits for a position sampled after it. Here the carriages home to the guide
/// end and take home position -0.25 m there: the positions before the reference read
/// -0.3 m, and the rig reports -0.25 m from the moment homing returns.
#[tokio::test(start_paused = true)]
async fn homing_is_done_only_once_every_drive_reports_its_homed_position() {
    let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let bus = SimBus::new();
    let sim = SimRig::spawn(&base, &bus);
    tokio::time::sleep(Duration::from_millis(2)).await;
    let js = sim.joint_state();
    let mut profile = profile_for([js[0].pos, js[1].pos, js[2].pos]);
    for a in &mut profile.axis {
        if a.kind == AxisKind::Prismatic {
            a.home_position = -0.25;
        }
    }
    let rig = rig::connect(&profile, UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .unwrap();
    // Before homing a drive counts from where it was switched on (an incremental encoder).
    for a in &rig.status().axes[..3] {
        assert!(a.position.abs() < 1e-9, "{a:?}");
    }
    rig.home().await.unwrap();
    let st = rig.status();
    for (i, a) in st.axes.iter().enumerate() {
        let home = profile.axis[i].home_position;
        assert!(
            (a.position - home).abs() < 1e-3,
            "{}: reported {} right after homing, home position {home}",
            a.name,
            a.position
        );
    }
}

#[tokio::test(start_paused = true)]
async fn execute_the_paper_line_from_connect_to_done_on_the_simulated_rig() {
    execute_paper_line(3..6).await;
}

#[tokio::test(start_paused = true)]
async fn revolute_torques_follow_the_plan_on_the_simulated_rig() {
    execute_paper_line(0..3).await;
}

/// The paper line as the console runs it on the prototype: the profile's own homing (the
/// fixture holds the platform at the line's start, carriages at mid-stroke) and PVT
/// spacing, then the move to the plan's start as a plan through the inverse kinematics
/// (a joint-space move would drive the chains through configurations that do not close:
/// the simulated platform then comes back in another assembly mode, whose torques are
/// not the plan's), then the plan.
async fn execute_paper_line(torque_axes: std::ops::Range<usize>) {
    let torque_axes = || torque_axes.clone();
    let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let bus = SimBus::new();
    let sim = SimRig::spawn_with(&base, &bus, SimOptions::from_profile(&base));
    let rig = rig::connect(&base, UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .unwrap();
    let s = Setup {
        bus,
        sim,
        rig,
        profile: base,
    };
    let plan = plan_3prrr(&s.profile);
    s.rig.home().await.unwrap();
    let from: [f64; 6] = std::array::from_fn(|i| s.rig.status().axes[i].position);
    let transfer = transfer_plan(&s.profile, &plan, &from).unwrap();
    s.rig
        .execute(&checked(&transfer, &s.profile, &s.rig))
        .await
        .unwrap();
    // The simulated platform stands at the plan's start pose (the same assembly).
    let pose = s.sim.platform_pose().expect("the platform assembles");
    let start = [-0.0208, 0.1182, 0.0];
    for k in 0..3 {
        assert!((pose[k] - start[k]).abs() < 1e-3, "platform at {pose:?}");
    }
    let mut events = s.rig.subscribe();
    let report = s
        .rig
        .execute(&checked(&plan, &s.profile, &s.rig))
        .await
        .unwrap();
    assert!(
        (report.duration_s - plan.duration_s()).abs() < 0.05,
        "{report:?}"
    );

    let m = Manipulator::new(&s.profile, UnlockSet::ALL);
    let lim = [
        s.profile.limits.following_error_rad,
        s.profile.limits.following_error_rad,
        s.profile.limits.following_error_rad,
        s.profile.limits.following_error_m,
        s.profile.limits.following_error_m,
        s.profile.limits.following_error_m,
    ];
    let n = plan.trace.t_s.len() - 1;
    let total = plan.duration_s();
    let mut peak_pred = [0.0f64; 6];
    for k in 0..=n {
        let tau = plan.torque_nm(k, &m);
        for j in 0..6 {
            peak_pred[j] = peak_pred[j].max(tau[j].abs());
        }
    }
    // (plan time, measured sample) pairs: each Sample is followed by its Progress.
    let mut last_sample = None;
    let mut run = Vec::new();
    while let Ok(e) = events.try_recv() {
        match e {
            RigEvent::Sample(x) => last_sample = Some(x),
            RigEvent::Progress { t_s, .. } => {
                if let Some(x) = last_sample.take() {
                    run.push((t_s, x));
                }
            }
            _ => {}
        }
    }
    assert!(
        run.len() as f64 > total / 0.01 * 0.9,
        "{} samples",
        run.len()
    );
    let k_of = |t_s: f64| (((t_s / total) * n as f64).round() as usize).min(n);
    let mut worst_pos = [0.0f64; 6];
    for (t_s, x) in &run {
        let pos = plan.position(k_of(*t_s));
        for j in 0..6 {
            let mut d = x.position[j] - pos[j];
            if j < 3 {
                // the plan's angles are wrapped to (-pi, pi], the motors' are not
                d -= (d / std::f64::consts::TAU).round() * std::f64::consts::TAU;
            }
            worst_pos[j] = worst_pos[j].max(d.abs());
        }
    }
    // Currents are noisy (the drive's PVT spline through rpm/qc-integer records jerks the
    // arms at every record, see rig::trajectory): compare torques averaged over 50 ms, as
    // the drive's own averaged current 0x2027 would be.
    let peak = peak_pred.iter().copied().fold(0.0, f64::max);
    let mut worst_tau = [0.0f64; 6];
    for w in run.windows(5) {
        let (t_s, _) = w[2];
        let tau = plan.torque_nm(k_of(t_s), &m);
        for j in 0..6 {
            let avg = w.iter().map(|(_, x)| x.torque_nm[j]).sum::<f64>() / 5.0;
            worst_tau[j] = worst_tau[j].max((avg - tau[j]).abs());
        }
    }
    eprintln!(
        "worst position error {worst_pos:?}, torque error {worst_tau:?}, peaks {peak_pred:?}"
    );
    for j in 0..6 {
        assert!(
            worst_pos[j] < lim[j],
            "axis {j}: position off the plan by {}",
            worst_pos[j]
        );
    }
    for j in torque_axes() {
        assert!(
            worst_tau[j] <= 0.1 * peak,
            "axis {j}: torque off by {} N.m, peak predicted {peak}",
            worst_tau[j],
        );
    }
    assert_eq!(s.rig.status().state, RigState::Ready);
    assert_eq!(s.sim.jam_count(), 0, "the mechanism jammed on the way");
    assert!(!s.sim.jammed());
}

#[tokio::test(start_paused = true)]
async fn jogging_an_arm_where_the_chains_cannot_assemble_jams_the_simulated_mechanism() {
    let s = setup(UnlockSet::ALL).await;
    // Homed, the rig holds every other axis enabled while theta1 jogs.
    s.rig.home().await.unwrap();
    let mut tap = s.bus.tap();
    let theta0 = s.sim.joint_state()[0].pos;
    // Forwards theta1 alone binds the chains after about 0.43 rad: jog at 1 rad/s.
    let (mut jam_at, mut free_at) = (None, None);
    let mut holds_on_at_jam = false;
    let mut emcy = Vec::new();
    let t0 = Instant::now();
    for ms in 0..2000u32 {
        if ms % 100 == 0 && jam_at.is_none() {
            // Refused once the rig has tripped.
            let _ = s.rig.jog(0, 1.0).await;
        }
        tokio::time::sleep(Duration::from_millis(1)).await;
        while let Ok(t) = tap.try_recv() {
            let id = t.frame.id();
            if (0x081..=0x086).contains(&id) && t.frame.payload().len() >= 2 {
                let code = u16::from_le_bytes([t.frame.payload()[0], t.frame.payload()[1]]);
                emcy.push((id - 0x080, code));
            }
        }
        // The joints stay where the chains assemble throughout.
        assert!(s.sim.platform_pose().is_some(), "no pose at {ms} ms");
        match (s.sim.jammed(), jam_at, free_at) {
            (true, None, _) => {
                jam_at = Some(t0.elapsed());
                holds_on_at_jam =
                    (2..=6u8).all(|n| s.sim.drive(n).unwrap().with_drive(|d| d.is_power_enabled()));
            }
            (false, Some(_), None) => free_at = Some(t0.elapsed()),
            _ => {}
        }
    }
    let jam_at = jam_at.expect("the mechanism jams");
    let free_at = free_at.expect("the jam is released");
    assert!(jam_at > Duration::from_millis(300), "jammed at {jam_at:?}");
    assert!(
        free_at - jam_at < Duration::from_millis(500),
        "{jam_at:?} -> {free_at:?}"
    );
    assert_eq!(s.sim.jam_count(), 1);
    assert!(
        holds_on_at_jam,
        "the other axes hold enabled when the jam starts"
    );
    // The jogged drive trips its following error; the rig stops every axis.
    assert!(emcy.contains(&(1, 0x8611)), "EMCY {emcy:04X?}");
    assert_eq!(s.sim.drive(1).unwrap().state(), State::Fault);
    assert_faulted_naming(&s, "theta1 (node 1): EMCY 0x8611");
    assert_faulted_naming(&s, "following error");
    for n in 1..=6u8 {
        let d = s.sim.drive(n).unwrap();
        assert!(
            !d.with_drive(|d| d.is_power_enabled()),
            "node {n}: {}",
            d.state()
        );
        assert!(!d.with_drive(|d| d.is_stalled()), "node {n} still stalled");
    }
    let st = s.rig.status();
    for (j, (a, sim)) in st.axes.iter().zip(s.sim.joint_state()).enumerate() {
        assert!(
            a.velocity.abs() < 1e-6 && sim.vel == 0.0,
            "axis {j}: {a:?} {sim:?}"
        );
    }
    // Held at the last assembled configuration, just short of the bind.
    let held = s.sim.joint_state()[0].pos - theta0;
    assert!(
        held > 0.3 && held < 0.45,
        "theta1 held {held} rad from its start"
    );
    assert!(s.sim.platform_pose().is_some());

    // Reset, and jog back: the mechanism moves again.
    s.rig.fault_reset().await.unwrap();
    assert_eq!(s.rig.status().state, RigState::Ready);
    // Backwards from the start: the fault left the forward jog's target velocity in the
    // drive, and enabling it in profile velocity mode before the new target ran it forwards.
    let reset_at = s.sim.joint_state()[0].pos;
    s.rig.jog(0, -1.0).await.unwrap();
    for ms in 0..300 {
        if ms % 100 == 99 {
            s.rig.jog(0, -1.0).await.unwrap();
        }
        tokio::time::sleep(Duration::from_millis(1)).await;
        let now = s.sim.joint_state()[0];
        assert!(
            now.pos <= reset_at + 1e-9 && now.vel <= 1e-9,
            "theta1 moved forwards at {ms} ms: {now:?} from {reset_at}"
        );
    }
    s.rig.jog_stop().await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    let back = s.sim.joint_state()[0].pos - theta0;
    assert!(
        back < held - 0.2,
        "theta1 at {back} rad after jogging back from {held}"
    );
    assert!(!s.sim.jammed());
    assert_eq!(s.sim.jam_count(), 1);
    assert!(s.sim.platform_pose().is_some());
    assert_eq!(s.rig.status().state, RigState::Ready);
}

#[tokio::test(start_paused = true)]
async fn a_simulated_platform_that_never_assembled_does_not_jam() {
    let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let bus = SimBus::new();
    let opts = SimOptions {
        // Out of reach: the arms start at 0 and the platform has no pose.
        start_pose: [1.0, 1.0, 0.0],
        ..SimOptions::from_profile(&base)
    };
    let sim = SimRig::spawn_with(&base, &bus, opts);
    tokio::time::sleep(Duration::from_millis(2)).await;
    let js = sim.joint_state();
    let profile = profile_for([js[0].pos, js[1].pos, js[2].pos]);
    let rig = rig::connect(&profile, UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .unwrap();
    // Backwards theta1 never meets a configuration that assembles (forwards it does,
    // after about 0.46 rad, and from there on the chains bind as any assembled ones).
    for ms in 0..1000u32 {
        if ms % 100 == 0 {
            rig.jog(0, -1.0).await.unwrap();
        }
        tokio::time::sleep(Duration::from_millis(1)).await;
        assert!(sim.platform_pose().is_none(), "a pose at {ms} ms");
        assert!(!sim.jammed(), "jammed at {ms} ms");
    }
    rig.jog_stop().await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(
        sim.joint_state()[0].pos < -0.9,
        "{:?}",
        sim.joint_state()[0]
    );
    assert_eq!(sim.jam_count(), 0);
    assert!(rig.status().faults.is_empty(), "{:?}", rig.status().faults);
}

#[tokio::test(start_paused = true)]
async fn jog_on_the_simulated_rig_moves_and_the_dead_man_stops() {
    let s = setup(UnlockSet::ALL).await;
    let p0 = s.rig.status().axes[0].position;
    for _ in 0..5 {
        s.rig.jog(0, 0.5).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let p1 = s.rig.status().axes[0].position;
    assert!(p1 - p0 > 0.1, "{p0} -> {p1}");
    tokio::time::sleep(Duration::from_millis(800)).await;
    let st = s.rig.status();
    assert_eq!(st.state, RigState::Connected);
    assert!(st.axes[0].velocity.abs() < 1e-3, "{}", st.axes[0].velocity);
    assert_eq!(s.sim.jam_count(), 0);
}

async fn homed_moving(s: &Setup) -> tokio::task::JoinHandle<Result<(), rig::RigError>> {
    s.rig.home().await.unwrap();
    let mut target = s.rig.status().axes.map(|a| a.position);
    target[0] += 0.3;
    target[3] += 0.1;
    let r = s.rig.clone();
    let mv = tokio::spawn(async move { r.move_to(target, 2.0).await });
    tokio::time::sleep(Duration::from_millis(300)).await;
    mv
}

fn assert_faulted_naming(s: &Setup, name: &str) {
    let st = s.rig.status();
    assert_eq!(st.state, RigState::Faulted);
    assert!(
        st.faults.iter().any(|f| f.reason.contains(name)),
        "{:?}",
        st.faults
    );
}

#[tokio::test(start_paused = true)]
async fn emcy_of_a_simulated_drive_stops_every_axis_within_the_reaction_time() {
    let s = setup(UnlockSet::ALL).await;
    let mv = homed_moving(&s).await;
    let mut tap = s.bus.tap();
    let t0 = Instant::now();
    s.sim
        .drive(2)
        .unwrap()
        .inject_fault(InjectedFault::OverCurrent);
    let reaction = Duration::from_secs_f64(s.profile.limits.reaction_time_s);
    let last = fixtures::quick_stops(&mut tap, reaction).await;
    assert!(last - t0 <= reaction);
    let e = mv.await.unwrap().unwrap_err();
    assert!(
        e.to_string().contains("theta2 (node 2): EMCY 0x2310"),
        "{e}"
    );
    tokio::time::sleep(Duration::from_millis(600)).await;
    assert_faulted_naming(&s, "theta2 (node 2): EMCY 0x2310");
    for j in [0, 2, 3, 4, 5] {
        let st = s.sim.drive(j as u8 + 1).unwrap().state();
        assert!(
            matches!(st, State::SwitchOnDisabled | State::QuickStopActive),
            "node {}: {st}",
            j + 1
        );
    }
    s.rig.fault_reset().await.unwrap();
    assert_eq!(s.rig.status().state, RigState::Ready);
}

#[tokio::test(start_paused = true)]
async fn lost_heartbeat_of_a_simulated_drive_stops_every_axis() {
    let s = setup(UnlockSet::ALL).await;
    let mv = homed_moving(&s).await;
    let mut tap = s.bus.tap();
    s.sim.drive(6).unwrap().set_heartbeat_muted(true);
    // detection needs the consumer time (150 ms) after the last heartbeat
    let timeout = Duration::from_millis(u64::from(s.profile.bus.heartbeat_timeout_ms))
        + Duration::from_secs_f64(s.profile.limits.reaction_time_s);
    fixtures::quick_stops(&mut tap, timeout).await;
    let e = mv.await.unwrap().unwrap_err();
    assert!(
        e.to_string().contains("delta3 (node 6): heartbeat lost"),
        "{e}"
    );
    assert_faulted_naming(&s, "delta3 (node 6): heartbeat lost");
}

#[tokio::test(start_paused = true)]
async fn following_error_on_a_stalled_simulated_axis_stops_every_axis() {
    let s = setup(UnlockSet::ALL).await;
    let mv = homed_moving(&s).await;
    let mut tap = s.bus.tap();
    s.sim.drive(4).unwrap().set_stalled(true);
    fixtures::quick_stops(&mut tap, Duration::from_secs(1)).await;
    let e = mv.await.unwrap().unwrap_err();
    assert!(e.to_string().contains("delta1 (node 4)"), "{e}");
    assert_faulted_naming(&s, "following error");
}

#[tokio::test(start_paused = true)]
async fn dropped_pvt_records_underflow_a_simulated_drive_and_stop_every_axis() {
    let s = setup(UnlockSet::ALL).await;
    let mv = homed_moving(&s).await;
    let mut tap = s.bus.tap();
    s.bus.set_faults(pkmctl::can::Faults {
        drop_fraction: 1.0,
        ids: Some(0x301..=0x301),
        ..Default::default()
    });
    fixtures::quick_stops(&mut tap, Duration::from_secs(2)).await;
    let e = mv.await.unwrap().unwrap_err();
    assert!(e.to_string().contains("theta1 (node 1)"), "{e}");
}

#[tokio::test(start_paused = true)]
async fn bus_off_stops_the_rig_naming_the_bus() {
    let s = setup(UnlockSet::ALL).await;
    let mv = homed_moving(&s).await;
    s.bus.set_bus_off(true);
    let e = mv.await.unwrap().unwrap_err();
    assert!(e.to_string().contains("bus-off"), "{e}");
    assert_faulted_naming(&s, "bus-off");
}

#[tokio::test(start_paused = true)]
async fn estop_on_the_simulated_rig_stops_every_axis_at_once() {
    let s = setup(UnlockSet::ALL).await;
    let mv = homed_moving(&s).await;
    let mut tap = s.bus.tap();
    let t0 = Instant::now();
    s.rig.estop("test");
    let last = fixtures::quick_stops(&mut tap, Duration::from_millis(10)).await;
    assert!(last - t0 <= Duration::from_millis(1));
    assert!(mv.await.unwrap().is_err());
    tokio::time::sleep(Duration::from_millis(800)).await;
    for n in 1..=6u8 {
        let st = s.sim.drive(n).unwrap().state();
        assert_eq!(st, State::SwitchOnDisabled, "node {n}");
    }
    assert_eq!(s.rig.status().state, RigState::EStopped);
}

#[tokio::test(start_paused = true)]
async fn locked_axes_of_the_simulated_rig_never_get_motion_frames() {
    let unlocked = UnlockSet::from_chains(&[1]).unwrap();
    let s = setup(unlocked).await;
    let mut tap = s.bus.tap();
    s.rig.home().await.unwrap();
    let mut target = s.rig.status().axes.map(|a| a.position);
    target[1] += 0.1;
    s.rig.move_to(target, 1.0).await.unwrap();
    while let Ok(t) = tap.try_recv() {
        let id = t.frame.id();
        for n in 5..=6u16 {
            assert!(
                id != 0x300 + n && id != 0x400 + n,
                "motion frame {} to locked node {n}",
                t.frame
            );
            if id == 0x200 + n {
                assert_eq!(t.frame.payload()[1] & 0x10, 0, "{}", t.frame);
            }
        }
    }
    assert_eq!(s.sim.jam_count(), 0);
}

/// Homed to the guide ends with the arms held, the carriages drag chain 2's arm through its
/// stretched position: the simulated platform assembles, but with that arm in the other
/// working mode, which the model (and every plan) does not describe. The move to the start
/// says so, naming the chain, rather than "does not assemble" or a move in the wrong mode.
#[tokio::test(start_paused = true)]
async fn the_move_to_start_names_an_arm_left_in_the_other_working_mode_by_homing() {
    let s = setup(UnlockSet::ALL).await;
    s.rig.home().await.unwrap();
    assert!(s.sim.platform_pose().is_some(), "the platform assembles");
    let plan = plan_3prrr(&s.profile);
    let from: [f64; 6] = std::array::from_fn(|i| s.rig.status().axes[i].position);
    let e = transfer_plan(&s.profile, &plan, &from)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("where the rig stands: chain 2 stands in the other working mode"),
        "{e}"
    );
    assert_eq!(s.sim.jam_count(), 0);
}

/// A profile that names the wrong family for a drive is refused at connect, naming the
/// drive: streaming CSP targets to an EPOS2 (or PVT records to an EPOS4) would fault it.
#[tokio::test(start_paused = true)]
async fn connect_refuses_a_profile_that_names_the_other_drive_family() {
    let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let bus = SimBus::new();
    let _sim = SimRig::spawn(&base, &bus);
    let mut wrong = base.clone();
    for a in &mut wrong.axis {
        if a.node_id == 3 {
            a.drive = DriveFamily::Epos4;
        }
    }
    let e = rig::connect(&wrong, UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .err()
        .unwrap();
    let msg = e.to_string();
    assert!(matches!(e, rig::RigError::Identity { .. }), "{msg}");
    assert!(
        msg.contains("theta3 (node 3)")
            && msg.contains("names an EPOS4")
            && msg.contains("an EPOS2"),
        "{msg}"
    );
}

/// The rig of `profile_for` on a detached mechanism (each motor turns its own axis alone:
/// nothing can jam), connected with `adjust` applied to the profile, and homed.
async fn homed_detached(adjust: impl FnOnce(&mut Profile)) -> Setup {
    let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let bus = SimBus::new();
    let opts = SimOptions {
        mechanism: Mechanism::Detached,
        ..SimOptions::from_profile(&base)
    };
    let sim = SimRig::spawn_with(&base, &bus, opts);
    tokio::time::sleep(Duration::from_millis(2)).await;
    let js = sim.joint_state();
    let mut profile = profile_for([js[0].pos, js[1].pos, js[2].pos]);
    adjust(&mut profile);
    let rig = rig::connect(&profile, UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .unwrap();
    rig.home().await.unwrap();
    Setup {
        bus,
        sim,
        rig,
        profile,
    }
}

/// Every drive falls silent half-way through a move (its CAN link gone) with a 600 ms
/// heartbeat timeout: the records were all sent and the master's clock runs out before
/// the heartbeat watch would notice, but no drive confirms the end, so the move is never
/// done: it ends in a fault naming why.
#[tokio::test(start_paused = true)]
async fn a_move_whose_drives_fall_silent_mid_way_is_never_done() {
    let s = homed_detached(|p| {
        p.bus.heartbeat_timeout_ms = 600;
        // 20 records of 50 ms: the whole move fits the drives' buffers at the start.
        p.bus.ipm_record_ms = 50;
    })
    .await;
    let st = s.rig.status();
    let mut target: [f64; 6] = std::array::from_fn(|i| st.axes[i].position);
    for t in &mut target[..3] {
        *t -= 0.05;
    }
    let rig = s.rig.clone();
    let moving = tokio::spawn(async move { rig.move_to(target, 1.0).await });
    tokio::time::sleep(Duration::from_millis(500)).await;
    for n in 1..=6 {
        let port = s.bus.find_port(&format!("drive{n}")).unwrap();
        assert!(s.bus.unplug(port));
    }
    let r = moving.await.unwrap();
    let e = r
        .expect_err("a move no drive confirmed is not done")
        .to_string();
    // The stale-feedback watchdog catches it first (5 SYNCs, long before the 600 ms
    // heartbeat); the end confirmation and the heartbeat stand behind it.
    assert!(
        e.contains("stale feedback") || e.contains("heartbeat lost") || e.contains("not confirmed"),
        "{e}"
    );
    assert_eq!(s.rig.status().state, RigState::Faulted);
}

/// The same move with the drives alive is done once they confirm it: target reached,
/// standing within the end tolerance of the last point.
#[tokio::test(start_paused = true)]
async fn a_move_is_done_once_every_drive_confirms_its_end() {
    let s = homed_detached(|p| p.bus.ipm_record_ms = 50).await;
    let st = s.rig.status();
    let mut target: [f64; 6] = std::array::from_fn(|i| st.axes[i].position);
    for t in &mut target[..3] {
        *t -= 0.05;
    }
    s.rig.move_to(target, 1.0).await.unwrap();
    let st = s.rig.status();
    for (a, t) in st.axes.iter().zip(target) {
        assert!((a.position - t).abs() <= 0.01, "{a:?} vs {t}");
        assert!(a.statusword & (1 << 10) != 0, "{a:?}");
    }
}

/// An orderly disconnect disables every drive and disarms its heartbeat consumer before
/// the console's heartbeat stops: however long the pause, no drive faults (a real EPOS2
/// left watching a silent master does, EMCY 0x8130), and the next connect meets none.
#[tokio::test(start_paused = true)]
async fn an_orderly_disconnect_leaves_no_drive_watching_and_a_reconnect_meets_no_fault() {
    let s = setup(UnlockSet::ALL).await;
    s.rig.home().await.unwrap();
    let mut tap = s.bus.tap();
    s.rig.clone().disconnect().await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    for &node in s.sim.nodes() {
        let d = s.sim.drive(node.get()).unwrap();
        assert_ne!(d.state(), State::Fault, "node {node}");
        assert!(!d.with_drive(|d| d.is_power_enabled()), "node {node}");
        let armed = d.with_drive(|d| d.od().get_u32(0x1016, 1).unwrap());
        assert_eq!(armed, 0, "node {node}: consumer 0x1016:1");
    }
    while let Ok(t) = tap.try_recv() {
        let id = t.frame.id();
        assert!(
            !(0x081..=0x0FF).contains(&id),
            "EMCY after disconnect: {}",
            t.frame
        );
    }
    let rig2 = rig::connect(&s.profile, UnlockSet::ALL, Box::new(s.bus.connect("again")))
        .await
        .unwrap();
    assert!(rig2.status().faults.is_empty());
    rig2.home().await.unwrap();
}

/// Defence in depth: at connect every drive gets its own limits (0x607D from the stroke,
/// 0x60C5, the current limits), read back; streamed past its stroke (the rig's own move,
/// which checks no stroke), the drive faults by itself: software position limit, EMCY
/// 0xFF09, and every axis stops.
#[tokio::test(start_paused = true)]
async fn a_drive_streamed_past_its_stroke_faults_by_itself() {
    let s = homed_detached(|p| p.bus.ipm_record_ms = 50).await;
    let d4 = s.sim.drive(4).unwrap();
    let stroke_qc = 0.3 / 0.01 * 3.5 * 4096.0;
    let (min, max, acc, cont, peak) = d4.with_drive(|d| {
        let od = d.od();
        (
            od.get_i32(0x607D, 1).unwrap(),
            od.get_i32(0x607D, 2).unwrap(),
            od.get_u32(0x60C5, 0).unwrap(),
            od.get_u16(0x6410, 1).unwrap(),
            od.get_u16(0x6410, 2).unwrap(),
        )
    });
    assert_eq!((min, max), (-stroke_qc as i32, stroke_qc as i32));
    assert_eq!(acc, 50_000);
    // The profile's motor.continuous_current_a and peak_current_a, in mA.
    assert_eq!((cont, peak), (4396, 8790));
    let d1 = s.sim.drive(1).unwrap();
    let r = d1.with_drive(|d| {
        (
            d.od().get_i32(0x607D, 1).unwrap(),
            d.od().get_i32(0x607D, 2).unwrap(),
        )
    });
    assert_eq!(r, (i32::MIN, i32::MAX), "no revolute range in the profile");
    let st = s.rig.status();
    let mut target: [f64; 6] = std::array::from_fn(|i| st.axes[i].position);
    target[3] = -0.32;
    let e = s.rig.move_to(target, 1.0).await.unwrap_err().to_string();
    assert!(e.contains("delta1 (node 4)") && e.contains("0xFF09"), "{e}");
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(d4.state(), State::Fault);
}

/// A drive that will not take a limit refuses the connect, naming the drive and object.
#[tokio::test(start_paused = true)]
async fn connect_refuses_a_drive_that_does_not_take_its_limits() {
    let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let bus = SimBus::new();
    let sim = SimRig::spawn(&base, &bus);
    sim.drive(5)
        .unwrap()
        .refuse_sdo(Some((0x607D, 0x0609_0030)));
    let e = rig::connect(&base, UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("delta2 (node 5)") && e.contains("0x607D:1"),
        "{e}"
    );
}

/// A drive that acknowledges a limit but keeps its own value refuses the connect, naming
/// the drive, the object and both values: the limit the console relies on is not there.
#[tokio::test(start_paused = true)]
async fn connect_refuses_a_drive_whose_limit_reads_back_otherwise() {
    let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let bus = SimBus::new();
    let sim = SimRig::spawn(&base, &bus);
    let pinned = Some((0x60C5, 0, 10_000u32.to_le_bytes().to_vec()));
    sim.drive(3).unwrap().with_drive(|d| d.pin_object(pinned));
    let e = rig::connect(&base, UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .err()
        .unwrap();
    assert!(matches!(e, rig::RigError::Limit { .. }), "{e}");
    let e = e.to_string();
    assert!(
        e.starts_with("theta3 (node 3): limit 0x60C5:0 reads back 10000, 50000 was written"),
        "{e}"
    );
}
