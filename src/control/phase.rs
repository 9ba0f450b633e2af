//! What the segment stage does with each frame: learn the background, look
//! for the subject, start a session, or segment for tracking. A pure state
//! machine, unit-tested without threads.

use super::{DaemonState, SegmentCommand, Subject};

/// Where the head of the pipeline is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// `--init FILE`: every frame before the file's initial frame is
    /// background (the seed paper's input conditions), as `mocapd convert` has always done.
    LearningUntilFrame(u64),
    /// No init yet: the first `background_s` seconds of frames are
    /// background; `since_s` is the first such frame's time.
    Learning { since_s: Option<f64> },
    /// The background is learnt; nobody in view.
    Waiting,
    /// Someone in view, no initial points yet.
    Initialising,
    /// A session is under way.
    Tracking,
}

/// The segment stage's job for one frame.
#[derive(Debug)]
pub enum SegmentAction {
    /// Add the frame to the background model; pass nothing on.
    LearnBackground,
    /// Segment the frame only to see whether someone is in view (then call
    /// [`PhaseMachine::subject_seen`]); pass nothing on.
    LookForSubject,
    /// Learn the subject at this frame from these points, then segment it
    /// and pass it on as the first frame of a new session (call
    /// [`PhaseMachine::session_failed`] if the subject cannot be learnt).
    StartSession(Box<Subject>),
    /// Segment the frame and pass it on.
    Track,
}

/// The phase machine of the segment stage.
#[derive(Debug)]
pub struct PhaseMachine {
    phase: Phase,
    background_s: f64,
    pending: Option<Box<Subject>>,
    /// `--init auto`: initialise automatically whenever someone is in view
    /// and no session runs.
    auto: bool,
    /// A `{"auto": true}` request not yet served.
    auto_requested: bool,
}

impl PhaseMachine {
    /// `--init FILE`: learn the background until the file's frame, then
    /// start the session there.
    pub fn from_file(subject: Subject, background_s: f64) -> PhaseMachine {
        PhaseMachine {
            phase: Phase::LearningUntilFrame(subject.init.frame),
            background_s,
            pending: Some(Box::new(subject)),
            auto: false,
            auto_requested: false,
        }
    }

    /// No init yet: learn the background for `background_s` seconds of
    /// frames, then wait for the subject and an init: from the API, or with
    /// `auto` placed automatically (see [`PhaseMachine::wants_auto_init`]).
    pub fn live(background_s: f64, auto: bool) -> PhaseMachine {
        PhaseMachine {
            phase: Phase::Learning { since_s: None },
            background_s,
            pending: None,
            auto,
            auto_requested: false,
        }
    }

    /// Whether automatic initialisation is on for the daemon's life.
    pub fn auto(&self) -> bool {
        self.auto
    }

    /// Whether the segment stage should try to place the initial points on
    /// this frame: someone is in view with no session and `auto` is on, or
    /// a `{"auto": true}` request waits (also during a session), and no
    /// init is pending already.
    pub fn wants_auto_init(&self) -> bool {
        self.pending.is_none()
            && match self.phase {
                Phase::Initialising => self.auto || self.auto_requested,
                Phase::Tracking => self.auto_requested,
                _ => false,
            }
    }

    /// The points were placed automatically: the session starts at the
    /// next frame, as for an API init.
    pub fn auto_placed(&mut self, subject: Subject) {
        self.auto_requested = false;
        self.pending = Some(Box::new(subject));
    }

    /// With `auto` on, the subject left during a session: end it and wait
    /// for someone to step in again (who is then initialised afresh).
    pub fn subject_left(&mut self) {
        if self.phase == Phase::Tracking {
            self.phase = Phase::Waiting;
        }
    }

    /// The phase now.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The daemon state this phase stands for. In [`Phase::Tracking`] the
    /// tracker decides between tracking and lost: `None`.
    pub fn state(&self) -> Option<DaemonState> {
        match self.phase {
            Phase::LearningUntilFrame(_) | Phase::Learning { .. } => {
                Some(DaemonState::LearningBackground)
            }
            Phase::Waiting => Some(DaemonState::WaitingForSubject),
            Phase::Initialising => Some(DaemonState::Initialising),
            Phase::Tracking => None,
        }
    }

    /// Applies a command from the API. A relearn drops any init not yet
    /// applied: the points were marked against the old scene.
    pub fn command(&mut self, command: SegmentCommand) {
        match command {
            SegmentCommand::RelearnBackground => {
                self.phase = Phase::Learning { since_s: None };
                self.pending = None;
            }
            SegmentCommand::Init(subject) => self.pending = Some(subject),
            SegmentCommand::AutoInit => self.auto_requested = true,
        }
    }

    /// Decides what to do with the frame `source_seq` at `frame_time_s`.
    pub fn next_action(&mut self, source_seq: u64, frame_time_s: f64) -> SegmentAction {
        match self.phase {
            Phase::LearningUntilFrame(frame) => {
                if source_seq < frame {
                    return SegmentAction::LearnBackground;
                }
                // On a live edge the initial frame itself may have been
                // dropped: the first frame at or after it stands in.
                self.start_or(SegmentAction::LookForSubject, Phase::Waiting)
            }
            Phase::Learning { since_s } => {
                let since_s = since_s.unwrap_or(frame_time_s);
                if frame_time_s - since_s < self.background_s {
                    self.phase = Phase::Learning {
                        since_s: Some(since_s),
                    };
                    return SegmentAction::LearnBackground;
                }
                self.start_or(SegmentAction::LookForSubject, Phase::Waiting)
            }
            Phase::Waiting | Phase::Initialising => {
                self.start_or(SegmentAction::LookForSubject, self.phase)
            }
            Phase::Tracking => self.start_or(SegmentAction::Track, Phase::Tracking),
        }
    }

    /// A pending init starts a session now; otherwise `otherwise` in
    /// `phase`.
    fn start_or(&mut self, otherwise: SegmentAction, phase: Phase) -> SegmentAction {
        match self.pending.take() {
            Some(subject) => {
                self.phase = Phase::Tracking;
                SegmentAction::StartSession(subject)
            }
            None => {
                self.phase = phase;
                otherwise
            }
        }
    }

    /// After [`SegmentAction::LookForSubject`]: whether the frame showed
    /// a silhouette.
    pub fn subject_seen(&mut self, present: bool) {
        if matches!(self.phase, Phase::Waiting | Phase::Initialising) {
            self.phase = if present {
                Phase::Initialising
            } else {
                Phase::Waiting
            };
        }
    }

    /// The session of a [`SegmentAction::StartSession`] could not start:
    /// wait for another init.
    pub fn session_failed(&mut self) {
        self.phase = Phase::Initialising;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::InitOrigin;
    use crate::skeleton::InitPoints;

    fn subject(frame: u64, origin: InitOrigin) -> Subject {
        let skeleton = crate::skeleton::synthetic_skeleton().expect("skeleton");
        Subject {
            init: InitPoints {
                frame,
                points_in_image: [glam::Vec2::new(10.0, 10.0); crate::skeleton::JOINT_COUNT],
            },
            skeleton,
            origin,
        }
    }

    const DT_S: f64 = 1.0 / 30.0;

    fn action_name(action: &SegmentAction) -> &'static str {
        match action {
            SegmentAction::LearnBackground => "learn",
            SegmentAction::LookForSubject => "look",
            SegmentAction::StartSession(_) => "start",
            SegmentAction::Track => "track",
        }
    }

    #[test]
    fn file_init_learns_until_its_frame_then_tracks() {
        let mut machine = PhaseMachine::from_file(subject(3, InitOrigin::File), 1.0);
        let actions: Vec<&str> = (0..6)
            .map(|i| action_name(&machine.next_action(i, i as f64 * DT_S)))
            .collect();
        assert_eq!(
            actions,
            ["learn", "learn", "learn", "start", "track", "track"]
        );
        assert_eq!(machine.state(), None);
    }

    #[test]
    fn file_init_frame_dropped_on_the_edge_starts_at_the_next_frame() {
        let mut machine = PhaseMachine::from_file(subject(3, InitOrigin::File), 1.0);
        assert!(matches!(
            machine.next_action(2, 0.0),
            SegmentAction::LearnBackground
        ));
        assert!(matches!(
            machine.next_action(5, 0.1),
            SegmentAction::StartSession(_)
        ));
    }

    #[test]
    fn live_learns_for_background_s_then_waits_then_initialises() {
        let background_s = 0.5;
        let mut machine = PhaseMachine::live(background_s, false);
        let mut learnt = 0;
        let mut i = 0;
        // Media time starts wherever the source starts, not at 0.
        let t0 = 7.0;
        while let SegmentAction::LearnBackground = machine.next_action(i, t0 + i as f64 * DT_S) {
            assert_eq!(machine.state(), Some(DaemonState::LearningBackground));
            learnt += 1;
            i += 1;
        }
        assert_eq!(learnt, (background_s / DT_S).ceil() as usize);
        assert_eq!(machine.state(), Some(DaemonState::WaitingForSubject));
        machine.subject_seen(false);
        assert_eq!(machine.state(), Some(DaemonState::WaitingForSubject));
        assert!(matches!(
            machine.next_action(i + 1, 9.0),
            SegmentAction::LookForSubject
        ));
        machine.subject_seen(true);
        assert_eq!(machine.state(), Some(DaemonState::Initialising));
        machine.subject_seen(false);
        assert_eq!(machine.state(), Some(DaemonState::WaitingForSubject));
        machine.subject_seen(true);
        machine.command(SegmentCommand::Init(Box::new(subject(0, InitOrigin::Api))));
        assert!(matches!(
            machine.next_action(i + 2, 9.1),
            SegmentAction::StartSession(_)
        ));
        assert!(matches!(
            machine.next_action(i + 3, 9.2),
            SegmentAction::Track
        ));
        // Seeing the subject or not no longer matters while tracking.
        machine.subject_seen(false);
        assert_eq!(machine.phase(), Phase::Tracking);
    }

    #[test]
    fn init_during_learning_waits_for_the_background() {
        let mut machine = PhaseMachine::live(0.1, false);
        machine.command(SegmentCommand::Init(Box::new(subject(0, InitOrigin::Api))));
        assert!(matches!(
            machine.next_action(0, 0.0),
            SegmentAction::LearnBackground
        ));
        assert!(matches!(
            machine.next_action(1, 0.05),
            SegmentAction::LearnBackground
        ));
        assert!(matches!(
            machine.next_action(2, 0.1),
            SegmentAction::StartSession(_)
        ));
    }

    #[test]
    fn a_new_init_restarts_and_a_relearn_forgets_the_pending_init() {
        let mut machine = PhaseMachine::from_file(subject(0, InitOrigin::File), 0.1);
        assert!(matches!(
            machine.next_action(0, 0.0),
            SegmentAction::StartSession(_)
        ));
        machine.command(SegmentCommand::Init(Box::new(subject(0, InitOrigin::Api))));
        assert!(matches!(
            machine.next_action(1, 0.03),
            SegmentAction::StartSession(_)
        ));
        machine.command(SegmentCommand::Init(Box::new(subject(0, InitOrigin::Api))));
        machine.command(SegmentCommand::RelearnBackground);
        assert_eq!(machine.state(), Some(DaemonState::LearningBackground));
        assert!(matches!(
            machine.next_action(2, 0.06),
            SegmentAction::LearnBackground
        ));
        assert!(matches!(
            machine.next_action(3, 0.2),
            SegmentAction::LookForSubject
        ));
    }

    #[test]
    fn a_failed_session_waits_for_another_init() {
        let mut machine = PhaseMachine::live(0.0, false);
        machine.command(SegmentCommand::Init(Box::new(subject(0, InitOrigin::Api))));
        assert!(matches!(
            machine.next_action(0, 0.0),
            SegmentAction::StartSession(_)
        ));
        machine.session_failed();
        assert_eq!(machine.state(), Some(DaemonState::Initialising));
        assert!(matches!(
            machine.next_action(1, 0.03),
            SegmentAction::LookForSubject
        ));
    }

    #[test]
    fn auto_mode_wants_a_placement_only_with_someone_in_view_and_no_session() {
        let mut machine = PhaseMachine::live(0.0, true);
        assert!(matches!(
            machine.next_action(0, 0.0),
            SegmentAction::LookForSubject
        ));
        assert!(!machine.wants_auto_init(), "nobody in view yet");
        machine.subject_seen(true);
        assert!(machine.wants_auto_init());
        machine.auto_placed(subject(1, InitOrigin::Auto));
        assert!(!machine.wants_auto_init(), "an init is pending");
        assert!(matches!(
            machine.next_action(1, 0.1),
            SegmentAction::StartSession(_)
        ));
        assert!(!machine.wants_auto_init(), "tracking, nothing requested");
        machine.subject_left();
        assert_eq!(machine.state(), Some(DaemonState::WaitingForSubject));
        machine.subject_seen(true);
        assert!(machine.wants_auto_init(), "back in view: initialised again");
    }

    #[test]
    fn an_auto_request_is_served_once_also_during_a_session() {
        let mut machine = PhaseMachine::live(0.0, false);
        machine.next_action(0, 0.0);
        machine.subject_seen(true);
        assert!(
            !machine.wants_auto_init(),
            "manual mode waits for POST /init"
        );
        machine.command(SegmentCommand::Init(Box::new(subject(0, InitOrigin::Api))));
        assert!(matches!(
            machine.next_action(1, 0.1),
            SegmentAction::StartSession(_)
        ));
        machine.command(SegmentCommand::AutoInit);
        assert!(machine.wants_auto_init(), "requested while tracking");
        machine.auto_placed(subject(2, InitOrigin::Auto));
        assert!(matches!(
            machine.next_action(2, 0.2),
            SegmentAction::StartSession(_)
        ));
        assert!(!machine.wants_auto_init(), "served");
    }
}
