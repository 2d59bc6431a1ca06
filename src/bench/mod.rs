//! Figures and campaigns for `pkmctl bench`, apart from the product layers: they put the rig
//! on the simulated drives, which the rig itself never knows, and nothing below imports them.

pub mod bus;
pub mod faults;
pub mod fixtures;
pub mod load;
pub mod optimiser;
pub mod rig;
pub mod tui;
