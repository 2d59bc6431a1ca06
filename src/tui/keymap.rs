//! The one key-map table: `App::on_key` dispatches through it and the help overlay and the
//! footer hints are generated from it, so what the help says and what the keys do cannot drift.

use super::app::View;
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// A key as the table names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// A printable character (Shift is implied by the character itself).
    Char(char),
    Ctrl(char),
    Code(KeyCode),
}

impl Key {
    pub fn matches(&self, ev: &KeyEvent) -> bool {
        let ctrl = ev.modifiers.contains(KeyModifiers::CONTROL);
        let alt = ev.modifiers.contains(KeyModifiers::ALT);
        match (*self, ev.code) {
            (Key::Char(c), KeyCode::Char(k)) => !ctrl && !alt && k == c,
            (Key::Ctrl(c), KeyCode::Char(k)) => ctrl && k.eq_ignore_ascii_case(&c),
            (Key::Code(a), b) => a == b && !ctrl && !alt,
            _ => false,
        }
    }

    pub fn label(&self) -> String {
        match self {
            Key::Char(' ') => "Space".into(),
            Key::Char(c) => c.to_string(),
            Key::Ctrl(c) => format!("Ctrl-{}", c.to_ascii_uppercase()),
            Key::Code(code) => match code {
                KeyCode::Tab => "Tab".into(),
                KeyCode::BackTab => "S-Tab".into(),
                KeyCode::Enter => "Enter".into(),
                KeyCode::Esc => "Esc".into(),
                KeyCode::Up => "Up".into(),
                KeyCode::Down => "Down".into(),
                KeyCode::Left => "Left".into(),
                KeyCode::Right => "Right".into(),
                KeyCode::PageUp => "PgUp".into(),
                KeyCode::PageDown => "PgDn".into(),
                KeyCode::Home => "Home".into(),
                KeyCode::End => "End".into(),
                KeyCode::F(n) => format!("F{n}"),
                other => format!("{other:?}"),
            },
        }
    }
}

/// Where a binding applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    Global,
    Views(&'static [View]),
}

impl Scope {
    pub fn applies(&self, view: View) -> bool {
        match self {
            Scope::Global => true,
            Scope::Views(vs) => vs.contains(&view),
        }
    }
    pub fn label(&self) -> String {
        match self {
            Scope::Global => "every view".into(),
            Scope::Views(vs) => vs.iter().map(|v| v.title()).collect::<Vec<_>>().join(", "),
        }
    }
}

/// What a key does. Actions that change the console map to `Command`s in `App::on_key`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    EStop,
    NextView,
    PrevView,
    GoView(View),
    OpenCommandLine,
    ToggleHelp,
    Quit,
    Reset,
    Optimise,
    Pareto,
    ToggleAxis(usize),
    TaskUp,
    TaskDown,
    ChooseTask,
    NextScheme,
    NextObjective,
    WeightToTorque,
    WeightToKappa,
    ScrubBack,
    ScrubForward,
    ScrubBackFast,
    ScrubForwardFast,
    ScrubStart,
    ScrubEnd,
    Connect,
    Disconnect,
    Home,
    GoToStart,
    Execute,
    Stop,
    JogSelectPrev,
    JogSelectNext,
    JogPlus,
    JogMinus,
    ParetoPrev,
    ParetoNext,
    ParetoChoose,
    LogOlder,
    LogNewer,
    FaultsOlder,
    FaultsNewer,
    LogsNewest,
}

pub struct Binding {
    pub keys: &'static [Key],
    pub scope: Scope,
    pub action: Action,
    pub help: &'static str,
    /// The footer's word for a view key ("" keeps it out of the footer); bindings with the
    /// same hint share one footer entry.
    pub hint: &'static str,
}

use Key::{Char, Code, Ctrl};

const SCRUB_VIEWS: &[View] = &[View::Workspace, View::Torque];
const SETUP: &[View] = &[View::Setup];
const EXEC: &[View] = &[View::Execution];
const OPT: &[View] = &[View::Optimisation];

/// Keys that move or stop the machine: global, the same in every view, and no view-local key
/// reuses them (tested), so a letter never moves the rig in one view and edits in another.
/// The jog keys only jog in the Execution view, where the jogged axis is shown.
pub const MOTION_KEYS: &[Key] = &[
    Char(' '),
    Ctrl('c'),
    Char('x'),
    Char('h'),
    Char('g'),
    Char('e'),
    Char('+'),
    Char('='),
    Char('-'),
    Char('_'),
];

/// Where the footer also lists the global keys with a hint (the rig's keys).
pub const RIG_FOOTER_VIEWS: &[View] = &[View::Execution];

/// Every key. Order: what the help lists first. The first matching binding wins, so a view's
/// binding must not be shadowed by a global one with the same key (tested).
pub const KEYMAP: &[Binding] = &[
    Binding {
        keys: &[Char(' '), Ctrl('c')],
        scope: Scope::Global,
        action: Action::EStop,
        help: "E-STOP (also in the : line while moving; Ctrl-C always)",
        hint: "",
    },
    Binding {
        keys: &[Char('x')],
        scope: Scope::Global,
        action: Action::Stop,
        help: "stop what runs: the motion (controlled stop) or the optimisation",
        hint: "stop",
    },
    Binding {
        keys: &[Char('h')],
        scope: Scope::Global,
        action: Action::Home,
        help: "home every axis (asks first where homing moves)",
        hint: "home",
    },
    Binding {
        keys: &[Char('g')],
        scope: Scope::Global,
        action: Action::GoToStart,
        help: "go to the plan's start pose (asks first: y or Enter goes)",
        hint: "start",
    },
    Binding {
        keys: &[Char('e')],
        scope: Scope::Global,
        action: Action::Execute,
        help: "execute the plan (asks first: y or Enter goes)",
        hint: "execute",
    },
    Binding {
        keys: &[Char('c')],
        scope: Scope::Global,
        action: Action::Connect,
        help: "connect to the rig",
        hint: "connect",
    },
    Binding {
        keys: &[Char('d')],
        scope: Scope::Global,
        action: Action::Disconnect,
        help: "disconnect",
        hint: "disconnect",
    },
    Binding {
        keys: &[Char('R')],
        scope: Scope::Global,
        action: Action::Reset,
        help: "reset after an e-stop or a fault",
        hint: "reset",
    },
    Binding {
        keys: &[Code(KeyCode::Tab)],
        scope: Scope::Global,
        action: Action::NextView,
        help: "next view",
        hint: "",
    },
    Binding {
        keys: &[Code(KeyCode::BackTab)],
        scope: Scope::Global,
        action: Action::PrevView,
        help: "previous view",
        hint: "",
    },
    Binding {
        keys: &[Code(KeyCode::F(1))],
        scope: Scope::Global,
        action: Action::GoView(View::Setup),
        help: "Setup view",
        hint: "",
    },
    Binding {
        keys: &[Code(KeyCode::F(2))],
        scope: Scope::Global,
        action: Action::GoView(View::Optimisation),
        help: "Optimisation view",
        hint: "",
    },
    Binding {
        keys: &[Code(KeyCode::F(3))],
        scope: Scope::Global,
        action: Action::GoView(View::Workspace),
        help: "Workspace view",
        hint: "",
    },
    Binding {
        keys: &[Code(KeyCode::F(4))],
        scope: Scope::Global,
        action: Action::GoView(View::Torque),
        help: "Torque view",
        hint: "",
    },
    Binding {
        keys: &[Code(KeyCode::F(5))],
        scope: Scope::Global,
        action: Action::GoView(View::Execution),
        help: "Execution view",
        hint: "",
    },
    Binding {
        keys: &[Char(':')],
        scope: Scope::Global,
        action: Action::OpenCommandLine,
        help: "command line (script commands; Enter runs, Esc closes)",
        hint: "",
    },
    Binding {
        keys: &[Char('?')],
        scope: Scope::Global,
        action: Action::ToggleHelp,
        help: "this help",
        hint: "",
    },
    Binding {
        keys: &[Char('q')],
        scope: Scope::Global,
        action: Action::Quit,
        help: "quit (asks first while connected)",
        hint: "",
    },
    Binding {
        keys: &[Char('p')],
        scope: Scope::Global,
        action: Action::Optimise,
        help: "optimise the selection (plan)",
        hint: "",
    },
    Binding {
        keys: &[Char('P')],
        scope: Scope::Global,
        action: Action::Pareto,
        help: "Pareto sweep: 11 weight pairs, max tau vs max kappa",
        hint: "",
    },
    Binding {
        keys: &[Char('1')],
        scope: Scope::Views(SETUP),
        action: Action::ToggleAxis(1),
        help: "lock/unlock prismatic axis 1",
        hint: "axes",
    },
    Binding {
        keys: &[Char('2')],
        scope: Scope::Views(SETUP),
        action: Action::ToggleAxis(2),
        help: "lock/unlock prismatic axis 2",
        hint: "axes",
    },
    Binding {
        keys: &[Char('3')],
        scope: Scope::Views(SETUP),
        action: Action::ToggleAxis(3),
        help: "lock/unlock prismatic axis 3",
        hint: "axes",
    },
    Binding {
        keys: &[Code(KeyCode::Up), Char('k')],
        scope: Scope::Views(SETUP),
        action: Action::TaskUp,
        help: "previous task",
        hint: "task",
    },
    Binding {
        keys: &[Code(KeyCode::Down), Char('j')],
        scope: Scope::Views(SETUP),
        action: Action::TaskDown,
        help: "next task",
        hint: "task",
    },
    Binding {
        keys: &[Code(KeyCode::Enter)],
        scope: Scope::Views(SETUP),
        action: Action::ChooseTask,
        help: "choose the highlighted task",
        hint: "choose",
    },
    Binding {
        keys: &[Char('s')],
        scope: Scope::Views(SETUP),
        action: Action::NextScheme,
        help: "next scheme",
        hint: "scheme",
    },
    Binding {
        keys: &[Char('o')],
        scope: Scope::Views(SETUP),
        action: Action::NextObjective,
        help: "next objective",
        hint: "objective",
    },
    Binding {
        keys: &[Char('w')],
        scope: Scope::Views(SETUP),
        action: Action::WeightToTorque,
        help: "weights: 0.1 from w2 (kappa) to w1 (torque)",
        hint: "weights",
    },
    Binding {
        keys: &[Char('W')],
        scope: Scope::Views(SETUP),
        action: Action::WeightToKappa,
        help: "weights: 0.1 from w1 (torque) to w2 (kappa)",
        hint: "weights",
    },
    Binding {
        keys: &[Code(KeyCode::Left)],
        scope: Scope::Views(SCRUB_VIEWS),
        action: Action::ScrubBack,
        help: "scrub the plan back 1%",
        hint: "scrub",
    },
    Binding {
        keys: &[Code(KeyCode::Right)],
        scope: Scope::Views(SCRUB_VIEWS),
        action: Action::ScrubForward,
        help: "scrub the plan forward 1%",
        hint: "scrub",
    },
    Binding {
        keys: &[Code(KeyCode::PageUp)],
        scope: Scope::Views(SCRUB_VIEWS),
        action: Action::ScrubBackFast,
        help: "scrub back 10%",
        hint: "scrub",
    },
    Binding {
        keys: &[Code(KeyCode::PageDown)],
        scope: Scope::Views(SCRUB_VIEWS),
        action: Action::ScrubForwardFast,
        help: "scrub forward 10%",
        hint: "scrub",
    },
    Binding {
        keys: &[Code(KeyCode::Home)],
        scope: Scope::Views(SCRUB_VIEWS),
        action: Action::ScrubStart,
        help: "plan start",
        hint: "start/end",
    },
    Binding {
        keys: &[Code(KeyCode::End)],
        scope: Scope::Views(SCRUB_VIEWS),
        action: Action::ScrubEnd,
        help: "plan end",
        hint: "start/end",
    },
    Binding {
        keys: &[Code(KeyCode::Up), Char('k')],
        scope: Scope::Views(EXEC),
        action: Action::JogSelectPrev,
        help: "jog: previous axis (theta1..delta3, x, y, alpha)",
        hint: "axis",
    },
    Binding {
        keys: &[Code(KeyCode::Down), Char('j')],
        scope: Scope::Views(EXEC),
        action: Action::JogSelectNext,
        help: "jog: next axis",
        hint: "axis",
    },
    Binding {
        keys: &[Char('+'), Char('=')],
        scope: Scope::Views(EXEC),
        action: Action::JogPlus,
        help: "jog + while held (dead-man; release stops)",
        hint: "jog",
    },
    Binding {
        keys: &[Char('-'), Char('_')],
        scope: Scope::Views(EXEC),
        action: Action::JogMinus,
        help: "jog - while held (dead-man; release stops)",
        hint: "jog",
    },
    Binding {
        keys: &[Code(KeyCode::PageUp)],
        scope: Scope::Views(EXEC),
        action: Action::LogOlder,
        help: "session log: a page back (older lines)",
        hint: "log",
    },
    Binding {
        keys: &[Code(KeyCode::PageDown)],
        scope: Scope::Views(EXEC),
        action: Action::LogNewer,
        help: "session log: a page forward",
        hint: "log",
    },
    Binding {
        keys: &[Char('[')],
        scope: Scope::Views(EXEC),
        action: Action::FaultsOlder,
        help: "faults: scroll to older ones",
        hint: "faults",
    },
    Binding {
        keys: &[Char(']')],
        scope: Scope::Views(EXEC),
        action: Action::FaultsNewer,
        help: "faults: scroll to newer ones",
        hint: "faults",
    },
    Binding {
        keys: &[Code(KeyCode::End)],
        scope: Scope::Views(EXEC),
        action: Action::LogsNewest,
        help: "faults and session log: back to the newest",
        hint: "",
    },
    Binding {
        keys: &[Code(KeyCode::Left)],
        scope: Scope::Views(OPT),
        action: Action::ParetoPrev,
        help: "Pareto front: mark the optimum to the left (lower w1)",
        hint: "optimum",
    },
    Binding {
        keys: &[Code(KeyCode::Right)],
        scope: Scope::Views(OPT),
        action: Action::ParetoNext,
        help: "Pareto front: mark the optimum to the right (higher w1)",
        hint: "optimum",
    },
    Binding {
        keys: &[Code(KeyCode::Enter)],
        scope: Scope::Views(OPT),
        action: Action::ParetoChoose,
        help: "make the marked optimum of the front the plan",
        hint: "plan it",
    },
];

/// The binding a key has in a view.
pub fn lookup(view: View, ev: &KeyEvent) -> Option<&'static Binding> {
    KEYMAP
        .iter()
        .find(|b| b.scope.applies(view) && b.keys.iter().any(|k| k.matches(ev)))
}

/// "Space/Ctrl-C"
pub fn keys_label(b: &Binding) -> String {
    b.keys.iter().map(Key::label).collect::<Vec<_>>().join("/")
}

/// The key map as a Markdown table (for the README).
pub fn markdown_table() -> String {
    let mut s = String::from("| Key | Where | Does |\n|---|---|---|\n");
    for b in KEYMAP {
        s.push_str(&format!(
            "| `{}` | {} | {} |\n",
            keys_label(b),
            b.scope.label(),
            b.help
        ));
    }
    s
}
