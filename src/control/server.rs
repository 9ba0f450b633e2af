//! The HTTP server behind the control API and the studio page (issue 17,
//! item 6): axum on a single-threaded tokio runtime that runs on the API
//! thread the daemon's wiring creates.
//!
//! Every connection is its own task, so a client that stalls (mid-header,
//! mid-body, or a page that stops reading its WebSocket) holds only its own
//! connection: a body must arrive within [`BODY_TIMEOUT`] and within
//! `api.max_body_bytes`, a WebSocket write that cannot go out for
//! [`LIVE_SEND_TIMEOUT`] disconnects that page, and the live frames reach
//! each page through its own drop-oldest queue ([`super::live`]).

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use axum::body::{Body, Bytes};
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio::sync::broadcast::error::RecvError;

use super::api::{
    bearer_matches, dispatch, status_json, take_path, ApiConfig, ApiContext, ApiError, Meters,
    Reply, Route, API_POLL,
};
use super::studio;

/// A request body (an init.json, a correction) is a few hundred bytes: a
/// client that has not sent it within this time is stalled or hostile;
/// 408, and its connection is closed.
pub const BODY_TIMEOUT: Duration = Duration::from_secs(5);

/// A page whose socket has not taken a frame for this long is gone (a
/// suspended laptop, a dead network): it is disconnected, and reconnects
/// by itself when it wakes. A background tab that merely reads late keeps
/// its connection and loses its oldest frames instead.
pub const LIVE_SEND_TIMEOUT: Duration = Duration::from_secs(30);

/// How often a page gets the status (the same body as `GET /status`).
pub const LIVE_STATUS_PERIOD: Duration = Duration::from_millis(500);

/// After the run ends, in-flight requests get this long to finish before
/// the server is dropped with them.
const SHUTDOWN_GRACE: Duration = Duration::from_millis(500);

/// A bound control API server (the socket is bound at once, so that a busy
/// port fails before the pipeline starts).
pub struct ApiServer {
    listener: std::net::TcpListener,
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

/// What every connection's task shares.
struct Shared {
    ctx: ApiContext,
    token: Option<String>,
    max_body_bytes: usize,
    meters: Mutex<Meters>,
    done: Arc<AtomicBool>,
}

impl Shared {
    fn status(&self) -> Value {
        let meters = self.meters.lock().unwrap_or_else(PoisonError::into_inner);
        status_json(&self.ctx, meters.frames.rate(), meters.cpu_percent())
    }
}

impl ApiServer {
    /// Listens on `cfg.addr` (checked with [`ApiConfig::problems`] first).
    pub fn bind(cfg: &ApiConfig) -> Result<ApiServer, ApiError> {
        let bind_error = |e: std::io::Error| ApiError::Bind {
            addr: cfg.addr,
            message: e.to_string(),
        };
        let listener = std::net::TcpListener::bind(cfg.addr).map_err(bind_error)?;
        // tokio takes the socket over non-blocking.
        listener.set_nonblocking(true).map_err(bind_error)?;
        let addr = listener.local_addr().unwrap_or(cfg.addr);
        Ok(ApiServer {
            listener,
            addr,
            token: (!cfg.token.is_empty()).then(|| cfg.token.clone()),
            max_body_bytes: cfg.max_body_bytes,
        })
    }

    /// The address actually bound (the real port when asked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serves until `done` is raised, on the calling thread (a tokio
    /// runtime without threads of its own).
    pub fn serve(self, ctx: ApiContext, done: Arc<AtomicBool>) -> Result<(), ApiError> {
        let runtime_error = |e: std::io::Error| ApiError::Runtime(e.to_string());
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .map_err(runtime_error)?;
        let shared = Arc::new(Shared {
            ctx,
            token: self.token,
            max_body_bytes: self.max_body_bytes,
            meters: Mutex::new(Meters::default()),
            done,
        });
        runtime.block_on(async move {
            let listener =
                tokio::net::TcpListener::from_std(self.listener).map_err(runtime_error)?;
            tokio::spawn(sample_meters(shared.clone()));
            let app = router(shared.clone());
            let graceful = axum::serve(listener, app).with_graceful_shutdown({
                let shared = shared.clone();
                async move { until_done(&shared).await }
            });
            tokio::select! {
                served = graceful => served.map_err(runtime_error),
                () = async {
                    until_done(&shared).await;
                    tokio::time::sleep(SHUTDOWN_GRACE).await;
                } => Ok(()),
            }
        })
    }
}

async fn until_done(shared: &Shared) {
    while !shared.done.load(Ordering::SeqCst) {
        tokio::time::sleep(API_POLL).await;
    }
}

/// Samples the frame count and the CPU clock for `/status`'s rates.
async fn sample_meters(shared: Arc<Shared>) {
    let mut tick = tokio::time::interval(API_POLL);
    loop {
        tick.tick().await;
        let now = Instant::now();
        let frames = super::api::captured_frames(&shared.ctx.stats);
        let cpu = super::api::process_cpu_ns();
        let mut meters = shared.meters.lock().unwrap_or_else(PoisonError::into_inner);
        meters.frames.sample(now, frames);
        if let Some(cpu) = cpu {
            meters.cpu_ns.sample(now, cpu);
        }
    }
}

fn router(shared: Arc<Shared>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/assets/{*path}", get(asset))
        .route("/takes/{name}", get(take_file))
        .route("/live", get(live))
        // Every JSON endpoint goes through the one table of routes
        // (`Route::find`), with its own 404 and 405 answers.
        .fallback(api)
        .method_not_allowed_fallback(wrong_method)
        .layer(middleware::from_fn_with_state(shared.clone(), auth))
        .with_state(shared)
}

/// A JSON answer; refusals are logged with the request.
fn json_reply(reply: Reply) -> Response {
    let status = StatusCode::from_u16(reply.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let mut response = (
        status,
        [(header::CONTENT_TYPE, "application/json")],
        reply.body.to_string(),
    )
        .into_response();
    if status == StatusCode::UNAUTHORIZED {
        response
            .headers_mut()
            .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    }
    response
}

fn refused(method: &Method, uri: &axum::http::Uri, reply: Reply) -> Response {
    tracing::info!(
        method = %method,
        url = %uri,
        status = reply.status,
        "control API: refused: {}",
        reply.body
    );
    json_reply(reply)
}

/// The token of a `?token=TOKEN` query (the page's URL, and its WebSocket,
/// which browsers cannot give headers).
fn query_token(query: Option<&str>) -> Option<String> {
    form_urlencoded::parse(query?.as_bytes())
        .find(|(key, _)| key == "token")
        .map(|(_, value)| value.into_owned())
}

/// The page and its files are the same embedded bytes for everyone (no
/// data, no commands), and a browser sends no token with `<script>`,
/// `<link>` and module imports: they are served without one. Everything
/// else (the state, the commands, the live socket, the takes) needs it.
fn is_public(path: &str) -> bool {
    path == "/" || path.starts_with("/assets/")
}

async fn auth(State(shared): State<Arc<Shared>>, request: Request, next: Next) -> Response {
    if let Some(token) = shared
        .token
        .as_ref()
        .filter(|_| !is_public(request.uri().path()))
    {
        let header = request
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok());
        let by_query = query_token(request.uri().query())
            .is_some_and(|given| bearer_matches(Some(&format!("Bearer {given}")), token));
        if !bearer_matches(header, token) && !by_query {
            return refused(
                request.method(),
                request.uri(),
                Reply::error(
                    401,
                    "missing or wrong bearer token (send \"Authorization: Bearer TOKEN\" with \
                     api.token, or open the page as /?token=TOKEN)",
                ),
            );
        }
    }
    next.run(request).await
}

async fn wrong_method(request: Request) -> Response {
    let reply = Reply::error(
        405,
        format!("{} {}: use GET", request.method(), request.uri().path()),
    );
    let mut response = refused(request.method(), request.uri(), reply);
    response
        .headers_mut()
        .insert(header::ALLOW, HeaderValue::from_static("GET"));
    response
}

/// The JSON endpoints of [`Route`].
async fn api(State(shared): State<Arc<Shared>>, request: Request) -> Response {
    let (parts, body) = request.into_parts();
    let (method, uri) = (&parts.method, &parts.uri);
    let Some((route, post)) = Route::find(uri.path()) else {
        return refused(
            method,
            uri,
            Reply::error(404, format!("no such endpoint: {}", uri.path())),
        );
    };
    let method_ok = match *method {
        Method::POST => post,
        Method::GET => !post,
        _ => false,
    };
    if !method_ok {
        let want = if post { "POST" } else { "GET" };
        let mut response = refused(
            method,
            uri,
            Reply::error(405, format!("{method} {}: use {want}", uri.path())),
        );
        response
            .headers_mut()
            .insert(header::ALLOW, HeaderValue::from_static(want));
        return response;
    }
    if route == Route::Status {
        return json_reply(Reply::ok(200, shared.status()));
    }
    let body = if post {
        let announced = parts
            .headers
            .get(header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse::<usize>().ok());
        match read_body(body, announced, shared.max_body_bytes).await {
            Ok(body) => body,
            Err(reply) => {
                let mut response = refused(method, uri, reply);
                // The rest of a refused body is not read: close.
                response
                    .headers_mut()
                    .insert(header::CONNECTION, HeaderValue::from_static("close"));
                return response;
            }
        }
    } else {
        Bytes::new()
    };
    let reply = dispatch(route, &body, &shared.ctx);
    if reply.status >= 400 {
        refused(method, uri, reply)
    } else {
        json_reply(reply)
    }
}

/// Reads a request body of at most `max_bytes` within [`BODY_TIMEOUT`].
async fn read_body(body: Body, announced: Option<usize>, max_bytes: usize) -> Result<Bytes, Reply> {
    let too_large = || {
        Reply::error(
            413,
            format!("request body over api.max_body_bytes = {max_bytes} bytes"),
        )
    };
    if announced.is_some_and(|n| n > max_bytes) {
        return Err(too_large());
    }
    match tokio::time::timeout(BODY_TIMEOUT, axum::body::to_bytes(body, max_bytes)).await {
        Err(_) => Err(Reply::error(
            408,
            format!(
                "the request body did not arrive within {} s",
                BODY_TIMEOUT.as_secs()
            ),
        )),
        Ok(Err(e)) => {
            let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(&e);
            let mut over = false;
            while let Some(c) = cause {
                over |= c.is::<http_body_util::LengthLimitError>();
                cause = c.source();
            }
            if over {
                Err(too_large())
            } else {
                Err(Reply::error(
                    400,
                    format!("cannot read the request body: {e}"),
                ))
            }
        }
        Ok(Ok(bytes)) => Ok(bytes),
    }
}

async fn page() -> Response {
    match studio::index() {
        Ok(page) => (
            [
                (header::CONTENT_TYPE, "text/html; charset=utf-8"),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            page,
        )
            .into_response(),
        Err(message) => json_reply(Reply::error(503, message)),
    }
}

async fn asset(request: Request) -> Response {
    match studio::asset(request.uri().path()) {
        Some((mime, bytes)) => ([(header::CONTENT_TYPE, mime)], bytes).into_response(),
        None => refused(
            request.method(),
            request.uri(),
            Reply::error(404, format!("no such file: {}", request.uri().path())),
        ),
    }
}

async fn take_file(
    State(shared): State<Arc<Shared>>,
    axum::extract::Path(name): axum::extract::Path<String>,
) -> Response {
    let Some(dir) = &shared.ctx.takes_dir else {
        return json_reply(Reply::error(404, "this run records no takes"));
    };
    let path = match take_path(dir, &name) {
        Ok(path) => path,
        Err(reply) => return json_reply(reply),
    };
    // The take being written still says `Frames: 0` (patched at its close),
    // so a copy of it would import as an empty or broken take.
    if shared
        .ctx
        .board
        .take()
        .is_some_and(|open| open.file_name() == path.file_name())
    {
        return json_reply(Reply::error(
            409,
            format!(
                "take {name} is still being recorded; its frame count is written when it \
                 closes: stop recording (POST /record/stop) and download it then"
            ),
        ));
    }
    match std::fs::read(&path) {
        Ok(bytes) => (
            [
                (
                    header::CONTENT_TYPE,
                    "text/plain; charset=utf-8".to_string(),
                ),
                (
                    header::CONTENT_DISPOSITION,
                    format!("attachment; filename=\"{name}\""),
                ),
            ],
            bytes,
        )
            .into_response(),
        Err(e) => json_reply(Reply::error(
            500,
            format!("cannot read {}: {e}", path.display()),
        )),
    }
}

async fn live(State(shared): State<Arc<Shared>>, upgrade: WebSocketUpgrade) -> Response {
    upgrade.on_upgrade(move |socket| live_client(socket, shared))
}

/// The first message of a page's WebSocket.
fn hello(ctx: &ApiContext) -> Value {
    let (width, height) = ctx.board.frame_size().unzip();
    json!({
        "type": "hello",
        "width": width,
        "height": height,
        "joints": crate::skeleton::Joint::ALL.map(crate::skeleton::Joint::name),
        "skeleton": ctx.skeleton_json,
        "bones_rest": "T-pose, Y up, the subject faces +Z, cm; rotations ZXY intrinsic, \
                       R = Rz*Rx*Ry, degrees",
    })
}

/// One page client: the hello, then live frames and the status every
/// [`LIVE_STATUS_PERIOD`], until it closes, stalls for
/// [`LIVE_SEND_TIMEOUT`] or the run ends.
///
/// Frames are paced by the page: it acknowledges each frame it has drawn
/// (`{"type": "ack"}`), and at most [`LIVE_FRAMES_IN_FLIGHT`] frames are
/// sent ahead of its acknowledgements. Beyond that only the newest frame
/// waits and every older one is dropped, counted: a background tab (which
/// draws nothing) costs nothing and shows the newest frame when it is
/// looked at again, whatever the socket buffers could have held.
async fn live_client(socket: WebSocket, shared: Arc<Shared>) {
    let hub = shared.ctx.live.clone();
    let _client = hub.client();
    let mut frames = hub.subscribe();
    let (mut tx, mut rx) = socket.split();
    let mut tick = tokio::time::interval(LIVE_STATUS_PERIOD);
    let mut in_flight = 0usize;
    let mut waiting: Option<Bytes> = None;
    let mut outgoing = Some(Message::Text(hello(&shared.ctx).to_string().into()));
    loop {
        if let Some(message) = outgoing.take() {
            match tokio::time::timeout(LIVE_SEND_TIMEOUT, tx.send(message)).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => break,
                Err(_) => {
                    tracing::info!(
                        "studio page: a client took nothing for {} s: disconnected",
                        LIVE_SEND_TIMEOUT.as_secs()
                    );
                    break;
                }
            }
        }
        tokio::select! {
            frame = frames.recv() => match frame {
                Ok(bytes) if in_flight < LIVE_FRAMES_IN_FLIGHT => {
                    in_flight += 1;
                    outgoing = Some(Message::Binary(bytes));
                }
                Ok(bytes) => {
                    if waiting.replace(bytes).is_some() {
                        hub.count_dropped(1);
                    }
                }
                Err(RecvError::Lagged(n)) => hub.count_dropped(n),
                Err(RecvError::Closed) => break,
            },
            _ = tick.tick() => {
                if shared.done.load(Ordering::SeqCst) {
                    let _ = tx.send(Message::Close(None)).await;
                    break;
                }
                let mut status = shared.status();
                status["type"] = json!("status");
                outgoing = Some(Message::Text(status.to_string().into()));
            }
            incoming = rx.next() => match incoming {
                Some(Ok(Message::Text(text))) if is_ack(text.as_str()) => {
                    in_flight = in_flight.saturating_sub(1);
                    if let Some(bytes) = waiting.take() {
                        in_flight += 1;
                        outgoing = Some(Message::Binary(bytes));
                    }
                }
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                Some(Ok(_)) => {}
            },
        }
    }
}

/// Frames sent to a page ahead of its acknowledgements: two, so that one
/// is on the wire while the page draws the other (at 30 fps a round trip
/// on a LAN is far below a frame).
pub const LIVE_FRAMES_IN_FLIGHT: usize = 2;

fn is_ack(text: &str) -> bool {
    serde_json::from_str::<Value>(text).is_ok_and(|v| v["type"] == "ack")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_page_and_its_files_are_public() {
        assert!(is_public("/") && is_public("/assets/app.js"));
        for path in [
            "/status",
            "/live",
            "/takes/a.bvh",
            "/init",
            "/assets",
            "/x/assets/",
        ] {
            assert!(!is_public(path), "{path}");
        }
    }

    #[test]
    fn the_query_token_is_found_and_decoded() {
        assert_eq!(
            query_token(Some("a=1&token=s%33cret")).as_deref(),
            Some("s3cret")
        );
        assert_eq!(query_token(Some("token=abc")).as_deref(), Some("abc"));
        assert_eq!(query_token(Some("tokens=abc")), None);
        assert_eq!(query_token(None), None);
        assert_eq!(query_token(Some("token=100%")).as_deref(), Some("100%"));
        assert_eq!(query_token(Some("token=a+b")).as_deref(), Some("a b"));
    }
}
