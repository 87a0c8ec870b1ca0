//! What can go wrong while recording, plotting or rendering.

use std::path::PathBuf;

/// The error of the `viz` module.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// Rerun refused to open or write the recording.
    #[error("Rerun: {0}")]
    Rerun(#[from] rerun::RecordingStreamError),
    /// A run's records could not be read.
    #[error(transparent)]
    Run(Box<crate::evolve::EvolveError>),
    /// A file could not be read or written.
    #[error("{path}: {cause}")]
    File {
        /// The file.
        path: PathBuf,
        /// The OS's message.
        cause: String,
    },
    /// A folder has nothing to plot.
    #[error("{path}: {message}")]
    Nothing {
        /// The folder.
        path: PathBuf,
        /// What it lacks.
        message: String,
    },
    /// The plot could not be drawn.
    #[error("cannot draw {path}: {message}")]
    Plot {
        /// The PNG being drawn.
        path: PathBuf,
        /// The plotting library's message (or the missing font).
        message: String,
    },
    /// MuJoCo's renderer (the set-up's Python) failed.
    #[error("{message}")]
    Render {
        /// What failed, with the renderer's last line.
        message: String,
    },
}

impl From<crate::evolve::EvolveError> for VizError {
    fn from(e: crate::evolve::EvolveError) -> VizError {
        VizError::Run(Box::new(e))
    }
}

/// A file error at `path`.
pub fn file_error(path: &std::path::Path, cause: impl std::fmt::Display) -> VizError {
    VizError::File { path: path.to_path_buf(), cause: cause.to_string() }
}
