//! PPO training of the graph policy on one species: rollouts of B environments in lockstep (one
//! batched forward per env step), GAE with truncation bootstrap, clipped PPO over minibatches of
//! truncated back-propagation chunks (Γ steps replayed from the stored GRU state), Adam with a
//! global grad-norm clip and the KL-adaptive learning rate.

use super::adam::Adam;
use super::floats;
use super::gnn::{GraphTensors, KINDS, obs_tensors};
use super::net::{Net, NetConfig, Plan};
use super::normalize::RunningNorm;
use super::ppo::{GaeConfig, Trajectory, adapt_lr, clipped_surrogate, gae};
use crate::sim::obs::{ObsBuffers, features};
use crate::sim::{Species, VecEnv};
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Kind, Tensor};

/// PPO settings (defaults: the reference implementation's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PpoConfig {
    /// Environment steps per update (over all environments).
    pub steps_per_update: usize,
    /// Epochs over each batch.
    pub epochs: usize,
    /// Samples (env steps) per minibatch.
    pub minibatch: usize,
    /// Surrogate clip ε.
    pub clip: f64,
    /// Discount and GAE λ.
    pub gae: GaeConfig,
    /// Initial Adam learning rate.
    pub lr: f64,
    /// Target KL of the adaptive learning rate.
    pub target_kl: f64,
    /// Global grad-norm clip.
    pub max_grad_norm: f64,
    /// Entropy bonus weight.
    pub entropy: f64,
    /// Value loss weight.
    pub value_coef: f64,
    /// Truncated back-propagation length Γ.
    pub bptt: usize,
    /// Environments stepped in lockstep.
    pub envs: usize,
    /// The number format of the network's matrix products.
    #[serde(default)]
    pub precision: super::Precision,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            steps_per_update: 2000,
            epochs: 10,
            minibatch: 64,
            clip: 0.2,
            gae: GaeConfig::default(),
            lr: 3e-4,
            target_kl: 0.01,
            max_grad_norm: 5.0,
            entropy: 0.0,
            value_coef: 0.5,
            bptt: 4,
            envs: 8,
            precision: super::Precision::Fp32,
        }
    }
}

/// What one update measured.
#[derive(Debug, Clone, Serialize)]
pub struct UpdateStats {
    /// Environment steps in this update.
    pub steps: usize,
    /// Mean return of the episodes that finished during the rollout (NaN if none).
    pub mean_return: f64,
    /// Approximate KL between the old and the updated policy (over the last epoch's minibatches,
    /// so it measures where the epochs ended, not their average).
    pub kl: f64,
    /// Learning rate after adaptation.
    pub lr: f64,
    /// Mean surrogate loss.
    pub policy_loss: f64,
    /// Mean value loss.
    pub value_loss: f64,
    /// Episodes of the rollout that ended in unstable physics.
    pub exploded: usize,
    /// Seconds spent collecting the rollout.
    pub rollout_secs: f64,
    /// Seconds spent in the PPO epochs.
    pub optimize_secs: f64,
}

/// A policy being trained: network, optimizer, normalizers, learning rate.
pub struct Trainer {
    /// Parameters.
    pub vs: nn::VarStore,
    /// The network.
    pub net: Net,
    /// Observation statistics per kind.
    pub norms: Vec<RunningNorm>,
    /// Current learning rate.
    pub lr: f64,
    /// Settings.
    pub cfg: PpoConfig,
    /// The optimizer (its state is saved with checkpoints).
    pub opt: Adam,
}

/// The recorded rollout, stacked for training.
struct Batch {
    /// Per kind `[T, B, n, F]` normalized observations.
    obs: Vec<Tensor>,
    /// `[T, B, N, H]` GRU state before each step.
    hidden: Tensor,
    /// `[T, B]` episode starts (the state was zeroed before this step).
    starts: Tensor,
    actions: Tensor,
    logp: Tensor,
    adv: Tensor,
    returns: Tensor,
}

impl Trainer {
    /// A fresh policy.
    pub fn new(net: NetConfig, cfg: PpoConfig) -> Trainer {
        let vs = nn::VarStore::new(Device::Cpu);
        let mut net = Net::new(&vs.root(), net);
        net.set_precision(cfg.precision);
        let opt = Adam::new(&vs, cfg.lr);
        let norms = KINDS.iter().map(|&k| RunningNorm::new(features(k))).collect();
        Trainer { vs, net, norms, lr: cfg.lr, cfg, opt }
    }

    /// Replaces the settings (a loaded checkpoint trained on with this run's), keeping the
    /// learning rate.
    pub fn configure(&mut self, cfg: PpoConfig) {
        self.net.set_precision(cfg.precision);
        self.cfg = cfg;
    }

    /// Steps per replayed chunk: Γ for a recurrent network, 1 for a feed-forward one (its samples
    /// are independent).
    fn chunk_len(&self) -> usize {
        if self.net.recurrent() { self.cfg.bptt.max(1) } else { 1 }
    }

    /// Normalized network inputs; `update` first adds the observations to the statistics.
    fn obs_tensors(&mut self, obs: &ObsBuffers, env: &VecEnv, update: bool) -> Vec<Tensor> {
        if update {
            let bufs = [&obs.root, &obs.body, &obs.joint, &obs.tendon];
            self.norms.iter_mut().zip(bufs).for_each(|(n, b)| n.update(b));
        }
        obs_tensors(obs, &env.layout, Some(&self.norms))
    }

    /// Collects `steps_per_update` steps and performs one PPO update.
    pub fn update(&mut self, species: &Species, env: &mut VecEnv, hidden: &mut Tensor) -> UpdateStats {
        let g = GraphTensors::new(&species.graph, self.net.aggregation());
        let (episodes_before, exploded_before) = (env.episodes.len(), env.exploded);
        let t0 = std::time::Instant::now();
        let (batch, steps) = tch::no_grad(|| self.collect(&g, env, hidden));
        let rollout_secs = t0.elapsed().as_secs_f64();
        let finished: Vec<f64> =
            env.episodes[episodes_before..].iter().filter(|e| !e.exploded).map(|e| e.ret).collect();
        let mean_return =
            if finished.is_empty() { f64::NAN } else { finished.iter().sum::<f64>() / finished.len() as f64 };
        let t1 = std::time::Instant::now();
        let (kl, policy_loss, value_loss) = self.optimize(&g, &batch);
        let optimize_secs = t1.elapsed().as_secs_f64();
        self.lr = adapt_lr(self.lr, kl, self.cfg.target_kl);
        self.opt.lr = self.lr;
        let exploded = env.exploded - exploded_before;
        UpdateStats {
            steps,
            mean_return,
            kl,
            lr: self.lr,
            policy_loss,
            value_loss,
            exploded,
            rollout_secs,
            optimize_secs,
        }
    }

    fn collect(&mut self, g: &GraphTensors, env: &mut VecEnv, hidden: &mut Tensor) -> (Batch, usize) {
        let b = env.envs();
        let gamma = self.chunk_len();
        let t_len = (self.cfg.steps_per_update.div_ceil(b)).div_ceil(gamma) * gamma;
        let (mut obs_t, mut hid_t, mut starts, mut acts, mut logps) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut tr = Trajectory { envs: b, ..Default::default() };
        let plan = self.net.plan(g);
        // The carried state is replayed as stored: nothing is zeroed before the first step.
        let mut start = vec![0f32; b];
        for _ in 0..t_len {
            let obs = self.obs_tensors(&env.obs, env, true);
            let step = self.net.step_planned(&plan, g, &obs, hidden);
            let std = step.log_std.exp();
            let action = &step.mean + step.mean.randn_like() * &std;
            let logp = log_prob(&action, &step.mean, &step.log_std);
            let flat: Vec<f32> = floats(&action.flatten(0, -1));
            env.step(&flat);
            tr.rewards.extend_from_slice(&env.rewards);
            tr.values.extend(floats(&step.value));
            tr.terminated.extend_from_slice(&env.terminated);
            tr.truncated.extend_from_slice(&env.truncated);
            tr.bootstrap.extend(self.bootstrap_values(&plan, g, env, &step.hidden));
            obs_t.push(obs);
            hid_t.push(hidden.shallow_clone());
            starts.push(Tensor::from_slice(&start));
            acts.push(action);
            logps.push(logp);
            let done: Vec<f32> = (0..b).map(|i| (env.terminated[i] || env.truncated[i]) as u8 as f32).collect();
            start = done.clone();
            let keep = Tensor::from_slice(&done.iter().map(|d| 1.0 - d).collect::<Vec<f32>>()).view([b as i64, 1, 1]);
            *hidden = step.hidden * keep;
        }
        let last = self.obs_tensors(&env.obs, env, false);
        tr.last_values = floats(&self.net.step_planned(&plan, g, &last, hidden).value);
        let (adv, ret) = gae(&tr, self.cfg.gae);
        let adv = Tensor::from_slice(&adv);
        let adv = (&adv - adv.mean(Kind::Float)) / (adv.std(true) + 1e-8);
        let stack_kind = |k: usize| Tensor::stack(&obs_t.iter().map(|o| o[k].shallow_clone()).collect::<Vec<_>>(), 0);
        let batch = Batch {
            obs: (0..KINDS.len()).map(stack_kind).collect(),
            hidden: Tensor::stack(&hid_t, 0),
            starts: Tensor::stack(&starts, 0),
            actions: Tensor::stack(&acts, 0),
            logp: Tensor::stack(&logps, 0),
            adv: adv.view([t_len as i64, b as i64]),
            returns: Tensor::from_slice(&ret).view([t_len as i64, b as i64]),
        };
        (batch, t_len * b)
    }

    /// V(last observation) of environments cut by the time limit in the last step.
    fn bootstrap_values(&mut self, plan: &Plan, g: &GraphTensors, env: &VecEnv, hidden: &Tensor) -> Vec<f32> {
        if !env.truncated.iter().any(|&t| t) {
            return vec![0.0; env.envs()];
        }
        let obs = self.obs_tensors(&env.terminal_obs, env, false);
        floats(&self.net.step_planned(plan, g, &obs, hidden).value)
    }

    fn optimize(&mut self, g: &GraphTensors, batch: &Batch) -> (f64, f64, f64) {
        let gamma = self.chunk_len() as i64;
        let t_len = batch.adv.size()[0];
        let b = batch.adv.size()[1];
        let chunks = (t_len / gamma) * b;
        let per_mb = (self.cfg.minibatch as i64 / gamma).max(1);
        let (mut pl_sum, mut vl_sum, mut n) = (0.0, 0.0, 0.0);
        let mut kl_last = (0.0, 0.0);
        for epoch in 0..self.cfg.epochs {
            let perm = Tensor::randperm(chunks, (Kind::Int64, Device::Cpu));
            for mb in perm.split(per_mb, 0) {
                let (loss, kl, pl, vl) = self.chunk_loss(g, batch, &mb, gamma, b);
                self.opt.backward_step_clip_norm(&loss, self.cfg.max_grad_norm);
                if epoch + 1 == self.cfg.epochs {
                    kl_last = (kl_last.0 + kl, kl_last.1 + 1.0);
                }
                pl_sum += pl;
                vl_sum += vl;
                n += 1.0;
            }
        }
        (kl_last.0 / kl_last.1, pl_sum / n, vl_sum / n)
    }

    /// The PPO loss of a set of chunks (chunk c = time block c / B, environment c % B).
    fn chunk_loss(
        &self,
        g: &GraphTensors,
        batch: &Batch,
        chunks: &Tensor,
        gamma: i64,
        b: i64,
    ) -> (Tensor, f64, f64, f64) {
        let t0 = chunks.divide_scalar_mode(b, "floor") * gamma;
        let env = chunks.remainder(b);
        let pick = |x: &Tensor, t: &Tensor| {
            let flat = x.flatten(0, 1);
            flat.index_select(0, &(t * b + &env))
        };
        let mut h = pick(&batch.hidden, &t0).detach();
        let (mut pl, mut vl, mut kl, mut ent) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for k in 0..gamma {
            let t = &t0 + k;
            let start = pick(&batch.starts, &t).view([-1, 1, 1]);
            h = &h * (1.0 - start);
            let obs: Vec<Tensor> = batch.obs.iter().map(|o| pick(o, &t)).collect();
            let step = self.net.step(g, &obs, &h);
            let logp = log_prob(&pick(&batch.actions, &t), &step.mean, &step.log_std);
            let old = pick(&batch.logp, &t);
            let adv = pick(&batch.adv, &t);
            pl.push(clipped_surrogate(&(&logp - &old).exp(), &adv, self.cfg.clip));
            vl.push((step.value - pick(&batch.returns, &t)).square().mean(Kind::Float));
            kl.push((old - &logp).mean(Kind::Float));
            ent.push(step.log_std.sum(Kind::Float));
            h = step.hidden;
        }
        let mean = |v: Vec<Tensor>| Tensor::stack(&v, 0).mean(Kind::Float);
        let (pl, vl, kl, ent) = (mean(pl), mean(vl), mean(kl), mean(ent));
        let loss = &pl + self.cfg.value_coef * &vl - self.cfg.entropy * ent;
        (loss, kl.double_value(&[]), pl.double_value(&[]), vl.double_value(&[]))
    }

    /// Sets the learning rate.
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
        self.opt.lr = lr;
    }

    /// The action for the current observations: the Gaussian mean, or a sample as in training
    /// (`stochastic`).
    /// `plan` is [`Net::plan`] of the graph with the current weights (`None`: made here).
    pub fn act(
        &mut self,
        g: &GraphTensors,
        plan: Option<&Plan>,
        env: &VecEnv,
        hidden: &Tensor,
        stochastic: bool,
    ) -> (Vec<f32>, Tensor) {
        let obs = self.obs_tensors(&env.obs, env, false);
        let step = tch::no_grad(|| match plan {
            Some(p) => self.net.step_planned(p, g, &obs, hidden),
            None => self.net.step(g, &obs, hidden),
        });
        let action = if stochastic {
            &step.mean + step.mean.randn_like() * step.log_std.exp()
        } else {
            step.mean.shallow_clone()
        };
        (floats(&action.flatten(0, -1)), step.hidden)
    }
}

/// Log-density of actions under diagonal Gaussians, summed over actuators: `[B]`.
pub fn log_prob(action: &Tensor, mean: &Tensor, log_std: &Tensor) -> Tensor {
    let z = (action - mean) / log_std.exp();
    let per: Tensor = z.square() * -0.5 - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln();
    per.sum_dim_intlist(&[-1i64][..], false, Kind::Float)
}

/// How a policy acts in an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Acting {
    /// The Gaussian mean (deterministic).
    Mean,
    /// Samples, as in training (libtorch's generator seeded from the evaluation's seed).
    Sample,
}

/// Runs `episodes` episodes with the policy, in rounds of up to `sim::rollout::MAX_LOCKSTEP`
/// environments in lockstep.
pub fn evaluate(
    trainer: &mut Trainer,
    species: &Species,
    task: &crate::sim::TaskConfig,
    episodes: usize,
    seed: u64,
    acting: Acting,
) -> crate::sim::rollout::RolloutResult {
    if acting == Acting::Sample {
        tch::manual_seed(seed as i64);
    }
    let stochastic = acting == Acting::Sample;
    crate::sim::rollout::in_rounds(episodes, seed, |n, s| evaluate_round(trainer, species, task, n, s, stochastic))
}

fn evaluate_round(
    trainer: &mut Trainer,
    species: &Species,
    task: &crate::sim::TaskConfig,
    episodes: usize,
    seed: u64,
    stochastic: bool,
) -> crate::sim::rollout::RolloutResult {
    let mut env = VecEnv::new(species, task, episodes.max(1), seed).strict();
    let g = GraphTensors::new(&species.graph, trainer.net.aggregation());
    let mut hidden = trainer.net.zero_state(&g, env.envs() as i64);
    let mut first: Vec<Option<crate::sim::Episode>> = vec![None; env.envs()];
    let plan = tch::no_grad(|| trainer.net.plan(&g));
    while first.iter().any(Option::is_none) && env.invalid.is_none() {
        let (a, h) = trainer.act(&g, Some(&plan), &env, &hidden, stochastic);
        let before = env.episodes.len();
        env.step(&a);
        let mut done = env.episodes[before..].iter();
        let mut keep = vec![1f32; env.envs()];
        for (i, slot) in first.iter_mut().enumerate() {
            if env.terminated[i] || env.truncated[i] {
                let e = done.next().copied();
                slot.get_or_insert_with(|| e.expect("a finished episode was recorded"));
                keep[i] = 0.0;
            }
        }
        hidden = h * Tensor::from_slice(&keep).view([env.envs() as i64, 1, 1]);
    }
    let eps: Vec<_> = first.into_iter().flatten().collect();
    crate::sim::rollout::RolloutResult::from_episodes(&eps, &env)
}
