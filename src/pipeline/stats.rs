//! Per-stage counters, shared between the stage's thread (writer) and any
//! thread asking for a snapshot (reader).

use std::collections::VecDeque;
use std::fmt;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

/// How many recent per-frame process times the p99 is taken over: about
/// two minutes at 30 fps, long enough to be stable, bounded in memory for
/// a daemon that runs for hours.
pub const P99_WINDOW_FRAMES: usize = 4096;

/// The percentile reported as the tail latency.
const TAIL_PERCENTILE: f64 = 0.99;

/// Why a message was lost, counted on the node where it was lost.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropCounts {
    /// Dropped from this node's input queue by a `DropOldest` edge when the
    /// queue was full (the pipeline lagged behind the source).
    pub queue_full: u64,
    /// The node's per-frame call failed with `StageError::Frame`.
    pub stage_error: u64,
    /// Source only: a frame in hand when a stop was requested while its
    /// output edge was full.
    pub shutdown: u64,
    /// Emitted by this node but the receiving node had already stopped
    /// (after its fatal error).
    pub downstream_closed: u64,
}

impl DropCounts {
    /// All drops, whatever the cause.
    pub fn total(&self) -> u64 {
        self.queue_full + self.stage_error + self.shutdown + self.downstream_closed
    }
}

/// The kind of pipeline node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    /// The one node that produces messages.
    Source,
    /// A transform between source and sinks.
    Stage,
    /// An end of the fan-out.
    Sink,
}

impl fmt::Display for NodeKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            NodeKind::Source => "source",
            NodeKind::Stage => "stage",
            NodeKind::Sink => "sink",
        })
    }
}

/// A snapshot of one node's counters.
#[derive(Debug, Clone, PartialEq)]
pub struct StageStats {
    /// The node's name as given to the builder.
    pub name: String,
    pub kind: NodeKind,
    /// Messages taken from the input edge (source: items produced).
    pub frames_in: u64,
    /// Messages emitted (sinks: messages consumed without error).
    pub frames_out: u64,
    /// Mean time in the per-frame call, over the whole run. For the source
    /// this is the time in `next`, which includes a paced source's wait.
    pub mean_process: Duration,
    /// 99th percentile of the per-frame call time over the last
    /// [`P99_WINDOW_FRAMES`] frames.
    pub p99_process: Duration,
    /// Mean CPU time of the node's own thread in the per-frame call (the
    /// thread's clock): unlike `mean_process`, not lengthened while the
    /// thread waits for a core that other threads hold, so it is the figure
    /// to hold beside a single-threaded bench of the same stage. Zero where
    /// the system has no thread clock.
    pub mean_cpu: Duration,
    /// Mean age of the messages when this node took them (capture time to
    /// receipt: queueing plus upstream processing); zero for the source.
    pub mean_latency: Duration,
    /// 99th percentile of that age over the last [`P99_WINDOW_FRAMES`].
    pub p99_latency: Duration,
    /// Messages waiting in the input edge now (0 for the source).
    pub queue_depth: usize,
    /// Most messages ever waiting in the input edge.
    pub queue_depth_max: usize,
    /// Capacity of the input edge (0 for the source).
    pub queue_capacity: usize,
    pub drops: DropCounts,
}

#[derive(Debug, Default)]
struct Counters {
    frames_in: u64,
    frames_out: u64,
    total_process: Duration,
    total_cpu: Duration,
    processed: u64,
    recent_process: VecDeque<Duration>,
    total_latency: Duration,
    recent_latency: VecDeque<Duration>,
    queue_depth_max: usize,
    drops: DropCounts,
}

type QueueLen = Box<dyn Fn() -> usize + Send + Sync>;

/// The live counters of one node. Cheap to clone (shared).
#[derive(Clone)]
pub(crate) struct StatsCell {
    name: Arc<str>,
    kind: NodeKind,
    queue_capacity: usize,
    queue_len: Arc<QueueLen>,
    counters: Arc<Mutex<Counters>>,
}

impl fmt::Debug for StatsCell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("StatsCell")
            .field("name", &self.name)
            .finish()
    }
}

impl StatsCell {
    /// Counters for a node; `queue_len` reads its input edge's depth.
    pub(crate) fn new(
        name: &str,
        kind: NodeKind,
        queue_capacity: usize,
        queue_len: QueueLen,
    ) -> StatsCell {
        StatsCell {
            name: Arc::from(name),
            kind,
            queue_capacity,
            queue_len: Arc::new(queue_len),
            counters: Arc::new(Mutex::new(Counters::default())),
        }
    }

    pub(crate) fn name(&self) -> &str {
        &self.name
    }

    // A panic in another thread while it held the lock leaves counters
    // that are still meaningful, so poisoning is ignored.
    fn with<R>(&self, f: impl FnOnce(&mut Counters) -> R) -> R {
        let mut guard = self.counters.lock().unwrap_or_else(PoisonError::into_inner);
        f(&mut guard)
    }

    pub(crate) fn count_in(&self) {
        self.with(|c| c.frames_in += 1);
    }

    /// A message taken from the input edge, `age` after its capture.
    pub(crate) fn count_in_aged(&self, age: Duration) {
        self.with(|c| {
            c.frames_in += 1;
            c.total_latency += age;
            push_window(&mut c.recent_latency, age);
        });
    }

    pub(crate) fn count_out(&self) {
        self.with(|c| c.frames_out += 1);
    }

    #[cfg(test)]
    pub(crate) fn record_process(&self, elapsed: Duration) {
        self.record_call(elapsed, Duration::ZERO);
    }

    /// A per-frame call that took `elapsed` of wall time and `cpu` of the
    /// thread's CPU time.
    pub(crate) fn record_call(&self, elapsed: Duration, cpu: Duration) {
        self.with(|c| {
            c.total_process += elapsed;
            c.total_cpu += cpu;
            c.processed += 1;
            push_window(&mut c.recent_process, elapsed);
        });
    }

    pub(crate) fn note_queue_depth(&self, depth: usize) {
        self.with(|c| c.queue_depth_max = c.queue_depth_max.max(depth));
    }

    pub(crate) fn count_drop(&self, bump: impl FnOnce(&mut DropCounts)) {
        self.with(|c| bump(&mut c.drops));
    }

    pub(crate) fn snapshot(&self) -> StageStats {
        let queue_depth = (self.queue_len)();
        self.with(|c| StageStats {
            name: self.name.to_string(),
            kind: self.kind,
            frames_in: c.frames_in,
            frames_out: c.frames_out,
            mean_process: mean(c.total_process, c.processed),
            p99_process: percentile(&c.recent_process, TAIL_PERCENTILE),
            mean_cpu: mean(c.total_cpu, c.processed),
            mean_latency: if self.kind == NodeKind::Source {
                Duration::ZERO
            } else {
                mean(c.total_latency, c.frames_in)
            },
            p99_latency: percentile(&c.recent_latency, TAIL_PERCENTILE),
            queue_depth,
            queue_depth_max: c.queue_depth_max.max(queue_depth),
            queue_capacity: self.queue_capacity,
            drops: c.drops,
        })
    }
}

fn push_window(window: &mut VecDeque<Duration>, sample: Duration) {
    if window.len() == P99_WINDOW_FRAMES {
        window.pop_front();
    }
    window.push_back(sample);
}

fn mean(total: Duration, count: u64) -> Duration {
    match u32::try_from(count) {
        Ok(0) => Duration::ZERO,
        Ok(n) => total / n,
        Err(_) => Duration::from_secs_f64(total.as_secs_f64() / count as f64),
    }
}

/// Nearest-rank percentile (`q` in 0..=1) of the samples; zero when empty.
pub(crate) fn percentile(samples: &VecDeque<Duration>, q: f64) -> Duration {
    if samples.is_empty() {
        return Duration::ZERO;
    }
    let mut sorted: Vec<Duration> = samples.iter().copied().collect();
    sorted.sort_unstable();
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Times one per-frame call on the wall clock and the calling thread's
/// CPU clock.
pub(crate) struct CallTimer {
    wall: std::time::Instant,
    cpu: Option<cpu_time::ThreadTime>,
}

impl CallTimer {
    pub(crate) fn start() -> CallTimer {
        CallTimer {
            wall: std::time::Instant::now(),
            cpu: cpu_time::ThreadTime::try_now().ok(),
        }
    }

    /// Records the call on `cell`.
    pub(crate) fn finish(self, cell: &StatsCell) {
        let cpu = self
            .cpu
            .and_then(|t| t.try_elapsed().ok())
            .unwrap_or_default();
        cell.record_call(self.wall.elapsed(), cpu);
    }
}

/// A table of stats, one row per node, for the end-of-run log.
#[derive(Debug, Clone, Copy)]
pub struct StatsTable<'a>(pub &'a [StageStats]);

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

impl fmt::Display for StatsTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name_width = self
            .0
            .iter()
            .map(|s| s.name.len())
            .max()
            .unwrap_or(0)
            .max(5);
        writeln!(
            f,
            "{:<name_width$} {:<6} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>11} {:>8} {:>8} {:>8} {:>8}",
            "stage",
            "kind",
            "in",
            "out",
            "mean ms",
            "cpu ms",
            "p99 ms",
            "age ms",
            "age p99",
            "queue/max",
            "drop:q",
            "drop:err",
            "drop:stp",
            "drop:dn",
        )?;
        for s in self.0 {
            let queue = format!("{}/{}", s.queue_depth, s.queue_depth_max);
            writeln!(
                f,
                "{:<name_width$} {:<6} {:>8} {:>8} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>11} {:>8} {:>8} {:>8} {:>8}",
                s.name,
                s.kind.to_string(),
                s.frames_in,
                s.frames_out,
                ms(s.mean_process),
                ms(s.mean_cpu),
                ms(s.p99_process),
                ms(s.mean_latency),
                ms(s.p99_latency),
                queue,
                s.drops.queue_full,
                s.drops.stage_error,
                s.drops.shutdown,
                s.drops.downstream_closed,
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(ms: &[u64]) -> VecDeque<Duration> {
        ms.iter().map(|&m| Duration::from_millis(m)).collect()
    }

    #[test]
    fn percentile_is_nearest_rank() {
        let hundred: Vec<u64> = (1..=100).collect();
        assert_eq!(
            percentile(&samples(&hundred), 0.99),
            Duration::from_millis(99)
        );
        assert_eq!(percentile(&samples(&[5]), 0.99), Duration::from_millis(5));
        assert_eq!(percentile(&samples(&[]), 0.99), Duration::ZERO);
        // One slow frame among 10 is the p99.
        let spiky = samples(&[1, 1, 1, 1, 1, 1, 1, 1, 1, 50]);
        assert_eq!(percentile(&spiky, 0.99), Duration::from_millis(50));
    }

    #[test]
    fn snapshot_reports_counts_mean_and_window() {
        let cell = StatsCell::new("t", NodeKind::Stage, 8, Box::new(|| 3));
        for m in [10u64, 20, 30] {
            cell.count_in();
            cell.record_process(Duration::from_millis(m));
        }
        cell.count_out();
        cell.note_queue_depth(5);
        cell.count_drop(|d| d.queue_full += 2);
        let s = cell.snapshot();
        assert_eq!((s.frames_in, s.frames_out), (3, 1));
        assert_eq!(s.mean_process, Duration::from_millis(20));
        assert_eq!(s.p99_process, Duration::from_millis(30));
        assert_eq!(
            (s.queue_depth, s.queue_depth_max, s.queue_capacity),
            (3, 5, 8)
        );
        assert_eq!(s.drops.total(), 2);
        let table = StatsTable(&[s]).to_string();
        assert!(
            table.lines().nth(1).is_some_and(|l| l.starts_with("t ")),
            "{table}"
        );
    }

    #[test]
    fn p99_window_is_bounded() {
        let cell = StatsCell::new("t", NodeKind::Stage, 1, Box::new(|| 0));
        cell.record_process(Duration::from_secs(10));
        for _ in 0..P99_WINDOW_FRAMES {
            cell.record_process(Duration::from_millis(1));
        }
        // The old 10 s outlier has left the window.
        assert_eq!(cell.snapshot().p99_process, Duration::from_millis(1));
    }
}
