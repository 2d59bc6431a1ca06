//! CAN frames and the transport trait, with backends chosen by a URI string:
//! `sim`, `socketcan:IFACE`, `slcan:/dev/ttyXXX`, `slcan+tcp:HOST:PORT`.

mod frame;

pub use frame::{CanError, Frame, FrameError, FrameKind};
