//! Fuzz target: the input is a PLY file (ASCII or binary),
//! read, built and meshed in memory by `harness::ply`. Any panic, hang or huge allocation
//! is a bug in the library.

#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|bytes: &[u8]| {
    let _ = harness::ply(bytes);
});
