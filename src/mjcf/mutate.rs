//! The four mutation operators of NGE as edits of the XML tree: Add-Node (grow a limb from the
//! design space's primitive), Add-Graph (copy a sub-tree, optionally mirrored about the symmetry
//! plane), Del-Graph (remove a sub-tree) and Pert-Graph (Gaussian noise on a sub-tree's
//! attributes, clipped to the bounds), each followed by the bookkeeping of [`super::refs`].
//! Seeded and deterministic: the same document, space and seed give the same result.

use super::doc::{Document, Element, Node};
use super::error::{MjcfError, Result};
use super::geom::{GeomInfo, Shape};
use super::graph::{BodyGraph, NodeKind};
use super::refs::{self, Layout, Names, Removed};
use super::space::{Attach, DesignSpace};
use super::view::{View, fmt_num, fmt_nums};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// A mutation operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Op {
    /// Append a new limb to a body.
    AddNode,
    /// Copy a sub-tree onto a body (mirrored onto its own parent with `--mirror`).
    AddGraph,
    /// Remove a sub-tree.
    DelGraph,
    /// Perturb the attributes of a sub-tree.
    PertGraph,
}

/// What a mutation did.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Mutation {
    /// The operator.
    pub op: Op,
    /// Whether Add-Graph mirrored its copy.
    pub mirrored: bool,
    /// The body the operator acted on (parent, source or sub-tree root).
    pub target: String,
    /// Bodies added.
    pub added: Vec<String>,
    /// Bodies removed.
    pub removed: Vec<String>,
    /// For Add-Graph: the source body of each added body (same order as `added`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub copied_from: Vec<String>,
}

/// Options of one mutation.
#[derive(Debug, Clone, Copy, Default)]
pub struct Request {
    /// The operator; `None` samples one from the space's mix among those that apply.
    pub op: Option<Op>,
    /// Force (or forbid) mirroring in Add-Graph; `None` samples with the space's probability.
    pub mirror: Option<bool>,
    /// Only Pert-Graph may be chosen (topology kept).
    pub keep_topology: bool,
}

/// Applies one mutation to a copy of the document (flattened) and returns it. With no operator
/// given, one is drawn from the space's mix; if it cannot apply, another is drawn.
pub fn mutate(doc: &Document, space: &DesignSpace, req: Request, rng: &mut impl Rng) -> Result<(Document, Mutation)> {
    let mut tagged = doc.flattened();
    refs::tag_uids(&mut tagged);
    let view = View::new(&tagged)?;
    let graph = BodyGraph::build(&tagged, &view)?;
    let Some(op) = req.op else {
        let mut excluded = Vec::new();
        loop {
            let op = sample_op(&graph, space, req.keep_topology, &excluded, rng)?;
            match apply(&tagged, &view, &graph, space, op, req.mirror, rng) {
                Err(MjcfError::Mutation { .. }) => excluded.push(op),
                other => return other,
            }
        }
    };
    apply(&tagged, &view, &graph, space, op, req.mirror, rng)
}

fn apply(
    tagged: &Document,
    view: &View,
    graph: &BodyGraph,
    space: &DesignSpace,
    op: Op,
    mirror: Option<bool>,
    rng: &mut impl Rng,
) -> Result<(Document, Mutation)> {
    let mut doc = tagged.clone();
    let old_layout = Layout::of(&doc, view);
    let mut ctx = Ctx { view, graph, space, names: Names::of(&doc) };
    let m = match op {
        Op::AddNode => ctx.add_node(&mut doc, rng)?,
        Op::AddGraph => ctx.add_graph(&mut doc, mirror, rng)?,
        Op::DelGraph => ctx.del_graph(&mut doc, rng)?,
        Op::PertGraph => ctx.pert_graph(&mut doc, rng)?,
    };
    let new_view = View::new(&doc)?;
    let new_layout = Layout::of(&doc, &new_view);
    refs::repair_keys(&mut doc, &old_layout, &new_layout);
    refs::strip_uids(&mut doc.root);
    Ok((doc, m))
}

/// The robot with its root body raised by `dz` (world z; the root's `pos` is in the world
/// frame): how a longer leg that would dig into the floor instead lifts the robot onto it.
pub fn raise_root(doc: &Document, dz: f64) -> Result<Document> {
    let mut out = doc.flattened();
    let view = View::new(&out)?;
    let graph = BodyGraph::build(&out, &view)?;
    let path = graph.nodes[0].path.clone();
    let pos = view.vec(out.root.at_path(&path).ok_or_else(|| fail("raise", "no root body"))?, None, "pos", [0.0; 3])?;
    let root = out.root.at_path_mut(&path).ok_or_else(|| fail("raise", "no root body"))?;
    root.set_attr("pos", fmt_nums(&[pos[0], pos[1], pos[2] + dz]));
    Ok(out)
}

/// Applies `count` mutations in a chain.
pub fn mutate_chain(
    doc: &Document,
    space: &DesignSpace,
    req: Request,
    count: usize,
    rng: &mut impl Rng,
) -> Result<(Document, Vec<Mutation>)> {
    let mut cur = doc.flattened();
    let mut log = Vec::new();
    for _ in 0..count {
        let (next, m) = mutate(&cur, space, req, rng)?;
        cur = next;
        log.push(m);
    }
    Ok((cur, log))
}

fn sample_op(
    graph: &BodyGraph,
    space: &DesignSpace,
    keep_topology: bool,
    excluded: &[Op],
    rng: &mut impl Rng,
) -> Result<Op> {
    let n = graph.body_count();
    let limbs = n > 1;
    let mix = &space.mutation;
    let grow = n < space.max_bodies && !keep_topology;
    let options = [
        (Op::AddNode, mix.add_node, grow),
        (Op::AddGraph, mix.add_graph, grow && limbs),
        (Op::DelGraph, mix.del_graph, !keep_topology && limbs && n > space.min_bodies),
        (Op::PertGraph, mix.pert_graph, limbs),
    ];
    let options = options.map(|(op, w, ok)| (op, w, ok && !excluded.contains(&op)));
    let total: f64 = options.iter().filter(|o| o.2).map(|o| o.1).sum();
    if total <= 0.0 {
        return Err(MjcfError::Mutation {
            op: "random".into(),
            reason: format!("no operator applies to a robot of {n} bodies"),
        });
    }
    let mut x = rng.random::<f64>() * total;
    for (op, w, ok) in options {
        if ok {
            if x < w {
                return Ok(op);
            }
            x -= w;
        }
    }
    Err(MjcfError::Mutation { op: "random".into(), reason: "no operator left to try".into() })
}

struct Ctx<'a> {
    view: &'a View,
    graph: &'a BodyGraph,
    space: &'a DesignSpace,
    names: Names,
}

fn fail(op: &str, reason: impl Into<String>) -> MjcfError {
    MjcfError::Mutation { op: op.into(), reason: reason.into() }
}

fn pick<T: Copy>(items: &[T], rng: &mut impl Rng) -> Option<T> {
    if items.is_empty() { None } else { Some(items[rng.random_range(0..items.len())]) }
}

fn uniform(b: [f64; 2], rng: &mut impl Rng) -> f64 {
    if b[1] > b[0] { rng.random_range(b[0]..=b[1]) } else { b[0] }
}

fn gauss(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// A random unit direction (in the x-z plane when planar).
fn direction(planar: bool, rng: &mut impl Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(gauss(rng), if planar { 0.0 } else { gauss(rng) }, gauss(rng));
        if let Some(u) = v.try_normalize(1e-6) {
            return u;
        }
    }
}

impl Ctx<'_> {
    fn body_nodes(&self, with_root: bool) -> Vec<usize> {
        let keep = |k: NodeKind| k == NodeKind::Body || (with_root && k == NodeKind::Root);
        self.graph.nodes.iter().filter(|n| keep(n.kind)).map(|n| n.id).collect()
    }

    fn name_of(&self, node: usize) -> String {
        self.graph.nodes[node].name.clone()
    }

    /// Bodies in the sub-tree rooted at a body node (by path prefix).
    fn subtree_size(&self, node: usize) -> usize {
        let p = &self.graph.nodes[node].path;
        self.body_nodes(true).iter().filter(|&&b| self.graph.nodes[b].path.starts_with(p)).count()
    }

    fn in_subtree(&self, node: usize, root: usize) -> bool {
        self.graph.nodes[node].path.starts_with(&self.graph.nodes[root].path)
    }

    /// The primary geom of a body, in its frame.
    fn primary_geom(&self, doc: &Document, node: usize) -> Result<Option<GeomInfo>> {
        let path = &self.graph.nodes[node].path;
        let Some(body) = doc.root.at_path(path) else { return Ok(None) };
        let cc = childclass_at(doc, path);
        let geoms: Vec<GeomInfo> = body
            .elements()
            .into_iter()
            .filter(|e| e.tag == "geom")
            .map(|g| GeomInfo::read(self.view, g, cc.as_deref()))
            .collect::<Result<_>>()?;
        Ok(geoms.iter().find(|g| g.shape != Shape::Other).or(geoms.first()).cloned())
    }

    /// Where a new limb attaches on a body, and the direction it grows in (body frame).
    fn attach_point(&self, doc: &Document, node: usize, rng: &mut impl Rng) -> Result<(Vector3<f64>, Vector3<f64>)> {
        let planar = self.space.limb.planar;
        let geom = self.primary_geom(doc, node)?;
        let is_root = self.graph.nodes[node].kind == NodeKind::Root;
        let Some(g) = geom else {
            return Ok((Vector3::zeros(), direction(planar, rng)));
        };
        let (point, outward) = if self.space.limb.attach == Attach::Tip && !is_root {
            let tip = g.tip();
            (tip, (tip - g.pos).try_normalize(1e-9).unwrap_or(g.main_axis()))
        } else {
            let d = direction(planar, rng);
            (g.surface_point(&d), d)
        };
        let mut dir = (outward + direction(planar, rng) * 0.7).try_normalize(1e-9).unwrap_or(outward);
        if planar {
            dir.y = 0.0;
            dir = dir.try_normalize(1e-9).unwrap_or(Vector3::x());
        }
        Ok((point, dir))
    }

    fn add_node(&mut self, doc: &mut Document, rng: &mut impl Rng) -> Result<Mutation> {
        if self.graph.body_count() >= self.space.max_bodies {
            return Err(fail("add-node", format!("the robot has the most bodies allowed ({})", self.space.max_bodies)));
        }
        let parent = pick(&self.body_nodes(true), rng).ok_or_else(|| fail("add-node", "no body"))?;
        let (point, dir) = self.attach_point(doc, parent, rng)?;
        let name = self.names.fresh("limb");
        let (body, actuators) = self.new_limb(&name, point, dir, rng);
        let path = self.graph.nodes[parent].path.clone();
        doc.root
            .at_path_mut(&path)
            .ok_or_else(|| fail("add-node", "parent vanished"))?
            .children
            .push(Node::Element(body));
        actuator_section(doc).children.extend(actuators.into_iter().map(Node::Element));
        Ok(Mutation {
            op: Op::AddNode,
            mirrored: false,
            target: self.name_of(parent),
            added: vec![name],
            removed: vec![],
            copied_from: vec![],
        })
    }

    /// A limb body (geom, joints) and the actuators of its joints.
    fn new_limb(
        &mut self,
        name: &str,
        point: Vector3<f64>,
        dir: Vector3<f64>,
        rng: &mut impl Rng,
    ) -> (Element, Vec<Element>) {
        let limb = &self.space.limb;
        let b = &self.space.bounds;
        let mut body = Element::new("body").with("name", name).with("pos", fmt_nums(point.as_slice()));
        let mut actuators = Vec::new();
        for (i, axis) in limb.joint_axes.iter().enumerate() {
            let jname = self.names.fresh(&format!("{name}_joint"));
            let half = uniform(b.joint_range_deg, rng) / 2.0;
            let half = if self.view.compiler.degrees { half } else { half.to_radians() };
            let axis = if limb.planar { [0.0, 1.0, 0.0] } else { *axis };
            let mut j = Element::new("joint").with("name", &jname).with("type", "hinge").with("pos", "0 0 0");
            j = j.with("axis", fmt_nums(&axis)).with("range", fmt_nums(&[-half, half]));
            if !self.view.compiler.autolimits {
                j.set_attr("limited", "true");
            }
            for (k, v) in &limb.joint_attrs {
                j.set_attr(k, v.clone());
            }
            body.children.push(Node::Element(j));
            let mut act = limb.actuator.element(&self.names.fresh(&format!("{name}_act{i}")), &jname);
            if let Some(g) = b.gear {
                act.set_attr("gear", fmt_num(uniform(g, rng)));
            }
            if let Some(k) = b.kp.filter(|_| act.tag == "position") {
                act.set_attr("kp", fmt_num(uniform(k, rng)));
            }
            actuators.push(act);
        }
        body.children.push(Node::Element(self.limb_geom(name, dir, rng)));
        (body, actuators)
    }

    fn limb_geom(&mut self, name: &str, dir: Vector3<f64>, rng: &mut impl Rng) -> Element {
        let b = &self.space.bounds;
        let shape = self.space.limb.geom.clone();
        let h = uniform(b.length, rng);
        let r = uniform(b.radius, rng);
        let mut g = Element::new("geom").with("name", self.names.fresh(&format!("{name}_geom"))).with("type", &shape);
        match Shape::parse(&shape) {
            Shape::Capsule | Shape::Cylinder => {
                let end = dir * (2.0 * h);
                g = g.with("fromto", fmt_nums(&[0.0, 0.0, 0.0, end.x, end.y, end.z])).with("size", fmt_num(r));
            }
            Shape::Sphere => g = g.with("pos", fmt_nums((dir * h).as_slice())).with("size", fmt_num(r)),
            _ => {
                let r2 = uniform(b.radius, rng);
                g = g.with("pos", fmt_nums((dir * h).as_slice())).with("zaxis", fmt_nums(dir.as_slice()));
                g = g.with("size", fmt_nums(&[r, r2, h]));
            }
        }
        for (k, v) in &self.space.limb.geom_attrs {
            g.set_attr(k, v.clone());
        }
        g
    }

    fn del_graph(&mut self, doc: &mut Document, rng: &mut impl Rng) -> Result<Mutation> {
        let n = self.graph.body_count();
        let min = self.space.min_bodies;
        let cands: Vec<usize> =
            self.body_nodes(false).into_iter().filter(|&b| n - self.subtree_size(b) >= min).collect();
        let node = pick(&cands, rng)
            .ok_or_else(|| fail("del-graph", format!("no sub-tree can go without leaving fewer than {min} bodies")))?;
        let path = self.graph.nodes[node].path.clone();
        let (idx, parent_path) = path.split_last().ok_or_else(|| fail("del-graph", "cannot remove the model"))?;
        let parent = doc.root.at_path_mut(parent_path).ok_or_else(|| fail("del-graph", "parent vanished"))?;
        let Node::Element(gone) = parent.children.remove(*idx) else { return Err(fail("del-graph", "not an element")) };
        let removed_bodies =
            self.body_nodes(false).into_iter().filter(|&b| self.in_subtree(b, node)).map(|b| self.name_of(b)).collect();
        let mut removed = Removed::default();
        removed.add_subtree(&gone);
        refs::purge(doc, &mut removed);
        Ok(Mutation {
            op: Op::DelGraph,
            mirrored: false,
            target: self.name_of(node),
            added: vec![],
            removed: removed_bodies,
            copied_from: vec![],
        })
    }

    fn add_graph(&mut self, doc: &mut Document, mirror: Option<bool>, rng: &mut impl Rng) -> Result<Mutation> {
        let n = self.graph.body_count();
        let max = self.space.max_bodies;
        let cands: Vec<usize> =
            self.body_nodes(false).into_iter().filter(|&b| n + self.subtree_size(b) <= max).collect();
        let src =
            pick(&cands, rng).ok_or_else(|| fail("add-graph", format!("no sub-tree fits within {max} bodies")))?;
        let mirrored = mirror.unwrap_or_else(|| rng.random::<f64>() < self.space.mutation.mirror);
        let src_path = self.graph.nodes[src].path.clone();
        let original = doc.root.at_path(&src_path).ok_or_else(|| fail("add-graph", "source vanished"))?.clone();
        let mut copy = original.clone();
        let renames = rename_subtree(&mut copy, &mut self.names);
        let target_path = if mirrored {
            let parent_path = src_path[..src_path.len() - 1].to_vec();
            let rot = pose_in_root(doc, self.view, self.graph, &parent_path)?.1;
            let normal = rot.inverse() * self.space.normal();
            let cc = childclass_at(doc, &parent_path);
            mirror_subtree(&mut copy, &original, self.view, cc.as_deref(), &normal)?;
            parent_path
        } else {
            let targets: Vec<usize> = self.body_nodes(true).into_iter().filter(|&b| !self.in_subtree(b, src)).collect();
            let t = pick(&targets, rng).ok_or_else(|| fail("add-graph", "no body to attach to"))?;
            let (point, _) = self.attach_point(doc, t, rng)?;
            copy.set_attr("pos", fmt_nums(point.as_slice()));
            self.graph.nodes[t].path.clone()
        };
        let (added, copied_from) = (body_names(&copy), body_names(&original));
        let mut renames = renames;
        renames.extend(duplicate_tendons(doc, &renames, &mut self.names));
        duplicate_actuators(doc, &renames, &mut self.names);
        doc.root
            .at_path_mut(&target_path)
            .ok_or_else(|| fail("add-graph", "target vanished"))?
            .children
            .push(Node::Element(copy));
        let target = doc.root.at_path(&target_path).and_then(|e| e.attr("name")).unwrap_or("world").to_string();
        Ok(Mutation { op: Op::AddGraph, mirrored, target, added, removed: vec![], copied_from })
    }

    fn pert_graph(&mut self, doc: &mut Document, rng: &mut impl Rng) -> Result<Mutation> {
        let root =
            pick(&self.body_nodes(false), rng).ok_or_else(|| fail("pert-graph", "the robot has no limb to perturb"))?;
        let bodies: Vec<usize> = self.body_nodes(false).into_iter().filter(|&b| self.in_subtree(b, root)).collect();
        for b in bodies {
            self.perturb_body(doc, b, rng)?;
        }
        Ok(Mutation {
            op: Op::PertGraph,
            mirrored: false,
            target: self.name_of(root),
            added: vec![],
            removed: vec![],
            copied_from: vec![],
        })
    }

    fn perturb_body(&mut self, doc: &mut Document, node: usize, rng: &mut impl Rng) -> Result<()> {
        let path = self.graph.nodes[node].path.clone();
        let cc = childclass_at(doc, &path);
        let sigma = self.space.mutation.pert_sigma;
        let b = self.space.bounds.clone();
        let view = self.view;
        let noise = Noise { view, cc: cc.as_deref(), bounds: &b, sigma };
        let body = doc.root.at_path_mut(&path).ok_or_else(|| fail("pert-graph", "body vanished"))?;
        let mut moved_tip = None;
        let mut geom_done = false;
        let mut joint_names = Vec::new();
        for (i, child) in body.indexed().map(|(i, e)| (i, e.tag.clone())).collect::<Vec<_>>() {
            let Some(Node::Element(e)) = body.children.get_mut(i) else { continue };
            match child.as_str() {
                "geom" if !geom_done => {
                    geom_done = GeomInfo::read(view, e, cc.as_deref())?.shape != Shape::Other;
                    moved_tip = noise.geom(e, rng)?;
                }
                "joint" => {
                    noise.range(e, rng)?;
                    joint_names.extend(e.attr("name").map(str::to_string));
                }
                _ => {}
            }
        }
        if let Some((old_tip, new_tip)) = moved_tip {
            move_children_at(body, &old_tip, &new_tip);
        }
        if let Some(g) = b.gear {
            perturb_strength(doc, &joint_names, "gear", g, sigma, rng);
        }
        if let Some(k) = b.kp {
            perturb_strength(doc, &joint_names, "kp", k, sigma, rng);
        }
        Ok(())
    }
}

/// Names of the bodies in a sub-tree, in `descendants` order (the same for a tree and its copy).
fn body_names(e: &Element) -> Vec<String> {
    e.descendants().iter().filter(|e| e.tag == "body").filter_map(|e| e.attr("name")).map(str::to_string).collect()
}

/// The childclass in effect for the children of the element at `path`.
pub fn childclass_at(doc: &Document, path: &[usize]) -> Option<String> {
    let mut cur = &doc.root;
    let mut cc = None;
    for &i in path {
        let Some(Node::Element(e)) = cur.children.get(i) else { break };
        if let Some(c) = e.attr("childclass") {
            cc = Some(c.to_string());
        }
        cur = e;
    }
    cc
}

/// The pose of the element at `path` relative to the root body's frame.
pub fn pose_in_root(
    doc: &Document,
    view: &View,
    graph: &BodyGraph,
    path: &[usize],
) -> Result<(Vector3<f64>, UnitQuaternion<f64>)> {
    let root_path = &graph.nodes[0].path;
    let mut pos = Vector3::zeros();
    let mut rot = UnitQuaternion::identity();
    if !path.starts_with(root_path) {
        return Ok((pos, rot));
    }
    for depth in root_path.len() + 1..=path.len() {
        let Some(e) = doc.root.at_path(&path[..depth]) else { break };
        if matches!(e.tag.as_str(), "body" | "frame") {
            let cc = childclass_at(doc, &path[..depth - 1]);
            let p = Vector3::from(view.vec(e, cc.as_deref(), "pos", [0.0; 3])?);
            pos += rot * p;
            rot *= view.orientation(e, cc.as_deref())?;
        }
    }
    Ok((pos, rot))
}

/// Positions of all body nodes in the root frame.
pub fn body_positions_in_root(doc: &Document, view: &View, graph: &BodyGraph) -> Result<Vec<Vector3<f64>>> {
    let bodies = graph.nodes.iter().filter(|n| matches!(n.kind, NodeKind::Root | NodeKind::Body));
    bodies.map(|n| pose_in_root(doc, view, graph, &n.path).map(|p| p.0)).collect()
}

/// The `<actuator>` section, created at the end of the model if missing.
fn actuator_section(doc: &mut Document) -> &mut Element {
    let idx = doc.root.indexed().find(|(_, e)| e.tag == "actuator").map(|(i, _)| i);
    let idx = idx.unwrap_or_else(|| {
        doc.root.children.push(Node::Element(Element::new("actuator")));
        doc.root.children.len() - 1
    });
    match &mut doc.root.children[idx] {
        Node::Element(e) => e,
        _ => unreachable!("index found among elements"),
    }
}

/// Old and new names of renamed elements, by kind (MuJoCo names are unique per kind only).
type Renames = Vec<(refs::Kind, String, String)>;

/// Gives every named element of a copied sub-tree a fresh name; returns what was renamed.
fn rename_subtree(e: &mut Element, names: &mut Names) -> Renames {
    let mut map = Vec::new();
    rename_walk(e, names, &mut map);
    map
}

fn rename_walk(e: &mut Element, names: &mut Names, map: &mut Renames) {
    // A copied body the author left unnamed gets a name, so that what was added can be reported.
    if e.tag == "body" && e.attr("name").is_none() {
        e.set_attr("name", names.fresh("body"));
    } else if let Some(old) = e.attr("name").map(str::to_string) {
        let new = names.fresh(&old);
        e.set_attr("name", new.clone());
        if let Some(kind) = refs::Kind::of_tag(&e.tag) {
            map.push((kind, old, new));
        }
    }
    for c in e.elements_mut() {
        rename_walk(c, names, map);
    }
}

/// Each fixed or spatial tendon that spans only copied joints and sites gets a twin spanning the
/// copies (so a tendon-driven limb keeps its drive); returns the tendons' renames.
fn duplicate_tendons(doc: &mut Document, renames: &Renames, names: &mut Names) -> Renames {
    let lookup =
        |kind: refs::Kind, v: &str| renames.iter().find(|(k, o, _)| *k == kind && o == v).map(|(_, _, n)| n.clone());
    let mut out = Vec::new();
    for s in doc.root.elements_mut().filter(|e| e.tag == "tendon") {
        let mut twins = Vec::new();
        for t in s.elements().into_iter().filter(|t| matches!(t.tag.as_str(), "fixed" | "spatial")) {
            let mut twin = t.clone();
            twin.pos = None;
            let mut parts = 0;
            let all_copied = twin.elements_mut().all(|part| {
                let refs = [("joint", refs::Kind::Joint), ("site", refs::Kind::Site), ("geom", refs::Kind::Geom)];
                let mut ok = true;
                for (attr, kind) in refs.into_iter().chain([("sidesite", refs::Kind::Site)]) {
                    let Some(v) = part.attr(attr).map(str::to_string) else { continue };
                    match lookup(kind, &v) {
                        Some(new) => {
                            part.set_attr(attr, new);
                            parts += 1;
                        }
                        // A wrapping geom (and its side site) outside the copy may stay shared.
                        None => ok &= part.tag == "geom",
                    }
                }
                ok
            });
            let Some(old) = t.attr("name").map(str::to_string) else { continue };
            if all_copied && parts > 0 {
                let new = names.fresh(&old);
                twin.set_attr("name", new.clone());
                out.push((refs::Kind::Tendon, old, new));
                twins.push(Node::Element(twin));
            }
        }
        s.children.extend(twins);
    }
    out
}

/// Each actuator of a copied joint, site, body or tendon gets a twin driving the copy.
fn duplicate_actuators(doc: &mut Document, renames: &Renames, names: &mut Names) {
    let lookup =
        |kind: refs::Kind, v: &str| renames.iter().find(|(k, o, _)| *k == kind && o == v).map(|(_, _, n)| n.clone());
    let targets = [
        ("joint", refs::Kind::Joint),
        ("jointinparent", refs::Kind::Joint),
        ("site", refs::Kind::Site),
        ("body", refs::Kind::Body),
        ("tendon", refs::Kind::Tendon),
    ];
    for s in doc.root.elements_mut().filter(|e| e.tag == "actuator") {
        let mut twins = Vec::new();
        for a in s.elements_mut() {
            let target = targets.into_iter().find_map(|(t, k)| a.attr(t).map(|v| (t, k, v.to_string())));
            let Some((attr, new)) = target.and_then(|(t, k, v)| lookup(k, &v).map(|n| (t, n))) else { continue };
            let mut twin = a.clone();
            twin.pos = None;
            twin.set_attr(attr, new);
            if let Some(n) = a.attr("name") {
                twin.set_attr("name", names.fresh(n));
            }
            twins.push(Node::Element(twin));
        }
        s.children.extend(twins);
    }
}

/// Reflection matrix about the plane through the origin with unit normal `n`.
fn reflection(n: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::identity() - 2.0 * n * n.transpose()
}

/// The orientation `M R M` (a proper rotation) for a reflection `M` with normal `n`.
pub fn mirror_quat(q: &UnitQuaternion<f64>, n: &Vector3<f64>) -> UnitQuaternion<f64> {
    let u = q.imag();
    let u2 = -u + 2.0 * u.dot(n) * n;
    UnitQuaternion::from_quaternion(Quaternion::from_parts(q.w, u2))
}

/// Reflects every frame of a copied sub-tree in its parent's coordinates: positions and
/// `fromto` points reflect, orientations conjugate, hinge axes flip as pseudo-vectors.
fn mirror_subtree(
    copy: &mut Element,
    original: &Element,
    view: &View,
    cc: Option<&str>,
    n: &Vector3<f64>,
) -> Result<()> {
    let m = reflection(n);
    let cc_here = original.attr("childclass").or(cc);
    mirror_element(copy, original, view, if original.tag == "body" { cc } else { cc_here }, &m, n)?;
    let pairs: Vec<(usize, usize)> = copy.indexed().map(|(i, _)| i).zip(original.indexed().map(|(i, _)| i)).collect();
    for (ci, oi) in pairs {
        if let (Some(Node::Element(c)), Some(Node::Element(o))) = (copy.children.get_mut(ci), original.children.get(oi))
        {
            mirror_subtree(c, o, view, cc_here, n)?;
        }
    }
    Ok(())
}

const ORIENTATION: &[&str] = &["quat", "axisangle", "euler", "xyaxes", "zaxis"];

fn mirror_element(
    c: &mut Element,
    o: &Element,
    view: &View,
    cc: Option<&str>,
    m: &Matrix3<f64>,
    n: &Vector3<f64>,
) -> Result<()> {
    if !matches!(o.tag.as_str(), "body" | "frame" | "geom" | "site" | "joint" | "camera" | "light" | "inertial") {
        return Ok(());
    }
    if let Some(p) = view.nums(o, cc, "pos")?.filter(|p| p.len() >= 3) {
        c.set_attr("pos", fmt_nums((m * Vector3::new(p[0], p[1], p[2])).as_slice()));
    }
    if o.tag != "joint" && ORIENTATION.iter().any(|a| view.get(o, cc, a).is_some()) {
        let q = mirror_quat(&view.orientation(o, cc)?, n);
        for a in ORIENTATION {
            c.remove_attr(a);
        }
        c.set_attr("quat", fmt_nums(&[q.w, q.i, q.j, q.k]));
    }
    if let Some(ft) = view.nums(o, cc, "fromto")?.filter(|f| f.len() >= 6 && o.tag != "joint") {
        let a = m * Vector3::new(ft[0], ft[1], ft[2]);
        let b = m * Vector3::new(ft[3], ft[4], ft[5]);
        c.set_attr("fromto", fmt_nums(&[a.x, a.y, a.z, b.x, b.y, b.z]));
    }
    if o.tag == "joint" {
        let axis = Vector3::from(view.vec(o, cc, "axis", [0.0, 0.0, 1.0])?);
        let slide = view.get(o, cc, "type") == Some("slide");
        let mirrored = if slide { m * axis } else { -(m * axis) };
        c.set_attr("axis", fmt_nums(mirrored.as_slice()));
    }
    if let Some(d) = view.nums(o, cc, "dir")?.filter(|d| d.len() >= 3 && o.tag == "light") {
        c.set_attr("dir", fmt_nums((m * Vector3::new(d[0], d[1], d[2])).as_slice()));
    }
    if let Some(fi) = view.nums(o, cc, "fullinertia")?.filter(|f| f.len() >= 6 && o.tag == "inertial") {
        let i = Matrix3::new(fi[0], fi[3], fi[4], fi[3], fi[1], fi[5], fi[4], fi[5], fi[2]);
        let r = m * i * m;
        c.set_attr("fullinertia", fmt_nums(&[r[(0, 0)], r[(1, 1)], r[(2, 2)], r[(0, 1)], r[(0, 2)], r[(1, 2)]]));
    }
    Ok(())
}

fn noisy(x: f64, sigma: f64, b: [f64; 2], rng: &mut impl Rng) -> f64 {
    (x * (sigma * gauss(rng)).exp()).clamp(b[0], b[1])
}

/// Pert-Graph's noise: the view to read attributes through, the bounds to clip to, the scale.
struct Noise<'a> {
    view: &'a View,
    cc: Option<&'a str>,
    bounds: &'a super::space::Bounds,
    sigma: f64,
}

impl Noise<'_> {
    /// Perturbs a geom's sizes; returns (old tip, new tip) when its far end moved.
    fn geom(&self, e: &mut Element, rng: &mut impl Rng) -> Result<Option<(Vector3<f64>, Vector3<f64>)>> {
        let (view, cc, b, sigma) = (self.view, self.cc, self.bounds, self.sigma);
        let g = GeomInfo::read(view, e, cc)?;
        let size = view.nums(e, cc, "size")?.unwrap_or_default();
        let s = |i: usize| size.get(i).copied().unwrap_or(0.0);
        match g.shape {
            Shape::Capsule | Shape::Cylinder => {
                let r = noisy(s(0).max(b.radius[0]), sigma, b.radius, rng);
                let h_old = g.limb_length();
                let h = noisy(h_old.max(b.length[0]), sigma, b.length, rng);
                if let Some(ft) = view.nums(e, cc, "fromto")?.filter(|f| f.len() >= 6) {
                    let a = Vector3::new(ft[0], ft[1], ft[2]);
                    let end = Vector3::new(ft[3], ft[4], ft[5]);
                    let new_end = a + (end - a) * (h / h_old.max(1e-9));
                    e.set_attr("fromto", fmt_nums(&[a.x, a.y, a.z, new_end.x, new_end.y, new_end.z]));
                    e.set_attr("size", fmt_num(r));
                    return Ok(Some((end, new_end)));
                }
                e.set_attr("size", fmt_nums(&[r, h]));
                Ok(None)
            }
            Shape::Sphere => {
                e.set_attr("size", fmt_num(noisy(s(0), sigma, b.radius, rng)));
                Ok(None)
            }
            Shape::Ellipsoid | Shape::Box => {
                let main = g.main_index();
                let mut ext = g.extents;
                for (i, x) in ext.iter_mut().enumerate() {
                    *x = noisy(*x, sigma, if i == main { b.length } else { b.radius }, rng);
                }
                if view.get(e, cc, "fromto").is_some() {
                    return Ok(None);
                }
                let old_tip = g.tip();
                let scale = ext[main] / g.extents[main].max(1e-9);
                let center = g.pos * scale;
                e.set_attr("size", fmt_nums(&ext));
                e.set_attr("pos", fmt_nums(center.as_slice()));
                let new_tip = center + (old_tip - g.pos) * scale;
                Ok(Some((old_tip, new_tip)))
            }
            Shape::Other => Ok(None),
        }
    }

    /// Perturbs a hinge's range width around its centre.
    fn range(&self, e: &mut Element, rng: &mut impl Rng) -> Result<()> {
        let (view, cc, b, sigma) = (self.view, self.cc, self.bounds, self.sigma);
        if view.get(e, cc, "type").unwrap_or("hinge") != "hinge" {
            return Ok(());
        }
        let Some(r) = view.nums(e, cc, "range")?.filter(|r| r.len() >= 2 && r[1] > r[0]) else { return Ok(()) };
        let to_deg = |x: f64| if view.compiler.degrees { x } else { x.to_degrees() };
        let from_deg = |x: f64| if view.compiler.degrees { x } else { x.to_radians() };
        let center = (r[0] + r[1]) / 2.0;
        let width = from_deg(noisy(to_deg(r[1] - r[0]), sigma, b.joint_range_deg, rng));
        e.set_attr("range", fmt_nums(&[center - width / 2.0, center + width / 2.0]));
        Ok(())
    }
}

/// Child bodies that sat at the old far end of a geom move to its new far end.
fn move_children_at(body: &mut Element, old: &Vector3<f64>, new: &Vector3<f64>) {
    for c in body.elements_mut().filter(|c| c.tag == "body") {
        let Some(p) = c.attr("pos").and_then(|p| super::view::parse_nums(p).ok()).filter(|p| p.len() >= 3) else {
            continue;
        };
        let p = Vector3::new(p[0], p[1], p[2]);
        if (p - old).norm() < 1e-4 + 1e-3 * old.norm() {
            c.set_attr("pos", fmt_nums(new.as_slice()));
        }
    }
}

/// Multiplicative noise on an actuator strength attribute (`gear`, or `kp` of position servos)
/// of the actuators driving `joints`, clipped to the bounds; the sign is kept.
fn perturb_strength(
    doc: &mut Document,
    joints: &[String],
    attr: &str,
    bounds: [f64; 2],
    sigma: f64,
    rng: &mut impl Rng,
) {
    for s in doc.root.elements_mut().filter(|e| e.tag == "actuator") {
        for a in s.elements_mut() {
            if !a.attr("joint").is_some_and(|j| joints.iter().any(|n| n == j)) || (attr == "kp" && a.tag != "position")
            {
                continue;
            }
            let Some(v) = a.attr(attr).and_then(|g| super::view::parse_nums(g).ok()).and_then(|g| g.first().copied())
            else {
                if attr == "gear" {
                    a.set_attr("gear", fmt_num(noisy(1.0, sigma, bounds, rng)));
                }
                continue;
            };
            let sign = if v < 0.0 { -1.0 } else { 1.0 };
            a.set_attr(attr, fmt_num(sign * noisy(v.abs(), sigma, bounds, rng)));
        }
    }
}
