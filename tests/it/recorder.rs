//! Integration tests: a take survives SIGTERM (closed with the exact frame
//! count) and SIGKILL (`mocapd repair` makes it whole, at most about a
//! second lost). The recording runs in a child process (this test binary
//! re-run on one ignored test) so that real signals can be sent to it.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::Quat;
use mocapd::bvh::Bvh;
use mocapd::output::{MotionFrame, Recorder};
use mocapd::pipeline::{self, EdgeConfig, Pipeline, RunOptions, Source, Sourced, StageError};
use mocapd::skeleton::{Joint, Pose, Skeleton};

use crate::util::mocapd;

const CHILD_ENV: &str = "MOCAPD_IT_RECORDER_TAKE";
const CHILD_FPS: f64 = 100.0;

fn skeleton() -> Skeleton {
    mocapd::skeleton::synthetic_skeleton().expect("plausible skeleton")
}

/// Poses paced like a camera, forever, reporting progress on stdout.
struct WavingSource {
    skeleton: Skeleton,
    next: u64,
    started: Instant,
}

impl Source for WavingSource {
    type Out = MotionFrame;

    fn next(&mut self) -> Result<Option<Sourced<MotionFrame>>, StageError> {
        let due = self.started + Duration::from_secs_f64(self.next as f64 / CHILD_FPS);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        let mut pose = Pose::rest(&self.skeleton);
        let angle = (self.next as f32 * 0.1).sin() * 60.0;
        pose.local_rotations[Joint::LeftUpperArm.index()] =
            Quat::from_rotation_z(angle.to_radians());
        let seq = self.next;
        self.next += 1;
        if seq % 10 == 0 {
            println!("produced {seq}");
        }
        Ok(Some(Sourced {
            source_seq: seq,
            frame_time_s: seq as f64 / CHILD_FPS,
            arrived: None,
            payload: MotionFrame { pose, lost: false },
        }))
    }
}

/// The child: records until a signal stops it. Runs only when spawned by
/// the tests below.
#[test]
#[ignore = "helper process for the signal tests"]
fn child_records_until_signalled() {
    let Some(path) = std::env::var_os(CHILD_ENV) else {
        return;
    };
    let skeleton = skeleton();
    let recorder = Recorder::create(Path::new(&path), &skeleton, 1.0 / CHILD_FPS).expect("create");
    let stop: Arc<AtomicBool> = pipeline::install_signal_flag().expect("signal handler");
    let source = WavingSource {
        skeleton,
        next: 0,
        started: Instant::now(),
    };
    let handle = Pipeline::source("poses", source)
        .sink("recorder", recorder, EdgeConfig::block(4))
        .spawn(RunOptions {
            stop,
            shutdown_deadline: Duration::from_secs(5),
        })
        .expect("spawn");
    let report = handle.wait().expect("clean drain");
    println!("done {}", report.stages[1].frames_out);
}

fn spawn_child(take: &Path) -> Child {
    Command::new(std::env::current_exe().expect("test binary"))
        .args([
            "recorder::child_records_until_signalled",
            "--exact",
            "--ignored",
            "--nocapture",
        ])
        .env(CHILD_ENV, take)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("child starts")
}

/// Reads the child's progress until it has produced `frames`; returns the
/// last count seen.
fn wait_for_progress(child: &mut Child, frames: u64) -> (u64, impl Iterator<Item = String>) {
    let stdout = child.stdout.take().expect("piped");
    let mut lines = BufReader::new(stdout).lines().map_while(Result::ok);
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut last = 0;
    while last < frames && Instant::now() < deadline {
        match lines.next() {
            Some(line) => {
                if let Some(n) = line.strip_prefix("produced ") {
                    last = n.trim().parse().unwrap_or(last);
                }
            }
            None => break,
        }
    }
    assert!(last >= frames, "child stalled at {last} frames");
    (last, lines)
}

fn send(signal: &str, child: &Child) {
    let status = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill {signal}");
}

fn wait_with_deadline(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        assert!(
            Instant::now() < deadline,
            "child did not exit within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn sigterm_mid_take_leaves_a_closed_valid_take() {
    let dir = tempfile::tempdir().expect("tempdir");
    let take = dir.path().join("take.bvh");
    let mut child = spawn_child(&take);
    let (_, lines) = wait_for_progress(&mut child, 60);
    send("-TERM", &child);
    let status = wait_with_deadline(&mut child, Duration::from_secs(10));
    assert!(
        status.success(),
        "the child drains and exits cleanly: {status:?}"
    );
    let recorded: u64 = lines
        .filter_map(|l| l.strip_prefix("done ").and_then(|n| n.trim().parse().ok()))
        .last()
        .expect("the child reports the frames recorded");
    let parsed = Bvh::read_file(&take).expect("a take closed on SIGTERM parses strictly");
    assert_eq!(parsed.frame_count() as u64, recorded);
    assert!(recorded >= 60, "{recorded}");
    // Nothing to repair: the Frames: field is exact.
    let out = mocapd(&["repair", take.to_str().expect("utf-8")]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("nothing to do"));
}

#[test]
fn sigkill_mid_take_is_repaired_with_at_most_a_second_lost() {
    let dir = tempfile::tempdir().expect("tempdir");
    let take = dir.path().join("take.bvh");
    let mut child = spawn_child(&take);
    let (produced, _lines) = wait_for_progress(&mut child, 250);
    send("-KILL", &child);
    wait_with_deadline(&mut child, Duration::from_secs(10));
    assert!(
        Bvh::read_file(&take).is_err(),
        "a killed take is not yet consistent"
    );
    let out = mocapd(&["repair", take.to_str().expect("utf-8")]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let parsed = Bvh::read_file(&take).expect("the repaired take parses");
    let kept = parsed.frame_count() as f64;
    let lost_s = (produced as f64 - kept) / CHILD_FPS;
    eprintln!("SIGKILL after {produced} frames: {kept} kept, {lost_s:.2} s lost");
    assert!(lost_s <= 1.0, "lost {lost_s:.2} s of frames");
}
