//! Bookkeeping after an edit of the body tree (which attributes refer to which kind of named
//! element is [`super::schema`]'s): removing what refers to deleted elements (actuators, sensors,
//! tendons, contact pairs and excludes, equality constraints, camera targets), unique names, and
//! keyframe repair (values follow their joints and actuators by element id; a copy's by its
//! original's).

use super::doc::{Document, ElementId, ElementRef};
pub use super::schema::Kind;
use super::schema::reference;
use std::collections::{HashMap, HashSet};

/// Names of removed elements, per kind.
#[derive(Debug, Default, Clone)]
pub struct Removed(HashMap<Kind, HashSet<String>>);

impl Removed {
    /// Records every named element of a subtree about to be removed.
    pub fn add_subtree(&mut self, e: ElementRef) {
        for d in e.descendants() {
            if let (Some(kind), Some(name)) = (Kind::of_tag(d.tag()), d.attr("name")) {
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

    fn count(&self) -> usize {
        self.0.values().map(HashSet::len).sum()
    }

    /// Whether nothing was removed.
    pub fn is_empty(&self) -> bool {
        self.count() == 0
    }
}

fn refers_to_removed(section: &str, e: ElementRef, removed: &Removed) -> bool {
    e.attrs().iter().any(|(k, v)| reference(section, e, k).is_some_and(|kind| removed.has(kind, v)))
}

/// Removes or repairs everything that refers to removed elements, until nothing more goes.
pub fn purge(doc: &mut Document, removed: &mut Removed) {
    loop {
        let before = removed.count();
        purge_tendons(doc, removed);
        for section in ["actuator", "sensor", "contact", "equality"] {
            purge_section(doc, section, removed);
        }
        if removed.count() == before {
            break;
        }
    }
    clear_targets(doc, removed);
}

fn purge_section(doc: &mut Document, section: &str, removed: &mut Removed) {
    let gone: Vec<(ElementId, Option<String>)> = doc
        .section_items(section)
        .into_iter()
        .filter(|e| refers_to_removed(section, *e, removed))
        .map(|e| (e.id(), e.attr("name").map(str::to_string)))
        .collect();
    for (id, name) in gone {
        if let Some(name) = name.filter(|_| section == "actuator") {
            removed.insert(Kind::Actuator, &name);
        }
        doc.remove(id);
    }
}

fn purge_tendons(doc: &mut Document, removed: &mut Removed) {
    let tendons: Vec<ElementId> = doc.section_items("tendon").iter().map(|t| t.id()).collect();
    for t in tendons {
        let parts = doc.get(t).elements();
        let broken: Vec<ElementId> =
            parts.iter().filter(|p| refers_to_removed("tendon", **p, removed)).map(|p| p.id()).collect();
        let (spatial, left) = (doc.get(t).tag() == "spatial", parts.len() - broken.len());
        let name = doc.get(t).attr("name").unwrap_or("").to_string();
        if (spatial && !broken.is_empty()) || left == 0 {
            doc.remove(t);
            if !name.is_empty() {
                removed.insert(Kind::Tendon, &name);
            }
            continue;
        }
        for p in broken {
            doc.remove(p);
        }
    }
}

/// Cameras and lights that track a removed body stop tracking it.
fn clear_targets(doc: &mut Document, removed: &Removed) {
    let tracking: Vec<ElementId> = doc
        .root()
        .descendants()
        .into_iter()
        .filter(|e| matches!(e.tag(), "camera" | "light"))
        .filter(|e| e.attr("target").is_some_and(|t| removed.has(Kind::Body, t)))
        .map(|e| e.id())
        .collect();
    for id in tracking {
        doc.remove_attr(id, "target");
        doc.set_attr(id, "mode", "fixed");
    }
}

/// Every `name` used in a document, to make new ones unique.
#[derive(Debug, Default)]
pub struct Names(HashSet<String>);

impl Names {
    /// Collects the names of a document.
    pub fn of(doc: &Document) -> Names {
        Names(doc.root().descendants().iter().filter_map(|e| e.attr("name")).map(str::to_string).collect())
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

/// One joint's place in qpos/qvel, keyed by the element it was (or was copied from).
#[derive(Debug, Clone)]
pub struct Slot {
    key: ElementId,
    nq: usize,
    nv: usize,
    qpos0: Vec<f64>,
}

/// Joints of the worldbody in MuJoCo's order, and actuators in order, each keyed by its element
/// (a copy by its original's), so that a keyframe's values follow the elements through an edit.
#[derive(Debug, Clone, Default)]
pub struct Layout {
    joints: Vec<Slot>,
    actuators: Vec<ElementId>,
}

fn key(e: ElementRef) -> ElementId {
    e.origin().unwrap_or(e.id())
}

impl Layout {
    /// Reads the layout of a (flattened) document.
    pub fn of(doc: &Document, view: &super::view::View) -> Layout {
        let mut l = Layout::default();
        for wb in doc.sections("worldbody") {
            l.collect_joints(wb, view);
        }
        l.actuators = doc.section_items("actuator").into_iter().map(key).collect();
        l
    }

    fn collect_joints(&mut self, e: ElementRef, view: &super::view::View) {
        for c in e.elements() {
            match c.tag() {
                "joint" | "freejoint" => {
                    let t = if c.tag() == "freejoint" { "free" } else { view.get(c, "type").unwrap_or("hinge") };
                    let (nq, nv, qpos0) = match t {
                        "free" => (7, 6, vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
                        "ball" => (4, 3, vec![1.0, 0.0, 0.0, 0.0]),
                        _ => (1, 1, vec![0.0]),
                    };
                    self.joints.push(Slot { key: key(c), nq, nv, qpos0 });
                }
                "body" | "frame" => self.collect_joints(c, view),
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
    let keys: Vec<ElementId> =
        doc.section_items("keyframe").into_iter().filter(|k| k.tag() == "key").map(|k| k.id()).collect();
    for k in keys {
        match repaired(doc.get(k), old, new) {
            Some(edits) => {
                for (attr, value) in edits {
                    match value {
                        Some(v) => doc.set_attr(k, attr, v),
                        None => drop(doc.remove_attr(k, attr)),
                    }
                }
            }
            None => doc.remove(k),
        }
    }
}

/// The attribute edits that fit a key to the new layout; `None` when it does not fit the old one.
fn repaired(k: ElementRef, old: &Layout, new: &Layout) -> Option<Vec<(&'static str, Option<String>)>> {
    let joints = |l: &Layout| l.joints.iter().map(|s| (s.key, s.nq, s.qpos0.clone())).collect();
    let vels = |l: &Layout| l.joints.iter().map(|s| (s.key, s.nv, vec![0.0; s.nv])).collect();
    let ctrls = |l: &Layout| l.actuators.iter().map(|u| (*u, 1, vec![0.0])).collect();
    let mut edits = Vec::new();
    for (attr, old_len, slots) in [
        ("qpos", old.nq(), &joints as &dyn Fn(&Layout) -> Slots),
        ("qvel", old.nv(), &vels),
        ("ctrl", old.actuators.len(), &ctrls),
    ] {
        if let Some(v) = remap(k, attr, old_len, slots, old, new)? {
            edits.push((attr, Some(v)));
        }
    }
    if old.actuators != new.actuators {
        edits.push(("act", None));
    }
    Some(edits)
}

type Slots = Vec<(ElementId, usize, Vec<f64>)>;

/// The new value of one attribute of a key (`Some(None)`: not given), `None` if it does not fit.
fn remap(
    k: ElementRef,
    attr: &str,
    old_len: usize,
    slots: &dyn Fn(&Layout) -> Slots,
    old: &Layout,
    new: &Layout,
) -> Option<Option<String>> {
    let Some(raw) = k.attr(attr) else { return Some(None) };
    let vals = super::view::parse_nums(raw).ok()?;
    if vals.len() != old_len {
        return None;
    }
    let mut by_key: HashMap<ElementId, Vec<f64>> = HashMap::new();
    let mut at = 0;
    for (key, n, _) in slots(old) {
        by_key.insert(key, vals[at..at + n].to_vec());
        at += n;
    }
    let mut out = Vec::new();
    for (key, _, default) in slots(new) {
        out.extend(by_key.get(&key).cloned().unwrap_or(default));
    }
    Some(Some(super::view::fmt_nums(&out)))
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
