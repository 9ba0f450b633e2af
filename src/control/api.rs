//! The control API (issue 6, item 7): HTTP/JSON with `tiny_http`, served by
//! one thread (created by the wiring) that never blocks the pipeline.
//!
//! | request | answer |
//! | --- | --- |
//! | `GET /status` | 200, the daemon's state and counters |
//! | `POST /background` | 202, the background is learnt again |
//! | `POST /init` (init.json) | 202; 400 not JSON, 422 bad points, 409 no frame yet |
//! | `POST /record/start` | 202; 409 when not tracking |
//! | `POST /record/stop` | 202 |
//!
//! Every error is `{"error": "..."}`: 401 without the configured bearer
//! token, 404 unknown path, 405 wrong method, 413 body over
//! `api.max_body_bytes`, 503 when the pipeline's command queue is full.

use std::collections::VecDeque;
use std::io::Read;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::{
    CameraReader, CommandSender, InitOrigin, InitStatus, RecordCommand, SegmentCommand, SendError,
    StatusBoard, Subject,
};
use crate::image::WorkScale;
use crate::pipeline::{DropCounts, NodeKind, StatsReader};
use crate::skeleton::{InitPoints, Skeleton};

/// The `[api]` section of the configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ApiConfig {
    /// Serve the control API while `mocapd run` runs (`--no-api` turns it
    /// off).
    pub enabled: bool,
    /// Address to listen on, `host:port`. Loopback by default; any other
    /// address needs `token`.
    pub addr: SocketAddr,
    /// Bearer token every request must carry (`Authorization: Bearer
    /// TOKEN`); empty = no token (loopback only).
    pub token: String,
    /// Largest request body accepted, bytes; larger gets 413.
    pub max_body_bytes: usize,
}

/// An init.json is about 1 KiB; 64 KiB leaves room for pretty-printing and
/// comments-as-fields while keeping a hostile body from costing memory.
pub const DEFAULT_MAX_BODY_BYTES: usize = 64 * 1024;
/// A body limit smaller than this could not carry an init.json (17 joints
/// with two numbers each).
const MIN_MAX_BODY_BYTES: usize = 1024;
/// Past this a "control" request is a file upload.
const MAX_MAX_BODY_BYTES: usize = 16 * 1024 * 1024;

impl Default for ApiConfig {
    fn default() -> Self {
        ApiConfig {
            enabled: true,
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            token: String::new(),
            max_body_bytes: DEFAULT_MAX_BODY_BYTES,
        }
    }
}

impl ApiConfig {
    /// Problems with the section, each naming its key.
    pub fn problems(&self) -> Vec<String> {
        let mut problems = Vec::new();
        if !is_loopback(self.addr.ip()) && self.token.is_empty() {
            problems.push(format!(
                "api.addr = {}: not a loopback address, so api.token must be set (every \
                 request then needs \"Authorization: Bearer TOKEN\")",
                self.addr
            ));
        }
        if self.token.chars().any(char::is_whitespace) {
            problems.push("api.token: must not contain whitespace".to_string());
        }
        let n = self.max_body_bytes;
        if !(MIN_MAX_BODY_BYTES..=MAX_MAX_BODY_BYTES).contains(&n) {
            problems.push(format!(
                "api.max_body_bytes = {n}: must be between {MIN_MAX_BODY_BYTES} and \
                 {MAX_MAX_BODY_BYTES}"
            ));
        }
        problems
    }
}

fn is_loopback(ip: IpAddr) -> bool {
    match ip {
        IpAddr::V4(v4) => v4.is_loopback(),
        IpAddr::V6(v6) => {
            v6.is_loopback() || v6.to_ipv4_mapped().is_some_and(|v4| v4.is_loopback())
        }
    }
}

/// Errors starting the control API.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    #[error(
        "control API: cannot listen on {addr} (api.addr / --api): {message}; another program \
         (or mocapd) may be using it: pick another address or pass --no-api"
    )]
    Bind { addr: SocketAddr, message: String },
}

/// How often the API thread wakes to look at the stop flag and to sample
/// the input rate when no request comes.
const API_POLL: Duration = Duration::from_millis(100);

/// The input rate is measured over this much recent time: long enough to
/// smooth a webcam's jitter, short enough to show a stall within seconds.
const FPS_WINDOW: Duration = Duration::from_secs(2);

/// Below this span of samples the rate is not reported (too few frames).
const FPS_MIN_SPAN: Duration = Duration::from_millis(250);

/// What the API thread reads and sends.
#[derive(Debug, Clone)]
pub struct ApiContext {
    pub board: Arc<StatusBoard>,
    pub commands: CommandSender,
    pub stats: StatsReader,
    /// Stature the skeleton of a posted init is measured with.
    pub subject_height_cm: f32,
    /// A camera source's own counts (driver drops, timeouts, reconnects);
    /// `None` for a replayed file.
    pub camera: Option<CameraReader>,
    /// The input's pixels (those of a posted init) and the working image's
    /// (those the stages take).
    pub scale: WorkScale,
}

/// A bound control API server.
pub struct ApiServer {
    http: tiny_http::Server,
    addr: SocketAddr,
    token: Option<String>,
    max_body_bytes: usize,
}

impl std::fmt::Debug for ApiServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ApiServer")
            .field("addr", &self.addr)
            .field("token", &self.token.as_ref().map(|_| "(set)"))
            .field("max_body_bytes", &self.max_body_bytes)
            .finish()
    }
}

/// One answer: status code and JSON body.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub status: u16,
    pub body: Value,
}

impl Reply {
    fn ok(status: u16, body: Value) -> Reply {
        Reply { status, body }
    }

    fn error(status: u16, message: impl Into<String>) -> Reply {
        Reply {
            status,
            body: json!({ "error": message.into() }),
        }
    }
}

/// The API's endpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    Status,
    Background,
    Init,
    RecordStart,
    RecordStop,
}

impl Route {
    /// The endpoint at `path` (query ignored) and whether it takes POST
    /// (else GET).
    pub fn find(path: &str) -> Option<(Route, bool)> {
        let path = path.split('?').next().unwrap_or(path);
        match path {
            "/status" => Some((Route::Status, false)),
            "/background" => Some((Route::Background, true)),
            "/init" => Some((Route::Init, true)),
            "/record/start" => Some((Route::RecordStart, true)),
            "/record/stop" => Some((Route::RecordStop, true)),
            _ => None,
        }
    }
}

/// Measures the input frame rate from samples of the captured-frame count.
#[derive(Debug, Default)]
pub struct RateMeter {
    samples: VecDeque<(Instant, u64)>,
}

impl RateMeter {
    /// Adds a sample of the frame count at `now`.
    pub fn sample(&mut self, now: Instant, frames: u64) {
        self.samples.push_back((now, frames));
        while self.samples.len() > 2
            && self
                .samples
                .get(1)
                .is_some_and(|(t, _)| now.duration_since(*t) >= FPS_WINDOW)
        {
            self.samples.pop_front();
        }
    }

    /// Frames per second over the window, once it spans enough time.
    pub fn rate(&self) -> Option<f64> {
        let (t0, n0) = *self.samples.front()?;
        let (t1, n1) = *self.samples.back()?;
        let span = t1.duration_since(t0);
        (span >= FPS_MIN_SPAN).then(|| n1.saturating_sub(n0) as f64 / span.as_secs_f64())
    }
}

/// The rates `/status` reports, sampled on every turn of the API loop.
#[derive(Debug, Default)]
pub struct Meters {
    /// Frames captured.
    pub frames: RateMeter,
    /// The process's CPU time, ns.
    pub cpu_ns: RateMeter,
}

impl Meters {
    /// CPU time per wall time over the window, in percent of one core.
    pub fn cpu_percent(&self) -> Option<f64> {
        self.cpu_ns.rate().map(|ns_per_s| ns_per_s / 1e7)
    }
}

/// The whole process's CPU time (user + system, every thread), ns; `None`
/// where the clock cannot be read.
fn process_cpu_ns() -> Option<u64> {
    let time = cpu_time::ProcessTime::try_now().ok()?;
    u64::try_from(time.as_duration().as_nanos()).ok()
}

impl ApiServer {
    /// Listens on `cfg.addr` (checked with [`ApiConfig::problems`] first).
    pub fn bind(cfg: &ApiConfig) -> Result<ApiServer, ApiError> {
        // A body over 1 KiB is read from the socket in the API thread, and
        // tiny_http has no timeout for it: a client stalling mid-body holds
        // the API (never the pipeline) until it disconnects. A read timeout
        // set on the listener would also make tiny_http's accept loop give
        // up after that time without a connection, so there is none; at
        // exit the API thread is left behind after `API_STOP_DEADLINE`.
        let http = tiny_http::Server::http(cfg.addr).map_err(|e| ApiError::Bind {
            addr: cfg.addr,
            message: e.to_string(),
        })?;
        let addr = http.server_addr().to_ip().unwrap_or(cfg.addr);
        Ok(ApiServer {
            http,
            addr,
            token: (!cfg.token.is_empty()).then(|| cfg.token.clone()),
            max_body_bytes: cfg.max_body_bytes,
        })
    }

    /// The address actually bound (the real port when asked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Answers requests until `done` is raised. Runs on the API thread.
    pub fn serve(&self, ctx: &ApiContext, done: &AtomicBool) {
        let mut meter = Meters::default();
        while !done.load(Ordering::SeqCst) {
            let now = Instant::now();
            meter.frames.sample(now, captured_frames(&ctx.stats));
            if let Some(cpu) = process_cpu_ns() {
                meter.cpu_ns.sample(now, cpu);
            }
            match self.http.recv_timeout(API_POLL) {
                Ok(Some(request)) => self.answer(request, ctx, &meter),
                Ok(None) => {}
                Err(error) => {
                    tracing::warn!("control API: {error}");
                    std::thread::sleep(API_POLL);
                }
            }
        }
    }

    fn answer(&self, mut request: tiny_http::Request, ctx: &ApiContext, meter: &Meters) {
        let reply = self.reply(&mut request, ctx, meter);
        if reply.status >= 400 {
            tracing::info!(
                method = %request.method(),
                url = request.url(),
                status = reply.status,
                "control API: refused: {}",
                reply.body
            );
        }
        let mut response =
            tiny_http::Response::from_string(reply.body.to_string()).with_status_code(reply.status);
        let mut headers = vec![("Content-Type", "application/json")];
        if reply.status == 401 {
            headers.push(("WWW-Authenticate", "Bearer"));
        }
        if reply.status == 405 {
            let post = Route::find(request.url()).is_some_and(|(_, post)| post);
            headers.push(("Allow", if post { "POST" } else { "GET" }));
        }
        for (name, value) in headers {
            if let Ok(header) = tiny_http::Header::from_bytes(name.as_bytes(), value.as_bytes()) {
                response.add_header(header);
            }
        }
        if let Err(error) = request.respond(response) {
            tracing::debug!("control API: client went away: {error}");
        }
    }

    fn reply(&self, request: &mut tiny_http::Request, ctx: &ApiContext, meter: &Meters) -> Reply {
        if let Some(token) = &self.token {
            let authorization = request
                .headers()
                .iter()
                .find(|h| h.field.equiv("Authorization"))
                .map(|h| h.value.as_str().to_string());
            if !bearer_matches(authorization.as_deref(), token) {
                return Reply::error(
                    401,
                    "missing or wrong bearer token (send \"Authorization: Bearer TOKEN\" with api.token)",
                );
            }
        }
        let Some((route, post)) = Route::find(request.url()) else {
            return Reply::error(404, format!("no such endpoint: {}", request.url()));
        };
        let method_ok = match request.method() {
            tiny_http::Method::Post => post,
            tiny_http::Method::Get => !post,
            _ => false,
        };
        if !method_ok {
            let want = if post { "POST" } else { "GET" };
            return Reply::error(
                405,
                format!("{} {}: use {want}", request.method(), request.url()),
            );
        }
        if route == Route::Status {
            return Reply::ok(
                200,
                status_json(ctx, meter.frames.rate(), meter.cpu_percent()),
            );
        }
        let body = match read_body(request, self.max_body_bytes) {
            Ok(body) => body,
            Err(reply) => return reply,
        };
        dispatch(route, &body, ctx)
    }
}

/// `Authorization: Bearer TOKEN`, compared without an early exit so the
/// time taken does not tell how much of a guess was right.
fn bearer_matches(header: Option<&str>, token: &str) -> bool {
    let Some(given) = header.and_then(|h| h.strip_prefix("Bearer ")) else {
        return false;
    };
    let given = given.trim().as_bytes();
    let token = token.as_bytes();
    given.len() == token.len()
        && given
            .iter()
            .zip(token)
            .fold(0u8, |acc, (a, b)| acc | (a ^ b))
            == 0
}

fn read_body(request: &mut tiny_http::Request, max_bytes: usize) -> Result<Vec<u8>, Reply> {
    let too_large = || {
        Reply::error(
            413,
            format!("request body over api.max_body_bytes = {max_bytes} bytes"),
        )
    };
    if request.body_length().is_some_and(|n| n > max_bytes) {
        return Err(too_large());
    }
    let mut body = Vec::new();
    let limit = u64::try_from(max_bytes)
        .unwrap_or(u64::MAX)
        .saturating_add(1);
    request
        .as_reader()
        .take(limit)
        .read_to_end(&mut body)
        .map_err(|e| Reply::error(400, format!("cannot read the request body: {e}")))?;
    if body.len() > max_bytes {
        return Err(too_large());
    }
    Ok(body)
}

/// Answers a POST whose body has been read (within the limit).
pub fn dispatch(route: Route, body: &[u8], ctx: &ApiContext) -> Reply {
    match route {
        Route::Status => Reply::ok(200, status_json(ctx, None, None)),
        Route::Background => sent(
            ctx.commands.segment(SegmentCommand::RelearnBackground),
            json!({ "accepted": "relearning the background: keep the scene empty" }),
        ),
        Route::Init if wants_auto(body) => sent(
            ctx.commands.segment(SegmentCommand::AutoInit),
            json!({ "accepted": "automatic initialisation: stand still in a T-pose, A-pose or with the arms down" }),
        ),
        Route::Init => match parse_init(body, ctx) {
            Ok(subject) => sent(
                ctx.commands
                    .segment(SegmentCommand::Init(Box::new(subject))),
                json!({ "accepted": "init: tracking (re)starts at the next frame once the background is learnt" }),
            ),
            Err(reply) => reply,
        },
        Route::RecordStart => {
            let state = ctx.board.state();
            if !state.in_session() {
                return Reply::error(
                    409,
                    format!("not tracking (state {state}): a take can only open while tracking"),
                );
            }
            if let Some(take) = ctx.board.take() {
                return Reply::ok(
                    200,
                    json!({ "recording": true, "take": take.display().to_string() }),
                );
            }
            sent(
                ctx.commands.record(RecordCommand::Start),
                json!({ "accepted": "a take opens at the next tracked frame" }),
            )
        }
        Route::RecordStop => {
            let take = ctx.board.take().map(|p| p.display().to_string());
            sent(
                ctx.commands.record(RecordCommand::Stop),
                json!({ "accepted": "the take closes at the next frame", "take": take }),
            )
        }
    }
}

fn sent(result: Result<(), SendError>, body: Value) -> Reply {
    match result {
        Ok(()) => Reply::ok(202, body),
        Err(error) => Reply::error(503, error.to_string()),
    }
}

/// `{"auto": true}`: the body asks for automatic placement instead of
/// giving the points.
fn wants_auto(body: &[u8]) -> bool {
    serde_json::from_slice::<Value>(body)
        .ok()
        .and_then(|v| v.get("auto").and_then(Value::as_bool))
        == Some(true)
}

/// The origin named in init errors.
const INIT_ORIGIN: &str = "POST /init body";

/// Parses and checks a posted init.json: 400 when it is not JSON, 422 when
/// the points are wrong (missing or unknown joints, not numbers, outside
/// the image, a skeleton that cannot be measured), 409 before the first
/// frame (the image size is not known yet).
pub fn parse_init(body: &[u8], ctx: &ApiContext) -> Result<Subject, Reply> {
    let text = std::str::from_utf8(body)
        .map_err(|e| Reply::error(400, format!("{INIT_ORIGIN}: not UTF-8 text: {e}")))?;
    serde_json::from_str::<Value>(text)
        .map_err(|e| Reply::error(400, format!("{INIT_ORIGIN}: malformed JSON: {e}")))?;
    let init =
        InitPoints::parse(text, INIT_ORIGIN).map_err(|e| Reply::error(422, e.to_string()))?;
    ctx.board.frame_size().ok_or_else(|| {
        Reply::error(
            409,
            "no frame has arrived yet, so the points cannot be checked against the image; try again",
        )
    })?;
    let (width, height) = ctx.scale.input_size;
    let mut init = init;
    init.check_inside(width, height, INIT_ORIGIN)
        .map_err(|e| Reply::error(422, e.to_string()))?;
    // The points are the input's pixels; the stages work on the working
    // image's.
    for p in &mut init.points_in_image {
        *p = ctx.scale.to_work(*p);
    }
    let skeleton = Skeleton::from_init_points(&init, ctx.subject_height_cm)
        .map_err(|e| Reply::error(422, format!("{INIT_ORIGIN}: {e}")))?;
    Ok(Subject {
        init,
        skeleton,
        origin: InitOrigin::Api,
    })
}

fn captured_frames(stats: &StatsReader) -> u64 {
    stats
        .snapshot()
        .iter()
        .find(|s| s.kind == NodeKind::Source)
        .map_or(0, |s| s.frames_out)
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn init_json(init: &InitStatus) -> Value {
    json!({
        "auto": init.auto,
        "refusal": init.refusal,
        "pose_refusal": init.pose_refusal,
        "accepted": init.accepted.as_ref().map(|a| json!({
            "frame": a.frame,
            "pose": a.pose,
            "confidence": a.confidence,
        })),
    })
}

/// The `/status` body.
pub fn status_json(ctx: &ApiContext, fps: Option<f64>, cpu_percent: Option<f64>) -> Value {
    let stages = ctx.stats.snapshot();
    let frames = stages
        .iter()
        .find(|s| s.kind == NodeKind::Source)
        .map_or(0, |s| s.frames_out);
    let drops = stages.iter().fold(DropCounts::default(), |mut sum, s| {
        sum.queue_full += s.drops.queue_full;
        sum.stage_error += s.drops.stage_error;
        sum.shutdown += s.drops.shutdown;
        sum.downstream_closed += s.drops.downstream_closed;
        sum
    });
    let stream = ctx.board.stream();
    let camera = ctx.camera.as_ref().map(|read| (read.0)());
    json!({
        "state": ctx.board.state().name(),
        "fps": fps,
        // The whole process's CPU time per wall second over the last
        // seconds, in percent of one core (200 = two cores busy).
        "cpu_percent": cpu_percent,
        // Null until a line has reached a client: no latency measured yet.
        "latency_ms": stream.filter(|s| s.lines_sent > 0).map(|s| json!({
            "p50": ms(s.latency_p50),
            "p99": ms(s.latency_p99),
        })),
        "drops": {
            "queue_full": drops.queue_full,
            "stage_error": drops.stage_error,
            "shutdown": drops.shutdown,
            "downstream_closed": drops.downstream_closed,
            "stream_lines": stream.map_or(0, |s| s.lines_dropped),
            // Frames lost before mocapd saw them (gaps in the driver's
            // sequence numbers); 0 for a file.
            "driver": camera.map_or(0, |c| c.driver_drops),
        },
        "camera": camera.map(|c| json!({
            "timeouts": c.timeouts,
            "reconnects": c.reconnects,
            "corrupt_frames": c.corrupt_frames,
        })),
        "frames": frames,
        "stream_clients": stream.map_or(0, |s| s.clients),
        "session": ctx.board.session(),
        "take": ctx.board.take().map(|p| p.display().to_string()),
        "recording": ctx.board.recording(),
        "last_error": ctx.board.last_error(),
        "init": init_json(&ctx.board.init()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_loopback_needs_a_token_and_limits_are_checked() {
        let mut cfg = ApiConfig::default();
        assert!(cfg.problems().is_empty());
        cfg.addr = "0.0.0.0:8080".parse().expect("addr");
        let problems = cfg.problems();
        assert!(problems[0].contains("api.token"), "{problems:?}");
        cfg.token = "s3cret".into();
        assert!(cfg.problems().is_empty());
        cfg.addr = "[::1]:8080".parse().expect("addr");
        cfg.token.clear();
        assert!(cfg.problems().is_empty());
        cfg.max_body_bytes = 10;
        assert!(cfg.problems()[0].contains("api.max_body_bytes"));
    }

    #[test]
    fn bearer_token_must_match_exactly() {
        assert!(bearer_matches(Some("Bearer abc"), "abc"));
        assert!(!bearer_matches(Some("Bearer abd"), "abc"));
        assert!(!bearer_matches(Some("Bearer ab"), "abc"));
        assert!(!bearer_matches(Some("abc"), "abc"));
        assert!(!bearer_matches(None, "abc"));
    }

    #[test]
    fn routes_know_their_method() {
        assert_eq!(Route::find("/status?x=1"), Some((Route::Status, false)));
        assert_eq!(Route::find("/record/stop"), Some((Route::RecordStop, true)));
        assert_eq!(Route::find("/record"), None);
    }

    #[test]
    fn cpu_percent_is_cpu_time_per_wall_time_of_one_core() {
        let mut meters = Meters::default();
        let t0 = Instant::now();
        for i in 0..=20u64 {
            // 50 ms of CPU per 100 ms of wall time: half a core.
            meters
                .cpu_ns
                .sample(t0 + Duration::from_millis(100 * i), 50_000_000 * i);
        }
        let cpu = meters.cpu_percent().expect("measured");
        assert!((cpu - 50.0).abs() < 1e-6, "{cpu}");
        // The process's own clock moves forward with work done.
        let before = process_cpu_ns().expect("the clock reads here");
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = x.wrapping_mul(31).wrapping_add(i);
        }
        std::hint::black_box(x);
        assert!(process_cpu_ns().expect("reads") > before);
    }

    #[test]
    fn rate_meter_measures_over_its_window() {
        let mut meter = RateMeter::default();
        let t0 = Instant::now();
        meter.sample(t0, 0);
        assert_eq!(meter.rate(), None);
        for i in 1..=50u64 {
            meter.sample(t0 + Duration::from_millis(100 * i), 3 * i);
        }
        let rate = meter.rate().expect("rate");
        assert!((rate - 30.0).abs() < 1e-6, "{rate}");
        // The window forgets old samples: a stall shows.
        for i in 51..=80u64 {
            meter.sample(t0 + Duration::from_millis(100 * i), 150);
        }
        assert_eq!(meter.rate(), Some(0.0));
    }
}
