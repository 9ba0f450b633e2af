//! Bounded edges between nodes, each with its own full-queue policy.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{bounded, Receiver, SendTimeoutError, Sender, TrySendError};

use super::msg::Msg;
use super::stats::{NodeKind, StatsCell};

/// How often a blocked send or an idle receive wakes up to look at the stop
/// and abort flags: short enough that shutdown feels immediate, long enough
/// to cost nothing.
pub const POLL_INTERVAL: Duration = Duration::from_millis(20);

/// What a send does when the edge's queue is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgePolicy {
    /// Wait for room: nothing is lost (replay, recorders).
    Block,
    /// Drop the oldest queued message to make room, counted as a
    /// `queue_full` drop of the receiving node (a live camera, right after
    /// capture: the freshest frame wins).
    DropOldest,
}

/// An edge's capacity and policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EdgeConfig {
    /// Queue capacity in messages, at least 1.
    pub capacity: usize,
    /// What a send does when the queue is full.
    pub policy: EdgePolicy,
}

impl EdgeConfig {
    /// A `Block` edge of `capacity` messages.
    pub fn block(capacity: usize) -> EdgeConfig {
        EdgeConfig {
            capacity,
            policy: EdgePolicy::Block,
        }
    }

    /// A `DropOldest` edge of `capacity` messages.
    pub fn drop_oldest(capacity: usize) -> EdgeConfig {
        EdgeConfig {
            capacity,
            policy: EdgePolicy::DropOldest,
        }
    }
}

/// Result of a send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Sent {
    Delivered,
    /// The receiving node has stopped; the message is gone.
    ReceiverGone,
    /// `give_up` was raised while waiting for room; the message is gone.
    GaveUp,
}

/// The sending end of an edge.
#[derive(Debug)]
pub(crate) struct EdgeTx<T> {
    tx: Sender<Msg<T>>,
    // Kept so that `DropOldest` can evict from the queue's head. Because of
    // this clone the channel never looks disconnected to the sender, hence
    // `receiver_open`.
    rx: Receiver<Msg<T>>,
    receiver_open: Arc<AtomicBool>,
    policy: EdgePolicy,
    // The receiving node's counters (queue depth, queue_full drops).
    receiver_stats: StatsCell,
}

/// The receiving end of an edge. Dropping it (the node exits, also by
/// panicking) tells the sender that nobody will take messages any more.
#[derive(Debug)]
pub(crate) struct EdgeRx<T> {
    pub(crate) rx: Receiver<Msg<T>>,
    open: Arc<AtomicBool>,
}

impl<T> Drop for EdgeRx<T> {
    fn drop(&mut self) {
        self.open.store(false, Ordering::SeqCst);
    }
}

/// Creates an edge and the receiving node's counters (which read the
/// edge's queue depth).
pub(crate) fn new_edge<T: Send + 'static>(
    config: EdgeConfig,
    receiver_name: &str,
    receiver_kind: NodeKind,
) -> (EdgeTx<T>, EdgeRx<T>, StatsCell) {
    // crossbeam's capacity 0 is a rendezvous channel, which has no queue to
    // drop from; the builder rejects 0 before this is reached.
    let (tx, rx) = bounded(config.capacity.max(1));
    let depth_rx = rx.clone();
    let receiver_stats = StatsCell::new(
        receiver_name,
        receiver_kind,
        config.capacity,
        Box::new(move || depth_rx.len()),
    );
    let open = Arc::new(AtomicBool::new(true));
    let sender = EdgeTx {
        tx,
        rx: rx.clone(),
        receiver_open: open.clone(),
        policy: config.policy,
        receiver_stats: receiver_stats.clone(),
    };
    (sender, EdgeRx { rx, open }, receiver_stats)
}

impl<T> EdgeTx<T> {
    /// Sends under the edge's policy. A `Block` send waits for room,
    /// waking every [`POLL_INTERVAL`] to give up if `give_up` is set.
    pub(crate) fn send(&self, msg: Msg<T>, give_up: &AtomicBool) -> Sent {
        if !self.receiver_open() {
            return Sent::ReceiverGone;
        }
        let sent = match self.policy {
            EdgePolicy::Block => self.send_blocking(msg, give_up),
            EdgePolicy::DropOldest => self.send_dropping_oldest(msg),
        };
        if sent == Sent::Delivered {
            self.receiver_stats.note_queue_depth(self.tx.len());
        }
        sent
    }

    fn receiver_open(&self) -> bool {
        self.receiver_open.load(Ordering::SeqCst)
    }

    fn send_blocking(&self, mut msg: Msg<T>, give_up: &AtomicBool) -> Sent {
        loop {
            match self.tx.send_timeout(msg, POLL_INTERVAL) {
                Ok(()) => return Sent::Delivered,
                Err(SendTimeoutError::Disconnected(_)) => return Sent::ReceiverGone,
                Err(SendTimeoutError::Timeout(back)) => {
                    if !self.receiver_open() {
                        return Sent::ReceiverGone;
                    }
                    if give_up.load(Ordering::Relaxed) {
                        return Sent::GaveUp;
                    }
                    msg = back;
                }
            }
        }
    }

    fn send_dropping_oldest(&self, mut msg: Msg<T>) -> Sent {
        loop {
            match self.tx.try_send(msg) {
                Ok(()) => return Sent::Delivered,
                Err(TrySendError::Disconnected(_)) => return Sent::ReceiverGone,
                Err(TrySendError::Full(back)) => {
                    // The receiver may take one in between, in which case
                    // nothing is evicted and the retry simply succeeds.
                    if self.rx.try_recv().is_ok() {
                        self.receiver_stats.count_drop(|d| d.queue_full += 1);
                    }
                    msg = back;
                }
            }
        }
    }
}

/// What became of one emitted message across the node's output edges.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct EmitOutcome {
    /// Edges whose receiving node had stopped.
    pub(crate) receiver_gone: u64,
    /// Edges given up on while waiting for room.
    pub(crate) gave_up: u64,
}

impl EmitOutcome {
    fn add(&mut self, sent: Sent) {
        match sent {
            Sent::Delivered => {}
            Sent::ReceiverGone => self.receiver_gone += 1,
            Sent::GaveUp => self.gave_up += 1,
        }
    }
}

/// Where a node's output goes: one edge, or several for the fan-out to the
/// sinks.
pub(crate) trait Emit<T>: Send {
    /// Sends to every edge.
    fn emit(&mut self, msg: Msg<T>, give_up: &AtomicBool) -> EmitOutcome;
}

impl<T: Send> Emit<T> for EdgeTx<T> {
    fn emit(&mut self, msg: Msg<T>, give_up: &AtomicBool) -> EmitOutcome {
        let mut outcome = EmitOutcome::default();
        outcome.add(self.send(msg, give_up));
        outcome
    }
}

/// Fan-out: each sink has its own edge and policy, so a slow sink behind a
/// `DropOldest` edge never holds back the others.
pub(crate) struct FanOut<T> {
    pub(crate) edges: Vec<EdgeTx<T>>,
}

impl<T: Clone + Send> Emit<T> for FanOut<T> {
    fn emit(&mut self, msg: Msg<T>, give_up: &AtomicBool) -> EmitOutcome {
        let mut outcome = EmitOutcome::default();
        // The last edge takes the message itself: one clone fewer.
        if let Some((last, rest)) = self.edges.split_last() {
            for edge in rest {
                outcome.add(edge.send(msg.clone(), give_up));
            }
            outcome.add(last.send(msg, give_up));
        }
        outcome
    }
}
