//! Mirror twins: a limb whose sibling is its exact mirror image about the design space's symmetry
//! plane (a hand biped's legs, an Add-Graph mirrored copy), or, in a planar space, its copy beside
//! it along the plane's normal. Owns finding a limb's twin and making the twin the mirror image of
//! the limb again after Pert-Graph changed it, so that a symmetric Pert-Graph keeps a symmetric
//! robot symmetric.

use super::doc::{Document, ElementId, ElementRef};
use super::error::Result;
use super::graph::BodyGraph;
use super::mutate::{mirror_element, reflection};
use super::schema;
use super::space::DesignSpace;
use super::view::{View, fmt_nums, parse_nums};
use nalgebra::{Matrix3, Vector3};

/// How a twin relates to its limb.
#[derive(Debug, Clone, Copy)]
enum Relation {
    /// The reflection of the limb about the plane with this normal through the parent's origin
    /// (parent frame).
    Mirror(Vector3<f64>),
    /// The limb's copy moved by this offset (parent frame, along the normal) at the top body.
    Beside(Vector3<f64>),
}

/// A limb's twin: the elements of the limb's sub-tree paired with the twin's (the limb's body
/// first), and whether that first pair is the top of the twinned sub-trees, where a beside twin's
/// offset applies.
#[derive(Debug)]
pub struct Twin {
    pairs: Vec<(ElementId, ElementId)>,
    relation: Relation,
    top: bool,
}

impl Twin {
    /// The twin's body that matches the limb's body.
    pub fn body(&self) -> ElementId {
        self.pairs[0].1
    }

    /// The normal (parent frame) the twin mirrors the limb about; `None` for a copy beside it.
    pub fn normal(&self) -> Option<Vector3<f64>> {
        match self.relation {
            Relation::Mirror(n) => Some(n),
            Relation::Beside(_) => None,
        }
    }
}

/// The twin of the limb at `body`: found at the nearest ancestor (or the limb itself) below the
/// robot's root that has a sibling which is its exact mirror image (or, planar, its copy beside
/// it), actuator strengths included; the limb's twin is then the matching body in that sibling.
pub fn find(
    doc: &Document,
    view: &View,
    graph: &BodyGraph,
    space: &DesignSpace,
    body: ElementId,
) -> Result<Option<Twin>> {
    let root = graph.nodes[0].element;
    let mut a = doc.get(body);
    while a.id() != root {
        let Some(parent) = a.parent().filter(|p| p.tag() == "body") else { return Ok(None) };
        let rot = graph.pose_in_root(doc, view, parent.id())?.1;
        let n = rot.inverse() * space.normal();
        for s in parent.elements().into_iter().filter(|s| s.tag() == "body" && s.id() != a.id()) {
            let Some(pairs) = pair_trees(a, s) else { continue };
            let Some(relation) = relation(doc, view, &pairs, &n, space.limb.planar)? else { continue };
            let pairs = pairs.into_iter().filter(|&(o, _)| doc.get(o).is_within(body)).collect();
            return Ok(Some(Twin { pairs, relation, top: a.id() == body }));
        }
        a = parent;
    }
    Ok(None)
}

/// Makes the twin the mirror image (or beside copy) of its limb again, as the limb now is, and its
/// actuators as strong as the limb's. `view` may be the document's from before the change: it
/// holds only the compiler settings and default classes, which Pert-Graph does not touch.
pub fn restore(doc: &mut Document, view: &View, twin: &Twin) -> Result<()> {
    let mut edits = Vec::new();
    for (i, &(o, t)) in twin.pairs.iter().enumerate() {
        let mut attrs = expected(doc.get(o), view, &twin.relation)?;
        if let Relation::Beside(offset) = twin.relation
            && twin.top
            && i == 0
        {
            let pos = view.pos(doc.get(o))? + offset;
            set(&mut attrs, "pos", Some(fmt_nums(pos.as_slice())));
        }
        edits.push((t, attrs));
    }
    for (t, attrs) in edits {
        let old: Vec<String> = doc.get(t).attrs().iter().map(|(k, _)| k.clone()).collect();
        let gone = old.iter().filter(|&k| k != "name" && !attrs.iter().any(|(a, _)| a == k));
        gone.for_each(|k| drop(doc.remove_attr(t, k)));
        attrs.into_iter().for_each(|(k, v)| doc.set_attr(t, &k, v));
    }
    copy_strengths(doc, &twin.pairs);
    Ok(())
}

/// The elements of two sub-trees paired in order, when they have the same shape (tags and
/// children); `None` otherwise.
fn pair_trees(a: ElementRef, b: ElementRef) -> Option<Vec<(ElementId, ElementId)>> {
    if a.tag() != b.tag() {
        return None;
    }
    let (ka, kb) = (a.elements(), b.elements());
    if ka.len() != kb.len() {
        return None;
    }
    let mut out = vec![(a.id(), b.id())];
    for (x, y) in ka.into_iter().zip(kb) {
        out.extend(pair_trees(x, y)?);
    }
    Some(out)
}

/// How the paired sub-trees relate, if the second is the first's mirror image or beside copy.
fn relation(
    doc: &Document,
    view: &View,
    pairs: &[(ElementId, ElementId)],
    n: &Vector3<f64>,
    planar: bool,
) -> Result<Option<Relation>> {
    if !same_strengths(doc, pairs) {
        return Ok(None);
    }
    let mirror = Relation::Mirror(*n);
    if matches(doc, view, pairs, &mirror)? {
        return Ok(Some(mirror));
    }
    let offset = view.pos(doc.get(pairs[0].1))? - view.pos(doc.get(pairs[0].0))?;
    let along_normal = offset.norm() > 1e-9 && offset.cross(n).norm() < 1e-6 * offset.norm().max(1.0);
    let beside = Relation::Beside(offset);
    Ok((planar && along_normal && matches(doc, view, pairs, &beside)?).then_some(beside))
}

/// Whether every twin element reads as its limb element would under `relation` (names aside; the
/// first pair's `pos` aside for a beside twin, which differs by the offset).
fn matches(doc: &Document, view: &View, pairs: &[(ElementId, ElementId)], relation: &Relation) -> Result<bool> {
    let beside = matches!(relation, Relation::Beside(_));
    for (i, &(o, t)) in pairs.iter().enumerate() {
        let (oe, te) = (doc.get(o), doc.get(t));
        let want = expected(oe, view, relation)?;
        let keys = want.iter().map(|(k, _)| k.as_str()).chain(te.attrs().iter().map(|(k, _)| k.as_str()));
        for k in keys.filter(|&k| k != "name" && !(beside && i == 0 && k == "pos")) {
            let w = want.iter().find(|(a, _)| a == k).map(|(_, v)| v.as_str()).or_else(|| view.get(oe, k));
            if !same_value(w, view.get(te, k)) {
                return Ok(false);
            }
        }
    }
    Ok(true)
}

/// The attributes (names aside) a twin element has when it is `o` under `relation`.
fn expected(o: ElementRef, view: &View, relation: &Relation) -> Result<Vec<(String, String)>> {
    let mut attrs: Vec<(String, String)> = o.attrs().iter().filter(|(k, _)| k != "name").cloned().collect();
    if let Relation::Mirror(n) = relation {
        let m: Matrix3<f64> = reflection(n);
        for (attr, value) in mirror_element(o, view, &m, n)? {
            set(&mut attrs, attr, value);
        }
    }
    Ok(attrs)
}

fn set(attrs: &mut Vec<(String, String)>, key: &str, value: Option<String>) {
    attrs.retain(|(k, _)| k != key);
    if let Some(v) = value {
        attrs.push((key.to_string(), v));
    }
}

/// Two attribute values as the same: equal text, or equal numbers within 1e-6 (relative).
fn same_value(a: Option<&str>, b: Option<&str>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) if a == b => true,
        (Some(a), Some(b)) => match (parse_nums(a), parse_nums(b)) {
            (Ok(x), Ok(y)) => {
                x.len() == y.len() && x.iter().zip(&y).all(|(p, q)| (p - q).abs() <= 1e-6 * p.abs().max(1.0))
            }
            _ => false,
        },
        _ => false,
    }
}

/// The joint names paired between the limb and its twin.
fn joint_pairs(doc: &Document, pairs: &[(ElementId, ElementId)]) -> Vec<(String, String)> {
    let name = |id: ElementId| doc.get(id).attr("name").map(str::to_string);
    pairs
        .iter()
        .filter(|&&(o, _)| doc.get(o).tag() == "joint")
        .filter_map(|&(o, t)| Some((name(o)?, name(t)?)))
        .collect()
}

/// The strength attributes ([`schema::STRENGTH`]) of the actuators driving a joint, in order.
fn strengths(doc: &Document, joint: &str) -> Vec<(ElementId, Vec<Option<String>>)> {
    doc.section_items("actuator")
        .into_iter()
        .filter(|a| a.attr("joint") == Some(joint))
        .map(|a| (a.id(), schema::STRENGTH.iter().map(|&(s, _)| a.attr(s).map(str::to_string)).collect()))
        .collect()
}

fn same_strengths(doc: &Document, pairs: &[(ElementId, ElementId)]) -> bool {
    joint_pairs(doc, pairs).iter().all(|(o, t)| {
        let (so, st) = (strengths(doc, o), strengths(doc, t));
        so.len() == st.len()
            && so
                .iter()
                .zip(&st)
                .all(|((_, a), (_, b))| a.iter().zip(b).all(|(x, y)| same_value(x.as_deref(), y.as_deref())))
    })
}

fn copy_strengths(doc: &mut Document, pairs: &[(ElementId, ElementId)]) {
    for (o, t) in joint_pairs(doc, pairs) {
        for ((_, values), (twin, _)) in strengths(doc, &o).into_iter().zip(strengths(doc, &t)) {
            for (&(attr, _), v) in schema::STRENGTH.iter().zip(values) {
                if let Some(v) = v {
                    doc.set_attr(twin, attr, v);
                }
            }
        }
    }
}
