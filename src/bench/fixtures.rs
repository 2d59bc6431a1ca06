//! The plans the figures and the tests share: built from the shipped profile and tasks at
//! fixed decision variables, so no optimiser run stands between a test and what it tests.

use crate::model::{Task, UnlockSet};
use crate::plan::{CheckFailure, CheckedPlan, Plan};
use crate::profile::{Profile, TaskFile};
use crate::resolve::{FINE_SAMPLES, Objective, ProblemSpec, SchemeKind, Weights};
use crate::rig::Rig;
use std::path::Path;
use std::sync::Arc;

/// The paper's 3PRRR ongoing decision variables (Table 5, rounded): delta0 then deltaf, m.
pub const PAPER_3PRRR_ONGOING: [f64; 6] = [0.036, 0.142, 0.29, 0.088, 0.091, 0.29];

/// The 3PRRR ongoing plan on the paper line (`tasks_dir`/paper-line.toml) at the decision
/// variables `x` (delta0 then deltaf), sampled as a plan is.
pub fn paper_line_plan(profile: &Profile, tasks_dir: &Path, x: &[f64]) -> anyhow::Result<Plan> {
    fixed_plan(
        profile,
        tasks_dir,
        "paper-line",
        UnlockSet::ALL,
        SchemeKind::Ongoing,
        x,
    )
}

/// The plan of `task` (a name in `tasks_dir`) on the machine `unlocked` with `scheme` at the
/// decision variables `x`, weighted objective, sampled as a plan is: no optimiser run.
pub fn fixed_plan(
    profile: &Profile,
    tasks_dir: &Path,
    task: &str,
    unlocked: UnlockSet,
    scheme: SchemeKind,
    x: &[f64],
) -> anyhow::Result<Plan> {
    let path = TaskFile::resolve_path(task, tasks_dir);
    let task = Task::from_file(&TaskFile::load(&path)?);
    let problem = ProblemSpec {
        profile,
        task: &task,
        unlocked,
        scheme,
        objective: Objective::Weighted,
        weights: Weights::from(&profile.cost),
    }
    .problem(FINE_SAMPLES);
    Plan::build(&problem, &task, x).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// `plan` checked against the rig as it stands now.
pub fn checked(
    plan: &Plan,
    profile: &Profile,
    rig: &Rig,
) -> Result<CheckedPlan, Vec<CheckFailure>> {
    CheckedPlan::check(Arc::new(plan.clone()), profile, &rig.standing())
}

/// The bus time of the last of the six quick stops (controlword 0x0002 in a drive's RPDO1,
/// 0x201-0x206) seen on `tap` after now; panics naming the axes missing after `within`.
pub async fn quick_stops(
    tap: &mut tokio::sync::broadcast::Receiver<crate::can::TappedFrame>,
    within: std::time::Duration,
) -> tokio::time::Instant {
    let mut seen = [false; 6];
    let mut last = tokio::time::Instant::now();
    tokio::time::timeout(within, async {
        while !seen.iter().all(|&s| s) {
            let Ok(t) = tap.recv().await else { continue };
            let id = t.frame.id();
            if (0x201..=0x206).contains(&id) && t.frame.payload()[1..3] == [0x02, 0x00] {
                seen[usize::from(id - 0x201)] = true;
                last = t.at;
            }
        }
    })
    .await
    .unwrap_or_else(|_| panic!("quick stop on every axis within {within:?}: {seen:?}"));
    last
}

/// What a script said on the simulated rig: its result, every text line it reported, and the
/// session's log.
pub struct ScriptRun {
    pub result: Result<(), crate::script::ScriptError>,
    pub text: Vec<String>,
    pub log_path: Option<std::path::PathBuf>,
}

/// Runs `lines` (parsed from `file`) in a session on the simulated rig with `profile`, logging
/// under `log_dir`, and quits the session after.
pub async fn run_script_on_sim(
    profile: Profile,
    profile_path: &Path,
    file: &Path,
    lines: &[crate::script::ScriptLine],
    log_dir: &Path,
) -> ScriptRun {
    struct Collect(Vec<String>);
    impl crate::script::Reporter for Collect {
        fn step(
            &mut self,
            _: &crate::script::ScriptLine,
            _: bool,
            _: &str,
            _: &crate::console::session::Snapshot,
        ) {
        }
        fn text(&mut self, text: &str) {
            self.0.push(text.to_string());
        }
    }
    let (handle, join) = crate::wiring::spawn_session(crate::console::session::SessionOptions {
        profile,
        profile_path: profile_path.to_path_buf(),
        bus_uri: "sim".into(),
        log_dir: Some(log_dir.to_path_buf()),
        script_path: None,
        live: None,
    });
    let mut rep = Collect(Vec::new());
    let result = crate::script::run_script(lines, file, &handle, &mut rep).await;
    let _ = handle.submit(crate::console::Command::Quit).await;
    let _ = join.await;
    ScriptRun {
        result,
        text: rep.0,
        log_path: handle.snapshot().log_path.clone(),
    }
}
