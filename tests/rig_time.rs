//! Time from the frames (issue 13, points 1 and 4): the rig judges the drives by the
//! stamps of their frames, not by when its task got round to them. A stall of the rig
//! task itself is warned about and never blamed on a drive (and past the drives' own
//! heartbeat-consumer time it is the console's fault); a truly silent drive is still
//! caught in time; feedback that stops mid-run stops the rig within a few SYNCs. Paused
//! tokio time, the simulated rig.

use std::path::Path;
use std::time::Duration;

use pkmctl::bench::fixtures;
use pkmctl::can::{Faults, SimBus};
use pkmctl::model::UnlockSet;
use pkmctl::plan::transfer::transfer_plan;
use pkmctl::profile::{AxisKind, Profile};
use pkmctl::rig::{self, Rig, RigEvent, RigState};
use pkmctl::sim::{SimOptions, SimRig};
use tokio::sync::broadcast;
use tokio::time::Instant;

struct Setup {
    bus: SimBus,
    sim: SimRig,
    rig: Rig,
    profile: Profile,
}

/// The prototype's profile with the consumer time `heartbeat_timeout_ms`; for `quick`,
/// the revolute homes where the simulated arms stand and quick prismatic homing.
async fn setup_with(heartbeat_timeout_ms: u16, quick: bool) -> Setup {
    setup_beat(None, heartbeat_timeout_ms, quick).await
}

/// [`setup_with`], with the console's heartbeat period `heartbeat_period_ms` if given.
async fn setup_beat(
    heartbeat_period_ms: Option<u16>,
    heartbeat_timeout_ms: u16,
    quick: bool,
) -> Setup {
    let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let bus = SimBus::new();
    let sim = SimRig::spawn_with(&base, &bus, SimOptions::from_profile(&base));
    tokio::time::sleep(Duration::from_millis(2)).await;
    let js = sim.joint_state();
    let mut profile = base.clone();
    for a in profile.axis.iter_mut().filter(|_| quick) {
        match a.kind {
            AxisKind::Revolute => a.home_position = js[usize::from(a.chain) - 1].pos,
            AxisKind::Prismatic => {
                a.homing_method = -4;
                a.home_position = -0.3;
                a.homing_speed_rpm = 3000;
            }
        }
    }
    profile.bus.heartbeat_timeout_ms = heartbeat_timeout_ms;
    if let Some(p) = heartbeat_period_ms {
        profile.bus.heartbeat_period_ms = p;
    }
    let rig = rig::connect(&profile, UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .unwrap();
    Setup {
        bus,
        sim,
        rig,
        profile,
    }
}

async fn setup(heartbeat_timeout_ms: u16) -> Setup {
    setup_with(heartbeat_timeout_ms, true).await
}

/// Homes, then starts the move from where the rig stands to the paper line's start.
async fn home_and_run_to_the_paper_line(
    s: &Setup,
) -> tokio::task::JoinHandle<Result<rig::ExecutionReport, rig::RigError>> {
    s.rig.home().await.unwrap();
    let plan = fixtures::paper_line_plan(
        &s.profile,
        Path::new("profiles/tasks"),
        &[0.036, 0.142, 0.25, 0.0876, 0.0905, 0.25],
    )
    .unwrap();
    let from: [f64; 6] = std::array::from_fn(|i| s.rig.status().axes[i].position);
    let transfer = transfer_plan(&s.profile, &plan, &from).unwrap();
    let checked = fixtures::checked(&transfer, &s.profile, &s.rig).unwrap();
    let r = s.rig.clone();
    tokio::spawn(async move { r.execute(&checked).await })
}

fn logs(events: &mut broadcast::Receiver<RigEvent>) -> Vec<String> {
    let mut out = Vec::new();
    while let Ok(e) = events.try_recv() {
        if let RigEvent::Log(l) = e {
            out.push(l);
        }
    }
    out
}

#[tokio::test(start_paused = true)]
async fn a_300_ms_stall_of_the_rig_task_is_warned_about_and_blamed_on_no_drive() {
    // The drives' consumer time (600 ms) outlasts the stall: nobody has faulted.
    let s = setup(600).await;
    let mut events = s.rig.subscribe();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let t0 = Instant::now();
    s.rig.stall_task_for_test(Duration::from_millis(300)).await;
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let st = s.rig.status();
    // Six heartbeats per drive queued meanwhile, all stamped on time: no drive was silent.
    assert_eq!(st.state, RigState::Connected, "{:?}", st.faults);
    assert!(st.faults.is_empty(), "{:?}", st.faults);
    let logs = logs(&mut events);
    let warning = logs
        .iter()
        .find(|l| l.starts_with("console stall"))
        .unwrap_or_else(|| panic!("no stall warning in {logs:?}"));
    let late_ms: u64 = warning["console stall: the rig task ran up to ".len()..]
        .split(' ')
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{warning}"));
    assert!(
        (250..=300).contains(&late_ms) && warning.contains("no drive is blamed"),
        "{warning}"
    );
    assert!(t0.elapsed() >= Duration::from_millis(1000));
}

/// In real time, not paused: the heartbeat keeper is a thread on the wall clock.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_heartbeat_keeper_beats_for_a_stalled_rig_task_so_no_drive_faults() {
    // The console beats every 100 ms and the drives' consumer time is 300 ms; the rig task
    // stalls 250 ms. Without the keeper the drives would go 250-350 ms without the
    // console's heartbeat; with it the gap stays near 150 ms.
    let s = setup_beat(Some(100), 300, true).await;
    let mut events = s.rig.subscribe();
    tokio::time::sleep(Duration::from_millis(300)).await;
    s.rig.stall_task_for_test(Duration::from_millis(250)).await;
    tokio::time::sleep(Duration::from_millis(800)).await;
    let st = s.rig.status();
    assert_eq!(st.state, RigState::Connected, "{:?}", st.faults);
    assert!(st.faults.is_empty(), "{:?}", st.faults);
    let logs = logs(&mut events);
    let warning = logs
        .iter()
        .find(|l| l.starts_with("console stall"))
        .unwrap_or_else(|| panic!("no stall warning in {logs:?}"));
    assert!(warning.contains("the heartbeat keeper sent"), "{warning}");
    s.rig.disconnect().await;
}

#[tokio::test(start_paused = true)]
async fn a_stall_longer_than_the_drives_consumer_time_is_the_consoles_fault() {
    // 150 ms: the drives stop on their own when the console's heartbeat is that late.
    let s = setup(150).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    s.rig.stall_task_for_test(Duration::from_millis(300)).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let st = s.rig.status();
    assert_eq!(st.state, RigState::EStopped, "{:?}", st.faults);
    let first = &st.faults[0];
    assert_eq!(first.axis, "console", "{:?}", st.faults);
    assert!(
        first.reason.starts_with("console stall")
            && first
                .reason
                .contains("longer than the drives' heartbeat consumer time (150 ms)"),
        "{first:?}"
    );
    // No drive is said to have gone silent: their heartbeats were on time.
    assert!(
        !st.faults
            .iter()
            .any(|f| f.reason.contains("heartbeat lost")),
        "{:?}",
        st.faults
    );
}

#[tokio::test(start_paused = true)]
async fn a_silent_drive_is_caught_within_its_heartbeat_timeout_plus_the_reaction_time() {
    let s = setup(150).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut tap = s.bus.tap();
    let t0 = Instant::now();
    s.sim.drive(5).unwrap().set_heartbeat_muted(true);
    let limit =
        Duration::from_millis(150) + Duration::from_secs_f64(s.profile.limits.reaction_time_s);
    let last = fixtures::quick_stops(&mut tap, limit).await;
    assert!(last - t0 <= limit, "{:?}", last - t0);
    let st = s.rig.status();
    assert_eq!(st.state, RigState::Faulted);
    assert!(
        st.faults[0]
            .reason
            .contains("delta2 (node 5): heartbeat lost"),
        "{:?}",
        st.faults
    );
}

#[tokio::test(start_paused = true)]
async fn feedback_that_stops_mid_run_faults_the_rig_within_k_syncs_and_the_run_is_never_done() {
    // A 600 ms heartbeat timeout: the heartbeat watch alone would take four times as long.
    let s = setup_with(600, false).await;
    let run = home_and_run_to_the_paper_line(&s).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(s.rig.status().state, RigState::Executing);
    let mut tap = s.bus.tap();
    let t0 = Instant::now();
    // Every drive's feedback TPDO (0x281..0x286) is lost from now on; heartbeats go on.
    s.bus.set_faults(Faults {
        drop_fraction: 1.0,
        ids: Some(0x281..=0x286),
        ..Faults::default()
    });
    let k = u32::from(s.profile.bus.feedback_timeout_syncs);
    let sync = Duration::from_millis(u64::from(s.profile.bus.sync_period_ms));
    let limit = sync * k + Duration::from_secs_f64(s.profile.limits.reaction_time_s);
    let last = fixtures::quick_stops(&mut tap, limit).await;
    assert!(last - t0 <= limit, "{:?} > {limit:?}", last - t0);
    let e = run.await.unwrap().unwrap_err();
    assert!(e.to_string().contains("stale feedback"), "{e}");
    let st = s.rig.status();
    assert_eq!(st.state, RigState::Faulted);
    assert!(
        st.faults[0].reason.contains("stale feedback: no TPDO2 for"),
        "{:?}",
        st.faults
    );
    assert!(
        !st.faults
            .iter()
            .any(|f| f.reason.contains("heartbeat lost")),
        "{:?}",
        st.faults
    );
}

#[tokio::test(start_paused = true)]
async fn feedback_handled_after_a_stall_is_judged_at_the_sync_it_answers() {
    // The rig task stalls 120 ms right after a SYNC, mid-run: the drives' answers to that
    // SYNC wait stamped on time while the next SYNC falls due. Each answer is compared
    // with where its axis was meant to be at the SYNC it answers, not at the next one
    // (which would read the lag of the stall as a following error).
    let s = setup_with(600, false).await;
    let run = home_and_run_to_the_paper_line(&s).await;
    // The run starts at the next await: nothing of it is missed.
    let mut events = s.rig.subscribe();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(s.rig.status().state, RigState::Executing);
    s.rig
        .stall_task_after_sync_for_test(Duration::from_millis(120))
        .await;
    let result = run.await.unwrap();
    let st = s.rig.status();
    assert!(result.is_ok(), "{result:?} {:?}", st.faults);
    assert!(st.faults.is_empty(), "{:?}", st.faults);
    let logs = logs(&mut events);
    assert!(
        logs.iter().any(|l| l.starts_with("console stall")),
        "no stall warning in {logs:?}"
    );
}

#[tokio::test(start_paused = true)]
async fn an_estop_from_the_handle_puts_exactly_one_quick_stop_per_drive_on_the_bus() {
    let s = setup(150).await;
    s.rig.home().await.unwrap();
    let mut tap = s.bus.tap();
    let console = s.bus.find_port("console");
    let t0 = Instant::now();
    s.rig.estop("operator");
    let last = fixtures::quick_stops(&mut tap, Duration::from_millis(100)).await;
    assert!(last - t0 <= Duration::from_millis(1), "{:?}", last - t0);
    // The stop thread or the rig task sent them, never both.
    let until = Instant::now() + Duration::from_millis(5);
    while let Ok(Ok(t)) = tokio::time::timeout_at(until, tap.recv()).await {
        if t.from == console && (0x201..=0x206).contains(&t.frame.id()) {
            assert_ne!(t.frame.payload()[1..3], [0x02, 0x00], "a second quick stop");
        }
    }
    assert_eq!(s.rig.status().state, RigState::EStopped);
}
