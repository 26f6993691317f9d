#![no_main]
//! Fuzz target `database_blobs`: see `sherd_fuzz::fuzz_database_blobs` for the input layout.

libfuzzer_sys::fuzz_target!(|data: &[u8]| sherd_fuzz::fuzz_database_blobs(data));
