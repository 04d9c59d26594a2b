//! Fuzz target: the input is the MTL library of a fixed OBJ file that uses its materials,
//! read, built and meshed in memory by `harness::mtl`. Any panic, hang or huge allocation
//! is a bug in the library.

#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|bytes: &[u8]| {
    let _ = harness::mtl(bytes);
});
