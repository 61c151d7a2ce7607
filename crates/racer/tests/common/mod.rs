//! Helpers shared by the CLI integration tests that include this module.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the racer program with `args` (libtorch on one thread, as CI would), waited for.
pub fn racer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_racer"))
        .env("OMP_NUM_THREADS", "1")
        .args(args)
        .output()
        .unwrap()
}

/// stdout then stderr, for assertion messages.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A fresh, empty scratch directory for one test, named by `prefix` and the process.
pub fn tmp(prefix: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("{prefix}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A path as the `&str` a command line takes.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}
