//! Fault injection for tests: with `SHERD_FAULT_DISK_FULL_AFTER=N` in the environment, the atomic
//! writer fails with ENOSPC ("disk full") once the process has written N bytes through it. Used by
//! the hostile-input suite where no small file system can be mounted; unset, it costs one relaxed
//! atomic load per write.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

/// The environment variable that arms the fault.
pub const DISK_FULL_AFTER_ENV: &str = "SHERD_FAULT_DISK_FULL_AFTER";

static WRITTEN: AtomicU64 = AtomicU64::new(0);

fn budget() -> Option<u64> {
    static BUDGET: OnceLock<Option<u64>> = OnceLock::new();
    *BUDGET.get_or_init(|| {
        std::env::var(DISK_FULL_AFTER_ENV)
            .ok()
            .and_then(|v| v.trim().parse().ok())
    })
}

/// Accounts for `len` bytes about to be written; the injected ENOSPC when over the budget.
pub(crate) fn charge(len: usize) -> std::io::Result<()> {
    let Some(limit) = budget() else {
        return Ok(());
    };
    let before = WRITTEN.fetch_add(len as u64, Ordering::Relaxed);
    if before + len as u64 > limit {
        return Err(std::io::Error::from_raw_os_error(28));
    }
    Ok(())
}
