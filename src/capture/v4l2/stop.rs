//! Stopping a v4l mmap stream without the v4l crate's `Drop` panicking.
//!
//! v4l 0.14's `impl Drop for io::mmap::Stream` calls `stop()`
//! (`VIDIOC_STREAMOFF`) unconditionally and `panic!`s on any error other
//! than `ENODEV` (19); its `stop()` returns at the failed ioctl before
//! clearing `active`, so a stream that refused to stop is still streaming
//! and a second `STREAMOFF` from `Drop` fails again and panics. Worse, the
//! panic unwinds into the stream's fields: the buffer arena's `Drop`
//! (`munmap`, then `VIDIOC_REQBUFS` with count 0, which the kernel refuses
//! with `EBUSY` on a queue still streaming) panics in the same way, and a
//! panic while unwinding aborts the process. So `catch_unwind` around the
//! drop is no remedy; the only safe course is to stop the stream here
//! first and decide, from that result, whether the crate's `Drop` may run
//! at all ([`after_stop`]):
//!
//! - stop succeeded: drop. The `Drop`'s second `STREAMOFF` on a stopped
//!   queue is a no-op that succeeds (or `ENODEV` if the camera has been
//!   unplugged since, which it ignores), and the arena frees the buffers.
//! - `ENODEV`: the camera is gone; drop. The crate ignores `ENODEV` in both
//!   `Drop`s, and every ioctl on an unregistered node returns `ENODEV`, so
//!   the buffers are unmapped and the file closed.
//! - any other error (`EIO`/`ENXIO` from a USB stack mid-unplug, `EBUSY`,
//!   `EINTR`, a driver refusing): retried [`STOP_ATTEMPTS`] times in all,
//!   since an unplug in progress turns into `ENODEV` and a transient error
//!   into success; if it still fails, the stream is leaked with
//!   `std::mem::forget` so that no `Drop` of the crate runs.
//!
//! What the leak keeps until the process exits: the stream's
//! [`super::V4L2_BUFFERS`] mmap'd driver buffers (a frame each, e.g. 4 ×
//! 600 KB at 640×480 YUYV), and the device's file descriptor (the stream
//! and its arena each hold an `Arc` of the crate's file handle, so the
//! `Device` dropped afterwards no longer closes it); through them the
//! kernel keeps that open instance of the camera, still owning its queue,
//! so reopening the same camera is refused (`EBUSY`) and the reconnect
//! loop keeps retrying until it is replugged or mocapd restarts. That is
//! acceptable for a device that refused to stop: its state is unknown,
//! the memory is bounded (one ring per refused stop; a reopen refused with
//! `EBUSY` never maps a second ring), the alternative is a panic or an
//! abort of the whole daemon, and the kernel frees everything at exit.
//! `unsafe_code` is forbidden in this crate, so there is no way to unmap
//! or close behind the crate's back.
//!
//! The same `Drop` (panic on non-`ENODEV`) is in v4l's `io::userptr`
//! stream and arena, not used here; `device::Handle`'s `Drop` unwraps
//! `close()`, which a V4L2 node does not fail.

use std::io;
use std::time::Duration;

use v4l::io::mmap::Stream;

/// `ENODEV`: the one stop error the v4l crate's `Drop` tolerates.
const ENODEV: i32 = 19;

/// Stop attempts before a refusing stream is leaked.
pub(crate) const STOP_ATTEMPTS: u32 = 3;

/// The pause between stop attempts: long enough for an unplug in progress
/// to finish unregistering the node (then `ENODEV`), short enough not to
/// hold up a reconnect or shutdown.
const STOP_RETRY_PAUSE: Duration = Duration::from_millis(20);

/// What to do with a stream once a stop attempt has returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum AfterStop {
    /// Let the crate's `Drop` run: it cannot panic now.
    Drop,
    /// Try stopping again.
    Retry,
    /// Never let the crate's `Drop` run (it would panic): forget it.
    Leak,
}

/// The decision, given attempt number `attempt` (1-based) and its result.
pub(crate) fn after_stop(result: &io::Result<()>, attempt: u32) -> AfterStop {
    match result {
        Ok(()) => AfterStop::Drop,
        Err(e) if e.raw_os_error() == Some(ENODEV) => AfterStop::Drop,
        Err(_) if attempt < STOP_ATTEMPTS => AfterStop::Retry,
        Err(_) => AfterStop::Leak,
    }
}

/// How a stream ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stopped {
    /// Stopped and its buffers released.
    Clean,
    /// The device was gone (`ENODEV`); buffers released all the same.
    Gone,
    /// The device refused to stop: the stream is leaked (see the module).
    Leaked,
}

/// A stream that can be stopped: the v4l crate's, or a test's fake.
pub(crate) trait StopStream {
    fn stop(&mut self) -> io::Result<()>;
}

impl StopStream for Stream<'_> {
    fn stop(&mut self) -> io::Result<()> {
        v4l::io::traits::Stream::stop(self)
    }
}

/// Stops `stream` of camera `device` (its path) and disposes of it
/// without a panic; every way this crate ends a stream goes through here.
/// A failure is logged naming the device and the OS error.
pub(crate) fn stop_stream(stream: Stream<'static>, device: &str) -> Stopped {
    stop_with(stream, device, STOP_RETRY_PAUSE)
}

pub(crate) fn stop_with<S: StopStream>(mut stream: S, device: &str, pause: Duration) -> Stopped {
    let mut attempt = 1;
    loop {
        let result = stream.stop();
        let decision = after_stop(&result, attempt);
        let Err(e) = result else {
            drop(stream);
            return Stopped::Clean;
        };
        match decision {
            AfterStop::Drop => {
                tracing::warn!(
                    camera = %device,
                    "stopping the stream of {device} failed, the device is gone: {e}; \
                     its buffers are released"
                );
                drop(stream);
                return Stopped::Gone;
            }
            AfterStop::Retry => {
                tracing::debug!(
                    camera = %device,
                    "stopping the stream of {device} failed (attempt {attempt} of \
                     {STOP_ATTEMPTS}): {e}; retrying"
                );
                attempt += 1;
                std::thread::sleep(pause);
            }
            AfterStop::Leak => {
                tracing::error!(
                    camera = %device,
                    "the stream of {device} refused to stop ({STOP_ATTEMPTS} attempts): {e}; \
                     its buffers and file stay open until mocapd exits \
                     (replug the camera or restart mocapd to use it again)"
                );
                std::mem::forget(stream);
                return Stopped::Leaked;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;
    use std::sync::{Arc, Mutex};

    const EIO: i32 = 5;
    const EINTR: i32 = 4;
    const EBUSY: i32 = 16;

    /// What a fake stream saw.
    #[derive(Debug, Default)]
    struct Seen {
        stops: u32,
        dropped: bool,
    }

    /// A stream whose stops return scripted results (then `then` forever),
    /// and whose `Drop` is the v4l crate's: stop, ignore `ENODEV`, panic
    /// on anything else.
    struct FakeStream {
        script: VecDeque<Option<i32>>,
        then: Option<i32>,
        seen: Arc<Mutex<Seen>>,
    }

    impl FakeStream {
        fn new(script: &[Option<i32>], then: Option<i32>) -> (FakeStream, Arc<Mutex<Seen>>) {
            let seen = Arc::new(Mutex::new(Seen::default()));
            let stream = FakeStream {
                script: script.iter().copied().collect(),
                then,
                seen: seen.clone(),
            };
            (stream, seen)
        }
    }

    impl StopStream for FakeStream {
        fn stop(&mut self) -> io::Result<()> {
            self.seen.lock().expect("seen").stops += 1;
            match self.script.pop_front().unwrap_or(self.then) {
                None => Ok(()),
                Some(errno) => Err(io::Error::from_raw_os_error(errno)),
            }
        }
    }

    impl Drop for FakeStream {
        fn drop(&mut self) {
            self.seen.lock().expect("seen").dropped = true;
            // v4l 0.14 src/io/mmap/stream.rs, `impl Drop for Stream`.
            if let Err(e) = self.stop() {
                if let Some(code) = e.raw_os_error() {
                    if code == 19 {
                        return;
                    }
                }
                panic!("{:?}", e)
            }
        }
    }

    fn stops_and_dropped(seen: &Arc<Mutex<Seen>>) -> (u32, bool) {
        let seen = seen.lock().expect("seen");
        (seen.stops, seen.dropped)
    }

    #[test]
    fn the_decision_drops_on_success_or_enodev_retries_then_leaks() {
        let err = |errno| Err(io::Error::from_raw_os_error(errno));
        assert_eq!(after_stop(&Ok(()), 1), AfterStop::Drop);
        assert_eq!(after_stop(&err(ENODEV), 1), AfterStop::Drop);
        assert_eq!(after_stop(&err(ENODEV), STOP_ATTEMPTS), AfterStop::Drop);
        for errno in [EIO, EINTR, EBUSY, 6] {
            assert_eq!(after_stop(&err(errno), 1), AfterStop::Retry, "{errno}");
            assert_eq!(after_stop(&err(errno), STOP_ATTEMPTS), AfterStop::Leak);
        }
        let other = Err(io::Error::other("not an OS error"));
        assert_eq!(after_stop(&other, STOP_ATTEMPTS), AfterStop::Leak);
    }

    #[test]
    fn the_fake_panics_in_drop_like_the_crate_when_stopping_is_refused() {
        // Dropped as the crate's stream would be without `stop_stream`.
        let (stream, seen) = FakeStream::new(&[], Some(EBUSY));
        let dropped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| drop(stream)));
        assert!(dropped.is_err(), "the crate's Drop panics on EBUSY");
        assert_eq!(stops_and_dropped(&seen), (1, true));
    }

    #[test]
    fn a_stream_that_stops_is_dropped_and_its_drop_stops_again_harmlessly() {
        let (stream, seen) = FakeStream::new(&[], None);
        assert!(matches!(
            stop_with(stream, "/dev/video0", Duration::ZERO),
            Stopped::Clean
        ));
        assert_eq!(stops_and_dropped(&seen), (2, true));
    }

    #[test]
    fn an_unplugged_camera_is_dropped_without_a_panic() {
        let (stream, seen) = FakeStream::new(&[], Some(ENODEV));
        let stopped = stop_with(stream, "/dev/video0", Duration::ZERO);
        assert!(matches!(stopped, Stopped::Gone), "{stopped:?}");
        assert_eq!(stops_and_dropped(&seen), (2, true));
    }

    #[test]
    fn an_unplug_in_progress_is_retried_until_enodev() {
        // EIO while the USB stack tears down, then ENODEV.
        let (stream, seen) = FakeStream::new(&[Some(EIO)], Some(ENODEV));
        assert!(matches!(
            stop_with(stream, "/dev/video0", Duration::ZERO),
            Stopped::Gone
        ));
        assert_eq!(stops_and_dropped(&seen), (3, true));
    }

    #[test]
    fn a_transient_failure_is_retried_and_then_stops_cleanly() {
        let (stream, seen) = FakeStream::new(&[Some(EINTR), Some(EINTR)], None);
        assert!(matches!(
            stop_with(stream, "/dev/video0", Duration::ZERO),
            Stopped::Clean
        ));
        // Three stops here, the fourth in the crate's Drop.
        assert_eq!(stops_and_dropped(&seen), (4, true));
    }

    #[test]
    fn a_camera_refusing_to_stop_is_leaked_and_logged_never_a_panic() {
        let log = Arc::new(Mutex::new(Vec::<u8>::new()));
        let writer = log.clone();
        let subscriber = tracing_subscriber::fmt()
            .with_ansi(false)
            .with_writer(move || LogWriter(writer.clone()))
            .finish();
        let (stream, seen) = FakeStream::new(&[], Some(EBUSY));
        let stopped = tracing::subscriber::with_default(subscriber, || {
            stop_with(stream, "/dev/video7", Duration::ZERO)
        });
        assert!(matches!(stopped, Stopped::Leaked), "{stopped:?}");
        // Forgotten: the crate's Drop (and its panic) never ran.
        assert_eq!(stops_and_dropped(&seen), (STOP_ATTEMPTS, false));
        let text = String::from_utf8(log.lock().expect("log").clone()).expect("utf-8");
        let error = text
            .lines()
            .find(|line| line.contains("ERROR"))
            .unwrap_or_default();
        assert!(
            error.contains("/dev/video7") && error.contains("os error 16"),
            "{text}"
        );
    }

    struct LogWriter(Arc<Mutex<Vec<u8>>>);

    impl io::Write for LogWriter {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.0.lock().expect("log").extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }
}
