//! `nge train`: PPO on a fixed design, with checkpoints, metrics and a progress bar.

use crate::policy::net::NetKind;
use crate::policy::train::{PpoConfig, Trainer};
use crate::policy::{GraphTensors, Precision, checkpoint};
use crate::sim::{Species, VecEnv};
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
    /// Output folder: policy.safetensors, stats.json, metrics.jsonl, train.rrd.
    #[arg(long, default_value = "runs/train")]
    pub out: PathBuf,
    /// Continue from the checkpoint in --out (weights, Adam's moments, normalizer, learning rate).
    #[arg(long)]
    pub resume: bool,
    /// Start from the policy in this folder (trained on this or another robot: a graph network's
    /// weights fit any topology), as a child inherits its parent's policy in evolution.
    #[arg(long, conflicts_with = "resume")]
    pub init: Option<PathBuf>,
    /// The policy network: hyper (an MLP whose per-node weights are generated from each node's
    /// attributes; the default), transformer (attention over the nodes' observations),
    /// nervenet (the paper's NerveNet++; alias gnn), bodyshare (the transformer without attention
    /// between nodes) or mlp (a 3-layer MLP on the flat observation). Ignored with --resume.
    #[arg(long, value_enum, default_value_t = NetKind::Hyper)]
    pub net: NetKind,
    /// A TOML file overriding the network's sizes and options (e.g. `layers = 3`, `width = 96`
    /// for the transformer; `propagation = 3`, `carry = false` for nervenet). Ignored with --resume.
    #[arg(long)]
    pub net_config: Option<PathBuf>,
    /// PPO settings.
    #[command(flatten)]
    pub ppo: PpoArgs,
}

/// PPO settings a command line may override (defaults: the reference implementation's).
#[derive(Debug, Clone, Default, Args)]
pub struct PpoArgs {
    /// Epochs over each batch [default: 10; in evolve and finetune, the preset's].
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Samples (env steps) per minibatch [default: 64; in evolve and finetune, the preset's].
    #[arg(long)]
    pub minibatch: Option<usize>,
    /// Environment steps per PPO update [default: 2000; in evolve and finetune, the preset's].
    #[arg(long)]
    pub steps_per_update: Option<usize>,
    /// Truncated back-propagation length Γ [default: 4].
    #[arg(long)]
    pub bptt: Option<usize>,
    /// Initial learning rate [default: 3e-4].
    #[arg(long)]
    pub lr: Option<f64>,
    /// Entropy bonus weight [default: 0].
    #[arg(long)]
    pub entropy: Option<f64>,
    /// Target KL of the adaptive learning rate (halved above 2× target, ×1.5 below half of it);
    /// 0 keeps the learning rate fixed [default: 0.01].
    #[arg(long)]
    pub target_kl: Option<f64>,
    /// libtorch threads [default: 1, the fastest at these sizes].
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Number format of the policy's matrix products: fp32, bf16 (operands in bf16; results,
    /// weights and optimizer in fp32), or auto (bf16 where the CPU has AMX-BF16 or AVX-512 BF16).
    /// bf16 products are several times faster there, but at the default network's sizes training
    /// is not (docs/BENCHMARKS.md) [default: fp32].
    #[arg(long, value_enum)]
    pub precision: Option<PrecisionArg>,
}

/// `--precision`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PrecisionArg {
    /// fp32 throughout.
    Fp32,
    /// bf16 matrix products.
    Bf16,
    /// bf16 where the CPU multiplies it in hardware, else fp32.
    Auto,
}

impl PpoArgs {
    /// `cfg` with the given overrides, each checked.
    pub fn apply(&self, mut cfg: PpoConfig) -> Result<PpoConfig> {
        let within = |v: Option<usize>, lo: usize, hi: usize, name: &str| -> Result<Option<usize>> {
            match v {
                Some(x) if !(lo..=hi).contains(&x) => {
                    Err(super::Usage(format!("--{name} must be in {lo}..={hi}")).into())
                }
                v => Ok(v),
            }
        };
        let real = |v: Option<f64>, lo: f64, hi: f64, name: &str| -> Result<Option<f64>> {
            match v {
                Some(x) if !(x.is_finite() && (lo..=hi).contains(&x)) => {
                    Err(super::Usage(format!("--{name} must be in {lo}..={hi}")).into())
                }
                v => Ok(v),
            }
        };
        super::ensure_usage((1..=64).contains(&self.threads), "--threads must be in 1..=64")?;
        cfg.epochs = within(self.epochs, 1, 100, "epochs")?.unwrap_or(cfg.epochs);
        cfg.minibatch = within(self.minibatch, 1, 1_000_000, "minibatch")?.unwrap_or(cfg.minibatch);
        cfg.steps_per_update =
            within(self.steps_per_update, 1, 10_000_000, "steps-per-update")?.unwrap_or(cfg.steps_per_update);
        cfg.bptt = within(self.bptt, 1, 1000, "bptt")?.unwrap_or(cfg.bptt);
        cfg.lr = real(self.lr, 1e-8, 1.0, "lr")?.unwrap_or(cfg.lr);
        cfg.entropy = real(self.entropy, 0.0, 1.0, "entropy")?.unwrap_or(cfg.entropy);
        cfg.target_kl = real(self.target_kl, 0.0, 10.0, "target-kl")?.unwrap_or(cfg.target_kl);
        cfg.precision = match self.precision {
            None => cfg.precision,
            Some(PrecisionArg::Fp32) => Precision::Fp32,
            Some(PrecisionArg::Bf16) => Precision::Bf16,
            Some(PrecisionArg::Auto) => Precision::auto(),
        };
        Ok(cfg)
    }
}

/// `nge train FILE --task T`.
pub fn run(a: TrainArgs) -> Result<i32> {
    super::ensure_usage(a.steps > 0, "--steps must be positive")?;
    tch::manual_seed(a.seed as i64);
    let ppo = a.ppo.apply(PpoConfig { envs: a.envs.max(1), ..PpoConfig::default() })?;
    tch::set_num_threads(a.ppo.threads as i32);
    super::ensure_usage((1..=4096).contains(&a.envs), "--envs must be in 1..=4096")?;
    let (species, task) = a.robot.load()?;
    anyhow::ensure!(
        !species.graph.actuators.is_empty(),
        "{}: the robot has no actuator: there is nothing to train",
        a.robot.file.display()
    );
    // One process per output folder: a second one would interleave checkpoints and metrics.
    let _lock = crate::evolve::rundir::lock_folder(&a.out, "train")?;
    let (mut trainer, mut steps, mut updates) = start_trainer(&a, &species, ppo)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let envs = trainer.cfg.envs;
    let mut env = VecEnv::new(&species, &task, envs, a.seed.wrapping_add(updates as u64));
    let g = GraphTensors::new(&species.graph, trainer.net.aggregation());
    anyhow::ensure!(trainer.net.fits(&g), "the MLP policy was trained on a robot of another shape");
    let mut hidden = trainer.net.zero_state(&g, envs as i64);
    let bar = indicatif::ProgressBar::new(a.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {msg}").expect("a valid template"),
    );
    bar.set_position(steps as u64);
    let metrics_path = a.out.join("metrics.jsonl");
    let kept = kept_metrics(&metrics_path, updates)?;
    super::write_atomic(&metrics_path, kept.iter().map(|v| format!("{v}\n")).collect::<String>().as_bytes())?;
    let mut metrics = std::fs::OpenOptions::new().append(true).open(&metrics_path)?;
    let rec = crate::viz::open("nge", &crate::viz::Sink::File(a.out.join("train.rrd")), None)?;
    for v in &kept {
        crate::viz::log_update(&rec, v)?;
    }
    while steps < a.steps {
        let t0 = Instant::now();
        let s = trainer.update(&species, &mut env, &mut hidden);
        steps += s.steps;
        updates += 1;
        let speed = s.steps as f64 / t0.elapsed().as_secs_f64();
        let line = serde_json::json!({"update": updates, "steps": steps, "mean_return": s.mean_return, "kl": s.kl,
            "lr": s.lr, "policy_loss": s.policy_loss, "value_loss": s.value_loss, "exploded": s.exploded,
            "steps_per_s": speed});
        writeln!(metrics, "{line}")?;
        checkpoint::save(&a.out, &trainer, steps, updates, &task)?;
        crate::viz::log_update(&rec, &line)?;
        bar.set_position(steps.min(a.steps) as u64);
        bar.set_message(format!("return {:.2}  {:.0} steps/s", s.mean_return, speed));
        if bar.is_hidden() && twentieths(steps, a.steps) > twentieths(steps - s.steps, a.steps) {
            eprintln!("steps {steps}/{}: return {:.2}, {speed:.0} steps/s", a.steps, s.mean_return);
        }
        if let Some(why) = &env.invalid {
            bar.abandon();
            eprintln!("stopped after {steps} steps: the robot is invalid: {why} (checkpoint in {})", a.out.display());
            return Ok(3);
        }
    }
    bar.finish();
    rec.flush_blocking().map_err(|e| anyhow::anyhow!("{e}"))?;
    println!("trained {steps} steps; checkpoint in {} (curves in train.rrd)", a.out.display());
    Ok(0)
}

/// The trainer a training starts from, with the steps and updates already done: the checkpoint
/// in `--out` (`--resume`), the policy of `--init` with this run's PPO settings (its learning
/// rate kept), or a fresh network.
fn start_trainer(a: &TrainArgs, species: &Species, ppo: PpoConfig) -> Result<(Trainer, usize, usize)> {
    if a.resume {
        let (t, s) = checkpoint::load(&a.out).context("--resume needs a checkpoint in --out")?;
        return Ok((t, s.steps, s.updates));
    }
    if let Some(dir) = &a.init {
        let (mut t, _) = checkpoint::load(dir).with_context(|| format!("--init {}", dir.display()))?;
        let lr = t.lr;
        t.configure(ppo);
        t.set_lr(lr);
        return Ok((t, 0, 0));
    }
    let g = GraphTensors::new(&species.graph, crate::policy::gnn::Aggregation::Mean);
    Ok((Trainer::new(net_config(a.net, &g, a.net_config.as_deref())?, ppo), 0, 0))
}

/// How many twentieths of `total` steps `steps` has done: when output is not a terminal (the bar
/// is hidden), a plain progress line is printed each time this grows, about 20 in a training.
fn twentieths(steps: usize, total: usize) -> usize {
    steps.min(total) * 20 / total.max(1)
}

/// The configuration of a fresh network: the kind's defaults with the keys of a TOML file replaced
/// (unknown keys are an error).
pub fn net_config(kind: NetKind, g: &GraphTensors, file: Option<&std::path::Path>) -> Result<crate::policy::NetConfig> {
    let base = kind.config(g);
    let Some(file) = file else { return Ok(base) };
    let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let extra: toml::Table = toml::from_str(&text).with_context(|| format!("{}: not TOML", file.display()))?;
    let mut table = toml::Table::try_from(&base)?;
    for (k, v) in extra {
        anyhow::ensure!(
            table.contains_key(&k) && k != "kind",
            "{}: the {kind:?} network has no setting '{k}' (it has: {})",
            file.display(),
            table.keys().filter(|k| *k != "kind").cloned().collect::<Vec<_>>().join(", ")
        );
        table.insert(k, v);
    }
    table.try_into().with_context(|| format!("{}: a setting has the wrong type", file.display()))
}

/// The metrics lines of the updates the checkpoint holds (a line written after the last
/// checkpoint by a killed run is dropped, so a resumed run never doubles an update).
fn kept_metrics(path: &std::path::Path, updates: usize) -> Result<Vec<serde_json::Value>> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["update"].as_u64().is_some_and(|u| u as usize <= updates))
        .collect())
}
