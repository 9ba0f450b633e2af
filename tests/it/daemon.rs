//! Integration tests: `mocapd run` with a recording as the camera — the
//! BVH stream carries the take's frames and closes at the end; SIGTERM
//! mid-take leaves a closed take and exit status 0.

use std::io::{BufRead, BufReader, Read};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mocapd::bvh::Bvh;

use crate::util::{mocapd, stderr_of};

pub(crate) fn recording(dir: &Path, frames: u32) -> PathBuf {
    recording_with(dir, frames, &[])
}

/// A 320×240 synthetic recording of `frames` frames in `dir/rec`, with
/// extra `mocapd synth` arguments.
pub(crate) fn recording_with(dir: &Path, frames: u32, extra: &[&str]) -> PathBuf {
    recording_sized(dir, frames, "320x240", extra)
}

/// [`recording_with`] at another size (`WIDTHxHEIGHT`).
pub(crate) fn recording_sized(dir: &Path, frames: u32, size: &str, extra: &[&str]) -> PathBuf {
    let rec = dir.join("rec");
    let frames = frames.to_string();
    let mut args = vec![
        "synth",
        "--out",
        rec.to_str().expect("utf-8"),
        "--size",
        size,
        "--max-frames",
        &frames,
    ];
    args.extend_from_slice(extra);
    let out = mocapd(&args);
    assert!(out.status.success(), "synth: {}", stderr_of(&out));
    rec
}

/// Tests that replay a recording in real time (`mocapd run`) share the
/// machine with each other, but not with the browser test, whose Chromium
/// loads the machine enough to make a paced replay drop frames (which the
/// frame-count checks of those tests would read as lost).
static REALTIME: std::sync::RwLock<()> = std::sync::RwLock::new(());

thread_local! {
    /// This test thread's share of [`REALTIME`], released when the test's
    /// thread ends.
    static SHARE: std::cell::RefCell<Option<std::sync::RwLockReadGuard<'static, ()>>> =
        const { std::cell::RefCell::new(None) };
}

/// Takes this test's share of the machine (see [`REALTIME`]).
pub(crate) fn share_the_machine() {
    SHARE.with(|share| {
        let mut share = share.borrow_mut();
        if share.is_none() {
            *share = Some(REALTIME.read().unwrap_or_else(|e| e.into_inner()));
        }
    });
}

/// The whole machine for one test (the browser test): waits until no
/// real-time replay runs, for at most `limit`.
pub(crate) fn whole_machine(limit: Duration) -> Option<std::sync::RwLockWriteGuard<'static, ()>> {
    let deadline = Instant::now() + limit;
    loop {
        match REALTIME.try_write() {
            Ok(guard) => return Some(guard),
            Err(std::sync::TryLockError::Poisoned(e)) => return Some(e.into_inner()),
            Err(std::sync::TryLockError::WouldBlock) if Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(200));
            }
            Err(std::sync::TryLockError::WouldBlock) => return None,
        }
    }
}

/// `mocapd run` on the recording as a camera, recording into `takes`, the
/// stream and the control API on free ports, with `extra` arguments.
pub(crate) fn spawn_daemon(rec: &Path, takes: &Path, extra: &[&str]) -> Child {
    share_the_machine();
    spawn_daemon_alone(rec, takes, extra)
}

/// [`spawn_daemon`] for a test that holds [`whole_machine`] already.
pub(crate) fn spawn_daemon_alone(rec: &Path, takes: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args([
            "run",
            "--source",
            &format!("file:{}", rec.join("video.mp4").display()),
            "--record",
            takes.to_str().expect("utf-8"),
            "--stream",
            "127.0.0.1:0",
            "--tracker",
            "seed",
        ])
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mocapd run starts")
}

fn spawn_run(rec: &Path, takes: &Path) -> Child {
    let init = rec.join("init.json");
    spawn_daemon(
        rec,
        takes,
        &[
            "--init",
            init.to_str().expect("utf-8"),
            "--api",
            "127.0.0.1:0",
        ],
    )
}

/// The ports `mocapd run` announced on stderr.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Announced {
    pub stream: u16,
    pub api: u16,
}

fn port_after(line: &str, prefix: &str) -> Option<u16> {
    let rest = line.split(prefix).nth(1)?;
    let port: String = rest.chars().take_while(char::is_ascii_digit).collect();
    port.parse().ok()
}

/// Reads stderr until the stream and the control API announce their
/// addresses, then keeps draining it so the child never blocks on a full
/// pipe.
pub(crate) fn announced(child: &mut Child) -> Announced {
    let stderr = child.stderr.take().expect("piped");
    let mut lines = BufReader::new(stderr).lines().map_while(Result::ok);
    let deadline = Instant::now() + Duration::from_secs(60);
    let (mut stream, mut api) = (None, None);
    let mut seen = Vec::new();
    while Instant::now() < deadline {
        let Some(line) = lines.next() else { break };
        stream = stream.or_else(|| port_after(&line, "tcp://127.0.0.1:"));
        api = api.or_else(|| port_after(&line, "control API on http://127.0.0.1:"));
        seen.push(line);
        if let (Some(stream), Some(api)) = (stream, api) {
            std::thread::spawn(move || for _ in lines {});
            return Announced { stream, api };
        }
    }
    panic!("mocapd run never announced its stream and API: {seen:#?}");
}

/// Reads stderr until the stream announces its address.
fn stream_port(child: &mut Child) -> u16 {
    announced(child).stream
}

pub(crate) fn wait_with_deadline(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        assert!(
            Instant::now() < deadline,
            "mocapd run did not exit within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The takes in `dir`, sorted by name.
pub(crate) fn takes_in(dir: &Path) -> Vec<PathBuf> {
    let mut takes: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("takes dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    takes.sort();
    takes
}

pub(crate) fn only_take(dir: &Path) -> PathBuf {
    let takes = takes_in(dir);
    assert_eq!(takes.len(), 1, "{takes:?}");
    takes[0].clone()
}

#[test]
fn run_streams_the_take_and_closes_the_stream_at_the_end() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = recording(dir.path(), 75);
    let takes = dir.path().join("takes");
    let mut child = spawn_run(&rec, &takes);
    let port = stream_port(&mut child);
    let mut client = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    client
        .set_read_timeout(Some(Duration::from_secs(30)))
        .expect("timeout");
    let mut text = String::new();
    client
        .read_to_string(&mut text)
        .expect("the stream closes at the end");
    let status = wait_with_deadline(&mut child, Duration::from_secs(60));
    assert!(status.success(), "{status:?}");

    let take = Bvh::read_file(&only_take(&takes)).expect("take parses");
    assert_eq!(take.frame_count(), 60);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.first().copied(), Some("HIERARCHY"));
    let motion = lines.iter().position(|l| *l == "MOTION").expect("MOTION");
    assert_eq!(lines[motion + 1].trim(), "Frames: 0");
    let streamed = &lines[motion + 3..];
    assert!(
        !streamed.is_empty() && streamed.len() <= 60,
        "{} lines",
        streamed.len()
    );
    // The stream is the take: its lines are the take's last lines.
    let take_text = std::fs::read_to_string(only_take(&takes)).expect("read take");
    let take_lines: Vec<&str> = take_text.lines().collect();
    assert_eq!(&take_lines[take_lines.len() - streamed.len()..], streamed);
}

#[test]
fn sigterm_during_run_closes_the_take_and_exits_zero() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = recording(dir.path(), 150);
    let takes = dir.path().join("takes");
    let mut child = spawn_run(&rec, &takes);
    let _ = stream_port(&mut child);
    // Realtime pacing: after 2.5 s the take is under way, 2.5 s from its end.
    std::thread::sleep(Duration::from_millis(2500));
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
    let status = wait_with_deadline(&mut child, Duration::from_secs(20));
    assert!(status.success(), "{status:?}");
    let take = Bvh::read_file(&only_take(&takes)).expect("a take closed on SIGTERM parses");
    assert!(
        take.frame_count() > 0 && take.frame_count() < 135,
        "{}",
        take.frame_count()
    );
}
