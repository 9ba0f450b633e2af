//! Integration tests of the live BVH stream server (README, File formats: Live BVH stream; issue 6
//! item 4), on loopback with port 0 only. Every socket read has a timeout
//! and every wait loop a deadline, so no test can hang.

use std::io::{BufRead, BufReader, Write as _};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mocapd::bvh::Bvh;
use mocapd::output::{StreamConfig, StreamError, StreamFormat, StreamHeader, StreamServer};
use mocapd::skeleton::{Pose, Skeleton, BVH_VALUE_COUNT};

const FRAME_TIME_S: f64 = 1.0 / 30.0;
/// Longest a test socket read waits: far above any healthy delivery, and it
/// turns a server bug into a failure instead of a hang.
const READ_TIMEOUT: Duration = Duration::from_secs(10);
/// Longest any wait-for-a-condition loop runs.
const WAIT_DEADLINE: Duration = Duration::from_secs(10);
/// Pause between frames: 1000 fps, 33× a webcam, so the readers keep up
/// easily while the tests stay short.
const FRAME_PAUSE: Duration = Duration::from_millis(1);

/// The canonical synthetic T-pose subject (170 cm).
fn skeleton() -> Skeleton {
    mocapd::skeleton::synthetic_skeleton().expect("synthetic skeleton")
}

fn header() -> (Bvh, StreamHeader) {
    let hierarchy = skeleton().to_bvh_hierarchy(FRAME_TIME_S);
    let header = StreamHeader::from_bvh(&hierarchy);
    (hierarchy, header)
}

/// Frame `index`: the rest pose with the Hips X position set to the index
/// (an integer, printed exactly), plus a fractional rotation so the value
/// formatting is exercised.
fn frame_values(skeleton: &Skeleton, index: u64) -> Vec<f32> {
    let mut values = Pose::rest(skeleton).to_bvh_values();
    values[0] = index as f32;
    values[5] = (index % 360) as f32 + 0.25;
    values
}

fn local(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

fn bind(format: StreamFormat, header: StreamHeader, cfg: &StreamConfig) -> StreamServer {
    StreamServer::bind(local(0), format, header, cfg).expect("bind on a free loopback port")
}

fn connect(addr: SocketAddr) -> TcpStream {
    let socket = TcpStream::connect(addr).expect("connect to the stream");
    socket
        .set_read_timeout(Some(READ_TIMEOUT))
        .expect("read timeout");
    socket
}

/// Waits (bounded by [`WAIT_DEADLINE`]) until `condition` holds.
fn wait_until(what: &str, mut condition: impl FnMut() -> bool) {
    let deadline = Instant::now() + WAIT_DEADLINE;
    while !condition() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// What one client read: the header text (bvh) and each frame line with
/// its arrival time.
#[derive(Debug, Default)]
struct Received {
    header: String,
    frames: Vec<(Instant, String)>,
    /// The stream ended with EOF (not a read timeout or error).
    eof: bool,
}

impl Received {
    fn first_values(&self) -> Vec<u64> {
        self.frames
            .iter()
            .map(|(_, line)| {
                let first = line.split_whitespace().next().expect("a value");
                first.parse::<f32>().expect("a number") as u64
            })
            .collect()
    }
}

/// Reads a `bvh` stream to EOF: header lines up to `Frame Time:`, then
/// motion lines.
fn read_bvh(socket: TcpStream) -> Received {
    let mut reader = BufReader::new(socket);
    let mut received = Received::default();
    let mut in_header = true;
    loop {
        let mut line = String::new();
        match reader.read_line(&mut line) {
            Ok(0) => {
                received.eof = true;
                return received;
            }
            Ok(_) if in_header => {
                in_header = !line.starts_with("Frame Time:");
                received.header.push_str(&line);
            }
            Ok(_) => received.frames.push((Instant::now(), line)),
            Err(_) => return received,
        }
    }
}

fn spawn_bvh_reader(addr: SocketAddr) -> JoinHandle<Received> {
    let socket = connect(addr);
    std::thread::spawn(move || read_bvh(socket))
}

#[test]
fn three_clients_get_the_header_and_every_frame_in_order() {
    let (hierarchy, header) = header();
    let skeleton = skeleton();
    let mut server = bind(StreamFormat::Bvh, header, &StreamConfig::default());
    let readers: Vec<_> = (0..3)
        .map(|_| spawn_bvh_reader(server.local_addr()))
        .collect();
    wait_until("three clients", || server.stats().clients == 3);
    const FRAMES: u64 = 300;
    let sent: Vec<Vec<f32>> = (0..FRAMES).map(|i| frame_values(&skeleton, i)).collect();
    // Frames stamped as captured CAPTURE_AGE ago: the latency the server
    // reports must run from that stamp, not from `send_frame`.
    const CAPTURE_AGE: Duration = Duration::from_millis(20);
    for values in &sent {
        let captured = Instant::now()
            .checked_sub(CAPTURE_AGE)
            .expect("a past instant");
        server.send_frame_captured_at(values, captured);
        std::thread::sleep(FRAME_PAUSE);
    }
    let stats = server.close();
    eprintln!("three clients: {stats:?}");
    assert!(stats.write_latency_p50 >= CAPTURE_AGE, "{stats:?}");
    assert!(stats.write_latency_p99 >= stats.write_latency_p50);
    assert_eq!(stats.connected_total, 3);
    assert_eq!(stats.lines_dropped, 0, "{stats:?}");
    assert_eq!(stats.lines_sent, 3 * FRAMES, "{stats:?}");
    for reader in readers {
        let got = reader.join().expect("reader thread");
        assert!(got.eof, "the client sees the connection close");
        let expected_header = format!(
            "{}MOTION\nFrames: 0\nFrame Time: {FRAME_TIME_S}\n",
            hierarchy.hierarchy_text()
        );
        assert_eq!(got.header, expected_header);
        assert_eq!(got.first_values(), (0..FRAMES).collect::<Vec<_>>());
        // Header plus lines is a BVH document once Frames is filled in.
        let body: String = got.frames.iter().map(|(_, l)| l.as_str()).collect();
        let text = format!(
            "{}{body}",
            got.header
                .replace("Frames: 0", &format!("Frames: {FRAMES}"))
        );
        let parsed = Bvh::parse(&text, "stream").expect("the stream is BVH");
        assert_eq!(parsed.joints, hierarchy.joints);
        for (got, want) in parsed.motion.iter().zip(&sent) {
            assert_eq!(got.len(), BVH_VALUE_COUNT);
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() < 1e-4, "{g} vs {w}");
            }
        }
    }
}

#[test]
fn a_client_that_never_reads_delays_nobody_and_is_dropped() {
    let (_, header) = header();
    let skeleton = skeleton();
    let cfg = StreamConfig {
        client_buffer_lines: 64,
        disconnect_after_overflows: 30,
        write_timeout_ms: 500,
        ..StreamConfig::default()
    };
    let write_timeout = Duration::from_millis(cfg.write_timeout_ms);
    let mut server = bind(StreamFormat::Bvh, header, &cfg);
    // Connected, never read from, kept open until the end.
    let stuck = connect(server.local_addr());
    let readers: Vec<_> = (0..2)
        .map(|_| spawn_bvh_reader(server.local_addr()))
        .collect();
    wait_until("three clients", || server.stats().clients == 3);
    // Send until the stuck client is disconnected (its kernel buffers fill
    // first, then its ring overflows), then a little more.
    const MAX_FRAMES: u64 = 60_000;
    const FRAMES_AFTER_DROP: u64 = 200;
    let mut sent_at = Vec::new();
    let mut slowest_send = Duration::ZERO;
    let mut last = None;
    for index in 0..MAX_FRAMES {
        let values = frame_values(&skeleton, index);
        let before = Instant::now();
        server.send_frame(&values);
        slowest_send = slowest_send.max(before.elapsed());
        sent_at.push(before);
        std::thread::sleep(FRAME_PAUSE);
        match last {
            None if server.stats().disconnected_slow > 0 => last = Some(index + FRAMES_AFTER_DROP),
            Some(end) if index >= end => break,
            _ => {}
        }
    }
    let frames = sent_at.len() as u64;
    let stats = server.close();
    drop(stuck);
    eprintln!("stuck client: {frames} frames sent, {stats:?}, slowest send_frame {slowest_send:?}");
    assert!(
        last.is_some(),
        "the stuck client was never dropped: {stats:?}"
    );
    assert_eq!(stats.disconnected_slow, 1, "{stats:?}");
    assert!(stats.lines_dropped > 0, "{stats:?}");
    // Blocking on the stuck client would cost a whole write timeout.
    assert!(
        slowest_send < write_timeout / 2,
        "send_frame took {slowest_send:?}"
    );
    for reader in readers {
        let got = reader.join().expect("reader thread");
        assert!(got.eof);
        assert_eq!(got.first_values(), (0..frames).collect::<Vec<_>>());
        let mut latencies: Vec<Duration> = got
            .frames
            .iter()
            .zip(&sent_at)
            .map(|((arrived, _), sent)| arrived.saturating_duration_since(*sent))
            .collect();
        latencies.sort();
        let p99 = latencies[latencies.len() * 99 / 100];
        let max = latencies[latencies.len() - 1];
        eprintln!("reader latency p99 {p99:?} max {max:?}");
        assert!(
            max < write_timeout / 2,
            "a reader waited {max:?} for a frame"
        );
    }
}

#[test]
fn a_hundred_vanishing_clients_leave_the_server_healthy() {
    let (_, header) = header();
    let skeleton = skeleton();
    let mut server = bind(StreamFormat::Bvh, header, &StreamConfig::default());
    let addr = server.local_addr();
    let churn_done = Arc::new(AtomicBool::new(false));
    let churn = {
        let done = Arc::clone(&churn_done);
        std::thread::spawn(move || {
            for i in 0..100 {
                let mut socket = connect(addr);
                if i % 3 == 1 {
                    // Read a little (part of the header), then vanish with
                    // data still unread: the server sees a reset.
                    let mut buf = [0u8; 64];
                    let _ = std::io::Read::read(&mut socket, &mut buf);
                } else if i % 3 == 2 {
                    let _ = socket.write_all(b"garbage the server must ignore\n");
                }
                drop(socket);
            }
            done.store(true, Ordering::Release);
        })
    };
    let mut index = 0;
    let deadline = Instant::now() + WAIT_DEADLINE;
    while !churn_done.load(Ordering::Acquire) || server.stats().connected_total < 100 {
        assert!(Instant::now() < deadline, "churn did not finish");
        server.send_frame(&frame_values(&skeleton, index));
        index += 1;
        std::thread::sleep(FRAME_PAUSE);
    }
    churn.join().expect("churn thread");
    let late = spawn_bvh_reader(addr);
    while server.stats().connected_total < 101 {
        assert!(
            Instant::now() < deadline,
            "the late reader was not accepted"
        );
        server.send_frame(&frame_values(&skeleton, index));
        index += 1;
        std::thread::sleep(FRAME_PAUSE);
    }
    let first_after_accept = index;
    const LATER_FRAMES: u64 = 200;
    for _ in 0..LATER_FRAMES {
        server.send_frame(&frame_values(&skeleton, index));
        index += 1;
        std::thread::sleep(FRAME_PAUSE);
    }
    let stats = server.stats();
    assert_eq!(stats.clients, 1, "vanished clients are reaped: {stats:?}");
    let stats = server.close();
    assert_eq!(stats.connected_total, 101);
    assert_eq!(stats.disconnected_slow, 0, "{stats:?}");
    let got = late.join().expect("late reader");
    assert!(got.eof);
    assert!(got.header.starts_with("HIERARCHY\n") && got.header.contains("\nMOTION\nFrames: 0\n"));
    let seen = got.first_values();
    let start = *seen.first().expect("the late reader got frames");
    assert!(
        start <= first_after_accept,
        "frames after its accept were lost"
    );
    assert_eq!(seen, (start..index).collect::<Vec<_>>());
}

/// One frame of Axis Neuron's string BVH broadcast, decoded by this test's
/// own parser ([`parse_neuron_frame`]), not by Axis Neuron, MotionBuilder or
/// any other real receiver: none is run here. The parser is written from
/// the published format, `<avatar index> <avatar name> v1 … vN ||` then
/// CRLF, and shares no code with the server (`mocapd` has only the encoder,
/// `output::stream::format`), so it checks the bytes on the wire against
/// the format as documented, not the encoder against itself. That a real
/// client accepts them is not tested.
#[derive(Debug, PartialEq)]
struct NeuronFrame {
    avatar_index: u32,
    avatar_name: String,
    values: Vec<f32>,
}

fn parse_neuron_frame(line: &str) -> Result<NeuronFrame, String> {
    let body = line
        .strip_suffix("\r\n")
        .ok_or_else(|| format!("{line:?} is not CRLF terminated"))?;
    let mut tokens = body.split(' ');
    let avatar_index = tokens
        .next()
        .ok_or("empty frame")?
        .parse::<u32>()
        .map_err(|e| format!("avatar index: {e}"))?;
    let avatar_name = tokens.next().ok_or("no avatar name")?.to_owned();
    let mut values = Vec::new();
    let mut terminated = false;
    for token in tokens {
        if terminated {
            return Err(format!("{token:?} after ||"));
        }
        if token == "||" {
            terminated = true;
        } else {
            values.push(
                token
                    .parse::<f32>()
                    .map_err(|e| format!("{token:?}: {e}"))?,
            );
        }
    }
    if !terminated {
        return Err("no || terminator".to_owned());
    }
    Ok(NeuronFrame {
        avatar_index,
        avatar_name,
        values,
    })
}

#[test]
fn neuron_frames_decode_with_the_tests_own_parser_of_the_published_format() {
    let (_, header) = header();
    let skeleton = skeleton();
    let mut server = bind(
        StreamFormat::Neuron,
        header.with_avatar_name("Avatar00"),
        &StreamConfig::default(),
    );
    let socket = connect(server.local_addr());
    wait_until("the client", || server.stats().clients == 1);
    const FRAMES: u64 = 50;
    let sent: Vec<Vec<f32>> = (0..FRAMES).map(|i| frame_values(&skeleton, i)).collect();
    for values in &sent {
        server.send_frame(values);
    }
    server.close();
    let mut reader = BufReader::new(socket);
    let mut frames = Vec::new();
    loop {
        let mut line = String::new();
        match reader.read_line(&mut line) {
            Ok(0) => break,
            Ok(_) => frames.push(parse_neuron_frame(&line).expect("a neuron frame")),
            Err(e) => panic!("read failed before EOF: {e}"),
        }
    }
    assert_eq!(frames.len(), sent.len(), "no header, one line per frame");
    for (frame, want) in frames.iter().zip(&sent) {
        assert_eq!(frame.avatar_index, 0);
        assert_eq!(frame.avatar_name, "Avatar00");
        assert_eq!(frame.values.len(), BVH_VALUE_COUNT);
        for (g, w) in frame.values.iter().zip(want) {
            assert!((g - w).abs() < 1e-4, "{g} vs {w}");
        }
    }
}

#[test]
fn the_tests_neuron_parser_rejects_malformed_frames() {
    assert!(parse_neuron_frame("0 a 1 2 ||\r\n").is_ok());
    assert!(parse_neuron_frame("0 a 1 2\r\n").is_err());
    assert!(parse_neuron_frame("0 a 1 2 ||\n").is_err());
    assert!(parse_neuron_frame("x a 1 ||\r\n").is_err());
    assert!(parse_neuron_frame("0 a 1 || 2\r\n").is_err());
}

#[test]
fn a_busy_port_is_a_clear_error_naming_the_address() {
    let (_, header) = header();
    let taken = TcpListener::bind(local(0)).expect("bind a port");
    let addr = taken.local_addr().expect("its address");
    let error = StreamServer::bind(addr, StreamFormat::Bvh, header, &StreamConfig::default())
        .expect_err("the port is taken");
    assert!(matches!(error, StreamError::Bind { .. }), "{error:?}");
    let message = error.to_string();
    assert!(message.contains(&addr.to_string()), "{message}");
    assert!(message.contains("cannot listen"), "{message}");
}

#[test]
fn bad_settings_and_headers_are_refused_by_field() {
    let (_, header) = header();
    let cfg = StreamConfig {
        client_buffer_lines: 0,
        ..StreamConfig::default()
    };
    let error = StreamServer::bind(local(0), StreamFormat::Bvh, header.clone(), &cfg)
        .expect_err("zero-line buffer");
    assert!(error.to_string().contains("client_buffer_lines"), "{error}");
    let error = StreamServer::bind(
        local(0),
        StreamFormat::Neuron,
        header.with_avatar_name("two words"),
        &StreamConfig::default(),
    )
    .expect_err("whitespace in the avatar name");
    assert!(error.to_string().contains("avatar_name"), "{error}");
    let parsed: Result<StreamConfig, _> = toml::from_str("client_buffer_line = 3");
    assert!(parsed.is_err(), "unknown keys are refused");
}

#[test]
fn a_lagging_client_loses_its_oldest_lines_and_gets_the_newest() {
    let (_, header) = header();
    let skeleton = skeleton();
    let cfg = StreamConfig {
        client_buffer_lines: 64,
        // Trim only: never disconnect for overflows, and a write timeout
        // far beyond this test's pause in reading.
        disconnect_after_overflows: 0,
        write_timeout_ms: 30_000,
        ..StreamConfig::default()
    };
    let mut server = bind(StreamFormat::Bvh, header, &cfg);
    let lagging = connect(server.local_addr());
    wait_until("the client", || server.stats().clients == 1);
    const MAX_FRAMES: u64 = 20_000;
    const FRAMES_AFTER_OVERFLOW: u64 = 100;
    let mut index = 0;
    let mut overflow_at = None;
    while index < MAX_FRAMES {
        server.send_frame(&frame_values(&skeleton, index));
        index += 1;
        std::thread::sleep(FRAME_PAUSE);
        let dropped = server.stats().lines_dropped;
        match overflow_at {
            None if dropped > 0 => overflow_at = Some(index),
            Some(at) if index >= at + FRAMES_AFTER_OVERFLOW => break,
            _ => {}
        }
    }
    assert!(overflow_at.is_some(), "the buffer never overflowed");
    // Now the client catches up; later frames reach it without loss.
    let reader = std::thread::spawn(move || read_bvh(lagging));
    const FRAMES_WHILE_READING: u64 = 100;
    for _ in 0..FRAMES_WHILE_READING {
        server.send_frame(&frame_values(&skeleton, index));
        index += 1;
        std::thread::sleep(FRAME_PAUSE);
    }
    wait_until("the client to drain", || {
        server.client_stats().first().map(|c| c.lines_sent)
            == Some(index - server.stats().lines_dropped)
    });
    let client = server.client_stats()[0];
    let stats = server.close();
    assert_eq!(stats.disconnected_slow, 0, "{stats:?}");
    assert_eq!(client.lines_dropped, stats.lines_dropped);
    let got = reader.join().expect("reader").first_values();
    eprintln!(
        "lagging client: {index} frames, received {}, dropped {}",
        got.len(),
        client.lines_dropped
    );
    assert_eq!(got.len() as u64 + client.lines_dropped, index);
    assert!(got.windows(2).all(|w| w[0] < w[1]), "in order");
    // The newest frames all arrived; the loss is one run of old lines.
    assert_eq!(got.last().copied(), Some(index - 1));
    let gaps: Vec<_> = got.windows(2).filter(|w| w[1] != w[0] + 1).collect();
    assert_eq!(gaps.len(), 1, "one contiguous run dropped: {gaps:?}");
    assert_eq!(gaps[0][1] - gaps[0][0] - 1, client.lines_dropped);
}
