//! Errors of parsing, resolving and loading `.msg` files.

use std::path::PathBuf;

/// A `.msg` file that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}:{line}: {message}")]
pub struct ParseError {
    /// `pkg/msg/Type.msg`.
    pub file: String,
    /// 1-based line number; 0 when the error is about the file as a whole.
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// Anything that stops code generation.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CodegenError {
    /// A `.msg` file does not parse.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// A field names a type that no loaded package defines.
    #[error("{user}: field '{field}' has unknown type {missing}")]
    UnknownType {
        /// The type whose field it is.
        user: String,
        /// The field.
        field: String,
        /// The type named.
        missing: String,
    },
    /// A type contains itself, directly or through other types.
    #[error("{0}: the type contains itself")]
    Recursive(String),
    /// The same type was loaded twice.
    #[error("{0} is defined twice")]
    Duplicate(String),
    /// A directory or file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// What was read.
        path: PathBuf,
        /// Why it failed.
        source: std::io::Error,
    },
}
