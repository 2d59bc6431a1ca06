//! `pkmctl bench tui`: the time to draw one frame into a TestBackend.

use super::app::{App, TaskEntry, View};
use super::render::draw;
use crate::console::session::Snapshot;
use crate::console::{Console, State};
use crate::model::{Task, UnlockSet};
use crate::plan::Plan;
use crate::profile::{Profile, TaskFile};
use crate::resolve::{FINE_SAMPLES, Objective, ProblemSpec, SchemeKind, Weights};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn profile_path() -> PathBuf {
    let local = PathBuf::from("profiles/usp-3prrr.toml");
    if local.exists() {
        local
    } else {
        PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/profiles/usp-3prrr.toml"
        ))
    }
}

/// A snapshot with the paper's 3PRRR ongoing plan on the paper's line (Table 5 decision
/// variables, rounded), as the tests and the README use.
pub fn demo_snapshot(profile: &Profile, tasks_dir: &Path) -> Option<Snapshot> {
    let file = TaskFile::load(&TaskFile::resolve_path("paper-line", tasks_dir)).ok()?;
    let task = Task::from_file(&file);
    let problem = ProblemSpec {
        profile,
        task: &task,
        unlocked: UnlockSet::ALL,
        scheme: SchemeKind::Ongoing,
        objective: Objective::Weighted,
        weights: Weights::from(&profile.cost),
    }
    .problem(FINE_SAMPLES);
    let plan = Plan::build(&problem, &task, &[0.036, 0.142, 0.29, 0.088, 0.091, 0.29]).ok()?;
    let mut console = Console::new(profile.clone());
    console.selection.unlocked = UnlockSet::ALL;
    console.selection.scheme = SchemeKind::Ongoing;
    console.checks = crate::plan::preflight(&plan, profile);
    console.plan = Some(Arc::new(plan));
    console.state = State::Planned;
    Some(Snapshot {
        console,
        version: 1,
        last_refusal: None,
        bus_uri: "sim".into(),
        log_path: None,
        log_status: "not recording".into(),
        log_lines: Vec::new(),
    })
}

/// (width, height, median frame time) at 80x24 and 200x60, over every view.
pub fn frame_times() -> Vec<(u16, u16, Duration)> {
    let path = profile_path();
    let Ok(profile) = Profile::load(&path) else {
        return Vec::new();
    };
    let tasks_dir = crate::profile::TaskFile::tasks_dir_of(&path);
    let Some(snap) = demo_snapshot(&profile, &tasks_dir) else {
        return Vec::new();
    };
    let mut app = App::new(TaskEntry::list(&tasks_dir), false);
    app.scrub = 500;
    let mut out = Vec::new();
    for (w, h) in [(80u16, 24u16), (200, 60)] {
        let Ok(mut term) = Terminal::new(TestBackend::new(w, h));
        let mut times = Vec::new();
        for i in 0..200 {
            app.view = View::ALL[i % View::ALL.len()];
            let t0 = Instant::now();
            let Ok(_) = term.draw(|f| draw(f, &app, &snap));
            times.push(t0.elapsed());
        }
        times.sort();
        out.push((w, h, times[times.len() / 2]));
    }
    out
}
