//! Sets an rpath to libtorch's libraries on racer-rl's own tests, benches and examples, so they
//! run without LD_LIBRARY_PATH. `LIBTORCH` comes from `.cargo/config.toml` (the repo's `.deps`).
//! A `cargo:rustc-link-arg` applies only to this package's targets: the `racer` binary crate
//! carries the same few lines in its own build script.
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-changed=build.rs");
    let Some(libtorch) = std::env::var_os("LIBTORCH") else {
        return;
    };
    let libtorch = PathBuf::from(libtorch);
    let libtorch = libtorch.canonicalize().unwrap_or(libtorch);
    // `<DIR>/torch/lib` (libtorch) and `<DIR>/nvidia/*/lib` (the CUDA runtime libraries the
    // pip wheel's libtorch_cpu.so links against; all of CUDA for a GPU install).
    let mut dirs = vec![libtorch.join("lib")];
    if let Some(root) = libtorch.parent() {
        if let Ok(entries) = std::fs::read_dir(root.join("nvidia")) {
            let mut libs: Vec<PathBuf> = entries
                .filter_map(|e| e.ok())
                .map(|e| e.path().join("lib"))
                .filter(|p| p.is_dir())
                .collect();
            libs.sort();
            dirs.extend(libs);
        }
    }
    for dir in dirs {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", dir.display());
    }
}
