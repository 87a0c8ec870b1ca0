//! Writing the owned tree back to XML text with quick-xml (two-space indentation, attributes in
//! the author's order, comments kept). `<include>`s are written as includes; flatten first to
//! inline them.

use super::doc::{Child, Document, Element, ElementRef, Node};
use quick_xml::Writer;
use quick_xml::events::{BytesEnd, BytesStart, BytesText, Event};

/// The XML text of a document, ending in a newline.
pub fn to_string(doc: &Document) -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    for c in &doc.prolog {
        comment(&mut w, c);
    }
    write_ref(&mut w, doc.root());
    let mut text = String::from_utf8(w.into_inner()).expect("quick-xml writes the UTF-8 it is given");
    text.push('\n');
    text
}

/// The XML text of one owned element and its subtree.
pub fn element_to_string(e: &Element) -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    write_element(&mut w, e);
    String::from_utf8(w.into_inner()).expect("quick-xml writes the UTF-8 it is given")
}

// Writing into a Vec<u8> cannot fail, so the io::Results below are ignored.
fn text(w: &mut Writer<Vec<u8>>, t: &str) {
    let _ = w.write_event(Event::Text(BytesText::new(t)));
}

fn comment(w: &mut Writer<Vec<u8>>, c: &str) {
    let _ = w.write_event(Event::Comment(BytesText::from_escaped(comment_safe(c))));
}

fn start<'a>(tag: &'a str, attrs: &'a [(String, String)]) -> BytesStart<'a> {
    let mut start = BytesStart::new(tag);
    for (k, v) in attrs {
        start.push_attribute((k.as_str(), v.as_str()));
    }
    start
}

/// An element of the arena; an `<include>` is written as the include, not its content.
fn write_ref(w: &mut Writer<Vec<u8>>, e: ElementRef) {
    let s = start(e.tag(), e.attrs());
    if e.children().is_empty() || e.included_file().is_some() {
        let _ = w.write_event(Event::Empty(s));
        return;
    }
    let _ = w.write_event(Event::Start(s));
    for c in e.children() {
        match c {
            Child::Element(k) => write_ref(w, e.document().get(*k)),
            Child::Text(t) => text(w, t),
            Child::Comment(c) => comment(w, c),
        }
    }
    let _ = w.write_event(Event::End(BytesEnd::new(e.tag())));
}

fn write_element(w: &mut Writer<Vec<u8>>, e: &Element) {
    let s = start(&e.tag, &e.attrs);
    if e.children.is_empty() {
        let _ = w.write_event(Event::Empty(s));
        return;
    }
    let _ = w.write_event(Event::Start(s));
    for c in &e.children {
        match c {
            Node::Element(k) => write_element(w, k),
            Node::Text(t) => text(w, t),
            Node::Comment(c) => comment(w, c),
        }
    }
    let _ = w.write_event(Event::End(BytesEnd::new(e.tag.as_str())));
}
/// A comment may not contain `--`; such runs are spaced apart so the output stays well-formed.
fn comment_safe(c: &str) -> String {
    let mut s = c.to_string();
    while s.contains("--") {
        s = s.replace("--", "- -");
    }
    if s.ends_with('-') {
        s.push(' ');
    }
    s
}
