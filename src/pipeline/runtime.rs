//! The one place that creates threads and channels: a typed builder that
//! chains source → stages → fan-out to sinks, one thread per node, and the
//! handle that watches, stops and joins the run.

use std::collections::HashSet;
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};

use super::edge::{new_edge, EdgeConfig, EdgeRx, EdgeTx, Emit, EmitOutcome, FanOut, POLL_INTERVAL};
use super::msg::{Header, Msg};
use super::stage::{Sink, Source, Stage, StageError};
use super::stats::{CallTimer, NodeKind, StageStats, StatsCell, StatsTable};

/// Default time the drain may go without progress once a stop is requested
/// or the input ends; no frame takes a healthy stage anywhere near 5 s, so
/// only a stuck stage trips it.
pub const DEFAULT_SHUTDOWN_DEADLINE: Duration = Duration::from_secs(5);

/// After the deadline the abort flag is raised; nodes that were merely
/// waiting on a stuck neighbour notice it within a few [`POLL_INTERVAL`]s.
/// Whoever has not exited after this grace is the stuck one.
const ABORT_GRACE: Duration = Duration::from_millis(500);

/// How a run is stopped and how long its drain may take.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Raised from outside (e.g. by [`super::install_signal_flag`]) to stop
    /// the source and drain; also raised by the runtime on a fatal error.
    pub stop: Arc<AtomicBool>,
    /// Time the drain after a stop (or end of input) may go without any
    /// node taking a message before the nodes still running are declared
    /// stuck.
    pub shutdown_deadline: Duration,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            stop: Arc::new(AtomicBool::new(false)),
            shutdown_deadline: DEFAULT_SHUTDOWN_DEADLINE,
        }
    }
}

/// Why the source stopped producing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The source returned `None`.
    EndOfInput,
    /// The stop flag was raised (signal, `PipelineHandle::stop`, or a fatal
    /// error elsewhere).
    Stopped,
    /// The source itself failed fatally.
    SourceFailed,
}

/// A node that ended with a fatal error or a panic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StageFailure {
    /// The node's name.
    pub stage: String,
    /// The error (or panic message), with its causes.
    pub message: String,
}

impl fmt::Display for StageFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "stage \"{}\": {}", self.stage, self.message)
    }
}

/// The end-of-run summary.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// Final stats, one per node in pipeline order (source, stages, sinks).
    pub stages: Vec<StageStats>,
    /// `None` when the source never reported (it was stuck).
    pub stop_reason: Option<StopReason>,
    /// Nodes that ended with a fatal error or a panic.
    pub failures: Vec<StageFailure>,
    /// Wall time from spawn to the end of the join.
    pub elapsed: Duration,
}

impl fmt::Display for RunReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let reason = match self.stop_reason {
            Some(StopReason::EndOfInput) => "end of input",
            Some(StopReason::Stopped) => "stopped",
            Some(StopReason::SourceFailed) => "source failed",
            None => "source did not finish",
        };
        writeln!(
            f,
            "run ended ({reason}) after {:.1} s",
            self.elapsed.as_secs_f64()
        )?;
        write!(f, "{}", StatsTable(&self.stages))?;
        for failure in &self.failures {
            writeln!(f, "failed: {failure}")?;
        }
        Ok(())
    }
}

/// Errors building or starting a pipeline.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(
        "pipeline node name \"{0}\" is used twice (names identify stages in stats and errors)"
    )]
    DuplicateName(String),
    #[error("edge into \"{0}\" has capacity 0; it needs at least 1 message")]
    ZeroCapacity(String),
    #[error("cannot start the thread for stage \"{stage}\": {source}")]
    Spawn {
        stage: String,
        source: std::io::Error,
    },
}

/// How a run that did not end cleanly ended.
#[derive(Debug, thiserror::Error)]
pub enum ShutdownError {
    /// These nodes (`stages`) had not exited when the drain had made no
    /// progress for the shutdown deadline; their threads are left detached.
    /// Sinks that were not stuck themselves still ran `finish`.
    #[error("stages still running {deadline_s:.1} s after shutdown began: {}", .stages.join(", "))]
    Stuck {
        stages: Vec<String>,
        deadline_s: f64,
        report: Box<RunReport>,
    },
    /// Every node exited, but some failed (fatal error or panic); sinks
    /// still ran `finish`.
    #[error("{}", .failures.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Failed {
        failures: Vec<StageFailure>,
        report: Box<RunReport>,
    },
}

impl ShutdownError {
    /// The end-of-run summary, as far as it goes.
    pub fn report(&self) -> &RunReport {
        match self {
            ShutdownError::Stuck { report, .. } | ShutdownError::Failed { report, .. } => report,
        }
    }
}

/// The flags every node watches.
#[derive(Debug, Clone)]
struct RunFlags {
    /// Source: stop producing. Raised externally or on a fatal error.
    stop: Arc<AtomicBool>,
    /// Everyone: give up now, do not drain (raised at the deadline).
    abort: Arc<AtomicBool>,
}

type NodeResult = Result<(), String>;
type NodeBody = Box<dyn FnOnce(&RunFlags) -> NodeResult + Send>;
type SourceEndSlot = Arc<Mutex<Option<StopReason>>>;

struct PendingNode {
    name: String,
    body: NodeBody,
}

/// Builds the node that feeds `out`, once the next edge exists.
type Tail<T> = Box<dyn FnOnce(Box<dyn Emit<T>>) -> PendingNode + Send>;

/// Entry point of the builder.
#[derive(Debug)]
pub struct Pipeline;

impl Pipeline {
    /// Starts a pipeline at `source`, named `name` in stats and errors.
    pub fn source<S: Source + 'static>(name: &str, source: S) -> PipelineBuilder<S::Out> {
        let cell = StatsCell::new(name, NodeKind::Source, 0, Box::new(|| 0));
        let source_end: SourceEndSlot = Arc::new(Mutex::new(None));
        let end_slot = source_end.clone();
        let node_cell = cell.clone();
        let node_name = name.to_string();
        let tail: Tail<S::Out> = Box::new(move |out| PendingNode {
            name: node_name,
            body: Box::new(move |flags| source_loop(source, out, &node_cell, flags, &end_slot)),
        });
        PipelineBuilder {
            nodes: Vec::new(),
            cells: vec![cell],
            problems: Vec::new(),
            source_end,
            tail,
        }
    }
}

/// A pipeline under construction whose last node emits `T`.
pub struct PipelineBuilder<T> {
    nodes: Vec<PendingNode>,
    cells: Vec<StatsCell>,
    problems: Vec<PipelineError>,
    source_end: SourceEndSlot,
    tail: Tail<T>,
}

impl<T> fmt::Debug for PipelineBuilder<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PipelineBuilder")
            .field("nodes", &self.cells)
            .finish()
    }
}

impl<T: Send + 'static> PipelineBuilder<T> {
    fn check_edge(&mut self, name: &str, edge: EdgeConfig) {
        if edge.capacity == 0 {
            self.problems
                .push(PipelineError::ZeroCapacity(name.to_string()));
        }
    }

    /// Appends a stage fed through an edge of `edge`'s capacity and policy.
    pub fn stage<St>(mut self, name: &str, stage: St, edge: EdgeConfig) -> PipelineBuilder<St::Out>
    where
        St: Stage<In = T> + 'static,
    {
        self.check_edge(name, edge);
        let (tx, rx, cell) = new_edge::<T>(edge, name, NodeKind::Stage);
        self.nodes.push((self.tail)(Box::new(tx)));
        self.cells.push(cell.clone());
        let node_name = name.to_string();
        let tail: Tail<St::Out> = Box::new(move |out| PendingNode {
            name: node_name,
            body: Box::new(move |flags| stage_loop(stage, rx, out, &cell, flags)),
        });
        PipelineBuilder {
            nodes: self.nodes,
            cells: self.cells,
            problems: self.problems,
            source_end: self.source_end,
            tail,
        }
    }

    /// Adds the first sink; more follow with [`WithSinks::sink`]. Each sink
    /// gets its own edge, so each has its own policy.
    pub fn sink<K>(self, name: &str, sink: K, edge: EdgeConfig) -> WithSinks<T>
    where
        K: Sink<In = T> + 'static,
        T: Clone,
    {
        WithSinks {
            builder: self,
            edges: Vec::new(),
            sink_nodes: Vec::new(),
            sink_cells: Vec::new(),
        }
        .sink(name, sink, edge)
    }
}

/// A pipeline with at least one sink, ready to [`spawn`](WithSinks::spawn).
pub struct WithSinks<T> {
    builder: PipelineBuilder<T>,
    edges: Vec<EdgeTx<T>>,
    sink_nodes: Vec<PendingNode>,
    sink_cells: Vec<StatsCell>,
}

impl<T> fmt::Debug for WithSinks<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("WithSinks")
            .field("nodes", &self.builder.cells)
            .field("sinks", &self.sink_cells)
            .finish()
    }
}

impl<T: Clone + Send + 'static> WithSinks<T> {
    /// Adds another sink on the fan-out.
    pub fn sink<K>(mut self, name: &str, sink: K, edge: EdgeConfig) -> WithSinks<T>
    where
        K: Sink<In = T> + 'static,
    {
        self.builder.check_edge(name, edge);
        let (tx, rx, cell) = new_edge::<T>(edge, name, NodeKind::Sink);
        self.edges.push(tx);
        self.sink_cells.push(cell.clone());
        self.sink_nodes.push(PendingNode {
            name: name.to_string(),
            body: Box::new(move |flags| sink_loop(sink, rx, &cell, flags)),
        });
        self
    }

    /// Starts one thread per node and returns the handle of the run.
    pub fn spawn(self, options: RunOptions) -> Result<PipelineHandle, PipelineError> {
        let mut builder = self.builder;
        if let Some(problem) = builder.problems.into_iter().next() {
            return Err(problem);
        }
        let last = (builder.tail)(Box::new(FanOut { edges: self.edges }));
        // Node i runs with cells[i]: source, stages, then sinks.
        builder.nodes.push(last);
        builder.nodes.extend(self.sink_nodes);
        builder.cells.extend(self.sink_cells);
        let mut seen = HashSet::new();
        for cell in &builder.cells {
            if !seen.insert(cell.name()) {
                return Err(PipelineError::DuplicateName(cell.name().to_string()));
            }
        }
        spawn_nodes(builder.nodes, builder.cells, builder.source_end, options)
    }
}

fn spawn_nodes(
    nodes: Vec<PendingNode>,
    cells: Vec<StatsCell>,
    source_end: SourceEndSlot,
    options: RunOptions,
) -> Result<PipelineHandle, PipelineError> {
    let flags = RunFlags {
        stop: options.stop.clone(),
        abort: Arc::new(AtomicBool::new(false)),
    };
    let (done_tx, done_rx) = crossbeam_channel::unbounded();
    let mut threads = Vec::with_capacity(nodes.len());
    for (index, node) in nodes.into_iter().enumerate() {
        let node_flags = flags.clone();
        let done = DoneGuard {
            index,
            tx: done_tx.clone(),
            stop: flags.stop.clone(),
        };
        let body = node.body;
        let spawned = std::thread::Builder::new()
            .name(node.name.clone())
            .spawn(move || {
                let _done = done;
                body(&node_flags)
            });
        match spawned {
            Ok(handle) => threads.push(Some(handle)),
            Err(source) => {
                // Let the nodes already running wind down on their own.
                flags.stop.store(true, Ordering::SeqCst);
                flags.abort.store(true, Ordering::SeqCst);
                return Err(PipelineError::Spawn {
                    stage: node.name,
                    source,
                });
            }
        }
    }
    Ok(PipelineHandle {
        cells: cells.into(),
        threads,
        done_rx,
        flags,
        source_end,
        shutdown_deadline: options.shutdown_deadline,
        started: Instant::now(),
    })
}

/// Tells the handle a node has exited, also when it exits by panicking
/// (drop runs during unwinding).
struct DoneGuard {
    index: usize,
    tx: Sender<usize>,
    stop: Arc<AtomicBool>,
}

impl Drop for DoneGuard {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.stop.store(true, Ordering::SeqCst);
        }
        // The handle may be gone already (dropped without waiting).
        let _ = self.tx.send(self.index);
    }
}

/// Reads the live stats of a run from any thread.
#[derive(Debug, Clone)]
pub struct StatsReader {
    cells: Arc<[StatsCell]>,
}

impl StatsReader {
    /// A snapshot of every node's stats, in pipeline order.
    pub fn snapshot(&self) -> Vec<StageStats> {
        self.cells.iter().map(StatsCell::snapshot).collect()
    }
}

/// A running pipeline.
#[derive(Debug)]
pub struct PipelineHandle {
    cells: Arc<[StatsCell]>,
    threads: Vec<Option<JoinHandle<NodeResult>>>,
    done_rx: Receiver<usize>,
    flags: RunFlags,
    source_end: SourceEndSlot,
    shutdown_deadline: Duration,
    started: Instant,
}

impl PipelineHandle {
    /// A snapshot of every node's stats, in pipeline order.
    pub fn stats(&self) -> Vec<StageStats> {
        self.stats_reader().snapshot()
    }

    /// A cheap, cloneable reader of the stats for another thread (a
    /// progress display), usable while [`wait`](Self::wait) runs.
    pub fn stats_reader(&self) -> StatsReader {
        StatsReader {
            cells: self.cells.clone(),
        }
    }

    /// Asks the source to stop; everything queued still drains.
    pub fn stop(&self) {
        self.flags.stop.store(true, Ordering::SeqCst);
    }

    /// The run's stop flag (the one given in [`RunOptions`]).
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.flags.stop.clone()
    }

    fn source_end(&self) -> Option<StopReason> {
        *self
            .source_end
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    /// Messages taken in by all nodes so far: it grows while the drain
    /// makes progress.
    fn progress(&self) -> u64 {
        self.cells.iter().map(|c| c.snapshot().frames_in).sum()
    }

    /// Waits for the run to end: until every node has exited, or until the
    /// drain (after a stop or the end of input) has made no progress for
    /// the shutdown deadline, in which case the nodes still running are
    /// named and left detached. The deadline counts time without progress,
    /// not total drain time, so a slow stage working through its queue is
    /// not mistaken for a stuck one; a stuck one is reported at most one
    /// deadline after the last message moved.
    pub fn wait(mut self) -> Result<RunReport, ShutdownError> {
        let node_count = self.threads.len();
        let mut exited = vec![false; node_count];
        let mut exited_count = 0;
        // (when the drain last made progress, the progress count then)
        let mut drain: Option<(Instant, u64)> = None;
        while exited_count < node_count {
            let draining = self.flags.stop.load(Ordering::SeqCst) || self.source_end().is_some();
            if draining {
                let progress = self.progress() + exited_count as u64;
                match drain {
                    Some((_, seen)) if seen == progress => {}
                    _ => drain = Some((Instant::now(), progress)),
                }
            }
            if drain.is_some_and(|(since, _)| since.elapsed() >= self.shutdown_deadline) {
                break;
            }
            if let Ok(index) = self.done_rx.recv_timeout(POLL_INTERVAL) {
                if !exited[index] {
                    exited[index] = true;
                    exited_count += 1;
                }
            }
        }
        if exited_count < node_count {
            self.flags.stop.store(true, Ordering::SeqCst);
            self.flags.abort.store(true, Ordering::SeqCst);
            let grace_end = Instant::now() + ABORT_GRACE;
            while exited_count < node_count {
                let left = grace_end.saturating_duration_since(Instant::now());
                match self.done_rx.recv_timeout(left) {
                    Ok(index) if !exited[index] => {
                        exited[index] = true;
                        exited_count += 1;
                    }
                    Ok(_) => {}
                    Err(_) => break,
                }
            }
        }
        let mut failures = Vec::new();
        let mut stuck = Vec::new();
        for (index, slot) in self.threads.iter_mut().enumerate() {
            let name = self.cells[index].name().to_string();
            if !exited[index] {
                // Dropping the JoinHandle detaches the thread.
                slot.take();
                stuck.push(name);
                continue;
            }
            let Some(handle) = slot.take() else { continue };
            match handle.join() {
                Ok(Ok(())) => {}
                Ok(Err(message)) => failures.push(StageFailure {
                    stage: name,
                    message,
                }),
                Err(panic) => failures.push(StageFailure {
                    stage: name,
                    message: format!("panicked: {}", panic_message(&panic)),
                }),
            }
        }
        let report = RunReport {
            stages: self.stats(),
            stop_reason: self.source_end(),
            failures: failures.clone(),
            elapsed: self.started.elapsed(),
        };
        if !stuck.is_empty() {
            tracing::error!(stages = ?stuck, "pipeline stages stuck at the shutdown deadline");
            return Err(ShutdownError::Stuck {
                stages: stuck,
                deadline_s: self.shutdown_deadline.as_secs_f64(),
                report: Box::new(report),
            });
        }
        if !failures.is_empty() {
            return Err(ShutdownError::Failed {
                failures,
                report: Box::new(report),
            });
        }
        Ok(report)
    }
}

fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = panic.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = panic.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}

fn count_emit(cell: &StatsCell, outcome: EmitOutcome, gave_up_is_shutdown: bool) {
    if outcome.receiver_gone > 0 {
        cell.count_drop(|d| d.downstream_closed += outcome.receiver_gone);
    }
    if outcome.gave_up > 0 && gave_up_is_shutdown {
        cell.count_drop(|d| d.shutdown += outcome.gave_up);
    }
}

fn set_source_end(slot: &SourceEndSlot, reason: StopReason) {
    *slot.lock().unwrap_or_else(PoisonError::into_inner) = Some(reason);
}

/// The source's thread: pull, stamp the header, send, until the end of
/// input or a stop. A `Block` send that is waiting for room gives up on a
/// stop (the frame in hand is counted as a `shutdown` drop).
fn source_loop<S: Source>(
    mut source: S,
    mut out: Box<dyn Emit<S::Out>>,
    cell: &StatsCell,
    flags: &RunFlags,
    end_slot: &SourceEndSlot,
) -> NodeResult {
    let mut seq = 0u64;
    loop {
        if flags.stop.load(Ordering::SeqCst) {
            set_source_end(end_slot, StopReason::Stopped);
            return Ok(());
        }
        let timer = CallTimer::start();
        let item = source.next();
        timer.finish(cell);
        match item {
            Ok(None) => {
                set_source_end(end_slot, StopReason::EndOfInput);
                return Ok(());
            }
            Ok(Some(item)) => {
                cell.count_in();
                let header = Header {
                    seq,
                    source_seq: item.source_seq,
                    capture_time: item.arrived.unwrap_or_else(Instant::now),
                    frame_time_s: item.frame_time_s,
                };
                seq += 1;
                cell.count_out();
                let outcome = out.emit(
                    Msg {
                        header,
                        payload: item.payload,
                    },
                    &flags.stop,
                );
                count_emit(cell, outcome, true);
            }
            Err(StageError::Frame(error)) => {
                tracing::warn!(stage = cell.name(), "source frame skipped: {error}");
                cell.count_drop(|d| d.stage_error += 1);
            }
            Err(StageError::Fatal(error)) => {
                tracing::error!(stage = cell.name(), "source failed: {error}");
                set_source_end(end_slot, StopReason::SourceFailed);
                flags.stop.store(true, Ordering::SeqCst);
                return Err(error.to_string());
            }
        }
    }
}

/// Receives the next message, waking to look at the abort flag. `None`
/// means: stop now (input drained and closed, or aborted).
fn receive<T>(rx: &Receiver<Msg<T>>, flags: &RunFlags) -> Option<Msg<T>> {
    loop {
        match rx.recv_timeout(POLL_INTERVAL) {
            Ok(msg) => return Some(msg),
            Err(RecvTimeoutError::Disconnected) => return None,
            Err(RecvTimeoutError::Timeout) => {
                if flags.abort.load(Ordering::SeqCst) {
                    return None;
                }
            }
        }
    }
}

/// A stage's thread: process every message until the input is drained.
fn stage_loop<St: Stage>(
    mut stage: St,
    // Owned: dropping it on exit tells the sender this node is gone.
    rx: EdgeRx<St::In>,
    mut out: Box<dyn Emit<St::Out>>,
    cell: &StatsCell,
    flags: &RunFlags,
) -> NodeResult {
    while let Some(msg) = receive(&rx.rx, flags) {
        cell.count_in_aged(msg.header.capture_time.elapsed());
        let header = msg.header;
        let timer = CallTimer::start();
        let result = stage.process(msg);
        timer.finish(cell);
        match result {
            Ok(Some(payload)) => {
                cell.count_out();
                let outcome = out.emit(Msg { header, payload }, &flags.abort);
                count_emit(cell, outcome, false);
            }
            Ok(None) => {}
            Err(StageError::Frame(error)) => {
                tracing::warn!(
                    stage = cell.name(),
                    seq = header.seq,
                    "frame skipped: {error}"
                );
                cell.count_drop(|d| d.stage_error += 1);
            }
            Err(StageError::Fatal(error)) => {
                tracing::error!(
                    stage = cell.name(),
                    seq = header.seq,
                    "stage failed: {error}"
                );
                flags.stop.store(true, Ordering::SeqCst);
                return Err(error.to_string());
            }
        }
    }
    Ok(())
}

/// A sink's thread: consume every message, then `finish` (also when the
/// run was aborted because some other node is stuck).
fn sink_loop<K: Sink>(
    mut sink: K,
    rx: EdgeRx<K::In>,
    cell: &StatsCell,
    flags: &RunFlags,
) -> NodeResult {
    let mut failure = None;
    while let Some(msg) = receive(&rx.rx, flags) {
        cell.count_in_aged(msg.header.capture_time.elapsed());
        let seq = msg.header.seq;
        let timer = CallTimer::start();
        let result = sink.consume(msg);
        timer.finish(cell);
        match result {
            Ok(()) => cell.count_out(),
            Err(StageError::Frame(error)) => {
                tracing::warn!(stage = cell.name(), seq, "frame skipped: {error}");
                cell.count_drop(|d| d.stage_error += 1);
            }
            Err(StageError::Fatal(error)) => {
                tracing::error!(stage = cell.name(), seq, "sink failed: {error}");
                flags.stop.store(true, Ordering::SeqCst);
                failure = Some(error.to_string());
                break;
            }
        }
    }
    // Also after an abort (an upstream node is stuck): closing the take
    // with what arrived beats leaving it unterminated.
    let finished = sink.finish().map_err(|e| format!("finish: {e}"));
    match (failure, finished) {
        (Some(message), _) => Err(message),
        (None, result) => result,
    }
}
