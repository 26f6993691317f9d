//! Fault injection for tests: hostile inputs ([`png_claiming`]) and, with `SHERD_FAULT_DISK_FULL_AFTER=N` in the environment, the atomic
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

/// PNG's chunk CRC (ISO 3309).
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// A PNG of a few dozen bytes whose (valid) header claims `width x height` RGB pixels, with
/// no image data: a lying file for tests of the size guard.
pub fn png_claiming(width: u32, height: u32) -> Vec<u8> {
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    let mut bytes = b"\x89PNG\r\n\x1a\n".to_vec();
    bytes.extend_from_slice(&13u32.to_be_bytes());
    bytes.extend_from_slice(&ihdr);
    bytes.extend_from_slice(&crc32(&ihdr).to_be_bytes());
    // An empty IDAT and IEND: decoders read the header up to the first IDAT.
    for name in [b"IDAT", b"IEND"] {
        bytes.extend_from_slice(&0u32.to_be_bytes());
        bytes.extend_from_slice(name);
        bytes.extend_from_slice(&crc32(name).to_be_bytes());
    }
    bytes
}

thread_local! {
    static PEAK: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// A global allocator for tests that records the largest single allocation of each thread, so a
/// test can check that a count read from a file did not drive a preallocation. Install with
/// `#[global_allocator] static A: PeakAlloc = PeakAlloc;` and measure with [`peak_allocation`].
pub struct PeakAlloc;

// SAFETY: every call is forwarded unchanged to the system allocator; the thread-local record
// allocates nothing (a const-initialised Cell) and is skipped while the thread shuts down.
unsafe impl std::alloc::GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let _ = PEAK.try_with(|p| p.set(p.get().max(layout.size())));
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        let _ = PEAK.try_with(|p| p.set(p.get().max(new_size)));
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` and returns its result with the largest single allocation it made on this thread
/// (meaningful only where [`PeakAlloc`] is the global allocator).
pub fn peak_allocation<T>(f: impl FnOnce() -> T) -> (T, usize) {
    PEAK.with(|p| p.set(0));
    let out = f();
    (out, PEAK.with(|p| p.get()))
}
