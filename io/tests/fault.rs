//! The injected disk-full fault (one test per binary: the budget is read once per process).

use sherd_io::write_atomic;

#[test]
fn injected_disk_full_after_budget() {
    // Set before the first write of this process (the budget is read once).
    std::env::set_var(sherd_io::fault::DISK_FULL_AFTER_ENV, "100");
    let dir = tempfile::tempdir().unwrap();
    write_atomic(&dir.path().join("small"), &[1u8; 60]).unwrap();
    let err = write_atomic(&dir.path().join("second"), &[1u8; 60]).unwrap_err();
    assert!(err.is_disk_full());
    assert!(err.to_string().contains("disk full (ENOSPC)"));
    assert!(err.to_string().contains("second"));
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "only the first file");
}
