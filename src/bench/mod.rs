//! Figures for `pkmctl bench`, apart from the product layers: they put the rig on the
//! simulated drives, which the rig itself never knows.

pub mod rig;
