#![no_main]
//! Fuzz target `obj`: see `sherd_fuzz::fuzz_obj` for the input layout.

libfuzzer_sys::fuzz_target!(|data: &[u8]| sherd_fuzz::fuzz_obj(data));
