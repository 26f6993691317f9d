#![no_main]
//! Fuzz target `colmap_binary`: see `sherd_fuzz::fuzz_colmap_binary` for the input layout.

libfuzzer_sys::fuzz_target!(|data: &[u8]| sherd_fuzz::fuzz_colmap_binary(data));
