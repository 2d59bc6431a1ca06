//! The wiring at the top of the library, beside `cli`: a bus URI opened into a rig. It alone
//! (with `cli`) puts `can`, `sim` and `rig` together: `sim` and `sim:NAME` start a simulated
//! rig on a fresh in-process bus at every connect (or connect to a bus the caller runs one on);
//! a hardware URI is locked first (two consoles commanding one rig would fight over it), then
//! opened. The session is handed the opener and never learns which.

use crate::can::{BusLock, SimBus};
use crate::console::opener::{ConnectError, KeepAlive, OpenFuture, Opened, RigOpener};
use crate::console::session::{self, SessionHandle, SessionHooks, SessionOptions};
use crate::model::UnlockSet;
use crate::profile::Profile;
use crate::sim::{SimOptions, SimRig};
use std::sync::Arc;

/// Opens the rig of one bus URI for one profile.
#[derive(Clone)]
pub struct BusOpener {
    uri: String,
    profile: Profile,
    sim_bus: Option<SimBus>,
}

impl BusOpener {
    pub fn new(uri: &str, profile: &Profile) -> BusOpener {
        BusOpener {
            uri: uri.to_string(),
            profile: profile.clone(),
            sim_bus: None,
        }
    }

    /// A `sim` URI connects to `bus`, where the caller runs a simulated rig (and keeps it, to
    /// inject faults and watch the drives), instead of a fresh bus and rig at every connect.
    pub fn on_sim_bus(mut self, bus: SimBus) -> BusOpener {
        self.sim_bus = Some(bus);
        self
    }
}

impl RigOpener for BusOpener {
    fn open(&self, unlocked: UnlockSet) -> OpenFuture {
        let this = self.clone();
        Box::pin(async move { this.open_now(unlocked).await })
    }
}

impl BusOpener {
    async fn open_now(self, unlocked: UnlockSet) -> Result<Opened, ConnectError> {
        let is_sim = self.uri == "sim" || self.uri.starts_with("sim:");
        let (transport, keep_alive) = if is_sim {
            let (bus, sim) = match self.sim_bus {
                Some(bus) => (bus, None),
                None => {
                    let bus = SimBus::new();
                    let mut opts = SimOptions::from_profile(&self.profile);
                    opts.unlocked = unlocked;
                    let sim = SimRig::spawn_with(&self.profile, &bus, opts);
                    (bus, Some(sim))
                }
            };
            let t = crate::can::open_with_sim(&self.uri, &bus)
                .await
                .map_err(ConnectError::bus)?;
            (t, KeepAlive::new(sim))
        } else {
            let lock = BusLock::acquire(&self.uri).map_err(ConnectError::bus)?;
            let timeout =
                std::time::Duration::from_millis(u64::from(self.profile.bus.connect_timeout_ms));
            let t = crate::can::open_within(&self.uri, timeout)
                .await
                .map_err(ConnectError::bus)?;
            (t, KeepAlive::new(lock))
        };
        let rig = crate::rig::connect(&self.profile, unlocked, transport).await?;
        Ok(Opened { rig, keep_alive })
    }
}

/// A bus URI that names no bus pkmctl can open, and where it came from.
#[derive(Debug, thiserror::Error)]
#[error("{origin}: {source}")]
pub struct BusUriError {
    /// `--bus` or `bus.uri`.
    pub origin: &'static str,
    #[source]
    pub source: crate::can::OpenError,
}

/// The bus URI of a session: `flag` (`--bus`) when given, else the profile's `bus.uri`. Its
/// form is checked here, so that a bad one is refused before any session or log exists (the
/// device itself is opened at connect).
pub fn bus_uri(flag: Option<&str>, profile: &Profile) -> Result<String, BusUriError> {
    let (origin, uri) = match flag {
        Some(uri) => ("--bus", uri),
        None => ("bus.uri", profile.bus.uri.trim()),
    };
    crate::can::CanUri::parse(uri).map_err(|source| BusUriError { origin, source })?;
    Ok(uri.to_string())
}

/// A session on the bus of `opts.bus_uri` (the production session).
pub fn spawn_session(opts: SessionOptions) -> (SessionHandle, tokio::task::JoinHandle<()>) {
    spawn_session_with(opts, SessionHooks::default())
}

/// A session on the bus of `opts.bus_uri`, with seams set (see [`SessionHooks`]).
pub fn spawn_session_with(
    opts: SessionOptions,
    hooks: SessionHooks,
) -> (SessionHandle, tokio::task::JoinHandle<()>) {
    let opener = Arc::new(BusOpener::new(&opts.bus_uri, &opts.profile));
    session::spawn(opts, opener, hooks)
}

/// Niceness of the console's runtime threads where the machine allows it: ahead of the
/// ordinary processes of a busy rig PC (a builder, a browser) for the rig task's SYNC,
/// heartbeat and streaming, yet under the scheduler's fairness (not real time: the rig task
/// also plans and checks, and must not be able to lock a core).
const CONSOLE_NICE: i32 = -10;

/// The multi-threaded runtime the console runs on, its threads at [`CONSOLE_NICE`] where
/// allowed (said once where not).
pub fn console_runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .on_thread_start(raise_thread_priority)
        .build()
}

fn raise_thread_priority() {
    // SAFETY: plain syscalls on the calling thread (a Linux thread id is a valid `who`).
    let rc = unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, CONSOLE_NICE)
    };
    if rc != 0 {
        let e = std::io::Error::last_os_error();
        static SAID: std::sync::Once = std::sync::Once::new();
        SAID.call_once(|| {
            tracing::warn!(
                target: "pkmctl::rig",
                "console threads at normal priority (nice {CONSOLE_NICE} refused: {e}); a busy machine can delay the console's heartbeat and SYNC"
            );
        });
    }
}
