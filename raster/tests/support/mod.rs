//! Shared by the raster tests: the Khronos glTF validator.

use std::path::Path;

/// Runs the Khronos validator on `path` (its JSON report); `None` when node or the package is
/// missing (CI installs it with `.ci/install-oracles`).
pub fn validate(path: &Path) -> Option<serde_json::Value> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    if !Path::new(root)
        .join(".ci/node/node_modules/gltf-validator")
        .exists()
    {
        eprintln!(
            "skipping glTF validation: run `bash .ci/install-oracles` to install gltf-validator"
        );
        return None;
    }
    let script = Path::new(root).join("raster/tests/validate_gltf.mjs");
    let out = match std::process::Command::new("node")
        .arg(script)
        .arg(path)
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            eprintln!("skipping glTF validation: cannot run node ({e})");
            return None;
        }
    };
    assert!(
        out.status.success(),
        "validator failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).unwrap())
}
