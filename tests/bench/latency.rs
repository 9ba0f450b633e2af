//! Live latency and memory soak of `mocapd run` (a bench command, not a
//! test: the figures depend on the machine and its load).
//!
//! `cargo bench --bench latency` renders the built-in demo motion at
//! 640×480, 30 fps, replays it in real time and in a loop as the camera
//! (`mocapd run --source file:… --loop`), reads the BVH stream with one
//! client, samples the daemon's resident memory once a second, and after
//! `MOCAPD_SOAK_S` seconds (default 60; the soak is 600) stops it
//! with SIGTERM. It prints the daemon's own capture → socket latency
//! (p50/p99 over the whole run), its drops (in all, and after the warm-up,
//! from the control API's `/status`), the lines the client got, and the
//! memory at the end of the warm-up against the end of the run.
//!
//! Options (environment): `MOCAPD_SOAK_S` (seconds), `MOCAPD_TRACKER`
//! (`seed` or `fit`, default: the config's default), `MOCAPD_SOAK_CLIP`
//! (a BVH clip to render instead of the demo: the demo is 7 s, so a long
//! soak loses and re-acquires the subject at every loop, about 90 times in
//! 10 minutes; a long clip measures steady tracking), `MOCAPD_SOAK_CAMERA`
//! (a size such as `1920x1080`: the recording is rendered at that size,
//! encoded as MJPEG (`ffmpeg -c:v mjpeg -q:v 3`, the webcam's format) and
//! played through the live camera path, `--source camera-replay:FILE`:
//! negotiation, the driver's 4 buffers, MJPEG decoded at the working size,
//! the drop-oldest edge after capture; latency then counts from the moment
//! the frame leaves the driver, before decoding).

#[path = "common.rs"]
mod common;
use common::mjpeg;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use mocapd::synth::{demo_motion, synthesize_bvh, SynthOptions};

/// Memory before this is start-up (OpenCV, the first frames, the stream's
/// buffers filling); the soak compares memory after it with the end.
const WARM_UP_S: u64 = 10;

fn main() {
    let soak_s: u64 = std::env::var("MOCAPD_SOAK_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60)
        .max(WARM_UP_S + 5);
    let tracker = std::env::var("MOCAPD_TRACKER").ok();
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = dir.path().join("rec");
    let clip = std::env::var("MOCAPD_SOAK_CLIP").ok();
    let camera = std::env::var("MOCAPD_SOAK_CAMERA").ok().map(|size| {
        let parsed = size
            .split_once('x')
            .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)));
        parsed.unwrap_or_else(|| panic!("MOCAPD_SOAK_CAMERA={size}: expected WIDTHxHEIGHT"))
    });
    let mut options = SynthOptions::default();
    if let Some((width, height)) = camera {
        options.width = width;
        options.height = height;
    }
    match &clip {
        Some(path) => {
            mocapd::synth::synthesize(std::path::Path::new(path), &rec, &options, &mut |_, _| {})
                .expect("render the clip");
        }
        None => {
            synthesize_bvh(&demo_motion(), "demo", &rec, &options, &mut |_, _| {})
                .expect("render the demo recording");
        }
    }
    let source = match camera {
        Some(_) => format!("camera-replay:{}", mjpeg(&rec).display()),
        None => format!("file:{}", rec.join("video.mp4").display()),
    };
    let takes = dir.path().join("takes");
    let mut child = spawn(&source, &rec, &takes, tracker.as_deref());
    let (port, api_port) = announced_ports(&mut child);
    let lines = Arc::new(AtomicU64::new(0));
    let client = {
        let lines = lines.clone();
        let stream = TcpStream::connect(("127.0.0.1", port)).expect("connect to the stream");
        std::thread::spawn(move || {
            // Motion lines follow the header's `Frame Time:` line.
            let mut in_motion = false;
            for line in BufReader::new(stream).lines() {
                let Ok(line) = line else { break };
                if in_motion {
                    lines.fetch_add(1, Ordering::Relaxed);
                } else {
                    in_motion = line.starts_with("Frame Time:");
                }
            }
        })
    };
    let pid = child.id();
    let started = Instant::now();
    let mut rss_kib = Vec::new();
    let mut drops_at_warm_up = None;
    while started.elapsed() < Duration::from_secs(soak_s) {
        std::thread::sleep(Duration::from_secs(1));
        match resident_kib(pid) {
            Some(kib) => rss_kib.push((started.elapsed().as_secs(), kib)),
            None => break,
        }
        if drops_at_warm_up.is_none() && started.elapsed() >= Duration::from_secs(WARM_UP_S) {
            drops_at_warm_up = status_drops(api_port);
        }
    }
    let drops_at_end = status_drops(api_port);
    let status = Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill -TERM failed");
    let output = child.wait_with_output().expect("mocapd run exits");
    client.join().expect("client thread");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let what = clip.as_deref().unwrap_or("the demo");
    let path = match camera {
        Some((w, h)) => format!("{w}×{h} MJPEG through the live camera path (camera-replay)"),
        None => "640×480 replayed from the file".to_string(),
    };
    println!("mocapd run, {what} at {path}, 30 fps looped, {soak_s} s, one stream client:");
    for line in stdout.lines() {
        if line.starts_with("stream:")
            || line.starts_with("take ")
            || line.starts_with("camera:")
            || line.contains(" fps")
        {
            println!("  {line}");
        }
    }
    println!(
        "  client received {} motion lines",
        lines.load(Ordering::Relaxed)
    );
    if let (Some(warm), Some(end)) = (drops_at_warm_up, drops_at_end) {
        println!(
            "  drops after the {WARM_UP_S} s warm-up: {} (at warm-up {warm}, at the end {end})",
            end - warm
        );
    }
    let after_warm_up = rss_kib.iter().find(|(t, _)| *t >= WARM_UP_S);
    if let (Some((t0, first)), Some((t1, last))) = (after_warm_up, rss_kib.last()) {
        let peak = rss_kib.iter().map(|(_, k)| *k).max().unwrap_or(0);
        println!(
            "  resident memory: {first} KiB at {t0} s, {last} KiB at {t1} s ({:+.1} KiB/min), peak {peak} KiB",
            (*last as f64 - *first as f64) / ((t1 - t0).max(1) as f64 / 60.0)
        );
        // A leak grows steadily; allocator warm-up levels off.
        let by_minute: Vec<String> = rss_kib
            .iter()
            .filter(|(t, _)| *t % 60 == 0)
            .map(|(t, k)| format!("{}:{k}", t / 60))
            .collect();
        println!("  resident KiB by minute: {}", by_minute.join(" "));
    }
    assert!(
        output.status.success(),
        "mocapd run exit status {}",
        output.status
    );
}

fn spawn(source: &str, rec: &Path, takes: &Path, tracker: Option<&str>) -> Child {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mocapd"));
    cmd.args([
        "run",
        "--loop",
        "--stream",
        "127.0.0.1:0",
        "--api",
        "127.0.0.1:0",
        "--source",
        source,
    ])
    .arg("--init")
    .arg(rec.join("init.json"))
    .arg("--record")
    .arg(takes);
    if let Some(tracker) = tracker {
        cmd.args(["--tracker", tracker]);
    }
    cmd.env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mocapd run starts")
}

/// Reads stderr until the stream and the control API announce their
/// ports, then keeps draining it so the daemon never blocks on a full pipe.
fn announced_ports(child: &mut Child) -> (u16, u16) {
    let stderr = child.stderr.take().expect("piped");
    let mut lines = BufReader::new(stderr).lines().map_while(Result::ok);
    let port_after = |line: &str, marker: &str| -> Option<u16> {
        let rest = line.split(marker).nth(1)?;
        let port: String = rest.chars().take_while(char::is_ascii_digit).collect();
        port.parse().ok()
    };
    let (mut stream, mut api) = (None, None);
    for line in lines.by_ref() {
        if line.contains("BVH stream") {
            stream = stream.or(port_after(&line, "tcp://127.0.0.1:"));
        }
        if line.contains("control API") {
            api = api.or(port_after(&line, "http://127.0.0.1:"));
        }
        if let (Some(stream), Some(api)) = (stream, api) {
            std::thread::spawn(move || for _ in lines {});
            return (stream, api);
        }
    }
    panic!("mocapd run never announced its stream and control API");
}

/// Total pipeline drops (every cause) from `GET /status`.
fn status_drops(api_port: u16) -> Option<u64> {
    let mut stream = TcpStream::connect(("127.0.0.1", api_port)).ok()?;
    stream.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    stream
        .write_all(b"GET /status HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        .ok()?;
    let mut text = String::new();
    stream.read_to_string(&mut text).ok()?;
    let (_, body) = text.split_once("\r\n\r\n")?;
    let status: serde_json::Value = serde_json::from_str(body).ok()?;
    let drops = status.get("drops")?.as_object()?;
    Some(drops.values().filter_map(serde_json::Value::as_u64).sum())
}

/// `VmRSS` of a process, from /proc (Linux).
fn resident_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}
