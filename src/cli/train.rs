//! `nge train`: PPO on a fixed design, with checkpoints, metrics and a progress bar.

use crate::policy::train::{PpoConfig, Trainer};
use crate::policy::{GnnConfig, GraphTensors, checkpoint};
use crate::sim::VecEnv;
use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// `nge train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The robot and the task.
    #[command(flatten)]
    pub robot: super::simulate::RobotTask,
    /// Environment steps to train for (in all, counting steps before --resume).
    #[arg(long, default_value_t = 100_000)]
    pub steps: usize,
    /// Environments stepped in lockstep.
    #[arg(long, default_value_t = 8)]
    pub envs: usize,
    /// Seed of libtorch and of the environments.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder: policy.safetensors, stats.json, metrics.jsonl.
    #[arg(long, default_value = "runs/train")]
    pub out: PathBuf,
    /// Continue from the checkpoint in --out (the optimizer's moments start afresh).
    #[arg(long)]
    pub resume: bool,
}

/// `nge train FILE --task T`.
pub fn run(a: TrainArgs) -> Result<i32> {
    tch::manual_seed(a.seed as i64);
    tch::set_num_threads(1);
    anyhow::ensure!((1..=4096).contains(&a.envs), "--envs must be in 1..=4096");
    let (species, task) = a.robot.load()?;
    let (mut trainer, mut steps, mut updates) = if a.resume {
        let (t, s) = checkpoint::load(&a.out).context("--resume needs a checkpoint in --out")?;
        (t, s.steps, s.updates)
    } else {
        let cfg = PpoConfig { envs: a.envs.max(1), ..PpoConfig::default() };
        (Trainer::new(GnnConfig::default(), cfg), 0, 0)
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let envs = trainer.cfg.envs;
    let mut env = VecEnv::new(&species, &task, envs, a.seed.wrapping_add(updates as u64));
    let g = GraphTensors::new(&species.graph, trainer.net.config.aggregation);
    let mut hidden = trainer.net.zero_state(&g, envs as i64);
    let bar = indicatif::ProgressBar::new(a.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {msg}").expect("a valid template"),
    );
    bar.set_position(steps as u64);
    let mut metrics = std::fs::OpenOptions::new().create(true).append(true).open(a.out.join("metrics.jsonl"))?;
    while steps < a.steps {
        let t0 = Instant::now();
        let s = trainer.update(&species, &mut env, &mut hidden);
        steps += s.steps;
        updates += 1;
        let speed = s.steps as f64 / t0.elapsed().as_secs_f64();
        let line = serde_json::json!({"update": updates, "steps": steps, "mean_return": s.mean_return, "kl": s.kl,
            "lr": s.lr, "policy_loss": s.policy_loss, "value_loss": s.value_loss, "steps_per_s": speed});
        writeln!(metrics, "{line}")?;
        checkpoint::save(&a.out, &trainer, steps, updates, &task)?;
        bar.set_position(steps.min(a.steps) as u64);
        bar.set_message(format!("return {:.2}  {:.0} steps/s", s.mean_return, speed));
    }
    bar.finish();
    println!("trained {steps} steps; checkpoint in {}", a.out.display());
    Ok(0)
}
