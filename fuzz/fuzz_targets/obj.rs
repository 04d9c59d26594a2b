//! Fuzz target: the input is an OBJ file (its `mtllib` names all find one fixed library),
//! read, built and meshed in memory by `harness::obj`. Any panic, hang or huge allocation
//! is a bug in the library.

#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|bytes: &[u8]| {
    let _ = harness::obj(bytes);
});
