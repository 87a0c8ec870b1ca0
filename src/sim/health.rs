//! When a robot has fallen: the task's rule (a fraction of the root's initial height above the
//! floor, a tilt limit from the root's initial up direction, an absolute fall height, the root's
//! geoms touching the floor) made concrete
//! for one compiled robot from its initial pose, as gymnasium's robots define "healthy". Without
//! gravity or without a floor plane only the absolute fall height applies.

use super::task::TaskConfig;
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;
use nalgebra::{Matrix3, Vector3};

/// The fall rule of one robot in one task.
#[derive(Debug, Clone)]
pub struct Health {
    root: usize,
    /// The root's lowest healthy height (world z).
    min_z: Option<f64>,
    /// The root's up direction in its own frame, and the cosine of the tilt limit.
    upright: Option<(Vector3<f64>, f64)>,
    /// Geoms of the root body and of the floor: a contact between the two is a fall.
    root_contact: Option<(Vec<i32>, Vec<i32>)>,
}

impl Health {
    /// The rule for a model whose robot's root is body `root`, from its initial pose (`qpos0`).
    pub fn new(model: &MjModel, task: &TaskConfig, root: usize) -> Health {
        let mut data = MjData::new(model);
        data.forward();
        let floor = floor_height(model, &data);
        let gravity = Vector3::from(model.opt().gravity).norm() > 1e-9;
        let relative = floor.filter(|_| gravity);
        let z0 = data.xpos()[root][2];
        let fraction_z =
            relative.filter(|&f| task.fall_fraction > 0.0 && z0 > f).map(|f| f + task.fall_fraction * (z0 - f));
        let min_z = match (fraction_z, task.fall_height) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        let upright = (relative.is_some() && task.max_tilt_deg < 180.0).then(|| {
            let r0 = rotation(&data.xmat()[root]);
            (r0.transpose() * Vector3::z(), task.max_tilt_deg.to_radians().cos())
        });
        let root_contact = (task.root_contact_falls && floor.is_some()).then(|| {
            let root_geoms = (0..model.ngeom() as usize).filter(|&g| model.geom_bodyid()[g] as usize == root);
            (root_geoms.map(|g| g as i32).collect(), floor_planes(model, &data).map(|g| g as i32).collect())
        });
        Health { root, min_z, upright, root_contact }
    }

    /// Whether a geom of the root touches the floor in `data`.
    fn root_down<M: ModelType>(&self, data: &MjData<M>) -> bool {
        self.root_contact.as_ref().is_some_and(|(root, floor)| {
            data.contact().iter().any(|c| {
                let [a, b] = c.geom;
                (root.contains(&a) && floor.contains(&b)) || (root.contains(&b) && floor.contains(&a))
            })
        })
    }

    /// Whether the robot in `data` has fallen.
    pub fn fallen<M: ModelType>(&self, data: &MjData<M>) -> bool {
        let low = self.min_z.is_some_and(|z| data.xpos()[self.root][2] < z);
        let tilted = self.upright.is_some_and(|(up, cos_limit)| {
            let up_now = rotation(&data.xmat()[self.root]) * up;
            up_now.z < cos_limit
        });
        low || tilted || self.root_down(data)
    }

    /// The concrete rule: the root's lowest healthy height (world z), and the root's up direction
    /// in its own frame with the cosine of the tilt limit (tilted when `(R · up).z < cos`).
    pub fn thresholds(&self) -> (Option<f64>, Option<([f64; 3], f64)>) {
        (self.min_z, self.upright.map(|(up, c)| ([up.x, up.y, up.z], c)))
    }

    /// The geoms of the root and of the floor whose contact is a fall, when that rule applies.
    pub fn root_contact(&self) -> Option<(&[i32], &[i32])> {
        self.root_contact.as_ref().map(|(r, f)| (r.as_slice(), f.as_slice()))
    }

    /// Whether any rule applies.
    pub fn active(&self) -> bool {
        self.min_z.is_some() || self.upright.is_some() || self.root_contact.is_some()
    }
}

/// MuJoCo's row-major `xmat` as a matrix (world = R · body).
pub(crate) fn rotation(m: &[f64; 9]) -> Matrix3<f64> {
    Matrix3::from_row_slice(m)
}

/// The world's planes that face up (the floor), as geom ids.
fn floor_planes<'a, M: ModelType>(model: &'a MjModel, data: &'a MjData<M>) -> impl Iterator<Item = usize> + 'a {
    (0..model.ngeom() as usize)
        .filter(|&g| model.geom_bodyid()[g] == 0 && model.geom_type()[g] == MjtGeomBase::mjGEOM_PLANE)
        .filter(|&g| rotation(&data.geom_xmat()[g])[(2, 2)] > 0.9)
}

/// The height of the highest world plane facing up, if the world has one.
pub fn floor_height<M: ModelType>(model: &MjModel, data: &MjData<M>) -> Option<f64> {
    floor_planes(model, data).map(|g| data.geom_xpos()[g][2]).reduce(f64::max)
}
