#![no_main]
//! Fuzz target `envi_header`: see `sherd_fuzz::fuzz_envi` for the input layout.

libfuzzer_sys::fuzz_target!(|data: &[u8]| sherd_fuzz::fuzz_envi(data));
