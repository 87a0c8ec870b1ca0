//! Evaluating a species is a pure job: a species folder in (`species.xml`, optionally a policy to
//! start from), the trained species and its fitness out. Jobs run behind an [`Executor`]; the local
//! one runs them on a rayon pool with one libtorch thread each, the cluster ones (`slurm`, `ray`)
//! as `nge job run FOLDER/job.json` processes that write `result.json` beside it. Nothing here
//! panics on a bad robot: a compile failure, unstable physics or a diverged update makes the
//! species invalid with a reason.

use super::error::{EvolveError, executor_error, file_error};
use crate::mjcf::Document;
use crate::policy::net::NetKind;
use crate::policy::train::{Acting, PpoConfig, Trainer, evaluate};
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
    /// How the trained species is scored: `None`, the mean return of its last training episodes
    /// (the paper's amortized fitness); else the mean action's return on these episodes.
    #[serde(default)]
    pub score: Option<Scoring>,
}

/// A deterministic score: the trained policy's mean action over `episodes` episodes from `seed`
/// (the same seed for every species of a generation, so all face the same starts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Scoring {
    /// Episodes.
    pub episodes: usize,
    /// Seed of their initial states.
    pub seed: u64,
}

/// What a job produced.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobResult {
    /// Species id.
    pub id: String,
    /// The score selection uses (−∞ when invalid): the mean-action return when the job asked for
    /// a [`Scoring`], else `train_return`.
    pub fitness: f64,
    /// Mean return of the last round of training episodes (sampled actions, the policy before
    /// this job's last update).
    #[serde(default)]
    pub train_return: Option<f64>,
    /// Why the species is invalid, if it is.
    pub invalid: Option<String>,
    /// Environment steps used.
    pub steps: usize,
    /// PPO updates done.
    pub updates: usize,
    /// Wall-clock seconds.
    pub secs: f64,
}

/// The job's description in its folder, as `nge job run` reads it.
pub const JOB_FILE: &str = "job.json";
/// What a job writes into its folder when it is done (atomically, last).
pub const RESULT_FILE: &str = "result.json";

/// Why a job file could not be read, run or written (not a species' failure: that is a result).
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// A file could not be read.
    #[error("{path}: cannot read: {cause}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: String,
    },
    /// The job file is not a job.
    #[error("{path}: not an nge job: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A file could not be written.
    #[error("{path}: cannot write: {cause}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: String,
    },
}

impl Job {
    /// The same job with absolute paths (a cluster node may start in another folder).
    pub fn absolute(&self) -> Job {
        let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
        Job { dir: abs(&self.dir), init_policy: self.init_policy.as_deref().map(abs), ..self.clone() }
    }

    /// Writes `job.json` (absolute paths) into the job's folder and removes any old result; returns
    /// the file's path.
    pub fn write(&self) -> Result<PathBuf, JobError> {
        let job = self.absolute();
        let path = job.dir.join(JOB_FILE);
        let text = serde_json::to_string_pretty(&job)
            .map_err(|e| JobError::Parse { path: path.clone(), message: e.to_string() })?;
        let _ = std::fs::remove_file(job.dir.join(RESULT_FILE));
        super::rundir::write_atomic(&path, text.as_bytes())
            .map_err(|e| JobError::Write { path: path.clone(), cause: e.to_string() })?;
        Ok(path)
    }

    /// The result already in the job's folder when that folder ran exactly this job (its
    /// `job.json` says so and `result.json` is complete): what a resumed generation reuses.
    pub fn finished(&self) -> Option<JobResult> {
        let on_disk: Job = read_job(&self.dir.join(JOB_FILE)).ok()?;
        let same = serde_json::to_value(&on_disk).ok()? == serde_json::to_value(self.absolute()).ok()?;
        same.then(|| read_result(&self.dir)).flatten()
    }
}

/// Reads a job file.
pub fn read_job(path: &Path) -> Result<Job, JobError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| JobError::Read { path: path.to_path_buf(), cause: e.to_string() })?;
    serde_json::from_str(&text).map_err(|e| JobError::Parse { path: path.to_path_buf(), message: e.to_string() })
}

/// The result a job wrote into folder `dir`, if it has finished.
pub fn read_result(dir: &Path) -> Option<JobResult> {
    let text = std::fs::read_to_string(dir.join(RESULT_FILE)).ok()?;
    let mut v: serde_json::Value = serde_json::from_str(&text).ok()?;
    // An invalid species' fitness is written as null (JSON has no −∞).
    if !v["fitness"].is_number() {
        v["fitness"] = serde_json::json!(0.0);
    }
    let mut r: JobResult = serde_json::from_value(v).ok()?;
    if r.invalid.is_some() {
        r.fitness = f64::NEG_INFINITY;
    }
    Some(r)
}

/// Runs a job and writes its `result.json` (atomically, after the trained policy), as `nge job
/// run` does. An invalid species is a result, not an error; an error means the job could not run.
pub fn run_and_record(job: &Job) -> Result<JobResult, JobError> {
    let species = job.dir.join("species.xml");
    if !species.is_file() {
        return Err(JobError::Read { path: species, cause: "no such file".into() });
    }
    if let Some(p) = job.init_policy.as_ref().filter(|p| !p.join("policy.safetensors").is_file()) {
        return Err(JobError::Read { path: p.join("policy.safetensors"), cause: "no such file".into() });
    }
    let r = run_job(job);
    let path = job.dir.join(RESULT_FILE);
    let text =
        serde_json::to_string_pretty(&r).map_err(|e| JobError::Parse { path: path.clone(), message: e.to_string() })?;
    super::rundir::write_atomic(&path, text.as_bytes()).map_err(|e| JobError::Write { path, cause: e.to_string() })?;
    Ok(r)
}

impl JobResult {
    /// The result of a job that produced none: the species is invalid for `reason`.
    pub fn invalid(id: &str, reason: String) -> JobResult {
        JobResult {
            id: id.to_string(),
            fitness: f64::NEG_INFINITY,
            train_return: None,
            invalid: Some(reason),
            steps: 0,
            updates: 0,
            secs: 0.0,
        }
    }
}

/// Runs a job; never panics on the species' account.
pub fn run_job(job: &Job) -> JobResult {
    let t0 = std::time::Instant::now();
    // A species that cannot be trained is a result: the error's message becomes its reason.
    let outcome =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| train_species(job).map_err(|e| e.to_string())))
            .unwrap_or_else(|p| Err(format!("internal error: {}", panic_message(&p))));
    let (fitness, train_return, invalid, steps, updates) = match outcome {
        Ok(o) if o.fitness.is_finite() => (o.fitness, o.train_return, None, o.steps, o.updates),
        Ok(o) => {
            let why = o.invalid.unwrap_or_else(|| "no finite return".into());
            (f64::NEG_INFINITY, o.train_return, Some(why), o.steps, o.updates)
        }
        Err(e) => (f64::NEG_INFINITY, None, Some(e), 0, 0),
    };
    let secs = t0.elapsed().as_secs_f64();
    JobResult { id: job.id.clone(), fitness, train_return, invalid, steps, updates, secs }
}

fn panic_message(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default()
}

struct Outcome {
    fitness: f64,
    train_return: Option<f64>,
    invalid: Option<String>,
    steps: usize,
    updates: usize,
}

impl Outcome {
    /// A species that could not be trained at all.
    fn invalid(reason: String) -> Outcome {
        Outcome { fitness: f64::NAN, train_return: None, invalid: Some(reason), steps: 0, updates: 0 }
    }
}

/// A trainer for the job: the initial policy when it fits the graph, else a fresh one.
fn trainer_for(job: &Job, g: &GraphTensors) -> Result<(Trainer, usize), EvolveError> {
    if let Some(dir) = &job.init_policy {
        let (mut t, stats) = checkpoint::load(dir)?;
        if t.net.fits(g) {
            let lr = t.lr;
            t.configure(job.ppo.clone());
            t.set_lr(lr);
            return Ok((t, stats.steps));
        }
    }
    Ok((Trainer::new(job.net.config(g), job.ppo.clone()), 0))
}

fn train_species(job: &Job) -> Result<Outcome, EvolveError> {
    tch::manual_seed(job.seed as i64);
    let doc = Document::load(&job.dir.join("species.xml"))?;
    let species = Species::new(&doc, &job.task)?;
    if species.graph.actuators.is_empty() {
        return Ok(Outcome::invalid("the robot has no actuator".into()));
    }
    if let Err(why) = species.check_idle(&job.task) {
        return Ok(Outcome::invalid(why.to_string()));
    }
    let g = GraphTensors::new(&species.graph, Aggregation::Mean);
    let (mut trainer, trained_before) = trainer_for(job, &g)?;
    let g = GraphTensors::new(&species.graph, trainer.net.aggregation());
    let mut env = VecEnv::new(&species, &job.task, job.ppo.envs, job.seed);
    let mut hidden = trainer.net.zero_state(&g, job.ppo.envs as i64);
    let log_path = job.dir.join("train.jsonl");
    let mut log = std::fs::File::create(&log_path).map_err(|e| file_error(&log_path, e))?;
    let (mut steps, mut updates) = (0, 0);
    while steps < job.steps {
        trainer.cfg.steps_per_update = job.ppo.steps_per_update.min(job.steps - steps);
        let s = trainer.update(&species, &mut env, &mut hidden);
        steps += s.steps;
        updates += 1;
        let line = serde_json::json!({"update": updates, "steps": steps, "mean_return": s.mean_return,
            "kl": s.kl, "lr": s.lr, "policy_loss": s.policy_loss, "value_loss": s.value_loss, "exploded": s.exploded,
            "steps_per_s": s.steps as f64 / (s.rollout_secs + s.optimize_secs)});
        writeln!(log, "{line}").map_err(|e| file_error(&log_path, e))?;
        let stop = |why: String| Outcome { fitness: f64::NAN, train_return: None, invalid: Some(why), steps, updates };
        if let Some(why) = &env.invalid {
            return Ok(stop(why.clone()));
        }
        if !(s.kl.is_finite() && s.value_loss.is_finite()) {
            return Ok(stop("PPO diverged".into()));
        }
    }
    trainer.cfg.steps_per_update = job.ppo.steps_per_update;
    checkpoint::save(&job.dir, &trainer, trained_before + steps, updates, &job.task)?;
    let last: Vec<f64> = env.episodes.iter().rev().filter(|e| !e.exploded).take(job.ppo.envs).map(|e| e.ret).collect();
    let train_return = (!last.is_empty()).then(|| last.iter().sum::<f64>() / last.len() as f64);
    let invalid = train_return.is_none().then(|| "no episode finished".to_string());
    let trained = Outcome { fitness: train_return.unwrap_or(f64::NAN), train_return, invalid, steps, updates };
    Ok(match job.score {
        Some(score) if trained.invalid.is_none() => scored(&mut trainer, &species, &job.task, score, trained),
        _ => trained,
    })
}

/// A trained species' outcome with its fitness the mean action's return on the scoring
/// episodes, their steps added.
fn scored(trainer: &mut Trainer, species: &Species, task: &TaskConfig, score: Scoring, trained: Outcome) -> Outcome {
    let r = evaluate(trainer, species, task, score.episodes, score.seed, Acting::Mean);
    let fitness = r.mean_return();
    let invalid = r.invalid.or_else(|| r.returns.is_empty().then(|| "no episode finished".to_string()));
    Outcome { fitness, invalid, steps: trained.steps + r.lengths.iter().sum::<usize>(), ..trained }
}

/// Runs jobs somewhere and reports each result as it arrives.
pub trait Executor {
    /// Runs `jobs`; `done` is called once per finished job (from any thread). Results come back in
    /// the order of `jobs`. An error means the jobs could not be run at all (the cluster refused
    /// them, every attempt failed to start, or the user interrupted); invalid species are results.
    /// `status` gets a line about the cluster's queue (queued / running / done) when there is one.
    fn run(
        &self,
        jobs: &[Job],
        done: &(dyn Fn(&JobResult) + Sync),
        status: &(dyn Fn(&str) + Sync),
    ) -> Result<Vec<JobResult>, EvolveError>;
}

/// Jobs on a local rayon pool, one libtorch thread per worker.
pub struct LocalExecutor {
    pool: rayon::ThreadPool,
}

impl LocalExecutor {
    /// A pool of `workers` threads.
    pub fn new(workers: usize) -> Result<LocalExecutor, EvolveError> {
        tch::set_num_threads(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(workers.max(1))
            .build()
            .map_err(|e| executor_error("local", e.to_string()))?;
        Ok(LocalExecutor { pool })
    }
}

impl Executor for LocalExecutor {
    fn run(
        &self,
        jobs: &[Job],
        done: &(dyn Fn(&JobResult) + Sync),
        _status: &(dyn Fn(&str) + Sync),
    ) -> Result<Vec<JobResult>, EvolveError> {
        use rayon::prelude::*;
        self.pool.install(|| {
            jobs.par_iter()
                .with_max_len(1)
                .map(|j| {
                    j.write()?;
                    let r = run_and_record(j)?;
                    done(&r);
                    Ok(r)
                })
                .collect()
        })
    }
}

/// The folder of a job's species inside a generation folder.
pub fn species_dir(generation_dir: &Path, id: &str) -> PathBuf {
    generation_dir.join(id)
}
