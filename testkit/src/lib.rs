//! Test-only helpers shared by the workspace's crates (a dev-dependency, never shipped).
//!
//! [`shared`] finds the real data and oracle outputs in `../shared` beside the repository (or
//! `$SHERD_SHARED`). Tests that need them skip with a line on stderr when they are absent, so a
//! checkout without the data still builds and tests; with `SHERD_REQUIRE_DATA=1` (set by
//! `.ci/run`) a missing folder fails the test instead, so CI cannot go green by skipping.

#![forbid(unsafe_code)]

use std::path::PathBuf;

/// The environment variable that turns a skip for missing data into a failure.
pub const REQUIRE_DATA: &str = "SHERD_REQUIRE_DATA";

/// The shared folder: `$SHERD_SHARED`, else `shared/` beside the repository root.
pub fn shared_root() -> PathBuf {
    match std::env::var_os("SHERD_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")),
    }
}

/// True when `SHERD_REQUIRE_DATA=1`.
pub fn data_required() -> bool {
    std::env::var_os(REQUIRE_DATA).is_some_and(|v| v == "1")
}

/// The shared folder when `needs` (a path inside it, e.g. `"data/sceaux_castle/images"`, or
/// `""` for the folder itself) exists; `None` with a "skipping" line otherwise.
///
/// # Panics
/// When the path is missing and `SHERD_REQUIRE_DATA=1`.
pub fn shared(needs: &str) -> Option<PathBuf> {
    let root = shared_root();
    let wanted = root.join(needs);
    if wanted.exists() {
        return Some(root);
    }
    if data_required() {
        panic!(
            "{} is absent and {REQUIRE_DATA}=1: this test needs the shared data",
            wanted.display()
        );
    }
    eprintln!("skipping: {} is absent", wanted.display());
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_absent_path_is_none_unless_required() {
        if data_required() {
            let r = std::panic::catch_unwind(|| shared("no/such/folder/anywhere"));
            assert!(r.is_err());
        } else {
            assert!(shared("no/such/folder/anywhere").is_none());
        }
    }
}
