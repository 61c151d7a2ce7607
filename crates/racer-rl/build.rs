//! Sets an rpath to libtorch's libraries on racer-rl's own tests, benches and examples, so they
//! run without LD_LIBRARY_PATH.
include!("../build-support/libtorch_rpath.rs");

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=../build-support/libtorch_rpath.rs");
    print_libtorch_rpaths();
}
