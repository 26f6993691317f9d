//! Which photos of the watched folder are complete.
//!
//! A photo is taken once it is complete, by either convention:
//! - a marker `NAME.done` next to `NAME` (taken at once), or
//! - its size and modification time unchanged for the settle time (0.5 s by default) and not
//!   empty. A camera or copy tool that writes to a hidden or temporary name (`.NAME`,
//!   `NAME.part`, `NAME.tmp`) and renames it into place is taken one settle time later.
//!
//! A file that settles while it is still being written (a writer that stalls) fails to decode;
//! it is recorded as failed and read again once its size or time changes.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::session::Fingerprint;
use crate::pipeline::images::is_photo_name;

/// Name of the file that ends the capture (in the watched folder or the artefact folder).
pub const END_MARKER: &str = "capture.done";

/// Watches one folder for complete photos.
pub struct Arrivals {
    dir: PathBuf,
    settle: Duration,
    /// Per file: its last size and time, and since when they are unchanged.
    seen: HashMap<String, ((u64, u128), Instant)>,
}

impl Arrivals {
    /// Watches `dir`; a photo without a marker is complete after `settle` unchanged.
    pub fn new(dir: &Path, settle: Duration) -> Self {
        Self {
            dir: dir.to_path_buf(),
            settle,
            seen: HashMap::new(),
        }
    }

    /// The folder watched.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Complete photos now in the folder, by name (those the caller has already may be among
    /// them: it decides what is new). A folder that cannot be listed is an error.
    pub fn complete(&mut self) -> anyhow::Result<Vec<(String, PathBuf)>> {
        let entries = std::fs::read_dir(&self.dir)
            .map_err(|e| anyhow::anyhow!("{}: cannot list the folder: {e}", self.dir.display()))?;
        let now = Instant::now();
        let mut names = Vec::new();
        let mut markers = std::collections::HashSet::new();
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if let Some(photo) = name.strip_suffix(".done") {
                markers.insert(photo.to_string());
            } else if is_photo_name(Path::new(&name)) {
                names.push(name);
            }
        }
        names.sort();
        let mut ready = Vec::new();
        let mut present = std::collections::HashSet::new();
        for name in names {
            let path = self.dir.join(&name);
            // Only regular files (a folder named like a photo is no photo).
            if !std::fs::metadata(&path).is_ok_and(|m| m.is_file()) {
                continue;
            }
            let Ok(stamp) = Fingerprint::quick(&path) else {
                continue;
            };
            present.insert(name.clone());
            let since = match self.seen.get(&name) {
                Some((last, since)) if *last == stamp => *since,
                _ => {
                    self.seen.insert(name.clone(), (stamp, now));
                    now
                }
            };
            let settled = stamp.0 > 0 && now.duration_since(since) >= self.settle;
            if markers.contains(&name) || settled {
                ready.push((name, path));
            }
        }
        self.seen.retain(|n, _| present.contains(n));
        Ok(ready)
    }
}
