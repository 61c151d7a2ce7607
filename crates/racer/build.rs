//! Sets an rpath to libtorch (installed by scripts/setup-libtorch.sh into .deps/) so the
//! `racer` binary runs without LD_LIBRARY_PATH.
fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let Some(lt) = std::env::var_os("LIBTORCH") else {
        return;
    };
    let lt = std::path::PathBuf::from(lt);
    let lt = lt.canonicalize().unwrap_or(lt);
    let mut dirs = vec![lt.join("lib")];
    if let Some(Ok(rd)) = lt.parent().map(|r| std::fs::read_dir(r.join("nvidia"))) {
        let mut v: Vec<_> = rd
            .flatten()
            .map(|e| e.path().join("lib"))
            .filter(|p| p.is_dir())
            .collect();
        v.sort();
        dirs.extend(v);
    }
    for d in dirs {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", d.display());
    }
}
