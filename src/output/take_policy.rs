//! When the recorder opens and closes takes (issue 6, item 6): a take per
//! tracking session, closed when the subject has been lost for a while or
//! on `POST /record/stop`. A pure policy, unit-tested without files.

/// A command for the take recorder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TakeCommand {
    /// Open a take now if a session is under way (`POST /record/start`).
    Start,
    /// Close the current take (`POST /record/stop`).
    Stop,
}

/// What the recorder does before recording a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TakeAction {
    /// Nothing changes: record the frame into the open take, if any.
    Keep,
    /// Open a new take, then record the frame into it.
    Open,
    /// Close the open take; the frame is not recorded.
    Close,
    /// Close the open take and open a new one (a new session), then
    /// record the frame into the new one.
    CloseAndOpen,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct OpenTake {
    session: u64,
    /// Media time of the first lost frame of the current lost spell.
    lost_since_s: Option<f64>,
}

/// The take policy of `[record]`.
#[derive(Debug, Clone, PartialEq)]
pub struct TakePolicy {
    auto: bool,
    close_after_lost_s: f64,
    open: Option<OpenTake>,
    last_session: Option<u64>,
    /// `/record/stop` holds automatic takes back until the next session or
    /// `/record/start`.
    held: bool,
    start_requested: bool,
}

impl TakePolicy {
    /// `auto`: open a take whenever tracking starts; `close_after_lost_s`:
    /// how long the subject may be lost before the take is closed.
    pub fn new(auto: bool, close_after_lost_s: f64) -> TakePolicy {
        TakePolicy {
            auto,
            close_after_lost_s,
            open: None,
            last_session: None,
            held: false,
            start_requested: false,
        }
    }

    /// A take is open.
    pub fn is_open(&self) -> bool {
        self.open.is_some()
    }

    /// Applies an API command; `Some(TakeAction::Close)` when the open take
    /// is to be closed now. `Start` opens the take at the next tracked
    /// frame.
    pub fn command(&mut self, command: TakeCommand) -> Option<TakeAction> {
        match command {
            TakeCommand::Stop => {
                self.held = true;
                self.start_requested = false;
                self.open.take().map(|_| TakeAction::Close)
            }
            TakeCommand::Start => {
                self.held = false;
                self.start_requested = self.open.is_none();
                None
            }
        }
    }

    /// The session has ended (the background is learnt again): its take,
    /// if open, is closed by the caller.
    pub fn end_session(&mut self) {
        self.open = None;
    }

    /// Decides for a frame of `session` at `frame_time_s`, `lost` or not.
    pub fn frame(&mut self, session: u64, frame_time_s: f64, lost: bool) -> TakeAction {
        if self.last_session != Some(session) {
            // A new init: a new subject (and skeleton) gets a new take even
            // after a /record/stop.
            self.last_session = Some(session);
            self.held = false;
        }
        let close = match self.open.as_mut() {
            None => false,
            Some(open) if open.session != session => true,
            Some(open) if lost => {
                let since_s = *open.lost_since_s.get_or_insert(frame_time_s);
                frame_time_s - since_s > self.close_after_lost_s
            }
            Some(open) => {
                open.lost_since_s = None;
                false
            }
        };
        if close {
            self.open = None;
        }
        let open_now =
            self.open.is_none() && !lost && (self.start_requested || (self.auto && !self.held));
        if open_now {
            self.open = Some(OpenTake {
                session,
                lost_since_s: None,
            });
            self.start_requested = false;
        }
        match (close, open_now) {
            (false, false) => TakeAction::Keep,
            (false, true) => TakeAction::Open,
            (true, false) => TakeAction::Close,
            (true, true) => TakeAction::CloseAndOpen,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_S: f64 = 0.1;

    #[test]
    fn a_session_opens_a_take_and_a_long_loss_closes_it() {
        let mut policy = TakePolicy::new(true, 0.25);
        assert_eq!(policy.frame(1, 0.0, false), TakeAction::Open);
        assert_eq!(policy.frame(1, DT_S, false), TakeAction::Keep);
        // Lost for 0.2 s: still open; a short loss is part of the take.
        for i in 2..5 {
            assert_eq!(policy.frame(1, i as f64 * DT_S, true), TakeAction::Keep);
        }
        assert_eq!(policy.frame(1, 0.5, false), TakeAction::Keep);
        for i in 6..9 {
            assert_eq!(policy.frame(1, i as f64 * DT_S, true), TakeAction::Keep);
        }
        assert_eq!(policy.frame(1, 0.9, true), TakeAction::Close);
        assert!(!policy.is_open());
        assert_eq!(policy.frame(1, 1.0, true), TakeAction::Keep);
        // Re-acquired: a new take.
        assert_eq!(policy.frame(1, 1.1, false), TakeAction::Open);
    }

    #[test]
    fn a_new_session_gets_a_new_take() {
        let mut policy = TakePolicy::new(true, 1.0);
        assert_eq!(policy.frame(1, 0.0, false), TakeAction::Open);
        assert_eq!(policy.frame(2, 0.1, false), TakeAction::CloseAndOpen);
        // A new session that starts lost closes the old take and waits.
        assert_eq!(policy.frame(3, 0.2, true), TakeAction::Close);
        assert_eq!(policy.frame(3, 0.3, false), TakeAction::Open);
    }

    #[test]
    fn stop_holds_automatic_takes_until_start_or_a_new_session() {
        let mut policy = TakePolicy::new(true, 1.0);
        assert_eq!(policy.frame(1, 0.0, false), TakeAction::Open);
        assert_eq!(policy.command(TakeCommand::Stop), Some(TakeAction::Close));
        assert_eq!(policy.command(TakeCommand::Stop), None);
        assert_eq!(policy.frame(1, 0.1, false), TakeAction::Keep);
        assert!(!policy.is_open());
        assert_eq!(policy.command(TakeCommand::Start), None);
        assert_eq!(policy.frame(1, 0.2, false), TakeAction::Open);
        // Start while a take is open changes nothing.
        assert_eq!(policy.command(TakeCommand::Start), None);
        assert_eq!(policy.frame(1, 0.3, false), TakeAction::Keep);
        assert_eq!(policy.command(TakeCommand::Stop), Some(TakeAction::Close));
        assert_eq!(policy.frame(2, 0.4, false), TakeAction::Open);
        policy.end_session();
        assert!(!policy.is_open());
        assert_eq!(policy.frame(3, 0.5, false), TakeAction::Open);
    }

    #[test]
    fn without_auto_only_start_opens_and_waits_for_a_tracked_frame() {
        let mut policy = TakePolicy::new(false, 1.0);
        assert_eq!(policy.frame(1, 0.0, false), TakeAction::Keep);
        policy.command(TakeCommand::Start);
        assert_eq!(policy.frame(1, 0.1, true), TakeAction::Keep);
        assert_eq!(policy.frame(1, 0.2, false), TakeAction::Open);
        assert_eq!(policy.frame(2, 0.3, false), TakeAction::Close);
    }
}
