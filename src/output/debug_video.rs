//! `--debug-video`: a video of annotated frames.

use std::path::{Path, PathBuf};

use super::VideoFileWriter;
use crate::image::ImageBgr8;
use crate::pipeline::{Msg, Sink, StageError};

/// `--debug-video FILE`: frames already drawn (the daemon draws the input
/// with the segmentation and the tracked skeleton over it: what a user
/// opens to see why a take went wrong), written as a video.
#[derive(Debug)]
pub struct DebugVideoSink {
    path: PathBuf,
    fps: f64,
    writer: Option<VideoFileWriter>,
}

impl DebugVideoSink {
    /// The file is opened at the first frame (its size is known then).
    pub fn new(path: &Path, fps: f64) -> DebugVideoSink {
        DebugVideoSink {
            path: path.to_path_buf(),
            fps,
            writer: None,
        }
    }
}

impl Sink for DebugVideoSink {
    type In = ImageBgr8;

    fn consume(&mut self, msg: Msg<ImageBgr8>) -> Result<(), StageError> {
        let image = &msg.payload;
        let writer = match self.writer.as_mut() {
            Some(writer) => writer,
            None => self.writer.insert(
                VideoFileWriter::create(&self.path, image.width, image.height, self.fps)
                    .map_err(StageError::fatal)?,
            ),
        };
        writer.write(image).map_err(StageError::fatal)
    }

    fn finish(&mut self) -> Result<(), StageError> {
        match self.writer.take() {
            Some(writer) => writer.finish().map_err(StageError::fatal),
            None => Ok(()),
        }
    }
}
