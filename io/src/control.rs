//! Progress events and cancellation for long library calls: one [`Control`] is handed down
//! through a chain (extraction, matching, verification, mapping, ...); each step reports its
//! counts to it and asks it, between units of work (an image, a pair, a registration), whether
//! to stop. A stopped call returns [`Cancelled`] and writes nothing under a final name (outputs
//! are only renamed into place once complete: [`crate::atomic`]).
//!
//! Cloning a `Control` shares its stop flag and its observer, so a clone handed to another thread
//! (a signal handler, a Python interpreter's main thread, a GUI) can stop the call.

use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Instant;

/// One progress event: `done` of `total` units of `step` in `stage` (e.g. "sparse",
/// "verification, round 0", 120 of 5945 pairs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress<'a> {
    /// The stage, as the CLI names it ("sparse", "densify", ...).
    pub stage: &'a str,
    /// The step inside the stage ("extraction", "matching, round 0", "mapping", ...).
    pub step: &'a str,
    /// Units done so far.
    pub done: usize,
    /// Units in all (0 when not known).
    pub total: usize,
}

/// The error of a call stopped through [`Control::cancel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cancelled")]
pub struct Cancelled;

type Observer = dyn Fn(&Progress<'_>) + Send + Sync;

/// Progress observer and stop flag of a long call. `Control::default()` observes nothing and
/// is never stopped but through [`Control::cancel`].
#[derive(Clone, Default)]
pub struct Control {
    stop: Arc<AtomicBool>,
    observer: Option<Arc<Observer>>,
}

impl fmt::Debug for Control {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Control")
            .field("cancelled", &self.is_cancelled())
            .field("observer", &self.observer.is_some())
            .finish()
    }
}

impl Control {
    /// A control that calls `observer` for every progress event (from any thread: keep it
    /// cheap, e.g. send the event to a channel).
    pub fn with_observer(observer: impl Fn(&Progress<'_>) + Send + Sync + 'static) -> Self {
        Self {
            stop: Arc::default(),
            observer: Some(Arc::new(observer)),
        }
    }

    /// A control that cancels itself at the first event for which `stop_at` is true (a
    /// budget such as "stop after 10 images", and the cancellation tests); the returned cell
    /// holds the moment it did.
    pub fn cancel_when(
        stop_at: impl Fn(&Progress<'_>) -> bool + Send + Sync + 'static,
    ) -> (Self, Arc<OnceLock<Instant>>) {
        let stop = Arc::new(AtomicBool::new(false));
        let at = Arc::new(OnceLock::new());
        let (flag, moment) = (stop.clone(), at.clone());
        let observer = move |p: &Progress<'_>| {
            if !flag.load(Ordering::Relaxed) && stop_at(p) {
                let _ = moment.set(Instant::now());
                flag.store(true, Ordering::Relaxed);
            }
        };
        let control = Self {
            stop,
            observer: Some(Arc::new(observer)),
        };
        (control, at)
    }

    /// Asks every call running under this control (and its clones) to stop at its next check.
    pub fn cancel(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    /// True once [`Control::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// `Err(Cancelled)` once cancelled: called between units of work.
    pub fn check(&self) -> Result<(), Cancelled> {
        if self.is_cancelled() {
            Err(Cancelled)
        } else {
            Ok(())
        }
    }

    /// Reports `done` of `total` units of `step` in `stage` to the observer, if any.
    pub fn progress(&self, stage: &str, step: &str, done: usize, total: usize) {
        if let Some(observer) = &self.observer {
            observer(&Progress {
                stage,
                step,
                done,
                total,
            });
        }
    }
}

/// True when `error` or any error in its source chain is [`Cancelled`].
pub fn is_cancelled_error(error: &(dyn std::error::Error + 'static)) -> bool {
    let mut current = Some(error);
    while let Some(e) = current {
        if e.is::<Cancelled>() {
            return true;
        }
        current = e.source();
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn clones_share_the_stop_flag_and_the_observer() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let sink = seen.clone();
        let control = Control::with_observer(move |p| {
            sink.lock()
                .unwrap()
                .push((p.step.to_string(), p.done, p.total))
        });
        let clone = control.clone();
        assert_eq!(control.check(), Ok(()));
        clone.progress("sparse", "matching", 3, 10);
        clone.cancel();
        assert_eq!(control.check(), Err(Cancelled));
        assert_eq!(*seen.lock().unwrap(), vec![("matching".to_string(), 3, 10)]);
    }

    #[test]
    fn cancel_when_stops_at_the_first_matching_event() {
        let (control, at) = Control::cancel_when(|p| p.done >= 2);
        control.progress("s", "x", 1, 5);
        assert!(!control.is_cancelled() && at.get().is_none());
        control.progress("s", "x", 2, 5);
        assert!(control.is_cancelled() && at.get().is_some());
    }

    #[test]
    fn cancelled_is_found_in_a_source_chain() {
        #[derive(Debug, thiserror::Error)]
        #[error("mapping failed")]
        struct Outer(#[source] Cancelled);
        assert!(is_cancelled_error(&Outer(Cancelled)));
        let other = std::io::Error::other("disk");
        assert!(!is_cancelled_error(&other));
    }
}
