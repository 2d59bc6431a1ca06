//! The live view: the Foxglove SDK's WebSocket server (protocol `foxglove.websocket.v1`),
//! advertising every topic of the log with the same schema and encoding, and sent every
//! message the log is sent, while the console runs. The Foxglove app connects to it (on the
//! rig PC, or through an SSH tunnel); a client that subscribes to nothing costs nothing.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;

use super::messages::{LogMessage, Topic};

/// Why the live server did not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error(
        "--foxglove {0}: not a loopback address; the live view shows the rig to anyone who can reach it. Bind 127.0.0.1 (and reach it through an SSH tunnel: ssh -L 8765:127.0.0.1:8765 rig-pc), or add --foxglove-public to serve on {0} deliberately"
    )]
    NotLoopback(SocketAddr),
    #[error("--foxglove {addr}: cannot start the live server: {message}")]
    Start { addr: SocketAddr, message: String },
}

/// A running live server with one channel per log topic. Cheap to clone.
#[derive(Clone)]
pub struct LiveServer {
    inner: Arc<Inner>,
}

struct Inner {
    server: Option<foxglove::WebSocketServerHandle>,
    /// The server and the channels hold the context weakly: it lives here.
    _context: Arc<foxglove::Context>,
    channels: BTreeMap<Topic, Arc<foxglove::RawChannel>>,
    addr: SocketAddr,
}

impl Drop for Inner {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            // Stopping returns a handle to wait on; the process is leaving or the session ends.
            drop(s.stop());
        }
    }
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("addr", &self.inner.addr)
            .finish_non_exhaustive()
    }
}

impl LiveServer {
    /// Serves on `addr` (port 0: any free port) on the current tokio runtime. A non-loopback
    /// address is refused unless `public`.
    pub async fn start(addr: SocketAddr, public: bool) -> Result<LiveServer, LiveError> {
        if !addr.ip().is_loopback() && !public {
            return Err(LiveError::NotLoopback(addr));
        }
        let fail = |e: &dyn std::fmt::Display| LiveError::Start {
            addr,
            message: e.to_string(),
        };
        // Our own context: nothing else of the process (the SDK's default context) is served.
        let ctx = foxglove::Context::new();
        let mut channels = BTreeMap::new();
        for topic in Topic::ALL {
            let schema = foxglove::Schema::new(
                topic.schema_name(),
                topic.schema_encoding(),
                topic.schema_data(),
            );
            let ch = ctx
                .channel_builder(topic.name())
                .message_encoding(topic.message_encoding())
                .schema(schema)
                .build_raw()
                .map_err(|e| fail(&e))?;
            channels.insert(topic, ch);
        }
        let server = ctx
            .websocket_server()
            .name(concat!("pkmctl ", env!("CARGO_PKG_VERSION")))
            .bind(addr.ip().to_string(), addr.port())
            .start()
            .await
            .map_err(|e| fail(&e))?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        Ok(LiveServer {
            inner: Arc::new(Inner {
                server: Some(server),
                _context: ctx,
                channels,
                addr,
            }),
        })
    }

    /// Where it serves (the port chosen, for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.inner.addr
    }

    /// Sends `message` to the clients subscribed to its topic, stamped `log_time_ns`.
    pub fn publish(&self, log_time_ns: u64, message: &LogMessage) {
        let Some(ch) = self.inner.channels.get(&message.topic()) else {
            return;
        };
        if !ch.has_sinks() {
            return;
        }
        if let Ok(body) = message.encode() {
            ch.log_with_meta(
                &body,
                foxglove::PartialMetadata {
                    log_time: Some(log_time_ns),
                },
            );
        }
    }
}
