//! Integration tests: a replayed file through the pipeline runtime, as the
//! daemon wires it (capture → stage → sinks).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mocapd::capture::{open_replay, Pacing, ReplayOptions};
use mocapd::image::ImageBgr8;
use mocapd::pipeline::{
    EdgeConfig, Msg, Pipeline, RunOptions, ShutdownError, Sink, Stage, StageError, StopReason,
};

use crate::capture::{index_of, write_video};

/// The source's sequence number and the index the frame showed.
type Seen = (u64, Option<u32>);

/// Reads the frame index off each image; optionally slow, like a real
/// segmentation stage.
struct IndexReader {
    pause: Duration,
}

impl Stage for IndexReader {
    type In = ImageBgr8;
    type Out = Seen;
    fn process(&mut self, msg: Msg<ImageBgr8>) -> Result<Option<Self::Out>, StageError> {
        std::thread::sleep(self.pause);
        Ok(Some((msg.header.source_seq, index_of(&msg.payload))))
    }
}

#[derive(Clone, Default)]
struct Collect {
    got: Arc<Mutex<Vec<Seen>>>,
    finished: Arc<AtomicBool>,
}

impl Collect {
    fn items(&self) -> Vec<Seen> {
        self.got.lock().map(|g| g.clone()).unwrap_or_default()
    }
}

impl Sink for Collect {
    type In = Seen;
    fn consume(&mut self, msg: Msg<Self::In>) -> Result<(), StageError> {
        if let Ok(mut got) = self.got.lock() {
            got.push(msg.payload);
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), StageError> {
        self.finished.store(true, Ordering::SeqCst);
        Ok(())
    }
}

fn video(dir: &std::path::Path, frames: u32) -> std::path::PathBuf {
    let path = dir.join("clip.avi");
    assert!(write_video(&path, ['M', 'J', 'P', 'G'], 30.0, frames));
    path
}

#[test]
fn fast_replay_behind_block_edges_delivers_every_frame_in_order() {
    const N: u32 = 25;
    let dir = tempfile::tempdir().expect("tempdir");
    let source = open_replay(video(dir.path(), N), &ReplayOptions::default()).expect("opens");
    let sink = Collect::default();
    let report = Pipeline::source("capture", source)
        .stage(
            "index",
            IndexReader {
                pause: Duration::from_millis(2),
            },
            EdgeConfig::block(2),
        )
        .sink("collect", sink.clone(), EdgeConfig::block(2))
        .spawn(RunOptions::default())
        .expect("spawns")
        .wait()
        .expect("clean run");
    let expected: Vec<Seen> = (0..N).map(|i| (u64::from(i), Some(i))).collect();
    assert_eq!(sink.items(), expected);
    assert!(sink.finished.load(Ordering::SeqCst));
    assert_eq!(report.stop_reason, Some(StopReason::EndOfInput));
    assert!(report.stages.iter().all(|s| s.drops.total() == 0));
}

#[test]
fn realtime_replay_behind_drop_oldest_drops_what_a_slow_stage_misses() {
    const N: u32 = 30;
    let dir = tempfile::tempdir().expect("tempdir");
    let options = ReplayOptions {
        pacing: Pacing::Realtime,
        ..ReplayOptions::default()
    };
    let source = open_replay(video(dir.path(), N), &options).expect("opens");
    let sink = Collect::default();
    // 100 ms per frame against a 33 ms frame period: about 2 in 3 frames
    // must be dropped right after capture.
    let report = Pipeline::source("capture", source)
        .stage(
            "index",
            IndexReader {
                pause: Duration::from_millis(100),
            },
            EdgeConfig::drop_oldest(1),
        )
        .sink("collect", sink.clone(), EdgeConfig::block(4))
        .spawn(RunOptions::default())
        .expect("spawns")
        .wait()
        .expect("clean run");
    eprintln!("{report}");
    let items = sink.items();
    let index = report
        .stages
        .iter()
        .find(|s| s.name == "index")
        .expect("stage stats");
    assert!(
        items.len() < N as usize,
        "{} frames got through",
        items.len()
    );
    assert_eq!(index.drops.queue_full, u64::from(N) - items.len() as u64);
    // What did arrive is in order and shows the right picture.
    assert!(items.windows(2).all(|w| w[0].0 < w[1].0));
    assert!(items.iter().all(|(seq, shown)| *shown == Some(*seq as u32)));
    // Nothing is lost after the first edge.
    let collect = report
        .stages
        .iter()
        .find(|s| s.name == "collect")
        .expect("sink stats");
    assert_eq!(collect.drops.total(), 0);
}

#[test]
fn decode_error_mid_stream_fails_the_run_naming_capture_and_the_file() {
    const N: u32 = 30;
    let dir = tempfile::tempdir().expect("tempdir");
    let path = video(dir.path(), N);
    let bytes = std::fs::read(&path).expect("read");
    std::fs::write(&path, &bytes[..bytes.len() / 2]).expect("truncate");
    let source = open_replay(&path, &ReplayOptions::default()).expect("header intact");
    let sink = Collect::default();
    let err = Pipeline::source("capture", source)
        .stage(
            "index",
            IndexReader {
                pause: Duration::ZERO,
            },
            EdgeConfig::block(4),
        )
        .sink("collect", sink.clone(), EdgeConfig::block(4))
        .spawn(RunOptions::default())
        .expect("spawns")
        .wait()
        .expect_err("truncated file");
    let text = err.to_string();
    assert!(
        text.contains("capture") && text.contains("clip.avi"),
        "{text}"
    );
    let ShutdownError::Failed { report, .. } = err else {
        panic!("expected Failed, got {err:?}");
    };
    assert_eq!(
        report.stop_reason,
        Some(mocapd::pipeline::StopReason::SourceFailed)
    );
    // Frames before the damage were all delivered, and the sink was closed.
    let items = sink.items();
    assert!(!items.is_empty() && items.len() < N as usize);
    assert!(items
        .iter()
        .enumerate()
        .all(|(i, (seq, _))| *seq == i as u64));
    assert!(sink.finished.load(Ordering::SeqCst));
}
