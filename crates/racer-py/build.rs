//! An rpath to libtorch (racer.Trainer runs racer's PPO), so the extension module loads
//! without LD_LIBRARY_PATH. No libpython rpath: the module runs inside the interpreter.
include!("../build-support/libtorch_rpath.rs");

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=../build-support/libtorch_rpath.rs");
    print_libtorch_rpaths();
}
