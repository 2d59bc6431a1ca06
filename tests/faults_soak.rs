//! Soak: 200 executions back to back on the simulated rig (paused clock), one in four with
//! a random fault injected mid-run and recovered from, the way an operator would (clear,
//! reset, home, go on). At the end: no growth in live heap or tokio tasks between the
//! first and the last stretch, no log message dropped, a complete log.

use pkmctl::can::SimBus;
use pkmctl::console::session::{self, SessionHooks, SessionOptions};
use pkmctl::console::{Command, State};
use pkmctl::model::UnlockSet;
use pkmctl::profile::Profile;
use pkmctl::sim::{InjectedFault, SimOptions, SimRig};
use pkmctl::wiring::BusOpener;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicIsize, Ordering};
use std::time::Duration;

/// Live heap bytes of this test binary.
struct Counting;
static LIVE: AtomicIsize = AtomicIsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LIVE.fetch_add(l.size() as isize, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size() as isize, Ordering::Relaxed);
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        LIVE.fetch_add(new as isize - l.size() as isize, Ordering::Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// SplitMix64: the faults and their times are the same on every run.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

const RUNS: usize = 200;

#[tokio::test(start_paused = true)]
async fn two_hundred_executions_with_random_faults_leak_nothing_and_lose_no_log_message() {
    let path = PathBuf::from("profiles/usp-3prrr.toml");
    let profile = Profile::load(&path).unwrap();
    let logs = std::env::temp_dir().join(format!("pkmctl-soak-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&logs);
    let bus = SimBus::new();
    // The 3RRR: the prismatic axes are held, nothing to optimise, every run the same plan.
    let sim = SimRig::spawn_with(
        &profile,
        &bus,
        SimOptions {
            unlocked: UnlockSet::NONE,
            ..SimOptions::from_profile(&profile)
        },
    );
    let opener = BusOpener::new("sim", &profile).on_sim_bus(bus.clone());
    let (h, join) = session::spawn(
        SessionOptions {
            profile,
            profile_path: path,
            bus_uri: "sim".into(),
            log_dir: Some(logs.clone()),
            script_path: None,
            live: None,
        },
        std::sync::Arc::new(opener),
        SessionHooks::default(),
    );
    let settle = |h: &session::SessionHandle| {
        let h = h.clone();
        async move {
            h.wait_until(Duration::from_secs(60), |s| !s.console.state.is_transient())
                .await
                .unwrap_or_else(|s| panic!("stuck in {}", s.console.state))
        }
    };
    // Settled in Ready, or the run's number and the console's reason.
    let settle_ready = |h: &session::SessionHandle, run: usize| {
        let settled = settle(h);
        async move {
            let s = settled.await;
            assert_eq!(
                s.console.state,
                State::Ready,
                "run {run}: {}",
                s.console.reason
            );
        }
    };
    for c in [Command::Connect, Command::Home] {
        h.submit(c).await.unwrap();
        settle(&h).await;
    }
    assert_eq!(h.snapshot().console.state, State::Ready);
    let mut rng = Rng(7);
    let (mut faults, mut done) = (0, 0);
    let mut marks = Vec::new();
    // Back and forth along the paper's line: each run is a new plan; after a fault the same
    // task is planned again from where the rig stopped (a short move to its start).
    let tasks = ["paper-line-back", "paper-line"];
    let mut next = 0;
    for run in 0..RUNS {
        h.submit(Command::Task(tasks[next].into())).await.unwrap();
        h.submit(Command::Optimise).await.unwrap();
        settle_ready(&h, run).await;
        let execute = h.submit(Command::Execute).await;
        if execute.is_err() {
            // Not at the plan's start (after a fault): move there first.
            h.submit(Command::GoToStart).await.unwrap();
            settle_ready(&h, run).await;
            h.submit(Command::Execute).await.unwrap();
        }
        let inject = rng.below(4) == 0;
        if inject {
            // Early in the run, while the arms are still slow: the simulated joints stop
            // independently (each drive on its own ramp), and a stop late in a fast run leaves
            // a pose the move back to the start may refuse as singular.
            tokio::time::sleep(Duration::from_millis(rng.below(80))).await;
            let node = 1 + rng.below(3) as u8;
            match rng.below(3) {
                0 => sim
                    .drive(node)
                    .unwrap()
                    .inject_fault(InjectedFault::OverCurrent),
                1 => sim.drive(node).unwrap().set_heartbeat_muted(true),
                _ => bus.set_drop_fraction(0.5),
            }
            let snap = settle(&h).await;
            // Clear what was injected; the operator resets and homes again.
            sim.drive(node).unwrap().set_heartbeat_muted(false);
            bus.set_drop_fraction(0.0);
            if matches!(snap.console.state, State::Faulted | State::EStopped) {
                faults += 1;
                tokio::time::sleep(Duration::from_millis(300)).await;
                h.submit(Command::Reset).await.unwrap();
                let s = h
                    .wait_until(Duration::from_secs(10), |s| {
                        !s.console.state.is_transient()
                            && !matches!(s.console.state, State::Faulted | State::EStopped)
                    })
                    .await
                    .unwrap_or_else(|s| s);
                assert!(
                    matches!(s.console.state, State::Ready | State::Connected),
                    "run {run}: reset left {} ({}); {:?}",
                    s.console.state,
                    s.console.reason,
                    &s.log_lines[s.log_lines.len().saturating_sub(12)..]
                );
                if s.console.state == State::Connected {
                    h.submit(Command::Home).await.unwrap();
                    settle(&h).await;
                }
            } else {
                assert_eq!(snap.console.state, State::Done, "run {run}");
                done += 1;
                next = 1 - next;
            }
        } else {
            let s = settle(&h).await;
            assert_eq!(
                s.console.state,
                State::Done,
                "run {run}: {}",
                s.console.reason
            );
            done += 1;
            next = 1 - next;
        }
        if run == 19 || run == RUNS - 1 {
            // Let the recorder's thread drain its queue before counting.
            tokio::task::yield_now().await;
            std::thread::sleep(Duration::from_millis(200));
            let tasks = tokio::runtime::Handle::current()
                .metrics()
                .num_alive_tasks();
            marks.push((run, LIVE.load(Ordering::Relaxed), tasks));
        }
    }
    let snap = h.snapshot();
    let status = snap.log_status.clone();
    h.submit(Command::Quit).await.unwrap();
    join.await.unwrap();
    println!("{done} executions done, {faults} faulted and recovered; {marks:?}; log {status}");
    assert!(faults >= 20, "{faults} faults");
    assert!(status.contains(" 0 dropped"), "{status}");
    let log = h.snapshot().log_path.clone().unwrap();
    let s = pkmctl::record::read_log(&log).unwrap();
    assert!(s.complete, "{:?}", s.truncated);
    assert_eq!(s.decode_errors, 0);
    let executions = s
        .topics
        .iter()
        .find(|t| t.topic == "/execution")
        .unwrap()
        .count;
    // A start and an end per execution.
    assert!(
        executions >= 2 * RUNS as u64,
        "{executions} execution messages"
    );
    let plans = s.topics.iter().find(|t| t.topic == "/plan").unwrap().count;
    assert!(plans >= RUNS as u64, "{plans} plans");
    let (_, heap0, tasks0) = marks[0];
    let (_, heap1, tasks1) = marks[1];
    assert_eq!(tasks1, tasks0, "tokio tasks grew: {marks:?}");
    // The MCAP writer keeps an index entry per chunk (a chunk per flush: each transition and
    // each second of wall time, so more on a slow machine), metadata record and attachment for
    // the summary it writes at the end: about 256 bytes each (measured), 320 allowed. Beyond those, a leak of a few
    // kB per run would not fit in the 1 MiB left.
    let indexed = s.chunks + (s.metadata.len() + s.attachments.len()) as u64;
    let budget = (1 << 20) + 320 * indexed as isize;
    assert!(
        heap1 - heap0 < budget,
        "live heap grew by {} bytes over {} runs (budget {budget}: {} chunks, {} metadata, {} attachments): {marks:?}",
        heap1 - heap0,
        RUNS - 20,
        s.chunks,
        s.metadata.len(),
        s.attachments.len()
    );
    eprintln!(
        "heap grew by {} bytes; budget {budget} ({} chunks, {} metadata, {} attachments)",
        heap1 - heap0,
        s.chunks,
        s.metadata.len(),
        s.attachments.len()
    );
    let _ = std::fs::remove_dir_all(&logs);
}
