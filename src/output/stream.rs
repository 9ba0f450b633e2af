//! The live BVH stream server (formats in the README, Live BVH stream).
//!
//! The pipeline's sink thread calls [`StreamServer::send_frame`] once per
//! frame. The line is formatted once and pushed into every client's own
//! bounded buffer (a `ringbuf` ring behind a mutex held only for the push
//! or pop: dropping the *oldest* line means the producer evicts, which a
//! split lock-free SPSC ring cannot do); a writer thread per client drains
//! it to the socket. So a slow or stuck client costs the pipeline one O(1)
//! push: when its buffer is full its oldest line is dropped (counted), and
//! after [`StreamConfig::disconnect_after_overflows`] consecutive
//! overflowing frames, or a write blocked longer than
//! [`StreamConfig::write_timeout_ms`], it is disconnected.
//!
//! Threads: besides the pipeline runtime and the daemon's wiring, this
//! server is the one place that starts threads (one accept loop, one
//! writer per client), because they belong to the sockets: a client is
//! accepted and given its writer long after the pipeline was wired. They
//! exist only inside this server and are joined by [`StreamServer::close`].
mod client;
mod format;
mod sink;

use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub use client::LATENCY_WINDOW_LINES;
use client::{ClientQueue, EndReason, Line, ServerCounters};
pub use format::{StreamFormat, NEURON_AVATAR_INDEX, NEURON_FRAME_END};
pub use sink::{StreamObserver, StreamSink};

use crate::bvh::Bvh;

/// Avatar name of `neuron` frames unless configured otherwise.
pub const DEFAULT_AVATAR_NAME: &str = "mocapd";

/// How often the accept loop looks at the stop flag between connection
/// attempts: bounds both the close delay and the accept latency.
const ACCEPT_POLL: Duration = Duration::from_millis(10);

/// How long [`StreamServer::close`] lets writers send what is queued before
/// it shuts their sockets down; a line takes microseconds on a healthy
/// connection, so this only bites on clients that stopped reading.
const CLOSE_DRAIN_DEADLINE: Duration = Duration::from_secs(1);

/// Poll interval while waiting for writer threads to finish on close.
const CLOSE_POLL: Duration = Duration::from_millis(5);

/// Stream server settings (`[stream]` in the config).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StreamConfig {
    /// Lines buffered per client before its oldest are dropped. 64 lines is
    /// about 2 s at 30 fps: a client hiccup (GC pause, window drag) is
    /// absorbed without a gap, yet a stuck client's backlog stays small.
    pub client_buffer_lines: usize,
    /// Consecutive frames on which a client's buffer overflowed before it
    /// is disconnected; 0 keeps slow clients connected (they only lose
    /// their oldest lines). 90 frames is 3 s at 30 fps of never catching up.
    pub disconnect_after_overflows: u32,
    /// A socket write blocked this long (the client's kernel buffers are
    /// full: it is not reading) disconnects the client, in milliseconds.
    pub write_timeout_ms: u64,
    /// Kernel send buffer per client (`SO_SNDBUF`, bytes; Linux doubles
    /// it), 0 to leave the OS default. Bytes in kernel buffers are beyond
    /// drop-oldest, so they decide how stale a lagging client's frames get.
    /// Measured on loopback (tests/it/stream.rs, stuck client): with the OS
    /// default a client that never read absorbed ~33 000 lines (18 min at
    /// 30 fps) before its ring overflowed; with 16 KiB, ~1 250 (most of
    /// them in the client's own receive buffer, which only it can size).
    pub send_buffer_bytes: usize,
}

impl Default for StreamConfig {
    fn default() -> StreamConfig {
        StreamConfig {
            client_buffer_lines: 64,
            disconnect_after_overflows: 90,
            write_timeout_ms: 2000,
            send_buffer_bytes: 16 * 1024,
        }
    }
}

/// What the stream sends besides the frames.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamHeader {
    /// The HIERARCHY section (`Bvh::hierarchy_text`), sent on connect by
    /// the `bvh` format.
    pub hierarchy_text: String,
    /// Seconds per frame, sent as `Frame Time:` by the `bvh` format.
    pub frame_time_s: f64,
    /// Avatar name in `neuron` frames (no whitespace).
    pub avatar_name: String,
}

impl StreamHeader {
    /// The header of a BVH hierarchy (usually
    /// `skeleton.to_bvh_hierarchy(frame_time_s)`), avatar name
    /// [`DEFAULT_AVATAR_NAME`].
    pub fn from_bvh(hierarchy: &Bvh) -> StreamHeader {
        StreamHeader {
            hierarchy_text: hierarchy.hierarchy_text(),
            frame_time_s: hierarchy.frame_time_s,
            avatar_name: DEFAULT_AVATAR_NAME.to_owned(),
        }
    }

    /// The same header with another `neuron` avatar name.
    pub fn with_avatar_name(mut self, name: &str) -> StreamHeader {
        self.avatar_name = name.to_owned();
        self
    }
}

/// Counters of a stream server.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Clients connected now.
    pub clients: usize,
    /// Clients accepted since bind.
    pub connected_total: u64,
    /// Frame lines written to sockets, all clients together.
    pub lines_sent: u64,
    /// Lines dropped from full client buffers, all clients together.
    pub lines_dropped: u64,
    /// Clients disconnected for not keeping up.
    pub disconnected_slow: u64,
    /// Median time from capture (or `send_frame`) to the line written to a
    /// socket, over the last [`LATENCY_WINDOW_LINES`] lines of all clients.
    pub write_latency_p50: Duration,
    /// 99th percentile of the same.
    pub write_latency_p99: Duration,
}

/// Counters of one connected client.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClientStats {
    /// The client's address.
    pub peer: SocketAddr,
    /// Frame lines written to its socket.
    pub lines_sent: u64,
    /// Its lines dropped because its buffer was full.
    pub lines_dropped: u64,
}

/// Errors of the stream server; each names the address or the field.
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    /// The address is taken, not local, or otherwise unusable.
    #[error("stream: cannot listen on {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    /// The listener could not be configured or its thread started.
    #[error("stream: cannot start the server on {addr}: {source}")]
    Start {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    /// A setting or header field that cannot work.
    #[error("stream: {field}: {problem}")]
    Invalid {
        field: &'static str,
        problem: String,
    },
}

/// State shared by the server handle and its accept thread.
#[derive(Debug)]
struct Shared {
    stop: AtomicBool,
    clients: Mutex<Vec<ClientSlot>>,
    counters: Arc<ServerCounters>,
    connected_total: std::sync::atomic::AtomicU64,
}

#[derive(Debug)]
struct ClientSlot {
    queue: Arc<ClientQueue>,
    thread: JoinHandle<()>,
    consecutive_overflows: u32,
}

impl Shared {
    fn clients(&self) -> MutexGuard<'_, Vec<ClientSlot>> {
        // The list stays consistent even if a holder panicked: keep going.
        self.clients
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

/// A running stream server; see the module documentation.
#[derive(Debug)]
pub struct StreamServer {
    local_addr: SocketAddr,
    format: StreamFormat,
    avatar_name: String,
    disconnect_after_overflows: u32,
    shared: Arc<Shared>,
    accept_thread: Option<JoinHandle<()>>,
}

impl StreamConfig {
    /// Checks the values; errors name the key (`stream.clients.…`).
    pub fn validate(&self) -> Result<(), StreamError> {
        if self.client_buffer_lines == 0 {
            return Err(invalid(
                "stream.clients.client_buffer_lines",
                "must be at least 1",
            ));
        }
        if self.write_timeout_ms == 0 {
            return Err(invalid(
                "stream.clients.write_timeout_ms",
                "must be at least 1 ms",
            ));
        }
        Ok(())
    }
}

/// Checks an avatar name for `neuron` frames: the frame is split on
/// whitespace, so the name must be one non-empty word.
pub fn validate_avatar_name(name: &str) -> Result<(), StreamError> {
    if name.is_empty() || name.chars().any(char::is_whitespace) {
        return Err(invalid(
            "stream.avatar_name",
            &format!("{name:?} must be non-empty without whitespace"),
        ));
    }
    Ok(())
}

fn invalid(field: &'static str, problem: &str) -> StreamError {
    StreamError::Invalid {
        field,
        problem: problem.to_owned(),
    }
}

fn validate(
    format: StreamFormat,
    header: &StreamHeader,
    cfg: &StreamConfig,
) -> Result<(), StreamError> {
    cfg.validate()?;
    match format {
        StreamFormat::Bvh => {
            if !header.hierarchy_text.trim_start().starts_with("HIERARCHY") {
                return Err(invalid(
                    "header.hierarchy_text",
                    "does not start with HIERARCHY",
                ));
            }
            if !(header.frame_time_s.is_finite() && header.frame_time_s > 0.0) {
                return Err(invalid(
                    "header.frame_time_s",
                    &format!(
                        "{} is not a positive number of seconds",
                        header.frame_time_s
                    ),
                ));
            }
        }
        StreamFormat::Neuron => validate_avatar_name(&header.avatar_name)?,
    }
    Ok(())
}

impl StreamServer {
    /// Listens on `addr` (port 0 picks a free port, see
    /// [`StreamServer::local_addr`]) and starts accepting clients.
    pub fn bind(
        addr: SocketAddr,
        format: StreamFormat,
        header: StreamHeader,
        cfg: &StreamConfig,
    ) -> Result<StreamServer, StreamError> {
        validate(format, &header, cfg)?;
        let listener =
            TcpListener::bind(addr).map_err(|source| StreamError::Bind { addr, source })?;
        let start_error = |source| StreamError::Start { addr, source };
        let local_addr = listener.local_addr().map_err(start_error)?;
        // Non-blocking accept so the loop can see the stop flag.
        listener.set_nonblocking(true).map_err(start_error)?;
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            clients: Mutex::new(Vec::new()),
            counters: Arc::new(ServerCounters::default()),
            connected_total: Default::default(),
        });
        let greeting: Arc<[u8]> =
            format::greeting(format, &header.hierarchy_text, header.frame_time_s).into();
        let accept = AcceptLoop {
            listener,
            shared: Arc::clone(&shared),
            greeting,
            buffer_lines: cfg.client_buffer_lines,
            write_timeout: Duration::from_millis(cfg.write_timeout_ms),
            send_buffer_bytes: cfg.send_buffer_bytes,
        };
        let accept_thread = std::thread::Builder::new()
            .name("stream-accept".to_owned())
            .spawn(move || accept.run())
            .map_err(start_error)?;
        tracing::info!(%local_addr, %format, "stream server listening");
        Ok(StreamServer {
            local_addr,
            format,
            avatar_name: header.avatar_name,
            disconnect_after_overflows: cfg.disconnect_after_overflows,
            shared,
            accept_thread: Some(accept_thread),
        })
    }

    /// The address actually bound.
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// Queues one frame (the 54 channel values of our BVH motion line) for
    /// every client. Never waits on a client: a full buffer loses its
    /// oldest line. Also reaps clients whose connection has ended.
    pub fn send_frame(&mut self, values: &[f32]) {
        self.send_frame_captured_at(values, Instant::now());
    }

    /// [`StreamServer::send_frame`] for a frame captured at `capture_time`,
    /// so that [`StreamStats`] latencies run from capture to socket.
    pub fn send_frame_captured_at(&mut self, values: &[f32], capture_time: Instant) {
        let line = Line {
            bytes: format::frame_line(self.format, &self.avatar_name, values)
                .into_bytes()
                .into(),
            capture_time,
        };
        let limit = self.disconnect_after_overflows;
        let counters = &self.shared.counters;
        let mut clients = self.shared.clients();
        reap_finished(&mut clients);
        for slot in clients.iter_mut() {
            if slot.queue.end_reason() != EndReason::Open {
                continue;
            }
            if slot.queue.push(line.clone()) {
                counters.lines_dropped.fetch_add(1, Ordering::Relaxed);
                slot.consecutive_overflows = slot.consecutive_overflows.saturating_add(1);
                if limit > 0
                    && slot.consecutive_overflows >= limit
                    && slot.queue.end(EndReason::Slow)
                {
                    counters.disconnected_slow.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(peer = %slot.queue.peer, overflows = limit, "stream client disconnected: cannot keep up");
                }
            } else {
                slot.consecutive_overflows = 0;
            }
        }
    }

    /// Server counters now.
    pub fn stats(&self) -> StreamStats {
        let counters = &self.shared.counters;
        let clients = self.shared.clients();
        StreamStats {
            clients: clients
                .iter()
                .filter(|s| s.queue.end_reason() == EndReason::Open)
                .count(),
            connected_total: self.shared.connected_total.load(Ordering::Relaxed),
            lines_sent: counters.lines_sent.load(Ordering::Relaxed),
            lines_dropped: counters.lines_dropped.load(Ordering::Relaxed),
            disconnected_slow: counters.disconnected_slow.load(Ordering::Relaxed),
            write_latency_p50: counters.latency_percentile(50),
            write_latency_p99: counters.latency_percentile(99),
        }
    }

    /// Counters of each client still connected, in connection order.
    pub fn client_stats(&self) -> Vec<ClientStats> {
        self.shared
            .clients()
            .iter()
            .filter(|s| s.queue.end_reason() == EndReason::Open)
            .map(|s| ClientStats {
                peer: s.queue.peer,
                lines_sent: s.queue.lines_sent.load(Ordering::Relaxed),
                lines_dropped: s.queue.lines_dropped.load(Ordering::Relaxed),
            })
            .collect()
    }

    /// Stops accepting, lets each client receive what is queued (up to
    /// about one second), closes every connection (clients see EOF) and
    /// joins every thread. Returns the final counters.
    pub fn close(mut self) -> StreamStats {
        self.shutdown();
        self.stats()
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(thread) = self.accept_thread.take() {
            if thread.join().is_err() {
                tracing::error!("stream accept thread panicked");
            }
        }
        let slots: Vec<ClientSlot> = std::mem::take(&mut *self.shared.clients());
        for slot in &slots {
            slot.queue.request_close();
        }
        let deadline = Instant::now() + CLOSE_DRAIN_DEADLINE;
        while Instant::now() < deadline && slots.iter().any(|s| !s.queue.is_finished()) {
            std::thread::sleep(CLOSE_POLL);
        }
        for slot in slots {
            // A writer still blocked in `write` returns once its socket is
            // shut down, so the join below is bounded.
            slot.queue.force_shutdown();
            if slot.thread.join().is_err() {
                tracing::error!(peer = %slot.queue.peer, "stream writer thread panicked");
            }
        }
        tracing::info!(addr = %self.local_addr, "stream server closed");
    }
}

impl Drop for StreamServer {
    fn drop(&mut self) {
        if self.accept_thread.is_some() {
            self.shutdown();
        }
    }
}

/// Joins and removes clients whose writer has exited.
fn reap_finished(clients: &mut Vec<ClientSlot>) {
    let mut index = 0;
    while index < clients.len() {
        if clients[index].queue.is_finished() {
            let slot = clients.swap_remove(index);
            if slot.thread.join().is_err() {
                tracing::error!(peer = %slot.queue.peer, "stream writer thread panicked");
            }
        } else {
            index += 1;
        }
    }
}

/// The accept thread's state.
struct AcceptLoop {
    listener: TcpListener,
    shared: Arc<Shared>,
    greeting: Arc<[u8]>,
    buffer_lines: usize,
    write_timeout: Duration,
    send_buffer_bytes: usize,
}

impl AcceptLoop {
    fn run(self) {
        while !self.shared.stop.load(Ordering::Acquire) {
            match self.listener.accept() {
                Ok((socket, peer)) => self.add_client(socket, peer),
                Err(error) if error.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::sleep(ACCEPT_POLL);
                }
                Err(error) => {
                    // Per-connection failures (reset before accept, out of
                    // file descriptors): keep serving, but do not spin.
                    tracing::warn!(%error, "stream: accept failed");
                    std::thread::sleep(ACCEPT_POLL);
                }
            }
        }
    }

    fn add_client(&self, socket: TcpStream, peer: SocketAddr) {
        match self.start_client(socket, peer) {
            Ok(slot) => {
                self.shared.connected_total.fetch_add(1, Ordering::Relaxed);
                tracing::info!(%peer, "stream client connected");
                let mut clients = self.shared.clients();
                reap_finished(&mut clients);
                clients.push(slot);
            }
            Err(error) => tracing::warn!(%peer, %error, "stream: cannot serve client"),
        }
    }

    fn start_client(&self, socket: TcpStream, peer: SocketAddr) -> std::io::Result<ClientSlot> {
        // The accepted socket may inherit non-blocking mode; the writer
        // wants blocking writes bounded by the timeout.
        socket.set_nonblocking(false)?;
        // Frames are small and latency matters more than packet count.
        socket.set_nodelay(true)?;
        socket.set_write_timeout(Some(self.write_timeout))?;
        if self.send_buffer_bytes > 0 {
            socket2::SockRef::from(&socket).set_send_buffer_size(self.send_buffer_bytes)?;
        }
        let queue = Arc::new(ClientQueue::new(
            peer,
            socket.try_clone()?,
            self.buffer_lines,
        ));
        let thread = {
            let queue = Arc::clone(&queue);
            let greeting = Arc::clone(&self.greeting);
            let counters = Arc::clone(&self.shared.counters);
            std::thread::Builder::new()
                .name(format!("stream-{peer}"))
                .spawn(move || client::run_writer(queue, socket, greeting, counters))?
        };
        Ok(ClientSlot {
            queue,
            thread,
            consecutive_overflows: 0,
        })
    }
}
