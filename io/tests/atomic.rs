//! The atomic writer: complete files only under final names, no temporaries left, disk full
//! reported as such with the user's path (on a real full tmpfs where one can be mounted).

use std::io::Write;
use std::path::Path;

use sherd_io::atomic::{is_temporary_name, AtomicBatch, AtomicFile};
use sherd_io::{write_atomic, write_atomic_with};

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn writes_replace_and_leave_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.txt");
    write_atomic(&path, b"first").unwrap();
    write_atomic(&path, b"second").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"second");
    assert_eq!(names(dir.path()), ["a.txt"]);
}

#[test]
fn failed_fill_keeps_the_old_file_and_removes_the_temporary() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.bin");
    write_atomic(&path, b"old").unwrap();
    let err = write_atomic_with(&path, |w| {
        w.write_all(b"half")?;
        Err(std::io::Error::other("encoder failed"))
    })
    .unwrap_err();
    assert!(err.to_string().contains("a.bin"), "{err}");
    assert!(!err.to_string().contains("sherd-tmp"), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    assert_eq!(names(dir.path()), ["a.bin"]);
}

#[test]
fn dropped_file_is_removed() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.ply");
    {
        let mut f = AtomicFile::create(&path).unwrap();
        f.write_all(b"data").unwrap();
        let tmp: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(tmp.len(), 1);
        assert!(is_temporary_name(&tmp[0].as_ref().unwrap().file_name()));
    }
    assert!(names(dir.path()).is_empty());
}

#[test]
fn batch_commits_all_or_none() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (
        dir.path().join("cameras.bin"),
        dir.path().join("images.bin"),
    );
    let mut batch = AtomicBatch::new();
    batch.add(&a, b"cams").unwrap();
    let err = batch
        .add_with(&b, |_| Err(std::io::Error::from_raw_os_error(28)))
        .unwrap_err();
    assert!(err.is_disk_full());
    drop(batch);
    assert!(names(dir.path()).is_empty(), "{:?}", names(dir.path()));

    let mut batch = AtomicBatch::new();
    batch.add(&a, b"cams").unwrap();
    batch.add(&b, b"imgs").unwrap();
    assert!(!a.exists());
    batch.commit().unwrap();
    assert_eq!(names(dir.path()), ["cameras.bin", "images.bin"]);
}

#[test]
fn missing_folder_names_the_final_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no/such/dir/out.png");
    let err = write_atomic(&path, b"x").unwrap_err();
    assert!(err.to_string().contains("no/such/dir/out.png"), "{err}");
}

/// A 64 KiB tmpfs: a 1 MB write must fail with "disk full (ENOSPC)" naming the final path and
/// leave nothing behind. Needs root (mount); elsewhere the injected fault covers the same path.
#[test]
fn real_full_disk_is_reported_and_cleaned() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("small");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&mnt)
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("no tmpfs can be mounted here (not root): covered by the injected fault test");
        return;
    }
    let path = mnt.join("big.bin");
    let result = write_atomic(&path, &vec![7u8; 1 << 20]);
    let leftovers = names(&mnt);
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    let err = result.unwrap_err();
    assert!(err.is_disk_full(), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("disk full (ENOSPC)") && text.contains("big.bin"),
        "{text}"
    );
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn staged_dir_moves_everything_or_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("undistorted");
    {
        let staged = sherd_io::StagedDir::create(&out).unwrap();
        std::fs::create_dir_all(staged.path().join("images")).unwrap();
        write_atomic(&staged.path().join("images/a.jpg"), b"a").unwrap();
        // Dropped: a failure before commit.
    }
    assert!(
        !out.exists(),
        "a folder this created and left empty is removed"
    );

    std::fs::create_dir_all(out.join("images")).unwrap();
    std::fs::write(out.join("keep.txt"), b"user's").unwrap();
    std::fs::write(out.join("images/a.jpg"), b"old").unwrap();
    let staged = sherd_io::StagedDir::create(&out).unwrap();
    std::fs::create_dir_all(staged.path().join("images")).unwrap();
    write_atomic(&staged.path().join("images/a.jpg"), b"new").unwrap();
    write_atomic(&staged.path().join("images/b.jpg"), b"b").unwrap();
    assert_eq!(std::fs::read(out.join("images/a.jpg")).unwrap(), b"old");
    staged.commit().unwrap();
    assert_eq!(std::fs::read(out.join("images/a.jpg")).unwrap(), b"new");
    assert_eq!(std::fs::read(out.join("images/b.jpg")).unwrap(), b"b");
    assert_eq!(names(&out), ["images", "keep.txt"]);
}
