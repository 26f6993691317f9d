//! Long calls that Ctrl-C stops and that report progress to a Python callback.
//!
//! The work runs on a worker thread under a [`Control`]; the calling thread (Python's main
//! thread, where signal handlers run) sleeps without the GIL in short slices, and between them
//! takes the GIL to run pending signal handlers (`KeyboardInterrupt`) and to call the progress
//! callback with the latest event of each step. On an exception from either, the control is
//! cancelled, the worker returns `Cancelled` at its next check (an image, a pair, a
//! registration, a view) and the exception is raised once it has, or after [`GRACE`] at most:
//! a unit of work (one photo's SIFT at full size) can take longer than a person at Ctrl-C
//! should wait, so the worker may then finish stopping in the background. Outputs are only
//! renamed into place when complete, and a cancelled worker writes none.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use pyo3::prelude::*;
use sherd_io::Control;

use crate::common::with_threads;
use crate::errors::{raise, Kind};

/// How long the calling thread sleeps between two looks at signals and progress.
const POLL: Duration = Duration::from_millis(20);

/// How long an interrupted call waits for its worker to stop before it raises anyway.
pub const GRACE: Duration = Duration::from_millis(300);

/// One progress event, owned (the worker's events are borrowed).
#[derive(Debug, Clone, PartialEq, Eq)]
struct Event {
    stage: String,
    step: String,
    done: usize,
    total: usize,
}

/// Events not yet handed to the callback: the latest of each step, in order.
#[derive(Default)]
struct Pending(Mutex<Vec<Event>>);

impl Pending {
    fn push(&self, p: &sherd_io::Progress<'_>) {
        let Ok(mut events) = self.0.lock() else {
            return;
        };
        match events.last_mut() {
            Some(last) if last.stage == p.stage && last.step == p.step => {
                last.done = p.done;
                last.total = p.total;
            }
            _ => events.push(Event {
                stage: p.stage.to_string(),
                step: p.step.to_string(),
                done: p.done,
                total: p.total,
            }),
        }
    }

    fn take(&self) -> Vec<Event> {
        self.0
            .lock()
            .map(|mut e| std::mem::take(&mut *e))
            .unwrap_or_default()
    }
}

/// Runs `work` under a control that Ctrl-C (and an exception of `progress`) cancels;
/// `progress(stage, step, done, total)` is called on this thread with the GIL held. `threads`:
/// as in `common::with_threads`. Errors of the work become sherd's exceptions.
pub fn run_cancellable<T: Send + 'static>(
    py: Python<'_>,
    threads: Option<usize>,
    progress: Option<&Bound<'_, PyAny>>,
    work: impl FnOnce(&Control) -> anyhow::Result<T> + Send + 'static,
) -> PyResult<T> {
    let pending = Arc::new(Pending::default());
    let control = {
        let pending = pending.clone();
        Control::with_observer(move |p| pending.push(p))
    };
    let worker_control = control.clone();
    let worker = std::thread::Builder::new()
        .name("sherd-worker".into())
        .spawn(move || with_threads(threads, || work(&worker_control)))
        .map_err(|e| crate::errors::value_error(format!("cannot start a worker thread: {e}")))?;
    let mut raised: Option<(PyErr, Instant)> = None;
    loop {
        let finished = worker.is_finished();
        if raised.is_none() {
            if let Some(callback) = progress {
                for e in pending.take() {
                    if let Err(err) = callback.call1((e.stage, e.step, e.done, e.total)) {
                        raised = Some((err, Instant::now()));
                        break;
                    }
                }
            }
        }
        if raised.is_none() {
            if let Err(err) = py.check_signals() {
                raised = Some((err, Instant::now()));
            }
        }
        if let Some((err, at)) = raised.take() {
            control.cancel();
            if finished || at.elapsed() >= GRACE {
                // Not joined when still running: it stops at its next check, on its own.
                return Err(err);
            }
            raised = Some((err, at));
        }
        if finished {
            break;
        }
        py.detach(|| std::thread::sleep(POLL));
    }
    match worker.join() {
        Ok(Ok(Ok(value))) => Ok(value),
        Ok(Ok(Err(e))) => Err(raise_anyhow(&e)),
        Ok(Err(message)) => Err(crate::errors::value_error(message)),
        Err(_) => Err(crate::errors::value_error(
            "internal error: the worker thread panicked",
        )),
    }
}

/// sherd's error as its Python exception: the whole context chain as the message, the class
/// from the innermost error that has one.
pub fn raise_anyhow(e: &anyhow::Error) -> PyErr {
    let kind = e
        .chain()
        .find_map(|c| {
            if c.is::<sherd_io::SizeError>() {
                Some(Kind::Memory)
            } else if c.is::<sherd_io::WriteError>() {
                Some(Kind::Os)
            } else if c.is::<sherd_io::Cancelled>() {
                Some(Kind::Other)
            } else {
                c.downcast_ref::<std::io::Error>()
                    .map(|io| match io.kind() {
                        std::io::ErrorKind::NotFound => Kind::NotFound,
                        _ => Kind::Os,
                    })
            }
        })
        .unwrap_or(Kind::Value);
    raise(kind, format!("{e:#}"))
}
