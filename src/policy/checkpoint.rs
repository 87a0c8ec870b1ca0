//! A trained policy on disk: `policy.safetensors` (the VarStore), `optimizer.safetensors` (Adam's
//! moments) and `stats.json` (network and PPO settings, learning rate, normalizer statistics,
//! steps trained, task). Writes are atomic.

use super::net::NetConfig;
use super::normalize::RunningNorm;
use super::train::{PpoConfig, Trainer};
use crate::sim::TaskConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The optimizer state's file in a checkpoint folder (absent: training resumes with fresh moments).
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// The policy's weights in a checkpoint folder.
pub const POLICY_FILE: &str = "policy.safetensors";

/// Errors of reading or writing a checkpoint.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// Everything but the weights.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Stats {
    /// nge version that wrote it.
    pub nge_version: String,
    /// Which network, with its sizes.
    pub net: NetConfig,
    /// PPO settings.
    pub ppo: PpoConfig,
    /// Current learning rate.
    pub lr: f64,
    /// Observation statistics per node kind (root, body, joint, tendon).
    pub norms: Vec<RunningNorm>,
    /// Environment steps trained.
    pub steps: usize,
    /// PPO updates done.
    pub updates: usize,
    /// The task trained on.
    pub task: TaskConfig,
}

/// The `stats.json` of the checkpoint in `dir`, without loading the weights.
pub fn read_stats(dir: &Path) -> Result<Stats, CheckpointError> {
    let path = dir.join("stats.json");
    let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
    serde_json::from_str(&text).map_err(|e| io(&path, e))
}

fn io(path: &Path, e: impl std::fmt::Display) -> CheckpointError {
    CheckpointError::Io { path: path.display().to_string(), message: e.to_string() }
}

/// Writes `path` atomically: `write` fills a temporary file beside it (`.<stem>.tmp.<ext>`, the
/// same extension, since libtorch picks a file's format by it), which is then renamed into place.
fn atomically<E: std::fmt::Display>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), CheckpointError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = |p: Option<&std::ffi::OsStr>| p.map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let tmp = dir.join(format!(".{}.tmp.{}", name(path.file_stem()), name(path.extension())));
    write(&tmp).map_err(|e| io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| io(path, e))
}

/// Writes a network's weights to `path` (a `.safetensors` name) atomically, creating its folder.
pub fn save_weights(vs: &tch::nn::VarStore, path: &Path) -> Result<(), CheckpointError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    atomically(path, |tmp| vs.save(tmp))
}

/// Writes `policy.safetensors`, `optimizer.safetensors` and `stats.json` into `dir` (created if
/// missing), atomically.
pub fn save(
    dir: &Path,
    trainer: &Trainer,
    steps: usize,
    updates: usize,
    task: &TaskConfig,
) -> Result<(), CheckpointError> {
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    save_weights(&trainer.vs, &dir.join(POLICY_FILE))?;
    atomically(&dir.join(OPTIMIZER_FILE), |tmp| trainer.opt.save(tmp))?;
    let stats = Stats {
        nge_version: env!("CARGO_PKG_VERSION").into(),
        net: trainer.net.config(),
        ppo: trainer.cfg.clone(),
        lr: trainer.lr,
        norms: trainer.norms.clone(),
        steps,
        updates,
        task: task.clone(),
    };
    let text = serde_json::to_string_pretty(&stats).map_err(|e| io(dir, e))?;
    atomically(&dir.join("stats.json"), |tmp| std::fs::write(tmp, text))
}

/// Reads a checkpoint into a trainer, with the optimizer's moments when they were saved.
pub fn load(dir: &Path) -> Result<(Trainer, Stats), CheckpointError> {
    let stats = read_stats(dir)?;
    let mut trainer = Trainer::new(stats.net.clone(), stats.ppo.clone());
    let weights = dir.join(POLICY_FILE);
    trainer.vs.load(&weights).map_err(|e| io(&weights, e))?;
    let opt = dir.join(OPTIMIZER_FILE);
    if opt.is_file() {
        trainer.opt.load(&opt).map_err(|e| io(&opt, e))?;
    }
    trainer.norms = stats.norms.clone();
    trainer.set_lr(stats.lr);
    Ok((trainer, stats))
}

/// Joins checkpoints of one network into `out`: the weights averaged, or, with `base` (the
/// checkpoint every one of `dirs` trained on from), the base plus the sum of every checkpoint's
/// change from it, so C policies that each took k updates from one start join into about C·k
/// updates' progress instead of k (`nge evolve --chain-merge sum`). Adam's moments, the
/// normalizers' statistics (an equal-weight mixture) and the learning rate are averaged either
/// way; steps and updates are their largest. The policies several species trained in turn from
/// one start join into the start of the next round (the shared policy of `--shared-chains`).
pub fn merge(dirs: &[std::path::PathBuf], base: Option<&Path>, out: &Path) -> Result<(), CheckpointError> {
    let loaded: Vec<(Trainer, Stats)> = dirs.iter().map(|d| load(d)).collect::<Result<_, _>>()?;
    let Some(((first, stats), rest)) = loaded.split_first() else {
        return Err(io(out, "no checkpoint to average"));
    };
    let mismatch = |d: &Path| io(d, "another network than the first checkpoint's: cannot average");
    let origin = base.map(|b| load(b).map(|(t, _)| (b, t.vs.variables()))).transpose()?;
    let mut avg = Trainer::new(stats.net.clone(), stats.ppo.clone());
    let n = loaded.len() as f64;
    let (mine, theirs) = (first.vs.variables(), rest.iter().map(|(t, _)| t.vs.variables()).collect::<Vec<_>>());
    for (name, mut var) in avg.vs.variables() {
        let mut sum = mine.get(&name).map(|t| t.copy()).ok_or_else(|| mismatch(&dirs[0]))?;
        for (other, d) in theirs.iter().zip(&dirs[1..]) {
            sum += other.get(&name).filter(|x| x.size() == sum.size()).ok_or_else(|| mismatch(d))?;
        }
        let merged = match &origin {
            Some((b, o)) => {
                let at = o.get(&name).filter(|x| x.size() == sum.size()).ok_or_else(|| mismatch(b))?;
                sum - at * (n - 1.0)
            }
            None => sum / n,
        };
        tch::no_grad(|| var.copy_(&merged));
    }
    let opts: Vec<&super::adam::Adam> = loaded.iter().map(|(t, _)| &t.opt).collect();
    avg.opt.average(&opts).map_err(|m| io(out, m))?;
    avg.norms = (0..first.norms.len())
        .map(|k| RunningNorm::mixture(&loaded.iter().map(|(t, _)| &t.norms[k]).collect::<Vec<_>>()))
        .collect::<Option<_>>()
        .ok_or_else(|| mismatch(&dirs[0]))?;
    avg.set_lr(loaded.iter().map(|(t, _)| t.lr).sum::<f64>() / n);
    let most = |f: fn(&Stats) -> usize| loaded.iter().map(|(_, s)| f(s)).max().unwrap_or(0);
    save(out, &avg, most(|s| s.steps), most(|s| s.updates), &stats.task)
}
