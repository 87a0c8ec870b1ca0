//! A quick physical sanity check: step a model with zero control and report the first sign of
//! unstable physics (MuJoCo's bad-qpos/qvel/qacc warnings, non-finite state, runaway velocity).

use mujoco_rs::prelude::*;

/// Velocities above this (m/s or rad/s) count as an explosion.
pub const MAX_SPEED: f64 = 1e3;

/// Steps `seconds` of simulated time with zero control; `Err(reason)` if the physics blew up.
pub fn zero_control(model: &MjModel, seconds: f64) -> Result<(), String> {
    let mut data = MjData::new(model);
    let steps = (seconds / model.opt().timestep).ceil() as usize;
    for step in 0..steps {
        data.step();
        if let Some(reason) = instability(&data) {
            return Err(format!("after {step} steps ({:.3} s): {reason}", data.time()));
        }
    }
    Ok(())
}

/// Why a state is unstable, if it is.
pub fn instability<M: mujoco_rs::wrappers::mj_model::traits::ModelType>(data: &MjData<M>) -> Option<String> {
    let w = data.warning();
    for (kind, label) in [
        (MjtWarning::mjWARN_BADQPOS, "bad qpos"),
        (MjtWarning::mjWARN_BADQVEL, "bad qvel"),
        (MjtWarning::mjWARN_BADQACC, "bad qacc"),
    ] {
        if w[kind as usize].number > 0 {
            return Some(format!("MuJoCo warning: {label}"));
        }
    }
    if data.qpos().iter().chain(data.qvel()).any(|x| !x.is_finite()) {
        return Some("non-finite state".into());
    }
    let top = data.qvel().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (top > MAX_SPEED).then(|| format!("velocity {top:.3e} exceeds {MAX_SPEED:e}"))
}

/// Body positions after `mj_forward` at the model's reference configuration (world = 0).
pub fn body_positions(model: &MjModel) -> Vec<[f64; 3]> {
    let mut data = MjData::new(model);
    data.forward();
    data.xpos().to_vec()
}

/// Body frames (position, quaternion w x y z) after `mj_forward` at the reference configuration.
pub fn body_frames(model: &MjModel) -> Vec<([f64; 3], [f64; 4])> {
    let mut data = MjData::new(model);
    data.forward();
    data.xpos().iter().copied().zip(data.xquat().iter().copied()).collect()
}

/// A body's id by name.
pub fn body_id(model: &MjModel, name: &str) -> Option<usize> {
    model.name_to_id(MjtObjBase::mjOBJ_BODY, name)
}
