//! What can go wrong in a run: its files, its lock, its settings, the models and policies it
//! reads, and the executors that run its jobs. A species that fails (explodes, cannot be trained)
//! is a result, not an error.

use crate::mjcf::MjcfError;
use crate::policy::checkpoint::CheckpointError;
use crate::sim::SimError;
use std::path::{Path, PathBuf};

/// The error of the `evolve` module.
#[derive(Debug, thiserror::Error)]
pub enum EvolveError {
    /// A file or folder of the run could not be read, written or understood.
    #[error("{path}: {cause}")]
    File {
        /// The file or folder.
        path: PathBuf,
        /// The OS's or the parser's message.
        cause: String,
    },
    /// Another process holds the folder's lock.
    #[error("{path} is in use by {holder} (another nge on the same folder): wait for it or stop it")]
    Locked {
        /// The folder.
        path: PathBuf,
        /// `process <pid>`, or `another process` when the lock file names none.
        holder: String,
    },
    /// The run's settings do not fit together; the message names the setting.
    #[error("{message}")]
    Config {
        /// What is wrong.
        message: String,
    },
    /// The folder already holds a run.
    #[error("{path} already holds a run: use --resume, or another --out")]
    Exists {
        /// The run folder.
        path: PathBuf,
    },
    /// The run's own records are inconsistent (a bug, or files edited by hand).
    #[error("the run's records are inconsistent: {message}")]
    Records {
        /// What does not fit.
        message: String,
    },
    /// An executor could not run the jobs at all.
    #[error("{executor} executor: {message}")]
    Executor {
        /// `local`, `slurm` or `ray`.
        executor: &'static str,
        /// What went wrong.
        message: String,
    },
    /// A robot, species or design space could not be read or mutated.
    #[error(transparent)]
    Model(#[from] MjcfError),
    /// MuJoCo refused a model, or no plausible mutation could be made.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A policy checkpoint could not be read or written.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A job file could not be read, run or written.
    #[error(transparent)]
    Job(#[from] super::job::JobError),
}

/// Short for `Result<T, EvolveError>`.
pub type Result<T> = std::result::Result<T, EvolveError>;

/// A file error at `path`.
pub fn file_error(path: &Path, cause: impl std::fmt::Display) -> EvolveError {
    EvolveError::File { path: path.to_path_buf(), cause: cause.to_string() }
}

/// An executor returned fewer results than it was given jobs (a bug of the executor).
pub fn lost_job(id: &str) -> EvolveError {
    EvolveError::Records { message: format!("the executor returned no result for job {id}") }
}

/// An executor's error.
pub fn executor_error(executor: &'static str, message: impl Into<String>) -> EvolveError {
    EvolveError::Executor { executor, message: message.into() }
}
