//! Repair of a take cut off by a crash, a kill or a power cut: the last line
//! may be partial and `Frames:` was never patched.

use std::path::{Path, PathBuf};

use super::parse::{is_blank, parse_header, parse_motion_line, split_lines};
use super::BvhError;

/// How many numbered backups (`.bak`, `.bak.1`, …) are tried before giving up.
const MAX_BACKUPS: usize = 100;

/// What [`repair`] found and did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RepairReport {
    /// The repaired file.
    pub path: PathBuf,
    /// Where the original was kept, when the file was rewritten.
    pub backup: Option<PathBuf>,
    /// `Frames:` as found.
    pub frames_declared: usize,
    /// Complete motion lines kept (the new `Frames:`).
    pub frames_kept: usize,
    /// Whether a partial last line was dropped.
    pub dropped_partial_line: bool,
}

impl RepairReport {
    /// Whether the file was rewritten.
    pub fn changed(&self) -> bool {
        self.backup.is_some()
    }
}

/// Repairs a take in place: drops a partial last motion line (unterminated,
/// short, or holding garbage such as the zeros a power cut leaves), and sets
/// `Frames:` to the number of complete lines. The original is first renamed
/// to `<file>.bak` (or `.bak.1`, …); a file that is already consistent is
/// left untouched. Errors on a file that is not a BVH, and on damage other
/// than a cut-off end (a bad line followed by good ones).
pub fn repair(path: &Path) -> Result<RepairReport, BvhError> {
    let bytes = std::fs::read(path).map_err(|source| BvhError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    // A cut can split nothing but ASCII in our takes; lossy decoding only
    // turns a torn tail into garbage that is dropped below.
    let text = String::from_utf8_lossy(&bytes);
    let origin = path.display().to_string();
    let lines = split_lines(&text);
    let header = parse_header(&lines, &origin)?;
    let channel_count: usize = header.joints.iter().map(|j| j.channels.len()).sum();

    let motion_lines: Vec<_> = lines
        .iter()
        .skip(header.motion_first_line)
        .filter(|line| !is_blank(line))
        .collect();
    let mut kept = Vec::with_capacity(motion_lines.len());
    let mut dropped_partial_line = false;
    for (frame, line) in motion_lines.iter().enumerate() {
        let is_last = frame + 1 == motion_lines.len();
        match parse_motion_line(line, frame, channel_count, &origin) {
            // An unterminated last line may have lost digits of its last value.
            Ok(_) if line.terminated || !is_last => kept.push(*line),
            Ok(_) => dropped_partial_line = true,
            Err(_) if is_last => dropped_partial_line = true,
            Err(cause) => {
                return Err(BvhError::Unrepairable {
                    path: path.to_path_buf(),
                    cause: Box::new(cause),
                })
            }
        }
    }

    let mut report = RepairReport {
        path: path.to_path_buf(),
        backup: None,
        frames_declared: header.frames_declared,
        frames_kept: kept.len(),
        dropped_partial_line,
    };
    if !dropped_partial_line && header.frames_declared == kept.len() {
        return Ok(report);
    }

    let motion_start = lines
        .get(header.motion_first_line)
        .map_or(text.len(), |line| line.start);
    let mut repaired = String::with_capacity(text.len());
    repaired.push_str(&text[..header.frames_value.start]);
    repaired.push_str(&kept.len().to_string());
    repaired.push_str(&text[header.frames_value.end..motion_start]);
    if !repaired.ends_with('\n') && !repaired.ends_with('\r') {
        repaired.push('\n');
    }
    for line in &kept {
        repaired.push_str(line.text);
        repaired.push('\n');
    }

    let write_error = |source| BvhError::Write {
        path: path.to_path_buf(),
        source,
    };
    let backup = free_backup_path(path).ok_or_else(|| {
        write_error(std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            format!("all {MAX_BACKUPS} backup names are taken"),
        ))
    })?;
    let temporary = sibling(path, ".repair.tmp");
    std::fs::write(&temporary, repaired.as_bytes()).map_err(write_error)?;
    std::fs::rename(path, &backup).map_err(write_error)?;
    std::fs::rename(&temporary, path).map_err(write_error)?;
    report.backup = Some(backup);
    Ok(report)
}

/// `path` with `suffix` appended to its file name.
fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    path.with_file_name(name)
}

/// The first of `<file>.bak`, `<file>.bak.1`, … that does not exist.
fn free_backup_path(path: &Path) -> Option<PathBuf> {
    (0..MAX_BACKUPS)
        .map(|i| {
            if i == 0 {
                sibling(path, ".bak")
            } else {
                sibling(path, &format!(".bak.{i}"))
            }
        })
        .find(|candidate| !candidate.exists())
}
