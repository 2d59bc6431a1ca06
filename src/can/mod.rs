//! CAN frames and the transport trait, with backends chosen by a URI string:
//! `sim`, `socketcan:IFACE`, `slcan:/dev/ttyXXX[@BITRATE]`, `slcan+tcp:HOST:PORT[@BITRATE]`.

mod frame;
pub mod lock;
mod prng;
pub mod sim;
pub mod slcan;
pub mod socketcan;
mod transport;

pub use frame::{CanError, Frame, FrameError, FrameKind};
pub use lock::{BusLock, LockError};
pub use sim::{BusClock, BusCounters, Faults, PortId, SimBus, SimPort, TappedFrame};
pub use slcan::Bitrate;
pub use transport::{BoxFuture, CanTransport, DirectSend, Received, TransportError};

/// The URI forms `open` accepts, for error messages and help text.
pub const URI_FORMS: &str = "sim[:NAME], socketcan:IFACE, slcan:/dev/ttyXXX[@BITRATE], \
slcan+tcp:HOST:PORT[@BITRATE] (BITRATE in bit/s, e.g. 500000 or 500k; default 1M)";

/// A parsed bus URI.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CanUri {
    /// In-process simulated bus; `name` names the port (default `console`).
    Sim {
        name: String,
    },
    SocketCan {
        iface: String,
    },
    SlcanSerial {
        path: String,
        bitrate: Bitrate,
    },
    SlcanTcp {
        addr: String,
        bitrate: Bitrate,
    },
}

/// Why a bus could not be opened. Every variant names the URI.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error("unknown CAN URI \"{uri}\"; valid forms: {URI_FORMS}")]
    UnknownScheme { uri: String },
    #[error("bad CAN URI \"{uri}\": {reason}; valid forms: {URI_FORMS}")]
    BadUri { uri: String, reason: String },
    #[error("CAN URI \"{uri}\" needs a simulated bus: open it with open_with_sim")]
    SimNeedsBus { uri: String },
    #[error("cannot open SocketCAN interface \"{iface}\" ({uri}): {source}")]
    SocketCan {
        uri: String,
        iface: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot open serial device \"{path}\" ({uri}): {source}")]
    Serial {
        uri: String,
        path: String,
        #[source]
        source: serialport::Error,
    },
    #[error("cannot connect to slcan adapter at {addr} ({uri}): {source}")]
    Connect {
        uri: String,
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "cannot connect to slcan adapter at {addr} ({uri}): no connection within {timeout_ms} ms (bus.connect_timeout_ms)"
    )]
    ConnectTimeout {
        uri: String,
        addr: String,
        timeout_ms: u64,
    },
    #[error("slcan adapter ({uri}) refused command \"{command}\" (BEL)")]
    AdapterRejected { uri: String, command: String },
    #[error("slcan adapter ({uri}) did not answer command \"{command}\" within {timeout_ms} ms")]
    AdapterSilent {
        uri: String,
        command: String,
        timeout_ms: u64,
    },
    #[error("slcan adapter ({uri}) went away while opening: {reason}")]
    AdapterGone { uri: String, reason: String },
}

impl CanUri {
    pub fn parse(uri: &str) -> Result<CanUri, OpenError> {
        let bad = |reason: &str| OpenError::BadUri {
            uri: uri.to_owned(),
            reason: reason.to_owned(),
        };
        let (scheme, rest) = match uri.split_once(':') {
            Some((s, r)) => (s, Some(r)),
            None => (uri, None),
        };
        match (scheme, rest) {
            ("sim", None) => Ok(CanUri::Sim {
                name: "console".into(),
            }),
            ("sim", Some(name)) if !name.is_empty() => Ok(CanUri::Sim { name: name.into() }),
            ("sim", Some(_)) => Err(bad("empty port name after \"sim:\"")),
            ("socketcan", Some(iface)) => {
                // Linux interface names are at most 15 bytes (IFNAMSIZ - 1).
                if iface.is_empty() || iface.len() > 15 || iface.contains(['/', ' ', '\0']) {
                    return Err(bad(
                        "interface name must be 1-15 characters without '/' or spaces",
                    ));
                }
                Ok(CanUri::SocketCan {
                    iface: iface.into(),
                })
            }
            ("slcan", Some(rest)) => {
                let (path, bitrate) = split_bitrate(rest).map_err(|r| bad(&r))?;
                if path.is_empty() {
                    return Err(bad("missing serial device path after \"slcan:\""));
                }
                Ok(CanUri::SlcanSerial {
                    path: path.into(),
                    bitrate,
                })
            }
            ("slcan+tcp", Some(rest)) => {
                let (addr, bitrate) = split_bitrate(rest).map_err(|r| bad(&r))?;
                match addr.rsplit_once(':') {
                    Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => {}
                    _ => return Err(bad("expected HOST:PORT after \"slcan+tcp:\"")),
                }
                Ok(CanUri::SlcanTcp {
                    addr: addr.into(),
                    bitrate,
                })
            }
            _ => Err(OpenError::UnknownScheme {
                uri: uri.to_owned(),
            }),
        }
    }
}

/// `PATH[@BITRATE]` → (PATH, bitrate, 1 Mbit/s by default as on the EPOS drives).
fn split_bitrate(rest: &str) -> Result<(&str, Bitrate), String> {
    match rest.rsplit_once('@') {
        None => Ok((rest, Bitrate::B1M)),
        Some((path, rate)) => Bitrate::parse(rate)
            .map(|b| (path, b))
            .ok_or_else(|| format!("bitrate \"{rate}\" is not one of {}", Bitrate::LIST)),
    }
}

/// How long [`open`] waits for a network adapter to accept the connection (the profile's
/// `bus.connect_timeout_ms` by default).
pub const DEFAULT_CONNECT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

/// Open a hardware bus by URI. `sim` needs a bus handle: use [`open_with_sim`].
pub async fn open(uri: &str) -> Result<Box<dyn CanTransport>, OpenError> {
    open_within(uri, DEFAULT_CONNECT_TIMEOUT).await
}

/// [`open`], giving a network adapter (`slcan+tcp:`) `connect_timeout` to accept the connection.
pub async fn open_within(
    uri: &str,
    connect_timeout: std::time::Duration,
) -> Result<Box<dyn CanTransport>, OpenError> {
    match CanUri::parse(uri)? {
        CanUri::Sim { .. } => Err(OpenError::SimNeedsBus {
            uri: uri.to_owned(),
        }),
        CanUri::SocketCan { iface } => {
            Ok(Box::new(socketcan::SocketCanTransport::open(uri, &iface)?))
        }
        CanUri::SlcanSerial { path, bitrate } => Ok(Box::new(
            slcan::SlcanTransport::open_serial(uri, &path, bitrate).await?,
        )),
        CanUri::SlcanTcp { addr, bitrate } => Ok(Box::new(
            slcan::SlcanTransport::open_tcp_within(uri, &addr, bitrate, connect_timeout).await?,
        )),
    }
}

/// Open by URI; `sim` and `sim:NAME` connect a new port to `bus`, other URIs as [`open`].
pub async fn open_with_sim(uri: &str, bus: &SimBus) -> Result<Box<dyn CanTransport>, OpenError> {
    match CanUri::parse(uri)? {
        CanUri::Sim { name } => Ok(Box::new(bus.connect(&name))),
        _ => open(uri).await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uri_forms_parse() {
        assert_eq!(
            CanUri::parse("sim").unwrap(),
            CanUri::Sim {
                name: "console".into()
            }
        );
        assert_eq!(
            CanUri::parse("sim:drive2").unwrap(),
            CanUri::Sim {
                name: "drive2".into()
            }
        );
        assert_eq!(
            CanUri::parse("socketcan:can0").unwrap(),
            CanUri::SocketCan {
                iface: "can0".into()
            }
        );
        assert_eq!(
            CanUri::parse("slcan:/dev/ttyACM0").unwrap(),
            CanUri::SlcanSerial {
                path: "/dev/ttyACM0".into(),
                bitrate: Bitrate::B1M
            }
        );
        assert_eq!(
            CanUri::parse("slcan:/dev/ttyUSB1@500k").unwrap(),
            CanUri::SlcanSerial {
                path: "/dev/ttyUSB1".into(),
                bitrate: Bitrate::B500k
            }
        );
        assert_eq!(
            CanUri::parse("slcan+tcp:127.0.0.1:5000@125000").unwrap(),
            CanUri::SlcanTcp {
                addr: "127.0.0.1:5000".into(),
                bitrate: Bitrate::B125k
            }
        );
    }

    #[test]
    fn unknown_scheme_error_lists_the_valid_forms() {
        let msg = CanUri::parse("kvaser:0").unwrap_err().to_string();
        assert!(msg.contains("\"kvaser:0\""), "{msg}");
        for form in [
            "sim",
            "socketcan:IFACE",
            "slcan:/dev/ttyXXX",
            "slcan+tcp:HOST:PORT",
        ] {
            assert!(msg.contains(form), "{msg}");
        }
        assert!(matches!(
            CanUri::parse("socketcan"),
            Err(OpenError::UnknownScheme { .. })
        ));
    }

    #[test]
    fn malformed_uris_are_refused_with_the_reason() {
        for (uri, reason) in [
            ("slcan+tcp:localhost", "HOST:PORT"),
            ("slcan+tcp:host:99999", "HOST:PORT"),
            ("slcan:/dev/ttyACM0@300k", "bitrate \"300k\""),
            ("slcan:", "missing serial device"),
            ("socketcan:", "interface name"),
            ("socketcan:a_very_long_interface_name", "interface name"),
            ("sim:", "empty port name"),
        ] {
            let msg = CanUri::parse(uri).unwrap_err().to_string();
            assert!(msg.contains(uri) && msg.contains(reason), "{uri}: {msg}");
        }
    }

    #[tokio::test]
    async fn sim_uri_needs_a_bus_and_open_with_sim_connects_a_named_port() {
        let err = open("sim").await.err().unwrap();
        assert!(matches!(err, OpenError::SimNeedsBus { .. }), "{err}");
        let bus = SimBus::new();
        let console = open_with_sim("sim", &bus).await.unwrap();
        let drive = open_with_sim("sim:drive1", &bus).await.unwrap();
        assert_eq!((console.uri(), drive.uri()), ("sim:console", "sim:drive1"));
        console
            .send(Frame::data(0x000, &[0x01, 0x00]))
            .await
            .unwrap();
        assert_eq!(
            drive.recv().await.unwrap().frame,
            Frame::data(0x000, &[0x01, 0x00])
        );
    }

    #[tokio::test]
    async fn socketcan_open_on_a_missing_interface_names_it_and_the_os_error() {
        // On this machine AF_CAN is unsupported; on a CAN host `pkmctl-nope0` does not exist.
        let err = open("socketcan:pkmctl-nope0").await.err().unwrap();
        let OpenError::SocketCan { iface, source, .. } = &err else {
            panic!("unexpected error {err}");
        };
        assert_eq!(iface, "pkmctl-nope0");
        assert!(source.raw_os_error().is_some(), "{source:?}");
        let msg = err.to_string();
        assert!(
            msg.contains("pkmctl-nope0") && msg.contains(&source.to_string()),
            "{msg}"
        );
    }

    #[tokio::test]
    async fn socketcan_can0_is_an_error_naming_can0_where_there_is_no_can0() {
        match open("socketcan:can0").await {
            // A host with a real can0 (the rig) opens it.
            Ok(t) => assert_eq!(t.uri(), "socketcan:can0"),
            Err(err) => {
                let msg = err.to_string();
                assert!(matches!(err, OpenError::SocketCan { .. }), "{msg}");
                assert!(
                    msg.starts_with("cannot open SocketCAN interface \"can0\""),
                    "{msg}"
                );
                eprintln!("{msg}");
            }
        }
    }
}
