//! Integration tests of the control API: `mocapd run` with a synthetic
//! recording as the camera, driven over HTTP (a raw TcpStream client).

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

use mocapd::bvh::Bvh;
use serde_json::Value;

use crate::daemon::{announced, recording_with, spawn_daemon, takes_in, wait_with_deadline};
use crate::util::{mocapd, stderr_of};

/// One HTTP answer.
#[derive(Debug)]
pub(crate) struct Answer {
    pub status: u16,
    pub json: Value,
}

/// Sends one request (`Connection: close`) and reads the whole answer.
pub(crate) fn http(port: u16, method: &str, path: &str, body: &[u8], headers: &[&str]) -> Answer {
    let mut stream = TcpStream::connect(("127.0.0.1", port)).expect("connect to the API");
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    let mut request = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for header in headers {
        request.push_str(header);
        request.push_str("\r\n");
    }
    request.push_str("\r\n");
    stream.write_all(request.as_bytes()).expect("send head");
    // The server may answer (413) before reading a big body and close.
    let _ = stream.write_all(body);
    let mut text = Vec::new();
    let _ = stream.read_to_end(&mut text);
    let text = String::from_utf8_lossy(&text);
    let status: u16 = text
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no status line in {text:?}"));
    let body = text.split_once("\r\n\r\n").map_or("", |(_, b)| b);
    let json = serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: body {body:?}"));
    Answer { status, json }
}

pub(crate) fn get(port: u16, path: &str) -> Answer {
    http(port, "GET", path, b"", &[])
}

pub(crate) fn post(port: u16, path: &str, body: &[u8]) -> Answer {
    http(port, "POST", path, body, &[])
}

/// Polls `/status` until `pred` holds; returns that status.
pub(crate) fn wait_for(
    port: u16,
    what: &str,
    limit: Duration,
    pred: impl Fn(&Value) -> bool,
) -> Value {
    let deadline = Instant::now() + limit;
    let mut last = Value::Null;
    while Instant::now() < deadline {
        let answer = get(port, "/status");
        assert_eq!(answer.status, 200, "{:?}", answer.json);
        if pred(&answer.json) {
            return answer.json;
        }
        last = answer.json;
        std::thread::sleep(Duration::from_millis(40));
    }
    panic!("/status never showed {what}; last: {last}");
}

pub(crate) fn take_of(status: &Value) -> Option<PathBuf> {
    status["take"].as_str().map(PathBuf::from)
}

pub(crate) fn state_of(status: &Value) -> &str {
    status["state"].as_str().unwrap_or("")
}

/// A closed take parses (the parser rejects a Frames count that disagrees
/// with the motion lines) and has frames.
pub(crate) fn closed_frames(take: &Path) -> usize {
    let bvh = Bvh::read_file(take).unwrap_or_else(|e| panic!("{}: {e}", take.display()));
    bvh.frame_count()
}

pub(crate) fn init_frame(rec: &Path) -> usize {
    let text = std::fs::read_to_string(rec.join("init.json")).expect("init.json");
    let json: Value = serde_json::from_str(&text).expect("init.json is JSON");
    json["frame"].as_u64().expect("frame") as usize
}

pub(crate) fn init_arg(rec: &Path) -> String {
    rec.join("init.json").to_str().expect("utf-8").to_string()
}

pub(crate) fn finish(child: &mut Child) {
    let status = wait_with_deadline(child, Duration::from_secs(60));
    assert!(status.success(), "{status:?}");
}

#[test]
fn status_shows_tracking_and_record_stop_and_start_split_the_take() {
    let dir = tempfile::tempdir().expect("tempdir");
    // 8 s in real time: long enough to stop and start a take mid-run.
    let rec = recording_with(dir.path(), 240, &[]);
    let takes = dir.path().join("takes");
    let init = init_arg(&rec);
    let mut child = spawn_daemon(&rec, &takes, &["--init", &init, "--api", "127.0.0.1:0"]);
    let ports = announced(&mut child);
    let port = ports.api;
    // A stream client, so that /status has a client and a latency to show.
    let mut client = TcpStream::connect(("127.0.0.1", ports.stream)).expect("stream");
    let reader = std::thread::spawn(move || {
        let mut sink = Vec::new();
        let _ = client.read_to_end(&mut sink);
        sink.len()
    });

    let status = wait_for(port, "tracking with a take", Duration::from_secs(20), |s| {
        state_of(s) == "tracking" && take_of(s).is_some()
    });
    assert_eq!(status["recording"], true);
    let first = take_of(&status).expect("take");
    assert!(first.starts_with(&takes), "{first:?}");
    // Counters: frames captured, a measured input rate near the file's
    // 30 fps (the window fills within 2 s), drops by cause, the stream.
    let status = wait_for(port, "a measured fps", Duration::from_secs(10), |s| {
        s["fps"].as_f64().is_some_and(|f| f > 0.0)
            && s["frames"].as_u64() > Some(60)
            && s["latency_ms"].is_object()
    });
    let fps = status["fps"].as_f64().expect("fps");
    assert!((10.0..=45.0).contains(&fps), "fps {fps}");
    for cause in ["queue_full", "stage_error", "shutdown", "downstream_closed"] {
        assert!(status["drops"][cause].is_u64(), "{status}");
    }
    // A file has no driver: nothing dropped there, no camera counts.
    assert_eq!(status["drops"]["driver"], 0, "{status}");
    assert!(status["camera"].is_null(), "{status}");
    assert_eq!(status["stream_clients"], 1, "{status}");
    let (p50, p99) = (
        status["latency_ms"]["p50"].as_f64().expect("p50"),
        status["latency_ms"]["p99"].as_f64().expect("p99"),
    );
    assert!(p50 > 0.0 && p99 >= p50, "{status}");

    let stop = post(port, "/record/stop", b"");
    assert_eq!(stop.status, 202, "{:?}", stop.json);
    wait_for(port, "the take closed", Duration::from_secs(10), |s| {
        s["take"].is_null() && s["recording"] == false
    });
    let first_frames = closed_frames(&first);
    assert!(first_frames > 0);
    // Stopped: no automatic take reopens while the session goes on.
    std::thread::sleep(Duration::from_millis(300));
    let status = get(port, "/status").json;
    assert!(status["take"].is_null(), "{status}");

    let start = post(port, "/record/start", b"");
    assert_eq!(start.status, 202, "{:?}", start.json);
    let status = wait_for(port, "a new take", Duration::from_secs(10), |s| {
        take_of(s).is_some()
    });
    let second = take_of(&status).expect("take");
    assert_ne!(first, second);
    finish(&mut child);
    assert!(
        reader.join().expect("reader") > 0,
        "the client got the stream"
    );

    let all = takes_in(&takes);
    assert_eq!(all.len(), 2, "{all:?}");
    let second_frames = closed_frames(&second);
    assert!(second_frames > 0);
    let total = 240 - init_frame(&rec);
    // The gap between the stop and the start is not recorded.
    assert!(
        first_frames + second_frames < total,
        "{first_frames} + {second_frames} vs {total}"
    );
    // The first take was closed once, on the stop: it did not grow after.
    assert_eq!(closed_frames(&first), first_frames);
}

/// `fps` and `latency_ms` of one `/status` answer are present and
/// plausible: `fps` null (no full window yet) or a finite rate ≥ 0;
/// `latency_ms` null or `{p50, p99}` with 0 < p50 ≤ p99. Returns whether
/// the latency was measured.
fn check_timing_fields(status: &Value) -> bool {
    let fields = status.as_object().expect("/status is an object");
    assert!(fields.contains_key("fps"), "no fps: {status}");
    assert!(fields.contains_key("latency_ms"), "no latency_ms: {status}");
    let fps = &status["fps"];
    assert!(
        fps.is_null() || fps.as_f64().is_some_and(|f| f.is_finite() && f >= 0.0),
        "fps {fps}"
    );
    let cpu = &status["cpu_percent"];
    assert!(
        fields.contains_key("cpu_percent")
            && (cpu.is_null() || cpu.as_f64().is_some_and(|c| c.is_finite() && c >= 0.0)),
        "cpu_percent {cpu}"
    );
    let latency = &status["latency_ms"];
    if latency.is_null() {
        return false;
    }
    let (p50, p99) = (
        latency["p50"].as_f64().expect("latency_ms.p50 is a number"),
        latency["p99"].as_f64().expect("latency_ms.p99 is a number"),
    );
    assert!(p50 > 0.0 && p50 <= p99 && p99.is_finite(), "{latency}");
    true
}

/// Every `/status` answer during a run has the README's `fps` and
/// `latency_ms: {p50, p99} or null`: null before any line reached a stream
/// client, then measured (0 < p50 ≤ p99) and never null again while the
/// client stays, with `fps` > 0 by then; `frames` never goes back.
///
/// It also prints how long the 200-odd answers took (median, p99), the
/// "`GET /status` during a run" figure of MEASUREMENTS.md; nothing asserts on those
/// times (they are the machine's, not the daemon's).
#[test]
fn status_timing_fields_are_present_and_plausible_on_every_answer() {
    let dir = tempfile::tempdir().expect("tempdir");
    // 10 s in real time: polling needs about 3 s of tracking.
    let rec = recording_with(dir.path(), 300, &[]);
    let takes = dir.path().join("takes");
    let init = init_arg(&rec);
    let mut child = spawn_daemon(&rec, &takes, &["--init", &init, "--api", "127.0.0.1:0"]);
    let ports = announced(&mut child);
    let port = ports.api;

    // Before a stream client: no line sent, so no latency.
    let first = get(port, "/status");
    assert_eq!(first.status, 200, "{:?}", first.json);
    assert!(
        !check_timing_fields(&first.json),
        "latency before any client: {}",
        first.json
    );
    let mut client = TcpStream::connect(("127.0.0.1", ports.stream)).expect("stream");
    let reader = std::thread::spawn(move || {
        let mut sink = Vec::new();
        let _ = client.read_to_end(&mut sink);
        sink.len()
    });

    let deadline = Instant::now() + Duration::from_secs(20);
    let mut times = Vec::new();
    let (mut measured_polls, mut last_frames) = (0usize, 0u64);
    let mut measured_status = Value::Null;
    while times.len() < 200 || measured_polls < 20 {
        assert!(
            Instant::now() < deadline,
            "{} answers, {measured_polls} with a latency",
            times.len()
        );
        let asked = Instant::now();
        let answer = get(port, "/status");
        times.push(asked.elapsed());
        assert_eq!(answer.status, 200, "{:?}", answer.json);
        let status = answer.json;
        let frames = status["frames"].as_u64().expect("frames");
        assert!(frames >= last_frames, "frames {frames} after {last_frames}");
        last_frames = frames;
        if check_timing_fields(&status) {
            measured_polls += 1;
            measured_status = status;
        } else {
            assert_eq!(
                measured_polls, 0,
                "latency null again after it was measured: {status}"
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // By the time lines reach the client the input rate is measured too.
    assert!(
        measured_status["fps"].as_f64().is_some_and(|f| f > 0.0),
        "{measured_status}"
    );
    assert!(
        measured_status["frames"].as_u64() > Some(0),
        "{measured_status}"
    );
    // A pipeline segmenting and tracking frames uses the CPU; this machine
    // has at most a few cores (the figure is per one core).
    assert!(
        measured_status["cpu_percent"]
            .as_f64()
            .is_some_and(|c| c > 0.0 && c < 100.0 * 64.0),
        "{measured_status}"
    );
    assert_eq!(measured_status["stream_clients"], 1, "{measured_status}");
    times.sort();
    let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    println!(
        "GET /status during a run: {} requests, median {:.2} ms, p99 {:.2} ms (last: {measured_status})",
        times.len(),
        at(0.5).as_secs_f64() * 1e3,
        at(0.99).as_secs_f64() * 1e3
    );
    finish(&mut child);
    assert!(
        reader.join().expect("reader") > 0,
        "the client got the stream"
    );
}

#[test]
fn without_init_the_daemon_waits_and_post_init_starts_tracking() {
    let dir = tempfile::tempdir().expect("tempdir");
    // 2 s of empty room: the 1 s of capture.background_s, then waiting.
    let rec = recording_with(dir.path(), 210, &["--background-s", "2.0"]);
    let takes = dir.path().join("takes");
    let mut child = spawn_daemon(&rec, &takes, &["--init", "api", "--api", "127.0.0.1:0"]);
    let port = announced(&mut child).api;

    let mut states: Vec<String> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        let status = get(port, "/status").json;
        let state = state_of(&status).to_string();
        assert!(status["take"].is_null(), "no take before an init: {status}");
        // No client and no frame solved: nothing measured yet.
        assert!(
            !check_timing_fields(&status),
            "latency before an init: {status}"
        );
        if states.last() != Some(&state) {
            states.push(state.clone());
        }
        if state == "initialising" {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(
        states,
        ["learning_background", "waiting_for_subject", "initialising"]
    );
    // The person holds the initial pose for 1 s: post the points now.
    let init = std::fs::read(rec.join("init.json")).expect("init.json");
    let answer = post(port, "/init", &init);
    assert_eq!(answer.status, 202, "{:?}", answer.json);
    let status = wait_for(port, "tracking", Duration::from_secs(10), |s| {
        state_of(s) == "tracking" && take_of(s).is_some()
    });
    assert_eq!(status["session"], 1);
    let take = take_of(&status).expect("take");
    // Relearning ends the session and closes its take at once.
    std::thread::sleep(Duration::from_millis(500));
    let answer = post(port, "/background", b"");
    assert_eq!(answer.status, 202, "{:?}", answer.json);
    let status = wait_for(port, "relearning", Duration::from_secs(10), |s| {
        state_of(s) == "learning_background" && s["take"].is_null()
    });
    assert_eq!(status["session"], 0);
    let frames = closed_frames(&take);
    // Half a second of tracking, give or take the polling.
    assert!((5..=45).contains(&frames), "{frames}");
    finish(&mut child);
    // No init since the relearn: no second take.
    assert_eq!(takes_in(&takes), std::slice::from_ref(&take));
}

/// The recording's init.json with `edit` applied to its JSON.
fn edited_init(rec: &Path, edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let text = std::fs::read_to_string(rec.join("init.json")).expect("init.json");
    let mut json: Value = serde_json::from_str(&text).expect("JSON");
    edit(&mut json);
    json.to_string().into_bytes()
}

#[test]
fn bad_requests_get_4xx_and_the_running_take_keeps_every_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    let frames = 120;
    let rec = recording_with(dir.path(), frames, &[]);
    let takes = dir.path().join("takes");
    let init = init_arg(&rec);
    let mut child = spawn_daemon(&rec, &takes, &["--init", &init, "--api", "127.0.0.1:0"]);
    let port = announced(&mut child).api;
    wait_for(port, "tracking", Duration::from_secs(20), |s| {
        take_of(s).is_some()
    });

    let missing = edited_init(&rec, |j| {
        j["points"]
            .as_object_mut()
            .expect("points")
            .remove("LeftFoot");
    });
    let outside = edited_init(&rec, |j| {
        j["points"]["RightHand"] = serde_json::json!([5000.0, 10.0])
    });
    let not_a_number = edited_init(&rec, |j| {
        j["points"]["Head"] = serde_json::json!(["NaN", 3.0])
    });
    let nan_literal = String::from_utf8(edited_init(&rec, |j| {
        j["points"]["Head"] = serde_json::json!([1.5, 3.0])
    }))
    .expect("utf-8")
    .replace("[1.5,3.0]", "[NaN,3.0]");
    let cases: Vec<(&str, Vec<u8>, u16, &str)> = vec![
        ("missing joint", missing, 422, "LeftFoot"),
        ("outside the image", outside, 422, "RightHand"),
        ("a string for a number", not_a_number, 422, "Head"),
        ("a NaN literal", nan_literal.into_bytes(), 400, "JSON"),
        ("not JSON", b"frame: 3, points: []".to_vec(), 400, "JSON"),
        ("empty", Vec::new(), 400, "JSON"),
    ];
    for (what, body, status, names) in cases {
        let answer = post(port, "/init", &body);
        assert_eq!(answer.status, status, "{what}: {:?}", answer.json);
        let message = answer.json["error"].as_str().unwrap_or_default();
        assert!(message.contains(names), "{what}: {message}");
    }
    let big = vec![b' '; 65 * 1024];
    let answer = post(port, "/init", &big);
    assert_eq!(answer.status, 413, "{:?}", answer.json);
    assert!(answer.json["error"]
        .as_str()
        .is_some_and(|m| m.contains("max_body_bytes")));
    let answer = get(port, "/nowhere");
    assert_eq!(answer.status, 404);
    assert!(answer.json["error"].is_string());
    let answer = get(port, "/init");
    assert_eq!(answer.status, 405);
    assert!(answer.json["error"]
        .as_str()
        .is_some_and(|m| m.contains("POST")));
    let answer = http(port, "DELETE", "/status", b"", &[]);
    assert_eq!(answer.status, 405);

    // Nothing of that reached the pipeline: still session 1, still tracking.
    let status = get(port, "/status").json;
    assert_eq!(status["session"], 1, "{status}");
    let take = take_of(&status).expect("still recording");
    finish(&mut child);
    assert_eq!(takes_in(&takes), std::slice::from_ref(&take));
    // Every frame from the initial frame on, none lost to the requests.
    assert_eq!(closed_frames(&take), frames as usize - init_frame(&rec));
}

#[test]
fn a_later_init_restarts_tracking_in_a_new_take() {
    let dir = tempfile::tempdir().expect("tempdir");
    let frames = 150;
    let rec = recording_with(dir.path(), frames, &[]);
    let takes = dir.path().join("takes");
    let init = init_arg(&rec);
    let mut child = spawn_daemon(&rec, &takes, &["--init", &init, "--api", "127.0.0.1:0"]);
    let port = announced(&mut child).api;
    let status = wait_for(port, "tracking", Duration::from_secs(20), |s| {
        take_of(s).is_some()
    });
    let first = take_of(&status).expect("take");
    std::thread::sleep(Duration::from_millis(500));
    let body = std::fs::read(rec.join("init.json")).expect("init.json");
    let answer = post(port, "/init", &body);
    assert_eq!(answer.status, 202, "{:?}", answer.json);
    let status = wait_for(port, "session 2", Duration::from_secs(10), |s| {
        s["session"] == 2 && take_of(s).is_some_and(|t| t != first)
    });
    assert_eq!(state_of(&status), "tracking");
    let second = take_of(&status).expect("take");
    finish(&mut child);
    assert_eq!(takes_in(&takes).len(), 2);
    let (a, b) = (closed_frames(&first), closed_frames(&second));
    assert!(a > 0 && b > 0, "{a} {b}");
    // Each frame is in one take or the other; a frame dropped on the live
    // edge right at the switch belongs to neither (nothing after it in the
    // old take to fill it from), hence the slack of 2.
    let total = frames as usize - init_frame(&rec);
    assert!(
        (total - 2..=total).contains(&(a + b)),
        "{a} + {b} vs {total}"
    );
}

#[test]
fn a_configured_token_is_required_on_every_request() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = recording_with(dir.path(), 60, &[]);
    let takes = dir.path().join("takes");
    let config = dir.path().join("api.toml");
    std::fs::write(
        &config,
        "[api]\naddr = \"127.0.0.1:0\"\ntoken = \"open-sesame\"\n",
    )
    .expect("write config");
    let init = init_arg(&rec);
    let mut child = spawn_daemon(
        &rec,
        &takes,
        &["--init", &init, "--config", config.to_str().expect("utf-8")],
    );
    let port = announced(&mut child).api;
    for headers in [
        &[][..],
        &["Authorization: Bearer open-sesam"][..],
        &["Authorization: open-sesame"][..],
    ] {
        let answer = http(port, "GET", "/status", b"", headers);
        assert_eq!(answer.status, 401, "{headers:?}");
        assert!(answer.json["error"]
            .as_str()
            .is_some_and(|m| m.contains("token")));
    }
    let answer = http(port, "POST", "/record/stop", b"", &[]);
    assert_eq!(answer.status, 401);
    let answer = http(
        port,
        "GET",
        "/status",
        b"",
        &["Authorization: Bearer open-sesame"],
    );
    assert_eq!(answer.status, 200, "{:?}", answer.json);
    assert!(answer.json["state"].is_string());
    finish(&mut child);
    // The refused stop did not stop the take: one take, every frame.
    let all = takes_in(&takes);
    assert_eq!(all.len(), 1);
    assert_eq!(closed_frames(&all[0]), 60 - init_frame(&rec));
}

#[test]
fn busy_api_port_and_open_address_without_token_are_clear_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = recording_with(dir.path(), 30, &[]);
    let init = init_arg(&rec);
    let source = format!("file:{}", rec.join("video.mp4").display());
    let takes = dir.path().join("takes");
    let busy = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = busy.local_addr().expect("addr").to_string();
    let out = mocapd(&[
        "run",
        "--source",
        &source,
        "--init",
        &init,
        "--record",
        takes.to_str().expect("utf-8"),
        "--stream",
        "127.0.0.1:0",
        "--api",
        &addr,
    ]);
    assert!(!out.status.success());
    let err = stderr_of(&out);
    assert!(err.contains(&addr) && err.contains("control API"), "{err}");
    assert!(
        !takes.exists() || takes_in(&takes).is_empty(),
        "no take for a run that never started"
    );

    let out = mocapd(&[
        "run",
        "--source",
        &source,
        "--init",
        &init,
        "--stream",
        "127.0.0.1:0",
        "--api",
        "0.0.0.0:0",
    ]);
    assert!(!out.status.success());
    let err = stderr_of(&out);
    assert!(
        err.contains("api.token") && err.contains("0.0.0.0:0"),
        "{err}"
    );

    // `--init api` without the API: nothing could start tracking.
    let out = mocapd(&["run", "--source", &source, "--init", "api", "--no-api"]);
    assert!(!out.status.success());
    assert!(
        stderr_of(&out).contains("--init api"),
        "{}",
        stderr_of(&out)
    );
}

#[test]
fn a_client_stalling_mid_body_does_not_keep_the_daemon_from_exiting() {
    let dir = tempfile::tempdir().expect("tempdir");
    let frames = 60;
    let rec = recording_with(dir.path(), frames, &[]);
    let takes = dir.path().join("takes");
    let init = init_arg(&rec);
    let mut child = spawn_daemon(&rec, &takes, &["--init", &init, "--api", "127.0.0.1:0"]);
    let port = announced(&mut child).api;
    wait_for(port, "tracking", Duration::from_secs(20), |s| {
        take_of(s).is_some()
    });
    // Announces 60 000 bytes (within the limit), sends 10, then stalls.
    let mut stalled = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    stalled
        .write_all(b"POST /init HTTP/1.1\r\nHost: x\r\nContent-Length: 60000\r\n\r\n{\"frame\": ")
        .expect("send");
    let status = wait_with_deadline(&mut child, Duration::from_secs(30));
    assert!(status.success(), "{status:?}");
    drop(stalled);
    let all = takes_in(&takes);
    assert_eq!(all.len(), 1);
    assert_eq!(closed_frames(&all[0]), frames as usize - init_frame(&rec));
}

/// An image folder: the recording's frames `0..n`, then `gap` empty-room
/// frames (copies of the frames before the person appears), then the
/// recording's frames `back` again: the subject leaves and comes back.
fn leaving_and_returning(
    rec: &Path,
    out: &Path,
    gap: usize,
    back: std::ops::Range<usize>,
) -> usize {
    let all = out.with_extension("all");
    std::fs::create_dir_all(&all).expect("mkdir");
    std::fs::create_dir_all(out).expect("mkdir");
    let status = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(rec.join("video.mp4"))
        .args(["-start_number", "0"])
        .arg(all.join("%05d.png"))
        .status()
        .expect("ffmpeg runs");
    assert!(status.success());
    let frame = |i: usize| all.join(format!("{i:05}.png"));
    let n = std::fs::read_dir(&all).expect("frames").count();
    let empty = init_frame(rec);
    let order: Vec<PathBuf> = (0..n)
        .map(frame)
        .chain((0..gap).map(|i| frame(i % empty)))
        .chain(back.map(frame))
        .collect();
    for (i, source) in order.iter().enumerate() {
        std::fs::copy(source, out.join(format!("{i:05}.png"))).expect("copy");
    }
    order.len()
}

#[test]
fn the_subject_leaving_shows_lost_closes_the_take_and_a_return_opens_another() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = recording_with(dir.path(), 90, &[]);
    let frames = dir.path().join("frames");
    // 1.5 s out of view, then back in the pose of the last second.
    let total = leaving_and_returning(&rec, &frames, 45, 60..90);
    let takes = dir.path().join("takes");
    let config = dir.path().join("lost.toml");
    std::fs::write(&config, "[record]\nclose_after_lost_s = 0.5\n").expect("config");
    let init = init_arg(&rec);
    crate::daemon::share_the_machine();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args(["run", "--source", &format!("file:{}", frames.display())])
        .args([
            "--init",
            &init,
            "--api",
            "127.0.0.1:0",
            "--stream",
            "127.0.0.1:0",
        ])
        .args(["--record", takes.to_str().expect("utf-8")])
        .args([
            "--config",
            config.to_str().expect("utf-8"),
            "--tracker",
            "seed",
        ])
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("mocapd run starts");
    let port = announced(&mut child).api;
    let first = wait_for(port, "tracking", Duration::from_secs(20), |s| {
        state_of(s) == "tracking" && take_of(s).is_some()
    });
    let first = take_of(&first).expect("take");
    // Out of view for longer than close_after_lost_s: lost, no take.
    wait_for(port, "lost without a take", Duration::from_secs(20), |s| {
        state_of(s) == "lost" && s["take"].is_null()
    });
    let back = wait_for(port, "tracking again", Duration::from_secs(20), |s| {
        state_of(s) == "tracking" && take_of(s).is_some()
    });
    let second = take_of(&back).expect("take");
    assert_ne!(first, second);
    finish(&mut child);
    assert_eq!(takes_in(&takes).len(), 2);
    let (a, b) = (closed_frames(&first), closed_frames(&second));
    assert!(a > 0 && b > 0, "{a} {b}");
    // The gap's frames past close_after_lost_s are in neither take.
    assert!(a + b < total - init_frame(&rec), "{a} + {b} of {total}");
}

/// Live on a replayed recording, with no request to the API: the daemon
/// learns the room, sees the person, initialises by itself once they hold
/// a T-pose, and tracks; the person walks out (the session ends, its take
/// closes) and comes back to hold the pose again: tracking again, in a new
/// session, with no request.
#[test]
fn auto_init_starts_tracking_by_itself_and_again_when_the_subject_returns() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = recording_with(
        dir.path(),
        420,
        &[
            "--start-pose",
            "t",
            "--background-s",
            "1.5",
            "--duration",
            "1",
            "--leave-and-return",
        ],
    );
    let synth: Value =
        serde_json::from_str(&std::fs::read_to_string(rec.join("synth.json")).expect("synth.json"))
            .expect("json");
    let takes = dir.path().join("takes");
    let mut child = spawn_daemon(&rec, &takes, &["--api", "127.0.0.1:0"]);
    let port = announced(&mut child).api;
    let mut states: Vec<String> = Vec::new();
    let mut sessions = std::collections::BTreeSet::new();
    let mut first_tracking_frames = None;
    let deadline = Instant::now() + Duration::from_secs(40);
    while Instant::now() < deadline {
        let Ok(mut stream) = TcpStream::connect(("127.0.0.1", port)) else {
            break; // the run ended
        };
        let _ = stream.write_all(b"GET /status HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
        let mut text = String::new();
        let _ = stream.read_to_string(&mut text);
        let Some((_, body)) = text.split_once("\r\n\r\n") else {
            break;
        };
        let Ok(status) = serde_json::from_str::<Value>(body) else {
            break;
        };
        let state = state_of(&status).to_string();
        if state == "tracking" {
            sessions.insert(status["session"].as_u64().unwrap_or(0));
            first_tracking_frames.get_or_insert(status["frames"].as_u64().unwrap_or(0));
            assert!(
                status["init"]["accepted"]["pose"] == "t",
                "accepted as a T-pose: {status}"
            );
        }
        if states.last() != Some(&state) {
            states.push(state);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let exit = wait_with_deadline(&mut child, Duration::from_secs(20));
    assert!(exit.success(), "{exit:?}");
    assert_eq!(
        states[..4],
        [
            "learning_background",
            "waiting_for_subject",
            "initialising",
            "tracking"
        ],
        "{states:?}"
    );
    // Tracking within 1 s of standing still: the person stands still from
    // the frame they appear (1.5 s) and must hold 0.5 s (autoinit.still.still_s).
    let appears = synth["init_frame"].as_u64().expect("init_frame");
    let frames = first_tracking_frames.expect("tracked");
    assert!(
        frames <= appears + 30 + 30,
        "tracking at frame {frames}, the person stood still from frame {appears}"
    );
    assert!(
        sessions.len() >= 2,
        "a second session after the subject came back: {sessions:?}, states {states:?}"
    );
    assert!(
        states
            .iter()
            .filter(|s| *s == "waiting_for_subject")
            .count()
            >= 2,
        "waiting again while the subject was away: {states:?}"
    );
    assert!(takes_in(&takes).len() >= 2, "a take per session");
}
