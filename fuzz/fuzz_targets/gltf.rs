//! Fuzz target: the input is a glTF file (binary when it starts with `glTF`, else JSON),
//! read, built and meshed in memory by `harness::gltf`. Any panic, hang or huge allocation
//! is a bug in the library.

#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|bytes: &[u8]| {
    let _ = harness::gltf(bytes);
});
