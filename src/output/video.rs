//! Writing BGR frames to a video file through OpenCV's FFmpeg backend: the
//! debug video of `convert` and the synthetic recordings of `synth`.

use std::path::{Path, PathBuf};

use opencv::core::{Mat, Size, Vec3b};
use opencv::videoio::{VideoWriter, VideoWriterTrait, VideoWriterTraitConst};

use crate::image::ImageBgr8;

/// Codecs tried in order: H.264 where the FFmpeg build has an encoder for
/// it (Debian's has libx264), else MPEG-4 part 2, which every build has.
const FOURCCS: [[char; 4]; 2] = [['a', 'v', 'c', '1'], ['m', 'p', '4', 'v']];

/// Errors writing a video; each names the file.
#[derive(Debug, thiserror::Error)]
#[error("cannot write video {path}: {message}")]
pub struct VideoError {
    pub path: PathBuf,
    pub message: String,
}

/// An open video file.
pub struct VideoFileWriter {
    path: PathBuf,
    writer: VideoWriter,
    codec: String,
    size: (u32, u32),
}

impl std::fmt::Debug for VideoFileWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VideoFileWriter")
            .field("path", &self.path)
            .field("codec", &self.codec)
            .field("size", &self.size)
            .finish()
    }
}

impl VideoFileWriter {
    /// Opens `path` for `width`×`height` colour frames at `fps`, with the
    /// first codec of [`FOURCCS`] that opens.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self, VideoError> {
        let err = |message: String| VideoError {
            path: path.to_path_buf(),
            message,
        };
        let size = Size::new(width as i32, height as i32);
        let name = path
            .to_str()
            .ok_or_else(|| err("path is not valid UTF-8".into()))?;
        for cc in FOURCCS {
            let fourcc =
                VideoWriter::fourcc(cc[0], cc[1], cc[2], cc[3]).map_err(|e| err(e.to_string()))?;
            if let Ok(writer) = VideoWriter::new(name, fourcc, fps, size, true) {
                if writer.is_opened().unwrap_or(false) {
                    let codec: String = cc.iter().collect();
                    tracing::info!("writing {} with codec {codec}", path.display());
                    return Ok(VideoFileWriter {
                        path: path.to_path_buf(),
                        writer,
                        codec,
                        size: (width, height),
                    });
                }
            }
            tracing::info!(
                "video codec {} unavailable, trying the next",
                cc.iter().collect::<String>()
            );
        }
        Err(err(
            "OpenCV cannot open a video writer (tried avc1, mp4v)".into()
        ))
    }

    /// The FourCC of the codec in use.
    pub fn codec(&self) -> &str {
        &self.codec
    }

    /// Appends one frame (of the size given at creation).
    pub fn write(&mut self, frame: &ImageBgr8) -> Result<(), VideoError> {
        if (frame.width, frame.height) != self.size {
            return Err(VideoError {
                path: self.path.clone(),
                message: format!(
                    "frame is {}x{}, the video is {}x{}",
                    frame.width, frame.height, self.size.0, self.size.1
                ),
            });
        }
        self.write_bgr(&frame.data)
    }

    /// Appends one frame given as packed BGR bytes of the video's size.
    pub fn write_bgr(&mut self, bgr: &[u8]) -> Result<(), VideoError> {
        let err = |message: String| VideoError {
            path: self.path.clone(),
            message,
        };
        let (width, height) = self.size;
        if bgr.len() != width as usize * height as usize * 3 {
            return Err(err(format!(
                "frame has {} bytes, expected {width}x{height}x3",
                bgr.len()
            )));
        }
        let mat = Mat::new_rows_cols_with_bytes::<Vec3b>(height as i32, width as i32, bgr)
            .map_err(|e| err(e.to_string()))?;
        self.writer.write(&mat).map_err(|e| err(e.to_string()))
    }

    /// Closes the file.
    pub fn finish(mut self) -> Result<(), VideoError> {
        let path = self.path.clone();
        self.writer.release().map_err(|e| VideoError {
            path,
            message: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_video_reads_back_with_its_frame_count() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("v.mp4");
        let mut writer = VideoFileWriter::create(&path, 64, 48, 30.0).expect("open");
        for i in 0..10u8 {
            let mut frame = ImageBgr8::new(64, 48);
            frame.data.fill(i * 20);
            writer.write(&frame).expect("write");
        }
        assert!(
            writer.write(&ImageBgr8::new(32, 32)).is_err(),
            "size mismatch is an error"
        );
        writer.finish().expect("close");
        let mut source = crate::capture::open_replay(&path, &Default::default()).expect("reads");
        let mut n = 0;
        while source.next_frame().expect("decode").is_some() {
            n += 1;
        }
        assert_eq!(n, 10);
    }
}
