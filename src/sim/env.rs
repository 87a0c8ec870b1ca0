//! The vectorized environment: B copies of one species (one shared `Arc<MjModel>`, B `MjData`)
//! stepped in lockstep, their physics in parallel on the caller's rayon pool. Actions come in as
//! one `[B, nu]` buffer; observations, rewards and done flags go out as contiguous buffers;
//! finished episodes reset themselves with seeded noise.
//! Unstable physics ends the episode (MuJoCo resets such a state itself); a species whose episodes
//! keep exploding is marked invalid. Nothing here panics.

use super::compile::{SimError, compile_doc};
use super::obs::{ObsBuffers, ObsLayout};
use super::stability::instability;
use super::task::{Progress, TaskConfig, compose};
use crate::mjcf::{BodyGraph, Document, View};
use mujoco_rs::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Exploded episodes a training run tolerates before the fraction rule of
/// `VecEnv::note_explosion` applies.
pub const EXPLOSIONS_ALLOWED: usize = 2;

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

    /// An error when the robot, left alone with zero control, blows up or still moves faster
    /// than the task's `max_idle_speed` after settling: it would collect reward without a policy.
    pub fn check_idle(&self, task: &TaskConfig) -> Result<(), SimError> {
        let speed = super::stability::idle_speed(&self.model, self.layout.root_body)?;
        if speed > task.max_idle_speed {
            let (settle, allowed) = (super::stability::SETTLE_SECONDS, task.max_idle_speed);
            return Err(SimError::MovesOnItsOwn { settle, speed, allowed });
        }
        Ok(())
    }
}

/// A finished episode.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Episode {
    /// Undiscounted return.
    pub ret: f64,
    /// Actions taken.
    pub len: usize,
    /// The episode ended in unstable physics (its return is not a measurement).
    pub exploded: bool,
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
    /// Per action: the MuJoCo actuator it drives.
    ctrl_index: Vec<usize>,
    /// Scratch of a step, per environment: the action's squared norm and the progress before.
    costs: Vec<f64>,
    before: Vec<f64>,
    action_dt: f64,
    health: super::health::Health,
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
    /// Why the species is invalid (unstable physics in too many episodes), if it is.
    pub invalid: Option<String>,
    /// Episodes that ended in unstable physics so far.
    pub exploded: usize,
    /// Exploded episodes tolerated before the fraction rule applies (see
    /// [`VecEnv::note_explosion`]; 0 for evaluations, where any explosion makes the species
    /// invalid).
    pub explosions_allowed: usize,
    /// Episodes finished so far.
    pub episodes: Vec<Episode>,
    /// Controls written so far, and how many of them the ctrlrange clipped (a policy whose
    /// means lie beyond the range explores nothing there: its samples are clipped alike).
    pub controls: (u64, u64),
}

impl VecEnv {
    /// `envs` environments of a species, reset with seed `seed`.
    pub fn new(species: &Species, task: &TaskConfig, envs: usize, seed: u64) -> VecEnv {
        let model = species.model.clone();
        // The policy drives the robot's actuators; those on other top-level bodies stay at 0.
        let ctrl_index: Vec<usize> = species.graph.actuators.iter().map(|a| a.index).collect();
        let ctrl_range = ctrl_index
            .iter()
            .map(|&i| {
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
            ctrl_index,
            costs: vec![0.0; envs],
            before: vec![0.0; envs],
            action_dt: task.action_dt(model.opt().timestep),
            health: super::health::Health::new(&model, task, layout.root_body),
            obs: ObsBuffers::new(&layout, envs),
            terminal_obs: ObsBuffers::new(&layout, envs),
            rewards: vec![0.0; envs],
            terminated: vec![false; envs],
            truncated: vec![false; envs],
            invalid: None,
            exploded: 0,
            explosions_allowed: EXPLOSIONS_ALLOWED,
            episodes: Vec::new(),
            controls: (0, 0),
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
    /// The physics of the environments runs in parallel on the rayon pool the caller runs on, if
    /// any; the results do not depend on the number of threads.
    pub fn step(&mut self, actions: &[f32]) {
        let nu = self.nu();
        assert_eq!(actions.len(), self.envs() * nu, "actions must be [envs, nu]");
        for i in 0..self.envs() {
            self.costs[i] = self.apply(i, &actions[i * nu..(i + 1) * nu]);
            self.before[i] = self.progress(i);
        }
        self.physics();
        for i in 0..self.envs() {
            self.score_step(i, self.costs[i], self.before[i]);
        }
    }

    /// Writes one environment's clipped action into its controls; returns its squared norm.
    fn apply(&mut self, i: usize, action: &[f32]) -> f64 {
        let (mut cost, mut clipped) = (0.0, 0);
        let ctrl = self.datas[i].ctrl_mut();
        for ((&a, range), &k) in action.iter().zip(&self.ctrl_range).zip(&self.ctrl_index) {
            let a = a as f64;
            let a = if a.is_finite() { a } else { 0.0 };
            let c = range.map_or(a, |(lo, hi)| a.clamp(lo, hi));
            clipped += u64::from(c != a);
            ctrl[k] = c;
            cost += c * c;
        }
        self.controls.0 += action.len() as u64;
        self.controls.1 += clipped;
        cost
    }

    /// `frame_skip` physics steps of every environment: in parallel when called on a rayon pool
    /// of several threads (the caller is one of them: no thread is added, nothing allocated), in
    /// turn from any other thread.
    fn physics(&mut self) {
        use rayon::prelude::*;
        let skip = self.task.frame_skip;
        let advance = |d: &mut MjData<Arc<MjModel>>| (0..skip).for_each(|_| d.step());
        let on_pool = rayon::current_thread_index().is_some() && rayon::current_num_threads() > 1;
        if self.datas.len() > 1 && on_pool {
            self.datas.par_iter_mut().with_max_len(1).for_each(advance);
        } else {
            self.datas.iter_mut().for_each(advance);
        }
    }

    /// The reward and the episode's end of environment `i` after its physics steps.
    fn score_step(&mut self, i: usize, cost: f64, before: f64) {
        let unstable = instability(&self.datas[i]);
        let mut v = (self.progress(i) - before) / self.action_dt;
        if let Progress::SubtreeVelocity { clip } = self.task.progress {
            v = v.clamp(-clip, clip);
        }
        let fell = self.health.fallen(&self.datas[i]);
        // The alive bonus (Gymnasium's healthy reward) pays every step that does not end in a fall.
        let alive = if fell { 0.0 } else { self.task.alive_bonus };
        let reward = if unstable.is_some() || !v.is_finite() { 0.0 } else { v - self.task.ctrl_cost * cost + alive };
        self.finish_step(i, reward, unstable, fell);
    }

    fn finish_step(&mut self, i: usize, reward: f64, unstable: Option<String>, fell: bool) {
        self.rewards[i] = reward as f32;
        self.ep_return[i] += reward;
        self.t[i] += 1;
        let exploded = unstable.is_some();
        if let Some(reason) = unstable {
            self.note_explosion(reason);
        }
        self.terminated[i] = fell || exploded || self.invalid.is_some();
        self.truncated[i] = !self.terminated[i] && self.t[i] >= self.task.episode_steps;
        if !exploded && self.invalid.is_none() {
            self.obs.write(i, &self.layout, &self.datas[i]);
        }
        if self.terminated[i] || self.truncated[i] {
            self.terminal_obs.copy_env(i, &self.obs);
            self.episodes.push(Episode { ret: self.ep_return[i], len: self.t[i], exploded });
            self.reset(i);
        }
    }

    /// These environments for an evaluation: any exploded episode makes the species invalid.
    pub fn strict(mut self) -> VecEnv {
        self.explosions_allowed = 0;
        self
    }

    /// Counts an exploded episode; the species is invalid once more than `explosions_allowed`
    /// and more than a tenth of its episodes have exploded (a robot that explodes on its own does
    /// so in every episode; one that a violent policy drives into a rare instability does not).
    fn note_explosion(&mut self, reason: String) {
        self.exploded += 1;
        let finished = self.episodes.len() + 1;
        if self.exploded > self.explosions_allowed && self.exploded * 10 > finished {
            let why = format!("unstable physics in {} of {finished} episodes (last: {reason})", self.exploded);
            self.invalid.get_or_insert(why);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CART: &str = r#"<mujoco><worldbody><body name="cart"><joint name="s" type="slide" axis="1 0 0"/>
        <geom type="box" size="0.1 0.1 0.1" mass="1"/></body></worldbody>
        <actuator><motor joint="s"/></actuator></mujoco>"#;

    fn env() -> VecEnv {
        let task = TaskConfig::named("forward", None).unwrap();
        let s = Species::new(&Document::parse_str(CART, "cart").unwrap(), &task).unwrap();
        VecEnv::new(&s, &task, 2, 0)
    }

    /// What `finish_step` does for an exploded episode.
    fn explode(e: &mut VecEnv) {
        e.note_explosion("test".into());
        e.episodes.push(Episode { ret: 0.0, len: 1, exploded: true });
    }

    #[test]
    fn a_rare_explosion_is_tolerated_and_a_repeated_one_makes_the_species_invalid() {
        let mut e = env();
        for _ in 0..EXPLOSIONS_ALLOWED {
            explode(&mut e);
        }
        assert!(e.invalid.is_none(), "{} explosions are allowed", EXPLOSIONS_ALLOWED);
        explode(&mut e);
        assert!(e.invalid.as_deref().is_some_and(|w| w.contains("3 of 3 episodes")), "{:?}", e.invalid);
        // Among many healthy episodes, three explosions are rare: not invalid.
        let mut e = env();
        e.episodes = vec![Episode { ret: 1.0, len: 10, exploded: false }; 100];
        for _ in 0..3 {
            explode(&mut e);
        }
        assert!(e.invalid.is_none());
        for _ in 0..9 {
            explode(&mut e);
        }
        assert!(e.invalid.as_deref().is_some_and(|w| w.contains("12 of 112")), "{:?}", e.invalid);
    }

    #[test]
    fn controls_beyond_the_ctrlrange_are_clipped_and_counted() {
        let limited =
            CART.replace("<motor joint=\"s\"/>", "<motor joint=\"s\" ctrlrange=\"-1 1\" ctrllimited=\"true\"/>");
        let task = TaskConfig::named("forward", None).unwrap();
        let s = Species::new(&Document::parse_str(&limited, "cart").unwrap(), &task).unwrap();
        let mut e = VecEnv::new(&s, &task, 2, 0);
        e.step(&[2.0, 0.5]);
        e.step(&[-1.5, f32::NAN]);
        // 2.0 and -1.5 are clipped to ±1; 0.5 is in range and NaN is written as 0.
        assert_eq!(e.controls, (4, 2));
        assert_eq!(e.datas[0].ctrl()[0], -1.0);
        // Without a ctrlrange nothing is clipped.
        let mut e = env();
        e.step(&[2.0, -3.0]);
        assert_eq!(e.controls, (2, 0));
    }

    /// Steps the cheetah asset's environments on a pool of `threads` with the same actions.
    fn trajectory(threads: usize) -> (Vec<f32>, Vec<f32>, usize) {
        let task = TaskConfig::named("cheetah", None).unwrap();
        let doc = Document::load(std::path::Path::new("assets/cheetah.xml")).unwrap();
        let s = Species::new(&doc, &task).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut e = VecEnv::new(&s, &task, 4, 7);
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let mut rewards = Vec::new();
            for _ in 0..300 {
                let a: Vec<f32> = (0..e.envs() * e.nu()).map(|_| rng.random_range(-1.0..1.0)).collect();
                e.step(&a);
                rewards.extend(&e.rewards);
            }
            (rewards, [e.obs.root.clone(), e.obs.body.clone(), e.obs.joint.clone()].concat(), e.episodes.len())
        })
    }

    #[test]
    fn environments_stepped_in_parallel_give_the_same_trajectories_as_in_turn() {
        let (one, two) = (trajectory(1), trajectory(2));
        assert!(one.0.iter().any(|&r| r != 0.0), "the robot moved");
        assert_eq!(one, two, "rewards, observations and episodes do not depend on the threads");
    }
}
