//! `rollout` and `bench sim`: commands that simulate a robot in a task.

use crate::mjcf::Document;
use crate::policy::train::Acting;
use crate::sim::rollout::{FixedPolicy, bench, rollout};
use crate::sim::{Axis, Species, TaskConfig};
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};

/// A robot in a task: the arguments every simulating command takes.
#[derive(Debug, Args)]
pub struct RobotTask {
    /// The robot (MJCF).
    pub file: PathBuf,
    /// The task: fish, walker, cheetah (the robot in that template's world) or forward (the
    /// robot's own world, rewarded for root velocity along --axis). `rollout` of a file written by
    /// `nge export` may leave it out: the task comes from the policy's manifest.json.
    #[arg(long)]
    pub task: Option<String>,
    /// Direction of progress (default: y for fish, x otherwise).
    #[arg(long, value_enum)]
    pub axis: Option<Axis>,
    /// A TOML file overriding the task's settings (frame_skip, episode_steps, timestep,
    /// ctrl_cost, fall_height, reset_noise, progress).
    #[arg(long)]
    pub task_config: Option<PathBuf>,
}

impl RobotTask {
    /// The task's configuration and the robot composed into it, compiled.
    pub fn load(&self) -> Result<(Species, TaskConfig)> {
        self.load_with(None)
    }

    /// As [`RobotTask::load`]; without --task, the task of an exported policy's manifest (the
    /// file is then simulated as the world it already is).
    pub fn load_with(&self, policy: Option<&Path>) -> Result<(Species, TaskConfig)> {
        let manifest = policy.map(|p| p.join("manifest.json")).filter(|m| m.is_file());
        let mut task = match (&self.task, manifest) {
            (Some(t), _) => super::named_task(t, self.axis)?,
            (None, Some(m)) => {
                let text = std::fs::read_to_string(&m).with_context(|| format!("cannot read {}", m.display()))?;
                let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}", m.display()))?;
                let task: TaskConfig = serde_json::from_value(v["task"].clone())
                    .with_context(|| format!("{}: no task in the manifest", m.display()))?;
                TaskConfig { own_world: true, axis: self.axis.unwrap_or(task.axis), ..task }
            }
            (None, None) => return Err(super::Usage("--task is required".into()).into()),
        };
        if let Some(p) = &self.task_config {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            task = task.with_overrides(&text, &p.display().to_string())?;
        }
        let doc = Document::load(&self.file)?;
        Ok((Species::new(&doc, &task)?, task))
    }
}

/// `nge rollout`.
#[derive(Debug, Args)]
pub struct RolloutArgs {
    /// The robot and the task.
    #[command(flatten)]
    pub robot: RobotTask,
    /// The policy: zero, random, or a folder written by `nge train` (its mean action is used,
    /// unless --stochastic).
    #[arg(long, default_value = "zero")]
    pub policy: String,
    /// Sample actions from a trained policy's Gaussian as training does, instead of taking its
    /// mean.
    #[arg(long)]
    pub stochastic: bool,
    /// Episodes to run.
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Seed of the reset noise and the random policy.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object: returns, lengths, invalid, exploded, controls and clipped.
    #[arg(long)]
    pub json: bool,
}

/// `nge bench ...`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Raw mj_step rate against the VecEnv's env-steps per second, in one process.
    #[command(after_help = "Example:\n  nge bench sim assets/cheetah.xml --task cheetah --envs 8 --json")]
    Sim(BenchSimArgs),
    /// Policy forward cost per env step at B = 1, 8, 32 and PPO update cost per sample, beside
    /// the simulation cost.
    #[command(after_help = "Example:\n  nge bench policy assets/cheetah.xml --task cheetah --json")]
    Policy(BenchPolicyArgs),
    /// End-to-end training throughput of one PPO iteration of 2000 steps.
    #[command(after_help = "Example:\n  nge bench train assets/cheetah.xml --task cheetah --json")]
    Train(BenchTrainArgs),
    /// The search's cost per child outside training: a compile, and a mutation with and without
    /// MuJoCo's plausibility check.
    #[command(after_help = "Example:\n  nge bench mutate assets/walker.xml --task walker --json")]
    Mutate(super::model::BenchMutateArgs),
}

/// `nge bench policy`.
#[derive(Debug, Args)]
pub struct BenchPolicyArgs {
    /// The robot and the task.
    #[command(flatten)]
    pub robot: RobotTask,
    /// The policy network (as `nge train --net`).
    #[arg(long, value_enum, default_value_t = crate::policy::net::NetKind::Hyper)]
    pub net: crate::policy::net::NetKind,
    /// Seconds per forward measurement.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `nge bench train`.
#[derive(Debug, Args)]
pub struct BenchTrainArgs {
    /// The robot and the task.
    #[command(flatten)]
    pub robot: RobotTask,
    /// Environments stepped in lockstep.
    #[arg(long, default_value_t = 8)]
    pub envs: usize,
    /// The policy network (as `nge train --net`).
    #[arg(long, value_enum, default_value_t = crate::policy::net::NetKind::Hyper)]
    pub net: crate::policy::net::NetKind,
    /// A TOML file overriding the network's settings (as `nge train --net-config`).
    #[arg(long)]
    pub net_config: Option<PathBuf>,
    /// PPO settings.
    #[command(flatten)]
    pub ppo: super::train::PpoArgs,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `nge bench policy FILE --task T`.
pub fn run_bench_policy(a: BenchPolicyArgs) -> Result<i32> {
    if !a.seconds.is_finite() || a.seconds <= 0.0 {
        return Err(super::Usage("--seconds must be positive".into()).into());
    }
    let (s, task) = a.robot.load()?;
    let g = crate::policy::GraphTensors::new(&s.graph, crate::policy::gnn::Aggregation::Mean);
    let b = crate::policy::bench::policy_bench(&s, &task, &a.net.config(&g), a.seconds);
    if a.json {
        println!("{}", serde_json::to_string(&b)?);
    } else {
        for f in &b.forward {
            println!(
                "forward B={:<3} {:8.1} us per call, {:7.2} us per env step",
                f.batch, f.us_per_call, f.us_per_env_step
            );
        }
        println!("PPO update: {:.2} us per sample and epoch", b.train_us_per_sample);
        println!(
            "simulation: {:.2} us per env step; forward at B=32 is {:.0}% of it",
            b.sim_us_per_env_step,
            b.forward32_over_sim * 100.0
        );
    }
    Ok(0)
}

/// `nge bench train FILE --task T`.
pub fn run_bench_train(a: BenchTrainArgs) -> Result<i32> {
    if a.envs == 0 || a.envs > 4096 {
        return Err(super::Usage("--envs must be in 1..=4096".into()).into());
    }
    let (s, task) = a.robot.load()?;
    let cfg = a.ppo.apply(crate::policy::train::PpoConfig { envs: a.envs, ..Default::default() })?;
    tch::set_num_threads(a.ppo.threads as i32);
    let g = crate::policy::GraphTensors::new(&s.graph, crate::policy::gnn::Aggregation::Mean);
    let net = super::train::net_config(a.net, &g, a.net_config.as_deref())?;
    let b = crate::policy::bench::train_bench(&s, &task, net, cfg);
    if a.json {
        println!("{}", serde_json::to_string(&b)?);
    } else {
        println!(
            "{} steps: {:.0} env steps/s end to end ({:.1}% of simulation's {:.0})",
            b.steps,
            b.env_steps_per_s,
            b.fraction_of_sim * 100.0,
            b.sim_env_steps_per_s
        );
        println!("rollout {:.2} s, PPO epochs {:.2} s", b.rollout_secs, b.optimize_secs);
    }
    Ok(0)
}

/// `nge bench sim`.
#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// The robot and the task.
    #[command(flatten)]
    pub robot: RobotTask,
    /// Environments stepped in lockstep.
    #[arg(long, default_value_t = 8)]
    pub envs: usize,
    /// Seconds per measurement.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `nge rollout FILE --task T`.
pub fn run_rollout(a: RolloutArgs) -> Result<i32> {
    if a.episodes == 0 || a.episodes > 100_000 {
        return Err(super::Usage("--episodes must be in 1..=100000".into()).into());
    }
    super::ensure_usage(
        !(a.stochastic && matches!(a.policy.as_str(), "zero" | "random")),
        "--stochastic needs a trained policy folder as --policy",
    )?;
    let policy_dir = Some(Path::new(&a.policy)).filter(|p| p.is_dir());
    let (s, task) = a.robot.load_with(policy_dir)?;
    let r = match a.policy.as_str() {
        "zero" => rollout(&s, &task, FixedPolicy::Zero, a.episodes, a.seed),
        "random" => rollout(&s, &task, FixedPolicy::Random, a.episodes, a.seed),
        dir => {
            let (mut trainer, _) = crate::policy::checkpoint::load(std::path::Path::new(dir))
                .with_context(|| format!("--policy '{dir}' is neither zero, random nor a trained policy folder"))?;
            let acting = if a.stochastic { Acting::Sample } else { Acting::Mean };
            crate::policy::train::evaluate(&mut trainer, &s, &task, a.episodes, a.seed, acting)
        }
    };
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        for (i, (ret, len)) in r.returns.iter().zip(&r.lengths).enumerate() {
            println!("episode {i}: return {ret:.3} over {len} steps");
        }
        if r.clipped > 0 {
            println!(
                "clipped to ctrlrange: {:.1}% of {} controls",
                100.0 * r.clipped as f64 / r.controls as f64,
                r.controls
            );
        }
        if let Some(why) = &r.invalid {
            println!("invalid: {why}");
        }
    }
    Ok(if r.invalid.is_some() { 3 } else { 0 })
}

/// `nge bench sim FILE --task T`.
pub fn run_bench_sim(a: BenchSimArgs) -> Result<i32> {
    if a.envs == 0 || a.envs > 4096 || !a.seconds.is_finite() || a.seconds <= 0.0 {
        return Err(super::Usage("--envs must be in 1..=4096 and --seconds positive".into()).into());
    }
    let (s, task) = a.robot.load()?;
    let b = bench(&s, &task, a.envs, a.seconds);
    if a.json {
        println!("{}", serde_json::to_string(&b)?);
    } else {
        println!("raw mj_step: {:.0} steps/s", b.raw_mj_steps_per_s);
        println!("VecEnv ({} envs, frame_skip {}): {:.0} env-steps/s", b.envs, b.frame_skip, b.env_steps_per_s);
        println!("overhead: {:.1}%", b.overhead * 100.0);
    }
    Ok(0)
}
