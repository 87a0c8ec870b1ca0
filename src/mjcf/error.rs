//! The one error type of the `mjcf` module: every variant names where in which file it happened.

use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;

/// A place in a source file: the file, 1-based line and column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SrcPos {
    /// The file the element was read from.
    pub file: Arc<PathBuf>,
    /// 1-based line.
    pub line: u32,
    /// 1-based column.
    pub col: u32,
}

impl fmt::Display for SrcPos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.file.display(), self.line, self.col)
    }
}

/// Formats an optional position; elements made by `nge` itself have none.
pub fn at(pos: &Option<SrcPos>) -> String {
    match pos {
        Some(p) => p.to_string(),
        None => "<generated>".to_string(),
    }
}

/// Everything that can go wrong while reading, viewing, editing or writing an MJCF document.
#[derive(Debug, thiserror::Error)]
pub enum MjcfError {
    /// The file could not be read.
    #[error("{path}: cannot read: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (in the message, not a `source`: a chain would print it twice).
        cause: std::io::Error,
    },
    /// The file is larger than the size limit.
    #[error("{path}:1:1: file is {size} bytes, over the limit of {limit} bytes")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size in bytes.
        size: u64,
        /// The limit in bytes.
        limit: u64,
    },
    /// The XML is not well-formed, or uses a DTD or entities.
    #[error("{pos}: malformed XML: {message}")]
    Xml {
        /// Where.
        pos: SrcPos,
        /// The parser's message.
        message: String,
    },
    /// Elements nest deeper than the limit.
    #[error("{pos}: elements nest deeper than {limit} levels")]
    TooDeep {
        /// Where the limit was crossed.
        pos: SrcPos,
        /// The limit.
        limit: usize,
    },
    /// An `<include>` that cannot be followed.
    #[error("{pos}: include '{file}': {reason}")]
    Include {
        /// The include element.
        pos: String,
        /// The `file` attribute as written.
        file: String,
        /// Why it is refused.
        reason: String,
    },
    /// An attribute value that is not what its attribute needs.
    #[error("{pos}: <{tag} {attr}=\"{value}\">: {message}")]
    BadAttribute {
        /// Where (file:line:col or `<generated>`).
        pos: String,
        /// The element's tag.
        tag: String,
        /// The attribute.
        attr: String,
        /// The value as written.
        value: String,
        /// What is wrong with it.
        message: String,
    },
    /// A structural problem in the model (missing worldbody, unknown class, ...).
    #[error("{pos}: {message}")]
    Invalid {
        /// Where (file:line:col or `<generated>`).
        pos: String,
        /// What is wrong.
        message: String,
    },
    /// A feature `nge` does not handle yet.
    #[error("{pos}: unsupported: {feature} ({hint})")]
    Unsupported {
        /// Where.
        pos: String,
        /// The feature.
        feature: String,
        /// What to do instead.
        hint: String,
    },
    /// A mutation could not be applied (no candidate body, size limits reached, ...).
    #[error("mutation {op}: {reason}")]
    Mutation {
        /// The operator.
        op: String,
        /// Why not.
        reason: String,
    },
    /// A design space file is malformed.
    #[error("{path}: design space: {message}")]
    DesignSpace {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// Result alias of the `mjcf` module.
pub type Result<T> = std::result::Result<T, MjcfError>;
