//! Streaming take writer: a BVH file written one motion line per frame, safe
//! against being killed (README, File formats: BVH, crash safety).

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::text::write_hierarchy;
use super::{Bvh, BvhError};

/// Longest time written frames stay in our buffer before they are handed to
/// the OS: half the "at most about one second lost" the README promises (File formats: BVH), so a
/// killed process loses at most ~0.5 s plus the line being written.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(500);

/// Longest time between `fsync`s, for the power-cut half of that promise's
/// one-second bound.
pub const SYNC_INTERVAL: Duration = Duration::from_secs(1);

/// Width reserved for the `Frames:` value so that `finish` can patch it in
/// place: the 20 digits of `u64::MAX`. The value is left-aligned and padded
/// with spaces, which both our parser and Blender's (`line.split()`) accept.
pub const FRAMES_FIELD_WIDTH: usize = 20;

/// Decimal places of motion values: 1e-4° and 1e-4 cm are far below what
/// the tracker resolves, and keep a 54-value line near 400 bytes.
pub const MOTION_DECIMALS: usize = 4;

/// Writes a BVH take frame by frame. `Frames:` reads 0 until
/// [`TakeWriter::finish`] (or drop) patches in the exact count; a take left
/// unfinished by a crash is fixed by [`crate::bvh::repair`].
#[derive(Debug)]
pub struct TakeWriter {
    path: PathBuf,
    out: BufWriter<File>,
    /// Byte offset of the `Frames:` value.
    frames_field_at: u64,
    value_count: usize,
    frames_written: u64,
    /// Frames per [`FLUSH_INTERVAL`] at the take's frame rate.
    frames_per_flush: u64,
    frames_since_flush: u64,
    last_flush: Instant,
    last_sync: Instant,
    line: String,
    finished: bool,
}

/// Appends `value` with [`MOTION_DECIMALS`] decimals, trailing zeros trimmed
/// (`90.0000` → `90`, `-0.0000` → `0`).
pub fn write_compact(out: &mut String, value: f32) {
    let start = out.len();
    let _ = write!(out, "{value:.MOTION_DECIMALS$}");
    if out[start..].contains('.') {
        let trimmed = out[start..]
            .trim_end_matches('0')
            .trim_end_matches('.')
            .len();
        out.truncate(start + trimmed);
    }
    if &out[start..] == "-0" {
        out.truncate(start);
        out.push('0');
    }
}

/// One motion line of `values` in the take format (compact numbers, `\n`
/// terminated), as the recorder and the live BVH stream send it.
pub fn motion_line(values: &[f32]) -> String {
    let mut line = String::with_capacity(values.len() * 8);
    push_motion_line(&mut line, values);
    line
}

fn push_motion_line(line: &mut String, values: &[f32]) {
    for (i, &value) in values.iter().enumerate() {
        if i > 0 {
            line.push(' ');
        }
        write_compact(line, value);
    }
    line.push('\n');
}

impl TakeWriter {
    /// Creates (truncating) `path` and writes the header of `header` (its
    /// joints and `frame_time_s`; its motion is ignored). The header reaches
    /// the OS before this returns.
    pub fn create(path: &Path, header: &Bvh) -> Result<TakeWriter, BvhError> {
        let write_error = |source| BvhError::Write {
            path: path.to_path_buf(),
            source,
        };
        let mut text = String::new();
        write_hierarchy(&mut text, &header.joints);
        if !(header.frame_time_s.is_finite() && header.frame_time_s > 0.0) {
            return Err(BvhError::BadFrameTime {
                origin: path.display().to_string(),
                // The line `Frame Time:` would have been written on.
                line: text.lines().count() + 3,
                value: header.frame_time_s,
            });
        }
        let file = File::create(path).map_err(write_error)?;
        text.push_str("MOTION\nFrames: ");
        let frames_field_at = text.len() as u64;
        let _ = write!(
            text,
            "{:<FRAMES_FIELD_WIDTH$}\nFrame Time: {}\n",
            0, header.frame_time_s
        );
        let mut out = BufWriter::new(file);
        out.write_all(text.as_bytes()).map_err(write_error)?;
        out.flush().map_err(write_error)?;
        let frames_per_flush = if header.frame_time_s > 0.0 {
            (FLUSH_INTERVAL.as_secs_f64() / header.frame_time_s)
                .ceil()
                .max(1.0) as u64
        } else {
            1
        };
        let now = Instant::now();
        Ok(TakeWriter {
            path: path.to_path_buf(),
            out,
            frames_field_at,
            value_count: header.channel_count(),
            frames_written: 0,
            frames_per_flush,
            frames_since_flush: 0,
            last_flush: now,
            last_sync: now,
            line: String::new(),
            finished: false,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames written so far.
    pub fn frames_written(&self) -> u64 {
        self.frames_written
    }

    fn write_error(&self, source: std::io::Error) -> BvhError {
        BvhError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Appends one motion line. `values` must hold exactly the header's
    /// channel count of finite numbers.
    pub fn write_frame(&mut self, values: &[f32]) -> Result<(), BvhError> {
        if values.len() != self.value_count {
            return Err(BvhError::FrameWidth {
                path: self.path.clone(),
                frame: self.frames_written,
                expected: self.value_count,
                found: values.len(),
            });
        }
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(BvhError::NonFiniteValue {
                path: self.path.clone(),
                frame: self.frames_written,
                index,
            });
        }
        self.line.clear();
        push_motion_line(&mut self.line, values);
        if let Err(e) = self.out.write_all(self.line.as_bytes()) {
            return Err(self.write_error(e));
        }
        self.frames_written += 1;
        self.frames_since_flush += 1;
        if self.frames_since_flush >= self.frames_per_flush
            || self.last_flush.elapsed() >= FLUSH_INTERVAL
        {
            self.flush()?;
        }
        Ok(())
    }

    /// Hands buffered lines to the OS now (and `fsync`s at most every
    /// [`SYNC_INTERVAL`]).
    pub fn flush(&mut self) -> Result<(), BvhError> {
        if let Err(e) = self.out.flush() {
            return Err(self.write_error(e));
        }
        self.frames_since_flush = 0;
        self.last_flush = Instant::now();
        if self.last_sync.elapsed() >= SYNC_INTERVAL {
            if let Err(e) = self.out.get_ref().sync_data() {
                return Err(self.write_error(e));
            }
            self.last_sync = Instant::now();
        }
        Ok(())
    }

    fn finish_in_place(&mut self) -> Result<u64, BvhError> {
        self.finished = true;
        let frames = self.frames_written;
        let result = (|| {
            self.out.flush()?;
            let file = self.out.get_mut();
            file.seek(SeekFrom::Start(self.frames_field_at))?;
            file.write_all(format!("{frames:<FRAMES_FIELD_WIDTH$}").as_bytes())?;
            file.seek(SeekFrom::End(0))?;
            file.sync_all()
        })();
        result.map_err(|e| self.write_error(e))?;
        Ok(frames)
    }

    /// Flushes, patches `Frames:` to the exact count, syncs, and returns the
    /// number of frames.
    pub fn finish(mut self) -> Result<u64, BvhError> {
        self.finish_in_place()
    }
}

impl Drop for TakeWriter {
    /// Finishes best-effort (the error is logged, not raised).
    fn drop(&mut self) {
        if !self.finished {
            if let Err(e) = self.finish_in_place() {
                tracing::warn!("closing take: {e}");
            }
        }
    }
}
