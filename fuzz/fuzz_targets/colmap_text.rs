#![no_main]
//! Fuzz target `colmap_text`: see `sherd_fuzz::fuzz_colmap_text` for the input layout.

libfuzzer_sys::fuzz_target!(|data: &[u8]| sherd_fuzz::fuzz_colmap_text(data));
