//! Maxon EPOS specifics: object indices, the EPOS2 IPM PVT record and buffer status,
//! identity and drive family, trajectory streaming (EPOS2 IPM, EPOS4 CSP) and unit
//! conversions. Sources: EPOS2 Firmware Specification, application note
//! "Interpolated Position Mode", EPOS4 Firmware Specification (via CANOPEN.md).

mod family;
mod identity;
mod ipm;
pub mod objects;
mod position_loop;
mod stream;
pub mod units;

pub use family::{ActualValues, DriveFamily, FamilyError, Firmware, HomingObjects, IPM_PROBE};
pub use identity::{Identity, IdentityError, MAXON_VENDOR_ID};
pub use ipm::{BufferStatus, PVT_TIME_MAX_MS, PVT_VELOCITY_MAX_RPM, PvtError, PvtRecord};
pub use position_loop::{LOOP_SUB_STEPS, LoopDemand, loop_tick};
pub use stream::{
    CspStreamer, DrivePoint, DriveTrajectory, IpmLevels, IpmStreamer, StreamError, StreamInput,
    TrajectoryStreamer,
};
