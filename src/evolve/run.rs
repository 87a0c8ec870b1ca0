//! Algorithm 1 of the paper: train and score a generation of N species (each continuing from its
//! own or its parent's policy), remove the worst K, propose C children mutated from survivors
//! chosen uniformly, keep K of them by the GM-UC surrogate, repeat, until the generation count or
//! the step budget is reached. Every generation is committed to the run directory before the next
//! starts, so a killed run resumes from its last complete generation.

use super::config::{ChainMerge, Pruning, RunConfig, Selection};
use super::error::{EvolveError, file_error, lost_job};
use super::job::{Executor, Job, JobResult, Scoring};
use super::rundir::{BestEval, GenerationRecord, Lineage, RunDir, SpeciesRecord, save};
use super::surrogate::Surrogate;
use crate::mjcf::mutate::{Mutation, body_count};
use crate::mjcf::{BodyGraph, DesignSpace, Document, Op, Request, View};
use crate::policy::GraphTensors;
use crate::policy::gnn::Aggregation;
use crate::policy::train::Acting;
use crate::sim::plausible::{mutate_chain_plausibly, mutate_plausibly};
use crate::sim::task::compose;
use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::path::PathBuf;

/// One species of a population, kept in memory from its birth to its selection: its robot, where
/// it came from, and the policy it starts training from. Its record on disk
/// ([`SpeciesRecord`]) is what a resumed run reads back.
#[derive(Debug, Clone)]
pub struct Species {
    /// Species id.
    pub id: String,
    /// Its parent.
    pub parent: Option<String>,
    /// What made it.
    pub lineage: Lineage,
    /// Generation of birth.
    pub born: usize,
    /// Generation its lineage last grew (`SpeciesRecord::grown`).
    pub grown: usize,
    /// The surrogate's prediction.
    pub predicted: Option<f64>,
    /// The species' robot.
    pub doc: Document,
    /// The policy it starts from, if it inherits one.
    pub policy: Option<PolicyRef>,
}

/// A trained policy a species starts from.
#[derive(Debug, Clone)]
pub struct PolicyRef {
    /// The species it belongs to.
    pub owner: String,
    /// Its folder (a species folder of an earlier generation).
    pub dir: PathBuf,
}

/// What the caller hears about while a run goes.
#[derive(Debug)]
pub enum Event<'a> {
    /// A generation starts with this many species.
    GenerationStart {
        /// Generation.
        generation: usize,
        /// Species in it.
        species: usize,
    },
    /// A species finished training.
    SpeciesDone(&'a JobResult),
    /// A cluster executor's queue changed (e.g. `slurm 12: 3 queued, 2 running, 11 done`).
    Queue(&'a str),
    /// A generation was committed.
    GenerationDone(&'a GenerationRecord),
    /// A chunk of the final training of the best design was checkpointed.
    FinalProgress(&'a super::finish::FinalRecord),
}

/// An evolution run bound to its directory.
pub struct Evolution {
    /// Settings.
    pub cfg: RunConfig,
    /// The design space children grow in.
    pub space: DesignSpace,
    /// The robot the initial population comes from (a template's root or the user's robot).
    pub start: Document,
    /// Whether the initial population is the start robot and its mutations (fine-tuning) rather
    /// than random graphs.
    pub finetune: bool,
    /// The run directory.
    pub dir: RunDir,
    graphs: HashMap<String, GraphTensors>,
    surrogate_loss: Option<f64>,
    surrogate_secs: Option<f64>,
    _lock: super::rundir::FolderLock,
}

/// A seed derived from the run's seed and two labels (generation, species index, ...).
pub(super) fn seeded(seed: u64, a: u64, b: u64) -> u64 {
    let mut r =
        ChaCha8Rng::seed_from_u64(seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xBF58_476D_1CE4_E5B9));
    r.random()
}

/// Adam steps of a surrogate fit that starts from the previous selection's weights (a cold fit
/// takes 200 + 2 per species, up to 500).
const WARM_FIT_STEPS: usize = 100;

/// The folder of the surrogate's weights after each selection (outside the generations' folders,
/// which stay as they were committed).
const SURROGATE_DIR: &str = "surrogate";

fn species_id(n: usize) -> String {
    format!("s{n:05}")
}

impl Evolution {
    /// A new run: writes `run.toml`, `design.toml` and `start.xml`. Refuses a folder that
    /// already holds a run.
    pub fn create(
        dir: RunDir,
        cfg: RunConfig,
        space: DesignSpace,
        start: Document,
        finetune: bool,
    ) -> Result<Evolution, EvolveError> {
        cfg.check()?;
        let lock = super::rundir::lock_folder(&dir.root, "run")?;
        if dir.config_path().exists() {
            return Err(EvolveError::Exists { path: dir.root.clone() });
        }
        std::fs::create_dir_all(dir.root.join("generations")).map_err(|e| file_error(&dir.root, e))?;
        let design = toml::to_string(&space).map_err(|e| file_error(&dir.root.join("design.toml"), e))?;
        save(&dir.root.join("design.toml"), design.as_bytes())?;
        save(&dir.root.join("start.xml"), start.to_xml().as_bytes())?;
        let marker = if finetune { "finetune" } else { "random" };
        save(&dir.root.join("start.kind"), marker.as_bytes())?;
        dir.write_config(&cfg)?;
        Ok(Evolution {
            cfg,
            space,
            start,
            finetune,
            dir,
            graphs: HashMap::new(),
            surrogate_loss: None,
            surrogate_secs: None,
            _lock: lock,
        })
    }

    /// An existing run, as written by [`Evolution::create`].
    pub fn open(dir: RunDir) -> Result<Evolution, EvolveError> {
        let cfg = dir.read_config()?;
        let lock = super::rundir::lock_folder(&dir.root, "run")?;
        let space = DesignSpace::load(&dir.root.join("design.toml"))?;
        let start = Document::load(&dir.root.join("start.xml"))?;
        let kind = std::fs::read_to_string(dir.root.join("start.kind")).unwrap_or_default();
        Ok(Evolution {
            cfg,
            space,
            start,
            finetune: kind.trim() == "finetune",
            dir,
            graphs: HashMap::new(),
            surrogate_loss: None,
            surrogate_secs: None,
            _lock: lock,
        })
    }

    /// Runs (or resumes) until the generation count or the search's share of the budget is
    /// reached, then the final training of the best design (see [`super::finish`]). Returns the
    /// records of every complete generation.
    pub fn run(
        &mut self,
        exec: &dyn Executor,
        on: &(dyn Fn(Event) + Sync),
    ) -> Result<Vec<GenerationRecord>, EvolveError> {
        let done = self.dir.complete_generations();
        // The generation that was running when the run stopped keeps its finished jobs.
        self.dir.remove_unfinished(done.last().map_or(0, |g| g + 1))?;
        let mut history: Vec<GenerationRecord> =
            done.iter().map(|&g| self.dir.read_generation(g)).collect::<Result<_, _>>()?;
        // A run killed between committing a generation and pruning the one before prunes it now.
        if let [.., before, _] = history.as_slice() {
            self.dir.prune_generation(before, self.cfg.keep_policies);
        }
        match history.last() {
            Some(last) => self.dir.repair_logs(last.generation)?,
            None => {
                for p in [self.dir.genealogy(), self.dir.metrics()] {
                    save(&p, b"")?;
                }
            }
        }
        let t_pop = std::time::Instant::now();
        let mut pop = match history.last() {
            Some(last) => self.next_population(&history, last.generation, &[])?,
            None => self.initial_population()?,
        };
        let mut pop_secs = t_pop.elapsed().as_secs_f64();
        while !self.finished(&history) {
            let g = history.last().map_or(0, |r| r.generation + 1);
            let rec = self.evaluate(g, &pop, &history, exec, on, pop_secs)?;
            self.dir.commit_generation(&rec)?;
            self.dir.append_logs(&rec)?;
            if let Some(before) = history.last() {
                self.dir.prune_generation(before, self.cfg.keep_policies);
            }
            on(Event::GenerationDone(&rec));
            history.push(rec);
            if self.finished(&history) {
                break;
            }
            let t_pop = std::time::Instant::now();
            pop = self.next_population(&history, g, &pop)?;
            pop_secs = t_pop.elapsed().as_secs_f64();
        }
        self.train_final(&history, exec, on)?;
        Ok(history)
    }

    fn finished(&self, history: &[GenerationRecord]) -> bool {
        let gens = history.len();
        let steps = history.last().map_or(0, |r| r.steps_total);
        self.cfg.generations.is_some_and(|g| gens >= g) || self.cfg.search_budget().is_some_and(|b| steps >= b)
    }

    /// A random graph of the template: a limb on its root, up to `initial_limbs − 1` more growths
    /// (add-node or add-graph, as long as one fits), more growths while it has fewer bodies than
    /// the design space's `min_bodies`, then up to `initial_mutations − 1` random mutations.
    fn random_graph(&self, rng: &mut ChaCha8Rng) -> Result<Document, EvolveError> {
        let first = Request { op: Some(Op::AddNode), ..Default::default() };
        let (mut doc, _) = self.mutate(&self.start, first, rng)?;
        let more = if self.cfg.initial_limbs > 1 { rng.random_range(0..self.cfg.initial_limbs) } else { 0 };
        for _ in 0..more {
            match self.grow(&doc, rng) {
                Ok(grown) => doc = grown,
                Err(_) => break,
            }
        }
        let doc = self.grow_to_minimum(doc, rng)?;
        let extra = rng.random_range(0..self.cfg.initial_mutations.max(1));
        let (doc, _) = mutate_chain_plausibly(&doc, &self.space, Request::default(), extra, &self.cfg.task, rng)?;
        Ok(doc)
    }

    /// `doc` with one more limb or copied sub-tree (Add-Node or Add-Graph, even odds).
    fn grow(&self, doc: &Document, rng: &mut ChaCha8Rng) -> Result<Document, EvolveError> {
        let op = if rng.random_bool(0.5) { Op::AddNode } else { Op::AddGraph };
        Ok(self.mutate(doc, Request { op: Some(op), ..Default::default() }, rng)?.0)
    }

    /// `doc` grown until it has the design space's `min_bodies` (Del-Graph never goes below it, so
    /// a space with a floor on complexity gets random graphs that start on it). A space whose
    /// minimum is 1 draws nothing. Gives up after a bounded number of failed growths and keeps
    /// the graph it has.
    fn grow_to_minimum(&self, mut doc: Document, rng: &mut ChaCha8Rng) -> Result<Document, EvolveError> {
        let mut failures = 0;
        while body_count(&doc)? < self.space.min_bodies && failures < 4 * self.space.min_bodies {
            match self.grow(&doc, rng) {
                Ok(grown) => doc = grown,
                Err(_) => failures += 1,
            }
        }
        Ok(doc)
    }

    /// A mutation of `doc` that MuJoCo judges plausible at birth in the task's world.
    fn mutate(&self, doc: &Document, req: Request, rng: &mut ChaCha8Rng) -> Result<(Document, Mutation), EvolveError> {
        Ok(mutate_plausibly(doc, &self.space, req, &self.cfg.task, rng)?)
    }

    fn request(&self) -> Request {
        Request { keep_topology: self.cfg.keep_topology, ..Default::default() }
    }

    fn initial_population(&mut self) -> Result<Vec<Species>, EvolveError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seeded(self.cfg.seed, 0, 0));
        let mut pop = Vec::new();
        for i in 0..self.cfg.population {
            let (doc, how) = if !self.finetune {
                (self.random_graph(&mut rng)?, Lineage::Random)
            } else if i == 0 {
                (self.start.clone(), Lineage::Start)
            } else {
                match (0..10).find_map(|_| self.mutate(&self.start, self.request(), &mut rng).ok()) {
                    Some((d, m)) => (d, Lineage::from(&m)),
                    None => (self.start.clone(), Lineage::Copy),
                }
            };
            pop.push(Species {
                id: species_id(i),
                parent: None,
                lineage: how,
                born: 0,
                grown: 0,
                predicted: None,
                doc,
                policy: None,
            });
        }
        Ok(pop)
    }

    /// Writes the species, runs the jobs, and gathers the generation's record (not yet committed).
    fn evaluate(
        &self,
        g: usize,
        pop: &[Species],
        history: &[GenerationRecord],
        exec: &dyn Executor,
        on: &(dyn Fn(Event) + Sync),
        pop_secs: f64,
    ) -> Result<GenerationRecord, EvolveError> {
        let t0 = std::time::Instant::now();
        let tmp = self.dir.generation_tmp(g);
        let mut jobs = self.write_jobs(g, pop, &tmp)?;
        on(Event::GenerationStart { generation: g, species: jobs.len() });
        let t_exec = std::time::Instant::now();
        let results = match self.cfg.shared_chains {
            0 => run_unfinished(exec, &jobs, &|r| on(Event::SpeciesDone(r)), &|s| on(Event::Queue(s)))?,
            chains => run_chains(exec, &mut jobs, chains, on)?,
        };
        let exec_secs = t_exec.elapsed().as_secs_f64();
        let species = self.records(g, pop, &results, &jobs);
        if self.cfg.shared_chains > 1 {
            let base = chains_start(&jobs, self.cfg.shared_chains).filter(|_| self.cfg.chain_merge == ChainMerge::Sum);
            merge_chains(&species, self.cfg.shared_chains, &tmp, base.as_deref())?;
        }
        let best_eval = self.evaluate_best(g, &tmp, &species);
        let eval_steps = best_eval.as_ref().map_or(0, |(_, n)| *n as u64);
        let steps: u64 = results.iter().map(|r| r.steps as u64).sum::<u64>() + eval_steps;
        let before = history.last().map_or(0, |r| r.steps_total);
        let (surrogate_loss, surrogate_secs) = (self.surrogate_loss, self.surrogate_secs);
        Ok(GenerationRecord {
            generation: g,
            species,
            steps,
            steps_total: before + steps,
            secs: t0.elapsed().as_secs_f64(),
            driver_secs: pop_secs + t0.elapsed().as_secs_f64() - exec_secs,
            surrogate_loss,
            surrogate_secs,
            best_eval: best_eval.map(|(e, _)| e),
        })
    }

    /// Generation `g`'s training jobs, one per species, each in its folder under `tmp` with its
    /// `species.xml` written; a folder left by an interrupted run keeps its result only for the
    /// same species, and folders of species no longer in `pop` are removed.
    fn write_jobs(&self, g: usize, pop: &[Species], tmp: &std::path::Path) -> Result<Vec<Job>, EvolveError> {
        std::fs::create_dir_all(tmp).map_err(|e| file_error(tmp, e))?;
        remove_strangers(tmp, pop);
        let mut jobs = Vec::new();
        for (i, m) in pop.iter().enumerate() {
            let d = tmp.join(&m.id);
            std::fs::create_dir_all(&d).map_err(|e| file_error(&d, e))?;
            let xml = m.doc.to_xml();
            if std::fs::read_to_string(d.join("species.xml")).is_ok_and(|old| old != xml) {
                let _ = std::fs::remove_file(d.join(super::job::JOB_FILE));
            }
            save(&d.join("species.xml"), xml.as_bytes())?;
            jobs.push(Job {
                id: m.id.clone(),
                dir: d,
                init_policy: m.policy.as_ref().map(|p| p.dir.clone()),
                net: self.cfg.net(),
                task: self.cfg.task.clone(),
                ppo: self.cfg.ppo.clone(),
                steps: self.cfg.steps_per_generation,
                seed: seeded(self.cfg.seed, g as u64 + 1, i as u64),
                score: self.scoring(g),
            });
        }
        Ok(jobs)
    }

    /// The records of generation `g`'s species from their jobs' results.
    fn records(&self, g: usize, pop: &[Species], results: &[JobResult], jobs: &[Job]) -> Vec<SpeciesRecord> {
        // Along shared chains a species starts from the one before it, named by its folder.
        let started_from = |m: &Species, j: &Job| match self.cfg.shared_chains {
            0 => m.policy.as_ref().map(|p| p.owner.clone()),
            _ => j.init_policy.as_ref().and_then(|d| d.file_name()).map(|n| n.to_string_lossy().to_string()),
        };
        pop.iter()
            .zip(results)
            .zip(jobs)
            .map(|((m, r), j)| SpeciesRecord {
                id: m.id.clone(),
                parent: m.parent.clone(),
                mutation: m.lineage.clone(),
                born: m.born,
                grown: Some(m.grown),
                generation: g,
                fitness: r.fitness.is_finite().then_some(r.fitness),
                train_return: r.train_return,
                invalid: r.invalid.clone(),
                predicted: m.predicted,
                policy_from: started_from(m, j),
                steps: r.steps,
                secs: r.secs,
                // A robot whose graph cannot be built is recorded without a plan.
                plan: body_plan(&m.doc).ok(),
            })
            .collect()
    }

    /// How generation `g`'s species are scored: the mean action on `fitness_episodes` episodes from
    /// one seed for all of them, or (0 episodes) by their training return.
    fn scoring(&self, g: usize) -> Option<Scoring> {
        let episodes = self.cfg.fitness_episodes;
        (episodes > 0).then(|| Scoring { episodes, seed: seeded(self.cfg.seed, g as u64 + 1, u64::MAX - 2) })
    }

    /// The deterministic evaluation of the generation's best species and the environment steps it
    /// took (`None` when off, or when nothing is valid or the policy cannot be read).
    fn evaluate_best(&self, g: usize, dir: &std::path::Path, species: &[SpeciesRecord]) -> Option<(BestEval, usize)> {
        let episodes = self.cfg.eval_episodes;
        let best =
            species.iter().filter(|s| s.fitness.is_some()).max_by(|a, b| a.fitness.partial_cmp(&b.fitness).unwrap())?;
        if episodes == 0 {
            return None;
        }
        let seed = seeded(self.cfg.seed, g as u64 + 1, u64::MAX - 1);
        let (mut e, used) = self.evaluate_dir(&dir.join(&best.id), seed, episodes)?;
        e.id = best.id.clone();
        Some((e, used))
    }

    /// The mean-action evaluation of the species in folder `d` (`species.xml` and its policy) over
    /// `episodes` episodes, and the environment steps it took.
    pub(super) fn evaluate_dir(&self, d: &std::path::Path, seed: u64, episodes: usize) -> Option<(BestEval, usize)> {
        let (mut trainer, _) = crate::policy::checkpoint::load(d).ok()?;
        let doc = Document::load(&d.join("species.xml")).ok()?;
        let sim = crate::sim::Species::new(&doc, &self.cfg.task).ok()?;
        let r = crate::policy::train::evaluate(&mut trainer, &sim, &self.cfg.task, episodes, seed, Acting::Mean);
        let mean_return = r.mean_return();
        let used = r.lengths.iter().sum();
        let id = d.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        Some((BestEval { id, mean_return, returns: r.returns, seed }, used))
    }

    /// The robot of species `id` as generation `g` evaluated it: from the population still in
    /// memory, else (a resumed run) read from the generation's folder.
    fn species_doc(&self, evaluated: &[Species], g: usize, id: &str) -> Result<Document, EvolveError> {
        match evaluated.iter().find(|s| s.id == id) {
            Some(s) => Ok(s.doc.clone()),
            None => Ok(Document::load(&self.dir.generation(g).join(id).join("species.xml"))?),
        }
    }

    /// Generation `g`'s records with every valid species' body plan, for a run that caps its
    /// niches: a run from before plans were recorded gets them from the species' robots.
    fn planned<'r>(
        &self,
        species: &'r [SpeciesRecord],
        evaluated: &[Species],
        g: usize,
    ) -> Result<std::borrow::Cow<'r, [SpeciesRecord]>, EvolveError> {
        let unplanned = |s: &SpeciesRecord| s.fitness.is_some() && s.plan.is_none();
        if self.cfg.niche_cap == 0 || !species.iter().any(unplanned) {
            return Ok(species.into());
        }
        let mut filled = species.to_vec();
        for s in filled.iter_mut().filter(|s| unplanned(s)) {
            s.plan = Some(body_plan(&self.species_doc(evaluated, g, &s.id)?)?);
        }
        Ok(filled.into())
    }

    /// Survivors of generation `g` (its population `evaluated`, or empty when resuming) and the
    /// children chosen for generation `g + 1`.
    fn next_population(
        &mut self,
        history: &[GenerationRecord],
        g: usize,
        evaluated: &[Species],
    ) -> Result<Vec<Species>, EvolveError> {
        let rec =
            history.last().ok_or_else(|| EvolveError::Records { message: "no generation to select from".into() })?;
        let mut rng = ChaCha8Rng::seed_from_u64(seeded(self.cfg.seed, g as u64 + 1, u64::MAX));
        let next_id = history.iter().flat_map(|r| &r.species).filter_map(|s| s.id[1..].parse::<usize>().ok()).max();
        let mut next_id = next_id.map_or(0, |n| n + 1);
        let reset = self.cfg.reset_every.is_some_and(|f| (g + 1).is_multiple_of(f));
        let gen_dir = self.dir.generation(g);
        let policy_of = |s: &SpeciesRecord| {
            (s.fitness.is_some()).then(|| PolicyRef { owner: s.id.clone(), dir: gen_dir.join(&s.id) })
        };
        let shared = match self.cfg.shared_chains {
            0 => None,
            chains => shared_start(&rec.species, chains, &gen_dir)?,
        };
        let sharing = self.cfg.shared_chains > 0;
        let policy_of = |s: &SpeciesRecord| if sharing { shared.clone() } else { policy_of(s) };
        let keep = if self.cfg.method.random_graphs() { 0 } else { self.cfg.population - self.cfg.eliminated() };
        let protection =
            Protection { all: self.cfg.protect, growth: self.cfg.protect_growth, start: self.cfg.keep_start };
        let species = self.planned(&rec.species, evaluated, g)?;
        let rules = Rules { keep, protect: protection, niche_cap: self.cfg.niche_cap, selection: self.cfg.selection };
        let ranked = survivors(&species, g, rules);
        let mut pop = Vec::new();
        for s in &ranked {
            let policy = (self.cfg.method.survivors_keep_policy() && !reset).then(|| policy_of(s)).flatten();
            pop.push(Species {
                id: s.id.clone(),
                parent: s.parent.clone(),
                lineage: s.mutation.clone(),
                born: s.born,
                grown: grown(s),
                predicted: s.predicted,
                doc: self.species_doc(evaluated, g, &s.id)?,
                policy,
            });
        }
        let wanted = self.cfg.population - pop.len();
        let children = if ranked.is_empty() {
            self.random_children(wanted, &mut rng)?
        } else {
            // Every robot of the generation, for the parents and the surrogate's graphs.
            let docs = evaluated.iter().chain(&pop).map(|s| (s.id.clone(), s.doc.clone())).collect();
            self.mutated_children(history, &ranked, docs, wanted, &mut rng)?
        };
        for Child { doc, parent, lineage, predicted } in children {
            let from = parent.as_ref().and_then(|p| ranked.iter().find(|s| &s.id == p));
            let policy = match from {
                Some(s) if self.cfg.method.children_inherit() && !reset => policy_of(s),
                _ => None,
            };
            // A child without a parent (a random graph) starts its own age, as one that grew.
            let grown = match from {
                Some(s) if !lineage.grew() => grown(s),
                _ => g + 1,
            };
            let id = species_id(next_id);
            pop.push(Species { id, parent, lineage, born: g + 1, grown, predicted, doc, policy });
            next_id += 1;
        }
        Ok(pop)
    }

    /// Fresh random graphs; where none can be grown plausibly (a start robot that explodes on its
    /// own, say), a copy of the start competes instead.
    fn random_children(&self, n: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Child>, EvolveError> {
        let one = |rng: &mut ChaCha8Rng| match self.random_graph(rng) {
            Ok(doc) => Child { doc, parent: None, lineage: Lineage::Random, predicted: None },
            Err(_) => Child { doc: self.start.clone(), parent: None, lineage: Lineage::Copy, predicted: None },
        };
        Ok((0..n).map(|_| one(rng)).collect())
    }

    fn mutated_children(
        &mut self,
        history: &[GenerationRecord],
        parents: &[&SpeciesRecord],
        docs: HashMap<String, Document>,
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Child>, EvolveError> {
        if !self.cfg.uses_surrogate() {
            return (0..n).map(|_| self.propose(parents, &docs, None, n, rng)).collect();
        }
        // Candidates in groups, one group per child: with `keep_mix` each group's operator is
        // drawn from the design space's mix and the surrogate picks the best of the group, so
        // the children keep the mix (a surrogate free to choose among all candidates picks
        // almost only perturbations of the best body, and the topology stops changing).
        // (groups, candidates per group, children per group)
        let (groups, per_child, quota) = if self.cfg.keep_mix {
            (n, self.cfg.candidates.max(n).div_ceil(n), 1)
        } else {
            (1, self.cfg.candidates.max(n), n)
        };
        let (mut group_of, mut cands) = (Vec::new(), Vec::new());
        for group in 0..groups {
            let op = (self.cfg.keep_mix && !self.cfg.keep_topology).then(|| draw_op(&self.space.mutation, rng));
            for _ in 0..per_child {
                cands.push(self.propose(parents, &docs, op, per_child, rng)?);
                group_of.push(group);
            }
        }
        let predicted = self.rank(history, &docs, &cands, rng)?;
        let scored = predicted.into_iter().zip(group_of).zip(cands).map(|((p, group), c)| (p, group, c)).collect();
        Ok(best_per_group(scored, groups, quota, n)
            .into_iter()
            .map(|(p, c)| Child { predicted: Some(p), ..c })
            .collect())
    }

    /// One plausible child of a parent picked uniformly: by operator `op` when one applies to
    /// some parent within `tries` attempts, then by any operator; after `2 · tries` failed
    /// attempts, an unchanged copy of the last parent tried competes instead of stopping the run
    /// (a parent no operator applies to, e.g. nothing to perturb).
    fn propose(
        &self,
        parents: &[&SpeciesRecord],
        docs: &HashMap<String, Document>,
        op: Option<Op>,
        tries: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Child, EvolveError> {
        let tries = tries.max(4);
        let mut attempt = 0;
        loop {
            let p =
                parents.choose(rng).ok_or_else(|| EvolveError::Records { message: "no parent to mutate".into() })?;
            let doc = &docs[&p.id];
            let parent = Some(p.id.clone());
            let req = Request { op: if attempt < tries { op } else { None }, ..self.request() };
            match self.mutate(doc, req, rng) {
                Ok((child, m)) => return Ok(Child { doc: child, parent, lineage: Lineage::from(&m), predicted: None }),
                Err(_) if attempt >= 2 * tries => {
                    return Ok(Child { doc: doc.clone(), parent, lineage: Lineage::Copy, predicted: None });
                }
                Err(_) => attempt += 1,
            }
        }
    }

    /// Where the surrogate fitted after generation `g` is kept.
    fn surrogate_file(&self, g: usize) -> PathBuf {
        self.dir.root.join(SURROGATE_DIR).join(format!("after-{g}.safetensors"))
    }

    /// The surrogate's predictions for the candidates, after fitting it on every evaluation so far
    /// (each species' latest fitness).
    fn rank(
        &mut self,
        history: &[GenerationRecord],
        known: &HashMap<String, Document>,
        cands: &[Child],
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<f64>, EvolveError> {
        let mut latest: HashMap<String, (usize, f64)> = HashMap::new();
        for r in history {
            for s in &r.species {
                if let Some(f) = s.fitness {
                    latest.insert(s.id.clone(), (r.generation, f));
                }
            }
        }
        let t0 = std::time::Instant::now();
        let mut ids: Vec<(String, usize, f64)> = latest.into_iter().map(|(id, (g, f))| (id, g, f)).collect();
        ids.sort_by(|a, b| a.0.cmp(&b.0));
        for (id, g, _) in &ids {
            if self.graphs.contains_key(id) {
                continue;
            }
            let doc = match known.get(id) {
                Some(d) => d.clone(),
                None => self.species_doc(&[], *g, id)?,
            };
            if let Ok(t) = graph_tensors(&doc, &self.cfg.task) {
                self.graphs.insert(id.clone(), t);
            }
        }
        let data: Vec<(&GraphTensors, f64)> =
            ids.iter().filter_map(|(id, _, f)| self.graphs.get(id).map(|t| (t, *f))).collect();
        tch::manual_seed(rng.random::<i64>());
        let mut s = Surrogate::new();
        // The fit starts from the weights the last selection fitted (read from disk, so a resumed
        // run fits exactly as an uninterrupted one) and needs fewer steps then; each step sees at
        // most FIT_BATCH graphs, so the fit's cost is bounded however long the run.
        let g = history.last().map(|r| r.generation);
        let warm = g.and_then(|g| g.checked_sub(1)).is_some_and(|p| s.load(&self.surrogate_file(p)).is_ok());
        let steps = if warm { WARM_FIT_STEPS } else { 200 + 2 * data.len().min(150) };
        self.surrogate_loss = Some(s.fit(&data, steps));
        // A resumed selection that had saved its weights before the run stopped keeps them.
        if let Some(p) = g.map(|g| self.surrogate_file(g)).filter(|p| !p.exists()) {
            s.save(&p).map_err(|e| file_error(&p, e))?;
        }
        let graphs: Vec<GraphTensors> =
            cands.iter().map(|c| graph_tensors(&c.doc, &self.cfg.task)).collect::<Result<_, _>>()?;
        let mask = (self.cfg.pruning == Pruning::GmUc).then(Surrogate::sample_mask);
        let predicted = s.predict(&graphs, mask.as_ref());
        self.surrogate_secs = Some(t0.elapsed().as_secs_f64());
        Ok(predicted)
    }
}

/// A proposed child.
struct Child {
    /// Its robot.
    doc: Document,
    /// The species it was made from.
    parent: Option<String>,
    /// How.
    lineage: Lineage,
    /// The surrogate's prediction, once ranked.
    predicted: Option<f64>,
}

/// The graph tensors of a species composed into the task's world (no compile needed).
pub fn graph_tensors(doc: &Document, task: &crate::sim::TaskConfig) -> Result<GraphTensors, EvolveError> {
    let composed = compose(doc, task)?;
    let view = View::new(&composed)?;
    let graph = BodyGraph::build(&composed, &view)?;
    Ok(GraphTensors::new(&graph, Aggregation::Mean))
}

/// How long newborn species are safe from elimination, in generations after their first
/// evaluation: every child, and children that grew (Add-Node, Add-Graph).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Protection {
    /// Every child.
    pub all: usize,
    /// Children that grew bodies.
    pub growth: usize,
    /// The user's robot a fine-tuning started from (`keep_start`): never eliminated.
    pub start: bool,
}

impl Protection {
    /// Which of three tiers species `s` is in at generation `g`, kept in this order: 0 the kept
    /// start, 1 a newborn still protected, 2 every other.
    fn tier(&self, s: &SpeciesRecord, g: usize) -> u8 {
        if self.start && s.mutation == Lineage::Start {
            return 0;
        }
        let span = if s.mutation.grew() { self.all.max(self.growth) } else { self.all };
        if g < s.born + span { 1 } else { 2 }
    }
}

/// How a generation's survivors are chosen.
#[derive(Debug, Clone, Copy)]
pub(super) struct Rules {
    /// How many survive.
    pub keep: usize,
    /// Who is safe from elimination.
    pub protect: Protection,
    /// Most survivors per body plan while other plans wait (0: no cap).
    pub niche_cap: usize,
    /// How the unprotected ones are ranked.
    pub selection: Selection,
}

/// The generation a species' lineage last grew (its own birth in runs from before it was
/// recorded).
fn grown(s: &SpeciesRecord) -> usize {
    s.grown.unwrap_or(s.born)
}

/// The Pareto front of each species of `ranked` on fitness and the youth of its last growth (0
/// the first: no other species is both as fit and as young, and better in one).
fn age_fronts(ranked: &[&SpeciesRecord]) -> Vec<usize> {
    let dominates = |a: &SpeciesRecord, b: &SpeciesRecord| {
        let (fa, fb, ya, yb) = (a.fitness, b.fitness, grown(a), grown(b));
        fa >= fb && ya >= yb && (fa > fb || ya > yb)
    };
    let mut front = vec![usize::MAX; ranked.len()];
    for k in 0.. {
        let open: Vec<usize> = (0..ranked.len()).filter(|&i| front[i] == usize::MAX).collect();
        if open.is_empty() {
            break;
        }
        let first: Vec<usize> =
            open.iter().copied().filter(|&i| !open.iter().any(|&j| dominates(ranked[j], ranked[i]))).collect();
        first.into_iter().for_each(|i| front[i] = k);
    }
    front
}

/// The species of generation `g` that survive (`rules.keep` of them), best first: the valid
/// species by fitness (with `Selection::AgeFitness`, by their front of fitness and growth age
/// first), except that a kept start goes first and protected newborns ahead of older ones (the
/// best of them, when they alone exceed `keep`); with a niche cap, an unprotected species whose
/// body plan already has its cap of survivors waits until every other has had its place.
pub(super) fn survivors(species: &[SpeciesRecord], g: usize, rules: Rules) -> Vec<&SpeciesRecord> {
    let by_fitness = |a: &&SpeciesRecord, b: &&SpeciesRecord| b.fitness.partial_cmp(&a.fitness).unwrap();
    let mut ranked: Vec<&SpeciesRecord> = species.iter().filter(|s| s.fitness.is_some()).collect();
    ranked.sort_by(by_fitness);
    if rules.selection == Selection::AgeFitness {
        let fronts = age_fronts(&ranked);
        let mut indexed: Vec<(usize, &SpeciesRecord)> = fronts.into_iter().zip(ranked).collect();
        indexed.sort_by_key(|(f, _)| *f);
        ranked = indexed.into_iter().map(|(_, s)| s).collect();
    }
    // Stable sorts: within a tier the order stays by front and fitness.
    let protect = rules.protect;
    ranked.sort_by_key(|s| protect.tier(s, g));
    if rules.niche_cap > 0 {
        ranked = capped(ranked, rules.niche_cap, |s| protect.tier(s, g) < 2);
    }
    ranked.truncate(rules.keep);
    ranked.sort_by(by_fitness);
    ranked
}

/// `ranked` reordered so that each body plan's species beyond `cap` (the `exempt` ones aside,
/// which keep their places and count towards their plan's) come after all others, in their order.
fn capped(ranked: Vec<&SpeciesRecord>, cap: usize, exempt: impl Fn(&SpeciesRecord) -> bool) -> Vec<&SpeciesRecord> {
    let mut count: HashMap<Option<&str>, usize> = HashMap::new();
    let (mut first, mut waiting) = (Vec::new(), Vec::new());
    for s in ranked {
        let n = count.entry(s.plan.as_deref()).or_default();
        if *n < cap || exempt(s) {
            *n += 1;
            first.push(s);
        } else {
            waiting.push(s);
        }
    }
    first.extend(waiting);
    first
}

/// The `n` best-predicted candidates, at most `quota` from each of the `groups` groups, best
/// first: `(prediction, group, candidate)` in, `(prediction, candidate)` out.
fn best_per_group<T>(mut scored: Vec<(f64, usize, T)>, groups: usize, quota: usize, n: usize) -> Vec<(f64, T)> {
    scored.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap_or(std::cmp::Ordering::Equal));
    let mut taken = vec![0usize; groups];
    let mut chosen = Vec::new();
    for (p, group, c) in scored {
        if taken[group] < quota && chosen.len() < n {
            taken[group] += 1;
            chosen.push((p, c));
        }
    }
    chosen
}

/// An operator drawn with the probabilities of the design space's mutation mix.
fn draw_op(mix: &crate::mjcf::space::MutationMix, rng: &mut ChaCha8Rng) -> Op {
    let ops = [
        (Op::AddNode, mix.add_node),
        (Op::AddGraph, mix.add_graph),
        (Op::DelGraph, mix.del_graph),
        (Op::PertGraph, mix.pert_graph),
    ];
    let total: f64 = ops.iter().map(|(_, w)| w.max(0.0)).sum();
    let mut x = rng.random::<f64>() * total;
    for (op, w) in ops {
        x -= w.max(0.0);
        if x < 0.0 {
            return op;
        }
    }
    Op::PertGraph
}

/// Runs the jobs whose folders do not already hold their result (a generation interrupted while
/// its jobs ran, then resumed: what finished is kept, the rest runs once more); results in the
/// order of `jobs`.
pub(super) fn run_unfinished(
    exec: &dyn Executor,
    jobs: &[Job],
    done: &(dyn Fn(&JobResult) + Sync),
    status: &(dyn Fn(&str) + Sync),
) -> Result<Vec<JobResult>, EvolveError> {
    let kept: Vec<Option<JobResult>> = jobs.iter().map(Job::finished).collect();
    kept.iter().flatten().for_each(done);
    let todo: Vec<Job> = jobs.iter().zip(&kept).filter(|(_, k)| k.is_none()).map(|(j, _)| j.clone()).collect();
    let mut ran = exec.run(&todo, done, status)?.into_iter();
    kept.into_iter().zip(jobs).map(|(k, j)| k.or_else(|| ran.next()).ok_or_else(|| lost_job(&j.id))).collect()
}

/// Runs a generation's jobs along the shared policy's chains, in waves of one job per chain: job
/// i is in chain i mod `chains` and starts from the policy of the last valid species before it
/// in its chain (the first from the generation's start). Results in the order of `jobs`.
fn run_chains(
    exec: &dyn Executor,
    jobs: &mut [Job],
    chains: usize,
    on: &(dyn Fn(Event) + Sync),
) -> Result<Vec<JobResult>, EvolveError> {
    let mut last: Vec<Option<PathBuf>> = jobs.iter().take(chains).map(|j| j.init_policy.clone()).collect();
    let mut results = Vec::with_capacity(jobs.len());
    for wave in jobs.chunks_mut(chains) {
        for (job, start) in wave.iter_mut().zip(&last) {
            job.init_policy = start.clone();
        }
        let done = run_unfinished(exec, wave, &|r| on(Event::SpeciesDone(r)), &|s| on(Event::Queue(s)))?;
        for ((job, r), start) in wave.iter().zip(&done).zip(last.iter_mut()) {
            if r.fitness.is_finite() && r.invalid.is_none() {
                *start = Some(job.dir.clone());
            }
        }
        results.extend(done);
    }
    Ok(results)
}

/// The species that end each chain: the last valid one of chain c (species c, c + C, ...).
fn chain_ends(species: &[SpeciesRecord], chains: usize) -> Vec<&SpeciesRecord> {
    (0..chains)
        .filter_map(|c| species.iter().skip(c).step_by(chains).rfind(|s| s.fitness.is_some() && s.invalid.is_none()))
        .collect()
}

/// The policy every chain of a generation started from, when they all started from one.
fn chains_start(jobs: &[Job], chains: usize) -> Option<PathBuf> {
    let first = jobs.first()?.init_policy.clone()?;
    jobs.iter().take(chains).all(|j| j.init_policy.as_ref() == Some(&first)).then_some(first)
}

/// Joins the chain ends of a generation whose species are in `gen_dir` into `gen_dir/shared`
/// (with `base`, the chains' common start, as its start plus their changes; else their average),
/// when more than one chain has a valid end. Written beside and renamed into place whole.
fn merge_chains(
    species: &[SpeciesRecord],
    chains: usize,
    gen_dir: &std::path::Path,
    base: Option<&std::path::Path>,
) -> Result<(), EvolveError> {
    let ends = chain_ends(species, chains);
    if ends.len() < 2 {
        return Ok(());
    }
    let dirs: Vec<PathBuf> = ends.iter().map(|s| gen_dir.join(&s.id)).collect();
    let out = gen_dir.join(SHARED_DIR);
    let name = gen_dir.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let tmp = gen_dir.with_file_name(format!(".{name}-{SHARED_DIR}.tmp"));
    let _ = std::fs::remove_dir_all(&tmp);
    crate::policy::checkpoint::merge(&dirs, base, &tmp)?;
    let _ = std::fs::remove_dir_all(&out);
    std::fs::rename(&tmp, &out).map_err(|e| file_error(&out, e))
}

/// The policy the next generation starts from when the species share one: the end of each
/// chain (its last valid species), or, with several, their join in `shared/` of the generation's
/// folder (written when the generation ran; a generation of a run from before that is averaged
/// now); `None` (fresh policies) when no species was valid.
fn shared_start(
    species: &[SpeciesRecord],
    chains: usize,
    gen_dir: &std::path::Path,
) -> Result<Option<PolicyRef>, EvolveError> {
    match chain_ends(species, chains).as_slice() {
        [] => Ok(None),
        [one] => Ok(Some(PolicyRef { owner: one.id.clone(), dir: gen_dir.join(&one.id) })),
        _ => {
            let out = gen_dir.join(SHARED_DIR);
            if !out.is_dir() {
                // A run killed meanwhile leaves the complete generation as it was.
                merge_chains(species, chains, gen_dir, None)?;
            }
            Ok(Some(PolicyRef { owner: SHARED_DIR.into(), dir: out }))
        }
    }
}

/// The folder, in a generation's, of the average of its chains' policies (`--shared-chains`).
pub const SHARED_DIR: &str = "shared";

/// Removes species folders of an interrupted generation that the population does not have.
fn remove_strangers(tmp: &std::path::Path, pop: &[Species]) {
    let Ok(rd) = std::fs::read_dir(tmp) else { return };
    for e in rd.flatten().filter(|e| e.path().is_dir()) {
        if !pop.iter().any(|m| *m.id == *e.file_name().to_string_lossy()) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// The body plan of a robot (`BodyGraph::plan`).
fn body_plan(doc: &Document) -> Result<String, EvolveError> {
    let doc = doc.flattened();
    let view = View::new(&doc)?;
    Ok(BodyGraph::build(&doc, &view)?.plan())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(id: &str, born: usize, fitness: f64) -> SpeciesRecord {
        SpeciesRecord {
            id: id.into(),
            parent: None,
            mutation: Lineage::Random,
            born,
            grown: None,
            generation: 5,
            fitness: Some(fitness),
            train_return: None,
            invalid: None,
            predicted: None,
            policy_from: None,
            steps: 0,
            secs: 0.0,
            plan: None,
        }
    }

    fn rules(keep: usize, protect: Protection, niche_cap: usize) -> Rules {
        Rules { keep, protect, niche_cap, selection: Selection::Fitness }
    }

    fn ids(kept: &[&SpeciesRecord]) -> Vec<String> {
        kept.iter().map(|s| s.id.clone()).collect()
    }

    #[test]
    fn each_group_gives_its_best_candidate_when_the_mix_is_kept() {
        // Group 0 holds the three best predictions; group 1 only worse ones.
        let scored = vec![(9.0, 0, "a"), (8.0, 0, "b"), (7.0, 0, "c"), (3.0, 1, "d"), (5.0, 1, "e")];
        let names = |v: Vec<(f64, &'static str)>| v.into_iter().map(|(_, c)| c).collect::<Vec<_>>();
        assert_eq!(names(best_per_group(scored.clone(), 2, 1, 2)), ["a", "e"]);
        // Free to choose, the surrogate takes group 0's two best.
        let one_group = scored.into_iter().map(|(p, _, c)| (p, 0, c)).collect();
        assert_eq!(names(best_per_group(one_group, 1, 2, 2)), ["a", "b"]);
    }

    #[test]
    fn operators_are_drawn_with_the_mixes_probabilities() {
        let mix = crate::mjcf::space::MutationMix::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 20_000;
        let draws: Vec<Op> = (0..n).map(|_| draw_op(&mix, &mut rng)).collect();
        let share = |op: Op| draws.iter().filter(|&&d| d == op).count() as f64 / n as f64;
        for (op, p) in [
            (Op::AddNode, mix.add_node),
            (Op::AddGraph, mix.add_graph),
            (Op::DelGraph, mix.del_graph),
            (Op::PertGraph, mix.pert_graph),
        ] {
            assert!((share(op) - p).abs() < 0.015, "{op:?}: {} against {p}", share(op));
        }
    }

    #[test]
    fn newborns_survive_their_protection_and_compete_after_it() {
        let gen5 = [record("old1", 0, 9.0), record("old2", 1, 8.0), record("old3", 2, 7.0), record("new", 5, 1.0)];
        // Without protection the weakest goes, whatever its age.
        let none = Protection::default();
        let one = Protection { all: 1, growth: 0, start: false };
        assert_eq!(ids(&survivors(&gen5, 5, rules(3, none, 0))), ["old1", "old2", "old3"]);
        // Born this generation and protected for one: the weakest old species goes instead.
        assert_eq!(ids(&survivors(&gen5, 5, rules(3, one, 0))), ["old1", "old2", "new"]);
        // A generation later, one generation of protection is over.
        assert_eq!(ids(&survivors(&gen5, 6, rules(3, one, 0))), ["old1", "old2", "old3"]);
        // More newborns than places: the best of them.
        let young = [record("a", 5, 1.0), record("b", 5, 3.0), record("c", 5, 2.0), record("o", 0, 9.0)];
        assert_eq!(ids(&survivors(&young, 5, rules(2, one, 0))), ["b", "c"]);
    }

    #[test]
    fn grown_children_are_spared_longer_than_perturbed_ones() {
        let mutated = |id: &str, born: usize, fitness: f64, op: Op| SpeciesRecord {
            mutation: Lineage::Mutated { op, target: "torso".into(), mirrored: false },
            ..record(id, born, fitness)
        };
        let species = [
            record("old1", 0, 9.0),
            record("old2", 1, 8.0),
            mutated("pert", 5, 2.0, Op::PertGraph),
            mutated("grown", 4, 1.0, Op::AddNode),
            mutated("copied", 4, 1.5, Op::AddGraph),
        ];
        let p = Protection { all: 1, growth: 3, start: false };
        // Two generations after their birth both growth children are still spared; the perturbed
        // child, one generation after its birth, is not.
        assert_eq!(ids(&survivors(&species, 6, rules(4, p, 0))), ["old1", "old2", "copied", "grown"]);
        // Without growth protection they go first.
        assert_eq!(
            ids(&survivors(&species, 6, rules(3, Protection { all: 1, growth: 0, start: false }, 0))),
            ["old1", "old2", "pert"]
        );
        // Three generations after their birth the protection is over.
        assert_eq!(ids(&survivors(&species, 7, rules(3, p, 0))), ["old1", "old2", "pert"]);
    }

    #[test]
    fn a_body_plan_keeps_at_most_its_cap_of_places_while_other_plans_wait() {
        // A species' plan is its id's letter.
        let planned = |s: SpeciesRecord| SpeciesRecord { plan: Some(s.id[..1].to_string()), ..s };
        let species = [
            record("a1", 0, 9.0),
            record("a2", 0, 8.0),
            record("a3", 0, 7.0),
            record("b1", 0, 3.0),
            record("c1", 5, 2.0),
            record("b2", 0, 1.0),
        ]
        .map(planned);
        let none = Protection::default();
        // Without a cap plan a takes three of four places.
        assert_eq!(ids(&survivors(&species, 5, rules(4, none, 0))), ["a1", "a2", "a3", "b1"]);
        assert_eq!(ids(&survivors(&species, 5, rules(4, none, 2))), ["a1", "a2", "b1", "c1"]);
        assert_eq!(ids(&survivors(&species, 5, rules(3, none, 1))), ["a1", "b1", "c1"]);
        // Places no other plan fills go back to the best of those that waited.
        assert_eq!(ids(&survivors(&species, 5, rules(5, none, 1))), ["a1", "a2", "a3", "b1", "c1"]);
        // A protected newborn keeps its place and counts towards its plan's cap.
        let newborn =
            [record("a1", 0, 9.0), record("a2", 5, 1.0), record("a3", 0, 7.0), record("b1", 0, 3.0)].map(planned);
        let protected = Protection { all: 1, ..none };
        assert_eq!(ids(&survivors(&newborn, 5, rules(3, protected, 2))), ["a1", "b1", "a2"]);
    }

    #[test]
    fn a_kept_start_survives_every_generation_however_it_scores() {
        let start = SpeciesRecord { mutation: Lineage::Start, ..record("start", 0, -5.0) };
        let species = [record("a", 3, 9.0), record("b", 4, 8.0), start];
        let keep = Protection { start: true, ..Protection::default() };
        assert_eq!(ids(&survivors(&species, 40, rules(2, keep, 0))), ["a", "start"]);
        // Without keep_start the user's robot competes like any other.
        assert_eq!(ids(&survivors(&species, 40, rules(2, Protection::default(), 0))), ["a", "b"]);
        // Kept even when more protected newborns than places score above it.
        let young = [record("n1", 40, 9.0), record("n2", 40, 8.0), species[2].clone()];
        let both = Protection { all: 1, ..keep };
        assert_eq!(ids(&survivors(&young, 40, rules(2, both, 0))), ["n1", "start"]);
        // An invalid start (no fitness) is not kept.
        let invalid = SpeciesRecord { fitness: None, ..species[2].clone() };
        assert_eq!(ids(&survivors(&[species[0].clone(), invalid], 40, rules(1, keep, 0))), ["a"]);
    }

    #[test]
    fn age_fitness_keeps_a_young_body_plan_that_only_older_plans_beat() {
        let aged = |id: &str, born: usize, grown: usize, fitness: f64| SpeciesRecord {
            grown: Some(grown),
            ..record(id, born, fitness)
        };
        // Three old stiff plans, a knee plan born at generation 4 and a newer, weaker one.
        let species = [
            aged("old1", 0, 0, 9.0),
            aged("old2", 1, 0, 8.0),
            aged("old3", 2, 0, 7.0),
            aged("knee", 4, 4, 5.0),
            aged("weak", 5, 5, 1.0),
            // A perturbed child of the knee: a young body, but its plan is as old as the knee's.
            aged("knee-pert", 5, 4, 4.0),
        ];
        let by_age = Rules { selection: Selection::AgeFitness, ..rules(3, Protection::default(), 0) };
        // By fitness the young plans go; by age and fitness each front's best stays: old1 (the
        // fittest), the knee (no younger plan beats it) and weak (the youngest).
        assert_eq!(ids(&survivors(&species, 5, rules(3, Protection::default(), 0))), ["old1", "old2", "old3"]);
        assert_eq!(ids(&survivors(&species, 5, by_age)), ["old1", "knee", "weak"]);
        // With one more place the second front's best: old2 (beaten only by old1) ahead of the
        // knee's perturbed child (beaten by the knee, as old and fitter).
        let four = Rules { keep: 4, ..by_age };
        assert_eq!(ids(&survivors(&species, 5, four)), ["old1", "old2", "knee", "weak"]);
        // Protection still goes first.
        let protected = Rules { protect: Protection { all: 1, growth: 0, start: false }, ..by_age };
        assert_eq!(ids(&survivors(&species, 5, protected)), ["old1", "knee-pert", "weak"]);
    }
}
