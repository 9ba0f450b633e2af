//! Listing a folder of numbered images in frame order.

use std::path::{Path, PathBuf};

use super::error::CaptureError;

/// File extensions (lower case) taken as frames; anything else in the
/// folder (init.json, notes) is ignored.
pub const IMAGE_EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "bmp"];

/// The frame number in a file name: the last run of ASCII digits in the
/// stem (`take2_frame_0012.png` → 12), so that prefixes with digits do not
/// matter and unpadded numbers sort numerically (`9` before `10`).
pub fn frame_number(path: &Path) -> Option<u64> {
    let stem = path.file_stem()?.to_str()?;
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end]
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    stem[start..end].parse().ok()
}

fn is_image(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Orders image paths by frame number; errors on a name without a number
/// or two files with the same number (which order would be a guess).
pub fn order_frames(paths: Vec<PathBuf>) -> Result<Vec<PathBuf>, CaptureError> {
    let mut numbered = Vec::with_capacity(paths.len());
    for path in paths.into_iter().filter(|p| is_image(p)) {
        match frame_number(&path) {
            Some(n) => numbered.push((n, path)),
            None => return Err(CaptureError::NoFrameNumber { path }),
        }
    }
    numbered.sort();
    for pair in numbered.windows(2) {
        if pair[0].0 == pair[1].0 {
            return Err(CaptureError::DuplicateFrameNumber {
                first: pair[0].1.clone(),
                second: pair[1].1.clone(),
                number: pair[0].0,
            });
        }
    }
    Ok(numbered.into_iter().map(|(_, p)| p).collect())
}

/// The image files of `folder` in frame order.
pub fn list_frames(folder: &Path) -> Result<Vec<PathBuf>, CaptureError> {
    let unreadable = |source| CaptureError::Unreadable {
        path: folder.to_path_buf(),
        source,
    };
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(folder).map_err(unreadable)? {
        let path = entry.map_err(unreadable)?.path();
        if path.is_file() {
            paths.push(path);
        }
    }
    order_frames(paths)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paths(names: &[&str]) -> Vec<PathBuf> {
        names.iter().map(PathBuf::from).collect()
    }

    #[test]
    fn frame_number_takes_the_last_digit_run() {
        assert_eq!(frame_number(Path::new("frame_0012.png")), Some(12));
        assert_eq!(frame_number(Path::new("take2_frame7.jpg")), Some(7));
        assert_eq!(frame_number(Path::new("/a/b3/42.bmp")), Some(42));
        assert_eq!(frame_number(Path::new("12abc.png")), Some(12));
        assert_eq!(frame_number(Path::new("cover.png")), None);
    }

    #[test]
    fn order_is_numeric_and_non_images_are_ignored() {
        let ordered =
            order_frames(paths(&["f10.png", "f9.png", "notes.txt", "f100.PNG"])).expect("orders");
        assert_eq!(ordered, paths(&["f9.png", "f10.png", "f100.PNG"]));
    }

    #[test]
    fn missing_or_duplicate_numbers_are_errors() {
        let err = order_frames(paths(&["f1.png", "cover.png"])).expect_err("no number");
        assert!(err.to_string().contains("cover.png"), "{err}");
        let err = order_frames(paths(&["f1.png", "f001.jpg"])).expect_err("duplicate");
        assert!(matches!(
            err,
            CaptureError::DuplicateFrameNumber { number: 1, .. }
        ));
        assert!(order_frames(Vec::new())
            .expect("empty is fine here")
            .is_empty());
    }
}
