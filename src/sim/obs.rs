//! Per-node observations. The mapping from MuJoCo's arrays (qpos, qvel, xpos, xquat, velocities,
//! contacts, tendon lengths) to graph nodes is computed once per compiled model ([`ObsLayout`]);
//! each step writes one contiguous `[B, nodes, features]` buffer per node kind.

use crate::mjcf::graph::{BodyGraph, NodeKind};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;

/// Root features: height, orientation quaternion (4), linear velocity (3, world), angular
/// velocity (3, world).
pub const ROOT_OBS: usize = 11;
/// Body features: position relative to the root (3, world axes), linear (3) and angular (3)
/// velocity, touching something (1).
pub const BODY_OBS: usize = 10;
/// Joint features: hinge: sin and cos of the angle, velocity, position within the range in
/// [-1, 1] (0 when unlimited); slide: position, 1, velocity, position within the range; ball:
/// the orientation quaternion.
pub const JOINT_OBS: usize = 4;
/// Tendon features: length and velocity.
pub const TENDON_OBS: usize = 2;

/// The feature count of a node kind.
pub fn features(kind: NodeKind) -> usize {
    match kind {
        NodeKind::Root => ROOT_OBS,
        NodeKind::Body => BODY_OBS,
        NodeKind::Joint => JOINT_OBS,
        NodeKind::Tendon => TENDON_OBS,
    }
}

/// One joint node's addresses.
#[derive(Debug, Clone, Copy)]
pub struct JointIdx {
    /// `jnt_qposadr`.
    pub qpos: usize,
    /// `jnt_dofadr`.
    pub dof: usize,
    /// Joint type.
    pub kind: JointKind,
    /// Range centre and half-width; half-width 0 when unlimited.
    pub range: (f64, f64),
}

/// The joint types a joint node can have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// One rotational degree of freedom.
    Hinge,
    /// One translational degree of freedom.
    Slide,
    /// A quaternion.
    Ball,
}

/// Index tables from a compiled model to graph nodes, per kind in graph order.
#[derive(Debug, Clone)]
pub struct ObsLayout {
    /// MuJoCo id of the root body.
    pub root_body: usize,
    /// MuJoCo ids of body nodes.
    pub bodies: Vec<usize>,
    /// Joint nodes.
    pub joints: Vec<JointIdx>,
    /// MuJoCo ids of tendon nodes.
    pub tendons: Vec<usize>,
    /// For each geom, the body node it belongs to (index into `bodies`), if any.
    pub geom_node: Vec<Option<usize>>,
}

impl ObsLayout {
    /// Builds the tables for a model compiled from the graph's document.
    pub fn new(model: &MjModel, graph: &BodyGraph) -> ObsLayout {
        let ids = |k| graph.nodes.iter().filter(move |n| n.kind == k).map(|n| n.mj_id);
        let bodies: Vec<usize> = ids(NodeKind::Body).collect();
        let joints = ids(NodeKind::Joint).map(|j| joint_idx(model, j)).collect();
        let geom_node = model.geom_bodyid().iter().map(|&b| bodies.iter().position(|&x| x == b as usize)).collect();
        ObsLayout {
            root_body: graph.nodes[0].mj_id,
            bodies,
            joints,
            tendons: ids(NodeKind::Tendon).collect(),
            geom_node,
        }
    }
}

fn joint_idx(model: &MjModel, j: usize) -> JointIdx {
    let kind = match model.jnt_type()[j] {
        MjtJoint::mjJNT_HINGE => JointKind::Hinge,
        MjtJoint::mjJNT_SLIDE => JointKind::Slide,
        _ => JointKind::Ball,
    };
    let [lo, hi] = model.jnt_range()[j];
    let limited = model.jnt_limited()[j] && hi > lo;
    let range = if limited { ((lo + hi) / 2.0, (hi - lo) / 2.0) } else { (0.0, 0.0) };
    JointIdx { qpos: model.jnt_qposadr()[j] as usize, dof: model.jnt_dofadr()[j] as usize, kind, range }
}

/// Observation buffers for B environments, one contiguous `[B, n, F]` block per kind.
#[derive(Debug, Clone, Default)]
pub struct ObsBuffers {
    /// `[B, 1, ROOT_OBS]`.
    pub root: Vec<f32>,
    /// `[B, bodies, BODY_OBS]`.
    pub body: Vec<f32>,
    /// `[B, joints, JOINT_OBS]`.
    pub joint: Vec<f32>,
    /// `[B, tendons, TENDON_OBS]`.
    pub tendon: Vec<f32>,
    /// Number of environments.
    pub envs: usize,
    /// Scratch: contact flags per body node.
    touching: Vec<bool>,
}

impl ObsBuffers {
    /// Zeroed buffers for `envs` environments.
    pub fn new(layout: &ObsLayout, envs: usize) -> ObsBuffers {
        ObsBuffers {
            root: vec![0.0; envs * ROOT_OBS],
            body: vec![0.0; envs * layout.bodies.len() * BODY_OBS],
            joint: vec![0.0; envs * layout.joints.len() * JOINT_OBS],
            tendon: vec![0.0; envs * layout.tendons.len() * TENDON_OBS],
            envs,
            touching: vec![false; layout.bodies.len()],
        }
    }

    /// Writes environment `env`'s observation from its data.
    pub fn write<M: ModelType>(&mut self, env: usize, layout: &ObsLayout, data: &MjData<M>) {
        let root = write_root(&mut self.root[env * ROOT_OBS..(env + 1) * ROOT_OBS], layout.root_body, data);
        self.mark_contacts(layout, data);
        let nb = layout.bodies.len();
        let out = &mut self.body[env * nb * BODY_OBS..(env + 1) * nb * BODY_OBS];
        for (i, &b) in layout.bodies.iter().enumerate() {
            write_body(&mut out[i * BODY_OBS..(i + 1) * BODY_OBS], b, &root, self.touching[i], data);
        }
        let nj = layout.joints.len();
        let out = &mut self.joint[env * nj * JOINT_OBS..(env + 1) * nj * JOINT_OBS];
        for (i, j) in layout.joints.iter().enumerate() {
            write_joint(&mut out[i * JOINT_OBS..(i + 1) * JOINT_OBS], j, data);
        }
        let nt = layout.tendons.len();
        let out = &mut self.tendon[env * nt * TENDON_OBS..(env + 1) * nt * TENDON_OBS];
        for (i, &t) in layout.tendons.iter().enumerate() {
            out[i * TENDON_OBS] = data.ten_length()[t] as f32;
            out[i * TENDON_OBS + 1] = data.ten_velocity()[t] as f32;
        }
    }

    fn mark_contacts<M: ModelType>(&mut self, layout: &ObsLayout, data: &MjData<M>) {
        self.touching.iter_mut().for_each(|t| *t = false);
        for c in data.contact() {
            for g in c.geom {
                if let Some(Some(node)) = layout.geom_node.get(g.max(0) as usize) {
                    self.touching[*node] = true;
                }
            }
        }
    }

    /// Copies environment `env`'s observation from another buffer set of the same layout.
    pub fn copy_env(&mut self, env: usize, from: &ObsBuffers) {
        let n = self.envs.max(1);
        let pairs = [
            (&mut self.root, &from.root),
            (&mut self.body, &from.body),
            (&mut self.joint, &from.joint),
            (&mut self.tendon, &from.tendon),
        ];
        for (dst, src) in pairs {
            let per = dst.len() / n;
            dst[env * per..(env + 1) * per].copy_from_slice(&src[env * per..(env + 1) * per]);
        }
    }
}

/// Root position (world) kept for the body features.
struct RootFrame {
    pos: [f64; 3],
}

fn write_root<M: ModelType>(out: &mut [f32], body: usize, data: &MjData<M>) -> RootFrame {
    let pos = data.xpos()[body];
    let q = data.xquat()[body];
    let v = data.object_velocity(MjtObjBase::mjOBJ_BODY, body, false);
    out[0] = pos[2] as f32;
    for i in 0..4 {
        out[1 + i] = q[i] as f32;
    }
    for i in 0..3 {
        out[5 + i] = v[3 + i] as f32;
        out[8 + i] = v[i] as f32;
    }
    RootFrame { pos }
}

fn write_body<M: ModelType>(out: &mut [f32], body: usize, root: &RootFrame, touching: bool, data: &MjData<M>) {
    let p = data.xpos()[body];
    let v = data.object_velocity(MjtObjBase::mjOBJ_BODY, body, false);
    for i in 0..3 {
        out[i] = (p[i] - root.pos[i]) as f32;
        out[3 + i] = v[3 + i] as f32;
        out[6 + i] = v[i] as f32;
    }
    out[9] = touching as u8 as f32;
}

fn write_joint<M: ModelType>(out: &mut [f32], j: &JointIdx, data: &MjData<M>) {
    if j.kind == JointKind::Ball {
        for (o, q) in out.iter_mut().zip(&data.qpos()[j.qpos..j.qpos + 4]) {
            *o = *q as f32;
        }
        return;
    }
    let q = data.qpos()[j.qpos];
    let (a, b) = if j.kind == JointKind::Hinge { (q.sin(), q.cos()) } else { (q, 1.0) };
    out[0] = a as f32;
    out[1] = b as f32;
    out[2] = data.qvel()[j.dof] as f32;
    out[3] = if j.range.1 > 0.0 { ((q - j.range.0) / j.range.1) as f32 } else { 0.0 };
}
