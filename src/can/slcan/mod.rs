//! slcan (Lawicel ASCII) adapters: the sans-I/O codec, the serial and TCP
//! transports, and a TCP hub that plays a bus of adapters for tests and interop.

pub mod codec;
pub mod hub;
mod transport;

pub use codec::{
    Bitrate, Command, DecodeError, DecodeErrorKind, Decoder, EncodeError, Event, Line,
};
pub use hub::SlcanHub;
pub use transport::{COMMAND_TIMEOUT, SlcanTransport};
