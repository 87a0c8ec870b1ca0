//! Bookkeeping after an edit of the body tree (which attributes refer to which kind of named
//! element is [`super::schema`]'s): removing what refers to deleted elements (actuators, sensors, tendons, contact pairs
//! and excludes, equality constraints, camera targets), unique names, and keyframe repair.

use super::doc::{Document, Element, Node};
pub use super::schema::Kind;
use super::schema::reference;
use std::collections::{HashMap, HashSet};

/// Names of removed elements, per kind.
#[derive(Debug, Default, Clone)]
pub struct Removed(HashMap<Kind, HashSet<String>>);

impl Removed {
    /// Records every named element of a removed subtree.
    pub fn add_subtree(&mut self, e: &Element) {
        for d in e.descendants() {
            if let (Some(kind), Some(name)) = (Kind::of_tag(&d.tag), d.attr("name")) {
                self.insert(kind, name);
            }
        }
    }

    /// Records one name.
    pub fn insert(&mut self, kind: Kind, name: &str) {
        self.0.entry(kind).or_default().insert(name.to_string());
    }

    fn has(&self, kind: Kind, name: &str) -> bool {
        self.0.get(&kind).is_some_and(|s| s.contains(name))
    }

    /// Whether nothing was removed.
    pub fn is_empty(&self) -> bool {
        self.0.values().all(HashSet::is_empty)
    }
}

fn refers_to_removed(section: &str, e: &Element, removed: &Removed) -> bool {
    e.attrs.iter().any(|(k, v)| reference(section, e, k).is_some_and(|kind| removed.has(kind, v)))
}

/// Removes or repairs everything that refers to removed elements, until nothing more goes.
pub fn purge(doc: &mut Document, removed: &mut Removed) {
    loop {
        let before = removed.clone().0.values().map(HashSet::len).sum::<usize>();
        purge_tendons(&mut doc.root, removed);
        for section in ["actuator", "sensor", "contact", "equality"] {
            purge_section(&mut doc.root, section, removed);
        }
        let after = removed.0.values().map(HashSet::len).sum::<usize>();
        if after == before {
            break;
        }
    }
    clear_targets(&mut doc.root, removed);
}

fn purge_section(root: &mut Element, section: &str, removed: &mut Removed) {
    for s in root.elements_mut().filter(|e| e.tag == section) {
        s.children.retain(|n| {
            let Node::Element(e) = n else { return true };
            let gone = refers_to_removed(section, e, removed);
            if let Some(name) = e.attr("name").filter(|_| gone && section == "actuator") {
                removed.insert(Kind::Actuator, name);
            }
            !gone
        });
    }
}

fn purge_tendons(root: &mut Element, removed: &mut Removed) {
    let mut dead = Vec::new();
    for s in root.elements_mut().filter(|e| e.tag == "tendon") {
        for t in s.elements_mut() {
            let spatial = t.tag == "spatial";
            let before = t.elements().len();
            t.children.retain(|n| !matches!(n, Node::Element(p) if refers_to_removed("tendon", p, removed)));
            let broken = spatial && t.elements().len() != before;
            if broken || t.elements().is_empty() {
                dead.push(t.attr("name").unwrap_or("").to_string());
                t.tag = "__nge_dead".into();
            }
        }
        s.children.retain(|n| !matches!(n, Node::Element(t) if t.tag == "__nge_dead"));
    }
    for name in dead.into_iter().filter(|n| !n.is_empty()) {
        removed.insert(Kind::Tendon, &name);
    }
}

/// Cameras and lights that track a removed body stop tracking it.
fn clear_targets(e: &mut Element, removed: &Removed) {
    if matches!(e.tag.as_str(), "camera" | "light") && e.attr("target").is_some_and(|t| removed.has(Kind::Body, t)) {
        e.remove_attr("target");
        e.set_attr("mode", "fixed");
    }
    for c in e.elements_mut() {
        clear_targets(c, removed);
    }
}

/// Every `name` used in a document, to make new ones unique.
#[derive(Debug, Default)]
pub struct Names(HashSet<String>);

impl Names {
    /// Collects the names of a document.
    pub fn of(doc: &Document) -> Names {
        Names(doc.root.descendants().iter().filter_map(|e| e.attr("name")).map(str::to_string).collect())
    }

    /// A name not used yet, based on `base`; it is reserved.
    pub fn fresh(&mut self, base: &str) -> String {
        let base = base.trim_end_matches(|c: char| c.is_ascii_digit() || c == '_');
        let base = if base.is_empty() { "part" } else { base };
        let mut i = 1;
        loop {
            let candidate = format!("{base}_{i}");
            if self.0.insert(candidate.clone()) {
                return candidate;
            }
            i += 1;
        }
    }
}

/// The attribute that tags joints and actuators during an edit, for keyframe repair.
pub const UID: &str = "nge-uid";

/// Tags every joint and actuator with a temporary id.
pub fn tag_uids(doc: &mut Document) {
    let mut next = 0usize;
    tag(&mut doc.root, &mut next, false);
}

fn tag(e: &mut Element, next: &mut usize, in_actuator: bool) {
    if in_actuator || matches!(e.tag.as_str(), "joint" | "freejoint") {
        e.set_attr(UID, next.to_string());
        *next += 1;
    }
    let section = e.tag == "actuator";
    let in_tendon = e.tag == "tendon";
    for c in e.elements_mut() {
        if !in_tendon && !matches!(c.tag.as_str(), "default" | "equality") {
            tag(c, next, section);
        }
    }
}

/// Removes the temporary ids.
pub fn strip_uids(e: &mut Element) {
    e.remove_attr(UID);
    for c in e.elements_mut() {
        strip_uids(c);
    }
}

/// One joint's place in qpos/qvel.
#[derive(Debug, Clone)]
pub struct Slot {
    uid: Option<String>,
    nq: usize,
    nv: usize,
    qpos0: Vec<f64>,
}

/// Joints of the worldbody in MuJoCo's order, and actuators in order.
#[derive(Debug, Clone, Default)]
pub struct Layout {
    joints: Vec<Slot>,
    actuators: Vec<Option<String>>,
}

impl Layout {
    /// Reads the layout of a (flattened, tagged) document.
    pub fn of(doc: &Document, view: &super::view::View) -> Layout {
        let mut l = Layout::default();
        if let Some(wb) = doc.root.elements().into_iter().find(|e| e.tag == "worldbody") {
            l.collect_joints(wb, view, None);
        }
        for s in doc.root.elements().into_iter().filter(|e| e.tag == "actuator") {
            l.actuators.extend(s.elements().iter().map(|a| a.attr(UID).map(str::to_string)));
        }
        l
    }

    fn collect_joints(&mut self, e: &Element, view: &super::view::View, cc: Option<&str>) {
        for c in e.elements() {
            let cc2 = c.attr("childclass").or(cc);
            match c.tag.as_str() {
                "joint" | "freejoint" => {
                    let t = if c.tag == "freejoint" { "free" } else { view.get(c, cc, "type").unwrap_or("hinge") };
                    let (nq, nv, qpos0) = match t {
                        "free" => (7, 6, vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
                        "ball" => (4, 3, vec![1.0, 0.0, 0.0, 0.0]),
                        _ => (1, 1, vec![0.0]),
                    };
                    self.joints.push(Slot { uid: c.attr(UID).map(str::to_string), nq, nv, qpos0 });
                }
                "body" | "frame" => self.collect_joints(c, view, cc2),
                _ => {}
            }
        }
    }

    fn nq(&self) -> usize {
        self.joints.iter().map(|s| s.nq).sum()
    }
    fn nv(&self) -> usize {
        self.joints.iter().map(|s| s.nv).sum()
    }
}

/// Rewrites every `<key>` for the new layout: values of kept (or copied) joints and actuators
/// move with them, new ones get their defaults; a key that does not fit the old layout is dropped.
pub fn repair_keys(doc: &mut Document, old: &Layout, new: &Layout) {
    for s in doc.root.elements_mut().filter(|e| e.tag == "keyframe") {
        s.children.retain_mut(|n| match n {
            Node::Element(k) if k.tag == "key" => repair_key(k, old, new),
            _ => true,
        });
    }
}

fn repair_key(k: &mut Element, old: &Layout, new: &Layout) -> bool {
    let ok = remap(
        k,
        "qpos",
        old.nq(),
        |l| l.joints.iter().map(|s| (s.uid.clone(), s.nq, s.qpos0.clone())).collect(),
        old,
        new,
    ) && remap(
        k,
        "qvel",
        old.nv(),
        |l| l.joints.iter().map(|s| (s.uid.clone(), s.nv, vec![0.0; s.nv])).collect(),
        old,
        new,
    ) && remap(
        k,
        "ctrl",
        old.actuators.len(),
        |l| l.actuators.iter().map(|u| (u.clone(), 1, vec![0.0])).collect(),
        old,
        new,
    );
    if old.actuators != new.actuators {
        k.remove_attr("act");
    }
    ok
}

type Slots = Vec<(Option<String>, usize, Vec<f64>)>;

fn remap(
    k: &mut Element,
    attr: &str,
    old_len: usize,
    slots: impl Fn(&Layout) -> Slots,
    old: &Layout,
    new: &Layout,
) -> bool {
    let Some(raw) = k.attr(attr) else { return true };
    let Ok(vals) = super::view::parse_nums(raw) else { return false };
    if vals.len() != old_len {
        return false;
    }
    let mut by_uid: HashMap<String, Vec<f64>> = HashMap::new();
    let mut at = 0;
    for (uid, n, _) in slots(old) {
        if let Some(u) = uid {
            by_uid.insert(u, vals[at..at + n].to_vec());
        }
        at += n;
    }
    let mut out = Vec::new();
    for (uid, _, default) in slots(new) {
        out.extend(uid.and_then(|u| by_uid.get(&u).cloned()).unwrap_or(default));
    }
    k.set_attr(attr, super::view::fmt_nums(&out));
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresh_names_are_unique_and_readable() {
        let doc = Document::parse_str(
            r#"<mujoco><worldbody><body name="leg"/><body name="leg_1"/></worldbody></mujoco>"#,
            "n.xml",
        )
        .unwrap();
        let mut names = Names::of(&doc);
        assert_eq!(names.fresh("leg"), "leg_2");
        assert_eq!(names.fresh("leg_2"), "leg_3");
        assert_eq!(names.fresh("arm7"), "arm_1");
        assert_eq!(names.fresh(""), "part_1");
    }
}
