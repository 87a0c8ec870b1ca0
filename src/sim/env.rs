//! The vectorized environment: B copies of one species (one shared `Arc<MjModel>`, B `MjData`)
//! stepped in lockstep. Actions come in as one `[B, nu]` buffer; observations, rewards and done
//! flags go out as contiguous buffers; finished episodes reset themselves with seeded noise.
//! Unstable physics ends the episode and marks the species invalid; it never panics.

use super::compile::{SimError, compile_doc};
use super::obs::{ObsBuffers, ObsLayout};
use super::stability::instability;
use super::task::{Progress, TaskConfig, compose};
use crate::mjcf::{BodyGraph, Document, View};
use mujoco_rs::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// A species ready to simulate: its composed MJCF, compiled model, graph and index tables.
#[derive(Debug)]
pub struct Species {
    /// The composed document (species in the task's world).
    pub doc: Document,
    /// The compiled model, shared by all environments.
    pub model: Arc<MjModel>,
    /// The body graph of the composed document.
    pub graph: BodyGraph,
    /// Observation index tables.
    pub layout: ObsLayout,
}

impl Species {
    /// Composes a species into a task's world and compiles it.
    pub fn new(species: &Document, task: &TaskConfig) -> Result<Species, SimError> {
        let doc = compose(species, task)?;
        let view = View::new(&doc)?;
        let graph = BodyGraph::build(&doc, &view)?;
        let model = Arc::new(compile_doc(&doc)?);
        let layout = ObsLayout::new(&model, &graph);
        Ok(Species { doc, model, graph, layout })
    }
}

/// A finished episode.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Episode {
    /// Undiscounted return.
    pub ret: f64,
    /// Actions taken.
    pub len: usize,
}

/// B environments of one species.
pub struct VecEnv {
    /// The task.
    pub task: TaskConfig,
    /// Observation index tables.
    pub layout: ObsLayout,
    model: Arc<MjModel>,
    datas: Vec<MjData<Arc<MjModel>>>,
    rngs: Vec<ChaCha8Rng>,
    t: Vec<usize>,
    ep_return: Vec<f64>,
    ctrl_range: Vec<Option<(f64, f64)>>,
    action_dt: f64,
    /// Observation after the last step (after the reset, for environments that finished).
    pub obs: ObsBuffers,
    /// The last observation of environments that finished in the last step (for bootstrapping).
    pub terminal_obs: ObsBuffers,
    /// Reward of the last step, per environment.
    pub rewards: Vec<f32>,
    /// The episode ended by the task's rule (or unstable physics) in the last step.
    pub terminated: Vec<bool>,
    /// The episode was cut by the time limit in the last step.
    pub truncated: Vec<bool>,
    /// Why the species is invalid (unstable physics), if it is.
    pub invalid: Option<String>,
    /// Episodes finished so far.
    pub episodes: Vec<Episode>,
}

impl VecEnv {
    /// `envs` environments of a species, reset with seed `seed`.
    pub fn new(species: &Species, task: &TaskConfig, envs: usize, seed: u64) -> VecEnv {
        let model = species.model.clone();
        let nu = model.nu() as usize;
        let ctrl_range = (0..nu)
            .map(|i| {
                model.actuator_ctrllimited()[i]
                    .then(|| (model.actuator_ctrlrange()[i][0], model.actuator_ctrlrange()[i][1]))
            })
            .collect();
        let layout = species.layout.clone();
        let mut env = VecEnv {
            task: task.clone(),
            datas: (0..envs).map(|_| MjData::new(model.clone())).collect(),
            rngs: (0..envs)
                .map(|i| ChaCha8Rng::seed_from_u64(seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)))
                .collect(),
            t: vec![0; envs],
            ep_return: vec![0.0; envs],
            ctrl_range,
            action_dt: task.action_dt(model.opt().timestep),
            obs: ObsBuffers::new(&layout, envs),
            terminal_obs: ObsBuffers::new(&layout, envs),
            rewards: vec![0.0; envs],
            terminated: vec![false; envs],
            truncated: vec![false; envs],
            invalid: None,
            episodes: Vec::new(),
            layout,
            model,
        };
        for i in 0..envs {
            env.reset(i);
        }
        env
    }

    /// Number of environments.
    pub fn envs(&self) -> usize {
        self.datas.len()
    }

    /// Number of actuators (actions per environment).
    pub fn nu(&self) -> usize {
        self.ctrl_range.len()
    }

    /// The shared model.
    pub fn model(&self) -> &Arc<MjModel> {
        &self.model
    }

    /// The data of one environment.
    pub fn data(&self, env: usize) -> &MjData<Arc<MjModel>> {
        &self.datas[env]
    }

    fn reset(&mut self, i: usize) {
        let noise = self.task.reset_noise;
        let data = &mut self.datas[i];
        data.reset();
        let rng = &mut self.rngs[i];
        if noise > 0.0 {
            data.qpos_mut().iter_mut().for_each(|q| *q += rng.random_range(-noise..=noise));
            data.qvel_mut().iter_mut().for_each(|v| *v += rng.random_range(-noise..=noise));
            self.model.normalize_quat(data.qpos_mut());
        }
        data.forward();
        self.t[i] = 0;
        self.ep_return[i] = 0.0;
        self.obs.write(i, &self.layout, data);
    }

    fn progress(&self, i: usize) -> f64 {
        let root = self.layout.root_body;
        let axis = self.task.axis.index();
        match self.task.progress {
            Progress::RootVelocity => self.datas[i].xpos()[root][axis],
            Progress::SubtreeVelocity { .. } => self.datas[i].subtree_com()[root][axis],
        }
    }

    /// Applies `actions` (`[B, nu]`, clipped to each actuator's ctrlrange), steps every
    /// environment `frame_skip` times, and fills `obs`, `rewards`, `terminated`, `truncated`.
    pub fn step(&mut self, actions: &[f32]) {
        let nu = self.nu();
        assert_eq!(actions.len(), self.envs() * nu, "actions must be [envs, nu]");
        for i in 0..self.envs() {
            self.step_one(i, &actions[i * nu..(i + 1) * nu]);
        }
    }

    fn step_one(&mut self, i: usize, action: &[f32]) {
        let mut cost = 0.0;
        {
            let ctrl = self.datas[i].ctrl_mut();
            for (k, (&a, range)) in action.iter().zip(&self.ctrl_range).enumerate() {
                let a = a as f64;
                let a = if a.is_finite() { a } else { 0.0 };
                let a = range.map_or(a, |(lo, hi)| a.clamp(lo, hi));
                ctrl[k] = a;
                cost += a * a;
            }
        }
        let before = self.progress(i);
        for _ in 0..self.task.frame_skip {
            self.datas[i].step();
        }
        let unstable = instability(&self.datas[i]);
        let mut v = (self.progress(i) - before) / self.action_dt;
        if let Progress::SubtreeVelocity { clip } = self.task.progress {
            v = v.clamp(-clip, clip);
        }
        let reward = if unstable.is_some() || !v.is_finite() { 0.0 } else { v - self.task.ctrl_cost * cost };
        self.finish_step(i, reward, unstable);
    }

    fn finish_step(&mut self, i: usize, reward: f64, unstable: Option<String>) {
        self.rewards[i] = reward as f32;
        self.ep_return[i] += reward;
        self.t[i] += 1;
        let fell = self.task.fall_height.is_some_and(|h| self.datas[i].xpos()[self.layout.root_body][2] < h);
        if let Some(reason) = unstable {
            self.invalid.get_or_insert(reason);
        }
        self.terminated[i] = fell || self.invalid.is_some();
        self.truncated[i] = !self.terminated[i] && self.t[i] >= self.task.episode_steps;
        if self.invalid.is_none() {
            self.obs.write(i, &self.layout, &self.datas[i]);
        }
        if self.terminated[i] || self.truncated[i] {
            self.terminal_obs.copy_env(i, &self.obs);
            self.episodes.push(Episode { ret: self.ep_return[i], len: self.t[i] });
            self.reset(i);
        }
    }
}
