//! slcan transports: a Lawicel adapter on a serial device (blocking I/O on
//! dedicated threads, bridged to tokio channels) or behind a TCP socket (read by the
//! runtime). Both write through a thread of their own, so the stop thread's direct
//! path never waits for the runtime.

use std::io::{Read, Write};
use std::sync::Arc;
use std::time::Duration;

use tokio::io::AsyncReadExt;
use tokio::sync::mpsc;
use tokio::time::Instant;

use super::codec::{self, Bitrate, Command, DecodeErrorKind, Decoder, Event, Line};
use crate::can::transport::{BoxFuture, CanTransport, DirectSend, Received, TransportError};
use crate::can::{Frame, OpenError};

/// How long the adapter may take to answer `C`, `Sn`, `O` while opening.
pub const COMMAND_TIMEOUT: Duration = Duration::from_secs(1);
/// Decoded events buffered between the reader and `recv`; beyond it the reader
/// waits, which back-pressures TCP or fills the adapter's own buffer.
const EVENT_QUEUE: usize = 1024;
/// Serial read timeout: how often the reader thread checks whether it is still wanted.
const SERIAL_POLL: Duration = Duration::from_millis(50);
const SERIAL_BAUD: u32 = 115_200;

/// What the reader hands the transport: an event with the reader's clock at the end
/// of its line (the frame's receive time).
#[derive(Debug)]
enum ReaderEvent {
    Event(Event, Instant),
    Closed(String),
}

/// Lines for the writer thread (serial device or TCP socket).
type Writer = mpsc::Sender<Line>;

/// Starts the thread that writes every line to `out`, in order; it ends (closing the
/// channel, so later sends report Disconnected) on the first failed write.
fn spawn_writer(
    name: &str,
    uri: &str,
    mut out: impl Write + Send + 'static,
) -> std::io::Result<Writer> {
    let (line_tx, mut line_rx) = mpsc::channel::<Line>(EVENT_QUEUE);
    let writer_uri = uri.to_owned();
    std::thread::Builder::new()
        .name(name.into())
        .spawn(move || {
            while let Some(line) = line_rx.blocking_recv() {
                if let Err(e) = out.write_all(line.as_bytes()).and_then(|()| out.flush()) {
                    tracing::warn!(uri = %writer_uri, "slcan write failed: {e}");
                    return;
                }
            }
        })?;
    Ok(line_tx)
}

/// A non-blocking socket (shared with the runtime's reader, so it stays non-blocking)
/// written from a plain thread: waits in poll(2) when the send buffer is full.
struct PollingWriter(std::net::TcpStream);

impl Write for PollingWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        loop {
            match self.0.write(buf) {
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    use std::os::fd::AsRawFd;
                    let mut fd = libc::pollfd {
                        fd: self.0.as_raw_fd(),
                        events: libc::POLLOUT,
                        revents: 0,
                    };
                    // SAFETY: one valid pollfd for the duration of the call.
                    let rc = unsafe { libc::poll(&mut fd, 1, 1000) };
                    if rc < 0 {
                        let e = std::io::Error::last_os_error();
                        if e.kind() != std::io::ErrorKind::Interrupted {
                            return Err(e);
                        }
                    }
                }
                r => return r,
            }
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for PollingWriter {
    /// The last writer gone (the transport and every direct path): the adapter sees the
    /// end of the stream, as when the socket's write half closes.
    fn drop(&mut self) {
        let _ = self.0.shutdown(std::net::Shutdown::Write);
    }
}

/// A CAN bus reached through an slcan adapter.
pub struct SlcanTransport {
    uri: String,
    writer: Writer,
    events: tokio::sync::Mutex<mpsc::Receiver<ReaderEvent>>,
}

impl std::fmt::Debug for SlcanTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SlcanTransport")
            .field("uri", &self.uri)
            .finish()
    }
}

/// Feed bytes to the decoder and forward what matters. Returns false once the
/// transport is gone. Bad lines are logged and skipped: garbage on the wire must
/// not stop the rig, and the error names the line.
fn forward_decoded(
    decoder: &mut Decoder,
    bytes: &[u8],
    uri: &str,
    mut forward: impl FnMut(ReaderEvent) -> bool,
) -> bool {
    let mut alive = true;
    decoder.push_all(bytes, |result| match result {
        Ok(ev) => {
            if alive {
                alive = forward(ReaderEvent::Event(ev, Instant::now()));
            }
        }
        Err(e) if matches!(e.kind, DecodeErrorKind::ExtendedFrame { .. }) => {
            tracing::debug!(%uri, "skipping {e}");
        }
        Err(e) => tracing::warn!(%uri, "{e}"),
    });
    alive
}

impl SlcanTransport {
    /// Connect to an adapter (or the test hub) over TCP and open the channel.
    pub async fn open_tcp(
        uri: &str,
        addr: &str,
        bitrate: Bitrate,
    ) -> Result<SlcanTransport, OpenError> {
        Self::open_tcp_within(uri, addr, bitrate, crate::can::DEFAULT_CONNECT_TIMEOUT).await
    }

    /// [`Self::open_tcp`], giving up after `connect_timeout` without a connection (a host
    /// that drops the SYN would otherwise keep connect waiting for minutes).
    pub async fn open_tcp_within(
        uri: &str,
        addr: &str,
        bitrate: Bitrate,
        connect_timeout: Duration,
    ) -> Result<SlcanTransport, OpenError> {
        let stream = tokio::time::timeout(connect_timeout, tokio::net::TcpStream::connect(addr))
            .await
            .map_err(|_| OpenError::ConnectTimeout {
                uri: uri.to_owned(),
                addr: addr.to_owned(),
                timeout_ms: connect_timeout.as_millis() as u64,
            })?
            .map_err(|source| OpenError::Connect {
                uri: uri.to_owned(),
                addr: addr.to_owned(),
                source,
            })?;
        // slcan lines are tiny and latency matters more than packing.
        let _ = stream.set_nodelay(true);
        let io_err = |source| OpenError::Connect {
            uri: uri.to_owned(),
            addr: addr.to_owned(),
            source,
        };
        // One socket: the runtime reads it, the writer thread writes a clone of it.
        let std_stream = stream.into_std().map_err(io_err)?;
        let write_half = std_stream.try_clone().map_err(io_err)?;
        let mut read_half = tokio::net::TcpStream::from_std(std_stream).map_err(io_err)?;
        let writer =
            spawn_writer("slcan-tcp-tx", uri, PollingWriter(write_half)).map_err(io_err)?;
        let (tx, rx) = mpsc::channel(EVENT_QUEUE);
        let reader_uri = uri.to_owned();
        tokio::spawn(async move {
            let mut decoder = Decoder::new();
            let mut buf = [0u8; 4096];
            loop {
                let reason = match read_half.read(&mut buf).await {
                    Ok(0) => "peer closed the connection".to_owned(),
                    Ok(n) => {
                        let mut pending = Vec::new();
                        forward_decoded(&mut decoder, &buf[..n], &reader_uri, |ev| {
                            pending.push(ev);
                            true
                        });
                        for ev in pending {
                            if tx.send(ev).await.is_err() {
                                return;
                            }
                        }
                        continue;
                    }
                    Err(e) => e.to_string(),
                };
                let _ = tx.send(ReaderEvent::Closed(reason)).await;
                return;
            }
        });
        let transport = SlcanTransport {
            uri: uri.to_owned(),
            writer,
            events: tokio::sync::Mutex::new(rx),
        };
        transport.handshake(bitrate).await?;
        Ok(transport)
    }

    /// Open a serial adapter (`/dev/ttyACM0`...) and open the channel.
    pub async fn open_serial(
        uri: &str,
        path: &str,
        bitrate: Bitrate,
    ) -> Result<SlcanTransport, OpenError> {
        let serial_err = |source| OpenError::Serial {
            uri: uri.to_owned(),
            path: path.to_owned(),
            source,
        };
        // USB CDC adapters ignore the baud rate; UART ones commonly default to 115200.
        let port = serialport::new(path, SERIAL_BAUD)
            .timeout(SERIAL_POLL)
            .open()
            .map_err(serial_err)?;
        let mut reader = port.try_clone().map_err(serial_err)?;
        let writer = port;

        let (tx, rx) = mpsc::channel(EVENT_QUEUE);
        let reader_uri = uri.to_owned();
        std::thread::Builder::new()
            .name("slcan-serial-rx".into())
            .spawn(move || {
                let mut decoder = Decoder::new();
                let mut buf = [0u8; 1024];
                loop {
                    match reader.read(&mut buf) {
                        Ok(0) => {}
                        Ok(n) => {
                            let alive =
                                forward_decoded(&mut decoder, &buf[..n], &reader_uri, |ev| {
                                    tx.blocking_send(ev).is_ok()
                                });
                            if !alive {
                                return;
                            }
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(e) => {
                            let _ = tx.blocking_send(ReaderEvent::Closed(e.to_string()));
                            return;
                        }
                    }
                    if tx.is_closed() {
                        return;
                    }
                }
            })
            .map_err(|e| serial_err(e.into()))?;

        let line_tx =
            spawn_writer("slcan-serial-tx", uri, writer).map_err(|e| serial_err(e.into()))?;

        let transport = SlcanTransport {
            uri: uri.to_owned(),
            writer: line_tx,
            events: tokio::sync::Mutex::new(rx),
        };
        transport.handshake(bitrate).await?;
        Ok(transport)
    }

    /// `C` (whatever the answer: a closed adapter may refuse it), `Sn`, `O`.
    async fn handshake(&self, bitrate: Bitrate) -> Result<(), OpenError> {
        match self.command(Command::Close).await {
            Ok(()) | Err(OpenError::AdapterRejected { .. } | OpenError::AdapterSilent { .. }) => {}
            Err(e) => return Err(e),
        }
        self.command(Command::SetBitrate(bitrate)).await?;
        self.command(Command::Open).await
    }

    async fn command(&self, cmd: Command) -> Result<(), OpenError> {
        let line = codec::encode(&cmd).expect("adapter commands always encode");
        let command =
            String::from_utf8_lossy(&line.as_bytes()[..line.as_bytes().len() - 1]).into_owned();
        self.write_line(line)
            .await
            .map_err(|e| OpenError::AdapterGone {
                uri: self.uri.clone(),
                reason: e.to_string(),
            })?;
        let mut events = self.events.lock().await;
        let reply = tokio::time::timeout(COMMAND_TIMEOUT, async {
            loop {
                match events.recv().await {
                    Some(ReaderEvent::Event(Event::Ack, _)) => return Ok(()),
                    Some(ReaderEvent::Event(Event::Bell, _)) => {
                        return Err(OpenError::AdapterRejected {
                            uri: self.uri.clone(),
                            command: command.clone(),
                        });
                    }
                    // Frames or stray acks before the channel is open are not ours.
                    Some(ReaderEvent::Event(..)) => {}
                    Some(ReaderEvent::Closed(reason)) => {
                        return Err(OpenError::AdapterGone {
                            uri: self.uri.clone(),
                            reason,
                        });
                    }
                    None => {
                        return Err(OpenError::AdapterGone {
                            uri: self.uri.clone(),
                            reason: "reader stopped".into(),
                        });
                    }
                }
            }
        })
        .await;
        reply.unwrap_or_else(|_| {
            Err(OpenError::AdapterSilent {
                uri: self.uri.clone(),
                command: command.clone(),
                timeout_ms: COMMAND_TIMEOUT.as_millis() as u64,
            })
        })
    }

    async fn write_line(&self, line: Line) -> Result<(), TransportError> {
        self.writer
            .send(line)
            .await
            .map_err(|_| TransportError::Disconnected {
                uri: self.uri.clone(),
                reason: "the adapter's writer stopped (a write failed: see the log)".into(),
            })
    }
}

impl CanTransport for SlcanTransport {
    /// Resolves once the line is queued for the writer thread (in order with the stop
    /// path's lines); the adapter's `z` ack is not awaited
    /// (a refusal, BEL, is logged by `recv`).
    fn send(&self, frame: Frame) -> BoxFuture<'_, Result<(), TransportError>> {
        Box::pin(async move {
            let line = codec::encode(&Command::Transmit(frame)).map_err(|e| {
                TransportError::Unsendable {
                    uri: self.uri.clone(),
                    frame,
                    reason: match e {
                        codec::EncodeError::ErrorFrame => {
                            "error frames are generated by controllers, not sent"
                        }
                    },
                }
            })?;
            self.write_line(line).await
        })
    }

    fn recv(&self) -> BoxFuture<'_, Result<Received, TransportError>> {
        Box::pin(async move {
            let mut events = self.events.lock().await;
            loop {
                match events.recv().await {
                    Some(ReaderEvent::Event(Event::Frame(frame), at)) => {
                        return Ok(Received { frame, at });
                    }
                    Some(ReaderEvent::Event(Event::Bell, _)) => {
                        tracing::warn!(uri = %self.uri, "slcan adapter refused a command (BEL)");
                    }
                    Some(ReaderEvent::Event(..)) => {}
                    Some(ReaderEvent::Closed(reason)) => {
                        // Keep reporting it: the reader is gone for good.
                        events.close();
                        return Err(TransportError::Disconnected {
                            uri: self.uri.clone(),
                            reason,
                        });
                    }
                    None => {
                        return Err(TransportError::Disconnected {
                            uri: self.uri.clone(),
                            reason: "connection closed".into(),
                        });
                    }
                }
            }
        })
    }

    fn uri(&self) -> &str {
        &self.uri
    }

    /// The writer thread's queue, outside the runtime.
    fn direct_sender(&self) -> Option<Arc<dyn DirectSend>> {
        Some(Arc::new(WriterDirect {
            uri: self.uri.clone(),
            tx: self.writer.clone(),
        }))
    }
}

struct WriterDirect {
    uri: String,
    tx: mpsc::Sender<Line>,
}

impl DirectSend for WriterDirect {
    fn send_direct(&self, frame: Frame) -> Result<(), TransportError> {
        let line =
            codec::encode(&Command::Transmit(frame)).map_err(|_| TransportError::Unsendable {
                uri: self.uri.clone(),
                frame,
                reason: "error frames are generated by controllers, not sent",
            })?;
        self.tx
            .try_send(line)
            .map_err(|_| TransportError::Disconnected {
                uri: self.uri.clone(),
                reason: "the adapter's writer stopped or is full".into(),
            })
    }
}
