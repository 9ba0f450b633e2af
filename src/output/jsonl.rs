//! `--track-out`, `--segments-out` and `--masks-out`: per-frame files.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::OutputError;
use crate::image::ImageGray8;
use crate::pipeline::{Msg, Sink, StageError};
use crate::segment::{mask_file_name, write_mask_png};

/// A JSON Lines file (`--track-out`, `--segments-out`): one line per
/// frame, already serialised (each line's format is its producer's).
#[derive(Debug)]
pub struct JsonLinesSink {
    path: PathBuf,
    out: BufWriter<File>,
}

impl JsonLinesSink {
    pub fn create(path: &Path) -> Result<JsonLinesSink, OutputError> {
        let file = File::create(path).map_err(|source| OutputError {
            path: path.display().to_string(),
            source,
        })?;
        Ok(JsonLinesSink {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
        })
    }

    fn io(&self, source: std::io::Error) -> StageError {
        StageError::fatal(OutputError {
            path: self.path.display().to_string(),
            source,
        })
    }
}

impl Sink for JsonLinesSink {
    type In = String;

    fn consume(&mut self, msg: Msg<String>) -> Result<(), StageError> {
        let result = writeln!(self.out, "{}", msg.payload);
        result.map_err(|e| self.io(e))
    }

    fn finish(&mut self) -> Result<(), StageError> {
        let result = self.out.flush();
        result.map_err(|e| self.io(e))
    }
}

/// `--masks-out DIR`: each frame's silhouette as `DIR/NNNNN.png` (named by
/// the input frame index).
#[derive(Debug)]
pub struct MasksSink {
    dir: PathBuf,
}

impl MasksSink {
    pub fn create(dir: &Path) -> Result<MasksSink, OutputError> {
        std::fs::create_dir_all(dir).map_err(|source| OutputError {
            path: dir.display().to_string(),
            source,
        })?;
        Ok(MasksSink {
            dir: dir.to_path_buf(),
        })
    }
}

impl Sink for MasksSink {
    type In = ImageGray8;

    fn consume(&mut self, msg: Msg<ImageGray8>) -> Result<(), StageError> {
        let path = self.dir.join(mask_file_name(msg.header.source_seq));
        write_mask_png(&path, &msg.payload).map_err(StageError::fatal)
    }

    fn finish(&mut self) -> Result<(), StageError> {
        Ok(())
    }
}
