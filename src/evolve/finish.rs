//! The finish of a run: the best design the search found is trained on, from its own policy, with
//! the part of the step budget the search left (`final_fraction`). A search spreads its budget over
//! the whole population, so each species gets a small share; the design a user takes home should
//! get the rest. The phase runs in chunks, each a [`Job`] continuing from the last checkpoint in
//! `final/`, so a killed run resumes it where it stopped. `final/metrics.jsonl` gathers the PPO
//! updates of every chunk.
//!
//! With `final_candidates` > 1 the phase first screens the last generation's best few designs:
//! each trains on from its own policy with an equal share of `final_screen` of the phase's
//! steps (in `screen/`, in parallel on the executor), all are scored by their mean action on the
//! same starts, and the winner gets the rest; a fine-tuning that keeps the user's robot screens
//! it as one of them. A search's fitness ranks species after a few
//! thousand steps each; which design learns best with many more is what the user takes home
//! (measured: on the walker and the cheetah the search's best also won every screening,
//! docs/RESULTS.md, so the default is not to screen).

use super::error::{EvolveError, file_error, lost_job};
use super::job::{Executor, Job};
use super::run::{Event, Evolution};
use super::rundir::{BestEval, GenerationRecord, Lineage, RunDir, SpeciesRecord, save};
use crate::policy::checkpoint::OPTIMIZER_FILE;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Environment steps of one chunk of the final training (a checkpoint between chunks).
const CHUNK: usize = 50_000;

/// The fewest episodes the final design's deterministic evaluation runs (each from its own seeded
/// start): with two, one unlucky start that tips a biped over halved its score.
pub const FINAL_EVAL_EPISODES: usize = 8;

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
    /// The designs screened before it, when the run screens (`final_candidates` > 1).
    #[serde(default)]
    pub screened: Vec<Screened>,
}

/// One design screened for the final training: trained on briefly from its search policy, then
/// scored by its mean action on the starts every candidate gets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Screened {
    /// The species (of the final record's generation).
    pub id: String,
    /// Its fitness in the search.
    pub fitness: Option<f64>,
    /// Environment steps of its screening training.
    pub steps: usize,
    /// Environment steps of its evaluation.
    pub eval_steps: usize,
    /// Its mean-action return after the screening (`None`: it exploded or PPO diverged).
    pub eval: Option<f64>,
}

impl FinalRecord {
    /// Whether nothing is left to do.
    pub fn complete(&self) -> bool {
        self.stopped.is_some() || self.steps >= self.target_steps
    }

    /// Environment steps the screening used (training and evaluation of every candidate).
    pub fn screen_steps(&self) -> usize {
        self.screened.iter().map(|c| c.steps + c.eval_steps).sum()
    }

    /// Environment steps of the whole phase so far: the screening and the final training.
    pub fn used_steps(&self) -> usize {
        self.steps + self.screen_steps()
    }
}

/// The design the final training continues: a species folder and what the screening found.
struct Pick {
    /// The species.
    id: String,
    /// Its fitness in the search.
    fitness: Option<f64>,
    /// The folder its training continues from.
    src: PathBuf,
    /// The screened candidates (empty without screening).
    screened: Vec<Screened>,
}

/// The folder of the final training.
pub fn final_dir(dir: &RunDir) -> PathBuf {
    dir.root.join("final")
}

/// The folder of the screening: one subfolder per candidate.
pub fn screen_dir(dir: &RunDir) -> PathBuf {
    dir.root.join("screen")
}

/// The files of a species folder the final phase copies (the optimizer's only when present).
const POLICY_FILES: [&str; 4] = ["species.xml", "policy.safetensors", "stats.json", OPTIMIZER_FILE];

/// Copies a species folder's robot and policy into `dst`, emptied first.
fn copy_species(src: &Path, dst: &Path) -> Result<(), EvolveError> {
    if dst.exists() {
        std::fs::remove_dir_all(dst).map_err(|e| file_error(dst, e))?;
    }
    std::fs::create_dir_all(dst).map_err(|e| file_error(dst, e))?;
    for f in POLICY_FILES {
        if f != OPTIMIZER_FILE || src.join(f).exists() {
            std::fs::copy(src.join(f), dst.join(f)).map_err(|e| file_error(&src.join(f), e))?;
        }
    }
    Ok(())
}

/// The `n` best valid species of a generation by fitness, each robot once (a copy of a design
/// already chosen is skipped). With `start` (a fine-tuning that keeps the user's robot) and
/// `n` ≥ 2, the robot itself is one of them whatever its fitness: a search ranks designs after a
/// short training, and the screening is where the user's robot gets a longer one against them.
fn candidates<'a>(last: &'a GenerationRecord, gen_dir: &Path, n: usize, start: bool) -> Vec<&'a SpeciesRecord> {
    let mut ranked: Vec<&SpeciesRecord> = last.species.iter().filter(|s| s.fitness.is_some()).collect();
    ranked.sort_by(|a, b| b.fitness.partial_cmp(&a.fitness).unwrap_or(std::cmp::Ordering::Equal));
    // The start moves up to second place, behind the best (which a failed screening falls back on).
    if let Some(i) = ranked.iter().position(|s| s.mutation == Lineage::Start).filter(|&i| start && n >= 2 && i > 1) {
        ranked[1..=i].rotate_right(1);
    }
    let mut seen = Vec::new();
    let mut out = Vec::new();
    for s in ranked {
        let xml = std::fs::read_to_string(gen_dir.join(&s.id).join("species.xml")).unwrap_or_default();
        if !seen.contains(&xml) {
            seen.push(xml);
            out.push(s);
        }
        if out.len() == n {
            break;
        }
    }
    out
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
            Some(r) => FinalRecord { target_steps: target.saturating_sub(r.screen_steps()), ..r },
            None => match self.screen(last, target, exec)? {
                Some(pick) => self.start_final(last, pick, target, &dir)?,
                None => return Ok(None),
            },
        };
        // The checkpoint is the truth about the steps done (a run killed after a chunk's
        // checkpoint but before its record resumes with the right count).
        rec.steps = trained_steps(&dir).saturating_sub(rec.base_steps);
        while !rec.complete() {
            let steps = CHUNK.min(rec.target_steps - rec.steps);
            let job =
                self.train_on(&rec.id, &dir, steps, super::run::seeded(self.cfg.seed, u64::MAX - 3, rec.steps as u64));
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
            let eval = self.evaluate_dir(&dir, u64::MAX - 2, self.cfg.eval_episodes.max(FINAL_EVAL_EPISODES));
            rec.eval = eval.map(|(e, _)| BestEval { id: rec.id.clone(), ..e });
            write_final(&dir, &rec)?;
        }
        Ok(Some(rec))
    }

    /// A job that trains the species in folder `dir` on from the policy there.
    fn train_on(&self, id: &str, dir: &Path, steps: usize, seed: u64) -> Job {
        Job {
            id: id.to_string(),
            dir: dir.to_path_buf(),
            init_policy: Some(dir.to_path_buf()),
            net: self.cfg.net(),
            task: self.cfg.task.clone(),
            ppo: self.cfg.ppo.clone(),
            steps,
            seed,
            score: None,
        }
    }

    /// Picks the design of the final training: the last generation's best species, or, when the
    /// run screens, the candidate whose mean action is best after its screening.
    fn screen(&self, last: &GenerationRecord, target: usize, exec: &dyn Executor) -> Result<Option<Pick>, EvolveError> {
        let gen_dir = self.dir.generation(last.generation);
        let ranked = candidates(last, &gen_dir, self.cfg.final_candidates.max(1), self.cfg.keep_start);
        let pick = |s: &SpeciesRecord| Pick {
            id: s.id.clone(),
            fitness: s.fitness,
            src: gen_dir.join(&s.id),
            screened: vec![],
        };
        let each = (target as f64 * self.cfg.final_screen / ranked.len().max(1) as f64) as usize;
        if ranked.len() < 2 || each == 0 {
            return Ok(ranked.first().map(|s| pick(s)));
        }
        let root = screen_dir(&self.dir);
        // A screening of another generation is stale (the search went on after a --resume).
        let tag = root.join("generation");
        if std::fs::read_to_string(&tag).ok().and_then(|t| t.trim().parse::<usize>().ok()) != Some(last.generation) {
            if root.exists() {
                std::fs::remove_dir_all(&root).map_err(|e| file_error(&root, e))?;
            }
            std::fs::create_dir_all(&root).map_err(|e| file_error(&root, e))?;
            save(&tag, last.generation.to_string().as_bytes())?;
        }
        let mut jobs = Vec::new();
        for (i, s) in ranked.iter().enumerate() {
            let d = root.join(&s.id);
            let job = self.train_on(&s.id, &d, each, super::run::seeded(self.cfg.seed, u64::MAX - 4, i as u64));
            // A candidate whose screening did not finish starts it again from the search's policy.
            if job.finished().is_none() {
                copy_species(&gen_dir.join(&s.id), &d)?;
            }
            jobs.push(job);
        }
        let results = super::run::run_unfinished(exec, &jobs, &|_| {}, &|_| {})?;
        let seed = super::run::seeded(self.cfg.seed, u64::MAX - 4, u64::MAX);
        let episodes = self.cfg.eval_episodes.max(2);
        let screened: Vec<Screened> = ranked
            .iter()
            .zip(&results)
            .map(|(s, r)| {
                let d = root.join(&s.id);
                let eval = r.invalid.is_none().then(|| self.evaluate_dir(&d, seed, episodes)).flatten();
                Screened {
                    id: s.id.clone(),
                    fitness: s.fitness,
                    steps: r.steps,
                    eval_steps: eval.as_ref().map_or(0, |(_, n)| *n),
                    eval: eval.map(|(e, _)| e.mean_return).filter(|m| m.is_finite()),
                }
            })
            .collect();
        let best = (0..screened.len())
            .filter(|&i| screened[i].eval.is_some())
            .max_by(|&a, &b| screened[a].eval.partial_cmp(&screened[b].eval).unwrap_or(std::cmp::Ordering::Equal));
        // Every candidate failed its screening: the search's best goes on from its own policy.
        let won = best.map_or_else(|| pick(ranked[0]), |i| Pick { src: root.join(&ranked[i].id), ..pick(ranked[i]) });
        Ok(Some(Pick { screened, ..won }))
    }

    /// Copies the picked design into `final/` and writes its first record.
    fn start_final(
        &self,
        last: &GenerationRecord,
        pick: Pick,
        target: usize,
        dir: &Path,
    ) -> Result<FinalRecord, EvolveError> {
        copy_species(&pick.src, dir)?;
        let mut rec = FinalRecord {
            id: pick.id,
            generation: last.generation,
            base_steps: trained_steps(dir),
            target_steps: 0,
            steps: 0,
            fitness: pick.fitness,
            stopped: None,
            eval: None,
            screened: pick.screened,
        };
        // The screening is paid from the phase's steps.
        rec.target_steps = target.saturating_sub(rec.screen_steps());
        write_final(dir, &rec)?;
        Ok(rec)
    }
}
