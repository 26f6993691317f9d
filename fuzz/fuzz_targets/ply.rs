#![no_main]
//! Fuzz target `ply`: see `sherd_fuzz::fuzz_ply` for the input layout.

libfuzzer_sys::fuzz_target!(|data: &[u8]| sherd_fuzz::fuzz_ply(data));
