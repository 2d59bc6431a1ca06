//! pkmctl: operator console for kinematically redundant planar parallel manipulators.
//! Layers import only downward; see ARCHITECTURE.md.

pub mod can;
pub mod canopen;
pub mod console;
pub mod faults;
pub mod model;
pub mod plan;
pub mod profile;
pub mod record;
pub mod resolve;
pub mod rig;
pub mod script;
pub mod sim;
pub mod tui;
