//! The live hub between the studio page's preview sink and the page's
//! WebSocket clients: every client has its own queue of
//! [`LIVE_QUEUE_MESSAGES`] that drops its oldest message when the client
//! does not keep up (a background tab, a stalled socket), counted per
//! hub. Publishing never blocks and costs nothing without a client.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

use axum::body::Bytes;
use glam::Vec2;
use tokio::sync::broadcast;

use crate::skeleton::JOINT_COUNT;

/// Frames queued per page client before its oldest is dropped: two, so
/// that a client that reads a little late still gets the newest frame
/// and one behind it, never a backlog that would show old frames.
pub const LIVE_QUEUE_MESSAGES: usize = 2;

/// What the latest frame showed, for the manual placement's prefill
/// (input pixels).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LatestView {
    /// The input frame index.
    pub frame: u64,
    /// The tracked points, during a session.
    pub points: Option<[Vec2; JOINT_COUNT]>,
    /// The silhouette's extent, when someone is in view.
    pub subject: Option<SubjectExtent>,
}

/// Where the person stands in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubjectExtent {
    pub head_top_in_image: Vec2,
    pub body_height_px: f32,
}

/// What the page clients share.
#[derive(Debug)]
pub struct LiveHub {
    tx: broadcast::Sender<Bytes>,
    clients: AtomicUsize,
    published: AtomicU64,
    dropped: AtomicU64,
    latest: Mutex<LatestView>,
}

/// The hub's counters for `/status`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LiveStats {
    pub clients: usize,
    pub published: u64,
    /// Messages a page client lost because it did not read them in time.
    pub dropped: u64,
}

impl LiveHub {
    /// A hub over a broadcast channel the daemon's wiring created (of
    /// [`LIVE_QUEUE_MESSAGES`]).
    pub fn new(tx: broadcast::Sender<Bytes>) -> LiveHub {
        LiveHub {
            tx,
            clients: AtomicUsize::new(0),
            published: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            latest: Mutex::new(LatestView::default()),
        }
    }

    /// Some page is connected.
    pub fn wanted(&self) -> bool {
        self.tx.receiver_count() > 0
    }

    /// Hands a message to every connected page (never blocks).
    pub fn publish(&self, message: Vec<u8>) {
        if self.tx.send(Bytes::from(message)).is_ok() {
            self.published.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// A new client's queue.
    pub fn subscribe(&self) -> broadcast::Receiver<Bytes> {
        self.tx.subscribe()
    }

    /// Counts a client in (until the guard drops).
    pub fn client(&self) -> ClientGuard<'_> {
        self.clients.fetch_add(1, Ordering::Relaxed);
        ClientGuard(self)
    }

    /// Counts messages a client lost to its full queue.
    pub fn count_dropped(&self, n: u64) {
        self.dropped.fetch_add(n, Ordering::Relaxed);
    }

    pub fn stats(&self) -> LiveStats {
        LiveStats {
            clients: self.clients.load(Ordering::Relaxed),
            published: self.published.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
        }
    }

    /// Keeps what the latest frame showed.
    pub fn set_latest(&self, view: LatestView) {
        *self.latest.lock().unwrap_or_else(PoisonError::into_inner) = view;
    }

    fn latest(&self) -> LatestView {
        *self.latest.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The latest frame's index.
    pub fn latest_frame(&self) -> u64 {
        self.latest().frame
    }

    /// The latest tracked points and their frame.
    pub fn latest_points(&self) -> Option<(u64, [Vec2; JOINT_COUNT])> {
        let view = self.latest();
        view.points.map(|p| (view.frame, p))
    }

    /// The latest silhouette's extent.
    pub fn latest_subject(&self) -> Option<SubjectExtent> {
        self.latest().subject
    }
}

/// A connected page client; uncounted when dropped.
#[derive(Debug)]
pub struct ClientGuard<'a>(&'a LiveHub);

impl Drop for ClientGuard<'_> {
    fn drop(&mut self) {
        self.0.clients.fetch_sub(1, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slow_client_loses_its_oldest_messages_and_they_are_counted() {
        let (tx, _) = broadcast::channel(LIVE_QUEUE_MESSAGES);
        let hub = LiveHub::new(tx);
        assert!(!hub.wanted());
        hub.publish(vec![0]); // nobody listens: not counted as published
        let mut fast = hub.subscribe();
        let mut slow = hub.subscribe();
        assert!(hub.wanted());
        for i in 1..=5u8 {
            hub.publish(vec![i]);
            assert_eq!(fast.try_recv().ok().map(|b| b[0]), Some(i));
        }
        match slow.try_recv() {
            Err(broadcast::error::TryRecvError::Lagged(n)) => hub.count_dropped(n),
            other => panic!("expected a lag, got {other:?}"),
        }
        // The newest two remain, oldest first.
        assert_eq!(slow.try_recv().ok().map(|b| b[0]), Some(4));
        assert_eq!(slow.try_recv().ok().map(|b| b[0]), Some(5));
        let stats = hub.stats();
        assert_eq!((stats.published, stats.dropped), (5, 3));
        let guard = hub.client();
        assert_eq!(hub.stats().clients, 1);
        drop(guard);
        assert_eq!(hub.stats().clients, 0);
    }
}
