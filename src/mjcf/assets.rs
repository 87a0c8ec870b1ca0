//! File references of a model as one concept: the mesh, skin and height-field files and the
//! textures a model names, each resolved once the way MuJoCo 3.17 resolves it, and a document
//! rewritten so its references hold from another place. Every writer of a model goes through here:
//! `flatten` and `mutate` write references relative to their output ([`Document::relocated`]),
//! in-memory compiles and run folders use absolute ones, and `export` copies the files beside its
//! output ([`Document::bundled`]).
//!
//! MuJoCo's rule, measured on 3.17: `<compiler meshdir>` (mesh, skin, hfield) and `texturedir`
//! (texture), falling back to `assetdir`, are relative to the main file's folder wherever the
//! `<compiler>` is written; a relative `file` is looked for under that folder, then under that folder
//! joined with the including file's folder relative to the main one; `strippath` keeps only the
//! file name.

use super::doc::{Document, ElementId, ElementRef};
use super::error::{MjcfError, Result};
use std::path::{Component, Path, PathBuf};

/// Elements whose files live under `meshdir`.
const MESH_TAGS: &[&str] = &["mesh", "skin", "hfield"];
/// Attributes that name a file (a cube texture names one per face).
const FILE_ATTRS: &[&str] = &["file", "fileright", "fileleft", "fileup", "filedown", "filefront", "fileback"];
/// The `<compiler>` attributes that place asset files.
const DIR_ATTRS: &[&str] = &["meshdir", "texturedir", "assetdir", "strippath"];

/// One file reference of a model.
#[derive(Debug, Clone, PartialEq)]
pub struct AssetFile {
    /// The element's tag (`mesh`, `texture`, ...).
    pub tag: String,
    /// The attribute holding the file (`file`, `fileright`, ...).
    pub attr: String,
    /// The value as written.
    pub written: String,
    /// Where MuJoCo finds it (the first candidate that exists, else the first candidate).
    pub resolved: PathBuf,
}

/// How a model's `<compiler>` elements place asset files.
#[derive(Debug, Clone, Default)]
struct Dirs {
    mesh: Option<String>,
    texture: Option<String>,
    asset: Option<String>,
    strip: bool,
}

impl Dirs {
    fn of(doc: &Document) -> Dirs {
        let mut d = Dirs::default();
        for c in doc.root().descendants().into_iter().filter(|e| e.tag() == "compiler") {
            let take = |slot: &mut Option<String>, a: &str| {
                if let Some(v) = c.attr(a) {
                    *slot = Some(v.to_string());
                }
            };
            take(&mut d.mesh, "meshdir");
            take(&mut d.texture, "texturedir");
            take(&mut d.asset, "assetdir");
            if let Some(s) = c.attr("strippath") {
                d.strip = s == "true";
            }
        }
        d
    }

    /// The folder a tag's files are looked for in, relative to `main` unless absolute.
    fn folder(&self, tag: &str, main: &Path) -> PathBuf {
        let dir = if MESH_TAGS.contains(&tag) { &self.mesh } else { &self.texture };
        let dir = dir.as_ref().or(self.asset.as_ref()).map(PathBuf::from).unwrap_or_default();
        if dir.is_absolute() { dir } else { main.join(dir) }
    }
}

/// Where MuJoCo finds `written`, named in an element read from `source`, for a model whose main
/// file is in `main`.
fn resolve(dirs: &Dirs, tag: &str, written: &str, source: Option<&Path>, main: &Path) -> PathBuf {
    let mut file = PathBuf::from(written);
    if dirs.strip {
        file = file.file_name().map(PathBuf::from).unwrap_or(file);
    }
    if file.is_absolute() {
        return file;
    }
    let folder = dirs.folder(tag, main);
    let first = folder.join(&file);
    let included =
        source.and_then(Path::parent).and_then(|p| relative_to(p, main)).filter(|p| !p.as_os_str().is_empty());
    match included.map(|inc| folder.join(inc).join(&file)) {
        Some(second) if !first.exists() && second.exists() => second,
        _ => first,
    }
}

/// `path` relative to `base` when it lies below it (both as written or both canonical).
fn relative_to(path: &Path, base: &Path) -> Option<PathBuf> {
    let canon = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    canon(path).strip_prefix(canon(base)).ok().map(Path::to_path_buf)
}

/// A relative path from folder `from` to `to` (both absolute), with `..` where needed.
fn path_between(from: &Path, to: &Path) -> Option<PathBuf> {
    let (a, b): (Vec<Component>, Vec<Component>) = (from.components().collect(), to.components().collect());
    if a.first() != b.first() {
        return None;
    }
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..a.len() {
        out.push("..");
    }
    for c in &b[common..] {
        out.push(c);
    }
    Some(out)
}

/// Absolute and canonical when the file exists.
fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf()))
}

/// Whether an element's file attributes are asset references (`<texture builtin>` has none).
fn is_asset(e: &ElementRef) -> bool {
    MESH_TAGS.contains(&e.tag()) || e.tag() == "texture"
}

/// The file an element was read from.
fn source<'a>(e: &ElementRef<'a>) -> Option<&'a Path> {
    e.pos().map(|p| p.file.as_path())
}

impl Document {
    /// The folder relative references are resolved from: the main file's, else the working one.
    fn main_dir(&self) -> PathBuf {
        absolute(&self.base_dir().filter(|d| !d.as_os_str().is_empty()).unwrap_or_else(|| PathBuf::from(".")))
    }

    /// Every file reference of the model, resolved.
    pub fn asset_files(&self) -> Vec<AssetFile> {
        let (dirs, main) = (Dirs::of(self), self.main_dir());
        let mut out = Vec::new();
        for e in self.root().descendants().into_iter().filter(is_asset) {
            for &attr in FILE_ATTRS {
                if let Some(w) = e.attr(attr) {
                    let resolved = resolve(&dirs, e.tag(), w, source(&e), &main);
                    out.push(AssetFile { tag: e.tag().into(), attr: attr.into(), written: w.into(), resolved });
                }
            }
        }
        out
    }

    /// The same model, includes flattened, with its file references rewritten to hold from folder
    /// `to` (`None`: absolute paths), and the `<compiler>`'s asset folders dropped (they are part
    /// of each reference now). References are left exactly as written when `to` is the model's own folder and no asset
    /// comes from an included file in another folder.
    pub fn relocated(&self, to: Option<&Path>) -> Document {
        let main = self.main_dir();
        let to = to.map(absolute);
        let untouched = to.as_ref() == Some(&main)
            && self
                .root()
                .descendants()
                .iter()
                .filter(|e| is_asset(e))
                .all(|e| source(e).and_then(|p| p.parent().map(absolute)).is_none_or(|dir| dir == main));
        if untouched {
            return self.flattened();
        }
        self.rewritten(&mut |f: &AssetFile| {
            let target = absolute(&f.resolved);
            let rel = to.as_ref().and_then(|dir| path_between(dir, &target));
            Ok(rel.unwrap_or(target).to_string_lossy().into_owned())
        })
        .unwrap_or_else(|_| self.flattened())
    }

    /// The same model with every referenced file copied into `<stem>_assets/` beside `output`,
    /// and the references pointing there (relative to `output`'s folder). Files with the same
    /// name from different folders are kept apart (`name`, `1_name`, ...).
    pub fn bundled(&self, output: &Path) -> Result<Document> {
        let stem = output.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "model".into());
        let folder = format!("{stem}_assets");
        let dest = output.parent().unwrap_or(Path::new("")).join(&folder);
        let mut placed: Vec<(PathBuf, String)> = Vec::new();
        self.rewritten(&mut |f: &AssetFile| {
            let src = absolute(&f.resolved);
            if let Some((_, name)) = placed.iter().find(|(p, _)| *p == src) {
                return Ok(format!("{folder}/{name}"));
            }
            let base = src.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "asset".into());
            let taken = |n: &str| placed.iter().any(|(_, m)| m == n);
            let name = (0..).map(|i| if i == 0 { base.clone() } else { format!("{i}_{base}") }).find(|n| !taken(n));
            let name = name.unwrap_or(base);
            let io = |cause| MjcfError::Io { path: src.clone(), cause };
            std::fs::create_dir_all(&dest).map_err(|cause| MjcfError::Io { path: dest.clone(), cause })?;
            std::fs::copy(&src, dest.join(&name)).map_err(io)?;
            placed.push((src, name.clone()));
            Ok(format!("{folder}/{name}"))
        })
    }

    /// A copy with each file reference replaced by `new(reference)` and the compiler's asset
    /// folders dropped; includes are flattened first.
    fn rewritten(&self, new: &mut impl FnMut(&AssetFile) -> Result<String>) -> Result<Document> {
        let (dirs, main) = (Dirs::of(self), self.main_dir());
        let mut doc = self.flattened();
        let compilers: Vec<ElementId> =
            doc.root().descendants().iter().filter(|e| e.tag() == "compiler").map(|e| e.id()).collect();
        for c in compilers {
            DIR_ATTRS.iter().for_each(|a| drop(doc.remove_attr(c, a)));
        }
        let mut edits = Vec::new();
        for e in doc.root().descendants().into_iter().filter(is_asset) {
            for &attr in FILE_ATTRS {
                let Some(w) = e.attr(attr) else { continue };
                let resolved = resolve(&dirs, e.tag(), w, source(&e), &main);
                let f = AssetFile { tag: e.tag().into(), attr: attr.into(), written: w.into(), resolved };
                edits.push((e.id(), attr, new(&f)?));
            }
        }
        for (id, attr, value) in edits {
            doc.set_attr(id, attr, value);
        }
        Ok(doc)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_between_folders() {
        let p = |s: &str| PathBuf::from(s);
        assert_eq!(path_between(&p("/a/b"), &p("/a/c/m.stl")), Some(p("../c/m.stl")));
        assert_eq!(path_between(&p("/a"), &p("/a/m.stl")), Some(p("m.stl")));
        assert_eq!(path_between(&p("/a/b/c"), &p("/x.stl")), Some(p("../../../x.stl")));
    }

    #[test]
    fn compiler_folders_and_strippath_place_files() {
        let doc = Document::parse_str(
            r#"<mujoco><compiler meshdir="m" texturedir="/t" strippath="true"/>
              <asset><mesh file="sub/a.stl"/><texture name="x" file="b.png"/><hfield file="h.png"/>
              <texture name="sky" builtin="gradient"/></asset><worldbody/></mujoco>"#,
            "x",
        )
        .unwrap();
        let files = doc.asset_files();
        let main = absolute(Path::new("."));
        assert_eq!(files.len(), 3);
        assert_eq!(files[0].resolved, main.join("m/a.stl"));
        assert_eq!(files[1].resolved, PathBuf::from("/t/b.png"));
        assert_eq!(files[2].resolved, main.join("m/h.png"));
        let abs = doc.relocated(None);
        assert!(abs.asset_files().iter().all(|f| Path::new(&f.written).is_absolute()));
        let compiler = abs.root().child("compiler").unwrap();
        assert!(compiler.attr("meshdir").is_none() && compiler.attr("strippath").is_none());
    }
}
