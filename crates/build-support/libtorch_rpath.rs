// Shared by the build scripts of racer-rl, racer and racer-py (each `include!`s it): a
// `cargo:rustc-link-arg` applies only to its own package's targets, so every package that
// links libtorch prints the same rpaths.

/// Prints rpaths to libtorch's libraries: `LIBTORCH/lib` and `LIBTORCH/../nvidia/*/lib`
/// (the CUDA runtime libraries the pip wheel's libtorch_cpu.so links against; all of CUDA
/// for a GPU install). `LIBTORCH` comes from `.cargo/config.toml` (the repo's `.deps`).
fn print_libtorch_rpaths() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let Some(libtorch) = std::env::var_os("LIBTORCH") else {
        return;
    };
    let libtorch = std::path::PathBuf::from(libtorch);
    let libtorch = libtorch.canonicalize().unwrap_or(libtorch);
    let mut dirs = vec![libtorch.join("lib")];
    if let Some(Ok(entries)) = libtorch.parent().map(|root| std::fs::read_dir(root.join("nvidia"))) {
        let mut libs: Vec<_> = entries
            .flatten()
            .map(|e| e.path().join("lib"))
            .filter(|p| p.is_dir())
            .collect();
        libs.sort();
        dirs.extend(libs);
    }
    for dir in dirs {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", dir.display());
    }
}
