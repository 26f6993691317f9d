//! Progress lines a person can follow on long runs, also when stderr is not a terminal.
//!
//! A [`StepLog`] counts the items of one step of a stage (photos extracted, pairs verified,
//! depth maps computed) and prints a line `stage: step done/total (elapsed, eta)` at its start,
//! then at most every [`LINE_INTERVAL`] and at its end. Lines go to the process-wide sink: stderr
//! by default, or what the CLI installs with [`set_sink`] (e.g. above its progress bars).
//! `SHERD_QUIET=1` silences them (tests).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Shortest time between two progress lines of one step.
pub const LINE_INTERVAL: Duration = Duration::from_secs(5);

type Sink = Box<dyn Fn(&str) + Send + Sync>;

static SINK: OnceLock<Sink> = OnceLock::new();

/// Routes progress lines to `sink` instead of stderr; the first call wins.
pub fn set_sink(sink: impl Fn(&str) + Send + Sync + 'static) {
    let _ = SINK.set(Box::new(sink));
}

fn quiet() -> bool {
    static QUIET: OnceLock<bool> = OnceLock::new();
    *QUIET.get_or_init(|| std::env::var_os("SHERD_QUIET").is_some_and(|v| v != "0"))
}

/// Prints one progress line through the sink.
pub fn line(text: &str) {
    if quiet() {
        return;
    }
    match SINK.get() {
        Some(sink) => sink(text),
        None => eprintln!("{text}"),
    }
}

/// Formats seconds as `42 s`, `3 min 05 s` or `1 h 02 min`.
pub fn format_seconds(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..=59 => format!("{s} s"),
        60..=3599 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

/// Counts the items of one step and prints progress lines; shareable across threads.
pub struct StepLog {
    label: String,
    stage: String,
    step: String,
    control: Option<sherd_io::Control>,
    total: usize,
    done: AtomicUsize,
    start: Instant,
    last_line: Mutex<Instant>,
}

impl StepLog {
    /// Starts a step of `total` items and prints its first line.
    pub fn new(stage: &str, step: &str, total: usize) -> Self {
        Self::start(stage, step, total, None)
    }

    /// As [`StepLog::new`], also reporting every tick to `control`'s observer.
    pub fn controlled(stage: &str, step: &str, total: usize, control: &sherd_io::Control) -> Self {
        Self::start(stage, step, total, Some(control.clone()))
    }

    fn start(stage: &str, step: &str, total: usize, control: Option<sherd_io::Control>) -> Self {
        if let Some(c) = &control {
            c.progress(stage, step, 0, total);
        }
        let log = Self {
            label: format!("{stage}: {step}"),
            stage: stage.to_string(),
            step: step.to_string(),
            control,
            total,
            done: AtomicUsize::new(0),
            start: Instant::now(),
            last_line: Mutex::new(Instant::now()),
        };
        line(&format!("{} 0/{total}", log.label));
        log
    }

    /// Adds `n` finished items; prints a line when the last one is older than
    /// [`LINE_INTERVAL`] or the step is complete.
    pub fn tick(&self, n: usize) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        if let Some(c) = &self.control {
            c.progress(&self.stage, &self.step, done, self.total);
        }
        let complete = done >= self.total;
        let Ok(mut last) = self.last_line.lock() else {
            return;
        };
        if !complete && last.elapsed() < LINE_INTERVAL {
            return;
        }
        *last = Instant::now();
        drop(last);
        line(&self.status(done));
    }

    /// Items done so far.
    pub fn done(&self) -> usize {
        self.done.load(Ordering::Relaxed)
    }

    fn status(&self, done: usize) -> String {
        let elapsed = self.start.elapsed().as_secs_f64();
        let mut s = format!(
            "{} {done}/{} ({}",
            self.label,
            self.total,
            format_seconds(elapsed)
        );
        if done > 0 && done < self.total {
            let eta = elapsed / done as f64 * (self.total - done) as f64;
            s.push_str(&format!(", eta {}", format_seconds(eta)));
        }
        s.push(')');
        s
    }
}

/// Progress lines for a library's long call: each step it begins gets its own [`StepLog`].
pub struct StageProgress {
    stage: String,
    step: Mutex<Option<(String, StepLog)>>,
    control: Option<sherd_io::Control>,
}

impl StageProgress {
    /// Progress of the stage named `stage` (e.g. `densify`).
    pub fn new(stage: &str) -> Self {
        Self {
            stage: stage.to_string(),
            step: Mutex::new(None),
            control: None,
        }
    }

    /// As [`StageProgress::new`], also reporting to `control` and stopping when it is
    /// cancelled.
    pub fn controlled(stage: &str, control: &sherd_io::Control) -> Self {
        Self {
            control: Some(control.clone()),
            ..Self::new(stage)
        }
    }

    fn begin_step(&self, step: &str, total: usize) {
        if let Ok(mut current) = self.step.lock() {
            let log = StepLog::start(&self.stage, step, total, self.control.clone());
            *current = Some((step.to_string(), log));
        }
    }

    fn tick_step(&self, step: &str) {
        if let Ok(current) = self.step.lock() {
            if let Some((name, log)) = current.as_ref() {
                if name == step {
                    log.tick(1);
                }
            }
        }
    }
}

impl sherd_mvs::Progress for StageProgress {
    fn begin(&self, step: &str, total: usize) {
        self.begin_step(step, total);
    }
    fn tick(&self, step: &str) {
        self.tick_step(step);
    }
    fn should_stop(&self) -> bool {
        self.control.as_ref().is_some_and(|c| c.is_cancelled())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_are_readable() {
        assert_eq!(format_seconds(4.4), "4 s");
        assert_eq!(format_seconds(185.0), "3 min 05 s");
        assert_eq!(format_seconds(3725.0), "1 h 02 min");
    }

    #[test]
    fn status_has_counts_and_eta() {
        let log = StepLog::new("sparse", "extraction", 4);
        log.done.store(1, Ordering::Relaxed);
        let s = log.status(1);
        assert!(s.starts_with("sparse: extraction 1/4 ("), "{s}");
        assert!(s.contains("eta"), "{s}");
        assert!(!log.status(4).contains("eta"));
    }
}
