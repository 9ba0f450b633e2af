//! Replay of a recorded video file or a folder of numbered images as a
//! stand-in camera.

use std::path::{Path, PathBuf};

use opencv::core::{Mat, Vec3b, CV_8UC3};
use opencv::prelude::*;
use opencv::{imgcodecs, videoio};

use super::error::CaptureError;
use super::folder::list_frames;
use super::libav::LibavReader;
use super::pacing::{Pacer, Pacing};
use super::scale::{jpeg_to_work, mat_to_work};
use crate::image::{ImageBgr8, WorkScale, WorkingSize};
use crate::pipeline::{Source, Sourced, StageError};

/// Frame rate assumed for an image folder without `fps_override`, and for a
/// video whose container states none: the common webcam rate.
pub const DEFAULT_FPS: f64 = 30.0;

/// OpenCV's FFmpeg frame count is the container's (exact for mp4 and avi)
/// or, where the container has none (mkv, webm), duration × rate rounded,
/// which can be off by a frame or two. A stream that ends within this slack
/// of the count is a normal end; one that ends earlier is a decode error (a
/// truncated or damaged file).
const FRAME_COUNT_SLACK_FRAMES: u64 = 2;

/// The slack also grows with the length, 1 % of the count, for long
/// variable-rate recordings whose duration × rate estimate drifts.
const FRAME_COUNT_SLACK_FRACTION: f64 = 0.01;

/// How to replay.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReplayOptions {
    /// Frame rate to use instead of the container's (required-ish for an
    /// image folder, which has none: [`DEFAULT_FPS`] otherwise, with a
    /// warning).
    pub fps_override: Option<f64>,
    /// Realtime (like a camera) or as fast as possible.
    pub pacing: Pacing,
    /// Start again at the first frame after the last one, forever. The
    /// numbering goes on across passes (pass × frame count + index), so
    /// media time never goes back.
    pub loop_playback: bool,
    /// Frames are decoded or scaled to this size (`capture.working_width`
    /// and `working_height`), see [`WorkScale::for_input`].
    pub working: WorkingSize,
}

/// OpenCV's FFmpeg reader hands over the compressed packets instead of
/// decoded frames with this `CAP_PROP_FORMAT` value (its "raw mode").
const CAP_FORMAT_RAW_PACKETS: f64 = -1.0;

enum Reader {
    Video {
        capture: videoio::VideoCapture,
        /// An MJPEG stream read as its JPEG packets, each decoded at the
        /// working size by libjpeg's DCT scaling.
        raw_jpeg: bool,
    },
    /// A scaled video other than MJPEG: libav, scaling inside the colour
    /// conversion.
    Libav(Box<LibavReader>),
    Folder {
        files: Vec<PathBuf>,
        /// Index in `files` of the next image to read.
        next: usize,
    },
}

/// A replayed file or image folder, yielding BGR frames.
pub struct ReplaySource {
    path: PathBuf,
    reader: Reader,
    fps: f64,
    /// The input's size and the size frames are delivered at.
    scale: WorkScale,
    frame_count_hint: Option<u64>,
    options: ReplayOptions,
    pacer: Pacer,
    /// The first frame, read at open to validate the input.
    pending: Option<ImageBgr8>,
    /// Frames read in the current pass.
    read_in_pass: u64,
    /// Frames emitted so far, over all passes: the next source sequence.
    emitted: u64,
}

impl std::fmt::Debug for ReplaySource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReplaySource")
            .field("path", &self.path)
            .field("fps", &self.fps)
            .field("scale", &self.scale)
            .field("frame_count_hint", &self.frame_count_hint)
            .field("options", &self.options)
            .field("emitted", &self.emitted)
            .finish()
    }
}

/// Opens a video file (anything OpenCV's FFmpeg backend reads: mp4/H.264,
/// avi/MJPEG, y4m, …) or a folder of numbered png/jpg/bmp images. The
/// first frame is decoded here, so a file that is not a video or has no
/// frames fails now rather than mid-run.
pub fn open_replay(
    path: impl AsRef<Path>,
    options: &ReplayOptions,
) -> Result<ReplaySource, CaptureError> {
    let path = path.as_ref();
    if let Some(fps) = options.fps_override {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(CaptureError::InvalidFps { fps });
        }
    }
    let metadata = std::fs::metadata(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => CaptureError::Missing {
            path: path.to_path_buf(),
        },
        _ => CaptureError::Unreadable {
            path: path.to_path_buf(),
            source,
        },
    })?;
    let (reader, container_fps, frame_count_hint, input_size) = if metadata.is_dir() {
        open_folder(path)?
    } else {
        open_video(path, options.working)?
    };
    let fps = choose_fps(path, options.fps_override, container_fps);
    let mut source = ReplaySource {
        path: path.to_path_buf(),
        reader,
        fps,
        // Until the first frame has fixed the size (a folder's, or a
        // video whose container states none).
        scale: WorkScale::for_input(input_size, options.working),
        frame_count_hint,
        options: options.clone(),
        pacer: Pacer::new(fps),
        pending: None,
        read_in_pass: 0,
        emitted: 0,
    };
    let first = source.read_raw()?.ok_or_else(|| CaptureError::ZeroFrames {
        path: path.to_path_buf(),
    })?;
    if input_size == (0, 0) {
        // A folder: the first image's size is the input's; it is scaled
        // here like every later one.
        let scale = WorkScale::for_input((first.width, first.height), options.working);
        source.scale = scale;
        source.pending =
            Some(scale_image(&first, &scale).map_err(|reason| source.decode_error(reason))?);
    } else {
        source.pending = Some(first);
    }
    Ok(source)
}

fn choose_fps(path: &Path, fps_override: Option<f64>, container_fps: Option<f64>) -> f64 {
    match (fps_override, container_fps) {
        (Some(fps), _) => fps,
        (None, Some(fps)) => fps,
        (None, None) => {
            tracing::warn!(
                path = %path.display(),
                "no frame rate in the input and no fps override: assuming {DEFAULT_FPS} fps"
            );
            DEFAULT_FPS
        }
    }
}

/// The reader, the frame rate and count when known, and the input's size
/// ((0, 0) until the first frame for a folder).
type Opened = (Reader, Option<f64>, Option<u64>, (u32, u32));

fn open_video(path: &Path, working: WorkingSize) -> Result<Opened, CaptureError> {
    let (capture, fps, count, size, raw_jpeg) = open_capture(path, working)?;
    let scale = WorkScale::for_input(size, working);
    if !scale.is_identity() && !raw_jpeg {
        match LibavReader::open(path, Some(scale.work_size)) {
            Ok(reader) => return Ok((Reader::Libav(Box::new(reader)), fps, count, size)),
            // OpenCV opened it: read it there and resize.
            Err(reason) => tracing::debug!(
                path = %path.display(),
                "libav refused the file, OpenCV reads it: {reason}"
            ),
        }
    }
    Ok((Reader::Video { capture, raw_jpeg }, fps, count, size))
}

/// An opened video: the reader, its frame rate and frame count where the
/// container states them, its frame size, and whether it is read as JPEG
/// packets.
type OpenedCapture = (
    videoio::VideoCapture,
    Option<f64>,
    Option<u64>,
    (u32, u32),
    bool,
);

/// Opens a video with the FFmpeg backend, as JPEG packets when it is an
/// MJPEG stream to be scaled to `working`.
fn open_capture(path: &Path, working: WorkingSize) -> Result<OpenedCapture, CaptureError> {
    // Tell "cannot read the file" (permissions) from "not a video".
    std::fs::File::open(path).map_err(|source| CaptureError::Unreadable {
        path: path.to_path_buf(),
        source,
    })?;
    let not_video = || CaptureError::NotVideo {
        path: path.to_path_buf(),
    };
    let capture = videoio::VideoCapture::from_file(path, videoio::CAP_FFMPEG).map_err(|e| {
        tracing::debug!(path = %path.display(), "OpenCV refused the file: {e}");
        not_video()
    })?;
    if !capture.is_opened().unwrap_or(false) {
        return Err(not_video());
    }
    let fps = capture
        .get(videoio::CAP_PROP_FPS)
        .ok()
        .filter(|f| f.is_finite() && *f > 0.0);
    let count = capture
        .get(videoio::CAP_PROP_FRAME_COUNT)
        .ok()
        .filter(|c| c.is_finite() && *c >= 1.0)
        .map(|c| c.round() as u64);
    let dimension = |prop| {
        capture
            .get(prop)
            .ok()
            .filter(|v| v.is_finite() && *v >= 1.0)
            .map_or(0, |v| v.round() as u32)
    };
    let size = (
        dimension(videoio::CAP_PROP_FRAME_WIDTH),
        dimension(videoio::CAP_PROP_FRAME_HEIGHT),
    );
    let scaled = !WorkScale::for_input(size, working).is_identity();
    let mut capture = capture;
    let raw_jpeg = scaled
        && is_mjpeg(&capture)
        && capture
            .set(videoio::CAP_PROP_FORMAT, CAP_FORMAT_RAW_PACKETS)
            .unwrap_or(false);
    Ok((capture, fps, count, size, raw_jpeg))
}

/// Whether the video stream is Motion JPEG (each packet one JPEG image).
fn is_mjpeg(capture: &videoio::VideoCapture) -> bool {
    let Ok(code) = capture.get(videoio::CAP_PROP_FOURCC) else {
        return false;
    };
    let bytes = (code as u32).to_le_bytes();
    matches!(
        &bytes,
        b"MJPG" | b"mjpg" | b"MJPA" | b"AVRn" | b"jpeg" | b"JPEG"
    )
}

fn open_folder(path: &Path) -> Result<Opened, CaptureError> {
    let files = list_frames(path)?;
    let count = files.len() as u64;
    Ok((Reader::Folder { files, next: 0 }, None, Some(count), (0, 0)))
}

/// A full-size frame at `scale`'s working size (itself when not scaled).
fn scale_image(image: &ImageBgr8, scale: &WorkScale) -> Result<ImageBgr8, String> {
    if scale.is_identity() {
        return Ok(image.clone());
    }
    let mat = Mat::new_rows_cols_with_bytes::<opencv::core::Vec3b>(
        image.height as i32,
        image.width as i32,
        &image.data,
    )
    .map_err(|e| format!("wrap frame: {e}"))?;
    mat_to_work(&mat, scale.work_size)
}

/// Copies an 8-bit BGR `Mat` into an [`ImageBgr8`].
pub(crate) fn image_from_mat(mat: &impl MatTraitConst) -> Result<ImageBgr8, String> {
    if mat.typ() != CV_8UC3 {
        return Err(format!(
            "expected 8-bit BGR pixels, got OpenCV type {}",
            mat.typ()
        ));
    }
    let (width, height) = match (u32::try_from(mat.cols()), u32::try_from(mat.rows())) {
        (Ok(w), Ok(h)) => (w, h),
        _ => return Err("negative frame size".to_string()),
    };
    let data = if mat.is_continuous() {
        mat.data_bytes().map_err(|e| e.to_string())?.to_vec()
    } else {
        let packed = mat.try_clone().map_err(|e| e.to_string())?;
        packed.data_bytes().map_err(|e| e.to_string())?.to_vec()
    };
    Ok(ImageBgr8 {
        width,
        height,
        data,
    })
}

/// What [`read_in_place`] got.
enum ReadInPlace {
    /// The frame is in the buffer given.
    Done,
    /// A frame of another size or type than announced, in OpenCV's own
    /// buffer.
    Other(Mat),
    /// No more frames.
    End,
}

/// Reads the next frame straight into `frame`'s buffer: OpenCV copies its
/// decoded frame into an output of the right size and type in place, which
/// saves a second copy of every frame and its allocation (the take is
/// byte-identical; callgrind counts 0.1 % fewer instructions, the saving
/// is memory traffic).
fn read_in_place(
    capture: &mut videoio::VideoCapture,
    frame: &mut ImageBgr8,
) -> Result<ReadInPlace, String> {
    let buffer = frame.data.as_ptr();
    let (width, height) = (frame.width as i32, frame.height as i32);
    let mut out = Mat::new_rows_cols_with_bytes_mut::<Vec3b>(height, width, &mut frame.data)
        .map_err(|e| format!("wrap BGR image: {e}"))?;
    match capture.read(&mut out) {
        Ok(true) if !out.empty() => {
            if out.data() == buffer {
                Ok(ReadInPlace::Done)
            } else {
                out.try_clone()
                    .map(ReadInPlace::Other)
                    .map_err(|e| e.to_string())
            }
        }
        Ok(_) => Ok(ReadInPlace::End),
        Err(e) => Err(e.to_string()),
    }
}

/// Frames a stream may end short of its announced count without being
/// called damaged.
fn frame_count_slack(count: u64) -> u64 {
    FRAME_COUNT_SLACK_FRAMES.max((count as f64 * FRAME_COUNT_SLACK_FRACTION).ceil() as u64)
}

impl ReplaySource {
    /// The frame rate used for pacing and media time (override, container,
    /// or [`DEFAULT_FPS`]).
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Width and height of the frames delivered, in pixels (the working
    /// size; every input frame must have the first one's size).
    pub fn frame_size(&self) -> (u32, u32) {
        self.scale.work_size
    }

    /// The input's size and the working size.
    pub fn scale(&self) -> WorkScale {
        self.scale
    }

    /// Frames in one pass, as the container states it (exact for an image
    /// folder, an estimate for some video containers); `None` if unknown.
    pub fn frame_count_hint(&self) -> Option<u64> {
        self.frame_count_hint
    }

    /// The input's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether frames are paced in real time, like a camera.
    pub fn is_realtime(&self) -> bool {
        self.options.pacing == Pacing::Realtime
    }

    fn decode_error(&self, reason: impl Into<String>) -> CaptureError {
        CaptureError::Decode {
            path: self.path.clone(),
            frame: self.read_in_pass,
            reason: reason.into(),
        }
    }

    /// Reads the next frame of the current pass, checking its size
    /// against the input's, at the working size.
    fn read_raw(&mut self) -> Result<Option<ImageBgr8>, CaptureError> {
        let scale = self.scale;
        let frame = match &mut self.reader {
            Reader::Video {
                capture,
                raw_jpeg: false,
            } if scale.is_identity() && scale.input_size.0 > 0 && scale.input_size.1 > 0 => {
                let (width, height) = scale.input_size;
                let mut frame = ImageBgr8::new(width, height);
                match read_in_place(capture, &mut frame) {
                    Ok(ReadInPlace::Done) => Some(frame),
                    Ok(ReadInPlace::Other(mat)) => {
                        self.check_mat_size(&mat)?;
                        Some(image_from_mat(&mat).map_err(|r| self.decode_error(r))?)
                    }
                    Ok(ReadInPlace::End) => {
                        self.check_early_end()?;
                        None
                    }
                    Err(reason) => return Err(self.decode_error(reason)),
                }
            }
            Reader::Video { capture, raw_jpeg } => {
                let raw_jpeg = *raw_jpeg;
                let mut mat = Mat::default();
                let got = capture.read(&mut mat);
                match got {
                    Ok(true) if !mat.empty() => {
                        let frame = if raw_jpeg {
                            let packet = mat
                                .data_bytes()
                                .map_err(|e| self.decode_error(e.to_string()))?;
                            jpeg_to_work(packet, &scale)
                        } else {
                            self.check_mat_size(&mat)?;
                            mat_to_work(&mat, scale.work_size)
                        };
                        Some(frame.map_err(|reason| self.decode_error(reason))?)
                    }
                    Ok(_) => {
                        self.check_early_end()?;
                        None
                    }
                    Err(e) => return Err(self.decode_error(e.to_string())),
                }
            }
            Reader::Libav(reader) => match reader.next_frame() {
                Ok(Some(frame)) => Some(frame),
                Ok(None) => {
                    self.check_early_end()?;
                    None
                }
                Err(reason) => return Err(self.decode_error(reason)),
            },
            Reader::Folder { files, next } => {
                let Some(file) = files.get(*next).cloned() else {
                    return Ok(None);
                };
                *next += 1;
                let image = read_image(&file)?;
                self.check_size(&image)?;
                Some(scale_image(&image, &scale).map_err(|reason| self.decode_error(reason))?)
            }
        };
        let Some(frame) = frame else { return Ok(None) };
        self.read_in_pass += 1;
        Ok(Some(frame))
    }

    fn check_mat_size(&self, mat: &impl MatTraitConst) -> Result<(), CaptureError> {
        let (width, height) = (mat.cols().max(0) as u32, mat.rows().max(0) as u32);
        self.check_size(&ImageBgr8 {
            width,
            height,
            data: Vec::new(),
        })
    }

    fn check_early_end(&self) -> Result<(), CaptureError> {
        match self.frame_count_hint {
            Some(count) if self.read_in_pass + frame_count_slack(count) < count => Err(self
                .decode_error(format!(
                    "the stream ended after {} of the {count} frames its header announces \
                     (truncated or damaged file)",
                    self.read_in_pass
                ))),
            _ => Ok(()),
        }
    }

    /// The input frame `frame` (full size) against the input's size.
    fn check_size(&self, frame: &ImageBgr8) -> Result<(), CaptureError> {
        let (width, height) = self.scale.input_size;
        // (0, 0) until the first frame has fixed the size.
        if (width, height) == (0, 0) || (frame.width, frame.height) == (width, height) {
            return Ok(());
        }
        let path = match &self.reader {
            Reader::Folder { files, next } => files
                .get(next.saturating_sub(1))
                .cloned()
                .unwrap_or_else(|| self.path.clone()),
            Reader::Video { .. } | Reader::Libav(_) => self.path.clone(),
        };
        Err(CaptureError::FrameSizeChanged {
            path,
            frame: self.read_in_pass,
            width,
            height,
            found_width: frame.width,
            found_height: frame.height,
        })
    }

    /// Back to the first frame for the next pass.
    fn rewind(&mut self) -> Result<(), CaptureError> {
        match &mut self.reader {
            Reader::Video { capture, raw_jpeg } => {
                // Reopening is reliable where seeking to frame 0 is not for
                // every container.
                let (reopened, _, _, _, raw) = open_capture(&self.path, self.options.working)?;
                *capture = reopened;
                *raw_jpeg = raw;
            }
            Reader::Libav(reader) => {
                match LibavReader::open(&self.path, Some(self.scale.work_size)) {
                    Ok(reopened) => **reader = reopened,
                    Err(reason) => {
                        return Err(CaptureError::Decode {
                            path: self.path.clone(),
                            frame: 0,
                            reason,
                        })
                    }
                }
            }
            Reader::Folder { next, .. } => *next = 0,
        }
        self.read_in_pass = 0;
        Ok(())
    }

    /// The next frame and its source sequence number, paced as configured;
    /// `None` at the end of input.
    pub fn next_frame(&mut self) -> Result<Option<(u64, ImageBgr8)>, CaptureError> {
        let frame = match self.pending.take() {
            Some(first) => Some(first),
            None => match self.read_raw()? {
                Some(frame) => Some(frame),
                None if self.options.loop_playback => {
                    self.rewind()?;
                    // A pass of zero frames would loop forever.
                    Some(self.read_raw()?.ok_or_else(|| CaptureError::ZeroFrames {
                        path: self.path.clone(),
                    })?)
                }
                None => None,
            },
        };
        let Some(frame) = frame else { return Ok(None) };
        let seq = self.emitted;
        if self.options.pacing == Pacing::Realtime {
            self.pacer.wait_for(seq);
        }
        self.emitted += 1;
        Ok(Some((seq, frame)))
    }
}

fn read_image(file: &Path) -> Result<ImageBgr8, CaptureError> {
    let bad = || CaptureError::BadImage {
        path: file.to_path_buf(),
    };
    let mat = imgcodecs::imread(file, imgcodecs::IMREAD_COLOR).map_err(|_| bad())?;
    if mat.empty() {
        return Err(bad());
    }
    image_from_mat(&mat).map_err(|_| bad())
}

impl Source for ReplaySource {
    type Out = ImageBgr8;

    /// Every capture error mid-stream is fatal: a damaged file or a
    /// resized image does not get better on the next frame.
    fn next(&mut self) -> Result<Option<Sourced<ImageBgr8>>, StageError> {
        let fps = self.fps;
        Ok(self
            .next_frame()
            .map_err(StageError::fatal)?
            .map(|(seq, payload)| Sourced {
                source_seq: seq,
                frame_time_s: seq as f64 / fps,
                arrived: None,
                payload,
            }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_count_slack_is_two_frames_or_one_percent() {
        assert_eq!(frame_count_slack(10), 2);
        assert_eq!(frame_count_slack(200), 2);
        assert_eq!(frame_count_slack(1000), 10);
        assert_eq!(frame_count_slack(1001), 11);
    }

    #[test]
    fn explicit_fps_wins_then_container_then_default() {
        let p = Path::new("x.mp4");
        assert_eq!(choose_fps(p, Some(12.0), Some(25.0)), 12.0);
        assert_eq!(choose_fps(p, None, Some(25.0)), 25.0);
        assert_eq!(choose_fps(p, None, None), DEFAULT_FPS);
    }
}
