//! The owned MJCF tree: elements with their attributes in the author's order, text, comments and
//! resolved `<include>`s; reading with roxmltree (positions, limits, include safety) and writing
//! with quick-xml.

use super::error::{MjcfError, Result, SrcPos, at};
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

/// One XML element as written by the author.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// The tag, e.g. `body`.
    pub tag: String,
    /// Attributes in document order.
    pub attrs: Vec<(String, String)>,
    /// Child nodes in document order.
    pub children: Vec<Node>,
    /// Where it was read from; `None` for elements `nge` made.
    pub pos: Option<SrcPos>,
}

/// A child of an element.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A child element.
    Element(Element),
    /// Non-whitespace text.
    Text(String),
    /// A comment (without `<!--` and `-->`).
    Comment(String),
    /// An `<include>` together with the content it brings in.
    Include(Include),
}

/// A resolved `<include file=...>`.
#[derive(Debug, Clone, PartialEq)]
pub struct Include {
    /// The include element as written.
    pub element: Element,
    /// The included file.
    pub path: PathBuf,
    /// The children of the included file's top-level element, which replace the include.
    pub content: Vec<Node>,
}

/// A parsed MJCF model: the `<mujoco>` element and the comments around it.
#[derive(Debug, Clone, PartialEq)]
pub struct Document {
    /// The top-level element (normally `<mujoco>`).
    pub root: Element,
    /// Comments before the top-level element.
    pub prolog: Vec<Node>,
    /// The main file, when read from one.
    pub path: Option<PathBuf>,
}

impl Element {
    /// A new element without attributes or children.
    pub fn new(tag: &str) -> Element {
        Element { tag: tag.to_string(), attrs: Vec::new(), children: Vec::new(), pos: None }
    }

    /// Builder: adds an attribute.
    pub fn with(mut self, name: &str, value: impl Into<String>) -> Element {
        self.set_attr(name, value);
        self
    }

    /// Builder: adds a child element.
    pub fn with_child(mut self, child: Element) -> Element {
        self.children.push(Node::Element(child));
        self
    }

    /// The value of an attribute as written.
    pub fn attr(&self, name: &str) -> Option<&str> {
        self.attrs.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str())
    }

    /// Sets an attribute, keeping its place if it exists, appending it otherwise.
    pub fn set_attr(&mut self, name: &str, value: impl Into<String>) {
        let value = value.into();
        match self.attrs.iter_mut().find(|(k, _)| k == name) {
            Some(slot) => slot.1 = value,
            None => self.attrs.push((name.to_string(), value)),
        }
    }

    /// Removes an attribute; returns its value.
    pub fn remove_attr(&mut self, name: &str) -> Option<String> {
        let i = self.attrs.iter().position(|(k, _)| k == name)?;
        Some(self.attrs.remove(i).1)
    }

    /// Child elements, looking through includes.
    pub fn elements(&self) -> Vec<&Element> {
        let mut out = Vec::new();
        collect_elements(&self.children, &mut out);
        out
    }

    /// Direct child elements (not through includes), mutable.
    pub fn elements_mut(&mut self) -> impl Iterator<Item = &mut Element> {
        self.children.iter_mut().filter_map(|n| match n {
            Node::Element(e) => Some(e),
            _ => None,
        })
    }

    /// The first child element with a tag, looking through includes.
    pub fn child(&self, tag: &str) -> Option<&Element> {
        self.elements().into_iter().find(|e| e.tag == tag)
    }

    /// The element at a path of child indices (indices into `children`), in a flattened tree.
    pub fn at_path(&self, path: &[usize]) -> Option<&Element> {
        let mut cur = self;
        for &i in path {
            match cur.children.get(i)? {
                Node::Element(e) => cur = e,
                _ => return None,
            }
        }
        Some(cur)
    }

    /// Mutable access by path, in a flattened tree.
    pub fn at_path_mut(&mut self, path: &[usize]) -> Option<&mut Element> {
        let mut cur = self;
        for &i in path {
            match cur.children.get_mut(i)? {
                Node::Element(e) => cur = e,
                _ => return None,
            }
        }
        Some(cur)
    }

    /// Direct child elements with their indices in `children`.
    pub fn indexed(&self) -> impl Iterator<Item = (usize, &Element)> {
        self.children.iter().enumerate().filter_map(|(i, n)| match n {
            Node::Element(e) => Some((i, e)),
            _ => None,
        })
    }

    /// Where this element is, for messages.
    pub fn at(&self) -> String {
        at(&self.pos)
    }

    /// This element and every element below it (breadth-first), looking through includes.
    pub fn descendants(&self) -> Vec<&Element> {
        let mut out = vec![self];
        let mut i = 0;
        while i < out.len() {
            let kids = out[i].elements();
            out.extend(kids);
            i += 1;
        }
        out
    }
}

fn collect_elements<'a>(nodes: &'a [Node], out: &mut Vec<&'a Element>) {
    for n in nodes {
        match n {
            Node::Element(e) => out.push(e),
            Node::Include(inc) => collect_elements(&inc.content, out),
            _ => {}
        }
    }
}

impl Document {
    /// Reads a model file and the files it includes, with the default limits.
    pub fn load(path: &Path) -> Result<Document> {
        Document::load_with(path, &Limits::default())
    }

    /// Reads a model file and the files it includes.
    pub fn load_with(path: &Path, limits: &Limits) -> Result<Document> {
        let mut reader = Reader::new(path, limits)?;
        let (root, prolog) = reader.read_file(path)?;
        if root.tag != "mujoco" {
            return Err(MjcfError::Invalid {
                pos: root.at(),
                message: format!("top-level element is <{}>, expected <mujoco>", root.tag),
            });
        }
        Ok(Document { root, prolog, path: Some(path.to_path_buf()) })
    }

    /// Parses a model from a string; `name` is used in messages. Includes are refused.
    pub fn parse_str(text: &str, name: &str) -> Result<Document> {
        let file = Arc::new(PathBuf::from(name));
        let limits = Limits::default();
        let (root, prolog) = parse_tree(text, &file, &limits)?;
        if let Some(inc) = root.descendants().into_iter().find(|e| e.tag == "include") {
            return Err(MjcfError::Include {
                pos: inc.at(),
                file: inc.attr("file").unwrap_or("").to_string(),
                reason: "includes need a model read from a file".into(),
            });
        }
        Ok(Document { root, prolog, path: None })
    }

    /// The folder of the main file (asset and include paths are relative to it).
    pub fn base_dir(&self) -> Option<PathBuf> {
        let p = self.path.as_ref()?;
        Some(p.parent().map(Path::to_path_buf).unwrap_or_default())
    }

    /// The same model with every `<include>` replaced by what it includes.
    pub fn flattened(&self) -> Document {
        let mut doc = self.clone();
        flatten_nodes(&mut doc.root.children);
        doc
    }

    /// Whether any `<include>` is left in the tree.
    pub fn has_includes(&self) -> bool {
        has_include(&self.root.children)
    }

    /// The XML text: includes written as `<include>` (use [`Document::flattened`] to inline them).
    pub fn to_xml(&self) -> String {
        super::write::to_string(self)
    }
}

fn has_include(nodes: &[Node]) -> bool {
    nodes.iter().any(|n| match n {
        Node::Include(_) => true,
        Node::Element(e) => has_include(&e.children),
        _ => false,
    })
}

fn flatten_nodes(nodes: &mut Vec<Node>) {
    let mut out = Vec::with_capacity(nodes.len());
    for n in nodes.drain(..) {
        match n {
            Node::Include(inc) => {
                let mut content = inc.content;
                flatten_nodes(&mut content);
                out.extend(content);
            }
            Node::Element(mut e) => {
                flatten_nodes(&mut e.children);
                out.push(Node::Element(e));
            }
            other => out.push(other),
        }
    }
    *nodes = out;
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

    fn read_file(&mut self, path: &Path) -> Result<(Element, Vec<Node>)> {
        let text = self.read_text(path)?;
        self.stack.push(canonical(path)?);
        let file = Arc::new(path.to_path_buf());
        let (mut root, prolog) = parse_tree(&text, &file, self.limits)?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        self.resolve_includes(&mut root.children, &dir)?;
        self.stack.pop();
        Ok((root, prolog))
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

    fn resolve_includes(&mut self, nodes: &mut [Node], dir: &Path) -> Result<()> {
        for n in nodes.iter_mut() {
            let Node::Element(e) = n else { continue };
            if e.tag == "include" {
                *n = Node::Include(self.include(e.clone(), dir)?);
            } else {
                self.resolve_includes(&mut e.children, dir)?;
            }
        }
        Ok(())
    }

    fn include(&mut self, element: Element, dir: &Path) -> Result<Include> {
        let file = element.attr("file").unwrap_or("").to_string();
        let refuse =
            |reason: &str| MjcfError::Include { pos: element.at(), file: file.clone(), reason: reason.to_string() };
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
        let (root, _) = self.read_file(&path)?;
        Ok(Include { element, path, content: root.children })
    }
}

fn canonical(path: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(path).map_err(|cause| MjcfError::Io { path: path.to_path_buf(), cause })
}

/// Parses one XML text into an owned tree (no include resolution).
fn parse_tree(text: &str, file: &Arc<PathBuf>, limits: &Limits) -> Result<(Element, Vec<Node>)> {
    let opts = roxmltree::ParsingOptions { allow_dtd: false, nodes_limit: limits.max_nodes, ..Default::default() };
    let xml = roxmltree::Document::parse_with_options(text, opts).map_err(|e| {
        let p = e.pos();
        MjcfError::Xml { pos: SrcPos { file: file.clone(), line: p.row, col: p.col }, message: e.to_string() }
    })?;
    let conv = Converter { xml: &xml, file, max_depth: limits.max_depth };
    let mut prolog = Vec::new();
    let mut root = None;
    for n in xml.root().children() {
        if n.is_element() {
            root = Some(conv.element(n, 1)?);
        } else if n.is_comment() && root.is_none() {
            prolog.push(Node::Comment(n.text().unwrap_or("").to_string()));
        }
    }
    let root = root.ok_or_else(|| MjcfError::Xml {
        pos: SrcPos { file: file.clone(), line: 1, col: 1 },
        message: "no top-level element".into(),
    })?;
    Ok((root, prolog))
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

    fn element(&self, n: roxmltree::Node, depth: usize) -> Result<Element> {
        let pos = self.pos(n.range().start);
        if depth > self.max_depth {
            return Err(MjcfError::TooDeep { pos, limit: self.max_depth });
        }
        let attrs = n.attributes().map(|a| (qualified(a.namespace(), a.name(), n), a.value().to_string()));
        let mut e = Element {
            tag: n.tag_name().name().to_string(),
            attrs: attrs.collect(),
            children: Vec::new(),
            pos: Some(pos),
        };
        for c in n.children() {
            if c.is_element() {
                e.children.push(Node::Element(self.element(c, depth + 1)?));
            } else if c.is_comment() {
                e.children.push(Node::Comment(c.text().unwrap_or("").to_string()));
            } else if let Some(t) = c.text().filter(|t| c.is_text() && !t.trim().is_empty()) {
                e.children.push(Node::Text(t.trim().to_string()));
            }
        }
        Ok(e)
    }
}

/// Attribute names keep their prefix (`xlink:href`) so unknown namespaced attributes survive.
fn qualified(ns: Option<&str>, name: &str, n: roxmltree::Node) -> String {
    match ns.and_then(|uri| n.lookup_prefix(uri)) {
        Some(prefix) if !prefix.is_empty() => format!("{prefix}:{name}"),
        _ => name.to_string(),
    }
}
