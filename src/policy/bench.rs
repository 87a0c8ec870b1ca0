//! Measurements behind `nge bench policy` and `nge bench train`: the batched forward's cost per
//! environment step, the PPO update's cost per sample, and end-to-end training throughput.

use super::gnn::{GraphTensors, obs_tensors};
use super::net::{Net, NetConfig};
use super::train::{PpoConfig, Trainer};
use crate::sim::rollout::bench as sim_bench;
use crate::sim::{Species, TaskConfig, VecEnv};
use serde::Serialize;
use std::time::Instant;
use tch::{Device, nn};

/// Forward cost at one batch size.
#[derive(Debug, Clone, Serialize)]
pub struct ForwardCost {
    /// Environments per forward.
    pub batch: usize,
    /// Microseconds per forward call.
    pub us_per_call: f64,
    /// Microseconds per environment step (per call / batch).
    pub us_per_env_step: f64,
}

/// `nge bench policy`'s numbers.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyBench {
    /// Forward cost at B = 1, 8, 32.
    pub forward: Vec<ForwardCost>,
    /// PPO update (10 epochs, forward and backward) per sample and epoch, microseconds.
    pub train_us_per_sample: f64,
    /// Simulation cost per environment step (VecEnv, 8 envs), microseconds.
    pub sim_us_per_env_step: f64,
    /// Forward at B = 32 over simulation, per environment step.
    pub forward32_over_sim: f64,
}

/// Forward cost of a network on a species at a batch size, over about `seconds`, as the rollout
/// runs it (the network's per-graph plan made once).
pub fn forward_cost(species: &Species, task: &TaskConfig, net: &NetConfig, batch: usize, seconds: f64) -> ForwardCost {
    let vs = nn::VarStore::new(Device::Cpu);
    let net = Net::new(&vs.root(), net.clone());
    let g = GraphTensors::new(&species.graph, net.aggregation());
    let env = VecEnv::new(species, task, batch, 0);
    let obs = obs_tensors(&env.obs, &env.layout, None);
    let h = net.zero_state(&g, batch as i64);
    let start = Instant::now();
    let mut calls = 0usize;
    tch::no_grad(|| {
        let plan = net.plan(&g);
        while start.elapsed().as_secs_f64() < seconds {
            let _ = net.step_planned(&plan, &g, &obs, &h);
            calls += 1;
        }
    });
    let us = start.elapsed().as_secs_f64() * 1e6 / calls.max(1) as f64;
    ForwardCost { batch, us_per_call: us, us_per_env_step: us / batch as f64 }
}

/// PPO updates with `cfg` on a fresh policy: one to warm up, then `measured` whose times and
/// steps are summed.
pub fn updates(
    species: &Species,
    task: &TaskConfig,
    net: NetConfig,
    cfg: PpoConfig,
    measured: usize,
) -> super::train::UpdateStats {
    let envs = cfg.envs;
    let mut trainer = Trainer::new(net, cfg);
    let mut env = VecEnv::new(species, task, envs, 0);
    let g = GraphTensors::new(&species.graph, trainer.net.aggregation());
    let mut hidden = trainer.net.zero_state(&g, envs as i64);
    let mut total = trainer.update(species, &mut env, &mut hidden);
    for i in 0..measured {
        let u = trainer.update(species, &mut env, &mut hidden);
        if i == 0 {
            total = u;
        } else {
            total.steps += u.steps;
            total.rollout_secs += u.rollout_secs;
            total.optimize_secs += u.optimize_secs;
        }
    }
    total
}

/// Everything `nge bench policy` reports, for one network.
pub fn policy_bench(species: &Species, task: &TaskConfig, net: &NetConfig, seconds: f64) -> PolicyBench {
    tch::set_num_threads(1);
    let forward: Vec<ForwardCost> = [1, 8, 32].iter().map(|&b| forward_cost(species, task, net, b, seconds)).collect();
    let cfg = PpoConfig { envs: 8, ..PpoConfig::default() };
    let epochs = cfg.epochs as f64;
    let u = updates(species, task, net.clone(), cfg, 1);
    let sim = sim_bench(species, task, 8, seconds);
    let sim_us = 1e6 / sim.env_steps_per_s;
    PolicyBench {
        train_us_per_sample: u.optimize_secs * 1e6 / (u.steps as f64 * epochs),
        sim_us_per_env_step: sim_us,
        forward32_over_sim: forward[2].us_per_env_step / sim_us,
        forward,
    }
}

/// `nge bench train`'s numbers.
#[derive(Debug, Clone, Serialize)]
pub struct TrainBench {
    /// Environment steps in the iteration.
    pub steps: usize,
    /// Environment steps per second, rollout and update together.
    pub env_steps_per_s: f64,
    /// Seconds collecting the rollout.
    pub rollout_secs: f64,
    /// Seconds in the PPO epochs.
    pub optimize_secs: f64,
    /// The VecEnv's pure simulation rate (8 envs), for comparison.
    pub sim_env_steps_per_s: f64,
    /// `env_steps_per_s / sim_env_steps_per_s`.
    pub fraction_of_sim: f64,
    /// The network measured.
    pub net: NetConfig,
    /// The PPO settings measured.
    pub ppo: PpoConfig,
    /// libtorch threads.
    pub threads: i32,
    /// Forward and backward FLOPs per sample, counted from the layer shapes (see `flops`).
    pub flops_per_sample: f64,
    /// The update's achieved rate: `flops_per_sample × samples × epochs / optimize_secs`, GFLOP/s.
    pub update_gflops: f64,
    /// libtorch's fp32 matrix-product rate in this process on a shape of a graph network's
    /// update (6656 × 128 by 128 × 192: 512 samples × 13 nodes), GFLOP/s.
    pub peak_gflops_fp32: f64,
    /// The same in bf16 (AMX / AVX-512-BF16 where the CPU has them), GFLOP/s.
    pub peak_gflops_bf16: f64,
    /// The fp32 rate on this network's own largest per-sample product at its minibatch, GFLOP/s.
    pub own_shape_gflops_fp32: f64,
    /// The same in bf16, GFLOP/s.
    pub own_shape_gflops_bf16: f64,
}

/// PPO iterations with `cfg` (libtorch threads as set by the caller), end to end: one to warm up,
/// then two measured.
pub fn train_bench(species: &Species, task: &TaskConfig, net: NetConfig, cfg: PpoConfig) -> TrainBench {
    let envs = cfg.envs;
    let u = updates(species, task, net.clone(), cfg.clone(), 2);
    let total = u.rollout_secs + u.optimize_secs;
    let sim = sim_bench(species, task, envs, 2.0).env_steps_per_s;
    let rate = u.steps as f64 / total;
    let g = GraphTensors::new(&species.graph, super::gnn::Aggregation::Mean);
    let flops_per_sample = super::flops::per_sample(&net, &g, cfg.minibatch);
    let update_gflops = flops_per_sample * u.steps as f64 * cfg.epochs as f64 / u.optimize_secs / 1e9;
    let (m, k, n) = largest_product(&net, &g, cfg.minibatch as i64);
    TrainBench {
        flops_per_sample,
        update_gflops,
        peak_gflops_fp32: super::flops::matmul_gflops(6656, 128, 192, tch::Kind::Float, 1.0),
        peak_gflops_bf16: super::flops::matmul_gflops(6656, 128, 192, tch::Kind::BFloat16, 1.0),
        own_shape_gflops_fp32: super::flops::matmul_gflops(m, k, n, tch::Kind::Float, 1.0),
        own_shape_gflops_bf16: super::flops::matmul_gflops(m, k, n, tch::Kind::BFloat16, 1.0),
        steps: u.steps,
        env_steps_per_s: rate,
        rollout_secs: u.rollout_secs,
        optimize_secs: u.optimize_secs,
        sim_env_steps_per_s: sim,
        fraction_of_sim: rate / sim,
        net,
        ppo: cfg,
        threads: tch::get_num_threads(),
    }
}

/// The shape `[m, k] × [k, n]` of a network's largest per-sample matrix product in an update.
fn largest_product(net: &NetConfig, g: &GraphTensors, mb: i64) -> (i64, i64, i64) {
    let nodes = g.nodes();
    match net {
        NetConfig::Hyper(c) => {
            let inputs: i64 =
                (0..4).map(|k| g.counts[k] * (crate::sim::obs::features(super::gnn::KINDS[k]) as i64 + 1)).sum();
            (mb, inputs, c.hidden)
        }
        NetConfig::Transformer(c) => (mb * nodes, c.width, c.ff.max(3 * c.width)),
        NetConfig::Gnn(c) => (mb * nodes, c.obs_embed + c.attr_embed + c.hidden, 3 * c.hidden),
        NetConfig::Mlp(c) => (mb, c.inputs, c.hidden),
    }
}
