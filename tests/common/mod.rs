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

/// A value of a PLY element, written as its declared type.
#[derive(Clone, Debug)]
pub enum PlyValue {
    /// `uchar`.
    UChar(u8),
    /// `float`.
    Float(f32),
    /// `double`.
    Double(f64),
    /// `list uchar int`.
    List(Vec<i32>),
}

/// PLY storage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlyFormat {
    /// Text.
    Ascii,
    /// Binary, little endian.
    LittleEndian,
    /// Binary, big endian.
    BigEndian,
}

/// An element of a PLY file: its name, its property lines (`"float x"`,
/// `"list uchar int vertex_indices"`) and one row of values per element.
pub struct PlyElement<'a> {
    pub name: &'a str,
    pub properties: &'a [&'a str],
    pub rows: Vec<Vec<PlyValue>>,
}

/// Writes a PLY file by hand (independently of the library's writer), in any format.
pub fn write_ply(path: &std::path::Path, format: PlyFormat, elements: &[PlyElement]) {
    let mut out = Vec::new();
    let encoding = match format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::LittleEndian => "binary_little_endian",
        PlyFormat::BigEndian => "binary_big_endian",
    };
    out.extend(format!("ply\nformat {encoding} 1.0\ncomment written by a test\n").bytes());
    for e in elements {
        out.extend(format!("element {} {}\n", e.name, e.rows.len()).bytes());
        for p in e.properties {
            out.extend(format!("property {p}\n").bytes());
        }
    }
    out.extend(b"end_header\n");
    for e in elements {
        for row in &e.rows {
            if format == PlyFormat::Ascii {
                let words: Vec<String> = row
                    .iter()
                    .map(|v| match v {
                        PlyValue::UChar(x) => x.to_string(),
                        PlyValue::Float(x) => format!("{x:?}"),
                        PlyValue::Double(x) => format!("{x:?}"),
                        PlyValue::List(l) => std::iter::once(l.len().to_string())
                            .chain(l.iter().map(|i| i.to_string()))
                            .collect::<Vec<_>>()
                            .join(" "),
                    })
                    .collect();
                out.extend(words.join(" ").bytes());
                out.push(b'\n');
                continue;
            }
            let big = format == PlyFormat::BigEndian;
            for v in row {
                match v {
                    PlyValue::UChar(x) => out.push(*x),
                    PlyValue::Float(x) => out.extend(if big {
                        x.to_be_bytes()
                    } else {
                        x.to_le_bytes()
                    }),
                    PlyValue::Double(x) => out.extend(if big {
                        x.to_be_bytes()
                    } else {
                        x.to_le_bytes()
                    }),
                    PlyValue::List(l) => {
                        out.push(l.len() as u8);
                        for i in l {
                            out.extend(if big {
                                i.to_be_bytes()
                            } else {
                                i.to_le_bytes()
                            });
                        }
                    }
                }
            }
        }
    }
    std::fs::write(path, out).expect("PLY written");
}

/// The closed unit cube [0,1]^3 as a PLY: 8 vertices with `uchar red green blue` of sRGB
/// code `code`, 6 inward-facing quads with float `emission_r/g/b` = `emission`.
pub fn furnace_ply(path: &std::path::Path, format: PlyFormat, code: u8, emission: f32) {
    use PlyValue::*;
    let corners = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.0, 1.0, 1.0],
    ];
    let vertices = corners
        .iter()
        .map(|c: &[f32; 3]| {
            vec![
                Float(c[0]),
                Float(c[1]),
                Float(c[2]),
                UChar(code),
                UChar(code),
                UChar(code),
            ]
        })
        .collect();
    // Counter-clockwise seen from inside the cube.
    let quads = [
        [0, 1, 2, 3],
        [4, 7, 6, 5],
        [0, 4, 5, 1],
        [3, 2, 6, 7],
        [0, 3, 7, 4],
        [1, 5, 6, 2],
    ];
    let faces = quads
        .iter()
        .map(|q| {
            vec![
                List(q.to_vec()),
                Float(emission),
                Float(emission),
                Float(emission),
            ]
        })
        .collect();
    write_ply(
        path,
        format,
        &[
            PlyElement {
                name: "vertex",
                properties: &[
                    "float x",
                    "float y",
                    "float z",
                    "uchar red",
                    "uchar green",
                    "uchar blue",
                ],
                rows: vertices,
            },
            PlyElement {
                name: "face",
                properties: &[
                    "list uchar int vertex_indices",
                    "float emission_r",
                    "float emission_g",
                    "float emission_b",
                ],
                rows: faces,
            },
        ],
    );
}
