//! How the session gets a rig: it is handed an opener (the wiring at the top of the library
//! knows bus URIs, transports, bus locks and the simulated rig; the console knows none of them).

use crate::model::UnlockSet;
use crate::rig::{Rig, RigError};
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

/// Whatever must live while the rig is connected and go once it has let go (a simulated rig
/// behind the bus, the lock on a real bus). Opaque to the session.
pub struct KeepAlive(#[allow(dead_code)] Box<dyn Send>);

impl KeepAlive {
    pub fn new(inner: impl Send + 'static) -> KeepAlive {
        KeepAlive(Box::new(inner))
    }
    pub fn none() -> KeepAlive {
        KeepAlive::new(())
    }
}

/// A connected rig and what keeps its far side alive.
pub struct Opened {
    pub rig: Rig,
    pub keep_alive: KeepAlive,
}

/// Why a connect failed: the bus would not open (or is held by another console), or the rig
/// did not come up on it.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ConnectError {
    #[error("{0}")]
    Bus(Arc<dyn std::error::Error + Send + Sync>),
    #[error("{0}")]
    Rig(#[from] RigError),
}

impl ConnectError {
    pub fn bus(e: impl std::error::Error + Send + Sync + 'static) -> ConnectError {
        ConnectError::Bus(Arc::new(e))
    }
}

pub type OpenFuture = Pin<Box<dyn Future<Output = Result<Opened, ConnectError>> + Send>>;

/// Opens the rig of one bus, with the lock pattern it is to hold.
pub trait RigOpener: Send + Sync {
    fn open(&self, unlocked: UnlockSet) -> OpenFuture;
}
