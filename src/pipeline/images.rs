//! Listing the photos of a folder: the one place that decides what counts as a photo, used by
//! `sherd run` (the artefact's photos), `sherd sparse` and `sherd features`.
//!
//! A photo's file name becomes its image name in the COLMAP model and database, which COLMAP
//! stores as a UTF-8 string; a name that is not UTF-8 would be mangled there and the model could
//! no longer find its photo (undistortion, texturing), so it is refused here, up front. A photo
//! entry that cannot be read as a file (a dangling symbolic link, a folder named like a photo)
//! is refused too: skipping it would silently leave a view out of the reconstruction.

use std::path::{Path, PathBuf};

/// File extensions (compared case-insensitively) that are photos.
pub const PHOTO_EXTENSIONS: [&str; 5] = ["jpg", "jpeg", "png", "tif", "tiff"];

/// Why a folder's photos cannot be listed.
#[derive(Debug, thiserror::Error)]
pub enum ListError {
    /// The folder cannot be read.
    #[error("cannot read the image folder {path}: {source}")]
    Folder {
        /// The folder.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A photo's file name is not UTF-8.
    #[error(
        "{path}: the file name is not UTF-8 (COLMAP stores image names as UTF-8); rename the file"
    )]
    NotUtf8 {
        /// The photo's path.
        path: String,
    },
    /// A symbolic link with a photo's name points nowhere.
    #[error("{path}: a symbolic link to {target}, which does not exist")]
    DanglingLink {
        /// The link's path.
        path: String,
        /// Where it points.
        target: String,
    },
    /// An entry with a photo's name that is not a readable file.
    #[error("{path}: named like a photo but {what}")]
    NotAFile {
        /// The entry's path.
        path: String,
        /// What it is instead (words for the message).
        what: String,
    },
}

/// Whether a file name has a photo extension (case-insensitive) and is not hidden: a name
/// starting with `.` is a file being written (`sherd watch`'s rename-into-place convention) or
/// another tool's side file (macOS's `._IMG_0001.JPG`), not a photo.
pub fn is_photo_name(name: &Path) -> bool {
    let hidden = name
        .file_name()
        .is_some_and(|n| n.to_string_lossy().starts_with('.'));
    !hidden
        && name
            .extension()
            .map(|x| x.to_string_lossy().to_ascii_lowercase())
            .is_some_and(|x| PHOTO_EXTENSIONS.contains(&x.as_str()))
}

/// The photos (*.jpg, *.jpeg, *.png, *.tif, *.tiff, not hidden) directly in `dir`, sorted by
/// name; other files and folders are left alone. Empty when there are none (callers say what they expected).
pub fn list_photos(dir: &Path) -> Result<Vec<PathBuf>, ListError> {
    let folder_err = |source| ListError::Folder {
        path: dir.display().to_string(),
        source,
    };
    let mut photos = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(folder_err)? {
        let entry = entry.map_err(folder_err)?;
        let path = entry.path();
        if !is_photo_name(Path::new(&entry.file_name())) {
            continue;
        }
        if entry.file_name().to_str().is_none() {
            return Err(ListError::NotUtf8 {
                path: path.display().to_string(),
            });
        }
        match std::fs::metadata(&path) {
            Ok(m) if m.is_file() => photos.push(path),
            Ok(_) => {
                return Err(ListError::NotAFile {
                    path: path.display().to_string(),
                    what: "not a file".into(),
                })
            }
            Err(e) => {
                if let Ok(target) = std::fs::read_link(&path) {
                    return Err(ListError::DanglingLink {
                        path: path.display().to_string(),
                        target: target.display().to_string(),
                    });
                }
                return Err(ListError::NotAFile {
                    path: path.display().to_string(),
                    what: format!("cannot be read: {e}"),
                });
            }
        }
    }
    photos.sort();
    Ok(photos)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_photos_sorted_and_refuses_dangling_links_and_folders() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path();
        for n in ["b.png", "a.JPG", "notes.txt"] {
            std::fs::write(d.join(n), b"x").unwrap();
        }
        std::fs::create_dir(d.join("sub")).unwrap();
        let names: Vec<_> = list_photos(d)
            .unwrap()
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["a.JPG", "b.png"]);
        std::os::unix::fs::symlink(d.join("gone.png"), d.join("c.png")).unwrap();
        let err = list_photos(d).unwrap_err().to_string();
        assert!(err.contains("c.png") && err.contains("gone.png"), "{err}");
        std::fs::remove_file(d.join("c.png")).unwrap();
        std::fs::create_dir(d.join("d.jpg")).unwrap();
        let err = list_photos(d).unwrap_err().to_string();
        assert!(err.contains("d.jpg"), "{err}");
    }

    #[test]
    fn refuses_a_name_that_is_not_utf8() {
        use std::os::unix::ffi::OsStrExt;
        let tmp = tempfile::tempdir().unwrap();
        let name = std::ffi::OsStr::from_bytes(b"bad\xff.png");
        std::fs::write(tmp.path().join(name), b"x").unwrap();
        let err = list_photos(tmp.path()).unwrap_err().to_string();
        assert!(err.contains("not UTF-8") && err.contains(".png"), "{err}");
    }
}
