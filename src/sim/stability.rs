//! Quick physical sanity checks with zero control: the first sign of unstable physics (MuJoCo's
//! bad-qpos/qvel/qacc warnings, non-finite state, runaway velocity), and a robot that keeps moving
//! on its own after settling (something launches it: a limb born inside the floor, say).

use super::SimError;
use mujoco_rs::prelude::*;

/// Velocities above this (m/s or rad/s) count as an explosion.
pub const MAX_SPEED: f64 = 1e3;

/// Steps `seconds` of simulated time with zero control; an error if the physics blew up.
pub fn zero_control(model: &MjModel, seconds: f64) -> Result<(), SimError> {
    run_idle(&mut MjData::new(model), seconds)
}

/// Steps `data` for `seconds` of simulated time with its controls as they are (zero for a fresh
/// `MjData`); an error at the first sign of unstable physics.
fn run_idle(data: &mut MjData<&MjModel>, seconds: f64) -> Result<(), SimError> {
    let timestep = data.model().opt().timestep;
    let steps = (seconds / timestep).ceil();
    if steps.is_nan() || steps > MAX_IDLE_STEPS as f64 {
        return Err(SimError::TimestepTooSmall { timestep, seconds });
    }
    let steps = steps as usize;
    for step in 0..steps {
        data.step();
        if let Some(reason) = instability(data) {
            return Err(SimError::Unstable { steps: step, seconds: data.time(), reason });
        }
    }
    Ok(())
}

/// Most physics steps one idle check may take: a timestep so small that a few simulated seconds
/// take longer would also make training impossibly slow, so it is refused instead of hanging.
pub const MAX_IDLE_STEPS: usize = 200_000;

/// Seconds a robot settles under zero control before its idle speed is measured.
pub const SETTLE_SECONDS: f64 = 3.0;
/// Seconds over which the idle speed is measured after settling.
pub const IDLE_SECONDS: f64 = 1.0;

/// The mean horizontal speed of body `root` over [`IDLE_SECONDS`] after [`SETTLE_SECONDS`] of zero
/// control from the initial pose (`Err` when the physics blows up first).
pub fn idle_speed(model: &MjModel, root: usize) -> Result<f64, SimError> {
    let mut data = MjData::new(model);
    run_idle(&mut data, SETTLE_SECONDS)?;
    let (a, t0) = (data.xpos()[root], data.time());
    run_idle(&mut data, IDLE_SECONDS)?;
    let (b, t1) = (data.xpos()[root], data.time());
    // Horizontal only: progress is horizontal, and a robot in a world without a floor falls.
    let d = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    Ok(d / (t1 - t0))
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
