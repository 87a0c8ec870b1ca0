//! Neural Graph Evolution: the population, amortized fitness, selection, mutation proposal, the
//! GM-UC surrogate, policy sharing, the baselines (RGS, ESS-Sims, ESS-Sims-AF, ESS-GM-UC,
//! ESS-BodyShare), budget accounting, the run directory and resume, and the executors that run the
//! species' jobs (local threads, Slurm, Ray).

pub mod config;
pub mod error;
pub mod finish;
pub mod job;
pub mod ray;
pub mod run;
pub mod rundir;
pub mod slurm;
pub mod surrogate;

pub use config::{ChainMerge, KeepPolicies, Method, Pruning, RunConfig, Selection};
pub use error::EvolveError;
pub use finish::{FINAL_EVAL_EPISODES, FinalRecord};
pub use job::{Executor, Job, JobResult, LocalExecutor, Scoring, run_job};
pub use run::{Event, Evolution};
pub use rundir::{GenerationRecord, RunDir, SpeciesRecord};
