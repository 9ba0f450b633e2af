//! Evaluation of a tracker on a synthetic recording (`mocapd synth`
//! output: `video.mp4`, `init.json`, `truth.jsonl`): the 2D error of every
//! joint against the true points, in % of the subject's body height, next
//! to the error of holding the initial pose.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec2;
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{VideoCapture, CAP_ANY};

use crate::image::ImageBgr8;
use crate::segment::{SegmentConfig, SegmentError, Segmenter};
use crate::skeleton::{InitError, InitPoints, Joint, ANKLE_HEIGHT_PER_STATURE, JOINT_COUNT};
use crate::synth::TruthLine;
use crate::track::{TrackConfig, TrackError, Tracker};

/// A point is "within tolerance" when its error is below this share of the
/// body height (the 5 % criterion).
pub const WITHIN_FRACTION: f32 = 0.05;

/// Errors of an evaluation run; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}: line {line}: {message}")]
    Truth {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error(transparent)]
    Init(#[from] InitError),
    #[error(transparent)]
    Segment(#[from] SegmentError),
    #[error(transparent)]
    Track(#[from] TrackError),
}

/// Errors of one tracker on one recording.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalReport {
    /// Frames compared (after the initial frame, person present).
    pub frames: usize,
    /// The subject's height in the image, pixels (from the true head top
    /// and ankles at the initial frame).
    pub body_height_px: f32,
    /// Mean error per joint, % of body height.
    pub mean_error_pct: [f32; JOINT_COUNT],
    /// Mean over joints and frames, % of body height.
    pub mean_error_pct_all: f32,
    /// Share of points within [`WITHIN_FRACTION`] of body height, %.
    pub within_pct: f32,
    /// The same mean for the initial pose held still (the baseline).
    pub hold_mean_error_pct_all: f32,
    /// Frames reported lost.
    pub lost_frames: usize,
    /// Mean wall time of [`Tracker::process`], ms (segmentation excluded).
    pub track_ms_per_frame: f64,
    /// Per frame: (frame index, mean error over joints in % of height).
    pub per_frame_pct: Vec<(u64, f32)>,
}

fn read_err(path: &Path, message: impl ToString) -> EvalError {
    EvalError::Read {
        path: path.to_owned(),
        message: message.to_string(),
    }
}

/// Reads `truth.jsonl` into per-frame points (index = frame).
pub fn read_truth(path: &Path) -> Result<Vec<TruthLine>, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|e| read_err(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str::<TruthLine>(l).map_err(|e| EvalError::Truth {
                path: path.to_owned(),
                line: i + 1,
                message: e.to_string(),
            })
        })
        .collect()
}

/// The points of one truth line (`None` for a missing or malformed joint).
pub fn truth_points(line: &TruthLine) -> Option<[Vec2; JOINT_COUNT]> {
    let mut out = [Vec2::ZERO; JOINT_COUNT];
    for j in Joint::ALL {
        let v = line.points.get(j.name())?.as_array()?;
        let (x, y) = (v.first()?.as_f64()?, v.get(1)?.as_f64()?);
        out[j.index()] = Vec2::new(x as f32, y as f32);
    }
    Some(out)
}

fn tip(line: &TruthLine, name: &str) -> Option<Vec2> {
    let v = line.tips.get(name)?.as_array()?;
    Some(Vec2::new(
        v.first()?.as_f64()? as f32,
        v.get(1)?.as_f64()? as f32,
    ))
}

/// Stature in pixels: the head top stands 1 − (ankle height) statures
/// above the ankles.
fn body_height_px(line: &TruthLine, points: &[Vec2; JOINT_COUNT]) -> Option<f32> {
    let head_top = tip(line, "HeadTop")?;
    let ankles = points[Joint::LeftFoot.index()].lerp(points[Joint::RightFoot.index()], 0.5);
    Some(head_top.distance(ankles) / (1.0 - ANKLE_HEIGHT_PER_STATURE))
}

/// All frames of a video file as BGR images.
pub fn read_video(path: &Path) -> Result<Vec<ImageBgr8>, EvalError> {
    let name = path.to_string_lossy().into_owned();
    let mut cap = VideoCapture::from_file(&name, CAP_ANY).map_err(|e| read_err(path, e))?;
    if !cap.is_opened().map_err(|e| read_err(path, e))? {
        return Err(read_err(path, "cannot open the video"));
    }
    let mut frames = Vec::new();
    let mut mat = Mat::default();
    while cap.read(&mut mat).map_err(|e| read_err(path, e))? {
        if mat.empty() {
            break;
        }
        let (w, h) = (mat.cols() as u32, mat.rows() as u32);
        let bytes = mat.data_bytes().map_err(|e| read_err(path, e))?;
        if bytes.len() != w as usize * h as usize * 3 {
            return Err(read_err(path, "frames are not 8-bit BGR"));
        }
        frames.push(ImageBgr8 {
            width: w,
            height: h,
            data: bytes.to_vec(),
        });
    }
    Ok(frames)
}

/// Runs segmentation and `track_cfg`'s tracker over the recording in
/// `dir` and compares with its truth.
pub fn evaluate_recording(
    dir: &Path,
    seg_cfg: &SegmentConfig,
    track_cfg: &TrackConfig,
) -> Result<EvalReport, EvalError> {
    let init = InitPoints::read_file(&dir.join("init.json"))?;
    let truth_path = dir.join("truth.jsonl");
    let truth = read_truth(&truth_path)?;
    let frames = read_video(&dir.join("video.mp4"))?;
    evaluate_frames(&frames, &init, &truth, &truth_path, seg_cfg, track_cfg)
}

/// [`evaluate_recording`] on frames in memory.
pub fn evaluate_frames(
    frames: &[ImageBgr8],
    init: &InitPoints,
    truth: &[TruthLine],
    truth_path: &Path,
    seg_cfg: &SegmentConfig,
    track_cfg: &TrackConfig,
) -> Result<EvalReport, EvalError> {
    let init_idx = init.frame as usize;
    let Some(init_frame) = frames.get(init_idx) else {
        return Err(read_err(
            truth_path,
            "the video ends before the initial frame",
        ));
    };
    let truth_at = |f: usize| -> Result<Option<[Vec2; JOINT_COUNT]>, EvalError> {
        match truth.iter().find(|l| l.frame == f as u64) {
            Some(l) if l.present => truth_points(l).map(Some).ok_or_else(|| EvalError::Truth {
                path: truth_path.to_owned(),
                line: f + 1,
                message: "missing or malformed joint".into(),
            }),
            _ => Ok(None),
        }
    };
    let height = truth
        .iter()
        .find(|l| l.frame == init.frame)
        .and_then(|l| body_height_px(l, &truth_points(l)?))
        .ok_or_else(|| EvalError::Truth {
            path: truth_path.to_owned(),
            line: init_idx + 1,
            message: "no HeadTop tip or joints at the initial frame".into(),
        })?;
    let mut segmenter = Segmenter::new(seg_cfg);
    for f in &frames[..init_idx] {
        segmenter.learn_background(f)?;
    }
    segmenter.set_initial(init_frame, init)?;
    let init_seg = segmenter.process(init_frame)?;
    let mut tracker = Tracker::new(track_cfg, init, init_frame, &init_seg)?;

    let mut sum = [0.0f64; JOINT_COUNT];
    let (mut n, mut within, mut lost, mut hold_sum) = (0usize, 0usize, 0usize, 0.0f64);
    let mut track_s = 0.0f64;
    let mut per_frame = Vec::new();
    for (f, frame) in frames.iter().enumerate().skip(init_idx + 1) {
        let seg = segmenter.process(frame)?;
        let t0 = Instant::now();
        let out = tracker.process(frame, &seg)?;
        track_s += t0.elapsed().as_secs_f64();
        lost += usize::from(out.lost);
        let Some(truth) = truth_at(f)? else { continue };
        let mut frame_sum = 0.0f32;
        for j in Joint::ALL {
            let e = out.points_in_image[j.index()].distance(truth[j.index()]) / height;
            sum[j.index()] += e as f64;
            frame_sum += e;
            within += usize::from(e <= WITHIN_FRACTION);
            hold_sum +=
                (init.points_in_image[j.index()].distance(truth[j.index()]) / height) as f64;
        }
        per_frame.push((f as u64, 100.0 * frame_sum / JOINT_COUNT as f32));
        n += 1;
    }
    let points = (n * JOINT_COUNT).max(1) as f64;
    let processed = frames.len().saturating_sub(init_idx + 1).max(1);
    Ok(EvalReport {
        frames: n,
        body_height_px: height,
        mean_error_pct: sum.map(|s| (100.0 * s / n.max(1) as f64) as f32),
        mean_error_pct_all: (100.0 * sum.iter().sum::<f64>() / points) as f32,
        within_pct: (100.0 * within as f64 / points) as f32,
        hold_mean_error_pct_all: (100.0 * hold_sum / points) as f32,
        lost_frames: lost,
        track_ms_per_frame: 1000.0 * track_s / processed as f64,
        per_frame_pct: per_frame,
    })
}

impl EvalReport {
    /// A per-joint table (one line per joint) with the totals.
    pub fn table(&self) -> String {
        let mut s = String::new();
        for j in Joint::ALL {
            s += &format!(
                "{:>14} {:6.2} %\n",
                j.name(),
                self.mean_error_pct[j.index()]
            );
        }
        s += &format!(
            "{:>14} {:6.2} %  within 5 %: {:5.1} %  hold-initial: {:6.2} %  lost: {}  frames: {}  track: {:.3} ms/frame\n",
            "mean",
            self.mean_error_pct_all,
            self.within_pct,
            self.hold_mean_error_pct_all,
            self.lost_frames,
            self.frames,
            self.track_ms_per_frame
        );
        s
    }
}
