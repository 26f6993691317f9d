#![no_main]
//! Fuzz target `glb`: see `sherd_fuzz::fuzz_glb` for the input layout.

libfuzzer_sys::fuzz_target!(|data: &[u8]| sherd_fuzz::fuzz_glb(data));
