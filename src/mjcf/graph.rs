//! The body graph of a robot: nodes of kind root / body / joint / tendon, typed undirected edges
//! along the kinematic tree, the node that drives each actuator, and a fixed-length, normalized
//! attribute vector A(u) per node kind. Built from a document (includes looked through) through
//! the [`View`], so defaults and compiler settings apply but nothing is rewritten; each node names
//! its element by [`ElementId`], so edits of the same document address it directly.

use super::doc::{Document, ElementId, ElementRef};
use super::error::{MjcfError, Result};
use super::geom::{GeomInfo, Shape};
use super::schema::{Kind, TRANSMISSION, reference};
use super::view::{ACTUATOR_TAGS, View};
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;
use std::collections::HashMap;

/// Length of A(u) for body nodes.
pub const BODY_ATTRS: usize = 19;
/// Length of A(u) for the root node.
pub const ROOT_ATTRS: usize = BODY_ATTRS + 2;
/// Length of A(u) for joint nodes.
pub const JOINT_ATTRS: usize = 15;
/// Length of A(u) for tendon nodes.
pub const TENDON_ATTRS: usize = 4;

/// The kind of a graph node; each kind has its own encoders in the policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeKind {
    /// The body carrying the free or planar root joints.
    Root,
    /// Any other body of the robot.
    Body,
    /// A non-root joint, with its actuator if it has one.
    Joint,
    /// A tendon that an actuator drives.
    Tendon,
}

/// How the root moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RootKind {
    /// A free joint.
    Free,
    /// Slide-slide-hinge (a 2D robot).
    Planar,
    /// Other joints on the root body.
    Other,
    /// No joint: the robot is bolted to the world.
    Fixed,
}

/// A typed edge; the type names the two kinds it joins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EdgeKind {
    /// A body (or the root) and a joint inside its child.
    BodyJoint,
    /// A joint and the body it moves.
    JointBody,
    /// A parent body and a child welded to it (no joint).
    BodyBody,
    /// A tendon and a joint it couples.
    TendonJoint,
    /// A spatial tendon and a body one of its sites is on.
    TendonBody,
}

/// One node.
#[derive(Debug, Clone, Serialize)]
pub struct GraphNode {
    /// Index in [`BodyGraph::nodes`].
    pub id: usize,
    /// Kind.
    pub kind: NodeKind,
    /// The element's name, or a generated one (`body3`, `joint5`).
    pub name: String,
    /// The parent node along the kinematic tree.
    pub parent: Option<usize>,
    /// The element in the document the graph was built from.
    #[serde(skip)]
    pub element: ElementId,
    /// MuJoCo's id of the body (body, root) or joint (joint) or tendon (tendon).
    pub mj_id: usize,
    /// A(u), normalized to about [-1, 1].
    pub attributes: Vec<f32>,
}

/// An actuator and the node whose output drives it.
#[derive(Debug, Clone, Serialize)]
pub struct ActuatorOutput {
    /// MuJoCo's actuator id (document order).
    pub index: usize,
    /// Name, if any.
    pub name: Option<String>,
    /// Tag (`motor`, `position`, ...).
    pub tag: String,
    /// The driving node.
    pub node: usize,
}

/// An actuator on a body that is not part of the robot (a second top-level body parked beside
/// it): kept in the model, never driven by the policy; its control stays 0.
#[derive(Debug, Clone, Serialize)]
pub struct HeldActuator {
    /// MuJoCo's actuator id (document order).
    pub index: usize,
    /// Name, if any.
    pub name: Option<String>,
    /// What it acts on, as written (`joint="..."`).
    pub target: String,
}

/// A joint of the root body (not a node of its own).
#[derive(Debug, Clone, Serialize)]
pub struct RootJoint {
    /// MuJoCo's joint id.
    pub mj_id: usize,
    /// Name, if any.
    pub name: Option<String>,
    /// Joint type.
    pub kind: String,
    /// Axis in the root frame.
    pub axis: [f64; 3],
}

/// The graph of one robot.
#[derive(Debug, Clone, Serialize)]
pub struct BodyGraph {
    /// Nodes; the root is node 0.
    pub nodes: Vec<GraphNode>,
    /// Undirected edges (a, b, kind).
    pub edges: Vec<(usize, usize, EdgeKind)>,
    /// One entry per actuator that drives the robot, in MuJoCo's actuator order.
    pub actuators: Vec<ActuatorOutput>,
    /// Actuators on other top-level bodies: not the policy's, their control held at 0.
    pub held: Vec<HeldActuator>,
    /// How the root moves.
    pub root_kind: RootKind,
    /// The root body's joints.
    pub root_joints: Vec<RootJoint>,
}

/// A frame (position, orientation) relative to a parent body.
#[derive(Debug, Clone, Copy)]
struct Pose {
    pos: Vector3<f64>,
    rot: UnitQuaternion<f64>,
}

impl Pose {
    fn identity() -> Pose {
        Pose { pos: Vector3::zeros(), rot: UnitQuaternion::identity() }
    }
    fn then(&self, inner: &Pose) -> Pose {
        Pose { pos: self.pos + self.rot * inner.pos, rot: self.rot * inner.rot }
    }
}

/// Something found inside a body, with its frame relative to that body.
struct Item<'a> {
    elem: ElementRef<'a>,
    pose: Pose,
}

/// The direct contents of a body (looking through `<frame>`s).
#[derive(Default)]
struct Contents<'a> {
    bodies: Vec<Item<'a>>,
    joints: Vec<Item<'a>>,
    geoms: Vec<Item<'a>>,
    sites: Vec<Item<'a>>,
}

impl<'a> Contents<'a> {
    fn collect(view: &View, e: ElementRef<'a>, pose: Pose) -> Result<Contents<'a>> {
        let mut c = Contents::default();
        c.add(view, e, pose)?;
        Ok(c)
    }

    fn add(&mut self, view: &View, e: ElementRef<'a>, pose: Pose) -> Result<()> {
        for child in e.elements() {
            let item = |pose| Item { elem: child, pose };
            match child.tag() {
                "body" => self.bodies.push(item(pose.then(&local_pose(view, child)?))),
                "joint" | "freejoint" => self.joints.push(item(pose)),
                "geom" => self.geoms.push(item(pose)),
                "site" => self.sites.push(item(pose)),
                "frame" => self.add(view, child, pose.then(&local_pose(view, child)?))?,
                "replicate" | "attach" | "composite" | "flexcomp" => {
                    return Err(MjcfError::Unsupported {
                        pos: child.at(),
                        feature: format!("<{}> inside a body", child.tag()),
                        hint: "compile the model and save it with MuJoCo (mj_saveLastXML) to expand it".into(),
                    });
                }
                _ => {}
            }
        }
        Ok(())
    }
}

/// An element's pose in its parent's frame.
fn local_pose(view: &View, e: ElementRef) -> Result<Pose> {
    Ok(Pose { pos: view.pos(e)?, rot: view.orientation(e)? })
}

/// A joint node's element, its body's pose and its anchor in the root's frame.
type JointElem<'a> = (usize, ElementRef<'a>, Pose, Vector3<f64>);

/// Builds graphs; holds the running MuJoCo id counters.
struct Builder<'a> {
    view: &'a View,
    graph: BodyGraph,
    next_body: usize,
    next_joint: usize,
    joint_by_name: HashMap<String, usize>,
    body_by_name: HashMap<String, usize>,
    site_body: HashMap<String, usize>,
    /// `joint:NAME`, `body:NAME`, `site:NAME` of the top-level bodies that are not the robot.
    elsewhere: std::collections::HashSet<(Kind, String)>,
    /// Joint info needed for A(u): node -> (joint element, body pose, anchor in the root's
    /// frame).
    joint_elems: Vec<JointElem<'a>>,
    /// Each body node's pose in the root's frame.
    frames: HashMap<usize, Pose>,
}

impl BodyGraph {
    /// The actuator element driving node `node`, from the document's actuators (`acts`, as
    /// `Document::section_items("actuator")` lists them), if any.
    pub fn actuator_of<'d>(&self, acts: &[ElementRef<'d>], node: usize) -> Option<ElementRef<'d>> {
        self.actuators.iter().find(|a| a.node == node).map(|a| acts[a.index])
    }

    /// Builds the graph of a flattened document.
    pub fn build<'a>(doc: &'a Document, view: &'a View) -> Result<BodyGraph> {
        // A scene may have several <worldbody> sections (its own floor, the robot's include):
        // MuJoCo numbers their bodies in document order, as one.
        let sections = doc.sections("worldbody");
        let worldbody = sections.first().copied().ok_or_else(|| doc.invalid("the model has no <worldbody>"))?;
        let mut b = Builder::new(view);
        let mut top = Contents::default();
        for wb in sections {
            top.bodies.extend(Contents::collect(view, wb, Pose::identity())?.bodies);
        }
        let root_at = pick_root(&top.bodies.iter().map(|i| i.elem).collect::<Vec<_>>());
        for (i, item) in top.bodies.iter().enumerate() {
            if Some(i) == root_at {
                b.root(item)?;
            } else {
                b.skip_static(view, item)?;
            }
        }
        if b.graph.nodes.is_empty() {
            return Err(MjcfError::Invalid {
                pos: worldbody.at(),
                message: "the worldbody has no body: no robot to work on".into(),
            });
        }
        b.actuators(doc)?;
        b.finish_joint_attrs(doc)?;
        Ok(b.graph)
    }

    /// The ids of the nodes of one kind.
    pub fn of_kind(&self, kind: NodeKind) -> Vec<usize> {
        self.nodes.iter().filter(|n| n.kind == kind).map(|n| n.id).collect()
    }

    /// The neighbours of a node.
    pub fn neighbours(&self, id: usize) -> Vec<usize> {
        let other = |&(a, b, _): &(usize, usize, EdgeKind)| {
            if a == id {
                Some(b)
            } else if b == id {
                Some(a)
            } else {
                None
            }
        };
        self.edges.iter().filter_map(other).collect()
    }

    /// The pose of an element relative to the root body's frame (through the bodies and frames
    /// between them); identity for elements outside the robot.
    pub fn pose_in_root(
        &self,
        doc: &Document,
        view: &View,
        id: ElementId,
    ) -> Result<(Vector3<f64>, UnitQuaternion<f64>)> {
        let root = self.nodes[0].element;
        let mut chain = Vec::new();
        let mut cur = Some(doc.get(id));
        while let Some(e) = cur.filter(|e| e.id() != root) {
            chain.push(e);
            cur = e.parent();
        }
        let mut pose = Pose::identity();
        if cur.is_none() {
            return Ok((pose.pos, pose.rot));
        }
        for e in chain.into_iter().rev().filter(|e| matches!(e.tag(), "body" | "frame")) {
            pose = pose.then(&local_pose(view, e)?);
        }
        Ok((pose.pos, pose.rot))
    }

    /// Positions of all body nodes in the root frame.
    pub fn body_positions_in_root(&self, doc: &Document, view: &View) -> Result<Vec<Vector3<f64>>> {
        let bodies = self.nodes.iter().filter(|n| matches!(n.kind, NodeKind::Root | NodeKind::Body));
        bodies.map(|n| self.pose_in_root(doc, view, n.element).map(|p| p.0)).collect()
    }

    /// Number of body nodes, the root included.
    pub fn body_count(&self) -> usize {
        self.nodes.iter().filter(|n| matches!(n.kind, NodeKind::Root | NodeKind::Body)).count()
    }

    /// The body plan: the kinematic tree of bodies and joints with sizes, poses and names left
    /// out and each node's subtrees in one canonical order, so two robots have the same plan
    /// exactly when one is the other with other numbers (a torso `R` with a hinge `J` to a body
    /// `B`: `R(J(B()))`; a body's other joints are leaves beside the one it hangs from).
    pub fn plan(&self) -> String {
        let mut children = vec![Vec::new(); self.nodes.len()];
        for n in self.nodes.iter().filter(|n| matches!(n.kind, NodeKind::Body | NodeKind::Joint)) {
            if let Some(p) = n.parent {
                children[p].push(n.id);
            }
        }
        fn walk(g: &BodyGraph, children: &[Vec<usize>], id: usize) -> String {
            let tag = match g.nodes[id].kind {
                NodeKind::Root => 'R',
                NodeKind::Body => 'B',
                NodeKind::Joint => 'J',
                NodeKind::Tendon => 'T',
            };
            let mut subtrees: Vec<String> = children[id].iter().map(|&c| walk(g, children, c)).collect();
            subtrees.sort();
            format!("{tag}({})", subtrees.concat())
        }
        if self.nodes.is_empty() { String::new() } else { walk(self, &children, 0) }
    }
}

/// The first top-level body with a free joint, else with any joint, else the first.
fn pick_root(top: &[ElementRef]) -> Option<usize> {
    let has = |b: &ElementRef, free: bool| {
        b.elements()
            .iter()
            .any(|c| c.tag() == "freejoint" || (c.tag() == "joint" && (!free || c.attr("type") == Some("free"))))
    };
    let first = |free| top.iter().position(|b| has(b, free));
    first(true).or_else(|| first(false)).or(if top.is_empty() { None } else { Some(0) })
}

/// The top-level bodies of every `<worldbody>`, looking through `<frame>`s, in MuJoCo's order.
fn top_bodies(doc: &Document) -> Vec<ElementRef<'_>> {
    fn walk<'a>(e: ElementRef<'a>, out: &mut Vec<ElementRef<'a>>) {
        for c in e.elements() {
            match c.tag() {
                "body" => out.push(c),
                "frame" => walk(c, out),
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    for wb in doc.sections("worldbody") {
        walk(wb, &mut out);
    }
    out
}

/// The robot's root body, as [`BodyGraph::build`] picks it, without building the graph.
pub fn root_body(doc: &Document) -> Option<ElementId> {
    let top = top_bodies(doc);
    pick_root(&top).map(|i| top[i].id())
}

impl<'a> Builder<'a> {
    fn new(view: &'a View) -> Builder<'a> {
        let graph = BodyGraph {
            nodes: Vec::new(),
            edges: Vec::new(),
            actuators: Vec::new(),
            held: Vec::new(),
            root_kind: RootKind::Fixed,
            root_joints: Vec::new(),
        };
        Builder {
            view,
            graph,
            next_body: 1,
            next_joint: 0,
            joint_by_name: HashMap::new(),
            body_by_name: HashMap::new(),
            site_body: HashMap::new(),
            elsewhere: Default::default(),
            joint_elems: Vec::new(),
            frames: HashMap::new(),
        }
    }

    fn add_node(
        &mut self,
        kind: NodeKind,
        name: Option<&str>,
        parent: Option<usize>,
        element: ElementId,
        mj_id: usize,
    ) -> usize {
        let id = self.graph.nodes.len();
        let fallback = match kind {
            NodeKind::Root | NodeKind::Body => format!("body{mj_id}"),
            NodeKind::Joint => format!("joint{mj_id}"),
            NodeKind::Tendon => format!("tendon{mj_id}"),
        };
        let name = name.map(str::to_string).unwrap_or(fallback);
        self.graph.nodes.push(GraphNode { id, kind, name, parent, element, mj_id, attributes: Vec::new() });
        id
    }

    /// Counts the bodies and joints of a top-level body that is not the robot.
    fn skip_static(&mut self, view: &View, item: &Item<'a>) -> Result<()> {
        let c = Contents::collect(view, item.elem, Pose::identity())?;
        self.next_body += 1;
        self.next_joint += c.joints.len();
        let named = |items: &[Item]| {
            let kinds = items.iter().filter_map(|i| Some((Kind::of_tag(i.elem.tag())?, i.elem.attr("name")?)));
            kinds.map(|(k, n)| (k, n.to_string())).collect::<Vec<_>>()
        };
        self.elsewhere.extend(item.elem.attr("name").map(|n| (Kind::Body, n.to_string())));
        self.elsewhere.extend(named(&c.joints));
        self.elsewhere.extend(named(&c.sites));
        for b in &c.bodies {
            self.skip_static(view, b)?;
        }
        Ok(())
    }

    fn root(&mut self, item: &Item<'a>) -> Result<()> {
        let c = Contents::collect(self.view, item.elem, Pose::identity())?;
        let mj = self.next_body;
        self.next_body += 1;
        let id = self.add_node(NodeKind::Root, item.elem.attr("name"), None, item.elem.id(), mj);
        self.register_body(id, item.elem, &c);
        for j in &c.joints {
            self.root_joint(id, j)?;
        }
        self.graph.root_kind = root_kind(&self.graph.root_joints);
        self.frames.insert(id, Pose::identity());
        let mut attrs = body_attrs(self.view, &c, &item.pose, &Vector3::zeros())?;
        let rk = self.graph.root_kind;
        attrs.extend([(rk == RootKind::Free) as u8 as f32, (rk == RootKind::Planar) as u8 as f32]);
        self.graph.nodes[id].attributes = attrs;
        for child in &c.bodies {
            self.body(id, child)?;
        }
        Ok(())
    }

    fn register_body(&mut self, id: usize, e: ElementRef, c: &Contents) {
        if let Some(n) = e.attr("name") {
            self.body_by_name.insert(n.to_string(), id);
        }
        for s in c.sites.iter().filter_map(|s| s.elem.attr("name")) {
            self.site_body.insert(s.to_string(), id);
        }
    }

    fn root_joint(&mut self, root: usize, j: &Item<'a>) -> Result<()> {
        let mj_id = self.next_joint;
        self.next_joint += 1;
        let kind = joint_type(self.view, j)?;
        let axis = self.view.vec(j.elem, "axis", [0.0, 0.0, 1.0])?;
        let axis = (j.pose.rot * Vector3::from(axis)).into();
        let name = j.elem.attr("name").map(str::to_string);
        if let Some(n) = &name {
            self.joint_by_name.insert(n.clone(), root);
        }
        self.graph.root_joints.push(RootJoint { mj_id, name, kind, axis });
        Ok(())
    }

    fn body(&mut self, parent: usize, item: &Item<'a>) -> Result<()> {
        let c = Contents::collect(self.view, item.elem, Pose::identity())?;
        let mj = self.next_body;
        self.next_body += 1;
        let frame = self.frames.get(&parent).copied().unwrap_or_else(Pose::identity).then(&item.pose);
        let joint_ids: Vec<usize> = c.joints.iter().map(|j| self.joint(parent, j, item.pose, &frame)).collect();
        let graph_parent = joint_ids.last().copied().unwrap_or(parent);
        let id = self.add_node(NodeKind::Body, item.elem.attr("name"), Some(graph_parent), item.elem.id(), mj);
        self.register_body(id, item.elem, &c);
        if joint_ids.is_empty() {
            self.graph.edges.push((parent, id, EdgeKind::BodyBody));
        }
        for j in joint_ids {
            self.graph.edges.push((j, id, EdgeKind::JointBody));
        }
        self.frames.insert(id, frame);
        self.graph.nodes[id].attributes = body_attrs(self.view, &c, &item.pose, &frame.pos)?;
        for child in &c.bodies {
            self.body(id, child)?;
        }
        Ok(())
    }

    fn joint(&mut self, parent: usize, j: &Item<'a>, body_pose: Pose, frame: &Pose) -> usize {
        let mj = self.next_joint;
        self.next_joint += 1;
        let id = self.add_node(NodeKind::Joint, j.elem.attr("name"), Some(parent), j.elem.id(), mj);
        if let Some(n) = j.elem.attr("name") {
            self.joint_by_name.insert(n.to_string(), id);
        }
        self.graph.edges.push((parent, id, EdgeKind::BodyJoint));
        self.joint_elems.push((id, j.elem, body_pose.then(&j.pose), frame.then(&j.pose).pos));
        id
    }

    fn actuators(&mut self, doc: &'a Document) -> Result<()> {
        let acts = doc.section_items("actuator");
        let tendons = tendon_elements(doc);
        for (index, a) in acts.into_iter().enumerate() {
            let name = a.attr("name").map(str::to_string);
            match self.actuator_node(a, &tendons) {
                Ok(node) => self.graph.actuators.push(ActuatorOutput { index, name, tag: a.tag().to_string(), node }),
                Err(e) => match self.elsewhere_target(a) {
                    Some(target) => self.graph.held.push(HeldActuator { index, name, target }),
                    None => return Err(e),
                },
            }
        }
        Ok(())
    }

    /// `attr="value"` when the actuator acts on a joint, body or site of another top-level body.
    fn elsewhere_target(&self, a: ElementRef) -> Option<String> {
        TRANSMISSION.iter().find_map(|&attr| {
            let v = a.attr(attr)?;
            let kind = reference("actuator", a, attr)?;
            self.elsewhere.contains(&(kind, v.to_string())).then(|| format!("{attr}=\"{v}\""))
        })
    }

    fn actuator_node(&mut self, a: ElementRef, tendons: &[(usize, ElementRef<'a>)]) -> Result<usize> {
        let (attr, value) = TRANSMISSION.iter().copied().find_map(|t| a.attr(t).map(|v| (t, v))).ok_or_else(|| {
            MjcfError::Invalid { pos: a.at(), message: format!("<{}> has no transmission target", a.tag()) }
        })?;
        let found = match attr {
            "joint" | "jointinparent" => self.joint_by_name.get(value).copied(),
            "site" | "cranksite" => self.site_body.get(value).copied(),
            "body" => self.body_by_name.get(value).copied(),
            _ => self.tendon_node(value, tendons)?,
        };
        found.ok_or_else(|| MjcfError::Invalid {
            pos: a.at(),
            message: format!("<{} {attr}=\"{value}\">: no such {attr} on the robot", a.tag()),
        })
    }

    fn tendon_node(&mut self, name: &str, tendons: &[(usize, ElementRef<'a>)]) -> Result<Option<usize>> {
        if let Some(n) = self.graph.nodes.iter().find(|n| n.kind == NodeKind::Tendon && n.name == name) {
            return Ok(Some(n.id));
        }
        let Some(&(mj, t)) = tendons.iter().find(|(_, t)| t.attr("name") == Some(name)) else { return Ok(None) };
        let id = self.add_node(NodeKind::Tendon, Some(name), None, t.id(), mj);
        let mut count = 0;
        for part in t.elements() {
            let link = match (part.tag(), part.attr("joint"), part.attr("site")) {
                ("joint", Some(j), _) => self.joint_by_name.get(j).map(|&n| (n, EdgeKind::TendonJoint)),
                ("site", _, Some(s)) => self.site_body.get(s).map(|&n| (n, EdgeKind::TendonBody)),
                _ => None,
            };
            if let Some((n, kind)) = link.filter(|(n, _)| !self.graph.edges.contains(&(id, *n, EdgeKind::TendonBody))) {
                self.graph.edges.push((id, n, kind));
                count += 1;
            }
        }
        self.graph.nodes[id].attributes = tendon_attrs(self.view, t, count)?;
        Ok(Some(id))
    }

    fn finish_joint_attrs(&mut self, doc: &Document) -> Result<()> {
        let acts = doc.section_items("actuator");
        for (id, e, pose, at) in std::mem::take(&mut self.joint_elems) {
            let act = self.graph.actuator_of(&acts, id);
            self.graph.nodes[id].attributes = joint_attrs(self.view, e, &pose, &at, act)?;
        }
        Ok(())
    }
}

fn tendon_elements(doc: &Document) -> Vec<(usize, ElementRef<'_>)> {
    doc.section_items("tendon").into_iter().filter(|t| matches!(t.tag(), "fixed" | "spatial")).enumerate().collect()
}

fn joint_type(view: &View, j: &Item) -> Result<String> {
    if j.elem.tag() == "freejoint" {
        return Ok("free".into());
    }
    let t = view.get(j.elem, "type").unwrap_or("hinge");
    match t {
        "hinge" | "slide" | "ball" | "free" => Ok(t.to_string()),
        _ => Err(super::view::bad(j.elem, "type", t, "expected hinge, slide, ball or free")),
    }
}

fn root_kind(joints: &[RootJoint]) -> RootKind {
    let kinds: Vec<&str> = joints.iter().map(|j| j.kind.as_str()).collect();
    match kinds.as_slice() {
        [] => RootKind::Fixed,
        ks if ks.contains(&"free") => RootKind::Free,
        ks if ks.iter().filter(|k| **k == "slide").count() == 2 && ks.contains(&"hinge") && ks.len() == 3 => {
            RootKind::Planar
        }
        _ => RootKind::Other,
    }
}

/// Maps a positive size to about [-1, 1] (0.5 mm .. 5 m).
pub fn norm_size(x: f64) -> f32 {
    ((x.max(1e-4) / 0.05).log10() / 2.0).clamp(-1.5, 1.5) as f32
}

/// Maps a non-negative magnitude (gear, damping, ...) to about [-1, 1] on a log scale.
pub fn norm_log(x: f64) -> f32 {
    if x <= 0.0 { -1.0 } else { ((x.log10() + 1.0) / 3.0).clamp(-1.0, 1.5) as f32 }
}

/// Where a node sits in the root's frame, `tanh(p / 0.1)` per axis: mirrored limbs (a planar
/// walker's two legs, a fish's left and right fins), whose other attributes are the same, differ
/// here, so a policy that generates weights from attributes can tell them apart.
fn place(v: &mut [f32], at: &Vector3<f64>) {
    for i in 0..3 {
        v[i] = (at[i] / 0.1).tanh() as f32;
    }
}

fn body_attrs(view: &View, c: &Contents, pose: &Pose, at: &Vector3<f64>) -> Result<Vec<f32>> {
    let geoms: Vec<GeomInfo> = c.geoms.iter().map(|g| GeomInfo::read(view, g.elem)).collect::<Result<_>>()?;
    let main = geoms.iter().find(|g| g.shape != Shape::Other).or(geoms.first());
    let mut v = vec![0.0f32; BODY_ATTRS];
    if let Some(g) = main {
        v[g.shape.index()] = 1.0;
        // The limb's direction in the root's frame: a limb turned by its body's frame differs.
        let axis = pose.rot * g.main_axis();
        for i in 0..3 {
            v[6 + i] = norm_size(g.extents[i]);
            v[12 + i] = axis[i] as f32;
        }
    }
    for i in 0..3 {
        v[9 + i] = (pose.pos[i] / 0.5).tanh() as f32;
    }
    let mass: f64 = geoms.iter().map(|g| g.mass).sum();
    v[15] = ((mass.max(1e-6)).log10() / 3.0).clamp(-2.0, 2.0) as f32;
    place(&mut v[16..19], at);
    Ok(v)
}

fn joint_attrs(
    view: &View,
    e: ElementRef,
    pose: &Pose,
    at: &Vector3<f64>,
    act: Option<ElementRef>,
) -> Result<Vec<f32>> {
    let mut v = vec![0.0f32; JOINT_ATTRS];
    let t = view.get(e, "type").unwrap_or("hinge");
    v[match t {
        "slide" => 1,
        "ball" => 2,
        _ => 0,
    }] = 1.0;
    let axis = pose.rot * Vector3::from(view.vec(e, "axis", [0.0, 0.0, 1.0])?);
    let axis = axis.try_normalize(1e-12).unwrap_or(Vector3::z());
    for i in 0..3 {
        v[3 + i] = axis[i] as f32;
    }
    let limited = view.get(e, "limited").unwrap_or("auto") != "false";
    if let (true, Some(r)) = (limited, view.nums(e, "range")?) {
        let scale = if t == "slide" { 1.0 } else { std::f64::consts::PI };
        let conv = |x: f64| if t == "slide" { x } else { view.compiler.angle(x) };
        v[6] = (conv(*r.first().unwrap_or(&0.0)) / scale).clamp(-2.0, 2.0) as f32;
        v[7] = (conv(*r.get(1).unwrap_or(&0.0)) / scale).clamp(-2.0, 2.0) as f32;
    }
    if let Some(a) = act {
        let gear = view.first(a, "gear")?.unwrap_or(1.0);
        v[8] = norm_log(gear.abs());
        v[11] = 1.0;
    }
    let first = |attr| -> Result<f64> { Ok(view.first(e, attr)?.unwrap_or(0.0)) };
    v[9] = norm_log(first("damping")?);
    v[10] = norm_log(first("stiffness")?);
    place(&mut v[12..15], at);
    Ok(v)
}

fn tendon_attrs(view: &View, t: ElementRef, joints: usize) -> Result<Vec<f32>> {
    let first = |attr| -> Result<f64> { Ok(view.first(t, attr)?.unwrap_or(0.0)) };
    Ok(vec![
        norm_log(first("stiffness")?),
        norm_log(first("damping")?),
        (t.tag() == "spatial") as u8 as f32,
        joints as f32 / 10.0,
    ])
}

/// Whether a tag names an actuator.
pub fn is_actuator(tag: &str) -> bool {
    ACTUATOR_TAGS.contains(&tag) || tag == "plugin"
}
