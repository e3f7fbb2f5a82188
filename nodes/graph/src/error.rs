//! Why an input message was ignored, or a node could not be set up.

use thiserror::Error;
use v2x_core::CoreError;

/// Bad input on a topic: the node logs it and carries on.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum InputError {
    /// States arrived before any map; they are kept until one comes.
    #[error("no map yet")]
    NoMap,
    /// A map that cannot be used.
    #[error("bad map: {0}")]
    BadMap(String),
    /// A states message for a step at or before one already processed.
    #[error("states of step {step} after step {last}: stale or repeated, ignored")]
    Stale {
        /// The message's step.
        step: u32,
        /// The last step processed.
        last: u32,
    },
    /// A states message without vehicles (as at the end of an episode).
    #[error("states of step {step} list no vehicle: nothing to do")]
    NoVehicles {
        /// The message's step.
        step: u32,
    },
    /// A message whose content is inconsistent (NaN, duplicate or unknown ids, ...).
    #[error("{0}")]
    Invalid(String),
    /// The core refused the input.
    #[error(transparent)]
    Core(#[from] CoreError),
}

/// Result alias for input handling.
pub type InputResult<T> = Result<T, InputError>;

/// A node cannot start: bad options.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ConfigError {
    /// An option value out of its range.
    #[error("--{option}: {reason}")]
    BadOption {
        /// The option, without dashes.
        option: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The reasoner could not be created.
    #[error("reasoner: {0}")]
    Reasoner(String),
}
