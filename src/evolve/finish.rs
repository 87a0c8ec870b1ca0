//! The finish of a run: the best design the search found is trained on, from its own policy, with
//! the part of the step budget the search left (`final_fraction`). A search spreads its budget over
//! the whole population, so each species gets a small share; the design a user takes home should
//! get the rest. The phase runs in chunks, each a [`Job`] continuing from the last checkpoint in
//! `final/`, so a killed run resumes it where it stopped. `final/metrics.jsonl` gathers the PPO
//! updates of every chunk.

use super::error::{EvolveError, file_error, lost_job};
use super::job::{Executor, Job};
use super::run::{Event, Evolution};
use super::rundir::{BestEval, GenerationRecord, RunDir, save};
use crate::policy::checkpoint::OPTIMIZER_FILE;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Environment steps of one chunk of the final training (a checkpoint between chunks).
const CHUNK: usize = 50_000;

/// What `final/final.json` records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinalRecord {
    /// The species trained (the last generation's best by fitness).
    pub id: String,
    /// Its generation.
    pub generation: usize,
    /// Environment steps its policy had when the final training started.
    pub base_steps: usize,
    /// Environment steps the final training is to use.
    pub target_steps: usize,
    /// Environment steps it used so far.
    pub steps: usize,
    /// Mean return of the last chunk's last episodes (training, stochastic).
    pub fitness: Option<f64>,
    /// Why it stopped early, if it did (the robot exploded, PPO diverged).
    pub stopped: Option<String>,
    /// The deterministic evaluation (mean action) after the final training.
    pub eval: Option<BestEval>,
}

impl FinalRecord {
    /// Whether nothing is left to do.
    pub fn complete(&self) -> bool {
        self.stopped.is_some() || self.steps >= self.target_steps
    }
}

/// The folder of the final training.
pub fn final_dir(dir: &RunDir) -> PathBuf {
    dir.root.join("final")
}

/// The run's final record, when the run has one.
pub fn read_final(dir: &RunDir) -> Option<FinalRecord> {
    let text = std::fs::read_to_string(final_dir(dir).join("final.json")).ok()?;
    serde_json::from_str(&text).ok()
}

fn write_final(dir: &Path, rec: &FinalRecord) -> Result<(), EvolveError> {
    let p = dir.join("final.json");
    let text = serde_json::to_string_pretty(rec).map_err(|e| file_error(&p, e))?;
    save(&p, text.as_bytes())
}

fn trained_steps(dir: &Path) -> usize {
    crate::policy::checkpoint::read_stats(dir).map_or(0, |s| s.steps)
}

/// Appends the chunk's PPO updates (`train.jsonl`, rewritten by every chunk) to `metrics.jsonl`,
/// with steps counted from the start of the final training.
fn append_metrics(dir: &Path, before: usize) -> Result<(), EvolveError> {
    use std::io::Write;
    let text = std::fs::read_to_string(dir.join("train.jsonl")).unwrap_or_default();
    let p = dir.join("metrics.jsonl");
    let mut out = std::fs::OpenOptions::new().create(true).append(true).open(&p).map_err(|e| file_error(&p, e))?;
    for mut v in text.lines().filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()) {
        let steps = v["steps"].as_u64().unwrap_or(0) + before as u64;
        v["steps"] = steps.into();
        writeln!(out, "{v}").map_err(|e| file_error(&p, e))?;
    }
    Ok(())
}

impl Evolution {
    /// Environment steps the final training gets after a search that used `search_steps`: the rest
    /// of the budget, or, without a budget, `final_fraction / (1 − final_fraction)` of the search.
    pub fn final_steps(&self, search_steps: u64) -> usize {
        let f = self.cfg.final_fraction;
        if f <= 0.0 {
            return 0;
        }
        match self.cfg.budget_steps {
            Some(b) => b.saturating_sub(search_steps) as usize,
            None => (search_steps as f64 * f / (1.0 - f)).round() as usize,
        }
    }

    /// Trains the last generation's best species with the rest of the budget (or continues doing
    /// so), evaluates its mean action, and returns the record (`None` when the run has no final
    /// training or no valid species).
    pub fn train_final(
        &self,
        history: &[GenerationRecord],
        exec: &dyn Executor,
        on: &(dyn Fn(Event) + Sync),
    ) -> Result<Option<FinalRecord>, EvolveError> {
        let Some(last) = history.last() else { return Ok(None) };
        let target = self.final_steps(last.steps_total);
        if target == 0 {
            return Ok(None);
        }
        let dir = final_dir(&self.dir);
        // A record of another generation is stale (the search went on after a --resume with a
        // larger budget): the final training starts again from the new best.
        let mut rec = match read_final(&self.dir).filter(|r| r.generation == last.generation) {
            Some(r) => FinalRecord { target_steps: target, ..r },
            None => match self.start_final(last, target, &dir)? {
                Some(r) => r,
                None => return Ok(None),
            },
        };
        // The checkpoint is the truth about the steps done (a run killed after a chunk's
        // checkpoint but before its record resumes with the right count).
        rec.steps = trained_steps(&dir).saturating_sub(rec.base_steps);
        while !rec.complete() {
            let job = Job {
                id: rec.id.clone(),
                dir: dir.clone(),
                init_policy: Some(dir.clone()),
                net: self.cfg.net(),
                task: self.cfg.task.clone(),
                ppo: self.cfg.ppo.clone(),
                steps: CHUNK.min(rec.target_steps - rec.steps),
                seed: super::run::seeded(self.cfg.seed, u64::MAX - 3, rec.steps as u64),
                score: None,
            };
            let r = exec.run(std::slice::from_ref(&job), &|_| {}, &|_| {})?.pop().ok_or_else(|| lost_job(&job.id))?;
            append_metrics(&dir, rec.steps)?;
            match r.invalid {
                Some(why) => rec.stopped = Some(why),
                None => rec.fitness = Some(r.fitness),
            }
            rec.steps = trained_steps(&dir).saturating_sub(rec.base_steps);
            rec.eval = None;
            write_final(&dir, &rec)?;
            on(Event::FinalProgress(&rec));
        }
        if rec.eval.is_none() {
            let eval = self.evaluate_dir(&dir, u64::MAX - 2, self.cfg.eval_episodes.max(2));
            rec.eval = eval.map(|(e, _)| BestEval { id: rec.id.clone(), ..e });
            write_final(&dir, &rec)?;
        }
        Ok(Some(rec))
    }

    /// Copies the last generation's best species into `final/` and writes its first record.
    fn start_final(
        &self,
        last: &GenerationRecord,
        target: usize,
        dir: &Path,
    ) -> Result<Option<FinalRecord>, EvolveError> {
        let Some(best) = last.best() else { return Ok(None) };
        let src = self.dir.generation(last.generation).join(&best.id);
        if dir.exists() {
            std::fs::remove_dir_all(dir).map_err(|e| file_error(dir, e))?;
        }
        std::fs::create_dir_all(dir).map_err(|e| file_error(dir, e))?;
        for f in ["species.xml", "policy.safetensors", "stats.json", OPTIMIZER_FILE] {
            if f != OPTIMIZER_FILE || src.join(f).exists() {
                std::fs::copy(src.join(f), dir.join(f)).map_err(|e| file_error(&src.join(f), e))?;
            }
        }
        let rec = FinalRecord {
            id: best.id.clone(),
            generation: last.generation,
            base_steps: trained_steps(dir),
            target_steps: target,
            steps: 0,
            fitness: best.fitness,
            stopped: None,
            eval: None,
        };
        write_final(dir, &rec)?;
        Ok(Some(rec))
    }
}
