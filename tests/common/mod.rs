//! Helpers shared by the integration tests: paths of bundled models, temp dirs, tree comparison.
#![allow(dead_code)]

use nge::mjcf::{Document, Element, Node};
use std::path::{Path, PathBuf};

/// The crate root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The bundled reference creatures.
pub fn assets() -> Vec<PathBuf> {
    ["fish", "walker", "cheetah", "hopper"].iter().map(|n| root().join("assets").join(format!("{n}.xml"))).collect()
}

/// The bundled template worlds.
pub fn template_worlds() -> Vec<PathBuf> {
    ["fish", "walker", "cheetah"].iter().map(|n| root().join("mjcf_templates").join(n).join("world.xml")).collect()
}

/// Every bundled model.
pub fn all_models() -> Vec<PathBuf> {
    let mut v = assets();
    v.extend(template_worlds());
    v
}

/// The template a bundled model belongs to.
pub fn task_of(path: &Path) -> &'static str {
    let s = path.to_string_lossy();
    if s.contains("fish") {
        "fish"
    } else if s.contains("cheetah") {
        "cheetah"
    } else {
        "walker"
    }
}

/// A fresh temporary folder.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

/// A tree with every source position cleared, for comparing structure and content only.
pub fn strip(e: &Element) -> Element {
    let mut e = e.clone();
    e.pos = None;
    e.children = e
        .children
        .iter()
        .map(|n| match n {
            Node::Element(c) => Node::Element(strip(c)),
            other => other.clone(),
        })
        .collect();
    e
}

/// Parses a document from text written to a temp file (so includes and errors name a file).
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::fs::write(&p, text).unwrap();
    p
}

/// Loads and flattens a document.
pub fn load(path: &Path) -> Document {
    Document::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).flattened()
}

/// The `nge` binary built for these tests.
pub fn nge() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_nge"))
}

/// An ordinary MJCF robot with one actuator: a box on a damped slider along x.
pub const SLIDING_CART: &str = r#"<mujoco><worldbody><body name="cart"><joint name="s" type="slide" axis="1 0 0" damping="5"/>
  <geom type="box" size="0.1 0.1 0.1" mass="1"/></body></worldbody>
  <actuator><motor joint="s" gear="5" ctrlrange="-1 1"/></actuator></mujoco>"#;

/// A process started in its own process group, ended with the whole group when dropped: a
/// launcher (`rerun`, `nge view --web`) and the servers it starts end together, and nothing the
/// test did not start is touched (the group's id is the child's pid).
pub struct Group(pub std::process::Child);

impl Group {
    /// Spawns `cmd` as the leader of a new process group.
    pub fn spawn(cmd: &mut std::process::Command) -> Group {
        use std::os::unix::process::CommandExt;
        Group(cmd.process_group(0).spawn().expect("cannot start the process"))
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        let pgid = self.0.id();
        assert!(pgid > 1);
        // `pkill -g` takes the group id as a positive number, so nothing else can be hit (Debian's
        // `kill -TERM -PGID` reaches every process).
        let _ = std::process::Command::new("pkill").args(["-TERM", "-g", &pgid.to_string()]).status();
        let _ = self.0.wait();
    }
}

/// The `rerun` CLI of the set-up (the same one `nge view` starts).
pub fn rerun_exe() -> PathBuf {
    PathBuf::from(nge::viz::viewer().expect("the rerun CLI from scripts/setup.sh"))
}
