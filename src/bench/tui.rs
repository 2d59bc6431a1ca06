//! `pkmctl bench tui`: the time to draw one frame into a TestBackend.

use crate::console::session::Snapshot;
use crate::console::{Console, State};
use crate::model::UnlockSet;
use crate::profile::Profile;
use crate::resolve::SchemeKind;
use crate::tui::{App, TaskEntry, View, draw};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A snapshot with the paper's 3PRRR ongoing plan on the paper's line (Table 5 decision
/// variables, rounded), as the tests and the README use.
pub fn demo_snapshot(profile: &Profile, tasks_dir: &Path) -> Option<Snapshot> {
    let plan =
        super::fixtures::paper_line_plan(profile, tasks_dir, &super::fixtures::PAPER_3PRRR_ONGOING)
            .ok()?;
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
    let path = crate::profile::default_profile_path();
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
