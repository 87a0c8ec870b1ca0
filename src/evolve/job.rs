//! Evaluating a species is a pure job: a species folder in (`species.xml`, optionally a policy to
//! start from), the trained species and its fitness out. Jobs run behind an [`Executor`]; the local
//! one runs them on a rayon pool with one libtorch thread each. Nothing here panics on a bad robot:
//! a compile failure, unstable physics or a diverged update makes the species invalid with a reason.

use crate::mjcf::Document;
use crate::policy::net::NetKind;
use crate::policy::train::{PpoConfig, Trainer};
use crate::policy::{GraphTensors, checkpoint, gnn::Aggregation};
use crate::sim::{Species, TaskConfig, VecEnv};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// One species to train and score.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Job {
    /// Species id.
    pub id: String,
    /// The species folder: `species.xml` is read from it; the policy is written into it.
    pub dir: PathBuf,
    /// A policy folder to start from (the species' own or its parent's); `None`: a fresh one.
    pub init_policy: Option<PathBuf>,
    /// The network of a fresh policy.
    pub net: NetKind,
    /// The task.
    pub task: TaskConfig,
    /// PPO settings.
    pub ppo: PpoConfig,
    /// Environment steps to train.
    pub steps: usize,
    /// Seed of libtorch and the environments.
    pub seed: u64,
}

/// What a job produced.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobResult {
    /// Species id.
    pub id: String,
    /// Mean return of the last round of episodes (−∞ when invalid).
    pub fitness: f64,
    /// Why the species is invalid, if it is.
    pub invalid: Option<String>,
    /// Environment steps used.
    pub steps: usize,
    /// PPO updates done.
    pub updates: usize,
    /// Wall-clock seconds.
    pub secs: f64,
}

/// Runs a job; never panics on the species' account.
pub fn run_job(job: &Job) -> JobResult {
    let t0 = std::time::Instant::now();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| train_species(job)))
        .unwrap_or_else(|p| Err(format!("internal error: {}", panic_message(&p))));
    let (fitness, invalid, steps, updates) = match outcome {
        Ok(o) if o.fitness.is_finite() => (o.fitness, None, o.steps, o.updates),
        Ok(o) => (f64::NEG_INFINITY, Some(o.invalid.unwrap_or_else(|| "no finite return".into())), o.steps, o.updates),
        Err(e) => (f64::NEG_INFINITY, Some(e), 0, 0),
    };
    JobResult { id: job.id.clone(), fitness, invalid, steps, updates, secs: t0.elapsed().as_secs_f64() }
}

fn panic_message(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default()
}

struct Outcome {
    fitness: f64,
    invalid: Option<String>,
    steps: usize,
    updates: usize,
}

/// A trainer for the job: the initial policy when it fits the graph, else a fresh one.
fn trainer_for(job: &Job, g: &GraphTensors) -> Result<(Trainer, usize), String> {
    if let Some(dir) = &job.init_policy {
        let (mut t, stats) = checkpoint::load(dir).map_err(|e| e.to_string())?;
        if t.net.fits(g) {
            let lr = t.lr;
            t.cfg = job.ppo.clone();
            t.set_lr(lr);
            return Ok((t, stats.steps));
        }
    }
    Ok((Trainer::new(job.net.config(g), job.ppo.clone()), 0))
}

fn train_species(job: &Job) -> Result<Outcome, String> {
    tch::manual_seed(job.seed as i64);
    let doc = Document::load(&job.dir.join("species.xml")).map_err(|e| e.to_string())?;
    let species = Species::new(&doc, &job.task).map_err(|e| e.to_string())?;
    if species.graph.actuators.is_empty() {
        return Err("the robot has no actuator".into());
    }
    species.check_idle(&job.task)?;
    let g = GraphTensors::new(&species.graph, Aggregation::Mean);
    let (mut trainer, trained_before) = trainer_for(job, &g)?;
    let g = GraphTensors::new(&species.graph, trainer.net.aggregation());
    let mut env = VecEnv::new(&species, &job.task, job.ppo.envs, job.seed);
    let mut hidden = trainer.net.zero_state(&g, job.ppo.envs as i64);
    let mut log = std::fs::File::create(job.dir.join("train.jsonl")).map_err(|e| e.to_string())?;
    let (mut steps, mut updates) = (0, 0);
    while steps < job.steps {
        trainer.cfg.steps_per_update = job.ppo.steps_per_update.min(job.steps - steps);
        let s = trainer.update(&species, &mut env, &mut hidden);
        steps += s.steps;
        updates += 1;
        let line = serde_json::json!({"update": updates, "steps": steps, "mean_return": s.mean_return,
            "kl": s.kl, "lr": s.lr, "policy_loss": s.policy_loss, "value_loss": s.value_loss, "exploded": s.exploded,
            "steps_per_s": s.steps as f64 / (s.rollout_secs + s.optimize_secs)});
        writeln!(log, "{line}").map_err(|e| e.to_string())?;
        if let Some(why) = &env.invalid {
            return Ok(Outcome { fitness: f64::NAN, invalid: Some(why.clone()), steps, updates });
        }
        if !(s.kl.is_finite() && s.value_loss.is_finite()) {
            return Ok(Outcome { fitness: f64::NAN, invalid: Some("PPO diverged".into()), steps, updates });
        }
    }
    trainer.cfg.steps_per_update = job.ppo.steps_per_update;
    checkpoint::save(&job.dir, &trainer, trained_before + steps, updates, &job.task).map_err(|e| e.to_string())?;
    let last: Vec<f64> = env.episodes.iter().rev().filter(|e| !e.exploded).take(job.ppo.envs).map(|e| e.ret).collect();
    let fitness = if last.is_empty() { f64::NAN } else { last.iter().sum::<f64>() / last.len() as f64 };
    let invalid = last.is_empty().then(|| "no episode finished".to_string());
    Ok(Outcome { fitness, invalid, steps, updates })
}

/// Runs jobs somewhere and reports each result as it arrives.
pub trait Executor {
    /// Runs `jobs`; `done` is called once per finished job (from any thread). Results come back in
    /// the order of `jobs`.
    fn run(&self, jobs: &[Job], done: &(dyn Fn(&JobResult) + Sync)) -> Vec<JobResult>;
}

/// Jobs on a local rayon pool, one libtorch thread per worker.
pub struct LocalExecutor {
    pool: rayon::ThreadPool,
}

impl LocalExecutor {
    /// A pool of `workers` threads.
    pub fn new(workers: usize) -> Result<LocalExecutor, String> {
        tch::set_num_threads(1);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(workers.max(1)).build().map_err(|e| e.to_string())?;
        Ok(LocalExecutor { pool })
    }
}

impl Executor for LocalExecutor {
    fn run(&self, jobs: &[Job], done: &(dyn Fn(&JobResult) + Sync)) -> Vec<JobResult> {
        use rayon::prelude::*;
        self.pool.install(|| {
            jobs.par_iter()
                .with_max_len(1)
                .map(|j| {
                    let r = run_job(j);
                    done(&r);
                    r
                })
                .collect()
        })
    }
}

/// The folder of a job's species inside a generation folder.
pub fn species_dir(generation_dir: &Path, id: &str) -> PathBuf {
    generation_dir.join(id)
}
