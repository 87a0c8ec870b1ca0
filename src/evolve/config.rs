//! The settings of an evolution run (`run.toml`): method, population, selection, budget, PPO.
//! Everything needed to reproduce the run is here, with the seed and the nge version.

use super::error::EvolveError;
use crate::policy::net::NetKind;
use crate::policy::train::PpoConfig;
use crate::sim::TaskConfig;
use serde::{Deserialize, Serialize};

fn one() -> usize {
    1
}

fn eval_episodes() -> usize {
    2
}

fn final_screen() -> f64 {
    0.2
}

/// A search method: NGE or one of the paper's baselines (section 4), all in the same loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Neural Graph Evolution: shared graph policies, GM-UC pruning.
    Nge,
    /// Random graph search: fresh random graphs every generation, MLP trained from scratch.
    Rgs,
    /// Evolution with an MLP retrained from scratch for every species every generation.
    EssSims,
    /// ESS-Sims with amortized fitness: survivors keep training their own MLP.
    EssSimsAf,
    /// ESS-Sims-AF with the GM-UC surrogate pruning the children.
    EssGmUc,
    /// Evolution with the graph network without message passing, shared with children.
    EssBodyshare,
}

impl Method {
    /// The policy network this method trains.
    pub fn net(self) -> NetKind {
        match self {
            Method::Nge => NetKind::Hyper,
            Method::EssBodyshare => NetKind::Bodyshare,
            _ => NetKind::Mlp,
        }
    }

    /// Whether children start from their parent's policy (only graph networks can).
    pub fn children_inherit(self) -> bool {
        matches!(self, Method::Nge | Method::EssBodyshare)
    }

    /// Whether survivors continue training their own policy (amortized fitness).
    pub fn survivors_keep_policy(self) -> bool {
        !matches!(self, Method::EssSims | Method::Rgs)
    }

    /// Whether children are fresh random graphs instead of mutations.
    pub fn random_graphs(self) -> bool {
        self == Method::Rgs
    }

    /// The pruning this method uses unless told otherwise.
    pub fn default_pruning(self) -> Pruning {
        match self {
            Method::Nge | Method::EssGmUc => Pruning::GmUc,
            _ => Pruning::None,
        }
    }
}

/// How the K children are chosen among the C candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Pruning {
    /// GM-UC: the surrogate with one dropout mask per generation (Thompson sampling).
    GmUc,
    /// The surrogate without dropout.
    Greedy,
    /// K candidates at random (no surrogate).
    None,
}

/// Which species' policies a run keeps once a later generation no longer reads them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum KeepPolicies {
    /// Every species' policy of every generation (about 1.5 MB each with the default network:
    /// 1.6 GB for a 5M-step walker search). Runs from before this setting keep all.
    #[default]
    All,
    /// The best species' policy of every generation and every policy of the last complete one
    /// (what `nge export`, the replays, a resumed run and the final training read); the other
    /// species keep their design, statistics and training log.
    Best,
}

/// How the chains of a shared policy (`shared_chains` > 1) join into the next generation's start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ChainMerge {
    /// The chains' average: C chains of k updates each move the policy about k updates' worth.
    /// Runs from before this setting merge so.
    #[default]
    Mean,
    /// The generation's start plus the sum of every chain's change from it: about C·k updates'
    /// worth, what one chain through all the species would have moved (the average where the
    /// chains did not start from one policy, as at generation 0).
    Sum,
}

/// How the survivors of a generation are chosen among its unprotected species.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Selection {
    /// By fitness alone (the paper's rule). Runs from before this setting select so.
    #[default]
    Fitness,
    /// By Pareto fronts of fitness and growth age (generations since the species' lineage last
    /// grew, by Add-Node or Add-Graph; Pert-Graph and Del-Graph children keep their parent's),
    /// then by fitness: a species goes only when a species that grew as recently or later is
    /// fitter, so a new limb competes with bodies that grew when it did while it learns, not
    /// with bodies that have trained for many generations since their last growth.
    AgeFitness,
}

/// Every setting of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// nge version that started the run.
    pub nge_version: String,
    /// The method.
    pub method: Method,
    /// Candidate pruning.
    pub pruning: Pruning,
    /// Species per generation (N).
    pub population: usize,
    /// Fraction removed each generation (K = round(eliminate · N), at least 1).
    pub eliminate: f64,
    /// Children proposed per generation before pruning (C ≥ K).
    pub candidates: usize,
    /// Chains along which the species share one policy (0: each lineage its own, the paper's
    /// policy sharing): job i of a generation is in chain i mod C and starts from the policy the
    /// species before it in its chain trained, the first from the generation's start, and the
    /// next generation starts from the chains' average. Every design is then judged with a
    /// policy trained on the whole search's steps, not on its lineage's 1/N of them.
    #[serde(default)]
    pub shared_chains: usize,
    /// How the chains join into the next generation's start.
    #[serde(default)]
    pub chain_merge: ChainMerge,
    /// Generations a newborn species is safe from elimination after its first evaluation, so a
    /// changed body has time to adapt its inherited policy before it competes with parents that
    /// trained longer (0: none, the paper's rule).
    #[serde(default)]
    pub protect: usize,
    /// Generations a child whose mutation added bodies (Add-Node, Add-Graph) is safe from
    /// elimination, when longer than `protect`: a grown body loses most of its parent's return at
    /// birth to its new limb's physics and needs more than one generation to re-learn its gait.
    #[serde(default)]
    pub protect_growth: usize,
    /// Most species of one body plan (the tree of bodies and joints, sizes aside) that survive a
    /// generation while species of other plans are eliminated (0: no cap, the paper's rule): the
    /// population keeps several plans alive, each with time to learn, instead of the plan that
    /// leads early taking every place.
    #[serde(default)]
    pub niche_cap: usize,
    /// How the unprotected survivors are chosen.
    #[serde(default)]
    pub selection: Selection,
    /// Whether a fine-tuning keeps the user's robot (unmutated, its lineage `start`) in every
    /// generation, whatever its fitness: it is then a parent of children all along and a
    /// candidate for the final training, instead of being judged once, early, under a policy that
    /// has not learned yet.
    #[serde(default)]
    pub keep_start: bool,
    /// Whether the children keep the design space's mutation mix through pruning: each child's
    /// operator is drawn from the mix and the surrogate picks the best of that operator's
    /// candidates (false: the surrogate picks among all candidates, the paper's GM-UC).
    #[serde(default)]
    pub keep_mix: bool,
    /// Stop after this many generations.
    pub generations: Option<usize>,
    /// Stop once this many environment steps are used (all species, training and evaluation).
    pub budget_steps: Option<u64>,
    /// Environment steps of PPO per species per generation.
    pub steps_per_generation: usize,
    /// Reset every controller every this many generations (appendix D); `None`: never.
    pub reset_every: Option<usize>,
    /// Mutations applied to the template to make an initial random graph (at most).
    pub initial_mutations: usize,
    /// Most growths (add-node, add-graph) of the template for an initial random graph: each draws
    /// 1 to this many, before its random mutations.
    #[serde(default = "one")]
    pub initial_limbs: usize,
    /// Only Pert-Graph (fine-tuning with the topology kept).
    pub keep_topology: bool,
    /// Species trained at once (one libtorch thread each).
    pub workers: usize,
    /// The seed of everything.
    pub seed: u64,
    /// Episodes of the deterministic evaluation of each generation's best species (0: none).
    #[serde(default = "eval_episodes")]
    pub eval_episodes: usize,
    /// Mean-action episodes each species is scored on after its training, the fitness selection
    /// and the surrogate use (0: the mean return of its last training episodes, the paper's
    /// amortized fitness). Counted in the budget.
    #[serde(default)]
    pub fitness_episodes: usize,
    /// The network of a graph method (nge, ess-bodyshare) when not the method's own default.
    #[serde(default)]
    pub net: Option<NetKind>,
    /// Fraction of the step budget kept for training the search's best design at the end, from
    /// its own policy (0: none; the search then uses the whole budget).
    #[serde(default)]
    pub final_fraction: f64,
    /// Designs of the last generation screened for the final training (1: its best, no
    /// screening).
    #[serde(default = "one")]
    pub final_candidates: usize,
    /// Fraction of the final training's steps the screening shares out among the candidates.
    #[serde(default = "final_screen")]
    pub final_screen: f64,
    /// Which policies stay on disk once a later generation is complete.
    #[serde(default)]
    pub keep_policies: KeepPolicies,
    /// The task.
    pub task: TaskConfig,
    /// PPO settings (environments per species in `ppo.envs`).
    pub ppo: PpoConfig,
}

impl RunConfig {
    /// The network every species of the run trains.
    pub fn net(&self) -> NetKind {
        self.net.unwrap_or(self.method.net())
    }

    /// K: species removed and children added per generation.
    pub fn eliminated(&self) -> usize {
        ((self.eliminate * self.population as f64).round() as usize).clamp(1, self.population.saturating_sub(1).max(1))
    }

    /// The steps the search itself may use: the budget less the final training's share.
    pub fn search_budget(&self) -> Option<u64> {
        self.budget_steps.map(|b| ((b as f64) * (1.0 - self.final_fraction)).round().max(1.0) as u64)
    }

    /// The pruning that applies (none when the method has no surrogate... unless asked).
    pub fn uses_surrogate(&self) -> bool {
        self.pruning != Pruning::None && !self.method.random_graphs()
    }

    /// Checks ranges; the message names the offending setting.
    pub fn check(&self) -> Result<(), EvolveError> {
        let fail = |m: &str| Err(EvolveError::Config { message: m.to_string() });
        if !(2..=4096).contains(&self.population) {
            return fail("--population must be in 2..=4096");
        }
        if !(self.eliminate.is_finite() && self.eliminate > 0.0 && self.eliminate < 1.0) {
            return fail("--eliminate must be in (0, 1)");
        }
        if self.candidates < self.eliminated() || self.candidates > 100_000 {
            return fail("--candidates must be at least K = round(eliminate · population) and at most 100000");
        }
        if self.generations.is_none() && self.budget_steps.is_none() {
            return fail("give --generations or --budget-steps");
        }
        if self.generations == Some(0) || self.budget_steps == Some(0) {
            return fail("--generations and --budget-steps must be positive");
        }
        let round = self.ppo.envs * self.task.episode_steps;
        if self.steps_per_generation < round {
            return Err(EvolveError::Config {
                message: format!(
                    "--steps-per-generation must be at least envs × episode_steps = {round} so that every species \
                     finishes episodes to be scored"
                ),
            });
        }
        if !(1..=256).contains(&self.workers) {
            return fail("--workers must be in 1..=256");
        }
        if self.reset_every == Some(0) {
            return fail("--reset-every must be positive");
        }
        if self.net.is_some_and(|n| n == NetKind::Mlp || !self.method.children_inherit()) {
            return fail("--net picks the graph network of nge or ess-bodyshare (a graph network, not mlp)");
        }
        if self.shared_chains > self.population {
            return fail("--shared-chains must be at most --population");
        }
        if self.shared_chains > 0 && (self.net() == NetKind::Mlp || !self.method.children_inherit()) {
            return fail("--shared-chains shares a graph network between bodies: it needs nge or ess-bodyshare");
        }
        if !(self.final_fraction.is_finite() && (0.0..=0.95).contains(&self.final_fraction)) {
            return fail("--final-fraction must be in 0..=0.95");
        }
        if !(1..=64).contains(&self.final_candidates) {
            return fail("--final-candidates must be in 1..=64");
        }
        if !(self.final_screen.is_finite() && (0.01..=0.9).contains(&self.final_screen)) {
            return fail("--final-screen must be in 0.01..=0.9");
        }
        if !(1..=64).contains(&self.initial_limbs) {
            return fail("--initial-limbs must be in 1..=64");
        }
        if self.fitness_episodes > 1000 {
            return fail("--fitness-episodes must be at most 1000");
        }
        if self.eval_episodes > 1000 {
            return fail("--eval-episodes must be at most 1000");
        }
        Ok(())
    }
}
