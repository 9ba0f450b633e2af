//! Runtime tests with tiny in-memory nodes (no video). Only generous
//! deadlines are asserted, never speed.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::*;

/// Long enough for any healthy test run on a loaded 2-core machine.
const GENEROUS: Duration = Duration::from_secs(20);

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct TestError(String);

/// Emits 0..count (or forever), optionally sleeping before each item.
struct Counter {
    next: u64,
    count: Option<u64>,
    pause: Duration,
}

impl Counter {
    fn finite(count: u64) -> Counter {
        Counter {
            next: 0,
            count: Some(count),
            pause: Duration::ZERO,
        }
    }
}

impl Source for Counter {
    type Out = u64;
    fn next(&mut self) -> Result<Option<Sourced<u64>>, StageError> {
        if self.count.is_some_and(|c| self.next >= c) {
            return Ok(None);
        }
        std::thread::sleep(self.pause);
        let i = self.next;
        self.next += 1;
        Ok(Some(Sourced {
            source_seq: i + 1000,
            frame_time_s: i as f64 / 30.0,
            arrived: None,
            payload: i,
        }))
    }
}

/// Records what it receives; optionally slow.
#[derive(Clone, Default)]
struct Recorder {
    received: Arc<Mutex<Vec<Msg<u64>>>>,
    finished: Arc<AtomicBool>,
    pause: Duration,
}

impl Recorder {
    fn slow(pause: Duration) -> Recorder {
        Recorder {
            pause,
            ..Recorder::default()
        }
    }

    fn payloads(&self) -> Vec<u64> {
        self.received
            .lock()
            .map(|r| r.iter().map(|m| m.payload).collect())
            .unwrap_or_default()
    }
}

impl Sink for Recorder {
    type In = u64;
    fn consume(&mut self, msg: Msg<u64>) -> Result<(), StageError> {
        std::thread::sleep(self.pause);
        self.received
            .lock()
            .map_err(|_| StageError::fatal(TestError("poisoned".into())))?
            .push(msg);
        Ok(())
    }
    fn finish(&mut self) -> Result<(), StageError> {
        self.finished.store(true, Ordering::SeqCst);
        Ok(())
    }
}

/// Doubles its input; fails or skips on chosen inputs.
struct Doubler {
    frame_error_every: u64,
    skip_every: u64,
    fatal_at: Option<u64>,
    panic_at: Option<u64>,
    pause: Duration,
}

impl Default for Doubler {
    fn default() -> Self {
        Doubler {
            frame_error_every: u64::MAX,
            skip_every: u64::MAX,
            fatal_at: None,
            panic_at: None,
            pause: Duration::ZERO,
        }
    }
}

impl Stage for Doubler {
    type In = u64;
    type Out = u64;
    fn process(&mut self, msg: Msg<u64>) -> Result<Option<u64>, StageError> {
        std::thread::sleep(self.pause);
        let x = msg.payload;
        if self.fatal_at == Some(x) {
            return Err(StageError::fatal(TestError(format!("broken at {x}"))));
        }
        if self.panic_at == Some(x) {
            panic!("test panic at {x}");
        }
        if x % self.frame_error_every == self.frame_error_every - 1 {
            return Err(StageError::frame(TestError(format!("bad frame {x}"))));
        }
        if x % self.skip_every == self.skip_every - 1 {
            return Ok(None);
        }
        Ok(Some(x * 2))
    }
}

/// Hangs on input `at` until `release` is raised; raises `hung` when it does.
struct Hang {
    at: u64,
    hung: Arc<AtomicBool>,
    release: Arc<AtomicBool>,
}

impl Stage for Hang {
    type In = u64;
    type Out = u64;
    fn process(&mut self, msg: Msg<u64>) -> Result<Option<u64>, StageError> {
        if msg.payload == self.at {
            self.hung.store(true, Ordering::SeqCst);
            while !self.release.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        Ok(Some(msg.payload))
    }
}

fn options(deadline: Duration) -> RunOptions {
    RunOptions {
        stop: Arc::new(AtomicBool::new(false)),
        shutdown_deadline: deadline,
    }
}

fn stats_of<'a>(report: &'a RunReport, name: &str) -> &'a StageStats {
    report
        .stages
        .iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("no stats for {name}"))
}

fn wait_until(what: &str, condition: impl Fn() -> bool) {
    let start = Instant::now();
    while !condition() {
        assert!(start.elapsed() < GENEROUS, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn block_edge_behind_slow_sink_loses_nothing_and_keeps_order() {
    const N: u64 = 60;
    let sink = Recorder::slow(Duration::from_millis(2));
    let handle = Pipeline::source("capture", Counter::finite(N))
        .stage("double", Doubler::default(), EdgeConfig::block(2))
        .sink("record", sink.clone(), EdgeConfig::block(2))
        .spawn(options(GENEROUS))
        .expect("spawns");
    let report = handle.wait().expect("clean run");
    let expected: Vec<u64> = (0..N).map(|i| i * 2).collect();
    assert_eq!(sink.payloads(), expected);
    assert!(sink.finished.load(Ordering::SeqCst));
    assert_eq!(report.stop_reason, Some(StopReason::EndOfInput));
    for stats in &report.stages {
        assert_eq!(stats.drops, DropCounts::default(), "{}", stats.name);
        assert_eq!(stats.frames_in, N, "{}", stats.name);
    }
    // The slow sink kept its 2-slot queue full at some point.
    assert_eq!(stats_of(&report, "record").queue_depth_max, 2);
    // Headers: our seq is contiguous, the source's seq and time carried.
    let received = sink.received.lock().expect("lock");
    for (i, msg) in received.iter().enumerate() {
        assert_eq!(msg.header.seq, i as u64);
        assert_eq!(msg.header.source_seq, i as u64 + 1000);
        assert!((msg.header.frame_time_s - i as f64 / 30.0).abs() < 1e-12);
    }
}

#[test]
fn drop_oldest_edge_counts_exactly_what_the_slow_sink_missed() {
    const N: u64 = 200;
    let sink = Recorder::slow(Duration::from_millis(3));
    let handle = Pipeline::source("capture", Counter::finite(N))
        .sink("record", sink.clone(), EdgeConfig::drop_oldest(2))
        .spawn(options(GENEROUS))
        .expect("spawns");
    let report = handle.wait().expect("clean run");
    let got = sink.payloads();
    let drops = stats_of(&report, "record").drops;
    assert!(
        got.len() < N as usize,
        "a 3 ms sink cannot keep up with an unpaced source"
    );
    assert_eq!(drops.queue_full, N - got.len() as u64);
    assert_eq!(drops.total(), drops.queue_full);
    assert!(got.windows(2).all(|w| w[0] < w[1]), "order kept: {got:?}");
    // Oldest dropped, so the newest frame always survives.
    assert_eq!(got.last(), Some(&(N - 1)));
    assert!(sink.finished.load(Ordering::SeqCst));
}

#[test]
fn stats_count_errors_skips_and_times() {
    const N: u64 = 30;
    let sink = Recorder::default();
    let doubler = Doubler {
        frame_error_every: 3,
        skip_every: 5,
        pause: Duration::from_millis(1),
        ..Doubler::default()
    };
    let report = Pipeline::source("capture", Counter::finite(N))
        .stage("double", doubler, EdgeConfig::block(4))
        .sink("record", sink.clone(), EdgeConfig::block(4))
        .spawn(options(GENEROUS))
        .expect("spawns")
        .wait()
        .expect("frame errors do not fail the run");
    let errors = (0..N).filter(|x| x % 3 == 2).count() as u64;
    let skips = (0..N).filter(|x| x % 3 != 2 && x % 5 == 4).count() as u64;
    let stage = stats_of(&report, "double");
    assert_eq!(stage.frames_in, N);
    assert_eq!(stage.drops.stage_error, errors);
    assert_eq!(stage.frames_out, N - errors - skips);
    assert_eq!(stats_of(&report, "record").frames_in, N - errors - skips);
    assert_eq!(sink.payloads().len() as u64, N - errors - skips);
    // A sleep is never shorter than asked.
    assert!(stage.mean_process >= Duration::from_millis(1));
    assert!(stage.p99_process >= stage.mean_process.min(Duration::from_millis(1)));
    // Every message reaching the sink spent at least the 1 ms sleep upstream.
    let sink_stats = stats_of(&report, "record");
    assert!(sink_stats.mean_latency >= Duration::from_millis(1));
    assert!(sink_stats.p99_latency >= Duration::from_millis(1));
    assert_eq!(stats_of(&report, "capture").mean_latency, Duration::ZERO);
    let table = report.to_string();
    assert!(
        table.contains("double") && table.contains("record"),
        "{table}"
    );
}

#[test]
fn fan_out_slow_sink_drops_without_holding_back_the_other() {
    const N: u64 = 150;
    let all = Recorder::default();
    let slow = Recorder::slow(Duration::from_millis(3));
    let report = Pipeline::source("capture", Counter::finite(N))
        .stage("double", Doubler::default(), EdgeConfig::block(4))
        .sink("all", all.clone(), EdgeConfig::block(4))
        .sink("slow", slow.clone(), EdgeConfig::drop_oldest(1))
        .spawn(options(GENEROUS))
        .expect("spawns")
        .wait()
        .expect("clean run");
    assert_eq!(all.payloads(), (0..N).map(|i| i * 2).collect::<Vec<_>>());
    let slow_got = slow.payloads().len() as u64;
    assert!(slow_got < N);
    assert_eq!(stats_of(&report, "slow").drops.queue_full, N - slow_got);
    assert!(all.finished.load(Ordering::SeqCst) && slow.finished.load(Ordering::SeqCst));
}

#[test]
fn external_stop_mid_run_drains_in_order_and_finishes_sinks() {
    let sink = Recorder::slow(Duration::from_millis(1));
    let endless = Counter {
        next: 0,
        count: None,
        pause: Duration::from_millis(1),
    };
    let handle = Pipeline::source("capture", endless)
        .stage("double", Doubler::default(), EdgeConfig::block(4))
        .sink("record", sink.clone(), EdgeConfig::block(4))
        .spawn(options(GENEROUS))
        .expect("spawns");
    wait_until("20 frames at the sink", || {
        handle
            .stats()
            .iter()
            .any(|s| s.name == "record" && s.frames_in >= 20)
    });
    handle.stop();
    let report = handle.wait().expect("clean stop");
    assert_eq!(report.stop_reason, Some(StopReason::Stopped));
    assert!(sink.finished.load(Ordering::SeqCst));
    let got = sink.payloads();
    let source = stats_of(&report, "capture");
    // Everything the source sent arrived, in order (Block edges).
    assert_eq!(got.len() as u64, source.frames_out - source.drops.shutdown);
    assert_eq!(
        got,
        (0..got.len() as u64).map(|i| i * 2).collect::<Vec<_>>()
    );
}

#[test]
fn hanging_stage_is_named_at_the_deadline_after_a_stop() {
    let hung = Arc::new(AtomicBool::new(false));
    let release = Arc::new(AtomicBool::new(false));
    let hang = Hang {
        at: 3,
        hung: hung.clone(),
        release: release.clone(),
    };
    let sink = Recorder::default();
    let endless = Counter {
        next: 0,
        count: None,
        pause: Duration::ZERO,
    };
    let handle = Pipeline::source("capture", endless)
        .stage("hang", hang, EdgeConfig::block(2))
        .sink("record", sink.clone(), EdgeConfig::block(2))
        .spawn(options(Duration::from_millis(300)))
        .expect("spawns");
    wait_until("the stage to hang", || hung.load(Ordering::SeqCst));
    handle.stop();
    let started = Instant::now();
    let result = handle.wait();
    release.store(true, Ordering::SeqCst);
    match result {
        Err(ShutdownError::Stuck { stages, report, .. }) => {
            assert_eq!(stages, vec!["hang".to_string()]);
            assert!(stages
                .iter()
                .all(|s| report.stages.iter().any(|r| &r.name == s)));
        }
        other => panic!("expected Stuck, got {other:?}"),
    }
    assert!(started.elapsed() >= Duration::from_millis(300));
    assert!(started.elapsed() < GENEROUS);
    // The sink's input never closed, yet it closed its output.
    assert!(sink.finished.load(Ordering::SeqCst));
    assert_eq!(sink.payloads(), vec![0, 1, 2]);
}

#[test]
fn hanging_stage_is_named_at_the_deadline_after_end_of_input() {
    let hung = Arc::new(AtomicBool::new(false));
    let release = Arc::new(AtomicBool::new(false));
    let hang = Hang {
        at: 1,
        hung: hung.clone(),
        release: release.clone(),
    };
    let result = Pipeline::source("capture", Counter::finite(3))
        .stage("hang", hang, EdgeConfig::block(8))
        .sink("record", Recorder::default(), EdgeConfig::block(8))
        .spawn(options(Duration::from_millis(200)))
        .expect("spawns")
        .wait();
    release.store(true, Ordering::SeqCst);
    let err = result.expect_err("stuck");
    assert!(err.to_string().contains("hang"), "{err}");
    match err {
        ShutdownError::Stuck { stages, report, .. } => {
            assert_eq!(stages, vec!["hang".to_string()]);
            assert_eq!(report.stop_reason, Some(StopReason::EndOfInput));
        }
        other => panic!("expected Stuck, got {other:?}"),
    }
}

/// A source whose `next` blocks (a camera that stopped delivering) after
/// `frames` items, until `release`.
struct StuckSource {
    frames: u64,
    emitted: u64,
    release: Arc<AtomicBool>,
}

impl Source for StuckSource {
    type Out = u64;
    fn next(&mut self) -> Result<Option<Sourced<u64>>, StageError> {
        if self.emitted == self.frames {
            while !self.release.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(5));
            }
            return Ok(None);
        }
        self.emitted += 1;
        Ok(Some(Sourced {
            source_seq: self.emitted - 1,
            frame_time_s: 0.0,
            arrived: None,
            payload: self.emitted - 1,
        }))
    }
}

#[test]
fn stuck_source_is_named_and_sinks_still_finish() {
    let release = Arc::new(AtomicBool::new(false));
    let source = StuckSource {
        frames: 4,
        emitted: 0,
        release: release.clone(),
    };
    let sink = Recorder::default();
    let handle = Pipeline::source("camera", source)
        .stage("double", Doubler::default(), EdgeConfig::block(2))
        .sink("record", sink.clone(), EdgeConfig::block(8))
        .spawn(options(Duration::from_millis(200)))
        .expect("spawns");
    wait_until("4 frames at the sink", || sink.payloads().len() == 4);
    handle.stop();
    let result = handle.wait();
    release.store(true, Ordering::SeqCst);
    match result {
        Err(ShutdownError::Stuck { stages, report, .. }) => {
            assert_eq!(stages, vec!["camera".to_string()]);
            assert_eq!(report.stop_reason, None);
        }
        other => panic!("expected Stuck, got {other:?}"),
    }
    assert_eq!(sink.payloads(), vec![0, 2, 4, 6]);
    assert!(sink.finished.load(Ordering::SeqCst));
}

#[test]
fn slow_drain_longer_than_the_deadline_is_not_stuck() {
    const N: u64 = 30;
    let sink = Recorder::default();
    let slow = Doubler {
        pause: Duration::from_millis(60),
        ..Doubler::default()
    };
    // After the end of input, 8+ queued frames at 60 ms each take more
    // than twice the 250 ms deadline, but a frame moves every 60 ms.
    let report = Pipeline::source("capture", Counter::finite(N))
        .stage("slow", slow, EdgeConfig::block(8))
        .sink("record", sink.clone(), EdgeConfig::block(8))
        .spawn(options(Duration::from_millis(250)))
        .expect("spawns")
        .wait()
        .expect("progressing drain is not stuck");
    assert_eq!(sink.payloads().len() as u64, N);
    assert!(report.elapsed >= Duration::from_millis(60 * N));
}

#[test]
fn fatal_stage_error_stops_the_run_drains_and_finishes() {
    let sink = Recorder::default();
    let doubler = Doubler {
        fatal_at: Some(5),
        ..Doubler::default()
    };
    let endless = Counter {
        next: 0,
        count: None,
        pause: Duration::from_millis(1),
    };
    let err = Pipeline::source("capture", endless)
        .stage("double", doubler, EdgeConfig::block(4))
        .sink("record", sink.clone(), EdgeConfig::block(4))
        .spawn(options(GENEROUS))
        .expect("spawns")
        .wait()
        .expect_err("the stage failed");
    match &err {
        ShutdownError::Failed { failures, report } => {
            assert_eq!(failures.len(), 1);
            assert_eq!(failures[0].stage, "double");
            assert!(failures[0].message.contains("broken at 5"));
            assert_eq!(report.stop_reason, Some(StopReason::Stopped));
        }
        other => panic!("expected Failed, got {other:?}"),
    }
    assert!(err.to_string().contains("double"), "{err}");
    assert_eq!(sink.payloads(), vec![0, 2, 4, 6, 8]);
    assert!(sink.finished.load(Ordering::SeqCst));
}

/// Fails fatally on its `at`-th message.
struct FailingSink {
    at: u64,
    seen: u64,
    finished: Arc<AtomicBool>,
}

impl Sink for FailingSink {
    type In = u64;
    fn consume(&mut self, _: Msg<u64>) -> Result<(), StageError> {
        self.seen += 1;
        if self.seen == self.at {
            return Err(StageError::fatal(TestError("disk full".into())));
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), StageError> {
        self.finished.store(true, Ordering::SeqCst);
        Ok(())
    }
}

#[test]
fn failed_sink_releases_a_stage_blocked_on_its_full_edge() {
    let finished = Arc::new(AtomicBool::new(false));
    let sink = FailingSink {
        at: 3,
        seen: 0,
        finished: finished.clone(),
    };
    let other = Recorder::default();
    let err = Pipeline::source("capture", Counter::finite(1_000_000))
        .stage("double", Doubler::default(), EdgeConfig::block(1))
        .sink("failing", sink, EdgeConfig::block(1))
        .sink("other", other.clone(), EdgeConfig::block(1))
        .spawn(options(GENEROUS))
        .expect("spawns")
        .wait()
        .expect_err("the sink failed");
    let ShutdownError::Failed { failures, report } = err else {
        panic!("expected Failed (not Stuck), got {err:?}");
    };
    assert_eq!(failures.len(), 1);
    assert_eq!(failures[0].stage, "failing");
    assert!(failures[0].message.contains("disk full"));
    // The sink still closed its output, and the stage noticed it was gone
    // instead of waiting for the deadline.
    assert!(finished.load(Ordering::SeqCst));
    assert!(other.finished.load(Ordering::SeqCst));
    assert!(stats_of(&report, "double").drops.downstream_closed >= 1);
    assert!(report.elapsed < GENEROUS);
}

#[test]
fn panicking_stage_is_reported_and_the_rest_drains() {
    let sink = Recorder::default();
    let doubler = Doubler {
        panic_at: Some(2),
        ..Doubler::default()
    };
    let err = Pipeline::source("capture", Counter::finite(1_000_000))
        .stage("double", doubler, EdgeConfig::block(4))
        .sink("record", sink.clone(), EdgeConfig::block(4))
        .spawn(options(GENEROUS))
        .expect("spawns")
        .wait()
        .expect_err("the stage panicked");
    let ShutdownError::Failed { failures, .. } = err else {
        panic!("expected Failed, got {err:?}");
    };
    assert_eq!(failures[0].stage, "double");
    assert!(
        failures[0].message.contains("test panic at 2"),
        "{:?}",
        failures
    );
    assert_eq!(sink.payloads(), vec![0, 2]);
    assert!(sink.finished.load(Ordering::SeqCst));
}

#[test]
fn bad_wiring_is_refused() {
    let err = Pipeline::source("x", Counter::finite(1))
        .sink("x", Recorder::default(), EdgeConfig::block(1))
        .spawn(RunOptions::default())
        .expect_err("duplicate");
    assert!(
        matches!(err, PipelineError::DuplicateName(ref n) if n == "x"),
        "{err}"
    );
    let err = Pipeline::source("capture", Counter::finite(1))
        .sink("record", Recorder::default(), EdgeConfig::block(0))
        .spawn(RunOptions::default())
        .expect_err("zero capacity");
    assert!(err.to_string().contains("record"), "{err}");
}

#[test]
fn stats_are_readable_while_running() {
    let release = Arc::new(AtomicBool::new(false));
    let seen = Arc::new(AtomicU64::new(0));
    struct Gate {
        release: Arc<AtomicBool>,
        seen: Arc<AtomicU64>,
    }
    impl Sink for Gate {
        type In = u64;
        fn consume(&mut self, _: Msg<u64>) -> Result<(), StageError> {
            self.seen.fetch_add(1, Ordering::SeqCst);
            while !self.release.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(2));
            }
            Ok(())
        }
        fn finish(&mut self) -> Result<(), StageError> {
            Ok(())
        }
    }
    let gate = Gate {
        release: release.clone(),
        seen: seen.clone(),
    };
    let handle = Pipeline::source("capture", Counter::finite(10))
        .sink("gate", gate, EdgeConfig::block(3))
        .spawn(options(GENEROUS))
        .expect("spawns");
    // The gate holds one message; its queue fills to capacity behind it.
    wait_until("a full queue", || {
        seen.load(Ordering::SeqCst) == 1
            && handle
                .stats()
                .iter()
                .any(|s| s.name == "gate" && s.queue_depth == 3)
    });
    let gate_stats = handle
        .stats()
        .into_iter()
        .find(|s| s.name == "gate")
        .expect("gate stats");
    assert_eq!((gate_stats.frames_in, gate_stats.queue_capacity), (1, 3));
    release.store(true, Ordering::SeqCst);
    let report = handle.wait().expect("clean run");
    assert_eq!(stats_of(&report, "gate").frames_in, 10);
    assert_eq!(seen.load(Ordering::SeqCst), 10);
}

#[test]
fn signal_raises_the_flag() {
    let flag = install_signal_flag().expect("handler installs");
    assert!(!flag.load(Ordering::SeqCst));
    signal_hook::low_level::raise(signal_hook::consts::SIGTERM).expect("raise");
    wait_until("the flag", || flag.load(Ordering::SeqCst));
}

/// Measurement, not a check of speed: run with
/// `cargo test --lib pipeline::tests::measure -- --ignored --nocapture`.
#[test]
#[ignore = "measurement; prints figures"]
fn measure_runtime_overhead() {
    const N: u64 = 200_000;
    let a = Recorder::default();
    let b = Recorder::default();
    let started = Instant::now();
    let report = Pipeline::source("capture", Counter::finite(N))
        .stage("double1", Doubler::default(), EdgeConfig::block(16))
        .stage("double2", Doubler::default(), EdgeConfig::block(16))
        .sink("a", a.clone(), EdgeConfig::block(16))
        .sink("b", b.clone(), EdgeConfig::drop_oldest(16))
        .spawn(options(GENEROUS * 10))
        .expect("spawns")
        .wait()
        .expect("clean run");
    let elapsed = started.elapsed();
    assert_eq!(a.payloads().len() as u64, N);
    println!(
        "{N} messages, 5 nodes, 4 edges: {:.0} ms, {:.2} µs per message end to end throughput",
        elapsed.as_secs_f64() * 1e3,
        elapsed.as_secs_f64() * 1e6 / N as f64
    );
    println!("{report}");
}
