//! One connected client: its bounded line buffer (filled by the pipeline
//! side, drained by the client's writer thread) and that thread's loop.

use std::collections::VecDeque;
use std::io::{ErrorKind, Write};
use std::net::{Shutdown, SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use ringbuf::HeapRb;

/// How long an idle writer sleeps before it looks at the close flag again;
/// a new line wakes it at once, so this only bounds the reaction to close.
const WRITER_IDLE_WAIT: Duration = Duration::from_millis(50);

/// Write latencies kept for the percentiles: the last 4096 lines written
/// (all clients together), the window of the pipeline's own p99
/// (`pipeline::P99_WINDOW_FRAMES`), about 45 s at 30 fps for 3 clients.
pub const LATENCY_WINDOW_LINES: usize = crate::pipeline::P99_WINDOW_FRAMES;

/// A frame line, formatted once per frame and shared by every client's
/// buffer, with the capture time of its frame.
#[derive(Debug, Clone)]
pub(super) struct Line {
    pub bytes: Arc<[u8]>,
    pub capture_time: Instant,
}

/// Why a client's connection ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub(super) enum EndReason {
    /// Still connected.
    Open = 0,
    /// The client closed or reset the connection.
    Vanished = 1,
    /// Disconnected by us: too many consecutive overflows or a write timeout.
    Slow = 2,
    /// The server closed.
    ServerClosed = 3,
}

impl EndReason {
    fn from_u8(value: u8) -> EndReason {
        match value {
            1 => EndReason::Vanished,
            2 => EndReason::Slow,
            3 => EndReason::ServerClosed,
            _ => EndReason::Open,
        }
    }
}

/// Counters of the whole server, shared with every writer thread.
#[derive(Debug, Default)]
pub(super) struct ServerCounters {
    pub lines_sent: AtomicU64,
    pub lines_dropped: AtomicU64,
    pub disconnected_slow: AtomicU64,
    /// Capture time → line written to the socket, newest last.
    pub write_latencies: Mutex<VecDeque<Duration>>,
}

impl ServerCounters {
    fn record_latency(&self, latency: Duration) {
        let mut window = self
            .write_latencies
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if window.len() >= LATENCY_WINDOW_LINES {
            window.pop_front();
        }
        window.push_back(latency);
    }

    /// The `percent`th percentile of the latency window (zero if empty).
    pub fn latency_percentile(&self, percent: usize) -> Duration {
        let mut sorted: Vec<Duration> = self
            .write_latencies
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .iter()
            .copied()
            .collect();
        sorted.sort_unstable();
        percentile(&sorted, percent)
    }
}

/// The `percent`th percentile (nearest rank) of sorted samples.
fn percentile(sorted: &[Duration], percent: usize) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let rank = (sorted.len() * percent.min(100)).div_ceil(100);
    sorted[rank.saturating_sub(1)]
}

/// The state one client shares between the pipeline side and its writer.
pub(super) struct ClientQueue {
    pub peer: SocketAddr,
    ring: Mutex<HeapRb<Line>>,
    line_ready: Condvar,
    end: AtomicU8,
    /// Set by the writer thread as its last act.
    finished: AtomicBool,
    pub lines_sent: AtomicU64,
    pub lines_dropped: AtomicU64,
    /// The socket, kept to shut it down from the pipeline side (which makes
    /// a writer blocked in `write` return at once).
    socket: TcpStream,
}

impl std::fmt::Debug for ClientQueue {
    // `HeapRb` has no Debug; the counters say what matters.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClientQueue")
            .field("peer", &self.peer)
            .field("end", &self.end_reason())
            .field("lines_sent", &self.lines_sent)
            .field("lines_dropped", &self.lines_dropped)
            .finish_non_exhaustive()
    }
}

impl ClientQueue {
    pub fn new(peer: SocketAddr, socket: TcpStream, capacity_lines: usize) -> ClientQueue {
        ClientQueue {
            peer,
            ring: Mutex::new(HeapRb::new(capacity_lines.max(1))),
            line_ready: Condvar::new(),
            end: AtomicU8::new(EndReason::Open as u8),
            finished: AtomicBool::new(false),
            lines_sent: AtomicU64::new(0),
            lines_dropped: AtomicU64::new(0),
            socket,
        }
    }

    fn ring(&self) -> MutexGuard<'_, HeapRb<Line>> {
        // A panic while holding the lock cannot leave a ring of Arcs
        // half-updated in a way that matters to us: keep using it.
        self.ring
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Queues `line`; when the buffer is full the oldest line is dropped.
    /// Returns whether a line was dropped. Never waits on the socket.
    pub fn push(&self, line: Line) -> bool {
        let evicted = self.ring().push_overwrite(line);
        self.line_ready.notify_one();
        if evicted.is_some() {
            self.lines_dropped.fetch_add(1, Ordering::Relaxed);
        }
        evicted.is_some()
    }

    pub fn end_reason(&self) -> EndReason {
        EndReason::from_u8(self.end.load(Ordering::Acquire))
    }

    /// Records why the connection ends (the first reason wins) and shuts
    /// the socket down so the client sees EOF and a blocked write returns.
    /// Returns whether this call was the one that ended it.
    pub fn end(&self, reason: EndReason) -> bool {
        let first = self
            .end
            .compare_exchange(
                EndReason::Open as u8,
                reason as u8,
                Ordering::AcqRel,
                Ordering::Acquire,
            )
            .is_ok();
        if first {
            let _ = self.socket.shutdown(Shutdown::Both);
            self.line_ready.notify_one();
        }
        first
    }

    /// Asks the writer to send what is queued, then close (server close).
    pub fn request_close(&self) {
        let _ = self.end.compare_exchange(
            EndReason::Open as u8,
            EndReason::ServerClosed as u8,
            Ordering::AcqRel,
            Ordering::Acquire,
        );
        self.line_ready.notify_one();
    }

    /// Shuts the socket down now, whatever is queued.
    pub fn force_shutdown(&self) {
        let _ = self.socket.shutdown(Shutdown::Both);
    }

    pub fn is_finished(&self) -> bool {
        self.finished.load(Ordering::Acquire)
    }

    /// The next line to write, waiting up to [`WRITER_IDLE_WAIT`]. `None`
    /// with the connection still open means "nothing yet".
    fn next_line(&self) -> Option<Line> {
        let mut ring = self.ring();
        if let Some(line) = ring.try_pop() {
            return Some(line);
        }
        if self.end_reason() != EndReason::Open {
            return None;
        }
        let (mut ring, _) = self
            .line_ready
            .wait_timeout(ring, WRITER_IDLE_WAIT)
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        ring.try_pop()
    }
}

/// Whether a write error means our write timeout expired (the client is
/// not reading), rather than the client going away.
fn is_timeout(error: &std::io::Error) -> bool {
    matches!(error.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut)
}

/// The writer thread of one client: the greeting, then queued lines until
/// the connection ends. A server close still sends what was queued.
pub(super) fn run_writer(
    queue: Arc<ClientQueue>,
    mut socket: TcpStream,
    greeting: Arc<[u8]>,
    counters: Arc<ServerCounters>,
) {
    let mut ok = write_or_end(&queue, &mut socket, &greeting, &counters);
    while ok {
        match queue.next_line() {
            Some(line) => {
                ok = write_or_end(&queue, &mut socket, &line.bytes, &counters);
                if ok {
                    counters.record_latency(line.capture_time.elapsed());
                    queue.lines_sent.fetch_add(1, Ordering::Relaxed);
                    counters.lines_sent.fetch_add(1, Ordering::Relaxed);
                }
            }
            None => ok = queue.end_reason() == EndReason::Open,
        }
    }
    let _ = socket.flush();
    queue.force_shutdown();
    tracing::debug!(peer = %queue.peer, reason = ?queue.end_reason(), "stream client closed");
    queue.finished.store(true, Ordering::Release);
}

/// Writes `bytes`; on failure ends the connection (slow on a timeout,
/// vanished otherwise) and returns false.
fn write_or_end(
    queue: &ClientQueue,
    socket: &mut TcpStream,
    bytes: &[u8],
    counters: &ServerCounters,
) -> bool {
    if bytes.is_empty() {
        return true;
    }
    match socket.write_all(bytes) {
        Ok(()) => true,
        Err(error) => {
            let reason = if is_timeout(&error) {
                EndReason::Slow
            } else {
                EndReason::Vanished
            };
            if queue.end(reason) && reason == EndReason::Slow {
                counters.disconnected_slow.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(peer = %queue.peer, "stream client disconnected: write timed out");
            }
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_is_nearest_rank() {
        let ms = |v: u64| Duration::from_millis(v);
        let sorted: Vec<Duration> = (1..=100).map(ms).collect();
        assert_eq!(percentile(&sorted, 50), ms(50));
        assert_eq!(percentile(&sorted, 99), ms(99));
        assert_eq!(percentile(&sorted, 100), ms(100));
        assert_eq!(percentile(&[ms(7)], 99), ms(7));
        assert_eq!(percentile(&[], 99), Duration::ZERO);
    }

    #[test]
    fn the_latency_window_keeps_the_newest_samples() {
        let counters = ServerCounters::default();
        for i in 0..(LATENCY_WINDOW_LINES + 10) {
            counters.record_latency(Duration::from_micros(i as u64));
        }
        let window = counters.write_latencies.lock().expect("lock");
        assert_eq!(window.len(), LATENCY_WINDOW_LINES);
        assert_eq!(window.front(), Some(&Duration::from_micros(10)));
    }
}
