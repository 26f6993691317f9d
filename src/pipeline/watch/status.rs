//! The live status of a watch: a line per photo for the operator and `OUT/watch/status.json`
//! for a capture robot to poll (rewritten atomically after every photo).
//!
//! Rings are read from the photo names: the text up to the end of the first group of digits
//! when a name has two or more digit groups (`el03_az012.jpg` is ring `el03`, `ring2_017.jpg`
//! ring `ring2`); other names make one ring `all`, and the HSI image is ring `hsi`.

use std::collections::BTreeMap;

use serde::Serialize;

use super::session::{PhotoState, WatchSession};

/// The ring a photo name belongs to.
pub fn ring_of(name: &str) -> String {
    let stem = name.rsplit_once('.').map_or(name, |(s, _)| s);
    let bytes = stem.as_bytes();
    let mut groups = 0;
    let mut end_of_first = None;
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit() {
            while i < bytes.len() && bytes[i].is_ascii_digit() {
                i += 1;
            }
            groups += 1;
            if groups == 1 {
                end_of_first = Some(i);
            }
        } else {
            i += 1;
        }
    }
    match end_of_first {
        Some(end) if groups >= 2 => stem[..end].to_string(),
        _ => "all".to_string(),
    }
}

/// One ring's coverage.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RingStatus {
    /// The ring (see [`ring_of`]).
    pub ring: String,
    /// Photos arrived.
    pub photos: usize,
    /// Of which registered.
    pub registered: usize,
    /// Photos of the ring not registered (yet).
    pub waiting: Vec<String>,
}

/// A failed photo.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FailedPhoto {
    /// File name.
    pub name: String,
    /// Why it could not be used.
    pub reason: String,
}

/// The status a watch reports after every photo.
#[derive(Debug, Clone, Serialize)]
pub struct WatchStatus {
    /// "watching", "finishing", "done" or "stopped".
    pub state: String,
    /// Photos taken into the session.
    pub photos: usize,
    /// Of which registered.
    pub registered: usize,
    /// Not registered yet (they are tried again after each photo).
    pub waiting: Vec<String>,
    /// Photos that could not be read (retried when their file changes).
    pub failed: Vec<FailedPhoto>,
    /// 3D points of the model.
    pub points: usize,
    /// Mean reprojection error of the model, pixels.
    pub mean_reprojection_error_px: f64,
    /// Coverage per ring.
    pub rings: Vec<RingStatus>,
    /// The last photo taken, and the seconds its work took.
    pub last_photo: Option<String>,
    /// Seconds of work on the last photo.
    pub last_photo_seconds: f64,
    /// Seconds since the watch started.
    pub elapsed_seconds: f64,
}

impl WatchStatus {
    /// The status of `session` now.
    pub fn of(session: &WatchSession, state: &str) -> Self {
        let mut rings: BTreeMap<String, RingStatus> = BTreeMap::new();
        let mut waiting = Vec::new();
        for (name, s) in session.states() {
            let ring = if name == crate::pipeline::run::HSI_IMAGE_NAME {
                "hsi".to_string()
            } else {
                ring_of(name)
            };
            let r = rings.entry(ring.clone()).or_insert_with(|| RingStatus {
                ring,
                photos: 0,
                registered: 0,
                waiting: Vec::new(),
            });
            r.photos += 1;
            match s {
                PhotoState::Registered => r.registered += 1,
                PhotoState::Waiting => {
                    r.waiting.push(name.to_string());
                    waiting.push(name.to_string());
                }
            }
        }
        let model = session.model();
        Self {
            state: state.to_string(),
            photos: session.photos().len(),
            registered: model.num_registered_images(),
            waiting,
            failed: session
                .failed()
                .map(|(name, reason)| FailedPhoto {
                    name: name.to_string(),
                    reason: reason.to_string(),
                })
                .collect(),
            points: model.points3d.len(),
            mean_reprojection_error_px: session.mean_reprojection_error(),
            rings: rings.into_values().collect(),
            last_photo: None,
            last_photo_seconds: 0.0,
            elapsed_seconds: 0.0,
        }
    }

    /// One line per ring for the terminal: `el03 20/24 (waiting: el03_az005.jpg, ...)`.
    pub fn ring_lines(&self) -> Vec<String> {
        self.rings
            .iter()
            .map(|r| {
                let mut line = format!("{} {}/{}", r.ring, r.registered, r.photos);
                if !r.waiting.is_empty() {
                    let shown: Vec<&str> = r.waiting.iter().take(4).map(String::as_str).collect();
                    let more = r.waiting.len().saturating_sub(shown.len());
                    line.push_str(&format!(" (waiting: {}", shown.join(", ")));
                    if more > 0 {
                        line.push_str(&format!(" and {more} more"));
                    }
                    line.push(')');
                }
                line
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::ring_of;

    #[test]
    fn rings_come_from_the_first_of_two_digit_groups() {
        assert_eq!(ring_of("el03_az012.jpg"), "el03");
        assert_eq!(ring_of("ring2_017.jpg"), "ring2");
        assert_eq!(ring_of("DSC_0042.JPG"), "all");
        assert_eq!(ring_of("photo.jpg"), "all");
        assert_eq!(ring_of("a1b2c3.png"), "a1");
    }
}
