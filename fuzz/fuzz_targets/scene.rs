//! Fuzz target: the input is a scene file (TOML) beside fixed meshes and includes,
//! read, built and meshed in memory by `harness::scene`. Any panic, hang or huge allocation
//! is a bug in the library.

#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|bytes: &[u8]| {
    let _ = harness::scene(bytes);
});
