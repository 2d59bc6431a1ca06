//! The slcan adapter case, in real time: real TCP does not mix with a paused clock.

use super::run::{Drives, Run};
use super::{Campaign, Case, Outcome};
use crate::can::SimBus;
use crate::console::session::{SessionHooks, SessionOptions};
use crate::console::{Command, State};
use crate::sim::SimRig;
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::time::Duration;
use tokio::time::Instant;

/// The slcan adapter case, in real time: the simulated drives sit behind a second slcan
/// client of an slcan TCP hub (as behind a USB-CAN adapter on the rig), the console
/// connects with `slcan+tcp:`; the fault closes the hub, cutting both TCP connections.
pub async fn run_slcan_case(c: &Campaign, case: Case) -> Outcome {
    use crate::can::slcan::SlcanHub;
    use crate::sim::SlcanBridge;
    let fail_early = |why: String| Outcome::not_run(case, why);
    let hub = match SlcanHub::start().await {
        Ok(h) => h,
        Err(e) => return fail_early(format!("slcan hub: {e}")),
    };
    // Real time on a shared machine: heartbeats with more slack than the rig's 150 ms (600 ms
    // timeout), so a busy scheduler is not taken for a lost drive before the fault.
    let mut profile = c.profile.clone();
    profile.bus.heartbeat_period_ms = 100;
    profile.bus.heartbeat_timeout_ms = 600;
    let bus = SimBus::new();
    let mut opts = crate::sim::SimOptions::from_profile(&profile);
    opts.unlocked = crate::model::UnlockSet::ALL;
    let sim = SimRig::spawn_with(&profile, &bus, opts);
    // The drives sit behind their own adapter on the hub, relayed both ways.
    let bridge =
        match SlcanBridge::connect(&bus, &hub.addr().to_string(), crate::can::Bitrate::B1M).await {
            Ok(b) => b,
            Err(e) => return fail_early(format!("rig-side adapter: {e}")),
        };
    let drives = Drives::of(&sim);
    let log_dir = c.log_dir(&case);
    let _ = std::fs::remove_dir_all(&log_dir);
    let (handle, join) = crate::wiring::spawn_session_with(
        SessionOptions {
            profile: profile.clone(),
            profile_path: c.profile_path.clone(),
            bus_uri: hub.uri(),
            log_dir: Some(log_dir),
            script_path: None,
            live: None,
        },
        SessionHooks {
            planner: Some(c.planner()),
            ..SessionHooks::default()
        },
    );
    let no_quota = Arc::new(AtomicU64::new(u64::MAX));
    let mut run = Run::new(handle, drives, bus, profile.clone(), case, no_quota);
    let mut hub = Some(hub);
    let parts = async {
        let reaction = run.profile.limits.reaction_time_s;
        let deadline_s = f64::from(run.profile.bus.heartbeat_timeout_ms) / 1e3 + reaction;
        if !(run.plan().await
            && run.connect_home().await
            && run.cmd(Command::GoToStart).await
            && run.settle(State::Ready).await
            && run.cmd(Command::Execute).await)
        {
            return (None, None, deadline_s, None);
        }
        tokio::time::sleep(Duration::from_millis(400)).await;
        let injected = Instant::now();
        drop(hub.take());
        let (detected, stopped) = run.watch(injected).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let snap = run.handle.snapshot();
        run.faulted_state = Some(snap.console.state);
        run.faulted_reason = Some(snap.console.reason.clone());
        let detected_s = detected.map(|t| (t - injected).as_secs_f64());
        let stopped_s = stopped.map(|t| (t - injected).as_secs_f64());
        run.judge(&snap, detected_s, stopped_s, deadline_s);
        // Recovery needs the adapter back: a new connection, which is the operator's call.
        (detected_s, stopped_s, deadline_s, None)
    }
    .await;
    let _ = run.handle.submit(Command::Quit).await;
    let _ = tokio::time::timeout(Duration::from_secs(10), join).await;
    let out = run.outcome(parts);
    drop(bridge);
    drop(sim);
    out
}
