//! Integration tests: replay capture source. Every input is written here,
//! in a tempdir: videos by OpenCV's VideoWriter, y4m by hand, images by
//! imwrite. Frame i shows a white column block at x = X0 + i·STEP, so the
//! decoded frame tells its own index.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mocapd::capture::{open_replay, CaptureError, Pacing, ReplayOptions, DEFAULT_FPS};
use mocapd::image::ImageBgr8;
use mocapd::pipeline::Source;
use opencv::core::{Mat, Rect, Scalar, Size, Vector, CV_8UC3};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc, videoio};

pub(crate) const WIDTH: i32 = 320;
pub(crate) const HEIGHT: i32 = 240;
const X0: i32 = 8;
const STEP: i32 = 8;
const BLOCK: i32 = 8;
/// Column brightness above which a column belongs to the block; codecs
/// blur the edges but keep the block near 255 and the background near 0.
const BLOCK_LEVEL: f64 = 128.0;

/// Frame `index` of a test input.
pub(crate) fn frame_mat(index: u32, width: i32, height: i32) -> Mat {
    let mut mat =
        Mat::new_rows_cols_with_default(height, width, CV_8UC3, Scalar::all(0.0)).expect("mat");
    let x = X0 + index as i32 * STEP;
    imgproc::rectangle(
        &mut mat,
        Rect::new(x, 0, BLOCK, height),
        Scalar::all(255.0),
        -1,
        imgproc::LINE_8,
        0,
    )
    .expect("rectangle");
    mat
}

/// The index a frame shows, from the centre of its bright columns.
pub(crate) fn index_of(image: &ImageBgr8) -> Option<u32> {
    let mut sum_x = 0.0;
    let mut bright = 0.0;
    for x in 0..image.width {
        let column: f64 = (0..image.height)
            .map(|y| f64::from(image.get(x, y)[1]))
            .sum::<f64>()
            / f64::from(image.height);
        if column > BLOCK_LEVEL {
            sum_x += f64::from(x);
            bright += 1.0;
        }
    }
    if bright == 0.0 {
        return None;
    }
    let centre = sum_x / bright;
    let index = (centre - f64::from(X0) - f64::from(BLOCK - 1) / 2.0) / f64::from(STEP);
    Some(index.round() as u32)
}

/// Writes `count` frames with the FFmpeg backend; `false` if this OpenCV
/// build cannot write that codec.
pub(crate) fn write_video(path: &Path, fourcc: [char; 4], fps: f64, count: u32) -> bool {
    let code =
        videoio::VideoWriter::fourcc(fourcc[0], fourcc[1], fourcc[2], fourcc[3]).expect("fourcc");
    let size = Size::new(WIDTH, HEIGHT);
    let Ok(mut writer) =
        videoio::VideoWriter::new_with_backend(path, videoio::CAP_FFMPEG, code, fps, size, true)
    else {
        return false;
    };
    if !writer.is_opened().unwrap_or(false) {
        return false;
    }
    for i in 0..count {
        writer
            .write(&frame_mat(i, WIDTH, HEIGHT))
            .expect("write frame");
    }
    writer.release().expect("close video");
    true
}

/// A y4m file (4:2:0), written by hand: the format is a text header and
/// raw planes, which is exactly OpenCV's I420 layout.
fn write_y4m(path: &Path, fps: u32, count: u32) {
    let mut bytes =
        format!("YUV4MPEG2 W{WIDTH} H{HEIGHT} F{fps}:1 Ip A1:1 C420jpeg\n").into_bytes();
    for i in 0..count {
        let mut yuv = Mat::default();
        imgproc::cvt_color(
            &frame_mat(i, WIDTH, HEIGHT),
            &mut yuv,
            imgproc::COLOR_BGR2YUV_I420,
            0,
        )
        .expect("to I420");
        bytes.extend_from_slice(b"FRAME\n");
        bytes.extend_from_slice(yuv.data_bytes().expect("bytes"));
    }
    std::fs::write(path, bytes).expect("write y4m");
}

/// Writes frames as `frame{i}.png` (unpadded, so name order ≠ frame order).
fn write_png_folder(dir: &Path, count: u32) {
    std::fs::create_dir_all(dir).expect("mkdir");
    for i in 0..count {
        let file = dir.join(format!("frame{i}.png"));
        assert!(
            imgcodecs::imwrite(&file, &frame_mat(i, WIDTH, HEIGHT), &Vector::new())
                .expect("imwrite")
        );
    }
}

fn fast() -> ReplayOptions {
    ReplayOptions::default()
}

/// Every frame of a replay, through the `Source` trait.
fn read_all(path: &Path, options: &ReplayOptions) -> Vec<(u64, f64, ImageBgr8)> {
    let mut source = open_replay(path, options).expect("opens");
    let mut frames = Vec::new();
    while let Some(item) = source.next().expect("reads") {
        frames.push((item.source_seq, item.frame_time_s, item.payload));
    }
    frames
}

fn assert_frames_in_order(frames: &[(u64, f64, ImageBgr8)], count: u32, fps: f64) {
    assert_eq!(frames.len(), count as usize);
    for (i, (seq, time_s, image)) in frames.iter().enumerate() {
        assert_eq!(*seq, i as u64);
        assert!(
            (time_s - i as f64 / fps).abs() < 1e-9,
            "time of {i}: {time_s}"
        );
        assert_eq!((image.width, image.height), (WIDTH as u32, HEIGHT as u32));
        assert_eq!(index_of(image), Some(i as u32), "frame {i}");
    }
}

fn check_video(path: &Path, fps: f64, count: u32) {
    let source = open_replay(path, &fast()).expect("opens");
    assert_eq!(source.frame_size(), (WIDTH as u32, HEIGHT as u32));
    assert!((source.fps() - fps).abs() < 1e-6, "fps {}", source.fps());
    assert_eq!(source.frame_count_hint(), Some(u64::from(count)));
    assert_frames_in_order(&read_all(path, &fast()), count, fps);
}

#[test]
fn mp4_mp4v_replays_every_frame_in_order() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("clip.mp4");
    assert!(write_video(&path, ['m', 'p', '4', 'v'], 25.0, 20));
    check_video(&path, 25.0, 20);
}

#[test]
fn mp4_h264_replays_every_frame_in_order() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("clip_h264.mp4");
    if !write_video(&path, ['a', 'v', 'c', '1'], 30.0, 20) {
        eprintln!("SKIPPED: this OpenCV/FFmpeg cannot write H.264 (avc1)");
        return;
    }
    check_video(&path, 30.0, 20);
}

#[test]
fn avi_mjpeg_replays_every_frame_in_order() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("clip.avi");
    assert!(write_video(&path, ['M', 'J', 'P', 'G'], 15.0, 20));
    check_video(&path, 15.0, 20);
}

#[test]
fn y4m_replays_every_frame_in_order() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("clip.y4m");
    write_y4m(&path, 24, 12);
    check_video(&path, 24.0, 12);
}

#[test]
fn image_folder_sorts_numerically_and_defaults_to_30_fps() {
    let dir = tempfile::tempdir().expect("tempdir");
    write_png_folder(dir.path(), 12);
    std::fs::write(dir.path().join("init.json"), "{}").expect("non-image file");
    let source = open_replay(dir.path(), &fast()).expect("opens");
    assert_eq!(source.fps(), DEFAULT_FPS);
    assert_eq!(source.frame_count_hint(), Some(12));
    assert_eq!(source.frame_size(), (WIDTH as u32, HEIGHT as u32));
    assert_frames_in_order(&read_all(dir.path(), &fast()), 12, DEFAULT_FPS);
}

#[test]
fn fps_override_sets_rate_and_media_time() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("clip.avi");
    assert!(write_video(&path, ['M', 'J', 'P', 'G'], 15.0, 6));
    let options = ReplayOptions {
        fps_override: Some(12.5),
        ..fast()
    };
    assert_eq!(open_replay(&path, &options).expect("opens").fps(), 12.5);
    assert_frames_in_order(&read_all(&path, &options), 6, 12.5);
    for bad in [0.0, -1.0, f64::NAN] {
        let options = ReplayOptions {
            fps_override: Some(bad),
            ..fast()
        };
        let err = open_replay(&path, &options).expect_err("bad fps");
        assert!(matches!(err, CaptureError::InvalidFps { .. }), "{err}");
    }
}

#[test]
fn loop_playback_restarts_and_keeps_counting() {
    let dir = tempfile::tempdir().expect("tempdir");
    let folder = dir.path().join("frames");
    write_png_folder(&folder, 5);
    let video = dir.path().join("clip.avi");
    assert!(write_video(&video, ['M', 'J', 'P', 'G'], 10.0, 5));
    for path in [&folder, &video] {
        let options = ReplayOptions {
            loop_playback: true,
            ..fast()
        };
        let mut source = open_replay(path, &options).expect("opens");
        for i in 0..12u64 {
            let item = source.next().expect("reads").expect("loops forever");
            assert_eq!(item.source_seq, i);
            assert_eq!(
                index_of(&item.payload),
                Some((i % 5) as u32),
                "{path:?} {i}"
            );
        }
    }
}

#[test]
fn realtime_pacing_takes_the_file_duration() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("clip.avi");
    assert!(write_video(&path, ['M', 'J', 'P', 'G'], 30.0, 30));
    let options = ReplayOptions {
        pacing: Pacing::Realtime,
        ..fast()
    };
    let started = Instant::now();
    let frames = read_all(&path, &options);
    let elapsed = started.elapsed();
    assert_eq!(frames.len(), 30);
    // Frame 29 is due 29/30 s after frame 0; only a loose lower bound.
    assert!(elapsed >= Duration::from_millis(800), "{elapsed:?}");
}

fn names(err: &CaptureError, path: &Path) -> bool {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("?");
    err.to_string().contains(name)
}

#[test]
fn missing_input_is_named() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("nope.mp4");
    let err = open_replay(&path, &fast()).expect_err("missing");
    assert!(matches!(err, CaptureError::Missing { .. }), "{err}");
    assert!(names(&err, &path), "{err}");
}

#[test]
fn text_file_renamed_mp4_is_not_a_video() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, text) in [
        ("notes.mp4", "this is not a video\n".repeat(50)),
        ("empty.mp4", String::new()),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).expect("write");
        let err = open_replay(&path, &fast()).expect_err("not a video");
        assert!(
            matches!(
                err,
                CaptureError::NotVideo { .. } | CaptureError::ZeroFrames { .. }
            ),
            "{err}"
        );
        assert!(names(&err, &path), "{err}");
    }
}

#[test]
fn video_without_frames_is_refused_naming_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("none.avi");
    assert!(write_video(&path, ['M', 'J', 'P', 'G'], 30.0, 0));
    let err = open_replay(&path, &fast()).expect_err("no frames");
    assert!(
        matches!(
            err,
            CaptureError::ZeroFrames { .. } | CaptureError::NotVideo { .. }
        ),
        "{err}"
    );
    assert!(names(&err, &path), "{err}");
}

#[test]
fn empty_folder_has_zero_frames() {
    let dir = tempfile::tempdir().expect("tempdir");
    let err = open_replay(dir.path(), &fast()).expect_err("empty");
    assert!(matches!(err, CaptureError::ZeroFrames { .. }), "{err}");
    assert!(names(&err, dir.path()), "{err}");
}

#[test]
fn image_of_another_size_mid_folder_is_named() {
    let dir = tempfile::tempdir().expect("tempdir");
    write_png_folder(dir.path(), 4);
    let odd: PathBuf = dir.path().join("frame4.png");
    assert!(
        imgcodecs::imwrite(&odd, &frame_mat(4, WIDTH / 2, HEIGHT), &Vector::new())
            .expect("imwrite")
    );
    let mut source = open_replay(dir.path(), &fast()).expect("opens");
    for _ in 0..4 {
        source.next_frame().expect("same size").expect("a frame");
    }
    let err = source.next_frame().expect_err("size change");
    match &err {
        CaptureError::FrameSizeChanged {
            frame,
            found_width,
            width,
            ..
        } => assert_eq!(
            (*frame, *found_width, *width),
            (4, WIDTH as u32 / 2, WIDTH as u32)
        ),
        other => panic!("expected FrameSizeChanged, got {other}"),
    }
    assert!(names(&err, &odd), "{err}");
}

#[test]
fn undecodable_image_in_folder_is_named() {
    let dir = tempfile::tempdir().expect("tempdir");
    write_png_folder(dir.path(), 2);
    let broken = dir.path().join("frame2.png");
    std::fs::write(&broken, b"not a png").expect("write");
    let mut source = open_replay(dir.path(), &fast()).expect("opens");
    source.next_frame().expect("frame 0");
    source.next_frame().expect("frame 1");
    let err = source.next_frame().expect_err("broken image");
    assert!(matches!(err, CaptureError::BadImage { .. }), "{err}");
    assert!(names(&err, &broken), "{err}");
}

#[test]
fn truncated_video_is_a_decode_error_mid_stream() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("cut.avi");
    assert!(write_video(&path, ['M', 'J', 'P', 'G'], 30.0, 30));
    let bytes = std::fs::read(&path).expect("read");
    std::fs::write(&path, &bytes[..bytes.len() / 2]).expect("truncate");
    let mut source = open_replay(&path, &fast()).expect("the header is intact");
    let mut read = 0;
    let err = loop {
        match source.next_frame() {
            Ok(Some(_)) => read += 1,
            Ok(None) => panic!("a half file ended cleanly after {read} frames"),
            Err(e) => break e,
        }
    };
    assert!(read > 0 && read < 30, "{read}");
    assert!(matches!(err, CaptureError::Decode { .. }), "{err}");
    assert!(names(&err, &path), "{err}");
}

/// Measurement, not a check of speed: run with
/// `cargo test --test it capture::measure -- --ignored --nocapture`.
#[test]
#[ignore = "measurement; prints figures"]
fn measure_replay_decode_rate() {
    const FRAMES: u32 = 150;
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, fourcc) in [
        ("h264.mp4", ['a', 'v', 'c', '1']),
        ("mjpeg.avi", ['M', 'J', 'P', 'G']),
    ] {
        let path = dir.path().join(name);
        let code = videoio::VideoWriter::fourcc(fourcc[0], fourcc[1], fourcc[2], fourcc[3])
            .expect("fourcc");
        let size = Size::new(640, 480);
        let mut writer = videoio::VideoWriter::new_with_backend(
            &path,
            videoio::CAP_FFMPEG,
            code,
            30.0,
            size,
            true,
        )
        .expect("writer");
        if !writer.is_opened().unwrap_or(false) {
            eprintln!("SKIPPED: cannot write {name}");
            continue;
        }
        for i in 0..FRAMES {
            writer.write(&frame_mat(i % 60, 640, 480)).expect("write");
        }
        writer.release().expect("close");
        let started = Instant::now();
        let frames = read_all(&path, &fast());
        let elapsed = started.elapsed();
        assert_eq!(frames.len(), FRAMES as usize);
        println!(
            "{name} 640x480: {FRAMES} frames decoded to ImageBgr8 in {:.0} ms = {:.0} fps",
            elapsed.as_secs_f64() * 1e3,
            f64::from(FRAMES) / elapsed.as_secs_f64()
        );
    }
}

// ---- Live cameras ----

/// Reads a few frames from the first `/dev/video*` capture camera, where
/// the machine has one.
#[cfg(target_os = "linux")]
#[test]
fn first_v4l2_camera_delivers_bgr_frames() {
    use mocapd::capture::live::{open_live, FormatRequest, LiveOptions};
    use mocapd::capture::v4l2::{list_devices, V4l2Opener};
    use mocapd::capture::FrameSource;
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    const FRAMES: usize = 5;
    let cameras = list_devices();
    let Some(camera) = cameras.first() else {
        eprintln!("SKIPPED: no /dev/video* camera on this machine");
        return;
    };
    let request = FormatRequest {
        width: 640,
        height: 480,
        fps: 30.0,
        format: None,
    };
    let opener = V4l2Opener {
        path: camera.path.clone(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let mut source =
        open_live(opener, LiveOptions::new(request, None), stop).expect("the camera opens");
    let (width, height) = source.frame_size();
    assert!(width > 0 && height > 0 && source.fps() > 0.0);
    let mut last_time_s = -1.0;
    for expected in 0..FRAMES as u64 {
        let frame = source
            .next()
            .expect("no capture error")
            .expect("a camera does not end");
        assert_eq!(frame.source_seq, expected);
        assert!(frame.frame_time_s > last_time_s);
        last_time_s = frame.frame_time_s;
        assert_eq!((frame.payload.width, frame.payload.height), (width, height));
        assert_eq!(frame.payload.data.len(), (width * height * 3) as usize);
    }
    eprintln!(
        "{}: {FRAMES} frames, {:?}",
        source.describe(),
        source.counters().snapshot()
    );
}

#[test]
fn devices_lists_cameras_or_says_there_are_none() {
    let out = crate::util::mocapd(&["devices"]);
    assert!(out.status.success(), "{}", crate::util::stderr_of(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    let has_camera = text.lines().any(|l| l.starts_with("/dev/video"));
    assert!(
        has_camera || text.trim() == "no cameras found (looked at /dev/video*)",
        "{text}"
    );
}

#[test]
fn a_missing_camera_is_an_error_naming_it() {
    let dir = tempfile::tempdir().expect("tmp");
    let init = dir.path().join("init.json");
    let out = crate::util::mocapd(&[
        "run",
        "--source",
        "v4l2:/dev/video-mocapd-absent",
        "--init",
        init.to_str().expect("utf-8 path"),
        "--record",
        dir.path().to_str().expect("utf-8 path"),
    ]);
    assert!(!out.status.success());
    let err = crate::util::stderr_of(&out);
    assert!(
        err.contains("/dev/video-mocapd-absent") && err.contains("cannot open"),
        "{err}"
    );
}

#[test]
fn init_api_without_the_api_and_an_unknown_scheme_are_usage_errors() {
    // `--init api` waits for POST /init: with the API off there is no way
    // to start tracking (checked before the camera is opened).
    let out = crate::util::mocapd(&[
        "run",
        "--source",
        "v4l2:/dev/video0",
        "--init",
        "api",
        "--no-api",
    ]);
    assert!(!out.status.success());
    let err = crate::util::stderr_of(&out);
    assert!(
        err.contains("--init api") && err.contains("POST /init") && err.contains("--no-api"),
        "{err}"
    );

    let out = crate::util::mocapd(&["run", "--source", "rtsp://cam/stream"]);
    assert!(!out.status.success());
    let err = crate::util::stderr_of(&out);
    assert!(
        err.contains("rtsp://cam/stream") && err.contains("unknown source"),
        "{err}"
    );

    let out = crate::util::mocapd(&["run", "--source", "nokhwa:front", "--init", "x.json"]);
    assert!(!out.status.success());
    assert!(crate::util::stderr_of(&out).contains("nokhwa:front"));
}

/// What converting a camera frame to BGR costs in the capture thread at
/// 640×480: YUYV through cvtColor, MJPEG through imdecode.
/// `cargo test --release --test it capture::measure_camera -- --ignored --nocapture`.
#[test]
#[ignore = "measurement; prints figures"]
fn measure_camera_conversion_rate() {
    use mocapd::capture::live::{mjpeg_to_bgr, yuyv_to_bgr};
    const FRAMES: u32 = 300;
    // A textured frame (gradients plus noise from a small LCG), so that
    // the JPEG is webcam-sized rather than a few kB of flat colour.
    let mut state = 12345u32;
    let textured: Vec<u8> = (0..640 * 480 * 3)
        .map(|i: u32| {
            state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let (x, y) = ((i / 3) % 640, (i / 3) / 640);
            ((x / 3 + y / 2 + (i % 3) * 40) as u8).wrapping_add((state >> 27) as u8)
        })
        .collect();
    let bgr = Mat::new_rows_cols_with_data::<u8>(480, 640 * 3, &textured)
        .expect("wrap")
        .reshape(3, 480)
        .expect("reshape")
        .try_clone()
        .expect("clone");
    let mut jpeg = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[imgcodecs::IMWRITE_JPEG_QUALITY, 80]);
    imgcodecs::imencode(".jpg", &bgr, &mut jpeg, &params).expect("encode");
    let jpeg = jpeg.to_vec();
    // A mid-grey YUYV frame with a luma ramp, the size a webcam sends.
    let yuyv: Vec<u8> = (0..640 * 480)
        .flat_map(|i| [(i % 220 + 16) as u8, 128])
        .collect();
    let started = Instant::now();
    for _ in 0..FRAMES {
        yuyv_to_bgr(&yuyv, 640, 480, 0).expect("yuyv");
    }
    let yuyv_ms = started.elapsed().as_secs_f64() * 1e3 / f64::from(FRAMES);
    let started = Instant::now();
    for _ in 0..FRAMES {
        mjpeg_to_bgr(&jpeg).expect("mjpeg");
    }
    let mjpeg_ms = started.elapsed().as_secs_f64() * 1e3 / f64::from(FRAMES);
    println!(
        "640x480 to BGR: YUYV {yuyv_ms:.3} ms/frame, MJPEG ({} kB) {mjpeg_ms:.3} ms/frame",
        jpeg.len() / 1024
    );
}
