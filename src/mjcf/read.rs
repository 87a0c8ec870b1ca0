//! Reading MJCF text into the arena with roxmltree: positions on every element, limits against
//! hostile input (size, depth, node count, no DTD), and `<include>`s resolved safely (inside the
//! model's folder, no cycles).

use super::doc::{Child, Document, ElementId};
use super::error::{MjcfError, Result, SrcPos};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Limits that make hostile input a clear error instead of a hang or a crash.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Largest file accepted, in bytes (each file, and all files of one model together).
    pub max_bytes: u64,
    /// Deepest element nesting accepted.
    pub max_depth: usize,
    /// Most XML nodes in one file.
    pub max_nodes: u32,
}

impl Default for Limits {
    fn default() -> Self {
        Limits { max_bytes: 32 << 20, max_depth: 512, max_nodes: 2_000_000 }
    }
}

/// Reads a model file and the files it includes.
pub fn load(path: &Path, limits: &Limits) -> Result<Document> {
    let mut reader = Reader::new(path, limits)?;
    let text = reader.read_text(path)?;
    reader.stack.push(canonical(path)?);
    let file = Arc::new(path.to_path_buf());
    let mut doc = parse_root(&text, &file, limits)?;
    if doc.root().tag() != "mujoco" {
        let message = format!("top-level element is <{}>, expected <mujoco>", doc.root().tag());
        return Err(doc.invalid(message));
    }
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let root = doc.root().id();
    reader.resolve_includes(&mut doc, root, &dir)?;
    doc.path = Some(path.to_path_buf());
    Ok(doc)
}

/// Parses a model from a string; `name` is used in messages. Includes are refused.
pub fn parse_str(text: &str, name: &str) -> Result<Document> {
    let file = Arc::new(PathBuf::from(name));
    let doc = parse_root(text, &file, &Limits::default())?;
    if let Some(inc) = doc.root().descendants().into_iter().find(|e| e.tag() == "include") {
        return Err(MjcfError::Include {
            pos: inc.at(),
            file: inc.attr("file").unwrap_or("").to_string(),
            reason: "includes need a model read from a file".into(),
        });
    }
    Ok(doc)
}

/// Reads files, following includes safely.
struct Reader<'a> {
    limits: &'a Limits,
    /// The model's folder, canonical: no include may leave it.
    root_dir: PathBuf,
    /// Canonical paths of the files being read (for cycle detection).
    stack: Vec<PathBuf>,
    /// Bytes read so far over all files.
    total: u64,
}

impl<'a> Reader<'a> {
    fn new(path: &Path, limits: &'a Limits) -> Result<Reader<'a>> {
        let canon = canonical(path)?;
        let root_dir = canon.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(Reader { limits, root_dir, stack: Vec::new(), total: 0 })
    }

    fn read_text(&mut self, path: &Path) -> Result<String> {
        let io = |cause| MjcfError::Io { path: path.to_path_buf(), cause };
        let size = std::fs::metadata(path).map_err(io)?.len();
        self.total += size;
        if size > self.limits.max_bytes || self.total > self.limits.max_bytes {
            let size = size.max(self.total);
            let limit = self.limits.max_bytes;
            return Err(MjcfError::TooLarge { path: path.to_path_buf(), size, limit });
        }
        let bytes = std::fs::read(path).map_err(io)?;
        String::from_utf8(bytes).map_err(|e| MjcfError::Xml {
            pos: SrcPos { file: Arc::new(path.to_path_buf()), line: 1, col: 1 },
            message: format!("not UTF-8 text: {e}"),
        })
    }

    /// Resolves every `<include>` below `id`, read from a file in `dir`.
    fn resolve_includes(&mut self, doc: &mut Document, id: ElementId, dir: &Path) -> Result<()> {
        for e in doc.get(id).elements().into_iter().map(|e| e.id()).collect::<Vec<_>>() {
            if doc.get(e).tag() == "include" {
                self.include(doc, e, dir)?;
            } else {
                self.resolve_includes(doc, e, dir)?;
            }
        }
        Ok(())
    }

    fn include(&mut self, doc: &mut Document, id: ElementId, dir: &Path) -> Result<()> {
        let element = doc.get(id);
        let file = element.attr("file").unwrap_or("").to_string();
        let pos = element.at();
        let refuse = |reason: &str| MjcfError::Include { pos: pos.clone(), file: file.clone(), reason: reason.into() };
        if file.is_empty() {
            return Err(refuse("the include has no file attribute"));
        }
        if Path::new(&file).is_absolute() {
            return Err(refuse("absolute include paths are refused; use a path inside the model's folder"));
        }
        let path = dir.join(&file);
        let canon = std::fs::canonicalize(&path).map_err(|e| refuse(&format!("cannot open: {e}")))?;
        if !canon.starts_with(&self.root_dir) {
            return Err(refuse("the path leaves the model's folder"));
        }
        if self.stack.contains(&canon) {
            return Err(refuse("include cycle: the file includes itself"));
        }
        let text = self.read_text(&path)?;
        self.stack.push(canon);
        let xml = parse_xml(&text, &Arc::new(path.clone()), self.limits)?;
        let conv = Converter { xml: &xml, file: &Arc::new(path.clone()), max_depth: self.limits.max_depth };
        if let Some(top) = xml.root().children().find(|n| n.is_element()) {
            conv.children(doc, id, top, 1)?;
        }
        doc.set_included(id, path.clone());
        let inner = path.parent().map(Path::to_path_buf).unwrap_or_default();
        self.resolve_includes(doc, id, &inner)?;
        self.stack.pop();
        Ok(())
    }
}

fn canonical(path: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(path).map_err(|cause| MjcfError::Io { path: path.to_path_buf(), cause })
}

fn parse_xml<'i>(text: &'i str, file: &Arc<PathBuf>, limits: &Limits) -> Result<roxmltree::Document<'i>> {
    let opts = roxmltree::ParsingOptions { allow_dtd: false, nodes_limit: limits.max_nodes, ..Default::default() };
    roxmltree::Document::parse_with_options(text, opts).map_err(|e| {
        let p = e.pos();
        MjcfError::Xml { pos: SrcPos { file: file.clone(), line: p.row, col: p.col }, message: e.to_string() }
    })
}

/// Parses one XML text into a document (no include resolution).
fn parse_root(text: &str, file: &Arc<PathBuf>, limits: &Limits) -> Result<Document> {
    let xml = parse_xml(text, file, limits)?;
    let conv = Converter { xml: &xml, file, max_depth: limits.max_depth };
    let mut prolog = Vec::new();
    let mut top = None;
    for n in xml.root().children() {
        if n.is_element() {
            top = Some(n);
        } else if n.is_comment() && top.is_none() {
            prolog.push(n.text().unwrap_or("").to_string());
        }
    }
    let top = top.ok_or_else(|| MjcfError::Xml {
        pos: SrcPos { file: file.clone(), line: 1, col: 1 },
        message: "no top-level element".into(),
    })?;
    let mut doc = Document::with_root(top.tag_name().name(), conv.attrs(top), Some(conv.pos(top.range().start)));
    doc.prolog = prolog;
    let root = doc.root().id();
    conv.children(&mut doc, root, top, 1)?;
    Ok(doc)
}

struct Converter<'a, 'i> {
    xml: &'a roxmltree::Document<'i>,
    file: &'a Arc<PathBuf>,
    max_depth: usize,
}

impl Converter<'_, '_> {
    fn pos(&self, byte: usize) -> SrcPos {
        let p = self.xml.text_pos_at(byte);
        SrcPos { file: self.file.clone(), line: p.row, col: p.col }
    }

    fn attrs(&self, n: roxmltree::Node) -> Vec<(String, String)> {
        n.attributes().map(|a| (qualified(a.namespace(), a.name(), n), a.value().to_string())).collect()
    }

    /// Converts the children of XML node `n` (at nesting `depth`) into children of `parent`.
    fn children(&self, doc: &mut Document, parent: ElementId, n: roxmltree::Node, depth: usize) -> Result<()> {
        for c in n.children() {
            if c.is_element() {
                let pos = self.pos(c.range().start);
                if depth + 1 > self.max_depth {
                    return Err(MjcfError::TooDeep { pos, limit: self.max_depth });
                }
                let id = doc.new_slot(parent, c.tag_name().name(), self.attrs(c), Some(pos));
                doc.push_child(parent, Child::Element(id));
                self.children(doc, id, c, depth + 1)?;
            } else if c.is_comment() {
                doc.push_child(parent, Child::Comment(c.text().unwrap_or("").to_string()));
            } else if let Some(t) = c.text().filter(|t| c.is_text() && !t.trim().is_empty()) {
                doc.push_child(parent, Child::Text(t.trim().to_string()));
            }
        }
        Ok(())
    }
}

/// Attribute names keep their prefix (`xlink:href`) so unknown namespaced attributes survive.
fn qualified(ns: Option<&str>, name: &str, n: roxmltree::Node) -> String {
    match ns.and_then(|uri| n.lookup_prefix(uri)) {
        Some(prefix) if !prefix.is_empty() => format!("{prefix}:{name}"),
        _ => name.to_string(),
    }
}
