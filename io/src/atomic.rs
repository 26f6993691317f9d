//! The one atomic writer: temporary name unique per process and call, every write checked,
//! fsync, rename, and the temporary removed on any failure (also when the writer is dropped
//! without [`AtomicFile::commit`]).

use std::ffi::OsString;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::WriteError;
use crate::fault;

/// Marker in every temporary name, so a leftover (after kill -9) is recognisable.
pub const TMP_MARKER: &str = ".sherd-tmp";

/// True for a name the atomic writer uses while writing (a leftover of a killed process).
pub fn is_temporary_name(name: &std::ffi::OsStr) -> bool {
    name.to_string_lossy().contains(TMP_MARKER)
}

/// The temporary sibling of `path`: hidden, unique per process and per call. Public for work
/// that must happen on a real file (a SQLite database) before it is renamed into place.
pub fn temporary_path(path: &Path) -> std::io::Result<PathBuf> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file path"))?;
    let mut tmp = OsString::from(".");
    tmp.push(name);
    tmp.push(format!(
        "{TMP_MARKER}.{}.{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    Ok(path.with_file_name(tmp))
}

/// Fsyncs the folder holding `path`, so the rename itself survives a crash (best effort: some
/// file systems refuse to open a folder for syncing).
fn sync_parent(path: &Path) {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if let Ok(dir) = File::open(parent) {
        let _ = dir.sync_all();
    }
}

/// A file being written under a temporary name; [`commit`](Self::commit) moves it into place.
/// Dropped without commit, the temporary file is removed.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Starts writing `path` (its folder must exist).
    pub fn create(path: &Path) -> Result<Self, WriteError> {
        let tmp = temporary_path(path).map_err(|e| WriteError::new(path, e))?;
        let file = File::create(&tmp).map_err(|e| WriteError::new(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            file: Some(BufWriter::with_capacity(1 << 20, file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn writer(&mut self) -> std::io::Result<&mut BufWriter<File>> {
        self.file
            .as_mut()
            .ok_or_else(|| std::io::Error::other("writer already finished"))
    }

    /// Flushes, fsyncs and renames the file over its final name.
    pub fn commit(mut self) -> Result<(), WriteError> {
        let result = self.finish_file();
        let result = result.and_then(|()| std::fs::rename(&self.tmp, &self.path));
        match result {
            Ok(()) => {
                self.file = None;
                self.tmp = PathBuf::new();
                sync_parent(&self.path);
                Ok(())
            }
            Err(e) => Err(WriteError::new(&self.path, e)),
        }
    }

    /// Flushes and fsyncs the temporary file, keeping it for a later rename.
    fn finish_file(&mut self) -> std::io::Result<()> {
        let writer = self
            .file
            .take()
            .ok_or_else(|| std::io::Error::other("writer already finished"))?;
        let file = writer.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        fault::charge(buf.len())?;
        self.writer()?.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.writer()?.flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.writer()?.seek(pos)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            self.file = None;
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Writes `path` atomically with `fill`, which streams the content into the writer.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut AtomicFile) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    let mut file = AtomicFile::create(path)?;
    fill(&mut file).map_err(|e| WriteError::new(path, e))?;
    file.commit()
}

/// Copies `src` to `dst` atomically (streamed; `dst` never holds part of `src`).
pub fn copy_atomic(src: &Path, dst: &Path) -> Result<(), WriteError> {
    let mut input = File::open(src).map_err(|e| {
        WriteError::new(
            dst,
            std::io::Error::new(e.kind(), format!("cannot read {}: {e}", src.display())),
        )
    })?;
    write_atomic_with(dst, |w| std::io::copy(&mut input, w).map(|_| ()))
}

/// Files that belong together (a COLMAP model's three files, a cluster map and its summary):
/// all are written to temporary names first and renamed only when every one is complete, so
/// a failure leaves none of them changed.
#[derive(Default)]
pub struct AtomicBatch {
    staged: Vec<(PathBuf, PathBuf)>,
}

impl AtomicBatch {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes `bytes` to a temporary sibling of `path`; renamed at [`commit`](Self::commit).
    pub fn add(&mut self, path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
        self.add_with(path, |w| w.write_all(bytes))
    }

    /// Streams the content of `path` with `fill`; renamed at [`commit`](Self::commit).
    pub fn add_with(
        &mut self,
        path: &Path,
        fill: impl FnOnce(&mut AtomicFile) -> std::io::Result<()>,
    ) -> Result<(), WriteError> {
        let mut file = AtomicFile::create(path)?;
        fill(&mut file).map_err(|e| WriteError::new(path, e))?;
        file.finish_file().map_err(|e| WriteError::new(path, e))?;
        // The batch owns the temporary from here (removed by its own Drop on failure).
        let tmp = std::mem::take(&mut file.tmp);
        self.staged.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Renames every staged file into place.
    pub fn commit(mut self) -> Result<(), WriteError> {
        let staged = std::mem::take(&mut self.staged);
        for (i, (tmp, path)) in staged.iter().enumerate() {
            if let Err(e) = std::fs::rename(tmp, path) {
                for (rest, _) in &staged[i..] {
                    let _ = std::fs::remove_file(rest);
                }
                return Err(WriteError::new(path, e));
            }
        }
        if let Some((_, path)) = staged.last() {
            sync_parent(path);
        }
        Ok(())
    }
}

impl Drop for AtomicBatch {
    fn drop(&mut self) {
        for (tmp, _) in &self.staged {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// A folder of outputs that belong together (undistorted images and their model, one mask
/// per photo): written into a hidden staging folder inside `final_dir`, moved into place only
/// at [`commit`](Self::commit). Dropped without commit, the staging folder is removed (and
/// `final_dir` too when this created it and it is empty), so a failure leaves no output.
pub struct StagedDir {
    final_dir: PathBuf,
    staging: PathBuf,
    created_final: bool,
    done: bool,
}

impl StagedDir {
    /// Starts staging outputs for `final_dir` (created if missing).
    pub fn create(final_dir: &Path) -> Result<Self, WriteError> {
        let created_final = !final_dir.exists();
        std::fs::create_dir_all(final_dir).map_err(|e| WriteError::new(final_dir, e))?;
        let staging =
            temporary_path(&final_dir.join("staged")).map_err(|e| WriteError::new(final_dir, e))?;
        let dir = Self {
            final_dir: final_dir.to_path_buf(),
            staging,
            created_final,
            done: false,
        };
        std::fs::create_dir(&dir.staging).map_err(|e| WriteError::new(final_dir, e))?;
        Ok(dir)
    }

    /// The folder to write into (the outputs' relative layout is kept at commit).
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// The folder the outputs end up in.
    pub fn final_dir(&self) -> &Path {
        &self.final_dir
    }

    /// `message` with the staging folder's name replaced by the final folder's, so errors
    /// name the paths the user asked for.
    pub fn named(&self, message: &str) -> String {
        message.replace(
            &self.staging.display().to_string(),
            &self.final_dir.display().to_string(),
        )
    }

    /// Moves every staged file into the final folder (replacing files of the same name).
    pub fn commit(mut self) -> Result<(), WriteError> {
        move_tree(&self.staging, &self.final_dir)?;
        let _ = std::fs::remove_dir_all(&self.staging);
        sync_parent(&self.final_dir.join("x"));
        self.done = true;
        Ok(())
    }
}

/// Moves the contents of `from` into `to`, merging folders that exist in both.
fn move_tree(from: &Path, to: &Path) -> Result<(), WriteError> {
    let entries = std::fs::read_dir(from).map_err(|e| WriteError::new(to, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| WriteError::new(to, e))?;
        let target = to.join(entry.file_name());
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        if is_dir && target.is_dir() {
            move_tree(&entry.path(), &target)?;
        } else {
            std::fs::rename(entry.path(), &target).map_err(|e| WriteError::new(&target, e))?;
        }
    }
    Ok(())
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if self.done {
            return;
        }
        let _ = std::fs::remove_dir_all(&self.staging);
        if self.created_final {
            // Only removes it when empty: nothing of anyone else's is lost.
            let _ = std::fs::remove_dir(&self.final_dir);
        }
    }
}
