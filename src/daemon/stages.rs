//! The stage adapters: each estimation stage is a plain struct in its own
//! folder (`segment/`, `track/`, `solve/`); these give them the pipeline's
//! [`Stage`] shape and handle what the daemon adds around them: the
//! initial frame (the frames before it show the background only, the
//! person holds the initial pose at it), the sessions, the commands of the
//! control API and the states on the status board.

use std::sync::Arc;

use super::auto_init::{AutoPlacer, Refused};
use super::payload::{FrameResult, Segmented, StageControl, Tracked};
use super::preview::PreviewTap;
use crate::capture::CameraControls;
use crate::control::{
    drain, DaemonState, InitOrigin, PhaseMachine, SegmentAction, SegmentCommand, Session,
    StatusBoard, Subject, TrackCommand,
};
use crate::image::{ImageBgr8, WorkScale};
use crate::output::MotionFrame;
use crate::pipeline::{Msg, Stage, StageError};
use crate::segment::{SegmentConfig, Segmentation, Segmenter};
use crate::solve::thickness::ThicknessCue;
use crate::solve::trunk::{self, TrunkRule};
use crate::solve::{SolveConfig, SolveInput, Solver};
use crate::track::{TrackConfig, TrackOutput, Tracker};

/// Segmentation: learns the background (the frames before a file init's
/// frame, or the first `capture.background_s` seconds), waits for the
/// subject and an init, learns the subject's colours at the initial frame,
/// then segments every frame. Frames before a session starts are not
/// passed on.
#[derive(Debug)]
pub struct SegmentStage {
    cfg: SegmentConfig,
    segmenter: Segmenter,
    machine: PhaseMachine,
    session: Option<Arc<Session>>,
    sessions_started: u64,
    control: StageControl<SegmentCommand>,
    /// A camera's automatic controls: unlocked while the background is
    /// learnt, locked from the first frame after it (background
    /// subtraction breaks when the camera re-adjusts to the person).
    camera: Option<CameraControls>,
    learning_background: bool,
    /// Automatic initialisation (`--init auto`, `{"auto": true}`).
    auto: Option<AutoPlacer>,
    /// The input's size and the working size of the frames that arrive;
    /// `None`: the frames are the input's.
    scale: Option<WorkScale>,
    /// The studio page's live view of frames outside a session.
    preview: Option<PreviewTap>,
}

impl SegmentStage {
    /// `machine` decides per frame (see [`PhaseMachine::from_file`] and
    /// [`PhaseMachine::live`]).
    pub fn new(
        cfg: &SegmentConfig,
        machine: PhaseMachine,
        control: StageControl<SegmentCommand>,
    ) -> SegmentStage {
        SegmentStage {
            cfg: cfg.clone(),
            segmenter: Segmenter::new(cfg),
            machine,
            session: None,
            sessions_started: 0,
            control,
            camera: None,
            learning_background: false,
            auto: None,
            scale: None,
            preview: None,
        }
    }

    /// The frames arrive at `scale.work_size`, scaled from an input of
    /// `scale.input_size` (see [`crate::capture::FrameSource::scale`]).
    pub fn with_scale(mut self, scale: WorkScale) -> SegmentStage {
        self.scale = Some(scale);
        self
    }

    fn scale_of(&self, frame: &ImageBgr8) -> WorkScale {
        self.scale
            .unwrap_or_else(|| WorkScale::identity(frame.width, frame.height))
    }

    /// Shows the frames outside a session on the studio page.
    pub fn with_preview(mut self, tap: Option<PreviewTap>) -> SegmentStage {
        self.preview = tap;
        self
    }

    /// Places the initial points automatically when the machine wants it
    /// (see [`PhaseMachine::wants_auto_init`]).
    pub fn with_auto_placer(mut self, auto: AutoPlacer) -> SegmentStage {
        self.auto = Some(auto);
        self
    }

    /// Feeds the stillness test and, when the machine wants it, tries the
    /// automatic placement on this frame; an accepted one starts a session
    /// at the next frame.
    fn auto_init(&mut self, index: u64, time_s: f64, frame: &ImageBgr8, seg: &Segmentation) {
        let Some(auto) = self.auto.as_mut() else {
            return;
        };
        auto.observe(seg, time_s);
        if !self.machine.wants_auto_init() {
            return;
        }
        let mut status = self.control.board.init();
        status.auto = true;
        match auto.try_place(index, seg, frame) {
            Ok((subject, accepted)) => {
                tracing::info!(
                    frame = accepted.frame,
                    pose = %accepted.pose,
                    confidence = accepted.confidence,
                    "initialised automatically"
                );
                status.refusal = None;
                status.accepted = Some(accepted);
                self.machine.auto_placed(subject);
            }
            Err(Refused::NotYet(reason)) => status.refusal = Some(reason),
            Err(Refused::Pose(reason)) => {
                status.refusal = Some(reason.clone());
                status.pose_refusal = Some(reason);
            }
        }
        status.auto = self.machine.auto() || self.machine.wants_auto_init();
        self.control.board.set_init(status);
    }

    /// Locks `controls` once the background is learnt and unlocks them for
    /// every relearn.
    pub fn with_camera_controls(mut self, controls: Option<CameraControls>) -> SegmentStage {
        self.camera = controls;
        self
    }

    fn set_learning(&mut self, learning: bool) {
        if learning != self.learning_background {
            self.learning_background = learning;
            if let Some(camera) = &self.camera {
                if learning {
                    camera.request_unlock();
                } else {
                    camera.request_lock();
                }
            }
        }
    }

    /// Applies the queued commands. A relearn during a session makes
    /// `frame` that session's last (segmented with the old background and
    /// returned), so that the recorder closes its take now rather than
    /// when the next session starts.
    fn apply_commands(&mut self, frame: &mut Option<ImageBgr8>) -> Option<Segmented> {
        let commands = drain(self.control.commands.as_ref());
        let relearn = commands
            .iter()
            .any(|c| matches!(c, SegmentCommand::RelearnBackground));
        let mut last = None;
        if relearn {
            if let (Some(session), Some(image)) = (self.session.take(), frame.take()) {
                let scale = self.scale_of(&image);
                last = match self.segmenter.process(&image) {
                    Ok(seg) => Some(Segmented {
                        frame: Arc::new(image),
                        seg: Arc::new(seg),
                        scale,
                        session,
                        starts: false,
                        ends: true,
                    }),
                    // The frame cannot end the session: the take closes
                    // when the next one starts.
                    Err(error) => {
                        tracing::warn!("last frame before relearning skipped: {error}");
                        None
                    }
                };
            }
            self.segmenter = Segmenter::new(&self.cfg);
            self.control
                .board
                .end_sessions(DaemonState::LearningBackground);
            self.set_learning(true);
        }
        for command in commands {
            self.machine.command(command);
        }
        last
    }

    /// Learns the subject at `frame`; `None` when an API init fails (the
    /// failure is on the board and the daemon waits for another init).
    fn start_session(
        &mut self,
        frame: &ImageBgr8,
        subject: Subject,
    ) -> Result<Option<Arc<Session>>, StageError> {
        if let Err(error) = self.segmenter.set_initial(frame, &subject.init) {
            init_failed(&self.control.board, subject.origin, error)?;
            self.machine.session_failed();
            return Ok(None);
        }
        self.sessions_started += 1;
        let session = Arc::new(Session {
            id: self.sessions_started,
            subject,
        });
        self.control.board.start_session(session.id);
        self.session = Some(session.clone());
        Ok(Some(session))
    }
}

impl Stage for SegmentStage {
    type In = ImageBgr8;
    type Out = Segmented;

    fn process(&mut self, msg: Msg<ImageBgr8>) -> Result<Option<Segmented>, StageError> {
        let mut frame = Some(msg.payload);
        if let Some(last) = self.apply_commands(&mut frame) {
            return Ok(Some(last));
        }
        let Some(frame) = frame else {
            return Ok(None);
        };
        let failed = self.control.board.failed_session();
        if self.session.as_ref().is_some_and(|s| s.id == failed) {
            // The tracker could not start this session: no session, and
            // the machine waits for another init (automatic placement
            // tries again on the next still pose).
            self.session = None;
            self.machine.session_failed();
            self.control.board.end_sessions(DaemonState::Initialising);
        }
        let scale = self.scale_of(&frame);
        // The API checks posted points against the input's size.
        let (input_width, input_height) = scale.input_size;
        self.control.board.set_frame_size(input_width, input_height);
        let action = self
            .machine
            .next_action(msg.header.source_seq, msg.header.frame_time_s);
        self.set_learning(matches!(action, SegmentAction::LearnBackground));
        let (session, starts) = match action {
            SegmentAction::LearnBackground => {
                self.control
                    .board
                    .set_state(DaemonState::LearningBackground);
                self.segmenter
                    .learn_background(&frame)
                    .map_err(StageError::fatal)?;
                if let Some(tap) = &self.preview {
                    let h = &msg.header;
                    tap.offer_unsessioned(
                        h.source_seq,
                        h.frame_time_s,
                        h.capture_time,
                        &frame,
                        None,
                        scale,
                    );
                }
                return Ok(None);
            }
            SegmentAction::LookForSubject => {
                let seg = self.segmenter.process(&frame).map_err(StageError::frame)?;
                self.machine.subject_seen(seg.area_px > 0);
                if let Some(state) = self.machine.state() {
                    self.control.board.set_state(state);
                }
                self.auto_init(msg.header.source_seq, msg.header.frame_time_s, &frame, &seg);
                if let Some(tap) = &self.preview {
                    let h = &msg.header;
                    tap.offer_unsessioned(
                        h.source_seq,
                        h.frame_time_s,
                        h.capture_time,
                        &frame,
                        Some(&seg),
                        scale,
                    );
                }
                return Ok(None);
            }
            SegmentAction::StartSession(subject) => match self.start_session(&frame, *subject)? {
                Some(session) => (session, true),
                None => return Ok(None),
            },
            SegmentAction::Track => match &self.session {
                Some(session) => (session.clone(), false),
                None => return Ok(None),
            },
        };
        let seg = self.segmenter.process(&frame).map_err(StageError::frame)?;
        let time_s = msg.header.frame_time_s;
        let left = self
            .auto
            .as_mut()
            .is_some_and(|auto| auto.subject_left(&seg, time_s));
        if left {
            // The subject walked away: this frame ends the session (its
            // take closes), and whoever steps in next is initialised anew.
            tracing::info!("the subject left: waiting for someone to step in");
            self.machine.subject_left();
            self.session = None;
            self.control
                .board
                .end_sessions(DaemonState::WaitingForSubject);
        } else {
            self.auto_init(msg.header.source_seq, time_s, &frame, &seg);
        }
        Ok(Some(Segmented {
            frame: Arc::new(frame),
            seg: Arc::new(seg),
            scale,
            session,
            starts,
            ends: left,
        }))
    }
}

/// An init that could not start tracking: fatal for `--init FILE` (as it
/// always was); from the API or the automatic placement it is reported on
/// the board and the daemon waits for another init.
fn init_failed<E>(board: &StatusBoard, origin: InitOrigin, error: E) -> Result<(), StageError>
where
    E: std::error::Error + Send + Sync + 'static,
{
    match origin {
        InitOrigin::File => Err(StageError::fatal(error)),
        InitOrigin::Api | InitOrigin::Auto => {
            board.set_last_error(format!("init not applied: {error}"));
            board.set_state(DaemonState::Initialising);
            Ok(())
        }
    }
}

/// Tracking: starts at a session's initial points on its first frame and
/// reports tracking or lost for the daemon state.
#[derive(Debug)]
pub struct TrackStage {
    cfg: TrackConfig,
    /// The tracker and the session it tracks.
    tracker: Option<(u64, Tracker)>,
    control: StageControl<TrackCommand>,
}

impl TrackStage {
    pub fn new(cfg: &TrackConfig, control: StageControl<TrackCommand>) -> TrackStage {
        TrackStage {
            cfg: cfg.clone(),
            tracker: None,
            control,
        }
    }

    /// Applies the corrections queued for the session being tracked to
    /// this frame's output and to the tracker, which goes on from them;
    /// corrections for an older session are dropped.
    fn apply_corrections(&mut self, session: u64, track: &mut TrackOutput) {
        let Some((id, tracker)) = self.tracker.as_mut() else {
            return;
        };
        for command in drain(self.control.commands.as_ref()) {
            let TrackCommand::Correct {
                session: wanted,
                joint,
                point_in_image,
            } = command;
            if wanted != session || *id != session {
                tracing::info!(
                    "correction of {} for session {wanted} dropped: session {session} runs now",
                    joint.name()
                );
                continue;
            }
            tracker.correct(joint, point_in_image);
            track.points_in_image = tracker.output_points();
            track.confidence[joint.index()] = 1.0;
            tracing::info!(
                joint = joint.name(),
                x = point_in_image.x,
                y = point_in_image.y,
                "corrected"
            );
        }
    }
}

impl Stage for TrackStage {
    type In = Segmented;
    type Out = Tracked;

    fn process(&mut self, msg: Msg<Segmented>) -> Result<Option<Tracked>, StageError> {
        let Segmented {
            frame,
            seg,
            scale,
            session,
            starts,
            ends,
        } = msg.payload;
        let track = if starts {
            let init = &session.subject.init;
            match Tracker::new(&self.cfg, init, &frame, &seg) {
                Ok(tracker) => self.tracker = Some((session.id, tracker)),
                Err(error) => {
                    self.tracker = None;
                    self.control.board.report_start_failed(session.id);
                    init_failed(&self.control.board, session.subject.origin, error)?;
                    return Ok(None);
                }
            }
            TrackOutput {
                points_in_image: init.points_in_image,
                confidence: [1.0; crate::skeleton::JOINT_COUNT],
                lost: false,
            }
        } else {
            match self.tracker.as_mut() {
                Some((id, tracker)) if *id == session.id => {
                    tracker.process(&frame, &seg).map_err(StageError::frame)?
                }
                // The session's start failed: nothing to track until the
                // next init.
                _ => return Ok(None),
            }
        };
        let mut track = track;
        if !track.lost {
            self.apply_corrections(session.id, &mut track);
        }
        self.control.board.report_tracking(session.id, track.lost);
        Ok(Some(Tracked {
            frame,
            seg,
            scale,
            track,
            session,
            starts,
            ends,
        }))
    }
}

/// Where the face sits across the head ([`trunk::face_turn`]), from the
/// segmentation's face blob; `None` without one (a hand over the face
/// included).
fn face_turn_of(seg: &Segmentation) -> Option<f32> {
    let face = seg
        .skin_blobs
        .iter()
        .find(|b| b.label == crate::segment::SkinLabel::Face)?;
    trunk::face_turn(
        &seg.silhouette,
        face.center_in_image,
        trunk::MAX_HEAD_WALK_OF_HEIGHT * seg.body_height_px,
    )
}

/// Solve: 3D points, limb IK and root motion → a pose per frame, with a
/// solver for each session's skeleton.
#[derive(Debug)]
pub struct SolveStage {
    cfg: SolveConfig,
    solver: Option<(u64, Solver, ThicknessCue)>,
}

impl SolveStage {
    pub fn new(cfg: &SolveConfig) -> SolveStage {
        SolveStage {
            cfg: *cfg,
            solver: None,
        }
    }
}

impl Stage for SolveStage {
    type In = Tracked;
    type Out = FrameResult;

    fn process(&mut self, msg: Msg<Tracked>) -> Result<Option<FrameResult>, StageError> {
        let Tracked {
            frame,
            seg,
            scale,
            track,
            session,
            starts,
            ends,
        } = msg.payload;
        if starts {
            let subject = &session.subject;
            let solver = Solver::new(subject.skeleton.clone(), &subject.init, &self.cfg);
            let cue = ThicknessCue::new(&subject.init);
            self.solver = Some((session.id, solver, cue));
        }
        let (solver, cue) = match self.solver.as_mut() {
            Some((id, solver, cue)) if *id == session.id => (solver, cue),
            _ => return Ok(None),
        };
        let lower_middle_forward = if self.cfg.reads_thickness() && !track.lost {
            cue.observe(&seg.silhouette, &track.points_in_image)
        } else {
            [None; 4]
        };
        let input = SolveInput {
            time_s: msg.header.frame_time_s,
            points_in_image: track.points_in_image,
            confidence: track.confidence,
            lost: track.lost,
            centroid_in_image: seg.centroid_in_image,
            axis_deg: seg.axis_deg,
            depth_evidence: [None; crate::skeleton::JOINT_COUNT],
            lower_middle_forward,
            face_turn: if self.cfg.trunk == TrunkRule::Yaw && !track.lost {
                face_turn_of(&seg)
            } else {
                None
            },
        };
        let out = solver.process(&input).map_err(StageError::frame)?;
        let motion = MotionFrame {
            pose: out.pose,
            lost: track.lost || out.repeated,
        };
        Ok(Some(FrameResult {
            frame,
            seg,
            scale,
            track,
            motion,
            session,
            ends,
        }))
    }
}

#[cfg(test)]
mod tests {
    //! The segment stage's states and commands, called frame by frame
    //! without threads.
    use super::*;
    use crate::daemon::control_channels;
    use crate::pipeline::Header;
    use std::time::Instant;

    const SIZE: (u32, u32) = (160, 120);
    const DT_S: f64 = 1.0 / 30.0;

    /// A grey wall with a little deterministic texture, and optionally a
    /// dark blue block where a person would stand.
    fn frame(person: bool) -> ImageBgr8 {
        let (w, h) = SIZE;
        let mut image = ImageBgr8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let i = ((y * w + x) * 3) as usize;
                let texture = ((x * 7 + y * 13) % 5) as u8;
                let inside = person && (60..100).contains(&x) && (20..110).contains(&y);
                let bgr = if inside {
                    [150, 40, 30]
                } else {
                    [170 + texture, 175 + texture, 180 + texture]
                };
                image.data[i..i + 3].copy_from_slice(&bgr);
            }
        }
        image
    }

    fn msg(index: u64, image: ImageBgr8) -> Msg<ImageBgr8> {
        Msg {
            header: Header {
                seq: index,
                source_seq: index,
                capture_time: Instant::now(),
                frame_time_s: index as f64 * DT_S,
            },
            payload: image,
        }
    }

    #[test]
    fn live_segment_stage_goes_through_the_states_and_relearns_on_command() {
        let board = Arc::new(StatusBoard::new());
        let channels = control_channels();
        let stage = SegmentStage::new(
            &SegmentConfig::default(),
            PhaseMachine::live(0.1, false),
            StageControl {
                board: board.clone(),
                commands: Some(channels.segment),
            },
        );
        let camera = CameraControls::new();
        let mut stage = stage.with_camera_controls(Some(camera.clone()));
        let mut index = 0;
        let mut feed = |stage: &mut SegmentStage, person: bool| {
            let out = stage.process(msg(index, frame(person))).expect("frame");
            index += 1;
            out
        };
        use crate::capture::live::controls::ControlRequest;
        for _ in 0..3 {
            assert!(feed(&mut stage, false).is_none());
            assert_eq!(board.state(), DaemonState::LearningBackground);
        }
        // The camera's automatic controls stay free while the background
        // is learnt and lock on the first frame after it.
        assert_eq!(camera.take_request(), Some(ControlRequest::Unlock));
        assert!(feed(&mut stage, false).is_none());
        assert_eq!(board.state(), DaemonState::WaitingForSubject);
        assert_eq!(camera.take_request(), Some(ControlRequest::Lock));
        assert_eq!(board.frame_size(), Some(SIZE));
        assert!(feed(&mut stage, true).is_none());
        assert_eq!(board.state(), DaemonState::Initialising);
        assert!(feed(&mut stage, false).is_none());
        assert_eq!(board.state(), DaemonState::WaitingForSubject);
        // An API init that cannot be applied (nobody in view) is reported,
        // not fatal, and starts no session.
        let mut points = [glam::Vec2::new(80.0, 60.0); crate::skeleton::JOINT_COUNT];
        points[crate::skeleton::Joint::Head.index()] = glam::Vec2::new(80.0, 20.0);
        let subject = Subject {
            init: crate::skeleton::InitPoints {
                frame: 0,
                points_in_image: points,
            },
            skeleton: crate::skeleton::synthetic_skeleton().expect("skeleton"),
            origin: InitOrigin::Api,
        };
        channels
            .sender
            .segment(SegmentCommand::Init(Box::new(subject)))
            .expect("queued");
        assert!(feed(&mut stage, false).is_none());
        assert_eq!(board.state(), DaemonState::Initialising);
        assert_eq!(board.session(), 0);
        let error = board.last_error().expect("reported");
        assert!(error.contains("init not applied"), "{error}");
        channels
            .sender
            .segment(SegmentCommand::RelearnBackground)
            .expect("queued");
        assert!(feed(&mut stage, false).is_none());
        assert_eq!(board.state(), DaemonState::LearningBackground);
        assert_eq!(board.session(), 0);
        assert_eq!(camera.take_request(), Some(ControlRequest::Unlock));
    }

    #[test]
    fn a_session_the_tracker_could_not_start_ends_and_automatic_init_is_armed_again() {
        let board = Arc::new(StatusBoard::new());
        let channels = control_channels();
        let mut stage = SegmentStage::new(
            &SegmentConfig::default(),
            PhaseMachine::live(0.1, true),
            StageControl {
                board: board.clone(),
                commands: Some(channels.segment),
            },
        );
        let mut index = 0;
        let mut feed = |stage: &mut SegmentStage, person: bool| {
            let out = stage.process(msg(index, frame(person))).expect("frame");
            index += 1;
            out
        };
        for _ in 0..4 {
            feed(&mut stage, false);
        }
        feed(&mut stage, true);
        assert_eq!(board.state(), DaemonState::Initialising);
        let mut points = [glam::Vec2::new(80.0, 60.0); crate::skeleton::JOINT_COUNT];
        points[crate::skeleton::Joint::Head.index()] = glam::Vec2::new(80.0, 25.0);
        let subject = Subject {
            init: crate::skeleton::InitPoints {
                frame: 0,
                points_in_image: points,
            },
            skeleton: crate::skeleton::synthetic_skeleton().expect("skeleton"),
            origin: InitOrigin::Auto,
        };
        stage.machine.auto_placed(subject);
        let started = feed(&mut stage, true).expect("the session's first frame");
        assert!(started.starts);
        let id = started.session.id;
        assert!(feed(&mut stage, true).is_some(), "the session goes on");
        // The tracker refuses the session's start.
        board.report_start_failed(id);
        assert!(feed(&mut stage, true).is_none(), "the session ended");
        assert_eq!(board.state(), DaemonState::Initialising);
        assert_eq!(board.session(), 0);
        assert!(
            stage.machine.wants_auto_init(),
            "automatic initialisation tries again"
        );
    }
}
