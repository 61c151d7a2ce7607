//! No rpath into this checkout: the module loads libtorch from the user's `torch` package.
//! `racer_train/__init__.py` imports torch first, which loads libtorch_cpu.so and libc10.so
//! into the process, and the loader then resolves this module's NEEDED entries by soname.
//! `$ORIGIN/../torch/lib` (torch beside racer_train in site-packages) is the fallback for a
//! loader that meets the module before torch.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rustc-link-arg=-Wl,-rpath,$ORIGIN/../torch/lib");
}
