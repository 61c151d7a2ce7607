//! An rpath to libpython on this package's own tests, so they run without LD_LIBRARY_PATH
//! (pyenv and other non-system Pythons keep libpython outside the loader's search path).
//! The `racer` binary crate carries the same line in its own build script.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    pyo3_build_config::add_libpython_rpath_link_args();
}
