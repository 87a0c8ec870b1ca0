//! The four mutation operators of NGE as edits of the document by element id: Add-Node (grow a limb from the
//! design space's primitive), Add-Graph (copy a sub-tree, optionally mirrored about the symmetry
//! plane), Del-Graph (remove a sub-tree) and Pert-Graph (Gaussian noise on a sub-tree's
//! attributes, clipped to the bounds, and on where its limbs sit: hips slide along their parent,
//! limbs turn about their joints), each followed by the bookkeeping of [`super::refs`].
//! Seeded and deterministic: the same document, space and seed give the same result.

use super::doc::{Document, Element, ElementId, ElementRef, Node};
use super::error::{MjcfError, Result};
use super::geom::{GeomInfo, Shape};
use super::graph::{BodyGraph, NodeKind};
use super::refs::{self, Layout, Names, Removed};
use super::schema::{self, Mirror};
use super::space::{Attach, DesignSpace};
use super::twin;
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
    /// Whether Add-Graph mirrored its copy, Add-Node grew a pair of limbs (the space's `pair`), or
    /// Pert-Graph changed the limb's mirror twin alike ([`super::twin`]).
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

impl Mutation {
    /// An Add-Node that grew the bodies `added` on (or, splitting it, in) `target`.
    fn grown(target: String, added: Vec<String>) -> Mutation {
        Mutation { op: Op::AddNode, mirrored: false, target, added, removed: vec![], copied_from: vec![] }
    }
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
    let mut flat = doc.flattened();
    flat.clear_origins();
    let view = View::new(&flat)?;
    let graph = BodyGraph::build(&flat, &view)?;
    let Some(op) = req.op else {
        let mut excluded = Vec::new();
        loop {
            let op = sample_op(&graph, space, req.keep_topology, &excluded, rng)?;
            match apply(&flat, &view, &graph, space, op, req.mirror, rng) {
                Err(MjcfError::Mutation { .. }) => excluded.push(op),
                other => return other,
            }
        }
    };
    apply(&flat, &view, &graph, space, op, req.mirror, rng)
}

fn apply(
    flat: &Document,
    view: &View,
    graph: &BodyGraph,
    space: &DesignSpace,
    op: Op,
    mirror: Option<bool>,
    rng: &mut impl Rng,
) -> Result<(Document, Mutation)> {
    let mut doc = flat.clone();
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
    doc.clear_origins();
    Ok((doc, m))
}

/// The number of bodies of a robot's body graph (its root and limbs; the world's own bodies, such
/// as a floor, do not count), as Del-Graph and Add-Graph count them against the design space's
/// `min_bodies` / `max_bodies`.
pub fn body_count(doc: &Document) -> Result<usize> {
    let flat = doc.flattened();
    let view = View::new(&flat)?;
    Ok(BodyGraph::build(&flat, &view)?.body_count())
}

/// The robot with its root body raised by `dz` (world z; the root's `pos` is in the world
/// frame): how a longer leg that would dig into the floor instead lifts the robot onto it.
pub fn raise_root(doc: &Document, dz: f64) -> Result<Document> {
    let mut out = doc.flattened();
    let view = View::new(&out)?;
    let graph = BodyGraph::build(&out, &view)?;
    let root = graph.nodes[0].element;
    let pos = view.vec(out.get(root), "pos", [0.0; 3])?;
    out.set_attr(root, "pos", fmt_nums(&[pos[0], pos[1], pos[2] + dz]));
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

/// Where a limb grown as a pair gets its partner.
enum PairSite {
    /// Mirrored onto the root, beside the new limb.
    Root,
    /// On the mirror twin of the limb the new one grew on.
    Twin(twin::Twin),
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

/// `dir` turned by a random direction scaled by `amount`, kept unit (and in the x-z plane when
/// planar).
fn spread(dir: Vector3<f64>, amount: f64, planar: bool, rng: &mut impl Rng) -> Vector3<f64> {
    let mut d = (dir + direction(planar, rng) * amount).try_normalize(1e-9).unwrap_or(dir);
    if planar {
        d.y = 0.0;
        d = d.try_normalize(1e-9).unwrap_or(Vector3::x());
    }
    d
}

/// Where a new limb is born on its parent (body frame) and how.
struct Attachment {
    point: Vector3<f64>,
    dir: Vector3<f64>,
    /// Born under the root, pointing down.
    leg: bool,
}

impl Ctx<'_> {
    fn body_nodes(&self, with_root: bool) -> Vec<usize> {
        let keep = |k: NodeKind| k == NodeKind::Body || (with_root && k == NodeKind::Root);
        self.graph.nodes.iter().filter(|n| keep(n.kind)).map(|n| n.id).collect()
    }

    /// Bodies a new limb may grow on: the root, and limbs that carry fewer limbs than the
    /// space's `max_children` (any limb when it is 0) and lie less deep than its `max_depth`.
    fn with_room(&self, doc: &Document, nodes: Vec<usize>) -> Vec<usize> {
        let room = |n: usize| self.has_room(doc, self.element(n)) && self.depth_left(doc, self.element(n)) > 0;
        nodes.into_iter().filter(|&n| room(n)).collect()
    }

    /// Whether the body can carry one more limb under the space's `max_children`.
    fn has_room(&self, doc: &Document, body: ElementId) -> bool {
        let most = self.space.limb.max_children;
        let limbs = || doc.get(body).elements().into_iter().filter(|e| e.tag() == "body").count();
        most == 0 || body == self.graph.nodes[0].element || limbs() < most
    }

    /// Limbs from the root down to a body (the root 0, a limb on it 1).
    fn depth(&self, doc: &Document, body: ElementId) -> usize {
        let root = self.graph.nodes[0].element;
        std::iter::successors(Some(doc.get(body)), |e| e.parent()).position(|e| e.id() == root).unwrap_or(0)
    }

    /// Levels of limbs in the sub-tree a body roots (a limb carrying none: 1).
    fn height(doc: &Document, body: ElementId) -> usize {
        let below = doc.get(body).elements().into_iter().filter(|e| e.tag() == "body");
        1 + below.map(|e| Self::height(doc, e.id())).max().unwrap_or(0)
    }

    /// Levels a body can still carry under the space's `max_depth` (`usize::MAX` when it is 0).
    fn depth_left(&self, doc: &Document, body: ElementId) -> usize {
        match self.space.limb.max_depth {
            0 => usize::MAX,
            most => most.saturating_sub(self.depth(doc, body)),
        }
    }

    fn name_of(&self, node: usize) -> String {
        self.graph.nodes[node].name.clone()
    }

    fn element(&self, node: usize) -> ElementId {
        self.graph.nodes[node].element
    }

    /// Bodies in the sub-tree rooted at a body node.
    fn subtree_size(&self, doc: &Document, node: usize) -> usize {
        self.body_nodes(true).into_iter().filter(|&b| self.in_subtree(doc, b, node)).count()
    }

    fn in_subtree(&self, doc: &Document, node: usize, root: usize) -> bool {
        doc.get(self.element(node)).is_within(self.element(root))
    }

    /// The primary geom of a body, in its frame.
    fn primary_geom(&self, doc: &Document, node: usize) -> Result<Option<GeomInfo>> {
        GeomInfo::primary(self.view, doc.get(self.element(node)))
    }

    /// Where a new limb attaches on a body, the direction it grows in (body frame), and whether
    /// it is a leg (born under the root): a limb's tip in a space that attaches at tips, else a
    /// point of the surface uniform along the body's main axis (on a random side), growing outward.
    fn attach_point(&self, doc: &Document, node: usize, rng: &mut impl Rng) -> Result<Attachment> {
        let planar = self.space.limb.planar;
        let geom = self.primary_geom(doc, node)?;
        let is_root = self.graph.nodes[node].kind == NodeKind::Root;
        let Some(g) = geom else {
            return Ok(Attachment { point: Vector3::zeros(), dir: direction(planar, rng), leg: false });
        };
        let down = self.space.limb.down;
        let leg = is_root && down > 0.0 && rng.random_bool(down);
        if self.space.limb.attach == Attach::Tip && !is_root {
            let tip = g.tip();
            let axis = (tip - g.pos).try_normalize(1e-9).unwrap_or(g.main_axis());
            return Ok(Attachment { point: tip, dir: self.off_tip(axis, rng), leg });
        }
        let (point, outward) = if leg {
            self.underside(doc, node, &g, rng)?
        } else {
            let side = direction(planar, rng);
            let t = rng.random_range(-1.0..=1.0);
            g.surface_at(t, &side).unwrap_or_else(|| (g.surface_point(&side), side))
        };
        Ok(Attachment { point, dir: spread(outward, 0.7, planar, rng), leg })
    }

    /// The direction a limb born on a tip grows in: the parent's `axis` turned by up to the
    /// space's `tip_turn_deg`, or spread at random about it when that is 0.
    fn off_tip(&self, axis: Vector3<f64>, rng: &mut impl Rng) -> Vector3<f64> {
        let planar = self.space.limb.planar;
        let most = self.space.limb.tip_turn_deg.to_radians();
        if most <= 0.0 {
            return spread(axis, 0.7, planar, rng);
        }
        let angle = rng.random_range(-most..=most);
        self.turned(axis, angle, rng)
    }

    /// `axis` turned by `angle` (radians): about y in a planar space, else about a direction
    /// across it drawn uniformly about it.
    fn turned(&self, axis: Vector3<f64>, angle: f64, rng: &mut impl Rng) -> Vector3<f64> {
        let about = if self.space.limb.planar { Vector3::y() } else { axis.cross(&direction(false, rng)) };
        let Some(about) = nalgebra::Unit::try_new(about, 1e-6) else { return axis };
        UnitQuaternion::from_axis_angle(&about, angle) * axis
    }

    /// A point under the root's geom, facing the world's down: anywhere along a lying geom's
    /// underside, the lower end of a standing one.
    fn underside(
        &self,
        doc: &Document,
        node: usize,
        g: &GeomInfo,
        rng: &mut impl Rng,
    ) -> Result<(Vector3<f64>, Vector3<f64>)> {
        let rot = self.view.orientation(doc.get(self.element(node)))?;
        let down = rot.inverse() * -Vector3::z();
        if g.main_axis().dot(&down).abs() > 0.9 {
            return Ok((g.surface_point(&down), down));
        }
        let t = rng.random_range(-1.0..=1.0);
        Ok(g.surface_at(t, &down).unwrap_or_else(|| (g.surface_point(&down), down)))
    }

    fn add_node(&mut self, doc: &mut Document, rng: &mut impl Rng) -> Result<Mutation> {
        let room = self.space.max_bodies.saturating_sub(self.graph.body_count());
        if room == 0 {
            return Err(fail("add-node", format!("the robot has the most bodies allowed ({})", self.space.max_bodies)));
        }
        if self.space.limb.split > 0.0 {
            let limbs = self.splittable(doc)?;
            if !limbs.is_empty() && rng.random_bool(self.space.limb.split) {
                let (node, geom) = limbs[rng.random_range(0..limbs.len())];
                return self.split_limb(doc, node, geom, rng);
            }
        }
        let parents = self.with_room(doc, self.body_nodes(true));
        let parent = pick(&parents, rng).ok_or_else(|| fail("add-node", "no body has room for a limb"))?;
        let at = self.attach_point(doc, parent, rng)?;
        let cap = room.min(self.depth_left(doc, self.element(parent)));
        let most = if at.leg { self.space.limb.leg_segments.min(cap) } else { 1 };
        let segments = if most > 1 { rng.random_range(1..=most) } else { 1 };
        let foot = at.leg && segments < cap && self.space.limb.foot > 0.0 && rng.random_bool(self.space.limb.foot);
        let on_limb = self.graph.nodes[parent].kind != NodeKind::Root;
        let bodies = segments + usize::from(foot);
        let pair = if 2 * bodies <= room { self.pair_site(doc, parent, rng)? } else { None };
        let (body, actuators, added) = self.new_chain(segments, foot, on_limb, at.point, at.dir, rng);
        let top = doc.append(self.element(parent), body);
        let section = doc.section("actuator");
        for a in actuators {
            doc.append(section, a);
        }
        let mut m = Mutation::grown(self.name_of(parent), added);
        if let Some(site) = pair {
            m.added.extend(self.pair_up(doc, parent, site, top)?);
            m.mirrored = true;
        }
        Ok(m)
    }

    /// Where Add-Node's new limb on `parent` gets its pair, when the space's `pair` draw says so
    /// (no draw when `pair` is 0, so such runs keep their random stream); a limb without a mirror
    /// twin gets none.
    fn pair_site(&self, doc: &Document, parent: usize, rng: &mut impl Rng) -> Result<Option<PairSite>> {
        let p = self.space.mutation.pair;
        if p <= 0.0 || rng.random::<f64>() >= p {
            return Ok(None);
        }
        if self.graph.nodes[parent].kind == NodeKind::Root {
            return Ok(Some(PairSite::Root));
        }
        let at = self.element(parent);
        let twin = twin::find(doc, self.view, self.graph, self.space, at)?;
        // The twin carries the same limb only where the space lets the parent carry it.
        let fits = |t: &twin::Twin| self.has_room(doc, t.body()) && self.depth(doc, t.body()) == self.depth(doc, at);
        Ok(twin.filter(fits).map(PairSite::Twin))
    }

    /// Copies the limb just grown (`grown`, on `parent`) to its pair's site: mirrored onto the
    /// root (beside it, for a planar limb in its own plane), or onto the parent's twin as the twin
    /// mirrors the parent. Returns the copied bodies' names.
    fn pair_up(&mut self, doc: &mut Document, parent: usize, site: PairSite, grown: ElementId) -> Result<Vec<String>> {
        let copy = match site {
            PairSite::Twin(twin) => {
                let copy = doc.copy(grown, twin.body());
                if let Some(n) = twin.normal() {
                    mirror_subtree(doc, copy, self.view, &n)?;
                }
                copy
            }
            PairSite::Root => {
                let target = self.element(parent);
                let copy = doc.copy(grown, target);
                let n = self.graph.pose_in_root(doc, self.view, target)?.1.inverse() * self.space.normal();
                mirror_subtree(doc, copy, self.view, &n)?;
                self.beside_if_on_itself(doc, grown, copy, &n)?;
                copy
            }
        };
        let renames = rename_subtree(doc, copy, &mut self.names);
        duplicate_actuators(doc, &renames, &mut self.names);
        Ok(body_names(doc.get(copy)))
    }

    /// The limbs Add-Node can split, with the geom it would cut: bodies other than the root whose
    /// first geom is a capsule or cylinder written as `fromto`.
    fn splittable(&self, doc: &Document) -> Result<Vec<(usize, ElementId)>> {
        let mut out = Vec::new();
        for node in self.body_nodes(false) {
            let body = doc.get(self.element(node));
            let Some(geom) = body.elements().into_iter().find(|e| e.tag() == "geom") else { continue };
            let shape = Shape::parse(self.view.get(geom, "type").unwrap_or("sphere"));
            let cut = matches!(shape, Shape::Capsule | Shape::Cylinder);
            let deeper = self.depth_left(doc, body.id()) >= Self::height(doc, body.id());
            if cut && deeper && self.view.nums(geom, "fromto")?.is_some_and(|ft| ft.len() == 6) {
                out.push((node, geom.id()));
            }
        }
        Ok(out)
    }

    /// Add-Node's knee: the limb `node` cut across its `geom` at 35–65% of its length, the far
    /// part a new body on a new hinge (the space's joints and actuators, a limb's range), and the
    /// bodies beyond the cut moved onto it. The body keeps its shape and mass; what it gains is a
    /// joint where a limb was rigid, as a thigh and a shin are one leg with a knee between.
    fn split_limb(&mut self, doc: &mut Document, node: usize, geom: ElementId, rng: &mut impl Rng) -> Result<Mutation> {
        let ft = self.view.nums(doc.get(geom), "fromto")?.unwrap_or_default();
        let (a, b) = (Vector3::new(ft[0], ft[1], ft[2]), Vector3::new(ft[3], ft[4], ft[5]));
        let t = rng.random_range(0.35..=0.65);
        let cut = a + (b - a) * t;
        let name = self.names.fresh("limb");
        let (joints, actuators) = self.new_joints(&name, true, rng);
        let mut far = doc.extract(geom);
        far.children.clear();
        far.set_attr("name", self.names.fresh(&format!("{name}_geom")));
        far.set_attr("fromto", fmt_nums(&[0.0, 0.0, 0.0, b.x - cut.x, b.y - cut.y, b.z - cut.z]));
        doc.set_attr(geom, "fromto", fmt_nums(&[a.x, a.y, a.z, cut.x, cut.y, cut.z]));
        let view = self.view;
        if let Some(m) = view.nums(doc.get(geom), "mass")?.and_then(|m| m.first().copied()) {
            doc.set_attr(geom, "mass", fmt_num(m * t));
            far.set_attr("mass", fmt_num(m * (1.0 - t)));
        } else if Shape::parse(view.get(doc.get(geom), "type").unwrap_or("sphere")) == Shape::Capsule {
            // Each half has both end caps: their density is scaled so the mass stays the limb's.
            let r = view.nums(doc.get(geom), "size")?.and_then(|s| s.first().copied()).unwrap_or(0.0);
            let rho = view.nums(doc.get(geom), "density")?.and_then(|d| d.first().copied()).unwrap_or(1000.0);
            let (len, cap) = ((b - a).norm(), 4.0 / 3.0 * r);
            let rho = fmt_num(rho * (len + cap) / (len + 2.0 * cap));
            doc.set_attr(geom, "density", rho.clone());
            far.set_attr("density", rho);
        }
        let mut body = Element::new("body").with("name", &name).with("pos", fmt_nums(cut.as_slice()));
        body.children.extend(joints.into_iter().map(Node::Element));
        body.children.push(Node::Element(far));
        let limb = self.element(node);
        body.children.extend(beyond_cut(doc, limb, &cut, &(b - a)).into_iter().map(Node::Element));
        doc.append(limb, body);
        let section = doc.section("actuator");
        for act in actuators {
            doc.append(section, act);
        }
        Ok(Mutation::grown(self.name_of(node), vec![name]))
    }

    /// A chain of `segments` limbs, each born on the last one's tip and continuing it (a leg's
    /// thigh, shin, ...), with a foot on the last when `foot`, its actuators, and the names of
    /// its bodies; `on_limb`: its first segment grows on a limb, not on the root.
    fn new_chain(
        &mut self,
        segments: usize,
        foot: bool,
        on_limb: bool,
        point: Vector3<f64>,
        dir: Vector3<f64>,
        rng: &mut impl Rng,
    ) -> (Element, Vec<Element>, Vec<String>) {
        let name = self.names.fresh("limb");
        let length = self.space.bounds.length;
        let (mut body, mut actuators, tip) = self.new_limb(&name, on_limb, point, dir, length, rng);
        let mut names = vec![name];
        let child = if segments > 1 {
            let dir = spread(dir, 0.3, self.space.limb.planar, rng);
            Some(self.new_chain(segments - 1, foot, true, tip, dir, rng))
        } else {
            foot.then(|| self.new_foot(tip, dir, rng))
        };
        if let Some((child, acts, more)) = child {
            body.children.push(Node::Element(child));
            actuators.extend(acts);
            names.extend(more);
        }
        (body, actuators, names)
    }

    /// A foot on a leg's tip (`point`, the leg's last segment growing along `dir`): a limb turned
    /// a right angle off `dir`, in the shorter half of the length bounds, on a hinge that is not
    /// one-sided (an ankle swings both ways).
    fn new_foot(
        &mut self,
        point: Vector3<f64>,
        dir: Vector3<f64>,
        rng: &mut impl Rng,
    ) -> (Element, Vec<Element>, Vec<String>) {
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let turned = self.turned(dir, sign * std::f64::consts::FRAC_PI_2, rng);
        let [short, long] = self.space.bounds.length;
        let name = self.names.fresh("limb");
        let (body, actuators, _) = self.new_limb(&name, false, point, turned, [short, (short + long) / 2.0], rng);
        (body, actuators, vec![name])
    }

    /// A limb body (geom, joints), the actuators of its joints, and its geom's far end (body frame).
    fn new_limb(
        &mut self,
        name: &str,
        on_limb: bool,
        point: Vector3<f64>,
        dir: Vector3<f64>,
        length: [f64; 2],
        rng: &mut impl Rng,
    ) -> (Element, Vec<Element>, Vector3<f64>) {
        let mut body = Element::new("body").with("name", name).with("pos", fmt_nums(point.as_slice()));
        let (joints, actuators) = self.new_joints(name, on_limb, rng);
        body.children.extend(joints.into_iter().map(Node::Element));
        let (geom, tip) = self.limb_geom(name, dir, length, rng);
        body.children.push(Node::Element(geom));
        (body, actuators, tip)
    }

    /// A new limb body's hinges (one per axis of the space, at its origin) and their actuators.
    fn new_joints(&mut self, name: &str, on_limb: bool, rng: &mut impl Rng) -> (Vec<Element>, Vec<Element>) {
        let limb = &self.space.limb;
        let b = &self.space.bounds;
        let (mut joints, mut actuators) = (Vec::new(), Vec::new());
        for (i, axis) in limb.joint_axes.iter().enumerate() {
            let jname = self.names.fresh(&format!("{name}_joint"));
            let range = self.new_range(on_limb, rng);
            let axis = if limb.planar { [0.0, 1.0, 0.0] } else { *axis };
            let mut j = Element::new("joint").with("name", &jname).with("type", "hinge").with("pos", "0 0 0");
            j = j.with("axis", fmt_nums(&axis)).with("range", fmt_nums(&range));
            if !self.view.compiler.autolimits {
                j.set_attr("limited", "true");
            }
            for (k, v) in &limb.joint_attrs {
                j.set_attr(k, v.clone());
            }
            joints.push(j);
            let mut act = limb.actuator.element(&self.names.fresh(&format!("{name}_act{i}")), &jname);
            if let Some(g) = b.gear {
                act.set_attr("gear", fmt_num(uniform(g, rng)));
            }
            if let Some(k) = b.kp.filter(|_| act.tag == "position") {
                act.set_attr("kp", fmt_num(uniform(k, rng)));
            }
            actuators.push(act);
        }
        (joints, actuators)
    }

    /// A new hinge's range in the document's angle unit: a width from the bounds, centred on the
    /// direction the limb was born in, or, as often as the space's `off_centre` says, around it
    /// anywhere (a hip that swings mostly one way), or, for a limb on a limb as often as
    /// `one_sided` says, from that direction to one side (a knee's stop).
    fn new_range(&self, on_limb: bool, rng: &mut impl Rng) -> [f64; 2] {
        let limb = &self.space.limb;
        let width = uniform(self.space.bounds.joint_range_deg, rng);
        let width = if self.view.compiler.degrees { width } else { width.to_radians() };
        let one_sided = on_limb && limb.one_sided > 0.0 && rng.random_bool(limb.one_sided);
        if !one_sided {
            let off = limb.off_centre > 0.0 && rng.random_bool(limb.off_centre);
            let shift = if off { 2.0 * OFF_CENTRE * width * (rng.random::<f64>() - 0.5) } else { 0.0 };
            [shift - width / 2.0, shift + width / 2.0]
        } else if rng.random_bool(0.5) {
            [0.0, width]
        } else {
            [-width, 0.0]
        }
    }

    /// A new limb's geom growing along `dir` from its body's origin, its half-length drawn within
    /// `length`, and its far end.
    fn limb_geom(
        &mut self,
        name: &str,
        dir: Vector3<f64>,
        length: [f64; 2],
        rng: &mut impl Rng,
    ) -> (Element, Vector3<f64>) {
        let b = &self.space.bounds;
        let shape = self.space.limb.geom.clone();
        let h = uniform(length, rng);
        let r = uniform(b.radius, rng);
        let mut g = Element::new("geom").with("name", self.names.fresh(&format!("{name}_geom"))).with("type", &shape);
        let tip = match Shape::parse(&shape) {
            Shape::Capsule | Shape::Cylinder => {
                let end = dir * (2.0 * h);
                g = g.with("fromto", fmt_nums(&[0.0, 0.0, 0.0, end.x, end.y, end.z])).with("size", fmt_num(r));
                end
            }
            Shape::Sphere => {
                g = g.with("pos", fmt_nums((dir * h).as_slice())).with("size", fmt_num(r));
                dir * (h + r)
            }
            _ => {
                let r2 = uniform(b.radius, rng);
                g = g.with("pos", fmt_nums((dir * h).as_slice())).with("zaxis", fmt_nums(dir.as_slice()));
                g = g.with("size", fmt_nums(&[r, r2, h]));
                dir * (2.0 * h)
            }
        };
        for (k, v) in &self.space.limb.geom_attrs {
            g.set_attr(k, v.clone());
        }
        (g, tip)
    }

    fn del_graph(&mut self, doc: &mut Document, rng: &mut impl Rng) -> Result<Mutation> {
        let n = self.graph.body_count();
        let min = self.space.min_bodies;
        let cands: Vec<usize> =
            self.body_nodes(false).into_iter().filter(|&b| n - self.subtree_size(doc, b) >= min).collect();
        let node = pick(&cands, rng)
            .ok_or_else(|| fail("del-graph", format!("no sub-tree can go without leaving fewer than {min} bodies")))?;
        let twin = self.symmetric_twin(doc, node, rng)?.filter(|_| n - 2 * self.subtree_size(doc, node) >= min);
        let (mut removed_bodies, mut removed) = (Vec::new(), Removed::default());
        for gone in std::iter::once(self.element(node)).chain(twin.as_ref().map(twin::Twin::body)) {
            removed_bodies.extend(body_names(doc.get(gone)));
            removed.add_subtree(doc.get(gone));
            doc.remove(gone);
        }
        refs::purge(doc, &mut removed);
        Ok(Mutation {
            op: Op::DelGraph,
            mirrored: twin.is_some(),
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
            self.body_nodes(false).into_iter().filter(|&b| n + self.subtree_size(doc, b) <= max).collect();
        let src =
            pick(&cands, rng).ok_or_else(|| fail("add-graph", format!("no sub-tree fits within {max} bodies")))?;
        let mirrored = mirror.unwrap_or_else(|| rng.random::<f64>() < self.space.mutation.mirror);
        let original = self.element(src);
        let (target, at) = if mirrored {
            let parent = doc.get(original).parent().ok_or_else(|| fail("add-graph", "the source has no parent"))?;
            if !self.has_room(doc, parent.id()) {
                return Err(fail("add-graph", "the source's parent has no room for its mirrored copy"));
            }
            (parent.id(), None)
        } else {
            let targets: Vec<usize> = self
                .with_room(doc, self.body_nodes(true))
                .into_iter()
                .filter(|&b| !self.in_subtree(doc, b, src))
                .filter(|&b| self.depth_left(doc, self.element(b)) >= Self::height(doc, original))
                .collect();
            let t = pick(&targets, rng).ok_or_else(|| fail("add-graph", "no body to attach to"))?;
            (self.element(t), Some(self.attach_point(doc, t, rng)?.point))
        };
        let copy = doc.copy(original, target);
        let mut renames = rename_subtree(doc, copy, &mut self.names);
        match at {
            Some(point) => doc.set_attr(copy, "pos", fmt_nums(point.as_slice())),
            None => {
                let rot = self.graph.pose_in_root(doc, self.view, target)?.1;
                let n = rot.inverse() * self.space.normal();
                mirror_subtree(doc, copy, self.view, &n)?;
                self.beside_if_on_itself(doc, original, copy, &n)?;
            }
        }
        let (added, copied_from) = (body_names(doc.get(copy)), body_names(doc.get(original)));
        renames.extend(duplicate_tendons(doc, &renames, &mut self.names));
        duplicate_actuators(doc, &renames, &mut self.names);
        let target = doc.get(target).attr("name").unwrap_or("world").to_string();
        Ok(Mutation { op: Op::AddGraph, mirrored, target, added, removed: vec![], copied_from })
    }

    /// A planar robot's limb in its own plane is its own mirror image (a 2D walker's mirror
    /// normal is across the plane it moves in): its mirrored copy goes beside it instead, along the
    /// normal, far enough that no copied geom coincides with or overlaps its original; the two are
    /// then a pair of legs side by side, like a hand biped's. Other copies stay where they are.
    fn beside_if_on_itself(
        &self,
        doc: &mut Document,
        original: ElementId,
        copy: ElementId,
        n: &Vector3<f64>,
    ) -> Result<()> {
        let pos = body_pos(doc.get(original));
        if !self.space.limb.planar || self.space.normal().y.abs() < 0.99 || pos.dot(n).abs() > 1e-9 {
            return Ok(());
        }
        let mut offset = 0.0f64;
        for g in doc.get(original).descendants().into_iter().filter(|e| e.tag() == "geom") {
            let info = GeomInfo::read(self.view, g)?;
            let radius = info.limb_radii().into_iter().fold(0.0, f64::max);
            let reach = info.extents.iter().copied().fold(0.0, f64::max);
            offset = offset.max(2.0 * radius).max(0.3 * reach);
        }
        doc.set_attr(copy, "pos", fmt_nums((pos + n * (1.05 * offset)).as_slice()));
        Ok(())
    }

    fn pert_graph(&mut self, doc: &mut Document, rng: &mut impl Rng) -> Result<Mutation> {
        let root =
            pick(&self.body_nodes(false), rng).ok_or_else(|| fail("pert-graph", "the robot has no limb to perturb"))?;
        let twin = self.symmetric_twin(doc, root, rng)?;
        let bodies: Vec<usize> =
            self.body_nodes(false).into_iter().filter(|&b| self.in_subtree(doc, b, root)).collect();
        for b in bodies {
            self.perturb_body(doc, b, rng)?;
        }
        if let Some(t) = &twin {
            twin::restore(doc, self.view, t)?;
        }
        Ok(Mutation {
            op: Op::PertGraph,
            mirrored: twin.is_some(),
            target: self.name_of(root),
            added: vec![],
            removed: vec![],
            copied_from: vec![],
        })
    }

    /// The limb's mirror twin, when it has one and the space's `symmetric` draw says to change it
    /// alike (no draw when `symmetric` is 0, so such runs keep their random stream).
    fn symmetric_twin(&self, doc: &Document, node: usize, rng: &mut impl Rng) -> Result<Option<twin::Twin>> {
        let p = self.space.mutation.symmetric;
        if p <= 0.0 {
            return Ok(None);
        }
        let found = twin::find(doc, self.view, self.graph, self.space, self.element(node))?;
        Ok(found.filter(|_| rng.random::<f64>() < p))
    }

    fn perturb_body(&mut self, doc: &mut Document, node: usize, rng: &mut impl Rng) -> Result<()> {
        let sigma = self.space.mutation.pert_sigma;
        let b = self.space.bounds.clone();
        let noise = Noise { view: self.view, bounds: &b, sigma, shift: self.space.limb.off_centre > 0.0 };
        let body = self.element(node);
        let mut moved_ends = Vec::new();
        let mut geom_done = false;
        let mut joint_names = Vec::new();
        let parts: Vec<(ElementId, String)> =
            doc.get(body).elements().iter().map(|e| (e.id(), e.tag().to_string())).collect();
        for (id, tag) in parts {
            match tag.as_str() {
                "geom" if !geom_done => {
                    geom_done = GeomInfo::read(self.view, doc.get(id))?.shape != Shape::Other;
                    moved_ends = noise.geom(doc, id, rng)?;
                }
                "joint" => {
                    noise.range(doc, id, rng)?;
                    joint_names.extend(doc.get(id).attr("name").map(str::to_string));
                }
                _ => {}
            }
        }
        for (old, new) in moved_ends {
            move_children_at(doc, self.view, body, &old, &new)?;
        }
        self.slide(doc, node, rng)?;
        self.turn(doc, node, rng)?;
        for &(attr, _) in schema::STRENGTH {
            let bounds = if attr == "gear" { b.gear } else { b.kp };
            if let Some(bounds) = bounds {
                perturb_strength(doc, &joint_names, attr, bounds, sigma, rng);
            }
        }
        Ok(())
    }
}

impl Ctx<'_> {
    /// Pert-Graph's noise on where a limb sits on its parent's surface (a child of the root, or
    /// any limb in a space that attaches on surfaces): it slides along the parent's main axis by
    /// a Gaussian step of 2σ of the half-length, staying on the surface if it was on it. Without
    /// it a limb's place is drawn once, at birth, and the search cannot move a hip.
    fn slide(&self, doc: &mut Document, node: usize, rng: &mut impl Rng) -> Result<()> {
        let body = self.element(node);
        let Some(parent) = doc.get(body).parent().filter(|p| p.tag() == "body") else { return Ok(()) };
        let on_root = self.graph.nodes.iter().any(|n| n.kind == NodeKind::Root && n.element == parent.id());
        if !on_root && self.space.limb.attach == Attach::Tip {
            return Ok(());
        }
        let Some(g) = GeomInfo::primary(self.view, parent)?.filter(|g| g.shape != Shape::Other) else { return Ok(()) };
        let pos = body_pos(doc.get(body));
        let axis = g.main_axis();
        let half = g.extents[g.main_index()].max(1e-9);
        let along = (pos - g.pos).dot(&axis);
        let across = pos - g.pos - axis * along;
        let t = along / half;
        let t_new = (t + 2.0 * self.space.mutation.pert_sigma * gauss(rng)).clamp(-1.0, 1.0);
        let on_surface = |t: f64| g.surface_at(t, &across).map(|(p, _)| p);
        let new_pos = match (on_surface(t.clamp(-1.0, 1.0)), on_surface(t_new)) {
            (Some(old), Some(new)) if (old - pos).norm() < 1e-3 + 0.05 * g.extents[0] => new,
            _ => pos + axis * ((t_new - t) * half),
        };
        doc.set_attr(body, "pos", fmt_nums(new_pos.as_slice()));
        Ok(())
    }

    /// Pert-Graph's noise on a limb's direction: its frame turns about its joint (its first
    /// joint's `pos`, the origin for the limbs nge grows) by a Gaussian angle of σ radians, about
    /// the plane's normal in a planar space, else about a random axis; everything in it (geoms,
    /// joints, child limbs) turns along. A body oriented by `euler`, `axisangle`, `xyaxes` or
    /// `zaxis` is left as it is.
    fn turn(&self, doc: &mut Document, node: usize, rng: &mut impl Rng) -> Result<()> {
        let body = self.element(node);
        let e = doc.get(body);
        if ["euler", "axisangle", "xyaxes", "zaxis"].iter().any(|a| e.attr(a).is_some()) {
            return Ok(());
        }
        let q = match e.attr("quat").map(super::view::parse_nums) {
            Some(Ok(q)) if q.len() == 4 => Quaternion::new(q[0], q[1], q[2], q[3]),
            Some(_) => return Ok(()),
            None => Quaternion::identity(),
        };
        let Some(q) = UnitQuaternion::try_new(q, 1e-9) else { return Ok(()) };
        let axis = if self.space.limb.planar { Vector3::y() } else { direction(false, rng) };
        let angle = self.space.mutation.pert_sigma * gauss(rng);
        let turned = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle) * q;
        let c = turned.coords;
        let pivot = joint_place(self.view, doc.get(body))?;
        if pivot.norm() > 0.0 {
            // The joint stays where it was in the parent's frame: pos + q·j = pos' + q'·j.
            let pos = body_pos(doc.get(body)) + q * pivot - turned * pivot;
            doc.set_attr(body, "pos", fmt_nums(pos.as_slice()));
        }
        doc.set_attr(body, "quat", fmt_nums(&[c.w, c.x, c.y, c.z]));
        Ok(())
    }
}

/// The child bodies of `body` past the point `cut` along `axis`, taken out of the document with
/// their `pos` expressed from the cut (their new parent's place).
fn beyond_cut(doc: &mut Document, body: ElementId, cut: &Vector3<f64>, axis: &Vector3<f64>) -> Vec<Element> {
    let past = |c: &ElementRef| c.tag() == "body" && (body_pos(*c) - cut).dot(axis) > 0.0;
    let moved: Vec<(ElementId, Vector3<f64>)> =
        doc.get(body).elements().into_iter().filter(past).map(|c| (c.id(), body_pos(c) - cut)).collect();
    let trees = moved
        .iter()
        .map(|&(id, pos)| {
            doc.set_attr(id, "pos", fmt_nums(pos.as_slice()));
            doc.extract(id)
        })
        .collect();
    moved.into_iter().for_each(|(id, _)| doc.remove(id));
    trees
}

/// A body's `pos` (zero when absent or unreadable).
fn body_pos(e: ElementRef) -> Vector3<f64> {
    let p = e.attr("pos").and_then(|p| super::view::parse_nums(p).ok()).filter(|p| p.len() >= 3);
    p.map_or_else(Vector3::zeros, |p| Vector3::new(p[0], p[1], p[2]))
}

/// Names of the bodies in a sub-tree, in `descendants` order (the same for a tree and its copy).
fn body_names(e: ElementRef) -> Vec<String> {
    e.descendants().iter().filter(|e| e.tag() == "body").filter_map(|e| e.attr("name")).map(str::to_string).collect()
}

/// Old and new names of renamed elements, by kind (MuJoCo names are unique per kind only).
type Renames = Vec<(refs::Kind, String, String)>;

fn renamed(renames: &Renames, kind: refs::Kind, old: &str) -> Option<String> {
    renames.iter().find(|(k, o, _)| *k == kind && o == old).map(|(_, _, n)| n.clone())
}

/// Gives every named element of a copied sub-tree a fresh name; returns what was renamed.
fn rename_subtree(doc: &mut Document, copy: ElementId, names: &mut Names) -> Renames {
    let mut map = Vec::new();
    let elements: Vec<(ElementId, String, Option<String>)> = doc
        .get(copy)
        .descendants()
        .iter()
        .map(|e| (e.id(), e.tag().to_string(), e.attr("name").map(str::to_string)))
        .collect();
    for (id, tag, name) in elements {
        match name {
            // A copied body the author left unnamed gets a name, so that what was added can be
            // reported.
            None if tag == "body" => doc.set_attr(id, "name", names.fresh("body")),
            None => {}
            Some(old) => {
                let new = names.fresh(&old);
                doc.set_attr(id, "name", new.clone());
                if let Some(kind) = refs::Kind::of_tag(&tag) {
                    map.push((kind, old, new));
                }
            }
        }
    }
    map
}

/// Each fixed or spatial tendon that spans only copied joints and sites gets a twin spanning the
/// copies (so a tendon-driven limb keeps its drive); returns the tendons' renames.
fn duplicate_tendons(doc: &mut Document, renames: &Renames, names: &mut Names) -> Renames {
    let mut out = Vec::new();
    let tendons = doc.section_items("tendon").into_iter().filter(|t| matches!(t.tag(), "fixed" | "spatial"));
    let tendons: Vec<(ElementId, String)> =
        tendons.filter_map(|t| Some((t.id(), t.attr("name")?.to_string()))).collect();
    for (t, old) in tendons {
        let Some(edits) = twin_parts(doc.get(t), renames) else { continue };
        let parent = doc.get(t).parent().map(|p| p.id()).unwrap_or(t);
        let twin = doc.copy(t, parent);
        let parts: Vec<ElementId> = doc.get(twin).elements().iter().map(|p| p.id()).collect();
        for (i, attr, new) in edits {
            doc.set_attr(parts[i], attr, new);
        }
        let new = names.fresh(&old);
        doc.set_attr(twin, "name", new.clone());
        out.push((refs::Kind::Tendon, old, new));
    }
    out
}

/// The renamed references of a tendon's parts (part index, attribute, new name) when every part
/// refers to copied elements (a wrapping geom and its side site outside the copy may stay shared).
fn twin_parts(t: ElementRef, renames: &Renames) -> Option<Vec<(usize, &'static str, String)>> {
    let mut edits = Vec::new();
    for (i, part) in t.elements().into_iter().enumerate() {
        for attr in ["joint", "site", "geom", "sidesite"] {
            let Some(v) = part.attr(attr) else { continue };
            let kind = schema::reference("tendon", part, attr)?;
            match renamed(renames, kind, v) {
                Some(new) => edits.push((i, attr, new)),
                None if part.tag() == "geom" => {}
                None => return None,
            }
        }
    }
    (!edits.is_empty()).then_some(edits)
}

/// Each actuator of a copied joint, site, body or tendon gets a twin driving the copy.
fn duplicate_actuators(doc: &mut Document, renames: &Renames, names: &mut Names) {
    let mut twins = Vec::new();
    for a in doc.section_items("actuator") {
        let target = schema::TRANSMISSION.iter().find_map(|&t| a.attr(t).map(|v| (t, v)));
        let Some((attr, v)) = target else { continue };
        let Some(new) = schema::reference("actuator", a, attr).and_then(|kind| renamed(renames, kind, v)) else {
            continue;
        };
        twins.push((a.id(), attr, new, a.attr("name").map(str::to_string)));
    }
    for (a, attr, new, name) in twins {
        let parent = doc.get(a).parent().map(|p| p.id()).unwrap_or(a);
        let twin = doc.copy(a, parent);
        doc.set_attr(twin, attr, new);
        if let Some(n) = name {
            doc.set_attr(twin, "name", names.fresh(&n));
        }
    }
}

/// Reflection matrix about the plane through the origin with unit normal `n`.
pub(super) fn reflection(n: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::identity() - 2.0 * n * n.transpose()
}

/// The orientation `M R M` (a proper rotation) for a reflection `M` with normal `n`.
pub fn mirror_quat(q: &UnitQuaternion<f64>, n: &Vector3<f64>) -> UnitQuaternion<f64> {
    let u = q.imag();
    let u2 = -u + 2.0 * u.dot(n) * n;
    UnitQuaternion::from_quaternion(Quaternion::from_parts(q.w, u2))
}

/// Reflects every frame of a copied sub-tree in its parent's coordinates, reading each element's
/// original through the view: what reflects how is [`schema::MIRROR`]'s.
fn mirror_subtree(doc: &mut Document, copy: ElementId, view: &View, n: &Vector3<f64>) -> Result<()> {
    let m = reflection(n);
    let pairs: Vec<(ElementId, ElementId)> =
        doc.get(copy).descendants().iter().filter_map(|c| Some((c.id(), c.origin()?))).collect();
    for (c, o) in pairs {
        for (attr, value) in mirror_element(doc.get(o), view, &m, n)? {
            match value {
                Some(v) => doc.set_attr(c, attr, v),
                None => drop(doc.remove_attr(c, attr)),
            }
        }
    }
    Ok(())
}

/// The attribute edits that mirror one element (`None`: remove the attribute).
pub(super) fn mirror_element(
    o: ElementRef,
    view: &View,
    m: &Matrix3<f64>,
    n: &Vector3<f64>,
) -> Result<Vec<(&'static str, Option<String>)>> {
    let point = |v: &[f64], i: usize| m * Vector3::new(v[i], v[i + 1], v[i + 2]);
    let mut edits = Vec::new();
    for &(attr, rule, _) in schema::MIRROR.iter().filter(|(_, _, tags)| tags.contains(&o.tag())) {
        if rule == Mirror::Orientation {
            if schema::ORIENTATION.iter().any(|a| view.get(o, a).is_some()) {
                let q = mirror_quat(&view.orientation(o)?, n);
                edits.extend(schema::ORIENTATION.iter().map(|&a| (a, None)));
                edits.push((attr, Some(fmt_nums(&[q.w, q.i, q.j, q.k]))));
            }
            continue;
        }
        let Some(v) = view.nums(o, attr)? else { continue };
        let value = match rule {
            Mirror::Vector if v.len() >= 3 => fmt_nums(point(&v, 0).as_slice()),
            Mirror::Segment if v.len() >= 6 => {
                let (a, b) = (point(&v, 0), point(&v, 3));
                fmt_nums(&[a.x, a.y, a.z, b.x, b.y, b.z])
            }
            Mirror::Axis if v.len() >= 3 => {
                let slide = view.get(o, "type") == Some("slide");
                let axis = point(&v, 0);
                fmt_nums((if slide { axis } else { -axis }).as_slice())
            }
            Mirror::Inertia if v.len() >= 6 => {
                let i = Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]);
                let r = m * i * m;
                fmt_nums(&[r[(0, 0)], r[(1, 1)], r[(2, 2)], r[(0, 1)], r[(0, 2)], r[(1, 2)]])
            }
            _ => continue,
        };
        edits.push((attr, Some(value)));
    }
    Ok(edits)
}

/// How far off its rest pose an off-centre hinge's centre goes, as a share of its width: a
/// twentieth of the range stays on the rest pose's near side, so it never turns into a stop.
const OFF_CENTRE: f64 = 0.45;

fn noisy(x: f64, sigma: f64, b: [f64; 2], rng: &mut impl Rng) -> f64 {
    (x * (sigma * gauss(rng)).exp()).clamp(b[0], b[1])
}

/// Pert-Graph's noise: the view to read attributes through, the bounds to clip to, the scale,
/// and whether a two-sided hinge's centre moves too (the space's `off_centre` above 0).
struct Noise<'a> {
    view: &'a View,
    bounds: &'a super::space::Bounds,
    sigma: f64,
    shift: bool,
}

impl Noise<'_> {
    /// Perturbs a geom's sizes; returns the (old, new) places of the ends that may have moved,
    /// where child limbs attached there move with them.
    fn geom(&self, doc: &mut Document, id: ElementId, rng: &mut impl Rng) -> Result<Vec<(Vector3<f64>, Vector3<f64>)>> {
        let (view, b, sigma) = (self.view, self.bounds, self.sigma);
        let e = doc.get(id);
        let g = GeomInfo::read(view, e)?;
        let size = view.nums(e, "size")?.unwrap_or_default();
        let s = |i: usize| size.get(i).copied().unwrap_or(0.0);
        let fromto = view.nums(e, "fromto")?.filter(|f| f.len() >= 6);
        let has_fromto = view.get(e, "fromto").is_some();
        match g.shape {
            Shape::Capsule | Shape::Cylinder => {
                let r = noisy(s(0).max(b.radius[0]), sigma, b.radius, rng);
                let h_old = g.limb_length();
                let h = noisy(h_old.max(b.length[0]), sigma, b.length, rng);
                if let Some(ft) = fromto {
                    let a = Vector3::new(ft[0], ft[1], ft[2]);
                    let end = Vector3::new(ft[3], ft[4], ft[5]);
                    let new_end = a + (end - a) * (h / h_old.max(1e-9));
                    doc.set_attr(id, "fromto", fmt_nums(&[a.x, a.y, a.z, new_end.x, new_end.y, new_end.z]));
                    doc.set_attr(id, "size", fmt_num(r));
                    return Ok(vec![(end, new_end)]);
                }
                // A capsule written as `pos` and `size` (gymnasium's and dm_control's limbs):
                // its ends scale about its joint's place on its axis, so its length is joint to
                // joint (a thigh hinged at one end keeps that end, a foot hinged a third of the
                // way along keeps its proportions).
                let axis = g.main_axis();
                let joint = doc.get(id).parent().map_or(Ok(Vector3::zeros()), |b| joint_place(view, b))?;
                let pivot = g.pos + axis * (joint - g.pos).dot(&axis);
                let scale = h / h_old.max(1e-9);
                let ends = [g.pos + axis * h_old, g.pos - axis * h_old];
                doc.set_attr(id, "size", fmt_nums(&[r, h]));
                doc.set_attr(id, "pos", fmt_nums((pivot + (g.pos - pivot) * scale).as_slice()));
                Ok(ends.iter().map(|&e| (e, pivot + (e - pivot) * scale)).collect())
            }
            Shape::Sphere => {
                doc.set_attr(id, "size", fmt_num(noisy(s(0), sigma, b.radius, rng)));
                Ok(Vec::new())
            }
            Shape::Ellipsoid | Shape::Box => {
                let main = g.main_index();
                let mut ext = g.extents;
                for (i, x) in ext.iter_mut().enumerate() {
                    *x = noisy(*x, sigma, if i == main { b.length } else { b.radius }, rng);
                }
                if has_fromto {
                    return Ok(Vec::new());
                }
                let old_tip = g.tip();
                let scale = ext[main] / g.extents[main].max(1e-9);
                let center = g.pos * scale;
                doc.set_attr(id, "size", fmt_nums(&ext));
                doc.set_attr(id, "pos", fmt_nums(center.as_slice()));
                let new_tip = center + (old_tip - g.pos) * scale;
                Ok(vec![(old_tip, new_tip)])
            }
            Shape::Other => Ok(Vec::new()),
        }
    }

    /// Perturbs a hinge's range width: around its centre (which itself moves by σ × the width
    /// when `shift`), or, for a hinge that stops at the direction it was built in (an end at 0, a
    /// knee's), keeping that stop; a range that held the rest pose keeps holding it.
    fn range(&self, doc: &mut Document, id: ElementId, rng: &mut impl Rng) -> Result<()> {
        let (view, b, sigma) = (self.view, self.bounds, self.sigma);
        let e = doc.get(id);
        if view.get(e, "type").unwrap_or("hinge") != "hinge" {
            return Ok(());
        }
        let Some(r) = view.nums(e, "range")?.filter(|r| r.len() >= 2 && r[1] > r[0]) else { return Ok(()) };
        let to_deg = |x: f64| if view.compiler.degrees { x } else { x.to_degrees() };
        let from_deg = |x: f64| if view.compiler.degrees { x } else { x.to_radians() };
        let width = from_deg(noisy(to_deg(r[1] - r[0]), sigma, b.joint_range_deg, rng));
        let stop = 1e-9 * (r[1] - r[0]);
        let range = if r[0].abs() <= stop {
            [r[0], r[0] + width]
        } else if r[1].abs() <= stop {
            [r[1] - width, r[1]]
        } else {
            let held = r[0] <= 0.0 && 0.0 <= r[1];
            let center = self.centre((r[0] + r[1]) / 2.0, width, held, rng);
            keep_rest([center - width / 2.0, center + width / 2.0], held)
        };
        doc.set_attr(id, "range", fmt_nums(&range));
        Ok(())
    }

    /// A two-sided range's centre, moved by σ × its width when `shift` and it holds the rest
    /// pose, within [`OFF_CENTRE`] of the width from it.
    fn centre(&self, center: f64, width: f64, held: bool, rng: &mut impl Rng) -> f64 {
        if !(self.shift && held) {
            return center;
        }
        let most = OFF_CENTRE * width;
        (center + self.sigma * width * gauss(rng)).clamp(-most, most)
    }
}

/// A range that held the rest pose (0) still holds it: narrowed past it, it moves until 0 is its
/// nearer end (else the robot would start outside its own joint limit).
fn keep_rest(r: [f64; 2], held: bool) -> [f64; 2] {
    if !held || (r[0] <= 0.0 && 0.0 <= r[1]) {
        r
    } else if r[0] > 0.0 {
        [0.0, r[1] - r[0]]
    } else {
        [r[0] - r[1], 0.0]
    }
}

/// Child bodies attached (by their joint, else their origin) at a geom's end that moved from
/// `old` to `new` move with it.
fn move_children_at(
    doc: &mut Document,
    view: &View,
    body: ElementId,
    old: &Vector3<f64>,
    new: &Vector3<f64>,
) -> Result<()> {
    let at_tip = |p: &Vector3<f64>| (p - old).norm() < 1e-4 + 1e-3 * old.norm();
    let mut moved = Vec::new();
    for c in doc.get(body).elements().into_iter().filter(|c| c.tag() == "body") {
        if at_tip(&attachment(view, c)?) {
            moved.push((c.id(), body_pos(c) + (new - old)));
        }
    }
    for (c, pos) in moved {
        doc.set_attr(c, "pos", fmt_nums(pos.as_slice()));
    }
    Ok(())
}

/// Where a child body turns on its parent, in the parent's frame: its joint's place.
fn attachment(view: &View, child: ElementRef) -> Result<Vector3<f64>> {
    Ok(body_pos(child) + view.orientation(child)? * joint_place(view, child)?)
}

/// Where a body turns, in its own frame: its first joint's `pos` (a gymnasium shin's knee sits at
/// its top, away from its origin), the origin without a joint and for the limbs nge grows.
fn joint_place(view: &View, body: ElementRef) -> Result<Vector3<f64>> {
    match body.elements().into_iter().find(|e| e.tag() == "joint") {
        Some(j) => view.pos(j),
        None => Ok(Vector3::zeros()),
    }
}

/// Multiplicative noise on an actuator strength attribute ([`schema::STRENGTH`]) of the
/// actuators driving `joints`, clipped to the bounds; the sign is kept.
fn perturb_strength(
    doc: &mut Document,
    joints: &[String],
    attr: &str,
    bounds: [f64; 2],
    sigma: f64,
    rng: &mut impl Rng,
) {
    let driving = |a: &ElementRef| a.attr("joint").is_some_and(|j| joints.iter().any(|n| n == j));
    let acts: Vec<(ElementId, Option<f64>)> = doc
        .section_items("actuator")
        .into_iter()
        .filter(|a| driving(a) && schema::strength_applies(a.tag(), attr))
        .map(|a| (a.id(), a.attr(attr).and_then(|g| super::view::parse_nums(g).ok()).and_then(|g| g.first().copied())))
        .collect();
    for (a, value) in acts {
        match value {
            Some(v) => {
                let sign = if v < 0.0 { -1.0 } else { 1.0 };
                doc.set_attr(a, attr, fmt_num(sign * noisy(v.abs(), sigma, bounds, rng)));
            }
            // MuJoCo's default gear is 1; an unset kp stays the class's.
            None if attr == "gear" => doc.set_attr(a, "gear", fmt_num(noisy(1.0, sigma, bounds, rng))),
            None => {}
        }
    }
}
