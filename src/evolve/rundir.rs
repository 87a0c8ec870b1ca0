//! The run directory, the unit of persistence:
//!
//! ```text
//! runs/<name>/
//!   run.toml  design.toml  start.xml
//!   generations/<g>/generation.json
//!   generations/<g>/<species-id>/{species.xml, policy.safetensors, stats.json, train.jsonl}
//!   genealogy.jsonl   metrics.jsonl   run.rrd
//! ```
//!
//! A generation is written into `generations/.<g>.tmp` and renamed into place once complete, so a
//! generation folder that exists is complete. The logs are appended after the rename and repaired
//! on resume from the generation folders.

use super::config::{KeepPolicies, RunConfig};
use super::error::{EvolveError, file_error};
use crate::mjcf::{Mutation, Op};
use crate::policy::checkpoint::{OPTIMIZER_FILE, POLICY_FILE};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// How a species came to be.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", from = "LineageRepr")]
pub enum Lineage {
    /// A random graph grown from the template's root.
    Random,
    /// The start robot itself (fine-tuning).
    Start,
    /// An unchanged copy of its parent or of the start (no operator applied).
    Copy,
    /// One mutation of its parent (or of the start).
    Mutated {
        /// The operator.
        op: Op,
        /// The body it acted on.
        target: String,
        /// Whether Add-Graph mirrored its copy.
        mirrored: bool,
    },
}

impl From<&Mutation> for Lineage {
    fn from(m: &Mutation) -> Lineage {
        Lineage::Mutated { op: m.op, target: m.target.clone(), mirrored: m.mirrored }
    }
}

impl Lineage {
    /// Whether the mutation added bodies (Add-Node, Add-Graph): what growth protection spares
    /// and what resets a lineage's growth age.
    pub fn grew(&self) -> bool {
        matches!(self, Lineage::Mutated { op: Op::AddNode | Op::AddGraph, .. })
    }
}

impl std::fmt::Display for Lineage {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Lineage::Random => write!(f, "random"),
            Lineage::Start => write!(f, "start"),
            Lineage::Copy => write!(f, "copy"),
            Lineage::Mutated { op, target, mirrored } => {
                let op = serde_json::to_value(op).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
                let mirrored = if *mirrored { " (mirrored)" } else { "" };
                write!(f, "{op}{mirrored} on {target}")
            }
        }
    }
}

/// What `generation.json` holds for a lineage: the typed form, or the text runs of nge before
/// 2026-12-14 wrote (`start`, `add-graph (mirrored) on thigh`), read once and typed.
#[derive(Deserialize)]
#[serde(untagged)]
enum LineageRepr {
    Typed(TypedLineage),
    Text(String),
}

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
enum TypedLineage {
    Random,
    Start,
    Copy,
    Mutated { op: Op, target: String, mirrored: bool },
}

impl From<LineageRepr> for Lineage {
    fn from(r: LineageRepr) -> Lineage {
        match r {
            LineageRepr::Typed(TypedLineage::Random) => Lineage::Random,
            LineageRepr::Typed(TypedLineage::Start) => Lineage::Start,
            LineageRepr::Typed(TypedLineage::Copy) => Lineage::Copy,
            LineageRepr::Typed(TypedLineage::Mutated { op, target, mirrored }) => {
                Lineage::Mutated { op, target, mirrored }
            }
            LineageRepr::Text(t) => Lineage::from_text(&t),
        }
    }
}

impl Lineage {
    fn from_text(t: &str) -> Lineage {
        match t {
            "random" => return Lineage::Random,
            "start" => return Lineage::Start,
            _ => {}
        }
        let Some((head, target)) = t.split_once(" on ") else { return Lineage::Copy };
        let mirrored = head.ends_with(" (mirrored)");
        let op = serde_json::from_value(head.trim_end_matches(" (mirrored)").into());
        op.map_or(Lineage::Copy, |op| Lineage::Mutated { op, target: target.to_string(), mirrored })
    }
}

/// One species' result in one generation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeciesRecord {
    /// Species id.
    pub id: String,
    /// The species it was mutated from.
    pub parent: Option<String>,
    /// What made it.
    pub mutation: Lineage,
    /// Generation it was born in.
    pub born: usize,
    /// Generation its lineage last grew: its own birth when its mutation added bodies (Add-Node,
    /// Add-Graph) or it is a random graph or the start, else (Pert-Graph, Del-Graph, a copy) its
    /// parent's; `None` in runs from before it was recorded (then `born`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grown: Option<usize>,
    /// Generation of this evaluation.
    pub generation: usize,
    /// Fitness (`None`: invalid): the mean-action score when the run scores species
    /// (`fitness_episodes`), else the training return.
    pub fitness: Option<f64>,
    /// Mean return of its last training episodes (sampled actions).
    #[serde(default)]
    pub train_return: Option<f64>,
    /// Why it is invalid.
    pub invalid: Option<String>,
    /// The surrogate's prediction when it was chosen.
    pub predicted: Option<f64>,
    /// Whose policy it started from this generation (`None`: a fresh one).
    pub policy_from: Option<String>,
    /// Environment steps used.
    pub steps: usize,
    /// Seconds of training.
    pub secs: f64,
    /// Its body plan (`BodyGraph::plan`: the tree of bodies and joints without its numbers);
    /// `None` in runs from before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan: Option<String>,
}

/// `generation.json`: a complete generation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GenerationRecord {
    /// Generation number.
    pub generation: usize,
    /// Every species evaluated in it.
    pub species: Vec<SpeciesRecord>,
    /// Environment steps of this generation.
    pub steps: u64,
    /// Environment steps of the run up to and including this generation.
    pub steps_total: u64,
    /// Wall-clock seconds of this generation.
    pub secs: f64,
    /// Seconds of it the driver spent on its own work: choosing and mutating the population
    /// (surrogate, selection, plausibility), writing the species and evaluating the best; the
    /// rest is the executor running the jobs.
    #[serde(default)]
    pub driver_secs: f64,
    /// The surrogate's training loss before this generation's children were chosen.
    pub surrogate_loss: Option<f64>,
    /// Seconds of the driver's time the surrogate took (its fit and the candidates' ranking).
    #[serde(default)]
    pub surrogate_secs: Option<f64>,
    /// The deterministic evaluation of the generation's best species (mean action, fixed seeds).
    #[serde(default)]
    pub best_eval: Option<BestEval>,
}

/// A deterministic evaluation of one species' trained policy: its mean action, episodes from
/// fixed seeds. Training fitness is the amortized return of a stochastic policy; this is the
/// number a user who exports the species and runs its mean action sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BestEval {
    /// The species evaluated (the generation's best by training fitness).
    pub id: String,
    /// Mean return of the episodes.
    pub mean_return: f64,
    /// Return of each episode.
    pub returns: Vec<f64>,
    /// Seed of the episodes' reset noise.
    pub seed: u64,
}

impl GenerationRecord {
    /// Fitness of the valid species.
    pub fn fitnesses(&self) -> Vec<f64> {
        self.species.iter().filter_map(|s| s.fitness).collect()
    }

    /// The best valid species.
    pub fn best(&self) -> Option<&SpeciesRecord> {
        self.species.iter().filter(|s| s.fitness.is_some()).max_by(|a, b| a.fitness.partial_cmp(&b.fitness).unwrap())
    }

    /// How many body plans its valid species have (`None`: not recorded, a run from before).
    pub fn plans(&self) -> Option<usize> {
        let valid = self.species.iter().filter(|s| s.fitness.is_some());
        let plans: Option<std::collections::HashSet<&str>> = valid.map(|s| s.plan.as_deref()).collect();
        plans.map(|p| p.len())
    }

    /// Best, mean and worst fitness of the valid species (`None`: none is valid).
    pub fn summary(&self) -> Option<(f64, f64, f64)> {
        let f = self.fitnesses();
        if f.is_empty() {
            return None;
        }
        let best = f.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let worst = f.iter().cloned().fold(f64::INFINITY, f64::min);
        Some((best, f.iter().sum::<f64>() / f.len() as f64, worst))
    }

    /// The line of `metrics.jsonl` for this generation.
    pub fn metrics_line(&self) -> serde_json::Value {
        let f = self.fitnesses();
        let sum = self.summary();
        let (best, mean, worst) = (sum.map(|s| s.0), sum.map(|s| s.1), sum.map(|s| s.2));
        let best_eval = self.best_eval.as_ref().map(|e| e.mean_return);
        serde_json::json!({"type": "generation", "generation": self.generation, "best": best, "mean": mean,
            "worst": worst, "valid": f.len(), "invalid": self.species.len() - f.len(), "steps": self.steps,
            "steps_total": self.steps_total, "secs": self.secs, "driver_secs": self.driver_secs, "surrogate_loss": self.surrogate_loss,
            "surrogate_secs": self.surrogate_secs,
            "best_eval": best_eval})
    }
}

/// An exclusive hold on a folder (`<folder>/<name>.lock`, locked with the OS's file lock and
/// holding the owner's pid): released when dropped or when the process dies, so a `kill -9`
/// never leaves a stale lock behind.
#[derive(Debug)]
pub struct FolderLock {
    _file: std::fs::File,
}

/// Takes the lock `name` on `folder` (created if missing); refused, naming the holder's pid, while
/// another process holds it.
pub fn lock_folder(folder: &Path, name: &str) -> Result<FolderLock, EvolveError> {
    std::fs::create_dir_all(folder).map_err(|e| file_error(folder, e))?;
    let path = folder.join(format!("{name}.lock"));
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&path)
        .map_err(|e| file_error(&path, e))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let holder = std::fs::read_to_string(&path).unwrap_or_default();
            let holder = holder.trim();
            let who = if holder.is_empty() { "another process".to_string() } else { format!("process {holder}") };
            return Err(EvolveError::Locked { path: folder.to_path_buf(), holder: who });
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(file_error(&path, e)),
    }
    use std::io::Seek;
    file.set_len(0).and_then(|_| file.seek(std::io::SeekFrom::Start(0))).map_err(|e| file_error(&path, e))?;
    write!(file, "{}", std::process::id()).and_then(|_| file.sync_data()).map_err(|e| file_error(&path, e))?;
    Ok(FolderLock { _file: file })
}

/// Paths and atomic writes of one run.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The run's folder.
    pub root: PathBuf,
}

/// [`write_atomic`], its error naming the file.
pub fn save(path: &Path, bytes: &[u8]) -> Result<(), EvolveError> {
    write_atomic(path, bytes).map_err(|e| file_error(path, e))
}

/// Writes a file atomically (temporary file, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, path)).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

impl RunDir {
    /// The run at `root`.
    pub fn new(root: &Path) -> RunDir {
        RunDir { root: root.to_path_buf() }
    }

    /// `run.toml`.
    pub fn config_path(&self) -> PathBuf {
        self.root.join("run.toml")
    }

    /// The folder of a complete generation.
    pub fn generation(&self, g: usize) -> PathBuf {
        self.root.join("generations").join(g.to_string())
    }

    /// The folder a generation is written into before it is complete.
    pub fn generation_tmp(&self, g: usize) -> PathBuf {
        self.root.join("generations").join(format!(".{g}.tmp"))
    }

    /// `genealogy.jsonl`.
    pub fn genealogy(&self) -> PathBuf {
        self.root.join("genealogy.jsonl")
    }

    /// `metrics.jsonl`.
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.jsonl")
    }

    /// Reads `run.toml`.
    pub fn read_config(&self) -> Result<RunConfig, EvolveError> {
        let p = self.config_path();
        let text = std::fs::read_to_string(&p).map_err(|e| file_error(&p, e))?;
        toml::from_str(&text).map_err(|e| file_error(&p, e))
    }

    /// Writes `run.toml`.
    pub fn write_config(&self, cfg: &RunConfig) -> Result<(), EvolveError> {
        let p = self.config_path();
        let text = toml::to_string(cfg).map_err(|e| file_error(&p, e))?;
        save(&p, text.as_bytes())
    }

    /// The complete generations, in order.
    pub fn complete_generations(&self) -> Vec<usize> {
        let Ok(rd) = std::fs::read_dir(self.root.join("generations")) else { return Vec::new() };
        let mut gens: Vec<usize> = rd
            .flatten()
            .filter_map(|e| e.file_name().to_str().and_then(|n| n.parse().ok()))
            .filter(|&g| self.generation(g).join("generation.json").is_file())
            .collect();
        gens.sort_unstable();
        gens
    }

    /// Reads a complete generation's record.
    pub fn read_generation(&self, g: usize) -> Result<GenerationRecord, EvolveError> {
        let p = self.generation(g).join("generation.json");
        let text = std::fs::read_to_string(&p).map_err(|e| file_error(&p, e))?;
        serde_json::from_str(&text).map_err(|e| file_error(&p, e))
    }

    /// Makes generation `g`'s temporary folder complete: writes its record and renames it.
    pub fn commit_generation(&self, rec: &GenerationRecord) -> Result<(), EvolveError> {
        let tmp = self.generation_tmp(rec.generation);
        let p = tmp.join("generation.json");
        let text = serde_json::to_string_pretty(rec).map_err(|e| file_error(&p, e))?;
        save(&p, text.as_bytes())?;
        let dst = self.generation(rec.generation);
        std::fs::rename(&tmp, &dst).map_err(|e| file_error(&dst, e))
    }

    /// Removes what nothing reads once the generation after `rec`'s is complete: the optimizer
    /// states of its species (2 of every 3.5 MB a species folder holds with the default network),
    /// and with [`KeepPolicies::Best`] the policies of all but its best species. Children and
    /// survivors start from the latest generation's checkpoints, the final training from the
    /// last generation's, a resumed run from the last complete generation; `nge export` and the
    /// replays read a generation's best.
    pub fn prune_generation(&self, rec: &GenerationRecord, keep: KeepPolicies) {
        let best = rec.best().map(|s| s.id.as_str());
        let Ok(rd) = std::fs::read_dir(self.generation(rec.generation)) else { return };
        for e in rd.flatten().filter(|e| e.path().is_dir()) {
            let _ = std::fs::remove_file(e.path().join(OPTIMIZER_FILE));
            if keep == KeepPolicies::Best && best != e.file_name().to_str() {
                let _ = std::fs::remove_file(e.path().join(POLICY_FILE));
            }
        }
    }

    /// Removes unfinished generation folders (left by a killed run), except generation `keep`'s:
    /// the one to continue, whose finished jobs are reused.
    pub fn remove_unfinished(&self, keep: usize) -> Result<(), EvolveError> {
        let Ok(rd) = std::fs::read_dir(self.root.join("generations")) else { return Ok(()) };
        let kept = self.generation_tmp(keep);
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.starts_with('.') && name.ends_with(".tmp") && e.path() != kept {
                std::fs::remove_dir_all(e.path()).map_err(|x| file_error(&e.path(), x))?;
            }
        }
        Ok(())
    }

    /// Appends a complete generation to `genealogy.jsonl` and `metrics.jsonl` (its PPO updates
    /// from each species' `train.jsonl`, then the generation line).
    pub fn append_logs(&self, rec: &GenerationRecord) -> Result<(), EvolveError> {
        let mut gen_lines = String::new();
        let mut met_lines = String::new();
        for s in &rec.species {
            gen_lines += &(serde_json::to_string(s).map_err(|e| file_error(&self.genealogy(), e))? + "\n");
            let train = self.generation(rec.generation).join(&s.id).join("train.jsonl");
            for line in std::fs::read_to_string(&train).unwrap_or_default().lines() {
                let Ok(mut v) = serde_json::from_str::<serde_json::Value>(line) else { continue };
                v["type"] = "update".into();
                v["generation"] = rec.generation.into();
                v["species"] = s.id.clone().into();
                met_lines += &(v.to_string() + "\n");
            }
        }
        met_lines += &(rec.metrics_line().to_string() + "\n");
        append(&self.genealogy(), &gen_lines)?;
        append(&self.metrics(), &met_lines)
    }

    /// Repairs the logs after a kill: keeps the lines of generations before `last` and appends
    /// generation `last` again from its folder.
    pub fn repair_logs(&self, last: usize) -> Result<(), EvolveError> {
        for p in [self.genealogy(), self.metrics()] {
            let text = std::fs::read_to_string(&p).unwrap_or_default();
            let kept: String = text
                .lines()
                .filter(|l| {
                    serde_json::from_str::<serde_json::Value>(l)
                        .ok()
                        .and_then(|v| v["generation"].as_u64())
                        .is_some_and(|g| (g as usize) < last)
                })
                .map(|l| format!("{l}\n"))
                .collect();
            save(&p, kept.as_bytes())?;
        }
        self.append_logs(&self.read_generation(last)?)
    }
}

fn append(path: &Path, text: &str) -> Result<(), EvolveError> {
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(|e| file_error(path, e))?;
    f.write_all(text.as_bytes()).and_then(|_| f.sync_data()).map_err(|e| file_error(path, e))
}
