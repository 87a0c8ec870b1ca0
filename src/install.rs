//! Where the set-up put what nge runs besides itself: the Python virtual environment with MuJoCo's
//! renderer, the Rerun viewer and Ray. A leaf module: every layer may ask it.

use std::path::{Path, PathBuf};

/// The set-up's Python virtual environment: `$NGE_HOME/venv` when `NGE_HOME` is set, else the
/// environment whose MuJoCo library this binary links (recorded by `build.rs`).
pub fn venv() -> Option<PathBuf> {
    if let Ok(home) = std::env::var("NGE_HOME") {
        return Some(Path::new(&home).join("venv"));
    }
    let built = env!("NGE_VENV");
    (!built.is_empty()).then(|| PathBuf::from(built))
}

/// The Python with `mujoco` (and `rerun`, `ray`): `$NGE_PYTHON`, else the [`venv`]'s, else
/// `python3` from PATH.
pub fn python() -> PathBuf {
    if let Ok(p) = std::env::var("NGE_PYTHON") {
        return PathBuf::from(p);
    }
    venv().map(|v| v.join("bin/python")).filter(|p| p.is_file()).unwrap_or_else(|| PathBuf::from("python3"))
}
