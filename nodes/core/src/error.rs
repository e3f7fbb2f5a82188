//! The error type of the core. Every variant names the offending input so that a
//! caller can print one clear line.

use thiserror::Error;

/// Errors for bad input to the core algorithms.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum CoreError {
    /// A number of a vehicle (its state, trajectory or a conflict) is NaN or infinite.
    #[error("vehicle {id:?}: field {field} is not a finite number ({value})")]
    NonFinite {
        /// The vehicle it belongs to.
        id: String,
        /// Which field.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// Two vehicles (or routes) share an id.
    #[error("duplicate vehicle id {0:?}")]
    DuplicateId(String),
    /// An id that is not among the known vehicles or routes.
    #[error("unknown vehicle id {0:?}")]
    UnknownId(String),
    /// An empty id, which no message could address.
    #[error("empty vehicle id")]
    EmptyId,
    /// A matrix row of the wrong length.
    #[error("matrix is not square: row {row} has {len} entries, expected {expected}")]
    NotSquare {
        /// The row.
        row: usize,
        /// Its length.
        len: usize,
        /// The number of rows.
        expected: usize,
    },
    /// An adjacency entry that is negative or not finite.
    #[error("matrix entry [{row}][{col}] = {value} is negative or not finite")]
    BadEntry {
        /// Its row.
        row: usize,
        /// Its column.
        col: usize,
        /// The value found.
        value: f64,
    },
    /// A motif name motifcluster does not know.
    #[error("unknown motif {0:?} (expected Ms, Md, M1..M13)")]
    UnknownMotif(String),
    /// A motif type other than `func` / `struc`.
    #[error("unknown motif type {0:?} (expected func or struc)")]
    UnknownMotifType(String),
    /// A weighting other than `unweighted` / `mean` / `product`.
    #[error("unknown weighting {0:?} (expected unweighted, mean or product)")]
    UnknownWeighting(String),
    /// Any other bad input, described in full.
    #[error("{0}")]
    Invalid(String),
}

/// Result alias of the core.
pub type CoreResult<T> = Result<T, CoreError>;
