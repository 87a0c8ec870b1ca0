//! Gives the `nge` binary (and every test binary) an rpath to libtorch and libmujoco, so it runs
//! without `LD_LIBRARY_PATH`. The paths come from `LIBTORCH` and `MUJOCO_DYNAMIC_LINK_DIR`, which
//! `.cargo/config.toml` points at the links `scripts/setup.sh` makes; symlinks are resolved so the
//! rpath names the machine-level install, not this checkout. It also records the Python virtual
//! environment that MuJoCo came from (`NGE_VENV`), where the renderer, the viewer and Ray live.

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
        Some(dir) => {
            let lib = mujoco_dir(Path::new(&dir));
            rpath(&lib);
            venv(&lib);
        }
        None => missing("MUJOCO_DYNAMIC_LINK_DIR"),
    }
}

/// Tells the crate (`NGE_VENV`) which Python virtual environment holds the MuJoCo it links: the
/// same environment has the renderer's `mujoco` module, `rerun` and `ray`.
fn venv(lib: &Path) {
    let venv = lib.ancestors().find(|a| a.join("pyvenv.cfg").is_file());
    println!("cargo:rustc-env=NGE_VENV={}", venv.map(|v| v.display().to_string()).unwrap_or_default());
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
