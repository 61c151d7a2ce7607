//! Generates the table of built-in tracks from the `.npy` files in `tracks/` and
//! `tracks/simapp/` (provenance in `tracks/SOURCES.md`): `$OUT_DIR/builtin_tracks.rs` holds
//! `&[(name, include_bytes!(path)), ...]`, which `src/track/mod.rs` includes as `BUILTIN`.
//!
//! Order: the three project tracks first, then every other name sorted case-insensitively
//! (ties by bytes), so `builtin_track_names()` is stable whatever the file system lists.

use std::path::PathBuf;

/// The tracks the paper trains and evaluates on, listed first.
const FIRST: [&str; 3] = ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"];

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let mut tracks: Vec<(String, PathBuf)> = Vec::new();
    for sub in ["tracks", "tracks/simapp"] {
        let dir = manifest.join(sub);
        println!("cargo:rerun-if-changed={}", dir.display());
        let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()));
        for entry in entries {
            let path = entry.expect("a directory entry").path();
            if path.extension().is_some_and(|e| e == "npy") {
                let name = path
                    .file_stem()
                    .and_then(|s| s.to_str())
                    .unwrap_or_else(|| panic!("{}: the name must be UTF-8", path.display()))
                    .to_string();
                assert!(
                    name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-'),
                    "{}: a track name has only letters, digits, '_' and '-'",
                    path.display()
                );
                tracks.push((name, path));
            }
        }
    }
    let rank = |n: &str| FIRST.iter().position(|f| *f == n).unwrap_or(FIRST.len());
    tracks.sort_by(|(a, _), (b, _)| {
        (rank(a), a.to_ascii_lowercase(), a.as_str()).cmp(&(rank(b), b.to_ascii_lowercase(), b.as_str()))
    });
    for w in tracks.windows(2) {
        assert!(
            w[0].0 != w[1].0,
            "track {} is in two places: {} and {}",
            w[0].0,
            w[0].1.display(),
            w[1].1.display()
        );
    }
    for (k, f) in FIRST.iter().enumerate() {
        assert!(tracks.get(k).is_some_and(|(n, _)| n == f), "tracks/{f}.npy is missing");
    }
    let mut code = String::from("&[\n");
    for (name, path) in &tracks {
        let path = path.to_str().expect("a UTF-8 path");
        code.push_str(&format!("    ({name:?}, include_bytes!({path:?})),\n"));
    }
    code.push_str("]\n");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR")).join("builtin_tracks.rs");
    std::fs::write(&out, code).unwrap_or_else(|e| panic!("writing {}: {e}", out.display()));
}
