//! The studio page's server side (issue 17): the live WebSocket, a page
//! that stops reading, corrections, the takes list and download, a client
//! stalling mid-body, the token in the URL.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::Value;
use tungstenite::Message;

use crate::api::{
    closed_frames, finish, get, http, init_arg, init_frame, post, take_of, wait_for, Answer,
};
use crate::daemon::{announced, recording_with, spawn_daemon, takes_in};

type Socket = tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>;

fn connect_live(port: u16, query: &str) -> Socket {
    let (socket, _) = tungstenite::connect(format!("ws://127.0.0.1:{port}/live{query}"))
        .expect("WebSocket /live connects");
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = socket.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(10)))
            .expect("timeout");
    }
    socket
}

/// A live frame: its JSON header and JPEG bytes.
fn split_frame(bytes: &[u8]) -> (Value, Vec<u8>) {
    let len = u32::from_le_bytes(bytes[..4].try_into().expect("length")) as usize;
    let header = serde_json::from_slice(&bytes[4..4 + len]).expect("frame header is JSON");
    (header, bytes[4 + len..].to_vec())
}

/// Reads until a frame whose header satisfies `pred`, acknowledging each
/// frame as the page does once it has drawn it.
fn next_frame(socket: &mut Socket, pred: impl Fn(&Value) -> bool) -> (Value, Vec<u8>) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        if let Message::Binary(bytes) = socket.read().expect("read /live") {
            let (header, jpeg) = split_frame(&bytes);
            let ack = serde_json::json!({"type": "ack", "frame": header["frame"]});
            socket
                .send(Message::Text(ack.to_string().into()))
                .expect("ack");
            if pred(&header) {
                return (header, jpeg);
            }
        }
    }
    panic!("no such live frame within 30 s");
}

/// The status line and headers of a GET without a token.
fn raw_get(port: u16, path: &str) -> String {
    let mut stream = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    write!(
        stream,
        "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    )
    .expect("send");
    let mut text = Vec::new();
    let _ = std::io::Read::read_to_end(&mut stream, &mut text);
    let text = String::from_utf8_lossy(&text);
    text.split("\r\n\r\n")
        .next()
        .unwrap_or_default()
        .to_string()
}

#[test]
fn the_live_socket_sends_frames_with_points_and_a_page_that_stops_reading_costs_nothing() {
    let dir = tempfile::tempdir().expect("tempdir");
    // 15 s at 30 fps: long enough for a 10 s stall while tracking.
    let frames = 500;
    let rec = recording_with(
        dir.path(),
        frames,
        &["--hold-s", "10", "--background-s", "2"],
    );
    let takes = dir.path().join("takes");
    let init = init_arg(&rec);
    let mut child = spawn_daemon(&rec, &takes, &["--init", &init, "--api", "127.0.0.1:0"]);
    let ports = announced(&mut child);
    // A BVH stream client that reads every line (connected during the 2 s
    // of empty room, before the take's first frame).
    let stream = TcpStream::connect(("127.0.0.1", ports.stream)).expect("stream connects");
    let reader = std::thread::spawn(move || {
        BufReader::new(stream)
            .lines()
            .map_while(Result::ok)
            .filter(|l| l.starts_with(|c: char| c == '-' || c.is_ascii_digit()))
            .count()
    });

    let mut socket = connect_live(ports.api, "");
    let hello: Value = match socket.read().expect("hello") {
        Message::Text(text) => serde_json::from_str(text.as_str()).expect("hello JSON"),
        other => panic!("expected the hello text, got {other:?}"),
    };
    assert_eq!(hello["type"], "hello");
    assert_eq!(hello["joints"].as_array().map(Vec::len), Some(17));
    let skeleton = hello["skeleton"].as_array().expect("skeleton");
    assert!(
        skeleton.len() > 17,
        "joints and end sites: {}",
        skeleton.len()
    );
    assert_eq!(skeleton[0]["name"], "Hips");
    assert_eq!(skeleton[0]["offset_cm"], serde_json::json!([0.0, 0.0, 0.0]));

    let (header, jpeg) = next_frame(&mut socket, |h| h["state"] == "tracking");
    let points = header["points"].as_array().expect("points while tracking");
    assert_eq!(points.len(), 17);
    assert!(points
        .iter()
        .all(|p| p["x"].is_f64() && p["confidence"].is_number()));
    assert_eq!(header["motion"].as_array().map(Vec::len), Some(54));
    assert!(header["outline"].as_array().is_some_and(|o| o.len() > 20));
    assert!(
        header["capture_unix_ms"].as_f64() <= header["sent_unix_ms"].as_f64(),
        "{header}"
    );
    assert_eq!(&jpeg[..2], &[0xFF, 0xD8], "a JPEG");
    let decoded = opencv::imgcodecs::imdecode(
        &opencv::core::Vector::from_slice(&jpeg),
        opencv::imgcodecs::IMREAD_COLOR,
    )
    .expect("the JPEG decodes");
    let scale = header["jpeg_scale"].as_f64().expect("scale");
    use opencv::prelude::MatTraitConst;
    assert_eq!(f64::from(decoded.cols()), (320.0 * scale).round());

    // The page stops reading for 10 s; the daemon goes on.
    std::thread::sleep(Duration::from_secs(10));
    let status = get(ports.api, "/status").json;
    assert_eq!(status["drops"]["stream_lines"], 0, "{status}");
    assert!(
        status["live"]["frames_dropped"].as_u64() > Some(0),
        "a page that does not read loses frames: {status}"
    );
    assert_eq!(status["live"]["clients"], 1, "{status}");
    // It reads again: still connected, and frames keep coming.
    let (later, _) = next_frame(&mut socket, |_| true);
    assert!(later["frame"].as_u64() > header["frame"].as_u64());
    drop(socket);
    finish(&mut child);
    let all = takes_in(&takes);
    assert_eq!(all.len(), 1);
    let take_frames = closed_frames(&all[0]);
    assert_eq!(
        take_frames,
        frames as usize - init_frame(&rec),
        "every frame in the take"
    );
    let lines = reader.join().expect("reader");
    assert_eq!(lines, take_frames, "every frame on the BVH stream");
}

#[test]
fn a_correction_applies_to_the_next_frame_and_takes_list_and_download() {
    let dir = tempfile::tempdir().expect("tempdir");
    let frames = 180;
    let rec = recording_with(dir.path(), frames, &[]);
    let takes = dir.path().join("takes");
    let track = dir.path().join("track.jsonl");
    let init = init_arg(&rec);
    let mut child = spawn_daemon(
        &rec,
        &takes,
        &[
            "--init",
            &init,
            "--api",
            "127.0.0.1:0",
            "--track-out",
            track.to_str().expect("utf-8"),
        ],
    );
    let port = announced(&mut child).api;
    wait_for(port, "tracking", Duration::from_secs(20), |s| {
        s["state"] == "tracking" && take_of(s).is_some()
    });
    let suggest = get(port, "/init/suggest").json;
    assert_eq!(suggest["origin"], "tracked", "{suggest}");
    let hand = &suggest["points"]["RightHand"];
    let moved = [
        hand[0].as_f64().expect("x") + 8.0,
        hand[1].as_f64().expect("y") - 6.0,
    ];
    let body = serde_json::json!({"joint": "RightHand", "point": moved}).to_string();
    let answer = post(port, "/correct", body.as_bytes());
    assert_eq!(answer.status, 202, "{:?}", answer.json);
    // Refusals name what is wrong.
    let bad = [
        (r#"{"joint": "Tail", "point": [1, 2]}"#, 422, "Tail"),
        (r#"{"joint": "Head", "point": [9000, 2]}"#, 422, "outside"),
        (r#"{"joint": "Head"}"#, 422, "point"),
        ("nonsense", 400, "POST /correct"),
    ];
    for (body, status, names) in bad {
        let Answer { status: got, json } = post(port, "/correct", body.as_bytes());
        assert_eq!(got, status, "{body}: {json}");
        assert!(
            json["error"].as_str().is_some_and(|m| m.contains(names)),
            "{json}"
        );
    }
    let list = get(port, "/takes").json;
    let listed = list["takes"].as_array().expect("takes");
    assert_eq!(listed.len(), 1, "{list}");
    assert_eq!(listed[0]["recording"], true);
    // The take being written is not served: its `Frames:` still reads 0.
    let open_name = listed[0]["name"].as_str().expect("name");
    let open = get(port, &format!("/takes/{open_name}"));
    assert_eq!(open.status, 409, "{}", open.json);
    assert!(
        open.json["error"]
            .as_str()
            .is_some_and(|m| m.contains("still being recorded")),
        "{}",
        open.json
    );
    let missing = get(port, "/takes/..%2Fsecret.bvh");
    assert_eq!(missing.status, 404);
    post(port, "/record/stop", b"");
    let closed = wait_for(port, "the take closed", Duration::from_secs(10), |s| {
        s["recording"] == false
    });
    assert_eq!(closed["take"], Value::Null);
    let list = get(port, "/takes").json;
    let take = &list["takes"][0];
    let name = take["name"].as_str().expect("name").to_string();
    let frames_listed = take["frames"].as_u64().expect("a closed take's frames");
    // The download is the file itself.
    let mut download = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    write!(
        download,
        "GET /takes/{name} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    )
    .expect("send");
    let mut text = String::new();
    std::io::Read::read_to_string(&mut download, &mut text).expect("read");
    let (head, body) = text.split_once("\r\n\r\n").expect("head and body");
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(head.to_lowercase().contains("attachment"), "{head}");
    let bvh = mocapd::bvh::Bvh::parse(body, "download").expect("the download parses");
    assert_eq!(bvh.frame_count() as u64, frames_listed);
    finish(&mut child);
    assert_eq!(
        std::fs::read_to_string(takes.join(&name)).expect("take"),
        body,
        "the download is the take's file"
    );

    // The track: some frame holds the dropped point exactly, and the
    // next one goes on from there.
    let lines: Vec<Value> = std::fs::read_to_string(&track)
        .expect("track")
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    let at = |l: &Value| {
        let p = &l["points"]["RightHand"];
        (
            p[0].as_f64().unwrap_or(f64::NAN),
            p[1].as_f64().unwrap_or(f64::NAN),
        )
    };
    let hit = lines
        .iter()
        .position(|l| {
            let (x, y) = at(l);
            (x - moved[0]).abs() < 0.05 && (y - moved[1]).abs() < 0.05
        })
        .expect("a frame holds the corrected point");
    assert!(lines[hit]["frame"].as_u64() > suggest["frame"].as_u64());
    let (x, y) = at(&lines[hit + 1]);
    let step = ((x - moved[0]).powi(2) + (y - moved[1]).powi(2)).sqrt();
    // The subject is about 200 px tall here: a hand moves a few px a frame.
    assert!(
        step < 20.0,
        "the next frame jumped {step:.1} px from the correction"
    );
}

#[test]
fn a_client_stalling_mid_body_holds_nobody_else_and_gets_408() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = recording_with(dir.path(), 400, &["--hold-s", "6"]);
    let takes = dir.path().join("takes");
    let config = dir.path().join("api.toml");
    std::fs::write(&config, "[api]\ntoken = \"open-sesame\"\n").expect("config");
    let init = init_arg(&rec);
    let mut child = spawn_daemon(
        &rec,
        &takes,
        &[
            "--init",
            &init,
            "--api",
            "127.0.0.1:0",
            "--config",
            config.to_str().expect("utf-8"),
        ],
    );
    let port = announced(&mut child).api;
    let auth = ["Authorization: Bearer open-sesame"];
    // Half a body, then nothing.
    let mut stalled = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    stalled
        .write_all(
            b"POST /init HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer open-sesame\r\n\
              Content-Length: 60000\r\n\r\n{\"frame\": ",
        )
        .expect("send");
    std::thread::sleep(Duration::from_millis(200));
    let mut slowest = Duration::ZERO;
    for _ in 0..10 {
        let started = Instant::now();
        let answer = http(port, "GET", "/status", b"", &auth);
        slowest = slowest.max(started.elapsed());
        assert_eq!(answer.status, 200);
    }
    eprintln!("slowest /status beside a stalled body: {slowest:?}");
    // Not a timing assertion (shared machines): the old server never
    // answered at all while a body stalled.
    assert!(slowest < Duration::from_secs(3), "{slowest:?}");
    // The token also works as ?token= (the page's URL and WebSocket).
    assert_eq!(get(port, "/status?token=open-sesame").status, 200);
    assert_eq!(get(port, "/status?token=wrong").status, 401);
    // The page and its files need no token (a browser sends none with
    // them); the data does.
    let page = raw_get(port, "/");
    assert!(
        page.starts_with("HTTP/1.1 200") || page.starts_with("HTTP/1.1 503"),
        "{page}"
    );
    assert_eq!(get(port, "/takes").status, 401);
    let mut socket = connect_live(port, "?token=open-sesame");
    assert!(matches!(socket.read().expect("hello"), Message::Text(_)));
    assert!(tungstenite::connect(format!("ws://127.0.0.1:{port}/live")).is_err());
    // The stalled request is answered 408 after the body timeout.
    stalled
        .set_read_timeout(Some(Duration::from_secs(20)))
        .expect("timeout");
    let mut answer = String::new();
    let _ = std::io::Read::read_to_string(&mut stalled, &mut answer);
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer:?}");
    drop(socket);
    finish(&mut child);
}
