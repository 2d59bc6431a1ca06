//! The simulated rig as a peer for any master: the drives' bus bridged to an slcan TCP
//! hub as one more adapter on it, so pkmctl (`slcan+tcp:`), python-can (`socket://`) or
//! any other slcan master drives the simulated EPOS drives as it would real ones.

use super::rig::{SimOptions, SimRig};
use crate::can::slcan::{SlcanHub, SlcanTransport};
use crate::can::{Bitrate, CanTransport, OpenError, SimBus, TransportError};
use crate::profile::Profile;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::task::JoinHandle;

/// A simulated bus relayed to an slcan hub through a client of its own, as the drives
/// of a rig sit behind a USB-CAN adapter. Dropping it stops the relay.
pub struct SlcanBridge {
    up: JoinHandle<()>,
    down: JoinHandle<()>,
}

impl SlcanBridge {
    /// Opens an slcan client at `addr` (a hub's `HOST:PORT`) and a port named `adapter` on
    /// `bus`, and relays every frame between them both ways. Frames sent on `bus` before
    /// this returns are not relayed.
    pub async fn connect(
        bus: &SimBus,
        addr: &str,
        bitrate: Bitrate,
    ) -> Result<SlcanBridge, OpenError> {
        let uri = format!("slcan+tcp:{addr}");
        let adapter = Arc::new(SlcanTransport::open_tcp(&uri, addr, bitrate).await?);
        let port = Arc::new(bus.connect("adapter"));
        let up = tokio::spawn(relay(port.clone(), adapter.clone()));
        let down = tokio::spawn(relay(adapter, port));
        Ok(SlcanBridge { up, down })
    }

    /// Whether both directions still run (a closed hub ends them).
    pub fn is_running(&self) -> bool {
        !self.up.is_finished() && !self.down.is_finished()
    }
}

impl Drop for SlcanBridge {
    fn drop(&mut self) {
        self.up.abort();
        self.down.abort();
    }
}

/// Relays `from` to `to` until either end is gone. A frame one side cannot carry (an
/// error frame of the simulated bus, a bus-off moment) is lost, as on a real adapter.
async fn relay(from: Arc<dyn CanTransport>, to: Arc<dyn CanTransport>) {
    while let Ok(received) = from.recv().await {
        match to.send(received.frame).await {
            Ok(()) | Err(TransportError::Unsendable { .. } | TransportError::BusOff { .. }) => {}
            Err(e) => {
                tracing::warn!(target: "pkmctl::sim", "slcan bridge stops: {e}");
                return;
            }
        }
    }
}

/// Why the simulated rig could not be served.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot connect the simulated drives to their own hub: {0}")]
    Bridge(#[from] OpenError),
}

/// The simulated rig of a profile served on an slcan TCP hub. Dropping it stops the
/// drives, the relay and the hub (closing every client).
pub struct SimServer {
    // Field order is drop order: the drives fall silent before their hub closes.
    rig: SimRig,
    bridge: SlcanBridge,
    hub: SlcanHub,
}

impl SimServer {
    /// Listens on `addr` (`HOST:PORT`, port 0 for any), puts the drives of `profile` on a
    /// fresh simulated bus behind their own adapter of the hub, and starts them: they send
    /// their boot-up messages on the first tick, before any master has connected, as
    /// drives powered before their master do.
    pub async fn bind(
        profile: &Profile,
        opts: SimOptions,
        addr: &str,
        bitrate: Bitrate,
    ) -> Result<SimServer, ServeError> {
        let hub = SlcanHub::bind(addr)
            .await
            .map_err(|source| ServeError::Bind {
                addr: addr.to_owned(),
                source,
            })?;
        let bus = SimBus::new();
        let bridge = SlcanBridge::connect(&bus, &hub.addr().to_string(), bitrate).await?;
        let rig = SimRig::spawn_with(profile, &bus, opts);
        Ok(SimServer { rig, bridge, hub })
    }

    /// The address the hub listens on.
    pub fn addr(&self) -> SocketAddr {
        self.hub.addr()
    }

    /// The `slcan+tcp:` URI a master opens.
    pub fn uri(&self) -> String {
        self.hub.uri()
    }

    /// The simulated rig, for inspection and fault injection.
    pub fn rig(&self) -> &SimRig {
        &self.rig
    }

    /// Whether the drives' adapter is still on the hub.
    pub fn is_running(&self) -> bool {
        self.bridge.is_running()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::Frame;
    use std::time::Duration;

    fn profile() -> Profile {
        Profile::load(&crate::profile::default_profile_path()).unwrap()
    }

    async fn recv_id(bus: &dyn CanTransport, id: u16) -> Frame {
        tokio::time::timeout(Duration::from_secs(10), async {
            loop {
                let f = bus.recv().await.unwrap().frame;
                if f.id() == id {
                    return f;
                }
            }
        })
        .await
        .expect("frame within 10 s")
    }

    /// A master on the hub resets a drive by NMT and reads its device type by SDO: both
    /// directions of the bridge carry frames, and the drives answer as on their own bus.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_master_on_the_hub_reaches_the_simulated_drives() {
        let p = profile();
        let server = SimServer::bind(
            &p,
            SimOptions::from_profile(&p),
            "127.0.0.1:0",
            Bitrate::B1M,
        )
        .await
        .unwrap();
        assert!(server.uri().starts_with("slcan+tcp:127.0.0.1:"));
        let master = crate::can::open(&server.uri()).await.unwrap();
        master.send(Frame::data(0x000, &[0x81, 2])).await.unwrap();
        assert_eq!(recv_id(&*master, 0x702).await, Frame::data(0x702, &[0x00]));
        master
            .send(Frame::data(0x602, &[0x40, 0x00, 0x10, 0, 0, 0, 0, 0]))
            .await
            .unwrap();
        let reply = recv_id(&*master, 0x582).await;
        assert_eq!(
            reply.payload(),
            &[0x43, 0x00, 0x10, 0, 0x92, 0x01, 0x02, 0x00]
        );
        assert!(server.is_running());
    }
}
