//! The control API's endpoints (issue 6, item 7; issue 17): what each
//! request does, as plain functions over the [`ApiContext`]. The HTTP
//! server that calls them, serves the studio page and its live WebSocket
//! is in [`super::server`].
//!
//! | request | answer |
//! | --- | --- |
//! | `GET /status` | 200, the daemon's state and counters |
//! | `POST /background` | 202, the background is learnt again |
//! | `POST /init` (init.json, or `{"auto": true}`) | 202; 400 not JSON, 422 bad points, 409 no frame yet |
//! | `GET /init/suggest` | 200, 17 points to start a manual placement from |
//! | `POST /correct` (`{"joint", "point"}`) | 202, the joint re-seeded from the next frame; 409 when not tracking, 422 bad joint or point |
//! | `POST /record/start` | 202; 409 when not tracking |
//! | `POST /record/stop` | 202 |
//! | `GET /takes`, `GET /takes/NAME` | the takes in `record.dir`; one closed take's file (409 while it is being recorded) |
//!
//! Every error is `{"error": "..."}`: 401 without the configured bearer
//! token, 404 unknown path, 405 wrong method, 408 a body not sent in
//! time, 413 body over `api.max_body_bytes`, 503 when the pipeline's
//! command queue is full.

use std::collections::VecDeque;
use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use glam::Vec2;

use super::live::LiveHub;
use super::{
    CameraReader, CommandSender, DaemonState, InitOrigin, InitStatus, RecordCommand,
    SegmentCommand, SendError, StatusBoard, Subject, TrackCommand,
};
use crate::image::WorkScale;
use crate::pipeline::{DropCounts, NodeKind, StatsReader};
use crate::skeleton::{InitPoints, Joint, Skeleton, JOINT_COUNT};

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
    #[error("control API: cannot run its server: {0}")]
    Runtime(String),
}

/// How often the API thread samples the input rate and the CPU clock and
/// looks at the stop flag.
pub const API_POLL: Duration = Duration::from_millis(100);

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
    /// The studio page's live frames and their clients.
    pub live: Arc<LiveHub>,
    /// The skeleton the page's character is built on (the stream
    /// header's, fixed for the daemon's life), as the page's `hello`
    /// message gives it.
    pub skeleton_json: Value,
    /// Where the takes go (`GET /takes`); `None` for `convert`.
    pub takes_dir: Option<PathBuf>,
    /// Where the BVH stream and VMC go, for `/status` (`outputs`).
    pub outputs_json: Value,
}

/// One answer: status code and JSON body.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub status: u16,
    pub body: Value,
}

impl Reply {
    pub fn ok(status: u16, body: Value) -> Reply {
        Reply { status, body }
    }

    pub fn error(status: u16, message: impl Into<String>) -> Reply {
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
    InitSuggest,
    Correct,
    RecordStart,
    RecordStop,
    Takes,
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
            "/init/suggest" => Some((Route::InitSuggest, false)),
            "/correct" => Some((Route::Correct, true)),
            "/takes" => Some((Route::Takes, false)),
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
pub(crate) fn process_cpu_ns() -> Option<u64> {
    let time = cpu_time::ProcessTime::try_now().ok()?;
    u64::try_from(time.as_duration().as_nanos()).ok()
}

/// `Authorization: Bearer TOKEN`, compared without an early exit so the
/// time taken does not tell how much of a guess was right.
pub(crate) fn bearer_matches(header: Option<&str>, token: &str) -> bool {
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

/// Answers a request whose body (for a POST) has been read within the
/// limit.
pub fn dispatch(route: Route, body: &[u8], ctx: &ApiContext) -> Reply {
    match route {
        Route::Status => Reply::ok(200, status_json(ctx, None, None)),
        Route::InitSuggest => Reply::ok(200, suggest_json(ctx)),
        Route::Takes => match &ctx.takes_dir {
            Some(dir) => match list_takes(dir, ctx.board.take().as_deref()) {
                Ok(takes) => Reply::ok(200, json!({ "takes": takes })),
                Err(message) => Reply::error(500, message),
            },
            None => Reply::ok(200, json!({ "takes": [] })),
        },
        Route::Correct => match parse_correction(body, ctx) {
            Ok(command) => sent(
                ctx.commands.track(command),
                json!({ "accepted": "the joint continues from the given point from the next frame on" }),
            ),
            Err(reply) => reply,
        },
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

/// The origin named in correction errors.
const CORRECT_ORIGIN: &str = "POST /correct body";

/// A posted correction: `{"joint": "RightHand", "point": [x, y]}` in input
/// pixels; 409 unless tracking, 400 not JSON, 422 an unknown joint, a
/// point that is not two numbers or lies outside the image.
pub fn parse_correction(body: &[u8], ctx: &ApiContext) -> Result<TrackCommand, Reply> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Correction {
        joint: String,
        point: Value,
    }
    let correction: Correction = serde_json::from_slice(body).map_err(|e| {
        Reply::error(
            if e.is_data() { 422 } else { 400 },
            format!(
                "{CORRECT_ORIGIN}: {e} (expected {{\"joint\": \"RightHand\", \"point\": [x, y]}})"
            ),
        )
    })?;
    let joint = Joint::from_name(&correction.joint).ok_or_else(|| {
        Reply::error(
            422,
            format!(
                "{CORRECT_ORIGIN}: unknown joint \"{}\" (one of {})",
                correction.joint,
                Joint::ALL.map(Joint::name).join(", ")
            ),
        )
    })?;
    let xy = correction
        .point
        .as_array()
        .filter(|a| a.len() == 2)
        .and_then(|a| Some(Vec2::new(a[0].as_f64()? as f32, a[1].as_f64()? as f32)))
        .filter(|p| p.is_finite())
        .ok_or_else(|| {
            Reply::error(
                422,
                format!("{CORRECT_ORIGIN}: point: must be [x, y], two numbers (pixels)"),
            )
        })?;
    let (width, height) = ctx
        .board
        .frame_size()
        .ok_or_else(|| Reply::error(409, "no frame has arrived yet"))?;
    if !(0.0..width as f32).contains(&xy.x) || !(0.0..height as f32).contains(&xy.y) {
        return Err(Reply::error(
            422,
            format!(
                "{CORRECT_ORIGIN}: point [{}, {}] of {} is outside the {width}x{height} image",
                xy.x,
                xy.y,
                joint.name()
            ),
        ));
    }
    let state = ctx.board.state();
    if state != DaemonState::Tracking {
        return Err(Reply::error(
            409,
            format!("not tracking (state {state}): a joint can only be corrected while tracking"),
        ));
    }
    Ok(TrackCommand::Correct {
        session: ctx.board.session(),
        joint,
        // The page's pixels are the input's; the tracker's the working
        // image's.
        point_in_image: ctx.scale.to_work(xy),
    })
}

/// Body height as a fraction of the image height assumed for the
/// proportions prefill when no silhouette is known: a subject framed
/// head to foot with a little margin.
const SUGGEST_BODY_OF_IMAGE: f32 = 0.8;

/// 17 points to start a manual placement from: the tracked points while a
/// session runs, else a T-pose of default proportions standing on the
/// silhouette (its head top and height) or in the middle of the frame.
pub fn suggest_json(ctx: &ApiContext) -> Value {
    let frame = ctx.live.latest_frame();
    if ctx.board.state().in_session() {
        if let Some((frame, points)) = ctx.live.latest_points() {
            return suggestion(frame, &points, "tracked");
        }
    }
    let (width, height) = ctx.board.frame_size().unwrap_or((640, 480));
    let subject = ctx.live.latest_subject();
    let (head_top, body_px) = match subject {
        Some(s) if s.body_height_px > 0.0 => (s.head_top_in_image, s.body_height_px),
        _ => {
            let body = SUGGEST_BODY_OF_IMAGE * height as f32;
            (
                Vec2::new(0.5 * width as f32, 0.5 * (height as f32 - body)),
                body,
            )
        }
    };
    let points = proportions_points(ctx.subject_height_cm, head_top, body_px).map(|p| {
        p.clamp(
            Vec2::ZERO,
            Vec2::new(width as f32 - 1.0, height as f32 - 1.0),
        )
    });
    suggestion(frame, &points, "proportions")
}

fn suggestion(frame: u64, points: &[Vec2; JOINT_COUNT], origin: &str) -> Value {
    let mut map = serde_json::Map::new();
    for j in Joint::ALL {
        let p = points[j.index()];
        map.insert(j.name().to_owned(), json!([p.x, p.y]));
    }
    json!({ "frame": frame, "points": map, "origin": origin })
}

/// Default proportions' T-pose in the image: the head top at `head_top`,
/// the whole body `body_px` tall, facing the camera (the subject's left on
/// the image's right).
fn proportions_points(height_cm: f32, head_top: Vec2, body_px: f32) -> [Vec2; JOINT_COUNT] {
    let rest = Skeleton::default_proportions(height_cm)
        .map(|s| s.rest_positions_cm())
        .unwrap_or([glam::Vec3::ZERO; JOINT_COUNT]);
    let px_per_cm = body_px / height_cm.max(1.0);
    rest.map(|p| {
        Vec2::new(
            head_top.x + p.x * px_per_cm,
            head_top.y + (height_cm - p.y) * px_per_cm,
        )
    })
}

/// Takes in `dir`: name, size, frame count (from the header's `Frames:`
/// line, which a take being written patches only at its close), time,
/// and whether it is the one being recorded; newest first.
pub fn list_takes(dir: &Path, recording: Option<&Path>) -> Result<Vec<Value>, String> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(format!("cannot list the takes in {}: {e}", dir.display())),
    };
    let mut takes = Vec::new();
    for entry in entries.flatten() {
        let path = entry.path();
        if path.extension().and_then(|e| e.to_str()) != Some("bvh") {
            continue;
        }
        let Some(name) = path.file_name().and_then(|n| n.to_str()).map(str::to_owned) else {
            continue;
        };
        let meta = entry.metadata().ok();
        let modified = meta
            .as_ref()
            .and_then(|m| m.modified().ok())
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0.0, |d| d.as_secs_f64());
        let is_recording = recording.is_some_and(|r| r.file_name() == path.file_name());
        takes.push(json!({
            "name": name,
            "bytes": meta.map_or(0, |m| m.len()),
            "frames": if is_recording { None } else { header_frames(&path) },
            "modified_unix_s": modified,
            "recording": is_recording,
        }));
    }
    takes.sort_by(|a, b| {
        b["modified_unix_s"]
            .as_f64()
            .partial_cmp(&a["modified_unix_s"].as_f64())
            .unwrap_or(std::cmp::Ordering::Equal)
            .then_with(|| b["name"].as_str().cmp(&a["name"].as_str()))
    });
    Ok(takes)
}

/// The `Frames:` count of a BVH file's header (read from its first
/// 64 KiB, where the header of a 17-joint take is).
fn header_frames(path: &Path) -> Option<u64> {
    use std::io::Read;
    let mut head = Vec::new();
    std::fs::File::open(path)
        .ok()?
        .take(64 * 1024)
        .read_to_end(&mut head)
        .ok()?;
    let text = String::from_utf8_lossy(&head);
    text.lines()
        .find_map(|l| l.trim().strip_prefix("Frames:"))
        .and_then(|n| n.trim().parse().ok())
}

/// The take `name` in `dir`, when `name` is a plain `.bvh` file name
/// (no path, so a request cannot reach outside the folder).
pub fn take_path(dir: &Path, name: &str) -> Result<PathBuf, Reply> {
    let plain = !name.is_empty()
        && name.ends_with(".bvh")
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if !plain {
        return Err(Reply::error(
            404,
            format!("no such take: {name} (a take is a .bvh file name from GET /takes)"),
        ));
    }
    let path = dir.join(name);
    if !path.is_file() {
        return Err(Reply::error(404, format!("no such take: {name}")));
    }
    Ok(path)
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

pub(crate) fn captured_frames(stats: &StatsReader) -> u64 {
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
    let state = ctx.board.state();
    let init = ctx.board.init();
    let live = ctx.live.stats();
    json!({
        "state": state.name(),
        // Why the daemon is in this state, in words for the page and log.
        "reason": state_reason(state, &init),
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
        "take_length_s": ctx.board.take_length().map(|d| d.as_secs_f64()),
        "recording": ctx.board.recording(),
        "last_error": ctx.board.last_error(),
        "init": init_json(&init),
        // The studio page's live view: connected pages, frames sent and
        // frames a slow page lost (its oldest, never the pipeline's).
        "live": {
            "clients": live.clients,
            "frames_sent": live.published,
            "frames_dropped": live.dropped,
        },
        "outputs": ctx.outputs_json,
    })
}

/// Why the daemon is in `state`, in words.
fn state_reason(state: DaemonState, init: &InitStatus) -> String {
    match state {
        DaemonState::LearningBackground => "learning the empty scene: keep out of view".to_string(),
        DaemonState::WaitingForSubject => "nobody in view: step in".to_string(),
        DaemonState::Initialising => match (&init.refusal, &init.pose_refusal) {
            (Some(refusal), _) => refusal.clone(),
            (None, Some(pose)) => pose.clone(),
            (None, None) if init.auto => {
                "stand still in a T-pose, an A-pose or with the arms down".to_string()
            }
            (None, None) => "waiting for the initial points (POST /init)".to_string(),
        },
        DaemonState::Tracking => "tracking".to_string(),
        DaemonState::Lost => "the subject is out of view: the last pose is held".to_string(),
    }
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
