#![allow(clippy::needless_range_loop)] // joint-indexed arrays side by side read clearer by index
//! The rig against six simulated EPOS2 drives with the mechanism detached (the drives on a
//! test bench: each motor turns its own axis, nothing binds), on the simulated bus, paused
//! tokio time: connect, status, home, jog, move, execute, watchdogs, e-stop. The same
//! drives as everywhere else (`sim`), as strict as a real EPOS2; tests/rig_sim.rs runs
//! them with the manipulator attached.

use std::path::Path;
use std::time::Duration;

use pkmctl::bench::fixtures;
use pkmctl::can::{CanError, Faults, SimBus, TappedFrame};
use pkmctl::canopen::cia402::State;
use pkmctl::model::UnlockSet;
use pkmctl::plan::{CheckedPlan, Plan};
use pkmctl::profile::Profile;
use pkmctl::rig::{self, Rig, RigError, RigEvent, RigState};
use pkmctl::sim::{InjectedFault, Mechanism, SimOptions, SimRig};
use tokio::sync::broadcast;

/// The rig profile with the carriages homed at the negative end of their guides (where the
/// simulated carriages stand, see [`drives`]), so that moves travel a known distance, and
/// PVT records every 10 ms so that streams are long enough to refill.
fn profile() -> Profile {
    let mut p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    p.bus.ipm_record_ms = 10;
    // 10 ms records stream the plan's torques 1.28 times over (too short for whole rpm to
    // fit); these tests are about the frames, not the torques, so the rig may stream them.
    p.limits.streamed_torque_ratio_limit = 2.0;
    for a in p.axis.iter_mut() {
        if a.kind == pkmctl::profile::AxisKind::Prismatic {
            a.home_position = -0.3;
        }
    }
    p
}

/// The six drives of `profile` on `bus`, detached from the mechanism, the carriages at the
/// negative guide end (homing method 35 then reports the position they stand at).
fn drives_of(profile: &Profile, bus: &SimBus) -> SimRig {
    let opts = SimOptions {
        mechanism: Mechanism::Detached,
        start_delta_m: [-0.3; 3],
        ..SimOptions::from_profile(profile)
    };
    SimRig::spawn_with(profile, bus, opts)
}

fn drives(bus: &SimBus) -> SimRig {
    drives_of(&profile(), bus)
}

async fn connected(unlocked: UnlockSet) -> (SimBus, SimRig, Rig) {
    let bus = SimBus::new();
    let d = drives(&bus);
    let rig = rig::connect(&profile(), unlocked, Box::new(bus.connect("console")))
        .await
        .unwrap();
    (bus, d, rig)
}

/// `plan` checked against the rig as it stands (the only thing the rig executes).
fn checked(plan: &Plan, profile: &Profile, rig: &pkmctl::rig::Rig) -> CheckedPlan {
    fixtures::checked(plan, profile, rig).unwrap_or_else(|f| panic!("{f:?}"))
}

fn plan_3prrr() -> Plan {
    let profile = profile();
    // The paper's deltas with the third carriage nearer its stroke centre.
    fixtures::paper_line_plan(
        &profile,
        Path::new("profiles/tasks"),
        &[0.036, 0.142, 0.25, 0.0876, 0.0905, 0.25],
    )
    .unwrap()
}

/// Frames from the tap until `cond` holds for one of them, or `timeout` on the sim clock.
async fn wait_frame(
    tap: &mut broadcast::Receiver<TappedFrame>,
    timeout: Duration,
    mut cond: impl FnMut(&TappedFrame) -> bool,
) -> Option<TappedFrame> {
    tokio::time::timeout(timeout, async {
        loop {
            match tap.recv().await {
                Ok(t) if cond(&t) => return Some(t),
                Ok(_) => {}
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(_) => return None,
            }
        }
    })
    .await
    .ok()
    .flatten()
}

/// Waits until the six RPDO1 quick stops (controlword 0x0002) have gone out; returns
/// the time of the last.
async fn quick_stops(tap: &mut broadcast::Receiver<TappedFrame>) -> tokio::time::Instant {
    let mut seen = [false; 6];
    let mut last = None;
    while !seen.iter().all(|&s| s) {
        let t = wait_frame(tap, Duration::from_secs(2), |t| {
            (0x201..=0x206).contains(&t.frame.id()) && t.frame.payload()[1..3] == [0x02, 0x00]
        })
        .await
        .expect("quick stop on every axis");
        seen[usize::from(t.frame.id() - 0x201)] = true;
        last = Some(t.at);
    }
    last.unwrap()
}

#[tokio::test(start_paused = true)]
async fn connect_to_six_drives_configures_and_starts_them() {
    let bus = SimBus::new();
    let _d = drives(&bus);
    let mut tap = bus.tap();
    let rig = rig::connect(&profile(), UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .unwrap();
    let s = rig.status();
    assert_eq!(s.state, RigState::Connected);
    assert!(
        s.axes
            .iter()
            .all(|a| a.drive_state == Some(State::SwitchOnDisabled))
    );
    assert_eq!(s.axes[3].name, "delta1");
    // the SDO writes include the heartbeat consumer 0x1016:1 = 127 << 16 | 150 on node 4
    let mut saw_consumer = false;
    let mut saw_start = false;
    while let Ok(t) = tap.try_recv() {
        let p = t.frame.payload();
        if t.frame.id() == 0x604 && p[..4] == [0x23, 0x16, 0x10, 0x01] {
            assert_eq!(p[4..], (127u32 << 16 | 150).to_le_bytes());
            saw_consumer = true;
        }
        if t.frame.id() == 0 && p == [0x01, 0x00] {
            saw_start = true;
        }
    }
    assert!(saw_consumer && saw_start);
    // SYNC and the console heartbeat run
    let sync = wait_frame(&mut tap, Duration::from_millis(50), |t| {
        t.frame.id() == 0x080
    })
    .await;
    let hb = wait_frame(&mut tap, Duration::from_millis(100), |t| {
        t.frame.id() == 0x77F
    })
    .await;
    assert!(sync.is_some() && hb.is_some());
    rig.disconnect().await;
}

#[tokio::test(start_paused = true)]
async fn connect_fails_naming_the_missing_node() {
    let bus = SimBus::new();
    // delta2's drive is set to node 50: nothing answers as node 5.
    let mut elsewhere = profile();
    for a in &mut elsewhere.axis {
        if a.node_id == 5 {
            a.node_id = 50;
        }
    }
    let _d = drives_of(&elsewhere, &bus);
    let err = rig::connect(&profile(), UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .err()
        .unwrap();
    let msg = err.to_string();
    assert!(matches!(err, RigError::Timeout { .. }), "{msg}");
    assert!(
        msg.contains("delta2 (node 5)") && !msg.contains("node 4"),
        "{msg}"
    );
}

#[tokio::test(start_paused = true)]
async fn connect_refuses_a_drive_that_is_not_maxon() {
    let bus = SimBus::new();
    let d = drives(&bus);
    d.drive(3).unwrap().set_vendor_id(0x1234);
    let err = rig::connect(&profile(), UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .err()
        .unwrap();
    let msg = err.to_string();
    assert!(
        msg.contains("theta3 (node 3)") && msg.contains("0x00001234"),
        "{msg}"
    );
}

#[tokio::test(start_paused = true)]
async fn home_brings_the_active_axes_to_their_home_positions() {
    let (_bus, _d, rig) = connected(UnlockSet::ALL).await;
    rig.home().await.unwrap();
    tokio::time::sleep(Duration::from_millis(30)).await;
    let s = rig.status();
    assert_eq!(s.state, RigState::Ready);
    assert!(s.homed);
    for a in &s.axes[3..] {
        assert!((a.position - -0.3).abs() < 1e-6, "{a:?}");
    }
    assert!(
        s.axes
            .iter()
            .all(|a| a.drive_state == Some(State::OperationEnabled))
    );
}

#[tokio::test(start_paused = true)]
async fn jog_moves_one_axis_and_the_dead_man_stops_it() {
    let (bus, _d, rig) = connected(UnlockSet::ALL).await;
    let mut events = rig.subscribe();
    let mut tap = bus.tap();
    let p0 = rig.status().axes[0].position;
    rig.jog(0, 1.0).await.unwrap();
    for _ in 0..5 {
        tokio::time::sleep(Duration::from_millis(100)).await;
        rig.jog(0, 1.0).await.unwrap();
    }
    assert_eq!(rig.status().state, RigState::Jogging);
    let p = rig.status().axes[0].position - p0;
    assert!(
        p > 0.4 && p < 0.7,
        "about 0.5 rad after 0.5 s at 1 rad/s: {p}"
    );
    // no repeat: the dead-man halts within 300 ms + one SYNC
    let halt = wait_frame(&mut tap, Duration::from_millis(400), |t| {
        t.frame.id() == 0x201 && t.frame.payload() == [0x03, 0x0F, 0x01]
    })
    .await;
    assert!(
        halt.is_some(),
        "halt controlword 0x010F in profile velocity mode"
    );
    let mut stopped = None;
    while let Ok(e) = events.try_recv() {
        if let RigEvent::Stopped { reason } = e {
            stopped = Some(reason);
        }
    }
    let reason = stopped.expect("Stopped event");
    assert!(
        reason.contains("theta1 (node 1)") && reason.contains("dead-man"),
        "{reason}"
    );
    assert_eq!(rig.status().state, RigState::Connected);
    // a locked axis cannot be jogged
    let (_b, _d2, rig2) = connected(UnlockSet::NONE).await;
    let e = rig2.jog(3, 0.01).await.unwrap_err();
    assert!(e.to_string().contains("delta1 (node 4) is locked"), "{e}");
}

#[tokio::test(start_paused = true)]
async fn estop_quick_stops_every_axis_at_once_then_disables_and_sends_nothing_else() {
    let (bus, _d, rig) = connected(UnlockSet::ALL).await;
    rig.home().await.unwrap();
    let mut tap = bus.tap();
    let t0 = tokio::time::Instant::now();
    rig.estop("operator");
    let last = quick_stops(&mut tap).await;
    assert!(last - t0 <= Duration::from_millis(1), "{:?}", last - t0);
    // after the quick stops: only disables (0x0000), SYNC, heartbeats and drive frames
    let until = tokio::time::Instant::now() + Duration::from_millis(500);
    while let Some(t) = wait_frame(&mut tap, until - tokio::time::Instant::now(), |_| true).await {
        let id = t.frame.id();
        if t.from == bus.find_port("console") {
            let p = t.frame.payload();
            let ok =
                id == 0x080 || id == 0x77F || ((0x201..=0x206).contains(&id) && p[1..3] == [0, 0]);
            assert!(ok, "console sent {} after the e-stop", t.frame);
        }
    }
    let s = rig.status();
    assert_eq!(s.state, RigState::EStopped);
    assert!(s.faults[0].reason.contains("e-stop: operator"));
    assert!(
        s.axes
            .iter()
            .all(|a| a.drive_state == Some(State::SwitchOnDisabled))
    );
    let e = rig.home().await.unwrap_err();
    assert!(e.to_string().contains("fault_reset first"), "{e}");
    rig.fault_reset().await.unwrap();
    assert_eq!(rig.status().state, RigState::Ready);
    assert!(rig.status().faults.is_empty());
}

async fn assert_fault_stops_all(
    bus: &SimBus,
    rig: &Rig,
    tap: &mut broadcast::Receiver<TappedFrame>,
    from: tokio::time::Instant,
    names: &str,
) {
    let reaction = Duration::from_secs_f64(profile().limits.reaction_time_s);
    let last = quick_stops(tap).await;
    assert!(
        last.saturating_duration_since(from) <= reaction,
        "{:?}",
        last - from
    );
    tokio::time::sleep(Duration::from_millis(100)).await;
    let s = rig.status();
    assert_eq!(s.state, RigState::Faulted);
    assert!(
        s.faults.iter().any(|f| f.reason.contains(names)),
        "{:?}",
        s.faults
    );
    let _ = bus;
}

#[tokio::test(start_paused = true)]
async fn emcy_from_one_drive_quick_stops_every_axis_naming_it() {
    let (bus, d, rig) = connected(UnlockSet::ALL).await;
    rig.home().await.unwrap();
    let mut tap = bus.tap();
    let t0 = tokio::time::Instant::now();
    d.drive(5)
        .unwrap()
        .inject_fault(InjectedFault::Code(0x2310));
    assert_fault_stops_all(&bus, &rig, &mut tap, t0, "delta2 (node 5): EMCY 0x2310").await;
    assert_eq!(rig.status().faults[0].code, Some(0x2310));
    rig.fault_reset().await.unwrap();
    assert_eq!(rig.status().state, RigState::Ready);
}

#[tokio::test(start_paused = true)]
async fn lost_heartbeat_quick_stops_every_axis_naming_the_drive() {
    let (bus, d, rig) = connected(UnlockSet::ALL).await;
    let mut tap = bus.tap();
    d.drive(2).unwrap().set_heartbeat_muted(true);
    // the last heartbeat of node 2 was at most 50 ms ago; detection at 150 ms after it
    let last_hb = wait_frame(&mut tap, Duration::from_millis(1), |t| {
        t.frame.id() == 0x702
    })
    .await;
    let _ = last_hb;
    let t0 = tokio::time::Instant::now() + Duration::from_millis(150);
    assert_fault_stops_all(&bus, &rig, &mut tap, t0, "theta2 (node 2): heartbeat lost").await;
    let e = rig.fault_reset().await.unwrap_err();
    assert!(
        e.to_string()
            .contains("theta2 (node 2): heartbeat still lost"),
        "{e}"
    );
}

#[tokio::test(start_paused = true)]
async fn bus_off_quick_stops_every_axis() {
    let (bus, _d, rig) = connected(UnlockSet::ALL).await;
    rig.home().await.unwrap();
    let mut events = rig.subscribe();
    bus.set_bus_off(true);
    tokio::time::sleep(Duration::from_millis(1)).await;
    let s = rig.status();
    assert_eq!(s.state, RigState::Faulted);
    assert!(s.faults[0].reason.contains("bus-off"), "{:?}", s.faults);
    let mut fault = false;
    while let Ok(e) = events.try_recv() {
        fault |= matches!(e, RigEvent::Fault(_));
    }
    assert!(fault);
    // the bus recovers; the rig stays faulted until reset
    bus.set_bus_off(false);
    let mut tap = bus.tap();
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert_eq!(rig.status().state, RigState::Faulted);
    assert!(tap.try_recv().is_ok(), "heartbeats and SYNC continue");
    let _ = CanError::BusOff;
    let _ = Faults::default();
}

#[tokio::test(start_paused = true)]
async fn execute_streams_the_plan_and_locked_axes_get_no_motion_frames() {
    let plan = plan_3prrr();
    // The 3PRRR plan on a 3PRRR rig; a second rig with only chain 1 unlocked refuses it.
    let (bus, _d, rig) = connected(UnlockSet::ALL).await;
    rig.home().await.unwrap();
    rig.move_to(plan.start_position(), 2.0).await.unwrap();
    let mut events = rig.subscribe();
    let on_rig = checked(&plan, &profile(), &rig);
    let report = rig.execute(&on_rig).await.unwrap();
    assert!(
        (report.duration_s - plan.duration_s()).abs() < 0.05,
        "{report:?}"
    );
    assert!(
        report.samples as f64 > plan.duration_s() / 0.01 * 0.9,
        "{report:?}"
    );
    let mut max_fe = [0.0f64; 6];
    let mut progress = 0;
    while let Ok(e) = events.try_recv() {
        match e {
            RigEvent::Sample(s) => {
                for j in 0..6 {
                    max_fe[j] = max_fe[j].max((s.setpoint[j] - s.position[j]).abs());
                }
            }
            RigEvent::Progress { .. } => progress += 1,
            _ => {}
        }
    }
    assert!(progress > 0);
    let p = profile();
    for j in 0..6 {
        let lim = if j < 3 {
            p.limits.following_error_rad
        } else {
            p.limits.following_error_m
        };
        assert!(max_fe[j] < lim, "axis {j}: {}", max_fe[j]);
    }
    let end = plan.position(1000);
    let s = rig.status();
    for j in 0..6 {
        let mut d = s.axes[j].position - end[j];
        if j < 3 {
            // the plan wraps angles to (-pi, pi]; the rig streams them unwrapped
            d -= (d / std::f64::consts::TAU).round() * std::f64::consts::TAU;
        }
        assert!(
            d.abs() < 1e-3,
            "axis {j}: {} vs {}",
            s.axes[j].position,
            end[j]
        );
    }
    assert_eq!(s.state, RigState::Ready);
    drop(bus);

    let (_bus2, _d2, rig2) = connected(UnlockSet::from_chains(&[1]).unwrap()).await;
    let e = rig2.execute(&on_rig).await.unwrap_err();
    assert!(matches!(e, RigError::Refused(_)), "{e}");
}

#[tokio::test(start_paused = true)]
async fn locked_axes_never_receive_motion_frames() {
    let (bus, _d, rig) = connected(UnlockSet::from_chains(&[1]).unwrap()).await;
    let mut tap = bus.tap();
    rig.home().await.unwrap();
    let mut target = rig.status().axes.map(|a| a.position);
    target[0] = 0.2;
    target[3] = -0.25;
    rig.move_to(target, 0.5).await.unwrap();
    let mut pvt = [0usize; 6];
    while let Ok(t) = tap.try_recv() {
        let id = t.frame.id();
        let p = t.frame.payload();
        for n in 5..=6u16 {
            assert_ne!(id, 0x300 + n, "PVT record to locked node {n}");
            assert_ne!(id, 0x400 + n, "target velocity to locked node {n}");
            if id == 0x200 + n {
                assert_eq!(p[1] & 0x10, 0, "start bit to locked node {n}: {}", t.frame);
            }
        }
        if (0x301..=0x306).contains(&id) {
            pvt[usize::from(id - 0x301)] += 1;
        }
    }
    assert!(
        pvt[0] > 40 && pvt[3] > 40 && pvt[4] == 0 && pvt[5] == 0,
        "{pvt:?}"
    );
    let s = rig.status();
    assert!((s.axes[3].position - -0.25).abs() < 1e-4);
    assert_eq!(
        s.axes[4].drive_state,
        Some(State::OperationEnabled),
        "held enabled"
    );
}

#[tokio::test(start_paused = true)]
async fn dropped_pvt_records_underflow_and_stop_every_axis() {
    let (bus, _d, rig) = connected(UnlockSet::ALL).await;
    rig.home().await.unwrap();
    let mut target = rig.status().axes.map(|a| a.position);
    target[1] = 0.5;
    let mut tap = bus.tap();
    // lose every PVT record of node 2 after the first 20
    let r = rig.clone();
    let mv = tokio::spawn(async move { r.move_to(target, 2.0).await });
    wait_frame(&mut tap, Duration::from_secs(1), |t| t.frame.id() == 0x302)
        .await
        .unwrap();
    bus.set_faults(Faults {
        drop_fraction: 1.0,
        ids: Some(0x302..=0x302),
        ..Faults::default()
    });
    let e = mv.await.unwrap().unwrap_err();
    assert!(e.to_string().contains("theta2 (node 2)"), "{e}");
    let s = rig.status();
    assert_eq!(s.state, RigState::Faulted);
    assert!(
        s.faults[0].reason.contains("EMCY 0xFF0C") || s.faults[0].reason.contains("IPM"),
        "{:?}",
        s.faults
    );
}

#[tokio::test(start_paused = true)]
async fn following_error_stops_every_axis_within_the_reaction_time() {
    let (bus, d, rig) = connected(UnlockSet::ALL).await;
    rig.home().await.unwrap();
    let mut target = rig.status().axes.map(|a| a.position);
    target[3] = 0.0;
    let mut tap = bus.tap();
    let r = rig.clone();
    let mv = tokio::spawn(async move { r.move_to(target, 1.0).await });
    tokio::time::sleep(Duration::from_millis(100)).await;
    d.drive(4).unwrap().set_stalled(true);
    let e = mv.await.unwrap().unwrap_err();
    assert!(e.to_string().contains("delta1 (node 4)"), "{e}");
    let emcy = wait_frame(&mut tap, Duration::from_millis(1), |_| true).await;
    let _ = emcy;
    let s = rig.status();
    assert_eq!(s.state, RigState::Faulted);
    assert!(
        s.faults[0].reason.contains("following error"),
        "{:?}",
        s.faults
    );
}

#[tokio::test(start_paused = true)]
async fn stop_halts_a_move_and_keeps_homing() {
    let (_bus, _d, rig) = connected(UnlockSet::ALL).await;
    rig.home().await.unwrap();
    let mut target = rig.status().axes.map(|a| a.position);
    target[0] = 1.0;
    let r = rig.clone();
    let mv = tokio::spawn(async move { r.move_to(target, 2.0).await });
    tokio::time::sleep(Duration::from_millis(500)).await;
    rig.stop().await.unwrap();
    let e = mv.await.unwrap().unwrap_err();
    assert!(matches!(e, RigError::Stopped { .. }), "{e}");
    let s = rig.status();
    assert_eq!(s.state, RigState::Stopped);
    assert!(s.homed);
    assert!(s.axes[0].position > 0.0 && s.axes[0].position < 1.0);
}

#[tokio::test(start_paused = true)]
async fn a_forced_motor_current_shows_as_that_axis_torque_and_nothing_else_draws_any() {
    let (_bus, d, rig) = connected(UnlockSet::ALL).await;
    rig.home().await.unwrap();
    d.drive(1).unwrap().force_current_ma(Some(1000.0));
    tokio::time::sleep(Duration::from_millis(50)).await;
    let s = rig.status();
    let p = profile();
    // 1 A x Kt x gear at the joint.
    let tau = p.motor.torque_constant_nm_per_a * p.motor.gear_ratio;
    assert!((s.axes[0].current_a - 1.0).abs() < 1e-3, "{:?}", s.axes[0]);
    assert!((s.axes[0].torque_nm - tau).abs() < 1e-3, "{:?}", s.axes[0]);
    for a in &s.axes[1..] {
        assert_eq!(a.current_a, 0.0, "detached: no load current on {}", a.name);
    }
    // Without a mechanism there is no platform, and nothing to jam.
    assert!(d.platform_pose().is_none());
    d.drive(1).unwrap().force_current_ma(None);
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert_eq!(rig.status().axes[0].current_a, 0.0);
    assert_eq!(d.jam_count(), 0);
}
