//! View state of the TUI (which view, cursor, scrub index, the `:` line) and the key handling
//! that turns keys into console `Command`s. Nothing here changes the console directly: the
//! commands go to the session exactly as a script would send them.

use super::geometry::KappaRegion;
use super::keymap::{self, Action};
use super::line::{complete, help_request};
use crate::console::session::Snapshot;
use crate::console::{
    Command, Console, MotionPreview, PARETO_POINTS, ParseError, PlatformDof, State, parse_command,
};
use crate::model::Task;
use crate::profile::TaskFile;
use crate::resolve::{Objective, SchemeKind};
use crossterm::event::{
    KeyCode, KeyEvent, KeyEventKind, KeyModifiers, MouseButton, MouseEvent, MouseEventKind,
};
use std::cell::{Cell, RefCell};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum View {
    Setup,
    Optimisation,
    Workspace,
    Torque,
    Execution,
}

impl View {
    pub const ALL: [View; 5] = [
        View::Setup,
        View::Optimisation,
        View::Workspace,
        View::Torque,
        View::Execution,
    ];
    pub fn title(&self) -> &'static str {
        match self {
            View::Setup => "Setup",
            View::Optimisation => "Optimisation",
            View::Workspace => "Workspace",
            View::Torque => "Torque",
            View::Execution => "Execution",
        }
    }
    pub fn index(&self) -> usize {
        View::ALL.iter().position(|v| v == self).unwrap_or(0)
    }
}

/// What the jog keys move: a joint of Theta (0..6: theta1..3, delta1..3) or a platform dof.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JogTarget {
    Joint(usize),
    Platform(PlatformDof),
}

pub const JOG_TARGETS: [JogTarget; 9] = [
    JogTarget::Joint(0),
    JogTarget::Joint(1),
    JogTarget::Joint(2),
    JogTarget::Joint(3),
    JogTarget::Joint(4),
    JogTarget::Joint(5),
    JogTarget::Platform(PlatformDof::X),
    JogTarget::Platform(PlatformDof::Y),
    JogTarget::Platform(PlatformDof::Alpha),
];

impl JogTarget {
    pub fn name(&self) -> String {
        match self {
            JogTarget::Joint(j) if *j < 3 => format!("theta{}", j + 1),
            JogTarget::Joint(j) => format!("delta{}", j - 2),
            JogTarget::Platform(PlatformDof::X) => "x".into(),
            JogTarget::Platform(PlatformDof::Y) => "y".into(),
            JogTarget::Platform(PlatformDof::Alpha) => "alpha".into(),
        }
    }
    /// Jog speed: slow enough to stop within a reaction time by hand (rad/s or m/s).
    pub fn speed(&self) -> f64 {
        match self {
            JogTarget::Joint(j) if *j < 3 => 0.2,
            JogTarget::Joint(_) => 0.005,
            JogTarget::Platform(PlatformDof::Alpha) => 0.1,
            JogTarget::Platform(_) => 0.005,
        }
    }
    pub fn unit(&self) -> &'static str {
        match self {
            JogTarget::Joint(j) if *j < 3 => "rad/s",
            JogTarget::Platform(PlatformDof::Alpha) => "rad/s",
            _ => "m/s",
        }
    }
    pub fn command(&self, sign: f64) -> Command {
        let velocity = sign * self.speed();
        match *self {
            JogTarget::Joint(axis) => Command::Jog { axis, velocity },
            JogTarget::Platform(dof) => Command::JogPlatform { dof, velocity },
        }
    }
}

/// A held jog key: the dead-man.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JogHold {
    pub sign: f64,
    /// Seconds since the last press or auto-repeat of the jog key.
    pub idle_s: f64,
}

/// Without key-release reports (most terminals) a hold is seen as auto-repeat; a gap longer
/// than this (first repeat delay is 250-660 ms) counts as a release.
pub const JOG_DEADMAN_S: f64 = 0.75;

/// A motion command waiting for the operator's yes, with what it will move.
#[derive(Debug, Clone, PartialEq)]
pub struct Confirm {
    pub command: Command,
    pub preview: MotionPreview,
}

/// The `:` line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CommandLine {
    pub buffer: String,
    pub error: Option<ParseError>,
    /// Position in the history while browsing with Up/Down (None: editing a new line).
    pub browsing: Option<usize>,
    /// What Tab found to complete when it could not choose (the candidates), until the next key.
    pub hint: Option<String>,
}

/// One task of profiles/tasks/, loaded once at start.
#[derive(Debug, Clone)]
pub struct TaskEntry {
    pub name: String,
    pub task: Option<Task>,
    pub error: Option<crate::profile::ConfigError>,
}

impl TaskEntry {
    /// Every `*.toml` of the folder, sorted by name; unreadable ones kept with their error.
    pub fn list(dir: &Path) -> Vec<TaskEntry> {
        let mut paths: Vec<_> = std::fs::read_dir(dir)
            .map(|rd| {
                rd.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                    .collect()
            })
            .unwrap_or_default();
        paths.sort();
        paths
            .into_iter()
            .map(|p| {
                let stem = p
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                match TaskFile::load(&p) {
                    Ok(f) => TaskEntry {
                        name: stem,
                        task: Some(Task::from_file(&f)),
                        error: None,
                    },
                    Err(e) => TaskEntry {
                        name: stem,
                        task: None,
                        error: Some(e),
                    },
                }
            })
            .collect()
    }
}

/// The TUI's own state. The console's state comes from the session's `Snapshot`.
#[derive(Debug)]
pub struct App {
    pub view: View,
    /// Index into `JOG_TARGETS`.
    pub jog_target: usize,
    pub jog: Option<JogHold>,
    /// Sample index into the plan (clamped to the plan when used).
    pub scrub: usize,
    pub command_line: Option<CommandLine>,
    pub command_history: Vec<String>,
    pub help: bool,
    /// What the help overlay shows: None every key and command, Some(word) that command.
    pub help_topic: Option<String>,
    /// The help overlay's first line shown (its text wraps to the screen and scrolls).
    pub help_scroll: usize,
    /// (lines it can scroll, lines it shows) at the overlay's last draw: the keys scroll
    /// within what was drawn.
    pub(crate) help_view: Cell<(usize, usize)>,
    /// Lines back from the newest in the session log and in the faults panel (0: newest).
    pub log_scroll: usize,
    pub fault_scroll: usize,
    /// (session log, faults): how far each could scroll and the lines each showed, at the
    /// last draw.
    pub(crate) logs_view: Cell<[(usize, usize); 2]>,
    /// The optimum of the last Pareto sweep marked on the front (an index into its points).
    pub pareto_cursor: Option<usize>,
    pub confirm_quit: bool,
    /// `g`, `e` or `h` asked first: y or Enter sends the command, any other key drops it.
    pub confirm: Option<Confirm>,
    /// What the TUI itself last said (a dropped confirmation), until the next key.
    pub note: Option<String>,
    pub no_color: bool,
    pub tasks: Vec<TaskEntry>,
    pub task_cursor: usize,
    /// The kappa > limit region of the workspace view, for one (delta, alpha, bounds).
    pub(crate) kappa_cache: RefCell<Option<KappaRegion>>,
}

impl App {
    pub fn new(tasks: Vec<TaskEntry>, no_color: bool) -> App {
        App {
            view: View::Setup,
            jog_target: 0,
            jog: None,
            scrub: 0,
            command_line: None,
            command_history: Vec::new(),
            help: false,
            help_topic: None,
            help_scroll: 0,
            help_view: Cell::new((usize::MAX, 10)),
            log_scroll: 0,
            fault_scroll: 0,
            logs_view: Cell::new([(usize::MAX, 10); 2]),
            pareto_cursor: None,
            confirm_quit: false,
            confirm: None,
            note: None,
            no_color,
            tasks,
            task_cursor: 0,
            kappa_cache: RefCell::new(None),
        }
    }

    /// Tasks from a folder; NO_COLOR from the environment (set and non-empty: no colour).
    pub fn from_env(tasks_dir: &Path) -> App {
        let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
        App::new(TaskEntry::list(tasks_dir), no_color)
    }

    /// Put the task cursor on the console's selected task (at start: the cursor then shows
    /// what is chosen).
    pub fn follow_selection(&mut self, snap: &Snapshot) {
        if let Some(i) = self
            .tasks
            .iter()
            .position(|t| t.name == snap.console.selection.task)
        {
            self.task_cursor = i;
        }
    }

    /// What the cached kappa region was computed for (tests check it is reused).
    pub fn kappa_cache_key(&self) -> Option<super::geometry::RegionKey> {
        self.kappa_cache.borrow().as_ref().map(|r| r.key)
    }

    /// The task of a given name among the listed ones.
    pub fn task(&self, name: &str) -> Option<&Task> {
        self.tasks
            .iter()
            .find(|t| t.name == name || t.task.as_ref().is_some_and(|k| k.name == name))
            .and_then(|t| t.task.as_ref())
    }

    pub fn jog_target(&self) -> JogTarget {
        JOG_TARGETS[self.jog_target % JOG_TARGETS.len()]
    }

    /// The scrub index clamped to a plan of `n` samples.
    pub fn scrub_index(&self, n: usize) -> usize {
        self.scrub.min(n.saturating_sub(1))
    }

    /// Handle one key; returns the commands to send to the session, in order.
    pub fn on_key(&mut self, key: KeyEvent, snap: &Snapshot) -> Vec<Command> {
        let mut out = Vec::new();
        let con = &snap.console;
        if key.kind == KeyEventKind::Release {
            // Only the dead-man cares about releases (terminals that report them).
            if self.jog.is_some() && is_jog_key(&key) {
                self.jog = None;
                out.push(Command::JogStop);
            }
            return out;
        }
        let typing = self.command_line.is_some();
        let ctrl_c =
            key.code == KeyCode::Char('c') && key.modifiers.contains(KeyModifiers::CONTROL);
        let space =
            key.code == KeyCode::Char(' ') && !key.modifiers.contains(KeyModifiers::CONTROL);
        // e-stop before anything else. In the `:` line Space types a space, except while
        // something moves: then the reflex matters more than the character.
        if ctrl_c || (space && (!typing || con.state.is_motion())) {
            self.jog = None;
            // Nothing asked before the e-stop may start after it.
            self.confirm = None;
            out.push(Command::EStop);
            return out;
        }
        // Any key but the held jog key ends the jog.
        if self.jog.is_some() && !(self.view == View::Execution && is_jog_key(&key) && !typing) {
            self.jog = None;
            out.push(Command::JogStop);
        }
        self.note = None;
        if typing {
            out.extend(self.on_command_line_key(key));
            return out;
        }
        if let Some(c) = self.confirm.take() {
            let plain = !key
                .modifiers
                .intersects(KeyModifiers::CONTROL | KeyModifiers::ALT);
            if plain && matches!(key.code, KeyCode::Char('y' | 'Y') | KeyCode::Enter) {
                out.push(c.command);
            } else {
                self.note = Some(format!("{}: not started", c.preview.title));
            }
            return out;
        }
        if self.confirm_quit {
            match key.code {
                KeyCode::Char('y') | KeyCode::Char('Y') | KeyCode::Enter => {
                    self.confirm_quit = false;
                    out.push(Command::Quit);
                }
                KeyCode::Char('n') | KeyCode::Char('N') | KeyCode::Esc | KeyCode::Char('q') => {
                    self.confirm_quit = false
                }
                _ => {}
            }
            return out;
        }
        if self.help {
            self.on_help_key(key);
            return out;
        }
        if key.code == KeyCode::Esc {
            return out;
        }
        if let Some(b) = keymap::lookup(self.view, &key) {
            out.extend(self.act(b.action, snap));
        }
        out
    }

    fn act(&mut self, action: Action, snap: &Snapshot) -> Vec<Command> {
        let con = &snap.console;
        let sel = &con.selection;
        let n_samples = con.plan.as_ref().map_or(0, |p| p.trace.t_s.len());
        let step = (n_samples / 100).max(1);
        match action {
            Action::EStop => vec![Command::EStop],
            Action::NextView => {
                self.view = View::ALL[(self.view.index() + 1) % View::ALL.len()];
                vec![]
            }
            Action::PrevView => {
                self.view = View::ALL[(self.view.index() + View::ALL.len() - 1) % View::ALL.len()];
                vec![]
            }
            Action::GoView(v) => {
                self.view = v;
                vec![]
            }
            Action::OpenCommandLine => {
                self.command_line = Some(CommandLine::default());
                vec![]
            }
            Action::ToggleHelp => {
                self.open_help(None);
                vec![]
            }
            Action::Quit => {
                if con.connected || con.state.is_motion() {
                    self.confirm_quit = true;
                    vec![]
                } else {
                    vec![Command::Quit]
                }
            }
            Action::Reset => vec![Command::Reset],
            Action::Optimise => {
                self.view = View::Optimisation;
                vec![Command::Optimise]
            }
            Action::Pareto => {
                self.view = View::Optimisation;
                vec![Command::Pareto {
                    points: PARETO_POINTS,
                }]
            }
            Action::ToggleAxis(i) => {
                let axis = crate::model::UnlockSet::NONE.with(i, true);
                if sel.unlocked.contains(i) {
                    vec![Command::Lock(axis)]
                } else {
                    vec![Command::Unlock(axis)]
                }
            }
            Action::TaskUp => {
                self.task_cursor = self.task_cursor.saturating_sub(1);
                vec![]
            }
            Action::TaskDown => {
                if self.task_cursor + 1 < self.tasks.len() {
                    self.task_cursor += 1;
                }
                vec![]
            }
            Action::ChooseTask => self
                .tasks
                .get(self.task_cursor)
                .map(|t| vec![Command::Task(t.name.clone())])
                .unwrap_or_default(),
            Action::NextScheme => {
                let next = match sel.scheme {
                    SchemeKind::None => SchemeKind::Prepositioning,
                    SchemeKind::Prepositioning => SchemeKind::Ongoing,
                    SchemeKind::Ongoing => SchemeKind::OngoingSpline { via: 2 },
                    SchemeKind::OngoingSpline { .. } => SchemeKind::None,
                };
                vec![Command::Scheme(next)]
            }
            Action::NextObjective => {
                let next = match sel.objective {
                    Objective::Weighted => Objective::Torque,
                    Objective::Torque => Objective::Kappa,
                    Objective::Kappa => Objective::Energy,
                    Objective::Energy => Objective::Weighted,
                };
                vec![Command::Objective(next)]
            }
            Action::WeightToTorque | Action::WeightToKappa => {
                let d: f64 = if action == Action::WeightToTorque {
                    0.1
                } else {
                    -0.1
                };
                let w = &sel.weights;
                // Move weight from one term to the other, both kept >= 0 (rounded to 0.01).
                let d = d.clamp(-w.w_torque, w.w_kappa);
                let r = |v: f64| (v * 100.0).round() / 100.0;
                vec![Command::Weights {
                    w_torque: r(w.w_torque + d).max(0.0),
                    w_kappa: r(w.w_kappa - d).max(0.0),
                }]
            }
            Action::ScrubBack => {
                self.scrub = self.scrub_index(n_samples).saturating_sub(step);
                vec![]
            }
            Action::ScrubForward => {
                self.scrub = self.scrub_index(n_samples).saturating_add(step);
                self.scrub = self.scrub_index(n_samples);
                vec![]
            }
            Action::ScrubBackFast => {
                self.scrub = self.scrub_index(n_samples).saturating_sub(10 * step);
                vec![]
            }
            Action::ScrubForwardFast => {
                self.scrub = self.scrub_index(n_samples).saturating_add(10 * step);
                self.scrub = self.scrub_index(n_samples);
                vec![]
            }
            Action::ScrubStart => {
                self.scrub = 0;
                vec![]
            }
            Action::ScrubEnd => {
                self.scrub = n_samples.saturating_sub(1);
                vec![]
            }
            Action::Connect => vec![Command::Connect],
            Action::Disconnect => vec![Command::Disconnect],
            Action::Home => self.ask(Command::Home, con),
            Action::GoToStart => self.ask(Command::GoToStart, con),
            Action::Execute => self.ask(Command::Execute, con),
            // One key stops whatever runs: the optimiser is cancelled, motion stopped.
            Action::Stop if con.state == State::Planning => vec![Command::Cancel],
            Action::Stop => vec![Command::Stop],
            Action::JogSelectPrev => {
                self.jog_target = (self.jog_target + JOG_TARGETS.len() - 1) % JOG_TARGETS.len();
                vec![]
            }
            Action::JogSelectNext => {
                self.jog_target = (self.jog_target + 1) % JOG_TARGETS.len();
                vec![]
            }
            Action::ParetoPrev | Action::ParetoNext => {
                self.pareto_cursor = step_on_front(
                    &con.pareto,
                    self.pareto_cursor,
                    action == Action::ParetoNext,
                );
                vec![]
            }
            Action::ParetoChoose => match self.marked_optimum(con) {
                Some(k) => vec![Command::Choose(k)],
                None => {
                    self.note = Some("no optimum marked: Left/Right over the front".into());
                    vec![]
                }
            },
            Action::LogOlder | Action::LogNewer => {
                let [(max, page), _] = self.logs_view.get();
                let page = page.max(1);
                self.log_scroll = if action == Action::LogOlder {
                    self.log_scroll.min(max).saturating_add(page).min(max)
                } else {
                    self.log_scroll.min(max).saturating_sub(page)
                };
                vec![]
            }
            Action::FaultsOlder | Action::FaultsNewer => {
                let [_, (max, _)] = self.logs_view.get();
                self.fault_scroll = if action == Action::FaultsOlder {
                    self.fault_scroll.min(max).saturating_add(1).min(max)
                } else {
                    self.fault_scroll.min(max).saturating_sub(1)
                };
                vec![]
            }
            Action::LogsNewest => {
                self.log_scroll = 0;
                self.fault_scroll = 0;
                vec![]
            }
            Action::JogPlus | Action::JogMinus => {
                let sign = if action == Action::JogPlus { 1.0 } else { -1.0 };
                let mut out = Vec::new();
                if let Some(h) = self.jog
                    && h.sign != sign
                {
                    out.push(Command::JogStop);
                }
                self.jog = Some(JogHold { sign, idle_s: 0.0 });
                // Each press or auto-repeat re-sends the jog: the console keeps it alive.
                out.push(self.jog_target().command(sign));
                out
            }
        }
    }

    /// The marked optimum if it is still one of the sweep's feasible optima on the front.
    pub fn marked_optimum(&self, con: &Console) -> Option<usize> {
        let k = self.pareto_cursor?;
        let p = con.pareto.points.get(k)?;
        (p.feasible() && con.pareto.front().get(k) == Some(&true)).then_some(k)
    }

    /// Open the help overlay at its top, on every key and command or on one command.
    pub fn open_help(&mut self, topic: Option<String>) {
        self.help = true;
        self.help_topic = topic;
        self.help_scroll = 0;
    }

    /// Keys while the help overlay is open: it scrolls, or closes; nothing else happens.
    fn on_help_key(&mut self, key: KeyEvent) {
        let (max, page) = self.help_view.get();
        let page = page.max(1);
        let at = self.help_scroll.min(max);
        self.help_scroll = match key.code {
            KeyCode::Char('?') | KeyCode::Esc | KeyCode::Char('q') => {
                self.help = false;
                0
            }
            KeyCode::Down | KeyCode::Char('j') => at.saturating_add(1),
            KeyCode::Up | KeyCode::Char('k') => at.saturating_sub(1),
            KeyCode::PageDown | KeyCode::Char('f') => {
                at.saturating_add(page.saturating_sub(1).max(1))
            }
            KeyCode::PageUp | KeyCode::Char('b') => {
                at.saturating_sub(page.saturating_sub(1).max(1))
            }
            KeyCode::Home => 0,
            KeyCode::End => max,
            _ => at,
        }
        .min(max);
    }

    /// Scroll what is under the mouse wheel: the help, else the view's list or scrub.
    pub fn scroll(&mut self, down: bool, snap: &Snapshot) -> Vec<Command> {
        if self.help {
            let code = if down { KeyCode::Down } else { KeyCode::Up };
            self.on_help_key(KeyEvent::new(code, KeyModifiers::NONE));
            return vec![];
        }
        let action = match (self.view, down) {
            (View::Setup, false) => Action::TaskUp,
            (View::Setup, true) => Action::TaskDown,
            (View::Workspace | View::Torque, false) => Action::ScrubBack,
            (View::Workspace | View::Torque, true) => Action::ScrubForward,
            (View::Execution, false) => Action::LogOlder,
            (View::Execution, true) => Action::LogNewer,
            (View::Optimisation, false) => Action::ParetoPrev,
            (View::Optimisation, true) => Action::ParetoNext,
        };
        self.act(action, snap)
    }

    /// The mouse: a click on a tab shows its view, the wheel scrolls (`scroll`). A click
    /// does nothing else: nothing moves by mouse.
    pub fn on_mouse(&mut self, ev: MouseEvent, snap: &Snapshot) -> Vec<Command> {
        let mut out = Vec::new();
        // As any key, the mouse ends a jog (the dead-man is the held key).
        if self.jog.is_some() {
            self.jog = None;
            out.push(Command::JogStop);
        }
        match ev.kind {
            MouseEventKind::ScrollDown => out.extend(self.scroll(true, snap)),
            MouseEventKind::ScrollUp => out.extend(self.scroll(false, snap)),
            MouseEventKind::Down(MouseButton::Left)
                if ev.row == 0 && !self.help && self.confirm.is_none() && !self.confirm_quit =>
            {
                if let Some(v) = tab_at(ev.column) {
                    self.view = v;
                }
            }
            _ => {}
        }
        out
    }

    /// A motion command the console would accept waits for a yes, showing what it moves;
    /// one it would refuse (or one that moves nothing) goes at once and the refusal shows.
    fn ask(&mut self, command: Command, con: &Console) -> Vec<Command> {
        match con.preview(&command) {
            Ok(Some(preview)) => {
                self.confirm = Some(Confirm { command, preview });
                vec![]
            }
            Ok(None) | Err(_) => vec![command],
        }
    }

    fn on_command_line_key(&mut self, key: KeyEvent) -> Vec<Command> {
        let Some(cl) = self.command_line.as_mut() else {
            return vec![];
        };
        cl.hint = None;
        match key.code {
            KeyCode::Esc => self.command_line = None,
            KeyCode::Enter => {
                let line = cl.buffer.trim().to_string();
                if line.is_empty() {
                    self.command_line = None;
                    return vec![];
                }
                if let Some(r) = help_request(&cl.buffer) {
                    match r {
                        Ok(topic) => {
                            if self.command_history.last() != Some(&line) {
                                self.command_history.push(line);
                            }
                            self.command_line = None;
                            self.open_help(topic);
                        }
                        Err(e) => cl.error = Some(e),
                    }
                    return vec![];
                }
                match parse_command(&cl.buffer) {
                    Ok(cmds) => {
                        if self.command_history.last() != Some(&line) {
                            self.command_history.push(line);
                        }
                        self.command_line = None;
                        return cmds;
                    }
                    Err(e) => cl.error = Some(super::line::short_error(e)),
                }
            }
            KeyCode::Tab => {
                let tasks: Vec<&str> = self.tasks.iter().map(|t| t.name.as_str()).collect();
                let (buffer, hint) = complete(&cl.buffer, &tasks);
                cl.buffer = buffer;
                cl.hint = hint;
                cl.error = None;
            }
            KeyCode::Backspace => {
                cl.buffer.pop();
                cl.error = None;
            }
            KeyCode::Up => {
                let n = self.command_history.len();
                if n > 0 {
                    let i = cl.browsing.map_or(n - 1, |i| i.saturating_sub(1));
                    cl.browsing = Some(i);
                    cl.buffer = self.command_history[i].clone();
                    cl.error = None;
                }
            }
            KeyCode::Down => {
                if let Some(i) = cl.browsing {
                    if i + 1 < self.command_history.len() {
                        cl.browsing = Some(i + 1);
                        cl.buffer = self.command_history[i + 1].clone();
                    } else {
                        cl.browsing = None;
                        cl.buffer.clear();
                    }
                    cl.error = None;
                }
            }
            KeyCode::Char(c) if !key.modifiers.contains(KeyModifiers::CONTROL) => {
                cl.buffer.push(c);
                cl.error = None;
            }
            _ => {}
        }
        vec![]
    }

    /// Time passes (the run loop calls this on its tick): a jog whose key has not repeated
    /// within `JOG_DEADMAN_S` is released.
    pub fn tick(&mut self, dt_s: f64, snap: &Snapshot) -> Vec<Command> {
        let _ = snap;
        if let Some(h) = self.jog.as_mut() {
            h.idle_s += dt_s;
            if h.idle_s > JOG_DEADMAN_S {
                self.jog = None;
                return vec![Command::JogStop];
            }
        }
        vec![]
    }

    /// The console is e-stopped or faulted: the banner shows.
    pub fn banner(snap: &Snapshot) -> Option<(State, String)> {
        let c = &snap.console;
        matches!(c.state, State::EStopped | State::Faulted).then(|| (c.state, c.reason.clone()))
    }
}

/// The next (or previous) feasible optimum on the front from `at` (none marked: the first or
/// the last), in weight order; stays where it is at the front's end.
fn step_on_front(
    sweep: &crate::console::ParetoSweep,
    at: Option<usize>,
    forward: bool,
) -> Option<usize> {
    let front = sweep.front();
    let on: Vec<usize> = (0..sweep.points.len())
        .filter(|&k| front[k] && sweep.points[k].feasible())
        .collect();
    let next = match at.and_then(|a| on.iter().position(|&k| k == a)) {
        None if forward => on.first(),
        None => on.last(),
        Some(i) if forward => on.get(i + 1).or(on.get(i)),
        Some(i) => on.get(i.saturating_sub(1)),
    };
    next.copied()
}

/// The view whose tab is at column `x` of the header (the titles as drawn: one after the
/// other, a `|` between).
pub fn tab_at(x: u16) -> Option<View> {
    let mut left = 0u16;
    for v in View::ALL {
        let w = v.title().chars().count() as u16;
        if (left..left + w).contains(&x) {
            return Some(v);
        }
        left += w + 1;
    }
    None
}

fn is_jog_key(key: &KeyEvent) -> bool {
    matches!(key.code, KeyCode::Char('+' | '=' | '-' | '_'))
        && !key.modifiers.contains(KeyModifiers::CONTROL)
}
