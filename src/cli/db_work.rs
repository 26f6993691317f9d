//! Database commands work on a copy of the user's `database.db` and rename it over the original
//! only when everything succeeded (a failure leaves the original untouched and no copy behind);
//! messages name the user's database, not the copy.

use std::path::{Path, PathBuf};

use anyhow::Context;

/// A working copy of a database; removed on drop unless [`commit`](Self::commit)ted.
pub struct DbWork {
    db: PathBuf,
    tmp: PathBuf,
    done: bool,
}

impl DbWork {
    /// Copies `db` (when it exists) to a temporary sibling.
    pub fn start(db: &Path) -> anyhow::Result<Self> {
        let tmp = sherd_io::atomic::temporary_path(db)
            .with_context(|| format!("{}: not a database file path", db.display()))?;
        let work = Self {
            db: db.to_path_buf(),
            tmp,
            done: false,
        };
        if db.exists() {
            let mut input = std::fs::File::open(db)
                .with_context(|| format!("{}: cannot open the database", db.display()))?;
            let mut output =
                std::fs::File::create(&work.tmp).map_err(|e| sherd_io::WriteError::new(db, e))?;
            std::io::copy(&mut input, &mut output)
                .map_err(|e| sherd_io::WriteError::new(db, e))
                .context("cannot make the working copy of the database")?;
        }
        Ok(work)
    }

    /// The working copy's path (to open with `Database`).
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Rewrites an error about the working copy so it names the user's database.
    pub fn named(&self, e: anyhow::Error) -> anyhow::Error {
        let text = format!("{e:#}").replace(
            &self.tmp.display().to_string(),
            &self.db.display().to_string(),
        );
        // SQLite's own words for ENOSPC; say it as every other writer does.
        if text.contains("database or disk is full") {
            return anyhow::anyhow!("{}: disk full (ENOSPC): {text}", self.db.display());
        }
        anyhow::anyhow!(text)
    }

    /// Fsyncs the copy and renames it over the user's database.
    pub fn commit(mut self) -> anyhow::Result<()> {
        let sync = std::fs::File::open(&self.tmp).and_then(|f| f.sync_all());
        sync.and_then(|()| std::fs::rename(&self.tmp, &self.db))
            .map_err(|e| sherd_io::WriteError::new(&self.db, e))?;
        self.done = true;
        Ok(())
    }
}

impl Drop for DbWork {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
            for suffix in ["-journal", "-wal", "-shm"] {
                let mut side = self.tmp.as_os_str().to_owned();
                side.push(suffix);
                let _ = std::fs::remove_file(PathBuf::from(side));
            }
        }
    }
}
