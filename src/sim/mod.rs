//! The simulated rig: EPOS2/EPOS4 drives speaking CANopen on the simulated bus, their
//! position loops, and the manipulator they move, whose dynamics come from `model`.
//!
//! - [`SimDrive`]: one drive, sans-I/O (object dictionary, SDO, NMT, heartbeat, PDOs,
//!   CiA 402, IPM, homing, PVM, CSP, faults).
//! - [`SimRig`]: six drives from a profile on a [`SimBus`](crate::can::SimBus), one
//!   tokio task ticking every millisecond (real time for the TUI, paused time in tests),
//!   and the plant: forward kinematics and inverse dynamics at the actual motion give
//!   each motor its current. Joints driven where the chains cannot assemble jam the
//!   mechanism ([`SimRig::jammed`]). Detached ([`Mechanism::Detached`]), the drives run
//!   alone, as on a test bench.
//! - [`SimServer`]: that rig served on an slcan TCP hub (`pkmctl sim --serve`), its bus
//!   relayed by an [`SlcanBridge`], so a master pkmctl did not write can drive it.

mod drive;
mod od;
mod plant;
mod rig;
mod serve;

pub use drive::{CURRENT_AVG_STAGE_S, DriveConfig, InjectedFault, SimDrive};
pub use od::{
    DEVICE_TYPE_VALUE, DriveFamily, IPM_BUFFER_SIZE, PRODUCT_CODE_EPOS2, PRODUCT_CODE_EPOS4,
};
pub use plant::{AxisScale, Plant};
pub use rig::{DriveHandle, JointSample, Mechanism, SimOptions, SimRig};
pub use serve::{ServeError, SimServer, SlcanBridge};
