//! A TCP server that plays a CAN bus of slcan adapters: each client is a host
//! talking to its own adapter. It answers `S`/`O`/`C`/`L` with `\r`, acks
//! transmits with `z\r`/`Z\r`, and relays every frame line from one open
//! client to all other open clients. pkmctl (`slcan+tcp:`) and python-can
//! (`socket://HOST:PORT`) can talk through it.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio::task::JoinSet;

use super::codec::{BEL, DecodeErrorKind, MAX_INPUT_LINE, parse_line};

/// The running hub; dropping it stops the server and closes every client.
#[derive(Debug)]
pub struct SlcanHub {
    addr: SocketAddr,
    task: tokio::task::JoinHandle<()>,
}

struct Client {
    id: u64,
    /// Relay only to clients whose channel is open (`O` or `L`), as a closed adapter hears nothing.
    open: bool,
    tx: mpsc::UnboundedSender<Vec<u8>>,
}

type Clients = Arc<Mutex<Vec<Client>>>;

impl SlcanHub {
    /// Listen on 127.0.0.1 with an OS-chosen port.
    pub async fn start() -> std::io::Result<SlcanHub> {
        SlcanHub::bind("127.0.0.1:0").await
    }

    pub async fn bind(addr: &str) -> std::io::Result<SlcanHub> {
        let listener = TcpListener::bind(addr).await?;
        let addr = listener.local_addr()?;
        let task = tokio::spawn(serve(listener));
        Ok(SlcanHub { addr, task })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The pkmctl URI of this hub.
    pub fn uri(&self) -> String {
        format!("slcan+tcp:{}", self.addr)
    }
}

impl Drop for SlcanHub {
    fn drop(&mut self) {
        // Aborting the accept task drops its JoinSet, which aborts every client task.
        self.task.abort();
    }
}

async fn serve(listener: TcpListener) {
    let clients: Clients = Arc::default();
    let mut tasks = JoinSet::new();
    let mut next_id = 0u64;
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => {
                    next_id += 1;
                    tasks.spawn(serve_client(stream, next_id, clients.clone()));
                }
                Err(e) => tracing::warn!("slcan hub accept failed: {e}"),
            },
            // Reap finished client tasks so the set does not grow.
            Some(_) = tasks.join_next(), if !tasks.is_empty() => {}
        }
    }
}

async fn serve_client(stream: TcpStream, id: u64, clients: Clients) {
    let _ = stream.set_nodelay(true);
    let (mut rd, mut wr) = stream.into_split();
    let (tx, mut rx) = mpsc::unbounded_channel::<Vec<u8>>();
    lock(&clients).push(Client {
        id,
        open: false,
        tx: tx.clone(),
    });
    let writer = tokio::spawn(async move {
        while let Some(bytes) = rx.recv().await {
            if wr.write_all(&bytes).await.is_err() {
                return;
            }
        }
    });

    let mut line = Vec::with_capacity(MAX_INPUT_LINE);
    let mut buf = [0u8; 4096];
    'read: loop {
        let n = match rd.read(&mut buf).await {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        for &b in &buf[..n] {
            match b {
                b'\r' => {
                    let reply = handle_line(&line, id, &clients);
                    line.clear();
                    if tx.send(reply.to_vec()).is_err() {
                        break 'read;
                    }
                }
                b'\n' => {}
                _ if line.len() < MAX_INPUT_LINE => line.push(b),
                // Over-long garbage: keep the tail out, the line will be refused.
                _ => {}
            }
        }
    }
    lock(&clients).retain(|c| c.id != id);
    drop(tx);
    let _ = writer.await;
}

fn lock(clients: &Clients) -> std::sync::MutexGuard<'_, Vec<Client>> {
    clients.lock().unwrap_or_else(|e| e.into_inner())
}

/// The reply to one host command; frame lines are relayed as a side effect.
fn handle_line(line: &[u8], id: u64, clients: &Clients) -> &'static [u8] {
    const BELL: &[u8] = &[BEL];
    let set_open = |open: bool| {
        if let Some(c) = lock(clients).iter_mut().find(|c| c.id == id) {
            c.open = open;
        }
    };
    match line {
        [b'S', b'0'..=b'8'] => b"\r",
        [b'O'] | [b'L'] => {
            set_open(true);
            b"\r"
        }
        [b'C'] => {
            set_open(false);
            b"\r"
        }
        [b'V'] => b"V1013\r",
        [b'N'] => b"NHUB0\r",
        [b'F'] => b"F00\r",
        [b't' | b'r' | b'T' | b'R', ..] => {
            let extended = matches!(line[0], b'T' | b'R');
            let valid = match parse_line(line) {
                Ok(_) => true,
                Err(DecodeErrorKind::ExtendedFrame { .. }) => true,
                Err(_) => false,
            };
            let clients = lock(clients);
            let sender_open = clients.iter().any(|c| c.id == id && c.open);
            if !valid || !sender_open {
                return BELL;
            }
            let mut relayed = Vec::with_capacity(line.len() + 1);
            relayed.extend_from_slice(line);
            relayed.push(b'\r');
            for c in clients.iter().filter(|c| c.open && c.id != id) {
                let _ = c.tx.send(relayed.clone());
            }
            if extended { b"Z\r" } else { b"z\r" }
        }
        _ => BELL,
    }
}
