//! Gives the `nge` binary (and every test binary) an rpath to libtorch and libmujoco, so it runs
//! without `LD_LIBRARY_PATH`. The paths come from `LIBTORCH` and `MUJOCO_DYNAMIC_LINK_DIR`, which
//! `.cargo/config.toml` points at the links `scripts/setup.sh` makes; symlinks are resolved so the
//! rpath names the machine-level install, not this checkout.

use std::path::{Path, PathBuf};

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo:rerun-if-changed=build.rs");
    match std::env::var_os("LIBTORCH") {
        Some(torch) => rpath(&resolve(Path::new(&torch)).join("lib")),
        None => missing("LIBTORCH"),
    }
    match std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR") {
        Some(dir) => rpath(&mujoco_dir(Path::new(&dir))),
        None => missing("MUJOCO_DYNAMIC_LINK_DIR"),
    }
}

/// The folder that really holds libmujoco (the link target's folder, when `libmujoco.so` is a link).
fn mujoco_dir(dir: &Path) -> PathBuf {
    let lib = dir.join("libmujoco.so");
    match std::fs::canonicalize(&lib) {
        Ok(real) => real.parent().map(Path::to_path_buf).unwrap_or(resolve(dir)),
        Err(_) => resolve(dir),
    }
}

fn resolve(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

fn rpath(dir: &Path) {
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", dir.display());
}

fn missing(var: &str) {
    println!("cargo:warning={var} is not set: run scripts/setup.sh first");
}
