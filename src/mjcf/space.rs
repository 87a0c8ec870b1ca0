//! The design space a species lives in: the limb primitive new bodies are built from, attribute
//! bounds, body-count limits, the symmetry plane used by mirroring, and the mutation mix. Templates
//! ship one as `design.toml`; for an imported robot it is inferred from the robot's own limbs.

use super::doc::{Document, Element, ElementRef};
use super::error::{MjcfError, Result};
use super::geom::{GeomInfo, Shape};
use super::graph::{BodyGraph, NodeKind, RootKind};
use super::view::View;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Where a new limb attaches to its parent body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Attach {
    /// A random point on the parent geom's surface.
    Surface,
    /// The far end of the parent geom (the root still uses its surface).
    Tip,
}

/// The actuator new joints get: a tag and attributes (without `name` and `joint`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuatorSpec {
    /// `motor`, `position`, `general`, ...
    pub tag: String,
    /// Attributes, e.g. `ctrlrange = "-1 1"`.
    #[serde(default)]
    pub attrs: BTreeMap<String, String>,
}

impl ActuatorSpec {
    /// The actuator element for a joint.
    pub fn element(&self, name: &str, joint: &str) -> Element {
        let mut e = Element::new(&self.tag).with("name", name).with("joint", joint);
        for (k, v) in &self.attrs {
            e.set_attr(k, v.clone());
        }
        e
    }
}

/// What a new body is made of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Limb {
    /// Geom type of the limb (capsule, ellipsoid, ...).
    pub geom: String,
    /// One hinge per axis, in the limb's body frame.
    pub joint_axes: Vec<[f64; 3]>,
    /// Directions stay in the x-z plane and hinges turn about y (a 2D robot).
    #[serde(default)]
    pub planar: bool,
    /// Where limbs attach.
    pub attach: Attach,
    /// Chance that a limb grown on the root is born under it, pointing down (the −z of the
    /// world, read in the root's frame): legs for a body that stands in gravity, where a limb
    /// born on the side or on top can only wave. 0: every side alike (the fish, imported robots).
    #[serde(default)]
    pub down: f64,
    /// Most segments a leg born under the root has (drawn 1 to this many, each on the last one's
    /// tip, continuing it: thigh, shin, ...); 1 or absent: one body per leg.
    #[serde(default = "one")]
    pub leg_segments: usize,
    /// Chance that a limb grown on another limb (a knee, an ankle) gets hinges that stop at the
    /// direction it was born in and fold one way only, as the knees of hand-made walkers do
    /// (range 0 to w, or −w to 0): a straight leg then rests against its stop instead of folding
    /// both ways. 0 or absent: every hinge centred on the direction it was born in.
    #[serde(default)]
    pub one_sided: f64,
    /// Chance that a new hinge that is not one-sided is born off its centre, its rest pose (the
    /// direction the limb was born in) drawn anywhere within its range: a hip that swings mostly
    /// one way, as the hand walker's (−100° to 20°) and every public 2D walker's do, where a centred
    /// hip swings half its width each way. With it above 0, Pert-Graph also moves a two-sided
    /// range's centre by a Gaussian step of σ × its width, the rest pose kept inside. 0 or absent:
    /// every such hinge centred, and Pert-Graph changes widths only.
    #[serde(default)]
    pub off_centre: f64,
    /// Chance that Add-Node, on a robot with a limb it can cut (a capsule or cylinder written as
    /// `fromto`), splits one instead of growing a new limb: the limb is cut at 35–65% of its
    /// length and its far part put on a new hinge with its actuator, so the body keeps its shape
    /// and mass and gains a knee (a thigh and a shin where there was one stiff leg). A knee grown
    /// as a new segment at a leg's tip changes the body's shape too, and starts from about half its
    /// parent's return. 0 or absent: every Add-Node grows a new limb.
    #[serde(default)]
    pub split: f64,
    /// Chance that a leg born under the root ends in a foot: one more limb on its last segment's
    /// tip, turned a right angle forward or back (either way in the plane, about a random axis
    /// across the leg otherwise), in the shorter half of the length bounds, on a hinge that
    /// swings both ways, as the hand walker's shin carries its foot (0.2 m on a 90° ankle).
    /// 0 or absent: legs end in their last segment, and a foot is born only by chance, as a limb
    /// grown on a tip whose turn is drawn near `tip_turn_deg`, on a knee's one-sided hinge.
    #[serde(default)]
    pub foot: f64,
    /// Largest angle, in degrees, by which a limb born on another limb's tip turns away from
    /// that limb's axis, drawn uniformly (either way in a planar space, about a random
    /// perpendicular axis otherwise): 90 lets a foot or a bent knee be born, as hand-made
    /// walkers have them. 0 or absent: the axis spread by a random direction, within about 44°,
    /// and a right angle is then reached only by many small Pert-Graph turns.
    #[serde(default)]
    pub tip_turn_deg: f64,
    /// Most limbs one limb (not the root) carries: 1 keeps every leg a chain (thigh, shin, foot),
    /// as hand-made walkers' legs are, where a search otherwise forks a thigh into two or three
    /// shins; Add-Node and Add-Graph then grow only on limbs with room. 0 or absent: any number.
    #[serde(default)]
    pub max_children: usize,
    /// Most limbs from the root to a leg's end (a limb on the root is 1 deep): 3 holds the hand
    /// walker's thigh, shin and foot, where a search otherwise stacks five segments into a stilt
    /// that holds the torso metres up; Add-Node, Add-Graph and a split grow only within it.
    /// 0 or absent: any depth.
    #[serde(default)]
    pub max_depth: usize,
    /// Extra geom attributes (density, rgba, contype, ...).
    #[serde(default)]
    pub geom_attrs: BTreeMap<String, String>,
    /// Extra joint attributes (damping, armature, ...).
    #[serde(default)]
    pub joint_attrs: BTreeMap<String, String>,
    /// The actuator each new joint gets.
    pub actuator: ActuatorSpec,
}

/// Bounds of the attributes mutations sample and perturb.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    /// Limb radius (capsule radius; ellipsoid minor half-axes), metres.
    pub radius: [f64; 2],
    /// Limb half-length along its axis, metres.
    pub length: [f64; 2],
    /// Full width of a hinge's range, degrees.
    pub joint_range_deg: [f64; 2],
    /// The hinge widths of `nge finetune` in this space, in place of `joint_range_deg`: a bound
    /// wide enough to grow good hinges from scratch lets a fine-tuning widen a hand design's
    /// (the walker's template: 90–150° to grow, 30–120° to fine-tune). Absent: the same bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finetune_joint_range_deg: Option<[f64; 2]>,
    /// Actuator gear; `None` leaves the actuator's gear alone.
    #[serde(default)]
    pub gear: Option<[f64; 2]>,
    /// Position-servo gain `kp` (the strength of `<position>` actuators); `None` leaves it alone.
    #[serde(default)]
    pub kp: Option<[f64; 2]>,
}

/// Probabilities of the four operators (normalized when sampled).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MutationMix {
    /// Add-Node.
    pub add_node: f64,
    /// Add-Graph.
    pub add_graph: f64,
    /// Del-Graph.
    pub del_graph: f64,
    /// Pert-Graph.
    pub pert_graph: f64,
    /// Probability that Add-Graph mirrors the copy.
    pub mirror: f64,
    /// Relative standard deviation of Pert-Graph's noise.
    pub pert_sigma: f64,
    /// Pert-Graph's σ for `nge finetune` in this space under the fast preset, in place of the
    /// preset's 0.05 (a robot that gains by reshaping, as the fish, fine-tunes better with larger
    /// steps). Absent: the preset's; `--pert-sigma` overrides both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finetune_pert_sigma: Option<f64>,
    /// Probability that Pert-Graph, on a limb with a mirror twin (a sibling that is its exact
    /// mirror image, as a hand biped's legs or an Add-Graph mirrored copy), changes the twin
    /// alike, and that Del-Graph removes the twin with it (when enough bodies stay), so that a
    /// symmetric robot stays symmetric (0: each limb on its own, the paper's).
    #[serde(default)]
    pub symmetric: f64,
    /// Probability that Add-Node grows a new limb as a pair: the limb and its mirror image (in a
    /// planar space, its copy beside it), on the root itself (two legs at one hip), or, on a limb
    /// that has a mirror twin, one on the limb and one on its twin (a foot on each leg). A limb
    /// grown on a limb without a twin stays single (0: every limb single, the paper's).
    #[serde(default)]
    pub pair: f64,
}

impl Default for MutationMix {
    fn default() -> Self {
        MutationMix {
            add_node: 0.1,
            add_graph: 0.1,
            del_graph: 0.2,
            pert_graph: 0.6,
            mirror: 0.5,
            pert_sigma: 0.1,
            finetune_pert_sigma: None,
            symmetric: 0.0,
            pair: 0.0,
        }
    }
}

/// A design space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignSpace {
    /// The limb primitive.
    pub limb: Limb,
    /// Attribute bounds.
    pub bounds: Bounds,
    /// Fewest bodies (the root counts).
    pub min_bodies: usize,
    /// Most bodies (the root counts).
    pub max_bodies: usize,
    /// Normal of the symmetry plane, in the root body's frame.
    pub symmetry_normal: [f64; 3],
    /// Operator probabilities.
    #[serde(default)]
    pub mutation: MutationMix,
}

impl DesignSpace {
    /// This space as `nge finetune` uses it: hinge widths from `finetune_joint_range_deg` when
    /// the space names one.
    pub fn for_finetuning(mut self) -> Self {
        if let Some(r) = self.bounds.finetune_joint_range_deg {
            self.bounds.joint_range_deg = r;
        }
        self
    }

    /// Reads a `design.toml`.
    pub fn load(path: &Path) -> Result<DesignSpace> {
        let text = std::fs::read_to_string(path).map_err(|cause| MjcfError::Io { path: path.to_path_buf(), cause })?;
        let space: DesignSpace = toml::from_str(&text)
            .map_err(|e| MjcfError::DesignSpace { path: path.to_path_buf(), message: e.to_string() })?;
        space.check().map_err(|message| MjcfError::DesignSpace { path: path.to_path_buf(), message })?;
        Ok(space)
    }

    /// Checks that bounds are ordered and positive, chances are probabilities and σ is in 0..=1.
    pub fn check(&self) -> std::result::Result<(), String> {
        let ordered = |name: &str, b: [f64; 2]| {
            if b[0].is_finite() && b[1].is_finite() && 0.0 < b[0] && b[0] <= b[1] {
                Ok(())
            } else {
                Err(format!("{name} bounds {b:?} must be positive and ordered"))
            }
        };
        ordered("radius", self.bounds.radius)?;
        ordered("length", self.bounds.length)?;
        ordered("joint_range_deg", self.bounds.joint_range_deg)?;
        if let Some(r) = self.bounds.finetune_joint_range_deg {
            ordered("finetune_joint_range_deg", r)?;
        }
        if let Some(g) = self.bounds.gear {
            ordered("gear", g)?;
        }
        if let Some(k) = self.bounds.kp {
            ordered("kp", k)?;
        }
        let chances = [
            ("limb.down", self.limb.down),
            ("limb.one_sided", self.limb.one_sided),
            ("limb.off_centre", self.limb.off_centre),
            ("limb.split", self.limb.split),
            ("limb.foot", self.limb.foot),
            ("mutation.mirror", self.mutation.mirror),
            ("mutation.symmetric", self.mutation.symmetric),
            ("mutation.pair", self.mutation.pair),
        ];
        if let Some((name, p)) = chances.into_iter().find(|(_, p)| !(0.0..=1.0).contains(p)) {
            return Err(format!("{name} {p} must be a probability in 0..=1"));
        }
        let sigmas = [
            ("mutation.pert_sigma", Some(self.mutation.pert_sigma)),
            ("mutation.finetune_pert_sigma", self.mutation.finetune_pert_sigma),
        ];
        let mut given = sigmas.into_iter().filter_map(|(name, s)| Some((name, s?)));
        if let Some((name, s)) = given.find(|(_, s)| !(0.0..=1.0).contains(s)) {
            return Err(format!("{name} {s} must be in 0..=1"));
        }
        if !(0.0..=180.0).contains(&self.limb.tip_turn_deg) {
            return Err(format!("limb.tip_turn_deg {} must be an angle in 0..=180", self.limb.tip_turn_deg));
        }
        if self.limb.leg_segments < 1 {
            return Err("limb.leg_segments must be at least 1".into());
        }
        if self.min_bodies < 1 || self.min_bodies > self.max_bodies {
            return Err(format!("min_bodies {} / max_bodies {} are not ordered", self.min_bodies, self.max_bodies));
        }
        if Vector3::from(self.symmetry_normal).norm() < 1e-9 {
            return Err("symmetry_normal has zero length".into());
        }
        Ok(())
    }

    /// The symmetry plane's unit normal (root frame).
    pub fn normal(&self) -> Vector3<f64> {
        Vector3::from(self.symmetry_normal).normalize()
    }

    /// Infers a design space from a robot's own limbs: their shape, 0.5x-2x their sizes, the
    /// joints and actuator of its first actuated limb, its planarity and its best symmetry plane.
    pub fn infer(doc: &Document, view: &View, graph: &BodyGraph) -> Result<DesignSpace> {
        let limbs: Vec<GeomInfo> = limb_geoms(doc, view, graph)?.into_iter().map(|(_, g)| g).collect();
        let root = root_geom(doc, view, graph)?;
        let shape = most_common_shape(&limbs).unwrap_or(Shape::Capsule);
        // Without limbs to learn from, new limbs are sized by the root: at most as thick and as
        // long as it is (never a 0.3 m limb on a 4 cm head).
        let (thick, long) = root.as_ref().map_or((0.05, 0.15), |g| {
            let e = g.extents;
            (e.iter().copied().fold(f64::MAX, f64::min).max(1e-3), e.iter().copied().fold(0.0, f64::max).max(1e-3))
        });
        let span = |xs: Vec<f64>, default: [f64; 2]| match (
            xs.iter().copied().reduce(f64::min),
            xs.iter().copied().reduce(f64::max),
        ) {
            (Some(lo), Some(hi)) if lo > 0.0 => [lo * 0.5, hi * 2.0],
            _ => default,
        };
        let radius = span(limbs.iter().flat_map(GeomInfo::limb_radii).collect(), [0.25 * thick, thick]);
        let length = span(limbs.iter().map(GeomInfo::limb_length).collect(), [0.25 * long, long]);
        let planar = graph.root_kind == RootKind::Planar;
        let (joint_axes, actuator, range, gear, kp) = joint_prototype(doc, view, graph, planar)?;
        // Without actuators to learn from, a motor's gear lifts about a limb's own weight.
        let gear = gear.or_else(|| {
            (actuator.tag == "motor").then(|| {
                let m = limbs.iter().chain(root.iter()).map(|g| g.mass).sum::<f64>().max(1e-6);
                let torque = m * 9.81 * long;
                [0.5 * torque, 2.0 * torque]
            })
        });
        let n = graph.body_count();
        let space = DesignSpace {
            limb: Limb {
                geom: shape.name().to_string(),
                joint_axes,
                planar,
                attach: if matches!(shape, Shape::Capsule | Shape::Cylinder) { Attach::Tip } else { Attach::Surface },
                down: 0.0,
                leg_segments: 1,
                one_sided: 0.0,
                off_centre: 0.0,
                split: 0.0,
                foot: 0.0,
                tip_turn_deg: 0.0,
                max_children: 0,
                max_depth: 0,
                geom_attrs: BTreeMap::new(),
                joint_attrs: BTreeMap::new(),
                actuator,
            },
            bounds: Bounds { radius, length, joint_range_deg: range, finetune_joint_range_deg: None, gear, kp },
            min_bodies: 1.max(n / 2),
            max_bodies: (2 * n).max(n + 4),
            symmetry_normal: symmetry_normal(doc, view, graph, planar)?,
            mutation: MutationMix::default(),
        };
        // Absurd sizes (1e308, a zero-length limb) give bounds no mutation can draw from.
        space.check().map_err(|message| MjcfError::Invalid {
            pos: doc.path.as_ref().map_or("<model>".into(), |p| p.display().to_string()),
            message: format!("cannot infer a design space from this robot's limbs: {message}"),
        })?;
        Ok(space)
    }
}

impl DesignSpace {
    /// What in a robot lies outside this design space (empty: the robot is a valid species):
    /// body count, limb shapes and sizes, hinge range widths and actuator gears.
    pub fn violations(&self, doc: &Document, view: &View, graph: &BodyGraph) -> Result<Vec<String>> {
        let mut out = Vec::new();
        let n = graph.body_count();
        if n < self.min_bodies || n > self.max_bodies {
            out.push(format!("{n} bodies, outside {}..={}", self.min_bodies, self.max_bodies));
        }
        for (id, g) in limb_geoms(doc, view, graph)? {
            if g.shape.name() != self.limb.geom {
                let name = &graph.nodes[id].name;
                out.push(format!("{name}: geom is a {}, the limb primitive a {}", g.shape.name(), self.limb.geom));
            }
        }
        for m in measure(doc, view, graph)? {
            match (&m.value, self.bounds.of(m.quantity)) {
                (None, _) => out.push(format!("{}: no actuator", m.node)),
                (Some(v), Some(b)) if !m.quantity.within(*v, b) => {
                    out.push(format!("{}: {} outside {b:?}", m.node, m.quantity.show(*v)));
                }
                _ => {}
            }
        }
        Ok(out)
    }

    /// This space widened to hold a robot: each bound and the body-count limits stretched to its
    /// own limbs, hinges and actuators where they lie outside (a user's robot in a template's
    /// space, whose Pert-Graph would otherwise clamp its limbs into the template's bounds: a
    /// 100-gear motor cut to 40). Returns the space and one line per widened bound.
    pub fn holding(mut self, doc: &Document, view: &View, graph: &BodyGraph) -> Result<(DesignSpace, Vec<String>)> {
        let mut widened = Vec::new();
        let n = graph.body_count();
        if n < self.min_bodies || n > self.max_bodies {
            let (lo, hi) = (self.min_bodies.min(n), self.max_bodies.max(n));
            widened.push(format!("bodies {}..={} to {lo}..={hi}", self.min_bodies, self.max_bodies));
            (self.min_bodies, self.max_bodies) = (lo, hi);
        }
        let measured = measure(doc, view, graph)?;
        for q in Quantity::ALL {
            let values = measured.iter().filter(|m| m.quantity == q).filter_map(|m| m.value).filter(|v| *v > 0.0);
            let (Some(b), Some((lo, hi))) = (self.bounds.of_mut(q), values.fold(None, hull)) else { continue };
            if lo < b[0] || hi > b[1] {
                let wide = [b[0].min(lo), b[1].max(hi)];
                widened.push(format!("{} {b:?} to {wide:?}", q.key()));
                *b = wide;
            }
        }
        Ok((self, widened))
    }
}

/// The smallest interval holding `acc` and `x`.
fn hull(acc: Option<(f64, f64)>, x: f64) -> Option<(f64, f64)> {
    Some(acc.map_or((x, x), |(lo, hi)| (lo.min(x), hi.max(x))))
}

/// A bounded quantity of a robot's limbs and joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Quantity {
    Length,
    Radius,
    RangeWidth,
    Gear,
    Kp,
}

impl Quantity {
    const ALL: [Quantity; 5] = [Quantity::Length, Quantity::Radius, Quantity::RangeWidth, Quantity::Gear, Quantity::Kp];

    /// Its key in `[bounds]`.
    fn key(self) -> &'static str {
        match self {
            Quantity::Length => "length",
            Quantity::Radius => "radius",
            Quantity::RangeWidth => "joint_range_deg",
            Quantity::Gear => "gear",
            Quantity::Kp => "kp",
        }
    }

    /// `v` named as a violation names it.
    fn show(self, v: f64) -> String {
        match self {
            Quantity::Length => format!("half-length {v:.4}"),
            Quantity::Radius => format!("radius {v:.4}"),
            Quantity::RangeWidth => format!("range width {v:.1} deg"),
            Quantity::Gear | Quantity::Kp => format!("{} {v}", self.key()),
        }
    }

    /// Whether `v` lies in `b`, up to rounding (range widths in degrees: 1e-6 absolute).
    fn within(self, v: f64, b: [f64; 2]) -> bool {
        match self {
            Quantity::RangeWidth => v >= b[0] - 1e-6 && v <= b[1] + 1e-6,
            _ => v >= b[0] * (1.0 - 1e-9) && v <= b[1] * (1.0 + 1e-9),
        }
    }
}

impl Bounds {
    /// The bounds of `q` (`None`: the space leaves it alone).
    fn of(&self, q: Quantity) -> Option<[f64; 2]> {
        match q {
            Quantity::Length => Some(self.length),
            Quantity::Radius => Some(self.radius),
            Quantity::RangeWidth => Some(self.joint_range_deg),
            Quantity::Gear => self.gear,
            Quantity::Kp => self.kp,
        }
    }

    fn of_mut(&mut self, q: Quantity) -> Option<&mut [f64; 2]> {
        match q {
            Quantity::Length => Some(&mut self.length),
            Quantity::Radius => Some(&mut self.radius),
            Quantity::RangeWidth => Some(&mut self.joint_range_deg),
            Quantity::Gear => self.gear.as_mut(),
            Quantity::Kp => self.kp.as_mut(),
        }
    }
}

/// One value of a robot's limb or joint, by its node's name; `None`: a joint without actuator.
struct Measured {
    node: String,
    quantity: Quantity,
    value: Option<f64>,
}

/// Every bounded value of a robot: its limbs' half-lengths and radii, its hinges' range widths
/// and its actuators' gear and `kp` where they apply (MuJoCo's default of both is 1).
fn measure(doc: &Document, view: &View, graph: &BodyGraph) -> Result<Vec<Measured>> {
    let mut out = Vec::new();
    let mut push = |node: &str, quantity, value| out.push(Measured { node: node.to_string(), quantity, value });
    for (id, g) in limb_geoms(doc, view, graph)? {
        let node = &graph.nodes[id].name;
        push(node, Quantity::Length, Some(g.limb_length()));
        g.limb_radii().into_iter().for_each(|r| push(node, Quantity::Radius, Some(r)));
    }
    let acts = doc.section_items("actuator");
    for n in graph.nodes.iter().filter(|n| n.kind == NodeKind::Joint) {
        if let Some(w) = range_width_deg(view, doc.get(n.element))? {
            push(&n.name, Quantity::RangeWidth, Some(w));
        }
        let Some(a) = graph.actuator_of(&acts, n.id) else {
            push(&n.name, Quantity::Gear, None);
            continue;
        };
        for (attr, q) in [("gear", Quantity::Gear), ("kp", Quantity::Kp)] {
            if super::schema::strength_applies(a.tag(), attr) {
                push(&n.name, q, Some(view.first(a, attr)?.unwrap_or(1.0).abs()));
            }
        }
    }
    Ok(out)
}

/// A joint's range width in degrees (`range="lo hi"` in the compiler's angle unit), if it has one.
fn range_width_deg(view: &View, joint: ElementRef) -> Result<Option<f64>> {
    let width = |r: Vec<f64>| if view.compiler.degrees { r[1] - r[0] } else { (r[1] - r[0]).to_degrees() };
    Ok(view.nums(joint, "range")?.filter(|r| r.len() >= 2).map(width))
}

/// The root body's primary geom, if any.
fn root_geom(doc: &Document, view: &View, graph: &BodyGraph) -> Result<Option<GeomInfo>> {
    GeomInfo::primary(view, doc.get(graph.nodes[0].element))
}

/// The primary geom of every non-root body that has one, with the body's node id.
fn limb_geoms(doc: &Document, view: &View, graph: &BodyGraph) -> Result<Vec<(usize, GeomInfo)>> {
    let mut out = Vec::new();
    for n in graph.nodes.iter().filter(|n| n.kind == NodeKind::Body) {
        if let Some(g) = GeomInfo::primary(view, doc.get(n.element))? {
            out.push((n.id, g));
        }
    }
    Ok(out)
}

fn most_common_shape(geoms: &[GeomInfo]) -> Option<Shape> {
    let mut counts: Vec<(Shape, usize)> = Vec::new();
    for g in geoms.iter().filter(|g| g.shape != Shape::Other) {
        match counts.iter_mut().find(|(s, _)| *s == g.shape) {
            Some(c) => c.1 += 1,
            None => counts.push((g.shape, 1)),
        }
    }
    counts.into_iter().max_by_key(|&(_, c)| c).map(|(s, _)| s)
}

type JointPrototype = (Vec<[f64; 3]>, ActuatorSpec, [f64; 2], Option<[f64; 2]>, Option<[f64; 2]>);

/// Joint axes, actuator, range width and gear bounds copied from the robot's actuated joints.
fn joint_prototype(doc: &Document, view: &View, graph: &BodyGraph, planar: bool) -> Result<JointPrototype> {
    let acts = doc.section_items("actuator");
    let mut widths = Vec::new();
    let mut gears = Vec::new();
    let mut kps = Vec::new();
    let mut axes: Option<Vec<[f64; 3]>> = None;
    let mut spec = None;
    for n in graph.nodes.iter().filter(|n| n.kind == NodeKind::Joint) {
        let j = doc.get(n.element);
        if let Some(w) = range_width_deg(view, j)?.filter(|&w| w > 0.0) {
            widths.push(w);
        }
        if axes.is_none() {
            let siblings = j.parent().map(ElementRef::elements).unwrap_or_default();
            let hinges =
                siblings.into_iter().filter(|e| e.tag() == "joint").map(|e| view.vec(e, "axis", [0.0, 0.0, 1.0]));
            axes = Some(hinges.collect::<Result<Vec<_>>>()?);
        }
        if let Some(a) = graph.actuator_of(&acts, n.id) {
            if let Some(g) = view.first(a, "gear")? {
                gears.push(g.abs());
            }
            if let Some(k) = view.first(a, "kp")?.filter(|_| super::schema::strength_applies(a.tag(), "kp")) {
                kps.push(k.abs());
            }
            spec.get_or_insert_with(|| prototype_of(a));
        }
    }
    let default_axis = if planar { [0.0, 1.0, 0.0] } else { [0.0, 0.0, 1.0] };
    let axes = axes.filter(|a| !a.is_empty()).unwrap_or(vec![default_axis]);
    let spec = spec.unwrap_or_else(|| ActuatorSpec {
        tag: "motor".into(),
        attrs: [("ctrlrange".to_string(), "-1 1".to_string()), ("ctrllimited".into(), "true".into())].into(),
    });
    let range = match (widths.iter().copied().reduce(f64::min), widths.iter().copied().reduce(f64::max)) {
        (Some(lo), Some(hi)) => [(lo * 0.5).max(1.0), (hi * 2.0).min(360.0).max(lo * 0.5 + 1.0)],
        _ => [30.0, 120.0],
    };
    // Strength stays within what the robot's own actuators have (up to 1x their strongest):
    // a design must not win by strength its author did not give it.
    let span = |xs: &[f64]| match (xs.iter().copied().reduce(f64::min), xs.iter().copied().reduce(f64::max)) {
        (Some(lo), Some(hi)) if lo > 0.0 => Some([lo * 0.5, hi]),
        _ => None,
    };
    Ok((axes, spec, range, span(&gears), span(&kps)))
}

fn prototype_of(a: ElementRef) -> ActuatorSpec {
    use super::schema::{TRANSMISSION, TRANSMISSION_AUX};
    let skip = |k: &str| k == "name" || TRANSMISSION.contains(&k) || TRANSMISSION_AUX.contains(&k);
    let attrs = a.attrs().iter().filter(|(k, _)| !skip(k)).cloned().collect();
    ActuatorSpec { tag: a.tag().to_string(), attrs }
}

/// The root-frame axis whose mirror plane maps the most body positions onto other bodies.
fn symmetry_normal(doc: &Document, view: &View, graph: &BodyGraph, planar: bool) -> Result<[f64; 3]> {
    let positions = graph.body_positions_in_root(doc, view)?;
    let score = |axis: usize| {
        positions
            .iter()
            .filter(|p| p[axis].abs() > 1e-6)
            .filter(|p| {
                let mut m = **p;
                m[axis] = -m[axis];
                positions.iter().any(|q| (q - m).norm() < 1e-3 * (1.0 + m.norm()))
            })
            .count()
    };
    // A 2D robot's left and right limbs coincide in x-z: mirroring about y makes such pairs.
    let candidates: &[usize] = if planar { &[1, 0] } else { &[1, 0, 2] };
    let best = candidates.iter().copied().max_by_key(|&a| (score(a), a == 1)).unwrap_or(1);
    Ok(Vector3::ith(best, 1.0).into())
}

/// Serde's default for counts that start at one.
fn one() -> usize {
    1
}
