//! Build script: with the `embree` feature on, check that the Embree 3 library is installed
//! and fail early with instructions if it is not (the `embree3` crate would otherwise fail at
//! link time with an obscure linker error). Dependency-free on purpose.

use std::env;
use std::path::{Path, PathBuf};
use std::process::{exit, Command};

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=EMBREE_DIR");
    println!("cargo:rerun-if-env-changed=LIBRARY_PATH");
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");
    // docs.rs and `--no-default-features` builds link nothing.
    if env::var_os("CARGO_FEATURE_EMBREE").is_none() || env::var_os("DOCS_RS").is_some() {
        return;
    }
    match find_embree() {
        // Tell the linker about a directory it would not search by itself.
        Some((dir, true)) => println!("cargo:rustc-link-search=native={}", dir.display()),
        Some((_, false)) => {}
        None => {
            eprintln!(
                "error: Embree 3 not found: install it (Debian: apt-get install libembree-dev) \
                 or build without it: cargo build --no-default-features\n\
                 (searched pkg-config `embree3`, $EMBREE_DIR/lib, $LIBRARY_PATH, /usr/lib, \
                 /usr/lib/<arch>-linux-gnu, /usr/lib64, /usr/local/lib, /opt/homebrew/lib)"
            );
            exit(1);
        }
    }
}

/// The directory holding the Embree 3 library to link, if any, and whether the linker needs
/// to be told about it (system directories, `$LIBRARY_PATH` and `$EMBREE_DIR/lib`, which the
/// `embree3` crate adds, it finds by itself).
fn find_embree() -> Option<(PathBuf, bool)> {
    let target_os = env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let target_arch = env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    let names: &[&str] = match target_os.as_str() {
        "windows" => &["embree3.lib"],
        "macos" => &["libembree3.dylib", "libembree3.a"],
        _ => &["libembree3.so", "libembree3.a"],
    };

    let mut dirs: Vec<(PathBuf, bool)> = Vec::new();
    if let Some(dir) = pkg_config_libdir() {
        dirs.push((dir, true));
    }
    if let Some(root) = env::var_os("EMBREE_DIR") {
        dirs.push((Path::new(&root).join("lib"), false));
        dirs.push((Path::new(&root).join("lib64"), true));
    }
    if let Some(paths) = env::var_os("LIBRARY_PATH") {
        dirs.extend(env::split_paths(&paths).map(|dir| (dir, false)));
    }
    dirs.extend(
        [
            "/usr/lib".to_owned(),
            format!("/usr/lib/{target_arch}-linux-gnu"),
            "/usr/lib64".to_owned(),
            "/usr/local/lib".to_owned(),
            "/opt/homebrew/lib".to_owned(),
        ]
        .map(|dir| (PathBuf::from(dir), false)),
    );
    dirs.into_iter()
        .find(|(dir, _)| names.iter().any(|name| dir.join(name).is_file()))
}

/// `pkg-config --variable=libdir embree3`, if pkg-config and the package are there.
fn pkg_config_libdir() -> Option<PathBuf> {
    let output = Command::new("pkg-config")
        .args(["--variable=libdir", "embree3"])
        .output()
        .ok()?;
    let dir = String::from_utf8(output.stdout).ok()?;
    let dir = dir.trim();
    (output.status.success() && !dir.is_empty()).then(|| PathBuf::from(dir))
}
