//! Writing the owned tree back to XML text with quick-xml (two-space indentation, attributes in
//! the author's order, comments kept). `<include>`s are written as includes; flatten first to
//! inline them.

use super::doc::{Document, Element, Node};
use quick_xml::Writer;
use quick_xml::events::{BytesEnd, BytesStart, BytesText, Event};

/// The XML text of a document, ending in a newline.
pub fn to_string(doc: &Document) -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    for n in &doc.prolog {
        write_node(&mut w, n);
    }
    write_element(&mut w, &doc.root);
    let mut text = String::from_utf8(w.into_inner()).expect("quick-xml writes the UTF-8 it is given");
    text.push('\n');
    text
}

/// The XML text of one element and its subtree.
pub fn element_to_string(e: &Element) -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    write_element(&mut w, e);
    String::from_utf8(w.into_inner()).expect("quick-xml writes the UTF-8 it is given")
}

// Writing into a Vec<u8> cannot fail, so the io::Results below are ignored.
fn write_node(w: &mut Writer<Vec<u8>>, n: &Node) {
    match n {
        Node::Element(e) => write_element(w, e),
        Node::Text(t) => {
            let _ = w.write_event(Event::Text(BytesText::new(t)));
        }
        Node::Comment(c) => {
            let _ = w.write_event(Event::Comment(BytesText::from_escaped(comment_safe(c))));
        }
        Node::Include(inc) => write_element(w, &inc.element),
    }
}

fn write_element(w: &mut Writer<Vec<u8>>, e: &Element) {
    let mut start = BytesStart::new(e.tag.as_str());
    for (k, v) in &e.attrs {
        start.push_attribute((k.as_str(), v.as_str()));
    }
    if e.children.is_empty() {
        let _ = w.write_event(Event::Empty(start));
        return;
    }
    let _ = w.write_event(Event::Start(start));
    for c in &e.children {
        write_node(w, c);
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
