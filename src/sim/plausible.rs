//! Whether a mutated robot is physically plausible at birth, judged by MuJoCo at the initial pose
//! against its parent. `mjcf` proposes an edit; this module compiles parent and child in the
//! task's world, runs `mj_forward`, and looks at what the edit changed (new geoms, and geoms that
//! moved or changed size):
//!
//! - a changed geom penetrates something it collides with (the floor, another limb) deeper than
//!   a tolerance relative to the thinner geom: MuJoCo would shoot the robot away;
//! - a changed geom coincides with a geom of another body (same type, size, place and axis): a
//!   copy landed on an existing limb, e.g. a mirrored copy on an already symmetric robot;
//! - a changed geom overlaps a geom of a body it is not joined to, though the two do not collide
//!   (their contact bits miss each other, or the model turns contacts off, as in water),
//!   unless the parent's own design already has such overlaps (2D robots keep both legs in one
//!   plane) or siblings are joined at the same point (two legs from one hip);
//! - left alone with zero control, the child still moves after settling (see
//!   [`super::Species::check_idle`]).
//!
//! A violation the parent already had, between the same named bodies, is not counted again.
//! [`mutate_plausibly`] redraws a rejected proposal a bounded number of times.

use super::compile::{SimError, compile_doc};
use super::task::{TaskConfig, compose};
use crate::mjcf::mutate::{Mutation, mutate};
use crate::mjcf::{DesignSpace, Document, Request};
use mujoco_rs::prelude::*;
use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use std::sync::Arc;

/// Proposals tried before a mutation is given up.
pub const REDRAWS: usize = 20;

/// One geom of a compiled model at its initial pose.
#[derive(Debug, Clone)]
struct Geom {
    body: usize,
    /// `body name#index within the body`, when the body is named.
    key: Option<String>,
    kind: MjtGeomBase,
    size: [f64; 3],
    pos: Vector3<f64>,
    rot: Matrix3<f64>,
    rbound: f64,
    contype: i32,
    conaffinity: i32,
}

impl Geom {
    /// The smallest half-extent: how thick the geom is.
    fn thickness(&self) -> f64 {
        match self.kind {
            MjtGeomBase::mjGEOM_SPHERE | MjtGeomBase::mjGEOM_CAPSULE | MjtGeomBase::mjGEOM_CYLINDER => self.size[0],
            MjtGeomBase::mjGEOM_ELLIPSOID | MjtGeomBase::mjGEOM_BOX => {
                self.size.iter().copied().fold(f64::MAX, f64::min)
            }
            _ => self.rbound,
        }
    }

    fn same_shape_as(&self, o: &Geom) -> bool {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * (1.0 + a.abs().max(b.abs()));
        self.kind == o.kind
            && self.size.iter().zip(&o.size).all(|(a, b)| close(*a, *b))
            && (self.pos - o.pos).norm() < 1e-6
            && (self.rot - o.rot).norm() < 1e-6
    }

    /// Whether two geoms are one limb twice: same type, similar size, centre and long axis.
    fn coincides(&self, o: &Geom) -> bool {
        let similar = self.kind == o.kind && (self.rbound / o.rbound.max(1e-9)).clamp(0.0, 10.0).ln().abs() < 0.3;
        let near = (self.pos - o.pos).norm() < 0.25 * self.rbound.min(o.rbound);
        let axis = |g: &Geom| g.rot.column(2).into_owned();
        similar && near && axis(self).dot(&axis(o)).abs() > 0.95
    }

    fn collides_with(&self, o: &Geom) -> bool {
        (self.contype & o.conaffinity) != 0 || (o.contype & self.conaffinity) != 0
    }
}

/// A compiled robot at its initial pose, with what the checks need.
struct Posed {
    model: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
    geoms: Vec<Geom>,
    /// Whether the model makes contacts at all (`<flag contact="disable"/>` turns them off, as in
    /// water, where overlapping limbs would each take their own share of the fluid's force).
    contacts: bool,
}

/// The kinds of violation, in the words of the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Penetrates,
    LandsOn,
    Overlaps,
}

/// One violation: a changed geom and the geom it conflicts with.
#[derive(Debug, Clone)]
struct Violation {
    kind: Kind,
    a: usize,
    b: usize,
    depth: f64,
}

fn pose(doc: &Document, task: &TaskConfig) -> Result<Posed, SimError> {
    let model = Arc::new(compile_doc(&compose(doc, task)?)?);
    let mut data = MjData::new(model.clone());
    data.forward();
    let name = |b: usize| model.id_to_name(MjtObjBase::mjOBJ_BODY, b).map(str::to_string);
    let mut index_in_body = vec![0usize; model.nbody() as usize];
    let geoms = (0..model.ngeom() as usize)
        .map(|g| {
            let body = model.geom_bodyid()[g] as usize;
            let key = name(body).map(|n| format!("{n}#{}", index_in_body[body]));
            index_in_body[body] += 1;
            Geom {
                body,
                key,
                kind: model.geom_type()[g],
                size: model.geom_size()[g],
                pos: Vector3::from(data.geom_xpos()[g]),
                rot: super::health::rotation(&data.geom_xmat()[g]),
                rbound: model.geom_rbound()[g],
                contype: model.geom_contype()[g],
                conaffinity: model.geom_conaffinity()[g],
            }
        })
        .collect();
    let contacts = model.opt().disableflags & MjtDisableBit::mjDSBL_CONTACT as i32 == 0;
    Ok(Posed { model, data, geoms, contacts })
}

impl Posed {
    /// How far the robot's lowest geom that collides with a floor plane is above it (looked for
    /// up to twice `height`); `None` when the model has no such plane or no such geom, or gravity
    /// is off.
    fn hover(&mut self, height: f64) -> Option<f64> {
        if Vector3::from(self.model.opt().gravity).norm() < 1e-9 || !self.contacts {
            return None;
        }
        let floor = |g: &Geom| g.body == 0 && g.kind == MjtGeomBase::mjGEOM_PLANE && g.rot[(2, 2)] > 0.9;
        let planes: Vec<usize> = (0..self.geoms.len()).filter(|&g| floor(&self.geoms[g])).collect();
        let limit = 2.0 * height.max(1e-3);
        let mut lowest: Option<f64> = None;
        // Primitive shapes only: their distance to a plane is always defined.
        let primitive = |g: &Geom| {
            matches!(
                g.kind,
                MjtGeomBase::mjGEOM_SPHERE
                    | MjtGeomBase::mjGEOM_CAPSULE
                    | MjtGeomBase::mjGEOM_ELLIPSOID
                    | MjtGeomBase::mjGEOM_CYLINDER
                    | MjtGeomBase::mjGEOM_BOX
            )
        };
        for g in (0..self.geoms.len()).filter(|&g| self.geoms[g].body != 0 && primitive(&self.geoms[g])) {
            for &f in planes.iter().filter(|&&f| self.geoms[g].collides_with(&self.geoms[f])) {
                let d = self.data.geom_distance(g, f, limit, None);
                lowest = Some(lowest.map_or(d, |l| l.min(d)));
            }
        }
        lowest
    }

    fn parent_of(&self, b: usize) -> usize {
        self.model.body_parentid()[b] as usize
    }

    /// Bodies that may overlap: the same, parent and child, or siblings joined at (nearly) the
    /// same point.
    fn joined(&self, a: &Geom, b: &Geom) -> bool {
        let (x, y) = (a.body, b.body);
        if x == y || self.parent_of(x) == y || self.parent_of(y) == x {
            return true;
        }
        let origin = |body: usize| Vector3::from(self.data.xpos()[body]);
        self.parent_of(x) == self.parent_of(y) && (origin(x) - origin(y)).norm() <= a.thickness() + b.thickness() + 1e-9
    }

    /// Penetration depth tolerated between two geoms.
    fn tolerance(a: &Geom, b: &Geom) -> f64 {
        (0.25 * a.thickness().min(b.thickness())).max(5e-4)
    }

    /// Every violation involving a geom of `changed` (all geoms when `None`).
    fn violations(&mut self, changed: Option<&[bool]>) -> Vec<Violation> {
        let is_changed = |g: usize| changed.is_none_or(|c| c[g]);
        let mut out = Vec::new();
        for c in self.data.contact().iter().filter(|c| c.exclude == 0) {
            let (a, b) = (c.geom[0] as usize, c.geom[1] as usize);
            let tol = Self::tolerance(&self.geoms[a], &self.geoms[b]);
            if (is_changed(a) || is_changed(b)) && c.dist < -tol {
                let (a, b) = if is_changed(a) { (a, b) } else { (b, a) };
                out.push(Violation { kind: Kind::Penetrates, a, b, depth: -c.dist });
            }
        }
        let n = self.geoms.len();
        for a in (0..n).filter(|&a| is_changed(a) && self.geoms[a].body != 0) {
            for b in (0..n).filter(|&b| b != a && self.geoms[b].body != 0) {
                let (ga, gb) = (&self.geoms[a], &self.geoms[b]);
                if ga.body == gb.body || self.parent_of(ga.body) == gb.body || self.parent_of(gb.body) == ga.body {
                    continue;
                }
                if ga.coincides(gb) {
                    out.push(Violation { kind: Kind::LandsOn, a, b, depth: ga.thickness() });
                    continue;
                }
                // Without contacts nothing collides: an overlap is only an overlap.
                if (self.contacts && ga.collides_with(gb))
                    || self.joined(ga, gb)
                    || (changed.is_some() && is_changed(b) && b < a)
                {
                    continue;
                }
                let tol = Self::tolerance(ga, gb);
                let d = self.data.geom_distance(a, b, 1.0, None);
                if d < -tol {
                    out.push(Violation { kind: Kind::Overlaps, a, b, depth: -d });
                }
            }
        }
        out
    }

    fn describe(&self, v: &Violation) -> String {
        let name = |g: usize| {
            let b = self.geoms[g].body;
            let body = self.model.id_to_name(MjtObjBase::mjOBJ_BODY, b).map_or(format!("body {b}"), str::to_string);
            match self.model.id_to_name(MjtObjBase::mjOBJ_GEOM, g) {
                Some(n) => format!("geom '{n}' of '{body}'"),
                None => format!("a geom of '{body}'"),
            }
        };
        match v.kind {
            Kind::Penetrates => format!("{} is {:.3} m inside {}", name(v.a), v.depth, name(v.b)),
            Kind::LandsOn => format!("{} lands on {} (that place is taken)", name(v.a), name(v.b)),
            Kind::Overlaps => format!("{} overlaps {} by {:.3} m", name(v.a), name(v.b), v.depth),
        }
    }
}

/// Which of the child's geoms the edit made or changed: those without a parent geom of the same
/// name key (when both bodies are named), shape and pose. Each parent geom stands for one child
/// geom only, so a copy placed exactly on its original still counts as new.
fn changed_geoms(parent: &[Geom], child: &[Geom]) -> Vec<bool> {
    let mut used = vec![false; parent.len()];
    child
        .iter()
        .map(|g| {
            let same_key = |p: &Geom| p.key.is_none() || g.key.is_none() || p.key == g.key;
            match (0..parent.len()).find(|&i| !used[i] && same_key(&parent[i]) && parent[i].same_shape_as(g)) {
                Some(i) => {
                    used[i] = true;
                    false
                }
                None => true,
            }
        })
        .collect()
}

/// Why a child is implausible (empty: plausible). `parent` is the robot it was mutated from.
pub fn judge(parent: &Document, child: &Document, task: &TaskConfig) -> Result<Vec<String>, SimError> {
    let mut before = pose(parent, task)?;
    let mut after = pose(child, task)?;
    let changed = changed_geoms(&before.geoms, &after.geoms);
    let old = before.violations(None);
    let style_overlaps = old.iter().any(|v| v.kind == Kind::Overlaps);
    let key = |p: &Posed, v: &Violation| (v.kind, p.geoms[v.a].key.clone(), p.geoms[v.b].key.clone());
    let had = |p: &Posed, v: &Violation| {
        let k = key(p, v);
        let swapped = (k.0, k.2.clone(), k.1.clone());
        k.1.is_some()
            && k.2.is_some()
            && old.iter().any(|o| {
                let ok = key(&before, o);
                (ok == k || ok == swapped) && v.depth <= o.depth + Posed::tolerance(&p.geoms[v.a], &p.geoms[v.b])
            })
    };
    let mut reasons: Vec<String> = after
        .violations(Some(&changed))
        .iter()
        .filter(|v| !(had(&after, v) || (v.kind == Kind::Overlaps && style_overlaps)))
        .map(|v| after.describe(v))
        .collect();
    reasons.dedup();
    if reasons.is_empty() {
        let species = super::Species::new(child, task)?;
        if let Err(why) = species.check_idle(task) {
            reasons.push(why.to_string());
        }
    }
    Ok(reasons)
}

/// The child raised so that it stands on the floor instead of in it, when its limbs dig into a
/// floor plane. When only geoms the mutation made or changed dig in (a leg grown, or grown
/// longer, under a robot that stood), it is lifted as far as they need: that is what a longer
/// leg does. When its parent's own geoms dig in too, it is lifted by at most [`MAX_LIFT`] of its
/// root's height; deeper than that, it is returned as it is, for the judge to refuse. A robot
/// whose lowest geom hovers above the floor by more than [`MAX_LIFT`] of its root's height (a
/// torso whose limbs do not reach down, born at the template's standing height) is lowered until
/// it touches it: else it falls at once, every such design counts as fallen within a few steps,
/// and the search has nothing to select between. A small gap (a robot spawned to drop a little)
/// is left as it is.
pub fn lift_onto_floor(parent: &Document, child: &Document, task: &TaskConfig) -> Result<Document, SimError> {
    let (before, mut p) = match (pose(parent, task), pose(child, task)) {
        (Ok(b), Ok(p)) => (b, p),
        (_, Err(SimError::Compile { .. })) => return Ok(child.clone()),
        (Err(e), _) | (_, Err(e)) => return Err(e),
    };
    let changed = changed_geoms(&before.geoms, &p.geoms);
    let (mut new_depth, mut old_depth) = (0.0f64, 0.0f64);
    for c in p.data.contact().iter().filter(|c| c.exclude == 0) {
        let (a, b) = (c.geom[0] as usize, c.geom[1] as usize);
        let plane = |g: usize| p.geoms[g].body == 0 && p.geoms[g].kind == MjtGeomBase::mjGEOM_PLANE;
        let limb = match (plane(a) && p.geoms[b].body != 0, plane(b) && p.geoms[a].body != 0) {
            (true, _) => b,
            (_, true) => a,
            _ => continue,
        };
        let depth = if changed[limb] { &mut new_depth } else { &mut old_depth };
        *depth = depth.max(-c.dist);
    }
    let root = super::Species::new(child, task)?.layout.root_body;
    let Some(floor) = super::health::floor_height(&p.model, &p.data) else { return Ok(child.clone()) };
    let height = p.data.xpos()[root][2] - floor;
    let depth = new_depth.max(old_depth);
    let allowed = if old_depth <= 5e-4 { f64::INFINITY } else { MAX_LIFT * height };
    if depth > 5e-4 && depth <= allowed {
        return Ok(crate::mjcf::mutate::raise_root(child, depth)?);
    }
    match p.hover(height) {
        Some(gap) if depth <= 5e-4 && gap > MAX_LIFT * height => Ok(crate::mjcf::mutate::raise_root(child, -gap)?),
        _ => Ok(child.clone()),
    }
}

/// The largest lift [`lift_onto_floor`] makes for a robot whose parent's own geoms dig into the
/// floor, and the largest gap it leaves, as fractions of the root's height above the floor.
pub const MAX_LIFT: f64 = 0.25;

/// Why a robot as it stands is implausible: every violation among all its geoms (the checks of
/// [`judge`] with everything counted as changed), and the idle check.
pub fn inspect(doc: &Document, task: &TaskConfig) -> Result<Vec<String>, SimError> {
    let mut p = pose(doc, task)?;
    let mut reasons: Vec<String> = p.violations(None).iter().map(|v| p.describe(v)).collect();
    if let Err(why) = super::Species::new(doc, task)?.check_idle(task) {
        reasons.push(why.to_string());
    }
    Ok(reasons)
}

/// A mutation of `doc` that MuJoCo judges plausible in `task`'s world: proposals are redrawn up
/// to [`REDRAWS`] times; then the error says what the last ones ran into.
pub fn mutate_plausibly(
    doc: &Document,
    space: &DesignSpace,
    req: Request,
    task: &TaskConfig,
    rng: &mut impl Rng,
) -> Result<(Document, Mutation), SimError> {
    let mut last = Vec::new();
    for _ in 0..REDRAWS {
        let (child, m) = mutate(doc, space, req, rng)?;
        let child = lift_onto_floor(doc, &child, task)?;
        let reasons = match judge(doc, &child, task) {
            Ok(r) => r,
            // A proposal MuJoCo refuses is a bug of the operator; it is redrawn like any other.
            Err(SimError::Compile { message, .. }) => vec![format!("does not compile: {message}")],
            Err(e) => return Err(e),
        };
        if reasons.is_empty() {
            return Ok((child, m));
        }
        last = reasons;
        last.insert(0, format!("{:?} on {}", m.op, m.target));
    }
    Err(SimError::Implausible { tries: REDRAWS, last: last.join("; ") })
}

/// A chain of `count` plausible mutations (each judged against the robot it was made from).
pub fn mutate_chain_plausibly(
    doc: &Document,
    space: &DesignSpace,
    req: Request,
    count: usize,
    task: &TaskConfig,
    rng: &mut impl Rng,
) -> Result<(Document, Vec<Mutation>), SimError> {
    let mut cur = doc.flattened();
    let mut log = Vec::new();
    for _ in 0..count {
        let (next, m) = mutate_plausibly(&cur, space, req, task, rng)?;
        cur = next;
        log.push(m);
    }
    Ok((cur, log))
}
