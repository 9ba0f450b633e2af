//! The take recorder: a pipeline sink writing one BVH motion line per source
//! frame (README, File formats: BVH), crash-safe through [`TakeWriter`].

use std::path::Path;

use crate::bvh::{BvhError, TakeWriter};
use crate::pipeline::{Msg, Sink, StageError};
use crate::skeleton::{Pose, Skeleton};

/// What the solve stage hands to the outputs for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionFrame {
    pub pose: Pose,
    /// The subject is lost: `pose` is the last good one, held.
    pub lost: bool,
}

/// Writes a take. Frames that never reached it (dropped on a live edge,
/// skipped after a stage error) show as gaps in the source sequence and
/// are filled by repeating the last pose, so the take's timing never
/// drifts from the source's.
#[derive(Debug)]
pub struct Recorder {
    writer: Option<TakeWriter>,
    last_values: Option<Vec<f32>>,
    /// Source sequence number the next line stands for.
    next_source_seq: Option<u64>,
    repeated_frames: u64,
    lost_frames: u64,
}

impl Recorder {
    /// Creates the take at `path` for `skeleton` at `frame_time_s` per line.
    pub fn create(
        path: &Path,
        skeleton: &Skeleton,
        frame_time_s: f64,
    ) -> Result<Recorder, BvhError> {
        let writer = TakeWriter::create(path, &skeleton.to_bvh_hierarchy(frame_time_s))?;
        Ok(Recorder {
            writer: Some(writer),
            last_values: None,
            next_source_seq: None,
            repeated_frames: 0,
            lost_frames: 0,
        })
    }

    /// Records the pose of source frame `source_seq`, after repeating the
    /// last pose for any frames missing in between. A frame older than the
    /// last one recorded is ignored (it cannot be placed in the take).
    pub fn record(&mut self, source_seq: u64, frame: &MotionFrame) -> Result<(), BvhError> {
        let Some(writer) = self.writer.as_mut() else {
            return Ok(());
        };
        if let Some(next) = self.next_source_seq {
            if source_seq < next {
                tracing::warn!(source_seq, next, "recorder: frame out of order, ignored");
                return Ok(());
            }
            if let Some(last) = &self.last_values {
                for _ in next..source_seq {
                    writer.write_frame(last)?;
                    self.repeated_frames += 1;
                }
            }
        }
        let values = frame.pose.to_bvh_values();
        writer.write_frame(&values)?;
        if frame.lost {
            self.lost_frames += 1;
        }
        self.last_values = Some(values);
        self.next_source_seq = Some(source_seq + 1);
        Ok(())
    }

    /// Lines that repeat the last pose for frames that never arrived.
    pub fn repeated_frames(&self) -> u64 {
        self.repeated_frames
    }

    /// Frames recorded while the subject was lost (the pose held).
    pub fn lost_frames(&self) -> u64 {
        self.lost_frames
    }

    /// Lines written so far.
    pub fn frames_written(&self) -> u64 {
        self.writer.as_ref().map_or(0, |w| w.frames_written())
    }

    /// Closes the take with its exact frame count; returns the count.
    /// Later calls return 0 and write nothing.
    pub fn close(&mut self) -> Result<u64, BvhError> {
        match self.writer.take() {
            Some(writer) => {
                let path = writer.path().to_path_buf();
                let frames = writer.finish()?;
                tracing::info!(
                    take = %path.display(),
                    frames,
                    repeated = self.repeated_frames,
                    lost = self.lost_frames,
                    "take closed"
                );
                Ok(frames)
            }
            None => Ok(0),
        }
    }
}

impl Sink for Recorder {
    type In = MotionFrame;

    fn consume(&mut self, msg: Msg<MotionFrame>) -> Result<(), StageError> {
        // A write error (disk full) ends the take: fatal, so the run stops
        // and the file is closed with what it has.
        self.record(msg.header.source_seq, &msg.payload)
            .map_err(StageError::fatal)
    }

    fn finish(&mut self) -> Result<(), StageError> {
        self.close().map(|_| ()).map_err(StageError::fatal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::Bvh;
    use crate::skeleton::Joint;
    use glam::Quat;

    fn test_skeleton() -> Skeleton {
        crate::skeleton::synthetic_skeleton().expect("plausible skeleton")
    }

    fn frame(skeleton: &Skeleton, angle_deg: f32) -> MotionFrame {
        let mut pose = Pose::rest(skeleton);
        pose.local_rotations[Joint::LeftUpperArm.index()] =
            Quat::from_rotation_z(angle_deg.to_radians());
        MotionFrame { pose, lost: false }
    }

    #[test]
    fn gaps_repeat_the_last_pose_so_timing_never_drifts() {
        let skeleton = test_skeleton();
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("take.bvh");
        let mut recorder = Recorder::create(&path, &skeleton, 1.0 / 30.0).expect("create");
        recorder.record(15, &frame(&skeleton, 10.0)).expect("write");
        recorder.record(16, &frame(&skeleton, 20.0)).expect("write");
        // Frames 17 and 18 were dropped upstream.
        recorder.record(19, &frame(&skeleton, 50.0)).expect("write");
        recorder
            .record(18, &frame(&skeleton, 40.0))
            .expect("out of order is ignored");
        assert_eq!(recorder.repeated_frames(), 2);
        assert_eq!(recorder.close().expect("close"), 5);
        let take = Bvh::read_file(&path).expect("the closed take parses");
        assert_eq!(take.frame_count(), 5);
        let z_of = |f: usize| {
            let start = take.channel_start(Joint::LeftUpperArm.index());
            take.motion[f][start]
        };
        let z: Vec<f32> = (0..5).map(z_of).collect();
        for (got, want) in z.iter().zip([10.0, 20.0, 20.0, 20.0, 50.0]) {
            assert!((got - want).abs() < 1e-3, "{z:?}");
        }
    }
}
