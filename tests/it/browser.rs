//! The studio page in a real browser (issue 17): headless Chromium from
//! Debian's packages, driven over WebDriver (`chromedriver`) with the
//! fantoccini crate, against `mocapd run` replaying a synthetic recording.
//!
//! Skips with a message when Chromium, chromedriver or the page's
//! JavaScript (`src/web/node_modules`, installed by `.ci/setup`) are missing;
//! CI sets `MOCAPD_REQUIRE_BROWSER=1`, which makes that a failure.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

use crate::api::{finish, get};
use crate::daemon::{announced, recording_sized, spawn_daemon_alone, takes_in, whole_machine};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

/// Where the browser test leaves the page's screenshot (the README shows
/// it).
fn screenshot_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/screenshots/studio.png")
}

/// Why the browser test cannot run here, if it cannot.
fn missing_browser() -> Option<String> {
    for tool in [CHROMIUM, CHROMEDRIVER] {
        if !Path::new(tool).exists() {
            return Some(format!(
                "{tool} is missing (apt-get install chromium chromium-driver)"
            ));
        }
    }
    let page = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/web/node_modules/three");
    if !page.exists() {
        return Some(format!(
            "{} is missing (bash .ci/setup runs npm ci --prefix src/web)",
            page.display()
        ));
    }
    None
}

/// Skips (or fails, with `MOCAPD_REQUIRE_BROWSER=1`) when there is no
/// browser.
fn browser_or_skip(test: &str) -> bool {
    match missing_browser() {
        None => true,
        Some(why) if std::env::var_os("MOCAPD_REQUIRE_BROWSER").is_some() => {
            panic!("{test}: MOCAPD_REQUIRE_BROWSER is set but {why}")
        }
        Some(why) => {
            eprintln!("skipping {test}: {why}");
            false
        }
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// chromedriver on a free port, killed on drop.
struct Driver {
    child: Child,
    port: u16,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_driver() -> Driver {
    let port = free_port();
    let child = Command::new(CHROMEDRIVER)
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromedriver starts");
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "chromedriver never listened");
        std::thread::sleep(Duration::from_millis(50));
    }
    Driver { child, port }
}

async fn open_browser(driver: &Driver) -> Client {
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".to_string(),
        json!({
            "binary": CHROMIUM,
            "args": [
                "--headless=new",
                "--no-sandbox",
                "--window-size=1400,900",
                // WebGL without a GPU: Chromium falls back to SwiftShader
                // for WebGL alone and keeps its software compositor. Forcing
                // ANGLE onto SwiftShader (`--use-angle=swiftshader`, also
                // `--ignore-gpu-blocklist`) moves the whole page's
                // compositing onto it: measured against `mocapd run` on the
                // demo, 3.6 instead of 23 frames drawn per second and a
                // capture -> drawn median of 775 instead of 47 ms.
                "--enable-unsafe-swiftshader",
            ],
        }),
    );
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{}", driver.port))
        .await
        .expect("a WebDriver session")
}

async fn eval(client: &Client, script: &str) -> Value {
    client
        .execute(script, vec![])
        .await
        .unwrap_or_else(|e| panic!("{script}: {e}"))
}

/// Polls `script` until it returns something truthy.
async fn until(client: &Client, what: &str, limit: Duration, script: &str) -> Value {
    let deadline = Instant::now() + limit;
    loop {
        let value = eval(client, script).await;
        let truthy =
            !matches!(&value, Value::Null | Value::Bool(false)) && value.as_f64() != Some(0.0);
        if truthy {
            return value;
        }
        if Instant::now() >= deadline {
            let state = eval(
                client,
                "const s = window.studio || {}; return { state: \
                 (document.querySelector('#state') || {}).textContent, \
                 connection: (document.querySelector('#connection') || {}).textContent, \
                 framesDrawn: s.framesDrawn, frame: s.lastFrame && s.lastFrame.frame, \
                 live: s.lastStatus && s.lastStatus.live, \
                 frames: s.lastStatus && s.lastStatus.frames };",
            )
            .await;
            panic!("the page never showed {what} ({script} = {value}); page: {state}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Client (viewport) coordinates of an input pixel in the live view.
async fn client_point(client: &Client, x: f64, y: f64) -> (f64, f64) {
    let p = eval(
        client,
        &format!("return window.studio.clientPointFor({x}, {y});"),
    )
    .await;
    (
        p["x"].as_f64().expect("client x"),
        p["y"].as_f64().expect("client y"),
    )
}

async fn drag(client: &Client, from: (f64, f64), to: (f64, f64)) {
    let mouse = MouseActions::new("mouse".to_string())
        .then(PointerAction::MoveTo {
            duration: None,
            x: from.0.round(),
            y: from.1.round(),
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::MoveTo {
            duration: Some(Duration::from_millis(120)),
            x: to.0.round(),
            y: to.1.round(),
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    client.perform_actions(mouse).await.expect("drag");
    client.release_actions().await.expect("release");
}

async fn click(client: &Client, css: &str) {
    client
        .find(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{css}: {e}"))
        .click()
        .await
        .unwrap_or_else(|e| panic!("click {css}: {e}"));
}

async fn element_png(client: &Client, css: &str) -> Vec<u8> {
    client
        .find(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{css}: {e}"))
        .screenshot()
        .await
        .unwrap_or_else(|e| panic!("screenshot {css}: {e}"))
}

/// Standard deviation of a PNG's grey levels: 0 for a blank canvas.
fn png_stddev(png: &[u8]) -> f64 {
    let image = opencv::imgcodecs::imdecode(
        &opencv::core::Vector::from_slice(png),
        opencv::imgcodecs::IMREAD_GRAYSCALE,
    )
    .expect("a PNG");
    let mut mean = opencv::core::Mat::default();
    let mut dev = opencv::core::Mat::default();
    opencv::core::mean_std_dev(&image, &mut mean, &mut dev, &opencv::core::no_array())
        .expect("stddev");
    use opencv::prelude::MatTraitConst;
    *dev.at::<f64>(0).expect("one channel")
}

/// The true 2D points of `frame` (input pixels) from the recording.
fn truth_points(rec: &Path, frame: u64) -> serde_json::Map<String, Value> {
    let text = std::fs::read_to_string(rec.join("truth.jsonl")).expect("truth.jsonl");
    text.lines()
        .map(|l| serde_json::from_str::<Value>(l).expect("truth line"))
        .find(|l| l["frame"].as_u64() == Some(frame))
        .and_then(|l| l["points"].as_object().cloned())
        .expect("truth of the frozen frame")
}

fn xy(v: &Value) -> (f64, f64) {
    (v[0].as_f64().expect("x"), v[1].as_f64().expect("y"))
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

#[test]
fn the_studio_page_shows_tracks_places_corrects_and_records() {
    if !browser_or_skip("the_studio_page_shows_tracks_places_corrects_and_records") {
        return;
    }
    // Alone among the real-time replays (see `daemon::REALTIME`).
    let _machine = whole_machine(Duration::from_secs(900));
    let dir = tempfile::tempdir().expect("tempdir");
    // A T-pose held 50 s (time to place the points, correct, record on a
    // busy machine), then the demo motion.
    let rec = recording_sized(
        dir.path(),
        2100,
        "640x480",
        &[
            "--start-pose",
            "t",
            "--hold-s",
            "50",
            "--background-s",
            "1.5",
        ],
    );
    let synth: Value =
        serde_json::from_str(&std::fs::read_to_string(rec.join("synth.json")).expect("synth.json"))
            .expect("synth.json is JSON");
    let motion_start = synth["motion_start_frame"].as_u64().expect("motion start");
    let takes = dir.path().join("takes");
    let track = dir.path().join("track.jsonl");
    // Takes only when asked for, so that the record button starts one.
    let config = dir.path().join("manual-takes.toml");
    std::fs::write(&config, "[record]\nauto = false\n").expect("config");
    let mut daemon = spawn_daemon_alone(
        &rec,
        &takes,
        &[
            "--config",
            config.to_str().expect("utf-8"),
            "--init",
            "api",
            "--api",
            "127.0.0.1:0",
            "--track-out",
            track.to_str().expect("utf-8"),
        ],
    );
    let port = announced(&mut daemon).api;
    let driver = start_driver();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let (placed, corrected) = runtime.block_on(async {
        let client = open_browser(&driver).await;
        client
            .goto(&format!("http://127.0.0.1:{port}/"))
            .await
            .expect("the page loads");
        let loaded = Instant::now();
        until(
            &client,
            "a live frame",
            Duration::from_secs(20),
            "return window.studio && window.studio.framesDrawn;",
        )
        .await;
        // The live view changes between two screenshots (sensor noise and
        // the subject stepping in, at least).
        let first = element_png(&client, "#live").await;
        tokio::time::sleep(Duration::from_millis(700)).await;
        let second = element_png(&client, "#live").await;
        assert_ne!(first, second, "the live view does not change");
        until(
            &client,
            "the state initialising",
            Duration::from_secs(20),
            "return document.querySelector('#state').textContent.includes('initialising');",
        )
        .await;

        // Manual placement: freeze, drag every point to the truth, start.
        eprintln!(
            "initialising seen {:?} after the page loaded",
            loaded.elapsed()
        );
        click(&client, "#btn-freeze").await;
        let frozen = until(
            &client,
            "the placement points",
            Duration::from_secs(10),
            "return window.studio.placementPoints() && window.studio.frozenFrame;",
        )
        .await
        .as_u64()
        .expect("frozen frame index");
        let truth = truth_points(&rec, frozen);
        // Every point's drag, from its place now to the truth, in client
        // coordinates (one script for all).
        let moves = eval(
            &client,
            &format!(
                "const truth = {}; const start = window.studio.placementPoints(); \
                 const c = (p) => window.studio.clientPointFor(p[0], p[1]); \
                 return Object.keys(truth).map((n) => [c(start[n]), c(truth[n])]);",
                Value::Object(truth.clone())
            ),
        )
        .await;
        eprintln!(
            "placement shown {:?} after the page loaded",
            loaded.elapsed()
        );
        for m in moves.as_array().expect("moves") {
            let at = |v: &Value| (v["x"].as_f64().expect("x"), v["y"].as_f64().expect("y"));
            drag(&client, at(&m[0]), at(&m[1])).await;
        }
        let placed = eval(&client, "return window.studio.placementPoints();").await;
        eprintln!(
            "placement done at {:?} after the page loaded; frozen frame {frozen}",
            loaded.elapsed()
        );
        click(&client, "#btn-start").await;

        until(
            &client,
            "the state tracking",
            Duration::from_secs(20),
            "return document.querySelector('#state').textContent.includes('tracking');",
        )
        .await;
        assert_eq!(get(port, "/status").json["state"], "tracking");

        // The 3D view has drawn a figure, and it moves with the recording
        // (the demo raises its arm after the hold).
        until(
            &client,
            "3D renders",
            Duration::from_secs(10),
            "return window.studio.renderedFrames3d > 10;",
        )
        .await;
        let canvas = element_png(&client, "#view3d").await;
        assert!(png_stddev(&canvas) > 5.0, "the 3D view is blank");
        let pose_before = eval(&client, "return window.studio.characterJointWorld();").await;

        // Correction while tracking: the right hand 10 px aside.
        let last = eval(&client, "return window.studio.lastFrame;").await;
        let hand = last["points"]
            .as_array()
            .and_then(|p| p.iter().find(|p| p["name"] == "RightHand"))
            .cloned()
            .expect("the tracked right hand");
        let (hx, hy) = (
            hand["x"].as_f64().expect("x"),
            hand["y"].as_f64().expect("y"),
        );
        let target = (hx + 10.0, hy - 8.0);
        let from = client_point(&client, hx, hy).await;
        let to = client_point(&client, target.0, target.1).await;
        drag(&client, from, to).await;

        // Record a take of about 2 s.
        click(&client, "#btn-record").await;

        until(
            &client,
            "recording",
            Duration::from_secs(10),
            "return window.studio.lastStatus && window.studio.lastStatus.recording;",
        )
        .await;
        tokio::time::sleep(Duration::from_secs(2)).await;
        click(&client, "#btn-record").await;
        until(
            &client,
            "a closed take in the list",
            Duration::from_secs(10),
            "return document.querySelectorAll('#takes a').length > 0 && \
             !(window.studio.lastStatus && window.studio.lastStatus.recording);",
        )
        .await;

        // The take downloads from its link and parses.
        let href = eval(
            &client,
            "return document.querySelector('#takes a').getAttribute('href');",
        )
        .await;
        let href = href.as_str().expect("href").to_string();
        let text = eval(
            &client,
            &format!("return await (await fetch({href:?})).text();"),
        )
        .await;
        let bvh = mocapd::bvh::Bvh::parse(text.as_str().expect("text"), "download")
            .expect("the download parses");
        let name = href
            .split('?')
            .next()
            .and_then(|h| h.rsplit('/').next())
            .expect("name")
            .to_string();
        let on_disk = mocapd::bvh::Bvh::read_file(&takes.join(&name)).expect("the take file");
        assert_eq!(bvh.frame_count(), on_disk.frame_count());
        assert!(bvh.frame_count() > 30, "{}", bvh.frame_count());
        // Wait for the motion, then the character must have moved.
        until(
            &client,
            "the motion after the hold",
            Duration::from_secs(60),
            &format!(
                "return window.studio.lastFrame && window.studio.lastFrame.frame > {};",
                motion_start + 60
            ),
        )
        .await;
        let pose_after = eval(&client, "return window.studio.characterJointWorld();").await;
        let moved = pose_before
            .as_object()
            .expect("joints")
            .iter()
            .map(|(name, p)| {
                let q = &pose_after[name];
                (0..3)
                    .map(|i| (p[i].as_f64().unwrap_or(0.0) - q[i].as_f64().unwrap_or(0.0)).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max);
        assert!(moved > 5.0, "the character did not move: {moved:.1} cm");

        let page = client.screenshot().await.expect("screenshot");
        std::fs::create_dir_all(screenshot_path().parent().expect("folder")).expect("mkdir");
        std::fs::write(screenshot_path(), page).expect("write the screenshot");

        client.close().await.expect("close");
        (placed, target)
    });
    finish(&mut daemon);
    assert!(!takes_in(&takes).is_empty());

    // The track begins from the dropped points, as with an init.json.
    let lines: Vec<Value> = std::fs::read_to_string(&track)
        .expect("the 2D track")
        .lines()
        .map(|l| serde_json::from_str(l).expect("track line"))
        .collect();
    let first = &lines[0]["points"];
    for (name, p) in placed.as_object().expect("placed points") {
        let d = dist(xy(&first[name]), xy(p));
        assert!(
            d < 2.0,
            "{name}: the first frame is {d:.2} px from the dropped point"
        );
    }
    // And the correction: a later frame holds the dropped hand.
    let best = lines
        .iter()
        .map(|l| dist(xy(&l["points"]["RightHand"]), corrected))
        .fold(f64::INFINITY, f64::min);
    assert!(
        best < 2.0,
        "no frame holds the corrected hand ({best:.2} px)"
    );
}

/// The page's latency: the age of what it draws (wall clock from capture
/// to draw), over 25 s (`MOCAPD_LATENCY_S`, at most 60: the page keeps the
/// last 2000 ages) of a 30 fps replay, looped. A bench, not a test:
/// `cargo test --release --test it browser::latency -- --ignored --nocapture`.
#[test]
#[ignore = "a bench: run by hand, see the doc comment"]
fn latency() {
    if !browser_or_skip("latency") {
        return;
    }
    let _machine = whole_machine(Duration::from_secs(900));
    let seconds: u64 = std::env::var("MOCAPD_LATENCY_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(25)
        .clamp(20, 60);
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = recording_sized(
        dir.path(),
        900,
        "640x480",
        &["--start-pose", "t", "--hold-s", "20"],
    );
    let takes = dir.path().join("takes");
    let init = rec.join("init.json");
    let mut daemon = spawn_daemon_alone(
        &rec,
        &takes,
        &[
            "--init",
            init.to_str().expect("utf-8"),
            "--api",
            "127.0.0.1:0",
            "--loop",
        ],
    );
    let port = announced(&mut daemon).api;
    let driver = start_driver();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let ages = runtime.block_on(async {
        let client = open_browser(&driver).await;
        client
            .goto(&format!("http://127.0.0.1:{port}/"))
            .await
            .expect("the page loads");
        until(
            &client,
            "a live frame",
            Duration::from_secs(20),
            "return window.studio && window.studio.framesDrawn;",
        )
        .await;
        eval(
            &client,
            "window.studio.drawnAgesMs.length = 0; window.studio.drawnSinceSentMs.length = 0; return 0;",
        )
        .await;
        tokio::time::sleep(Duration::from_secs(seconds)).await;
        let ages = eval(
            &client,
            "const s = window.studio; return [s.drawnAgesMs, s.drawnSinceSentMs, s.render3dMs, s.quality3d];",
        )
        .await;
        client.close().await.expect("close");
        ages
    });
    // A looped replay never ends by itself.
    let stopped = std::process::Command::new("kill")
        .args(["-TERM", &daemon.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(stopped.success());
    finish(&mut daemon);
    let sorted = |v: &Value| {
        let mut ms: Vec<f64> = v
            .as_array()
            .expect("a list of ms")
            .iter()
            .filter_map(Value::as_f64)
            .collect();
        ms.sort_by(f64::total_cmp);
        ms
    };
    let at = |ms: &[f64], q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
    let quality = ages[3].as_str().unwrap_or("no WebGL").to_string();
    let [ages, since_sent, render] = [0, 1, 2].map(|k| sorted(&ages[k]));
    println!(
        "capture -> drawn over {seconds} s: {} frames drawn ({:.1} fps), p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        ages.len(),
        ages.len() as f64 / seconds as f64,
        at(&ages, 0.5),
        at(&ages, 0.99),
        at(&ages, 1.0)
    );
    println!(
        "of which the page's (sent -> drawn): p50 {:.1} ms, p99 {:.1} ms; 3D view ({}): {} renders kept, p50 {:.1} ms, max {:.1} ms",
        at(&since_sent, 0.5),
        at(&since_sent, 0.99),
        quality,
        render.len(),
        at(&render, 0.5),
        at(&render, 1.0)
    );
}
