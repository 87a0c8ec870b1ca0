//! `nge evolve` (grow creatures from random graphs of a template) and `nge finetune` (start the
//! population from the user's robot), both resumable, with a progress display per generation.

use super::train::PpoArgs;
use crate::evolve::{
    ChainMerge, Event, Evolution, Executor, GenerationRecord, KeepPolicies, LocalExecutor, Method, Pruning, RunConfig,
    RunDir, Selection,
};
use crate::mjcf::{BodyGraph, DesignSpace, Document, View};
use crate::policy::train::PpoConfig;
use crate::sim::TaskConfig;
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use std::path::PathBuf;
use std::sync::Mutex;

/// Starting points for every setting a search has; a flag still overrides each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// The settings that measured best on this machine (docs/BENCHMARKS.md): the graph
    /// hypernetwork, 16 species of 4 environments, 250-step episodes, one PPO update of 2000
    /// steps (minibatch 512, 4 epochs) per species and generation, nge's species sharing one
    /// policy along 2 chains, half the budget kept for training the best design at the end, and
    /// fine-tuning in a template's or an inferred space with Pert-Graph's σ 0.05 (half theirs).
    Fast,
    /// The reference implementation's: NerveNet++, 64 species of 8 environments, 1000-step
    /// episodes, 16000 steps per species and generation in updates of 2000 (minibatch 64, 10
    /// epochs), no final training.
    Reference,
}

/// The values a preset gives.
struct PresetValues {
    population: usize,
    envs: usize,
    episode_steps: usize,
    steps_per_generation: Option<usize>,
    ppo: PpoConfig,
    net: Option<crate::policy::net::NetKind>,
    final_fraction: f64,
    final_candidates: usize,
    fitness_episodes: usize,
    shared_chains: usize,
    /// Pert-Graph's σ of a fine-tuning in a template's or an inferred space, unless the space
    /// names its own `finetune_pert_sigma` (`None`: the space's `pert_sigma`).
    finetune_pert_sigma: Option<f64>,
}

impl Preset {
    fn values(self) -> PresetValues {
        match self {
            Preset::Fast => PresetValues {
                population: 16,
                envs: 4,
                episode_steps: 250,
                steps_per_generation: Some(2000),
                ppo: PpoConfig { minibatch: 512, epochs: 4, ..PpoConfig::default() },
                net: None,
                final_fraction: 0.5,
                final_candidates: 1,
                fitness_episodes: 0,
                shared_chains: 2,
                finetune_pert_sigma: Some(0.05),
            },
            Preset::Reference => PresetValues {
                population: 64,
                envs: 8,
                episode_steps: 1000,
                steps_per_generation: None,
                ppo: PpoConfig::default(),
                net: Some(crate::policy::net::NetKind::Nervenet),
                final_fraction: 0.0,
                final_candidates: 1,
                fitness_episodes: 0,
                shared_chains: 0,
                finetune_pert_sigma: None,
            },
        }
    }
}

/// Settings shared by `evolve` and `finetune`.
#[derive(Debug, Args)]
pub struct SearchArgs {
    /// Where the other settings start from: fast (what measured best here) or reference (the
    /// reference implementation's). Each flag below overrides its part.
    #[arg(long, value_enum, default_value_t = Preset::Fast)]
    pub preset: Preset,
    /// The graph network of nge / ess-bodyshare: hyper, transformer or nervenet [default: the
    /// preset's].
    #[arg(long, value_enum)]
    pub net: Option<crate::policy::net::NetKind>,
    /// Direction of progress (default: y for fish, x otherwise).
    #[arg(long, value_enum)]
    pub axis: Option<crate::sim::Axis>,
    /// Episodes of the deterministic evaluation (mean action, fixed seeds) of each generation's
    /// best species; 0 turns it off. The final design's evaluation runs at least 8.
    #[arg(long, default_value_t = 2)]
    pub eval_episodes: usize,
    /// Score every species by its trained policy's mean action on this many episodes (one seed
    /// per generation, the same for all species), counted in the budget, instead of the mean
    /// return of its last training episodes (0, the paper's amortized fitness; it rates the
    /// sampled policy before its update, so a newborn body that walks as well as its parent with
    /// the mean action scores below it while it explores). Measured at 5M steps, 1 did not beat
    /// 0 (docs/RESULTS.md) [default: 0].
    #[arg(long)]
    pub fitness_episodes: Option<usize>,
    /// The method: nge, or a baseline of the paper (rgs, ess-sims, ess-sims-af, ess-gm-uc,
    /// ess-bodyshare).
    #[arg(long, value_enum, default_value_t = Method::Nge)]
    pub method: Method,
    /// How children are pruned: gm-uc, greedy or none [default: gm-uc for nge and ess-gm-uc, else
    /// none].
    #[arg(long, value_enum)]
    pub pruning: Option<Pruning>,
    /// Species per generation (N) [default: the preset's, 16 / 64].
    #[arg(long)]
    pub population: Option<usize>,
    /// Fraction of the population removed each generation.
    #[arg(long, default_value_t = 0.3)]
    pub eliminate: f64,
    /// Generations a newborn species cannot be eliminated after its first evaluation, so that a
    /// grown body can adapt its inherited policy before it competes with its parent (0: none).
    #[arg(long, default_value_t = 0)]
    pub protect: usize,
    /// Generations a child that grew (Add-Node or Add-Graph) cannot be eliminated, when longer
    /// than --protect: a grown body loses most of its parent's return at birth and needs time to
    /// re-learn its gait before it competes (0: only --protect).
    #[arg(long, default_value_t = 0)]
    pub protect_growth: usize,
    /// At most this many survivors per body plan (the tree of bodies and joints, sizes aside),
    /// while species of other plans wait: several plans stay alive and learn instead of the plan
    /// that leads early taking every place; places no other plan fills go back to the best (0:
    /// no cap, the default; a cap of 4 at 5M steps is measured in docs/RESULTS.md).
    #[arg(long, default_value_t = 0)]
    pub niche_cap: usize,
    /// How the survivors that are not protected are chosen: fitness (the paper's rule) or
    /// age-fitness (Pareto fronts of fitness and growth age, then fitness: a species goes only
    /// when a species whose lineage grew as recently or later is fitter, so a new limb competes
    /// with bodies that grew when it did while it learns; Add-Node and Add-Graph reset the age,
    /// Pert-Graph and Del-Graph children keep their parent's). Measured at 5M steps on the
    /// walker it kept knees alive but its designs were level with fitness's (865 ± 107 against
    /// 846 ± 71, docs/RESULTS.md)
    #[arg(long, value_enum, default_value_t = Selection::Fitness)]
    pub selection: Selection,
    /// Share one policy among all species, passed along C chains: each species trains it on its
    /// own body in turn, and with C > 1 each generation starts from the chains' average, so
    /// designs are compared under a controller trained on the whole search's steps instead of
    /// their lineage's 1/N (0: each lineage its own policy, the paper's sharing). One chain runs
    /// one species at a time; C chains run C at once, but averaging them each generation costs
    /// the policy learning (16 copies of our walker: 1064 after 5M steps with 2 chains, 1768
    /// with 1), though not, measured, the searches' designs (walker from scratch 944 / 524 with
    /// 1 against 1023 / 1194 with 2; fine-tuned 962 / 1324 against 1348 / 1347;
    /// docs/RESULTS.md) [default: the preset's for nge, 2 / 0, one for `finetune
    /// --keep-topology`, and one per species with --executor slurm or ray, whose jobs then run
    /// at once; 0 for the baselines].
    #[arg(long)]
    pub shared_chains: Option<usize>,
    /// How C > 1 chains join each generation: mean (their average, so C chains of k updates
    /// move the policy about k updates) or sum (the generation's start plus every chain's change
    /// from it: about C·k updates, what one chain would have moved). 16 copies of our walker
    /// after 5M steps with 2 chains: 1064 with mean, 1317 with sum (one chain: 1768); from
    /// scratch the sum's designs were no better (5M: walker 771 against 846, cheetah 1643
    /// against 1622; fish at 2M 10.3 against 14.7; docs/RESULTS.md).
    #[arg(long, value_enum, default_value_t = ChainMerge::Mean)]
    pub chain_merge: ChainMerge,
    /// Let the surrogate choose the children among all candidates whatever their operator (the
    /// paper's GM-UC). By default each child's operator is drawn from the design space's mutation
    /// mix and the surrogate picks the best of that operator's candidates, so growing and
    /// shrinking stay in the mix.
    #[arg(long)]
    pub free_mix: bool,
    /// Children proposed before pruning [default: 5 × K].
    #[arg(long)]
    pub candidates: Option<usize>,
    /// Stop after this many generations.
    #[arg(long)]
    pub generations: Option<usize>,
    /// Stop once this many environment steps are used (every species, every generation, and the
    /// final training).
    #[arg(long)]
    pub budget_steps: Option<u64>,
    /// Fraction of the budget kept for training the search's best design at the end, from its own
    /// policy, in final/ (0: none) [default: the preset's, 0.5 / 0]. Without --budget-steps, the
    /// final training gets fraction / (1 − fraction) of the steps the search used.
    #[arg(long)]
    pub final_fraction: Option<f64>,
    /// Screen this many of the last generation's best designs before the final training: each
    /// trains on from its own policy with an equal share of --final-screen of the final
    /// training's steps, and the one whose mean action is then best gets the rest; a fine-tuning
    /// that keeps your robot (--keep-start) screens it as one of them, whatever its fitness
    /// [default: the preset's, 1: no screening].
    #[arg(long)]
    pub final_candidates: Option<usize>,
    /// Fraction of the final training's steps the screening shares out among the candidates.
    #[arg(long, default_value_t = 0.2)]
    pub final_screen: f64,
    /// Which species' policies stay on disk once a later generation is complete: best (each
    /// generation's best and the whole last generation: what export, the replays, resuming and
    /// the final training read; a 5M-step walker search then writes about 0.2 GB instead of 1.6)
    /// or all (every species of every generation, for `nge export --species` of any species
    /// with its policy).
    #[arg(long, value_enum, default_value_t = KeepPolicies::Best)]
    pub keep_policies: KeepPolicies,
    /// PPO environment steps per species per generation [default: the preset's, 2000 / 2 × envs
    /// × episode steps].
    #[arg(long)]
    pub steps_per_generation: Option<usize>,
    /// Reset every controller every F generations (the paper's appendix D).
    #[arg(long)]
    pub reset_every: Option<usize>,
    /// Species trained at once [default: the cores].
    #[arg(long)]
    pub workers: Option<usize>,
    /// Environments per species, stepped in lockstep [default: the preset's, 4 / 8].
    #[arg(long)]
    pub envs: Option<usize>,
    /// Seed of everything.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A TOML file overriding the task's settings (episode_steps, frame_skip, fall_fraction,
    /// max_tilt_deg, ...). The preset sets episode_steps (250 / 1000) unless the file does.
    #[arg(long)]
    pub task_config: Option<PathBuf>,
    /// The run directory [default: runs/<task>-<method>-s<seed>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in --out from its last complete generation (its run.toml rules;
    /// --generations, --budget-steps and --workers may extend or change it).
    #[arg(long)]
    pub resume: bool,
    /// Print a JSON summary at the end.
    #[arg(long)]
    pub json: bool,
    /// Stream the recording to a new Rerun viewer instead of writing run.rrd.
    #[arg(long)]
    pub rerun_spawn: bool,
    /// Stream the recording to a running viewer (`rerun+http://HOST:PORT/proxy`).
    #[arg(long)]
    pub rerun_connect: Option<String>,
    /// PPO settings.
    #[command(flatten)]
    pub ppo: PpoArgs,
    /// Where species are trained.
    #[command(flatten)]
    pub cluster: ClusterArgs,
}

/// Where the species' jobs run: this machine, a Slurm cluster or a Ray cluster.
#[derive(Debug, Clone, Args)]
pub struct ClusterArgs {
    /// local: threads on this machine (--workers); slurm: one `sbatch --array` per generation
    /// (the run folder must be on a file system the nodes share); ray: Ray tasks (no shared file
    /// system needed).
    #[arg(long, value_enum, default_value_t = ExecutorKind::Local)]
    pub executor: ExecutorKind,
    /// Slurm: the partition to submit to.
    #[arg(long)]
    pub partition: Option<String>,
    /// Slurm: more sbatch arguments, e.g. "--time=02:00:00 --mem=2G".
    #[arg(long, allow_hyphen_values = true)]
    pub slurm_args: Option<String>,
    /// Slurm: most array tasks running at once.
    #[arg(long)]
    pub max_jobs: Option<usize>,
    /// Ray: the cluster's address (default: a local Ray started for the run).
    #[arg(long)]
    pub ray_address: Option<String>,
    /// The nge binary the nodes run (default: this one; give a path on the shared file system).
    #[arg(long)]
    pub nge_binary: Option<PathBuf>,
    /// Submissions of a failed job after the first (Slurm), retries of a lost task (Ray).
    #[arg(long, default_value_t = 2)]
    pub retries: usize,
}

/// The executors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExecutorKind {
    /// Threads on this machine.
    Local,
    /// A Slurm cluster (sbatch, squeue, scancel on PATH).
    Slurm,
    /// A Ray cluster (through python/nge_ray.py and the set-up's venv).
    Ray,
}

impl ClusterArgs {
    /// The executor these flags ask for; `workers` sizes the local one.
    pub fn executor(&self, workers: usize) -> Result<Box<dyn Executor>> {
        let nge = match &self.nge_binary {
            Some(p) => std::path::absolute(p)?,
            None => std::env::current_exe().context("cannot find this nge binary")?,
        };
        Ok(match self.executor {
            ExecutorKind::Local => Box::new(LocalExecutor::new(workers)?),
            ExecutorKind::Slurm => {
                let extra = self.slurm_args.as_deref().unwrap_or("").split_whitespace().map(str::to_string).collect();
                let cfg = crate::evolve::slurm::SlurmConfig {
                    partition: self.partition.clone(),
                    extra,
                    max_jobs: self.max_jobs,
                    nge,
                    retries: self.retries,
                    poll: std::time::Duration::from_secs(2),
                };
                Box::new(crate::evolve::slurm::SlurmExecutor::new(cfg)?)
            }
            ExecutorKind::Ray => {
                let cfg =
                    crate::evolve::ray::RayConfig { address: self.ray_address.clone(), nge, retries: self.retries };
                Box::new(crate::evolve::ray::RayExecutor::new(cfg)?)
            }
        })
    }
}

/// `nge job ...`.
#[derive(Debug, clap::Subcommand)]
pub enum JobCommand {
    /// Trains one species as its job file says and writes result.json beside it (exit 0 also
    /// for an invalid species: the reason is in the result; non-zero when the job cannot run).
    #[command(after_help = "Example:\n  nge job run runs/fish/generations/.3.tmp/s00042/job.json")]
    Run(JobRunArgs),
}

/// `nge job run JOB.json`.
#[derive(Debug, Args)]
pub struct JobRunArgs {
    /// The job file (written by the executor into the species' folder).
    pub job: PathBuf,
}

/// `nge job run JOB.json`.
pub fn run_job_file(a: JobRunArgs) -> Result<i32> {
    tch::set_num_threads(1);
    let job = crate::evolve::job::read_job(&a.job)?;
    let r = crate::evolve::job::run_and_record(&job)?;
    let what = r.invalid.as_deref().map_or(format!("fitness {:.3}", r.fitness), |w| format!("invalid: {w}"));
    println!("{}: {} steps, {what}", job.id, r.steps);
    Ok(0)
}

/// `nge evolve`.
#[derive(Debug, Args)]
pub struct EvolveArgs {
    /// The task (a bundled template): fish, walker or cheetah.
    #[arg(long)]
    pub task: String,
    /// Most mutations applied to the template's root to make an initial random graph.
    #[arg(long, default_value_t = 3)]
    pub initial_mutations: usize,
    /// Most limbs grown on the template's root for an initial random graph, before its random
    /// mutations: each graph draws 1 to N growths (add-node or add-graph), so the first
    /// population spans sizes instead of being mostly a root with one limb.
    #[arg(long, default_value_t = 1)]
    pub initial_limbs: usize,
    /// Design space TOML (bounds, mutation mix, σ; the format of mjcf_templates/*/design.toml)
    /// [default: the task's template's].
    #[arg(long)]
    pub space: Option<PathBuf>,
    /// Pert-Graph's relative σ, replacing the design space's `pert_sigma` (0.1 in the templates).
    /// From scratch at 5M steps, 3 seeds, 0.05 gave the walker 982 ± 124 against 846 ± 71 and the
    /// cheetah 1318 ± 474 against 1622 ± 223, so the search keeps the space's (docs/RESULTS.md)
    /// [default: the space's].
    #[arg(long)]
    pub pert_sigma: Option<f64>,
    /// Search settings.
    #[command(flatten)]
    pub search: SearchArgs,
}

/// `nge finetune`.
#[derive(Debug, Args)]
pub struct FinetuneArgs {
    /// The robot to start from (MJCF).
    pub file: PathBuf,
    /// The task: fish, walker, cheetah or forward.
    #[arg(long)]
    pub task: String,
    /// Only perturb attributes (Pert-Graph): the topology stays the user's, and the species,
    /// bodies alike, share one chain (see --shared-chains). `--keep-topology false` lets the
    /// search add and remove limbs too (the paper's unconstrained fine-tuning). Measured at 5M
    /// steps, 3 seeds, against the hand design trained alone: docs/RESULTS.md, "Fine-tuning that
    /// keeps the topology".
    #[arg(long, default_value_t = true, num_args = 0..=1, default_missing_value = "true", action = clap::ArgAction::Set)]
    pub keep_topology: bool,
    /// Keep the robot itself (unmutated) in every generation, whatever its fitness, as a parent
    /// and a candidate for the final training; `--keep-start false` lets it compete like any
    /// species (the paper's rule: our walker was then eliminated at generation 1 or 2, judged
    /// before any policy walked). Measured on the walker at 5M, 3 seeds, topology free: 1279 ±
    /// 118 with it against 1209 ± 62 without, ahead on 2 seeds, level on 1 (docs/RESULTS.md).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub keep_start: bool,
    /// Design space TOML [default: the task's template's, widened where the robot lies outside it
    /// (a stronger motor, a wider hinge: said on stderr), else inferred from the robot].
    #[arg(long)]
    pub space: Option<PathBuf>,
    /// Pert-Graph's relative σ, replacing the design space's `pert_sigma` (0.1 in the templates
    /// and in an inferred space). Measured at 5M steps, 3 seeds, against the hand design trained
    /// alone: the walker 1657 ± 188 with 0.05 against 1427 ± 158 with 0.1 (alone 1510 ± 125), the
    /// fish 11.78 ± 0.87 with 0.05 against 14.82 ± 2.52 with 0.1 (alone 7.37), docs/RESULTS.md
    /// [default: the space's `finetune_pert_sigma` (the fish template's: 0.1); else, with
    /// --space, the space's `pert_sigma`; else the preset's (fast 0.05, reference the space's)]
    #[arg(long)]
    pub pert_sigma: Option<f64>,
    /// Search settings.
    #[command(flatten)]
    pub search: SearchArgs,
}

impl SearchArgs {
    /// The task with the preset's episode length, then the --task-config file's keys.
    fn task_config(&self, name: &str) -> Result<TaskConfig> {
        let named = super::named_task(name, self.axis)?;
        let mut task = TaskConfig { episode_steps: self.preset.values().episode_steps, ..named };
        if let Some(p) = &self.task_config {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            task = task.with_overrides(&text, &p.display().to_string())?;
        }
        Ok(task)
    }

    /// The run's settings; `initial_mutations` and `initial_limbs` make evolve's random graphs.
    fn config(
        &self,
        task: TaskConfig,
        initial_mutations: usize,
        initial_limbs: usize,
        keep_topology: bool,
    ) -> Result<RunConfig> {
        let preset = self.preset.values();
        let envs = self.envs.unwrap_or(preset.envs);
        super::ensure_usage((1..=4096).contains(&envs), "--envs must be in 1..=4096")?;
        let ppo = self.ppo.apply(PpoConfig { envs, ..preset.ppo })?;
        let (generations, budget_steps) = match (self.generations, self.budget_steps) {
            (None, None) => (Some(10), None),
            other => other,
        };
        // The preset's steps per generation grow to a whole round of episodes when episodes are
        // longer than the preset's; a value given on the command line is checked, not changed.
        let round = envs * task.episode_steps;
        let steps_per_generation =
            self.steps_per_generation.unwrap_or_else(|| preset.steps_per_generation.unwrap_or(2 * round).max(round));
        let graph_method = self.method.children_inherit();
        let mut cfg = RunConfig {
            nge_version: env!("CARGO_PKG_VERSION").into(),
            method: self.method,
            pruning: self.pruning.unwrap_or(self.method.default_pruning()),
            population: self.population.unwrap_or(preset.population),
            eliminate: self.eliminate,
            protect: self.protect,
            protect_growth: self.protect_growth,
            niche_cap: self.niche_cap,
            selection: self.selection,
            shared_chains: self.shared_chains.unwrap_or_else(|| {
                self.default_chains(preset.shared_chains, self.population.unwrap_or(preset.population), keep_topology)
            }),
            chain_merge: self.chain_merge,
            keep_mix: !self.free_mix,
            keep_start: false,
            candidates: 0,
            generations,
            budget_steps,
            steps_per_generation,
            reset_every: self.reset_every,
            initial_mutations,
            initial_limbs,
            keep_topology,
            workers: self.workers.unwrap_or_else(default_workers),
            seed: self.seed,
            eval_episodes: self.eval_episodes,
            fitness_episodes: self.fitness_episodes.unwrap_or(preset.fitness_episodes),
            net: self.net.or(preset.net.filter(|_| graph_method)),
            final_fraction: self.final_fraction.unwrap_or(preset.final_fraction),
            final_candidates: self.final_candidates.unwrap_or(preset.final_candidates),
            final_screen: self.final_screen,
            keep_policies: self.keep_policies,
            task,
            ppo,
        };
        cfg.candidates = self.candidates.unwrap_or(5 * cfg.eliminated());
        cfg.check()?;
        Ok(cfg)
    }

    /// Shared chains when not given: the preset's for nge on this machine, one when the topology
    /// is kept (bodies that differ only in their attributes: one chain learns best, measured);
    /// on a cluster one chain per species (each generation's species all start from the last
    /// one's average, and run at once); none for the baselines.
    fn default_chains(&self, preset: usize, population: usize, keep_topology: bool) -> usize {
        match (self.method, self.cluster.executor) {
            (Method::Nge, _) if preset == 0 => 0,
            (Method::Nge, ExecutorKind::Local) if keep_topology => 1,
            (Method::Nge, ExecutorKind::Local) => preset,
            (Method::Nge, _) => population,
            _ => 0,
        }
    }

    fn out(&self, task: &str) -> PathBuf {
        let method = serde_json::to_value(self.method).ok().and_then(|v| v.as_str().map(str::to_string));
        self.out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("runs/{task}-{}-s{}", method.unwrap_or_default(), self.seed)))
    }
}

fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `nge evolve --task T`.
pub fn run_evolve(a: EvolveArgs) -> Result<i32> {
    let dir = RunDir::new(&a.search.out(&a.task));
    if a.search.resume {
        return resume(dir, &a.search, &a.task);
    }
    let tpl = crate::templates::get(&a.task)
        .with_context(|| format!("unknown task '{}': evolve grows creatures of fish, walker or cheetah", a.task))?;
    let task = a.search.task_config(&a.task)?;
    let cfg = a.search.config(task, a.initial_mutations, a.initial_limbs, false)?;
    let space = match &a.space {
        Some(p) => DesignSpace::load(p)?,
        None => tpl.space()?,
    };
    let space = with_sigma(space, a.pert_sigma)?;
    let evo = Evolution::create(dir, cfg, space, tpl.document()?, false)?;
    drive(evo, &a.search)
}

/// `nge finetune FILE --task T`.
pub fn run_finetune(a: FinetuneArgs) -> Result<i32> {
    let dir = RunDir::new(&a.search.out(&format!("{}-finetune", a.task)));
    if a.search.resume {
        return resume(dir, &a.search, &a.task);
    }
    let task = a.search.task_config(&a.task)?;
    let doc = Document::load(&a.file)?;
    // The run's species name the robot's mesh and texture files by absolute path.
    let doc = doc.relocated(None);
    crate::sim::Species::new(&doc, &task).with_context(|| format!("{} cannot be simulated", a.file.display()))?;
    let space = match (&a.space, crate::templates::get(&a.task)) {
        (Some(p), _) => DesignSpace::load(p)?.for_finetuning(),
        (None, Some(t)) => super::template_space_holding(t, t.space()?.for_finetuning(), &doc, &a.file)?,
        (None, None) => {
            let view = View::new(&doc)?;
            DesignSpace::infer(&doc, &view, &BodyGraph::build(&doc, &view)?)?
        }
    };
    let preset_sigma = finetune_sigma(&space, a.search.preset, a.space.is_some());
    let space = with_sigma(space, a.pert_sigma.or(preset_sigma))?;
    let cfg = RunConfig { keep_start: a.keep_start, ..a.search.config(task, 0, 1, a.keep_topology)? };
    let evo = Evolution::create(dir, cfg, space, doc, true)?;
    drive(evo, &a.search)
}

/// Pert-Graph's σ of a fine-tuning without `--pert-sigma`: under a preset that sets one, the
/// space's `finetune_pert_sigma`, else the preset's unless the space was given (`None`: the
/// space's `pert_sigma`).
fn finetune_sigma(space: &DesignSpace, preset: Preset, given: bool) -> Option<f64> {
    let preset = preset.values().finetune_pert_sigma?;
    space.mutation.finetune_pert_sigma.or((!given).then_some(preset))
}

/// The design space with Pert-Graph's σ from `--pert-sigma`, when given, checked.
fn with_sigma(mut space: DesignSpace, sigma: Option<f64>) -> Result<DesignSpace> {
    if let Some(s) = sigma {
        space.mutation.pert_sigma = s;
        space.check().map_err(|m| super::Usage(format!("--pert-sigma {s}: {m}")))?;
    }
    Ok(space)
}

fn resume(dir: RunDir, a: &SearchArgs, task: &str) -> Result<i32> {
    let mut evo =
        Evolution::open(dir.clone()).with_context(|| format!("--resume needs a run in {}", dir.root.display()))?;
    super::ensure_usage(
        evo.cfg.task.name == task,
        format!("{} is a {} run: --resume it with --task {}", dir.root.display(), evo.cfg.task.name, evo.cfg.task.name),
    )?;
    if a.generations.is_some() || a.budget_steps.is_some() {
        evo.cfg.generations = a.generations;
        evo.cfg.budget_steps = a.budget_steps;
    }
    if let Some(w) = a.workers {
        evo.cfg.workers = w;
    }
    evo.cfg.check()?;
    evo.dir.write_config(&evo.cfg)?;
    drive(evo, a)
}

fn drive(mut evo: Evolution, a: &SearchArgs) -> Result<i32> {
    let exec = a.cluster.executor(evo.cfg.workers)?;
    let sink = super::viz::sink(&evo.dir.root.join("run.rrd"), a.rerun_spawn, &a.rerun_connect);
    let rec = crate::viz::open("nge", &sink, Some(crate::viz::run_blueprint("best")))?;
    let seen = Mutex::new(Vec::new());
    let (run_dir, task) = (evo.dir.clone(), evo.cfg.task.clone());
    let record = |r: &GenerationRecord| -> Result<()> {
        let mut h = seen.lock().unwrap_or_else(|p| p.into_inner());
        h.push(r.clone());
        crate::viz::log_generation(&rec, &h)?;
        super::viz::log_best(&rec, &run_dir, r, &task)
    };
    for r in super::viz::history(&evo.dir)? {
        record(&r)?;
    }
    let bar = Mutex::new(indicatif::ProgressBar::hidden());
    let budget = evo.cfg.budget_steps;
    let gens = evo.cfg.generations;
    let on = |e: Event| {
        let mut b = bar.lock().unwrap_or_else(|p| p.into_inner());
        match e {
            Event::GenerationStart { generation, species } => {
                *b = indicatif::ProgressBar::new(species as u64);
                let style = indicatif::ProgressStyle::with_template(
                    "gen {prefix} {bar:20} {pos}/{len} species {elapsed} {msg}",
                );
                b.set_style(style.expect("a valid template"));
                b.set_prefix(generation.to_string());
            }
            Event::SpeciesDone(r) => {
                b.inc(1);
                let f = if r.fitness.is_finite() { format!("{:.1}", r.fitness) } else { "invalid".into() };
                b.set_message(format!("last {} {f}", r.id));
            }
            Event::FinalProgress(f) => say(&b, final_line(f)),
            Event::Queue(q) => b.set_message(q.to_string()),
            Event::GenerationDone(r) => {
                b.finish_and_clear();
                say(&b, summary_line(r, budget, gens));
                if let Err(e) = record(r) {
                    say(&b, format!("warning: the recording missed generation {}: {e:#}", r.generation));
                }
            }
        }
    };
    let history = evo.run(exec.as_ref(), &on)?;
    rec.flush_blocking().map_err(|e| anyhow!("{e}"))?;
    report_run(&evo, &history, a.json)?;
    Ok(0)
}

/// The closing report of a run: its best species, the steps spent and the final design, as a line
/// or as JSON; an error when no species was valid.
fn report_run(evo: &Evolution, history: &[GenerationRecord], json: bool) -> Result<()> {
    let best = history
        .iter()
        .filter_map(|r| r.best().map(|b| (r.generation, b)))
        .max_by(|x, y| x.1.fitness.partial_cmp(&y.1.fitness).unwrap_or(std::cmp::Ordering::Equal));
    let fin = crate::evolve::finish::read_final(&evo.dir);
    let steps = history.last().map_or(0, |r| r.steps_total) + fin.as_ref().map_or(0, |f| f.used_steps() as u64);
    if json {
        let eval = history.last().and_then(|r| r.best_eval.clone());
        let v = serde_json::json!({"run": evo.dir.root, "generations": history.len(), "steps": steps,
            "best": best.map(|(g, s)| serde_json::json!({"generation": g, "id": s.id, "fitness": s.fitness})),
            "last_best_eval": eval, "final": fin});
        report(&v.to_string());
    } else {
        match best {
            Some((g, s)) => report(&format!(
                "{} generations, {steps} env steps; best: {} (generation {g}) fitness {:.2}; run in {}",
                history.len(),
                s.id,
                s.fitness.unwrap_or(f64::NAN),
                evo.dir.root.display()
            )),
            None => bail!("no valid species in {} generations", history.len()),
        }
        if let Some(f) = &fin {
            report(&format!("{}; `nge export {} -o robot.xml` takes it", final_line(f), evo.dir.root.display()));
        }
    }
    Ok(())
}

/// Prints a run's closing line on stdout; a reader that has gone (`| head`) loses it, and the
/// run, already saved, still ends well (these commands keep SIGPIPE ignored: see `cli::main`).
fn report(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout(), "{line}");
}

/// Prints a line above the progress bar, or on stderr when the bar is drawn nowhere (output is
/// not a terminal: a hidden bar prints nothing).
fn say(b: &indicatif::ProgressBar, line: String) {
    if b.is_hidden() { eprintln!("{line}") } else { b.println(line) }
}

fn final_line(f: &crate::evolve::FinalRecord) -> String {
    let ret = f.fitness.map_or("-".to_string(), |x| format!("{x:.2}"));
    let eval = f.eval.as_ref().map_or(String::new(), |e| format!(", its mean action {:.2}", e.mean_return));
    let stop = f.stopped.as_ref().map_or(String::new(), |w| format!(" (stopped: {w})"));
    let screened = match f.screened.len() {
        0 => String::new(),
        n => format!(", picked of {n} screened ({})", screen_list(&f.screened)),
    };
    format!(
        "final training of {} (generation {}): {}/{} steps, return {ret}{eval}{stop}{screened}",
        f.id, f.generation, f.steps, f.target_steps
    )
}

/// The screened candidates and their mean actions, e.g. `s00012 812.3, s00009 640.1`.
fn screen_list(c: &[crate::evolve::finish::Screened]) -> String {
    let one = |s: &crate::evolve::finish::Screened| {
        format!("{} {}", s.id, s.eval.map_or("invalid".to_string(), |e| format!("{e:.1}")))
    };
    c.iter().map(one).collect::<Vec<_>>().join(", ")
}

fn summary_line(rec: &GenerationRecord, budget: Option<u64>, gens: Option<usize>) -> String {
    let valid = rec.fitnesses().len();
    let (best, mean, _) = rec.summary().unwrap_or((f64::NAN, f64::NAN, f64::NAN));
    let of = budget.map_or(String::new(), |b| format!("/{b}"));
    let g_of = gens.map_or(String::new(), |g| format!("/{g}"));
    let eval = rec.best_eval.as_ref().map_or(String::new(), |e| format!(" (its mean action {:.2})", e.mean_return));
    let plans = rec.plans().map_or(String::new(), |p| format!(", {p} body plan{}", if p == 1 { "" } else { "s" }));
    format!(
        "gen {}{g_of}: best {best:.2}{eval} mean {mean:.2} ({} valid of {}{plans}), steps {}{of}, {:.1} s (driver {:.2} s)",
        rec.generation,
        valid,
        rec.species.len(),
        rec.steps_total,
        rec.secs,
        rec.driver_secs
    )
}
