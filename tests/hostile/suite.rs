//! The runner of the hostile cases: each runs the `sherd` binary on one bad input and checks
//! how it fails.

use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Cases that may fail for a known reason outside this suite's fixes, listed by label with
/// why; they run but their failure is reported, not fatal. Empty: every case must pass.
pub const LEAD_AREA: &[(&str, &str)] = &[];

/// What a failing command must show.
pub struct Suite {
    pub root: PathBuf,
    count: usize,
    failures: Vec<String>,
    lead_failures: Vec<String>,
    labels: std::collections::HashSet<String>,
}

/// Every file (not folder) under `dir`, relative, sorted.
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    fn walk(base: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            match e.file_type() {
                Ok(t) if t.is_dir() => walk(base, &p, out),
                _ => out.push(p.strip_prefix(base).unwrap_or(&p).to_path_buf()),
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// Builds an argument list from strings and paths.
#[macro_export]
macro_rules! args {
    ($($a:expr),* $(,)?) => {{
        let v: Vec<std::ffi::OsString> = vec![$(std::ffi::OsString::from($a)),*];
        v
    }};
}

impl Suite {
    pub fn new(root: &Path) -> Self {
        Self {
            root: root.to_path_buf(),
            count: 0,
            failures: Vec::new(),
            lead_failures: Vec::new(),
            labels: Default::default(),
        }
    }

    /// A fresh folder for one case's inputs and outputs.
    pub fn dir(&self, label: &str) -> PathBuf {
        let safe: String = label
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        let d = self.root.join("cases").join(format!(
            "{:03}_{}",
            self.count,
            &safe[..safe.len().min(60)]
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Runs `sherd ARGS` and checks: a non-zero exit that is not a panic (101) or a signal,
    /// no "panicked at" on stderr, `token` (the offending path or option) on stderr, and no
    /// file under the suite's folder that was not there before.
    pub fn case(&mut self, label: &str, args: Vec<OsString>, token: impl AsRef<str>) {
        self.case_env(label, args, token, &[]);
    }

    /// As [`Suite::case`], with environment variables.
    pub fn case_env(
        &mut self,
        label: &str,
        args: Vec<OsString>,
        token: impl AsRef<str>,
        env: &[(&str, &str)],
    ) {
        assert!(
            self.labels.insert(label.to_string()),
            "duplicate case label {label}"
        );
        self.count += 1;
        let before = files_under(&self.root);
        let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
            .args(&args)
            .env("SHERD_QUIET", "1")
            .envs(env.iter().copied())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        let token = token.as_ref();
        let mut problems = Vec::new();
        match out.status.code() {
            None => problems.push(format!("killed by a signal ({:?})", out.status)),
            Some(0) => problems.push("exit 0".to_string()),
            Some(101) => problems.push("exit 101 (panic)".to_string()),
            Some(_) => {}
        }
        if stderr.contains("panicked at") {
            problems.push("stderr has 'panicked at'".into());
        }
        if !stderr.contains(token) {
            problems.push(format!("stderr does not name {token:?}"));
        }
        let after = files_under(&self.root);
        // SQLite's side files of an input database: a read-only connection to a WAL database
        // (COLMAP's journal mode) creates them and cannot remove them when it closes.
        let side_file = |p: &Path| {
            let n = p.to_string_lossy();
            n.ends_with("-wal") || n.ends_with("-shm")
        };
        let new: Vec<&PathBuf> = after
            .iter()
            .filter(|p| !before.contains(p) && !side_file(p))
            .collect();
        if !new.is_empty() {
            problems.push(format!("new files: {new:?}"));
        }
        if problems.is_empty() {
            return;
        }
        let shown: Vec<String> = args
            .iter()
            .map(|a| {
                let p = Path::new(a);
                p.strip_prefix(&self.root)
                    .map(|r| format!("$T/{}", r.display()))
                    .unwrap_or_else(|_| a.to_string_lossy().into_owned())
            })
            .collect();
        let message = format!(
            "[{label}] sherd {}: {}\n    stderr: {}",
            shown.join(" "),
            problems.join("; "),
            stderr.trim().replace('\n', "\n            ")
        );
        if LEAD_AREA.iter().any(|(l, _)| *l == label) {
            self.lead_failures.push(message);
        } else {
            self.failures.push(message);
        }
    }

    /// Number of cases run.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Prints the count and panics with every failure (not only the first).
    pub fn finish(self) {
        println!("hostile cases: {}", self.count);
        for f in &self.lead_failures {
            println!("lead area (not fatal): {f}");
        }
        assert!(
            self.failures.is_empty(),
            "{} of {} hostile cases failed:\n{}",
            self.failures.len(),
            self.count,
            self.failures.join("\n")
        );
    }
}

/// An `OsStr` helper for non-UTF-8 names.
pub fn os(bytes: &[u8]) -> &OsStr {
    use std::os::unix::ffi::OsStrExt;
    OsStr::from_bytes(bytes)
}
