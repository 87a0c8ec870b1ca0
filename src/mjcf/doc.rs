//! The document as an arena: every element of a model lives in one `Vec`, addressed by a stable
//! [`ElementId`] that survives every edit (removed elements leave their slot behind), and knows its
//! parent, its children (elements, text, comments in the author's order), the file and line it was
//! read from, and, through [`ElementRef::class`], the default class MuJoCo applies to it. An
//! `<include>` stays in the arena as an element whose children are the included file's content;
//! [`Document::flattened`] splices them in. Ids are never written: the XML round trip is the
//! author's text.
//!
//! [`Element`] is the other, owned form of a tree: what `nge` builds (a new limb, a new section)
//! and what moves between documents (a robot into a task's world); [`Document::append`] grafts one
//! in, [`Document::extract`] copies one out.

use super::error::{MjcfError, Result, SrcPos, at};
use std::path::{Path, PathBuf};

pub use super::read::Limits;

/// The stable handle of an element of one [`Document`] (and of its clones).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ElementId(u32);

impl ElementId {
    fn index(self) -> usize {
        self.0 as usize
    }
}

/// A child of an element in the arena.
#[derive(Debug, Clone, PartialEq)]
pub enum Child {
    /// A child element.
    Element(ElementId),
    /// Non-whitespace text.
    Text(String),
    /// A comment (without `<!--` and `-->`).
    Comment(String),
}

/// One element's slot in the arena.
#[derive(Debug, Clone, PartialEq)]
struct Slot {
    tag: String,
    attrs: Vec<(String, String)>,
    pos: Option<SrcPos>,
    parent: Option<ElementId>,
    children: Vec<Child>,
    /// For an `<include>`: the included file (the children are its content).
    include: Option<PathBuf>,
    /// The element this one was copied from by [`Document::copy`].
    origin: Option<ElementId>,
    /// False once removed from the tree.
    live: bool,
}

/// A parsed MJCF model: the arena, the `<mujoco>` element, the comments before it.
#[derive(Debug, Clone, PartialEq)]
pub struct Document {
    slots: Vec<Slot>,
    root: ElementId,
    /// Comments before the top-level element.
    pub prolog: Vec<String>,
    /// The main file, when read from one.
    pub path: Option<PathBuf>,
}

/// An element in its document: read access to it, its parent, its children and its class.
#[derive(Debug, Clone, Copy)]
pub struct ElementRef<'a> {
    doc: &'a Document,
    id: ElementId,
}

impl PartialEq for ElementRef<'_> {
    fn eq(&self, other: &Self) -> bool {
        std::ptr::eq(self.doc, other.doc) && self.id == other.id
    }
}

impl<'a> ElementRef<'a> {
    fn slot(self) -> &'a Slot {
        &self.doc.slots[self.id.index()]
    }

    /// The document it belongs to.
    pub fn document(self) -> &'a Document {
        self.doc
    }

    /// The element's id.
    pub fn id(self) -> ElementId {
        self.id
    }

    /// The tag, e.g. `body`.
    pub fn tag(self) -> &'a str {
        &self.slot().tag
    }

    /// The value of an attribute as written.
    pub fn attr(self, name: &str) -> Option<&'a str> {
        self.slot().attrs.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str())
    }

    /// The attributes in document order.
    pub fn attrs(self) -> &'a [(String, String)] {
        &self.slot().attrs
    }

    /// Where it was read from; `None` for elements `nge` made.
    pub fn pos(self) -> Option<&'a SrcPos> {
        self.slot().pos.as_ref()
    }

    /// Where this element is, for messages.
    pub fn at(self) -> String {
        at(&self.slot().pos)
    }

    /// The enclosing element (looking through includes); `None` for the top-level element.
    pub fn parent(self) -> Option<ElementRef<'a>> {
        let mut p = self.slot().parent?;
        while self.doc.slots[p.index()].include.is_some() {
            p = self.doc.slots[p.index()].parent?;
        }
        Some(self.doc.get(p))
    }

    /// The child nodes as stored (an `<include>` is one child element).
    pub fn children(self) -> &'a [Child] {
        &self.slot().children
    }

    /// Child elements, looking through includes.
    pub fn elements(self) -> Vec<ElementRef<'a>> {
        let mut out = Vec::new();
        self.doc.collect_elements(self.id, &mut out);
        out
    }

    /// The first child element with a tag, looking through includes.
    pub fn child(self, tag: &str) -> Option<ElementRef<'a>> {
        self.elements().into_iter().find(|e| e.tag() == tag)
    }

    /// This element and every element below it (breadth-first), looking through includes.
    pub fn descendants(self) -> Vec<ElementRef<'a>> {
        let mut out = vec![self];
        let mut i = 0;
        while i < out.len() {
            let kids = out[i].elements();
            out.extend(kids);
            i += 1;
        }
        out
    }

    /// Whether `self` is `other` or lies below it.
    pub fn is_within(self, other: ElementId) -> bool {
        let mut cur = Some(self);
        while let Some(e) = cur {
            if e.id == other {
                return true;
            }
            cur = e.parent();
        }
        false
    }

    /// The `childclass` in effect for this element's children: its own, else its ancestors'.
    pub fn childclass(self) -> Option<&'a str> {
        self.attr("childclass").or_else(|| self.parent().and_then(ElementRef::childclass))
    }

    /// The default class MuJoCo applies to this element: its `class`, else the nearest
    /// `childclass` above it, else `main`.
    pub fn class(self) -> &'a str {
        self.attr("class").or_else(|| self.parent().and_then(ElementRef::childclass)).unwrap_or("main")
    }

    /// For an `<include>` (not flattened yet): the file it brings in.
    pub fn included_file(self) -> Option<&'a Path> {
        self.slot().include.as_deref()
    }

    /// The element this one was copied from (within one edit), if it is a copy.
    pub fn origin(self) -> Option<ElementId> {
        self.slot().origin
    }
}

/// One XML element as an owned tree: what `nge` builds and what moves between documents.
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

/// A child of an owned [`Element`].
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A child element.
    Element(Element),
    /// Non-whitespace text.
    Text(String),
    /// A comment (without `<!--` and `-->`).
    Comment(String),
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
        set_in(&mut self.attrs, name, value.into());
    }

    /// This element and every element below it, depth-first.
    pub fn descendants(&self) -> Vec<&Element> {
        let mut out = vec![self];
        for c in &self.children {
            if let Node::Element(e) = c {
                out.extend(e.descendants());
            }
        }
        out
    }
}

fn set_in(attrs: &mut Vec<(String, String)>, name: &str, value: String) {
    match attrs.iter_mut().find(|(k, _)| k == name) {
        Some(slot) => slot.1 = value,
        None => attrs.push((name.to_string(), value)),
    }
}

impl Document {
    /// A document of one top-level element with no children.
    pub(super) fn with_root(tag: &str, attrs: Vec<(String, String)>, pos: Option<SrcPos>) -> Document {
        let slot = Slot {
            tag: tag.to_string(),
            attrs,
            pos,
            parent: None,
            children: Vec::new(),
            include: None,
            origin: None,
            live: true,
        };
        Document { slots: vec![slot], root: ElementId(0), prolog: Vec::new(), path: None }
    }

    /// Reads a model file and the files it includes, with the default limits.
    pub fn load(path: &Path) -> Result<Document> {
        Document::load_with(path, &Limits::default())
    }

    /// Reads a model file and the files it includes.
    pub fn load_with(path: &Path, limits: &Limits) -> Result<Document> {
        super::read::load(path, limits)
    }

    /// Parses a model from a string; `name` is used in messages. Includes are refused.
    pub fn parse_str(text: &str, name: &str) -> Result<Document> {
        super::read::parse_str(text, name)
    }

    /// The top-level element (normally `<mujoco>`).
    pub fn root(&self) -> ElementRef<'_> {
        self.get(self.root)
    }

    /// The element with an id of this document.
    pub fn get(&self, id: ElementId) -> ElementRef<'_> {
        ElementRef { doc: self, id }
    }

    /// Whether an id names an element still in the tree.
    pub fn contains(&self, id: ElementId) -> bool {
        self.slots.get(id.index()).is_some_and(|s| s.live)
    }

    /// The top-level sections with a tag (looking through includes), in document order.
    pub fn sections(&self, tag: &str) -> Vec<ElementRef<'_>> {
        self.root().elements().into_iter().filter(|e| e.tag() == tag).collect()
    }

    /// The children of every top-level section with a tag (e.g. all actuators), in order.
    pub fn section_items(&self, tag: &str) -> Vec<ElementRef<'_>> {
        self.sections(tag).into_iter().flat_map(ElementRef::elements).collect()
    }

    /// The first top-level section with a tag, created at the end of the model if missing.
    pub fn section(&mut self, tag: &str) -> ElementId {
        let found = self.sections(tag).first().map(|s| s.id());
        found.unwrap_or_else(|| self.append(self.root, Element::new(tag)))
    }

    fn collect_elements<'a>(&'a self, id: ElementId, out: &mut Vec<ElementRef<'a>>) {
        for c in &self.slots[id.index()].children {
            if let Child::Element(e) = c {
                if self.slots[e.index()].include.is_some() {
                    self.collect_elements(*e, out);
                } else {
                    out.push(self.get(*e));
                }
            }
        }
    }

    fn slot_mut(&mut self, id: ElementId) -> &mut Slot {
        &mut self.slots[id.index()]
    }

    /// Sets an attribute, keeping its place if it exists, appending it otherwise.
    pub fn set_attr(&mut self, id: ElementId, name: &str, value: impl Into<String>) {
        set_in(&mut self.slot_mut(id).attrs, name, value.into());
    }

    /// Removes an attribute; returns its value.
    pub fn remove_attr(&mut self, id: ElementId, name: &str) -> Option<String> {
        let attrs = &mut self.slot_mut(id).attrs;
        let i = attrs.iter().position(|(k, _)| k == name)?;
        Some(attrs.remove(i).1)
    }

    /// Adds a child node at the end of an element's children.
    pub(super) fn push_child(&mut self, parent: ElementId, child: Child) {
        self.slot_mut(parent).children.push(child);
    }

    /// A new slot below `parent` (not yet listed among its children).
    pub(super) fn new_slot(
        &mut self,
        parent: ElementId,
        tag: &str,
        attrs: Vec<(String, String)>,
        pos: Option<SrcPos>,
    ) -> ElementId {
        let id = ElementId(u32::try_from(self.slots.len()).expect("fewer than 2^32 elements"));
        let slot = Slot {
            tag: tag.to_string(),
            attrs,
            pos,
            parent: Some(parent),
            children: Vec::new(),
            include: None,
            origin: None,
            live: true,
        };
        self.slots.push(slot);
        id
    }

    /// Marks an element as an `<include>` of `file` (its children are the file's content).
    pub(super) fn set_included(&mut self, id: ElementId, file: PathBuf) {
        self.slot_mut(id).include = Some(file);
    }

    /// Grafts an owned tree at the end of `parent`'s children; returns its id.
    pub fn append(&mut self, parent: ElementId, tree: Element) -> ElementId {
        let at = self.slots[parent.index()].children.len();
        self.insert(parent, at, tree)
    }

    /// Grafts an owned tree among `parent`'s children at position `at` (of all child nodes).
    pub fn insert(&mut self, parent: ElementId, at: usize, tree: Element) -> ElementId {
        let id = self.graft(parent, tree);
        let children = &mut self.slot_mut(parent).children;
        children.insert(at.min(children.len()), Child::Element(id));
        id
    }

    fn graft(&mut self, parent: ElementId, tree: Element) -> ElementId {
        let id = self.new_slot(parent, &tree.tag, tree.attrs, tree.pos);
        for n in tree.children {
            let child = match n {
                Node::Element(e) => Child::Element(self.graft(id, e)),
                Node::Text(t) => Child::Text(t),
                Node::Comment(c) => Child::Comment(c),
            };
            self.push_child(id, child);
        }
        id
    }

    /// Copies the subtree at `src` to the end of `parent`'s children; every copied element
    /// remembers its original ([`ElementRef::origin`]). Returns the copy's id.
    pub fn copy(&mut self, src: ElementId, parent: ElementId) -> ElementId {
        let id = self.copy_slot(src, parent);
        self.push_child(parent, Child::Element(id));
        id
    }

    fn copy_slot(&mut self, src: ElementId, parent: ElementId) -> ElementId {
        let s = &self.slots[src.index()];
        let (tag, attrs, pos, include) = (s.tag.clone(), s.attrs.clone(), s.pos.clone(), s.include.clone());
        let children = s.children.clone();
        let id = self.new_slot(parent, &tag, attrs, pos);
        self.slot_mut(id).include = include;
        self.slot_mut(id).origin = Some(src);
        for c in children {
            let child = match c {
                Child::Element(e) => Child::Element(self.copy_slot(e, id)),
                other => other,
            };
            self.push_child(id, child);
        }
        id
    }

    /// Forgets which elements were copied from which (the start of a new edit).
    pub fn clear_origins(&mut self) {
        self.slots.iter_mut().for_each(|s| s.origin = None);
    }

    /// Removes an element and everything below it from the tree (its ids stay reserved).
    pub fn remove(&mut self, id: ElementId) {
        if let Some(p) = self.slots[id.index()].parent {
            self.slot_mut(p).children.retain(|c| *c != Child::Element(id));
        }
        let mut stack = vec![id];
        while let Some(e) = stack.pop() {
            let slot = self.slot_mut(e);
            slot.live = false;
            stack.extend(slot.children.iter().filter_map(|c| match c {
                Child::Element(k) => Some(*k),
                _ => None,
            }));
        }
    }

    /// Removes the child elements of `parent` for which `keep` says false.
    pub fn retain(&mut self, parent: ElementId, mut keep: impl FnMut(ElementRef) -> bool) {
        let gone: Vec<ElementId> =
            self.get(parent).elements().into_iter().filter(|e| !keep(*e)).map(|e| e.id).collect();
        for id in gone {
            self.remove(id);
        }
    }

    /// An owned copy of the subtree at `id` (includes inlined).
    pub fn extract(&self, id: ElementId) -> Element {
        let s = &self.slots[id.index()];
        let mut e = Element { tag: s.tag.clone(), attrs: s.attrs.clone(), children: Vec::new(), pos: s.pos.clone() };
        self.extract_children(id, &mut e.children);
        e
    }

    fn extract_children(&self, id: ElementId, out: &mut Vec<Node>) {
        for c in &self.slots[id.index()].children {
            match c {
                Child::Element(k) if self.slots[k.index()].include.is_some() => self.extract_children(*k, out),
                Child::Element(k) => out.push(Node::Element(self.extract(*k))),
                Child::Text(t) => out.push(Node::Text(t.clone())),
                Child::Comment(t) => out.push(Node::Comment(t.clone())),
            }
        }
    }

    /// The folder of the main file (asset and include paths are relative to it).
    pub fn base_dir(&self) -> Option<PathBuf> {
        let p = self.path.as_ref()?;
        Some(p.parent().map(Path::to_path_buf).unwrap_or_default())
    }

    /// The same model with every `<include>` replaced by what it includes (ids are kept).
    pub fn flattened(&self) -> Document {
        let mut doc = self.clone();
        doc.flatten_below(doc.root);
        doc
    }

    fn flatten_below(&mut self, id: ElementId) {
        let children = std::mem::take(&mut self.slot_mut(id).children);
        let mut out = Vec::with_capacity(children.len());
        for c in children {
            let Child::Element(k) = c else {
                out.push(c);
                continue;
            };
            self.flatten_below(k);
            if self.slots[k.index()].include.is_some() {
                let content = std::mem::take(&mut self.slot_mut(k).children);
                self.slot_mut(k).live = false;
                for n in &content {
                    if let Child::Element(e) = n {
                        self.slot_mut(*e).parent = Some(id);
                    }
                }
                out.extend(content);
            } else {
                out.push(Child::Element(k));
            }
        }
        self.slot_mut(id).children = out;
    }

    /// Whether any `<include>` is left in the tree.
    pub fn has_includes(&self) -> bool {
        self.root().descendants().iter().any(|e| e.children().iter().any(|c| self.is_include(c)))
    }

    fn is_include(&self, c: &Child) -> bool {
        matches!(c, Child::Element(k) if self.slots[k.index()].include.is_some())
    }

    /// The XML text: includes written as `<include>` (use [`Document::flattened`] to inline them).
    pub fn to_xml(&self) -> String {
        super::write::to_string(self)
    }

    /// An error at the top-level element.
    pub fn invalid(&self, message: impl Into<String>) -> MjcfError {
        MjcfError::Invalid { pos: self.root().at(), message: message.into() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MODEL: &str = r#"<mujoco>
  <default><default class="leg"><joint damping="2"/></default><default class="arm"/></default>
  <worldbody>
    <!-- the robot -->
    <body name="torso" childclass="leg">
      <joint name="a"/>
      <frame childclass="arm"><body name="hand"><joint name="b"/><geom class="leg" size="0.1"/></body></frame>
      <body name="foot"><joint name="c"/></body>
    </body>
  </worldbody>
</mujoco>
"#;

    fn named<'a>(doc: &'a Document, name: &str) -> ElementRef<'a> {
        doc.root().descendants().into_iter().find(|e| e.attr("name") == Some(name)).unwrap()
    }

    #[test]
    fn elements_know_their_parent_and_their_class() {
        let doc = Document::parse_str(MODEL, "m.xml").unwrap();
        assert_eq!(named(&doc, "a").parent().unwrap().attr("name"), Some("torso"));
        assert_eq!(named(&doc, "hand").parent().unwrap().tag(), "frame");
        assert_eq!(named(&doc, "a").class(), "leg", "the body's childclass");
        assert_eq!(named(&doc, "b").class(), "arm", "the frame's childclass is nearer");
        assert_eq!(named(&doc, "c").class(), "leg");
        let geom = named(&doc, "hand").child("geom").unwrap();
        assert_eq!(geom.class(), "leg", "an element's own class wins");
        assert_eq!(doc.root().class(), "main");
        assert!(named(&doc, "b").is_within(named(&doc, "torso").id()));
        assert!(!named(&doc, "c").is_within(named(&doc, "hand").id()));
    }

    #[test]
    fn ids_survive_edits_and_copies_remember_their_original() {
        let mut doc = Document::parse_str(MODEL, "m.xml").unwrap();
        let (torso, hand, foot) = (named(&doc, "torso").id(), named(&doc, "hand").id(), named(&doc, "foot").id());
        doc.remove(hand);
        assert!(!doc.contains(hand) && doc.contains(foot));
        assert_eq!(doc.get(foot).attr("name"), Some("foot"), "other ids still name their elements");
        let copy = doc.copy(foot, torso);
        assert_eq!(doc.get(copy).origin(), Some(foot));
        let joint = doc.get(copy).child("joint").unwrap();
        assert_eq!(joint.origin(), Some(named(&doc, "c").id()));
        doc.set_attr(copy, "name", "foot2");
        assert_eq!(doc.get(foot).attr("name"), Some("foot"), "the original is untouched");
        let added = doc.append(torso, Element::new("site").with("name", "s"));
        assert_eq!(doc.get(added).parent().unwrap().id(), torso);
        let xml = doc.to_xml();
        assert!(!xml.contains("hand") && xml.contains("foot2") && xml.contains(r#"<site name="s"/>"#), "{xml}");
        assert!(xml.contains("<!-- the robot -->"), "comments stay: {xml}");
        doc.clear_origins();
        assert_eq!(doc.get(copy).origin(), None);
    }

    #[test]
    fn writing_is_byte_stable_and_extract_is_the_same_tree() {
        let doc = Document::parse_str(MODEL, "m.xml").unwrap();
        let text = doc.to_xml();
        assert_eq!(Document::parse_str(&text, "again.xml").unwrap().to_xml(), text);
        let tree = doc.extract(doc.root().id());
        assert_eq!(super::super::write::element_to_string(&tree) + "\n", text);
        let mut other = Document::parse_str("<mujoco><worldbody/></mujoco>", "o.xml").unwrap();
        let wb = other.sections("worldbody")[0].id();
        other.append(wb, doc.extract(named(&doc, "torso").id()));
        assert_eq!(named(&other, "b").class(), "arm", "a grafted tree keeps its structure");
    }
}
