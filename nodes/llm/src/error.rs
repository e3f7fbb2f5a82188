//! The error type of the LLM crate. Every variant says what failed and where, so a caller
//! can print one clear line or count the failure as a failed negotiation attempt.

use std::path::PathBuf;
use std::time::Duration;

use thiserror::Error;

/// Errors of the chat backends, the constrained decoder and the server.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LlmError {
    /// A setting (environment variable, URL, option) is missing or malformed.
    #[error("LLM configuration: {0}")]
    Config(String),
    /// The request itself is unusable (no messages, context too long, bad option).
    #[error("invalid chat request: {0}")]
    InvalidRequest(String),
    /// The reply JSON schema uses a feature the constrained decoder does not support.
    #[error("unsupported JSON schema at {path}: {reason}")]
    UnsupportedSchema {
        /// JSON pointer of the offending subschema (`#/properties/...`).
        path: String,
        /// What is not supported.
        reason: String,
    },
    /// Every attempt timed out.
    #[error("LLM request to {url} timed out after {attempts} attempt(s) of {per_attempt:?} each")]
    Timeout {
        /// The endpoint.
        url: String,
        /// Attempts made, the first included.
        attempts: u32,
        /// Limit of each attempt.
        per_attempt: Duration,
    },
    /// The server answered with an HTTP error status (after retries if it was retryable).
    #[error("LLM server {url} answered HTTP {status} after {attempts} attempt(s): {body}")]
    Http {
        /// The endpoint.
        url: String,
        /// The last status.
        status: u16,
        /// Attempts made, the first included.
        attempts: u32,
        /// Start of the last error body (the server's reason).
        body: String,
    },
    /// The connection failed (refused, reset, DNS) on every attempt.
    #[error("cannot reach LLM server {url} after {attempts} attempt(s): {reason}")]
    Transport {
        /// The endpoint.
        url: String,
        /// Attempts made, the first included.
        attempts: u32,
        /// The last connection error.
        reason: String,
    },
    /// The server answered 200 but the body is not an OpenAI chat completion.
    #[error("malformed reply from LLM server {url}: {reason}")]
    BadResponse {
        /// The endpoint.
        url: String,
        /// What is wrong with the body.
        reason: String,
    },
    /// The GGUF model file does not exist.
    #[error("model file {} not found; run launch_scripts/fetch_model.sh or set V2X_LLM_MODEL_PATH", path.display())]
    ModelNotFound {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// The GGUF file could not be read or lacks required metadata.
    #[error("model {}: {reason}", path.display())]
    ModelLoad {
        /// The file.
        path: PathBuf,
        /// What could not be read.
        reason: String,
    },
    /// Inference failed inside the model runtime.
    #[error("inference failed: {0}")]
    Inference(String),
    /// Tokenizer construction or encoding failed.
    #[error("tokenizer: {0}")]
    Tokenizer(String),
    /// The constrained decoder could not finish a valid reply (a bug if it happens).
    #[error("constrained decoding: {0}")]
    Grammar(String),
    /// A failure replayed from a transcript, with the original message.
    #[error("{0}")]
    Recorded(String),
    /// Socket-level failure of the local server.
    #[error("server I/O: {0}")]
    Io(#[from] std::io::Error),
}

impl LlmError {
    pub(crate) fn unsupported(path: &str, reason: impl Into<String>) -> Self {
        Self::UnsupportedSchema {
            path: path.to_owned(),
            reason: reason.into(),
        }
    }
}

/// Result alias of the crate.
pub type LlmResult<T> = Result<T, LlmError>;
