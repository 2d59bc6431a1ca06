//! pkmctl: operator console for kinematically redundant planar parallel manipulators.
//! Layers import only downward; see ARCHITECTURE.md. `wiring` is the top (beside the binary's
//! `cli`): it alone puts `can`, `sim` and `rig` together to open a bus URI into a rig.

pub mod bench;
pub mod can;
pub mod canopen;
pub mod console;
pub mod model;
pub mod plan;
pub mod profile;
pub mod record;
pub mod resolve;
pub mod rig;
pub mod script;
pub mod sim;
pub mod tui;
pub mod wiring;
