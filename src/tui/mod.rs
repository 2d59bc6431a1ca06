//! The terminal console: ratatui views of the console's state and the key map onto console
//! commands. `App` is view state only; `App::on_key` turns keys into the very `Command`s the
//! script mode sends; `draw` reads state and changes nothing; `run` owns the terminal.

mod app;
mod capture;
mod geometry;
pub mod keymap;
mod line;
mod render;
mod run;
mod theme;
mod widgets;

pub use app::{
    App, CommandLine, Confirm, JOG_DEADMAN_S, JOG_TARGETS, JogHold, JogTarget, TaskEntry, View,
};
pub use capture::{buffer_text, capture};
pub use geometry::{Configuration, KappaRegion, RegionKey, configuration, forward_kinematics};
pub use render::draw;
pub use run::{
    Exit, Input, SIGHUP, SIGINT, SIGTERM, TuiOptions, drive, guard, leave, run, terminal_signals,
};
pub use widgets::SignedGauge;
