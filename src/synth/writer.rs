//! Output files of a synthetic recording. OpenCV stays in here.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

use opencv::core::{Mat, Scalar, Vector, CV_8UC1};
use opencv::prelude::MatTraitManual;

use super::{SynthError, TruthLine};
use crate::output::VideoFileWriter;

pub const VIDEO_FILE: &str = "video.mp4";
pub const INIT_FILE: &str = "init.json";
pub const TRUTH_FILE: &str = "truth.jsonl";
pub const MASK_DIR: &str = "masks";
pub const LABEL_DIR: &str = "labels";
pub const REPORT_FILE: &str = "synth.json";

fn write_error(path: &Path, message: impl std::fmt::Display) -> SynthError {
    SynthError::Write {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// Writes `text` to `path`.
pub fn write_text(path: &Path, text: &str) -> Result<(), SynthError> {
    std::fs::write(path, text).map_err(|e| write_error(path, e))
}

/// The program that encodes at a chosen H.264 quality (OpenCV's writer
/// has no quality setting).
const FFMPEG: &str = "ffmpeg";

/// The video encoder of a recording.
enum Video {
    /// OpenCV's writer, at its own quality.
    OpenCv(VideoFileWriter),
    /// The ffmpeg program's libx264 at a constant rate factor, fed raw BGR
    /// frames on its standard input.
    Ffmpeg { child: Child, stdin: ChildStdin },
}

impl Video {
    /// Starts `ffmpeg` writing `path` at `crf`.
    fn ffmpeg(
        path: &Path,
        width: u32,
        height: u32,
        fps: f64,
        crf: u8,
    ) -> Result<Video, SynthError> {
        let mut child = Command::new(FFMPEG)
            .args([
                "-y",
                "-loglevel",
                "error",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "bgr24",
            ])
            .args(["-s", &format!("{width}x{height}"), "-r", &fps.to_string()])
            .args(["-i", "-", "-c:v", "libx264", "-preset", "medium"])
            .args(["-crf", &crf.to_string(), "-pix_fmt", "yuv420p"])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                write_error(
                    path,
                    format!("synth option crf needs the {FFMPEG} program (with libx264): {e}"),
                )
            })?;
        let stdin = child
            .stdin
            .take()
            .ok_or_else(|| write_error(path, format!("{FFMPEG} has no standard input")))?;
        Ok(Video::Ffmpeg { child, stdin })
    }
}

/// Open output files of one recording.
pub struct Outputs {
    dir: PathBuf,
    video: Video,
    codec: String,
    mask: Mat,
    truth: BufWriter<File>,
}

impl std::fmt::Debug for Outputs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Outputs({}, {})", self.dir.display(), self.codec)
    }
}

impl Outputs {
    /// Creates the directory, the video (with `crf`, ffmpeg's libx264 at
    /// that quality; else OpenCV's first codec that opens) and the truth
    /// file.
    pub fn create(
        dir: &Path,
        width: u32,
        height: u32,
        fps: f64,
        crf: Option<u8>,
    ) -> Result<Outputs, SynthError> {
        for sub in [MASK_DIR, LABEL_DIR] {
            let path = dir.join(sub);
            std::fs::create_dir_all(&path).map_err(|e| write_error(&path, e))?;
        }
        let video_path = dir.join(VIDEO_FILE);
        let (video, codec) = match crf {
            Some(crf) => (
                Video::ffmpeg(&video_path, width, height, fps, crf)?,
                format!("avc1 (ffmpeg libx264, crf {crf})"),
            ),
            None => {
                let video = VideoFileWriter::create(&video_path, width, height, fps)
                    .map_err(|e| write_error(&video_path, e.message))?;
                let codec = video.codec().to_string();
                (Video::OpenCv(video), codec)
            }
        };
        let truth_path = dir.join(TRUTH_FILE);
        let truth = File::create(&truth_path).map_err(|e| write_error(&truth_path, e))?;
        let mat = |typ| {
            Mat::new_rows_cols_with_default(height as i32, width as i32, typ, Scalar::all(0.0))
                .map_err(|e| write_error(&video_path, e))
        };
        Ok(Outputs {
            dir: dir.to_path_buf(),
            mask: mat(CV_8UC1)?,
            video,
            codec,
            truth: BufWriter::new(truth),
        })
    }

    /// Appends a frame to the video and writes its mask and label PNGs.
    pub fn write_frame(
        &mut self,
        index: u64,
        bgr: &[u8],
        mask: &[u8],
        labels: &[u8],
    ) -> Result<(), SynthError> {
        let video_path = self.dir.join(VIDEO_FILE);
        match &mut self.video {
            Video::OpenCv(v) => v
                .write_bgr(bgr)
                .map_err(|e| write_error(&video_path, e.message))?,
            Video::Ffmpeg { stdin, .. } => stdin
                .write_all(bgr)
                .map_err(|e| write_error(&video_path, format!("{FFMPEG} stopped reading: {e}")))?,
        }
        let name = format!("{index:05}.png");
        self.write_png(&self.dir.join(MASK_DIR).join(&name), mask)?;
        self.write_png(&self.dir.join(LABEL_DIR).join(&name), labels)
    }

    /// Writes one 8-bit single-channel image of the frame's size.
    fn write_png(&mut self, path: &Path, bytes: &[u8]) -> Result<(), SynthError> {
        copy_into(&mut self.mask, bytes).map_err(|e| write_error(path, e))?;
        let written = opencv::imgcodecs::imwrite(path, &self.mask, &Vector::new())
            .map_err(|e| write_error(path, e))?;
        if !written {
            return Err(write_error(path, "OpenCV could not write the PNG"));
        }
        Ok(())
    }

    /// Appends one truth line.
    pub fn write_truth(&mut self, line: &TruthLine) -> Result<(), SynthError> {
        let path = self.dir.join(TRUTH_FILE);
        serde_json::to_writer(&mut self.truth, line).map_err(|e| write_error(&path, e))?;
        self.truth
            .write_all(b"\n")
            .map_err(|e| write_error(&path, e))
    }

    /// Closes the video and the truth file; returns the codec used.
    pub fn finish(mut self) -> Result<String, SynthError> {
        let video_path = self.dir.join(VIDEO_FILE);
        match self.video {
            Video::OpenCv(v) => v
                .finish()
                .map_err(|e| write_error(&video_path, e.message))?,
            Video::Ffmpeg { child, stdin } => {
                // Closing the input ends the stream; ffmpeg then writes the
                // file's index.
                drop(stdin);
                let done = child
                    .wait_with_output()
                    .map_err(|e| write_error(&video_path, format!("{FFMPEG}: {e}")))?;
                if !done.status.success() {
                    return Err(write_error(
                        &video_path,
                        format!(
                            "{FFMPEG} failed ({}): {}",
                            done.status,
                            String::from_utf8_lossy(&done.stderr).trim()
                        ),
                    ));
                }
            }
        }
        self.truth
            .flush()
            .map_err(|e| write_error(&self.dir.join(TRUTH_FILE), e))?;
        Ok(self.codec)
    }
}

fn copy_into(mat: &mut Mat, bytes: &[u8]) -> Result<(), String> {
    let dst = mat.data_bytes_mut().map_err(|e| e.to_string())?;
    if dst.len() != bytes.len() {
        return Err(format!(
            "image has {} bytes, expected {}",
            bytes.len(),
            dst.len()
        ));
    }
    dst.copy_from_slice(bytes);
    Ok(())
}
