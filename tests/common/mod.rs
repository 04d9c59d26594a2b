//! Shared helpers of the integration tests: data paths and a quiet pipeline run.
#![allow(dead_code)]

use radiosity::pipeline::{self, Output, Settings};
use radiosity::progress::Progress;
use radiosity::scene::Scene;
use std::path::PathBuf;

/// Path of a file under tests/data.
pub fn data(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(path)
}

/// Loads an analytic case's scene.
pub fn case_scene(case: &str) -> Scene {
    radiosity::io::obj::load_obj(&data(&format!("{case}/scene.obj"))).expect("case scene loads")
}

/// Runs the pipeline without progress output.
pub fn run(scene: &Scene, settings: &Settings) -> Output {
    pipeline::run(scene, settings, &Progress::none()).expect("pipeline runs")
}
