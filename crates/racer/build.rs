//! Sets rpaths to libtorch (installed by scripts/setup-libtorch.sh into .deps/) and to
//! libpython (Python reward functions run in an embedded interpreter) so the `racer` binary
//! runs without LD_LIBRARY_PATH.
include!("../build-support/libtorch_rpath.rs");

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=../build-support/libtorch_rpath.rs");
    pyo3_build_config::add_libpython_rpath_link_args();
    print_libtorch_rpaths();
}
