//! Fixed-policy rollouts (zero or uniform-random actions) and the simulation benchmark: the raw
//! `mj_step` rate of a model against the VecEnv's env-steps per second.

use super::compile::SimError;
use super::env::{Species, VecEnv};
use super::task::TaskConfig;
use crate::mjcf::Document;
use mujoco_rs::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// A policy that needs no training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FixedPolicy {
    /// All controls zero.
    Zero,
    /// Uniform in each actuator's ctrlrange (±1 when unlimited).
    Random,
}

/// What a rollout measured.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutResult {
    /// Return of each episode.
    pub returns: Vec<f64>,
    /// Length of each episode (actions).
    pub lengths: Vec<usize>,
    /// Why the species is invalid, or null.
    pub invalid: Option<String>,
    /// Episodes that ended in unstable physics (their returns are in `returns` too).
    pub exploded: usize,
    /// Controls the policy wrote (actions × actuators).
    pub controls: u64,
    /// How many of them lay beyond their actuator's ctrlrange and were clipped: a trained
    /// policy that clips most of its controls explores nothing there (its samples clip alike).
    pub clipped: u64,
}

impl RolloutResult {
    /// The result of finished episodes (one per environment), the environments' verdict and
    /// their count of clipped controls.
    pub fn from_episodes(eps: &[super::Episode], env: &VecEnv) -> RolloutResult {
        RolloutResult {
            returns: eps.iter().map(|e| e.ret).collect(),
            lengths: eps.iter().map(|e| e.len).collect(),
            invalid: env.invalid.clone(),
            exploded: eps.iter().filter(|e| e.exploded).count(),
            controls: env.controls.0,
            clipped: env.controls.1,
        }
    }

    /// The mean return of the episodes (0 when there are none).
    pub fn mean_return(&self) -> f64 {
        self.returns.iter().sum::<f64>() / self.returns.len().max(1) as f64
    }
}

/// Most environments one rollout round steps in lockstep (memory stays bounded for any count).
pub const MAX_LOCKSTEP: usize = 32;

/// Runs `episodes` episodes of a fixed policy: rounds of up to [`MAX_LOCKSTEP`] environments in
/// lockstep, one episode each.
pub fn rollout(species: &Species, task: &TaskConfig, policy: FixedPolicy, episodes: usize, seed: u64) -> RolloutResult {
    in_rounds(episodes, seed, |n, s| rollout_round(species, task, policy, n, s))
}

/// Runs `episodes` episodes as rounds of at most [`MAX_LOCKSTEP`]: `round(n, seed)` runs `n`
/// episodes in lockstep. Stops early when the species turns out invalid.
pub fn in_rounds(episodes: usize, seed: u64, mut round: impl FnMut(usize, u64) -> RolloutResult) -> RolloutResult {
    let mut all =
        RolloutResult { returns: Vec::new(), lengths: Vec::new(), invalid: None, exploded: 0, controls: 0, clipped: 0 };
    let mut k = 0u64;
    while all.returns.len() < episodes.max(1) && all.invalid.is_none() {
        let n = (episodes.max(1) - all.returns.len()).min(MAX_LOCKSTEP);
        let r = round(n, seed.wrapping_add(k.wrapping_mul(0x5851_F42D)));
        let short = r.returns.len() < n;
        all.returns.extend(r.returns);
        all.lengths.extend(r.lengths);
        all.exploded += r.exploded;
        all.controls += r.controls;
        all.clipped += r.clipped;
        all.invalid = r.invalid;
        if short && all.invalid.is_none() {
            break;
        }
        k += 1;
    }
    all
}

fn rollout_round(
    species: &Species,
    task: &TaskConfig,
    policy: FixedPolicy,
    episodes: usize,
    seed: u64,
) -> RolloutResult {
    let mut env = VecEnv::new(species, task, episodes.max(1), seed).strict();
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(1));
    let mut actions = vec![0.0f32; env.envs() * env.nu()];
    let mut done = vec![false; env.envs()];
    let mut out = vec![None; env.envs()];
    while out.iter().any(Option::is_none) && env.invalid.is_none() {
        if policy == FixedPolicy::Random {
            actions.iter_mut().for_each(|a| *a = rng.random_range(-1.0f32..=1.0));
        }
        let before = env.episodes.len();
        env.step(&actions);
        let mut finished = env.episodes[before..].iter();
        for i in 0..env.envs() {
            if (env.terminated[i] || env.truncated[i]) && !done[i] {
                done[i] = true;
                out[i] = finished.next().copied();
            } else if env.terminated[i] || env.truncated[i] {
                finished.next();
            }
        }
    }
    let eps: Vec<_> = out.into_iter().flatten().collect();
    RolloutResult::from_episodes(&eps, &env)
}

/// Rolls out many species at once on the rayon pool, one species per worker.
pub fn rollout_many(
    species: &[Document],
    task: &TaskConfig,
    policy: FixedPolicy,
    episodes: usize,
    seed: u64,
) -> Vec<Result<RolloutResult, SimError>> {
    species.par_iter().map(|doc| Species::new(doc, task).map(|s| rollout(&s, task, policy, episodes, seed))).collect()
}

/// The simulation benchmark's numbers.
#[derive(Debug, Clone, Serialize)]
pub struct SimBench {
    /// Raw `mj_step` calls per second (tight loop, no observation work).
    pub raw_mj_steps_per_s: f64,
    /// VecEnv environment steps (actions) per second, summed over environments.
    pub env_steps_per_s: f64,
    /// MuJoCo steps per environment step.
    pub frame_skip: usize,
    /// Environments.
    pub envs: usize,
    /// `1 - env_steps_per_s * frame_skip / raw_mj_steps_per_s`.
    pub overhead: f64,
}

/// Measures the raw step rate and the VecEnv rate for about `seconds` in all, interleaved in
/// three rounds (the best round of each counts, so a busy moment does not decide the result).
pub fn bench(species: &Species, task: &TaskConfig, envs: usize, seconds: f64) -> SimBench {
    let mut env = VecEnv::new(species, task, envs, 0);
    let actions = vec![0.0f32; env.envs() * env.nu()];
    let (mut raw, mut env_rate) = (0.0f64, 0.0f64);
    let start = (env.data(0).qpos().to_vec(), env.data(0).qvel().to_vec());
    let episode = task.episode_steps * task.frame_skip;
    for _ in 0..3 {
        raw = raw.max(raw_rate(&species.model, &start, episode, seconds / 6.0));
        env_rate = env_rate.max(env_rate_for(&mut env, &actions, seconds / 6.0));
    }
    SimBench {
        raw_mj_steps_per_s: raw,
        env_steps_per_s: env_rate,
        frame_skip: task.frame_skip,
        envs,
        overhead: 1.0 - env_rate * task.frame_skip as f64 / raw,
    }
}

fn env_rate_for(env: &mut VecEnv, actions: &[f32], seconds: f64) -> f64 {
    let start = Instant::now();
    let mut steps = 0usize;
    while start.elapsed().as_secs_f64() < seconds {
        env.step(actions);
        steps += env.envs();
    }
    steps as f64 / start.elapsed().as_secs_f64()
}

/// `mj_step` in a tight loop from the same kind of state the VecEnv starts its episodes in (the
/// physics of a moving robot costs more than of one at rest), restarting every episode.
fn raw_rate(model: &MjModel, init: &(Vec<f64>, Vec<f64>), episode: usize, seconds: f64) -> f64 {
    let mut data = MjData::new(model);
    let restart = |d: &mut MjData<&MjModel>| {
        d.reset();
        d.qpos_mut().copy_from_slice(&init.0);
        d.qvel_mut().copy_from_slice(&init.1);
    };
    restart(&mut data);
    let start = Instant::now();
    let mut steps = 0usize;
    while start.elapsed().as_secs_f64() < seconds {
        for _ in 0..100 {
            data.step();
        }
        steps += 100;
        if steps % episode.max(100) < 100 {
            restart(&mut data);
        }
    }
    steps as f64 / start.elapsed().as_secs_f64()
}
