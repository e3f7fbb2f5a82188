//! The chat abstraction every backend implements: a list of messages (plus an optional
//! reply JSON schema) in, one assistant message with token usage and latency out.

use std::time::Duration;

use async_trait::async_trait;
use serde::{Deserialize, Serialize};

use crate::error::LlmResult;

/// Who wrote a chat message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The rules and output format, set by the caller.
    System,
    /// The request.
    User,
    /// The model.
    Assistant,
}

impl Role {
    /// The role name used by OpenAI and by the ChatML template.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::System => "system",
            Role::User => "user",
            Role::Assistant => "assistant",
        }
    }
}

/// One message of a conversation.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChatMessage {
    /// Who speaks.
    pub role: Role,
    /// What is said (plain text).
    pub content: String,
}

impl ChatMessage {
    /// The system prompt: rules and output format.
    pub fn system(content: impl Into<String>) -> Self {
        Self {
            role: Role::System,
            content: content.into(),
        }
    }
    /// A user turn: the request itself.
    pub fn user(content: impl Into<String>) -> Self {
        Self {
            role: Role::User,
            content: content.into(),
        }
    }
    /// An earlier model turn (few-shot examples, a retried conversation).
    pub fn assistant(content: impl Into<String>) -> Self {
        Self {
            role: Role::Assistant,
            content: content.into(),
        }
    }
}

/// A chat completion request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChatRequest {
    /// The conversation so far, system prompt first.
    pub messages: Vec<ChatMessage>,
    /// When set, the reply must be one JSON document valid against this schema. The
    /// embedded backend enforces it by constrained decoding; the HTTP backend sends it as
    /// `response_format` (the server enforces it, or at least returns JSON).
    pub json_schema: Option<serde_json::Value>,
    /// Name of the schema, sent as `response_format.json_schema.name`.
    pub schema_name: String,
    /// Upper bound on generated tokens.
    pub max_tokens: u32,
    /// Sampling temperature; 0 means greedy (deterministic) decoding.
    pub temperature: f32,
    /// Seed for sampling (the embedded backend is deterministic for a given seed).
    pub seed: Option<u64>,
}

impl ChatRequest {
    /// A request with the given messages, no schema, 256 tokens, greedy decoding.
    pub fn new(messages: Vec<ChatMessage>) -> Self {
        Self {
            messages,
            json_schema: None,
            schema_name: "reply".to_owned(),
            max_tokens: 256,
            temperature: 0.0,
            seed: None,
        }
    }

    /// Constrain the reply to `schema`, named `name` in `response_format`.
    #[must_use]
    pub fn with_schema(mut self, name: impl Into<String>, schema: serde_json::Value) -> Self {
        self.schema_name = name.into();
        self.json_schema = Some(schema);
        self
    }

    /// Cap the generated tokens at `n`.
    #[must_use]
    pub fn max_tokens(mut self, n: u32) -> Self {
        self.max_tokens = n;
        self
    }

    /// Sample at temperature `t` (0 = greedy).
    #[must_use]
    pub fn temperature(mut self, t: f32) -> Self {
        self.temperature = t;
        self
    }

    /// Fix the sampling seed, for reproducible sampled replies.
    #[must_use]
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = Some(seed);
        self
    }
}

/// Token counts of one exchange, as reported by the backend.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Usage {
    /// Tokens of the rendered conversation.
    pub prompt_tokens: u32,
    /// Tokens generated.
    pub completion_tokens: u32,
}

impl Usage {
    /// Prompt plus completion tokens (what servers bill).
    pub fn total(&self) -> u32 {
        self.prompt_tokens + self.completion_tokens
    }
}

/// Why generation stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FinishReason {
    /// The model ended the message (or the JSON document was complete).
    Stop,
    /// `max_tokens` was reached. With a schema, the embedded backend then closes the JSON
    /// document with the shortest valid completion, so the content still parses.
    Length,
    /// The server reported another reason (kept verbatim in logs, not here).
    Other,
}

/// The assistant's reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChatReply {
    /// The generated text (with a schema: the JSON document).
    pub content: String,
    /// Token counts as the backend reported them.
    pub usage: Usage,
    /// Wall time of the whole call, retries included.
    #[serde(with = "duration_secs")]
    pub latency: Duration,
    /// The model that answered, as the backend names it.
    pub model: String,
    /// Why generation stopped: `Length` means the reply may be cut (or, embedded with a
    /// schema, closed early).
    pub finish_reason: FinishReason,
}

/// A chat completion backend (a remote OpenAI-compatible server, an in-process model, ...).
#[async_trait]
pub trait ChatBackend: Send + Sync {
    /// The model name this backend answers with.
    fn model(&self) -> &str;

    /// Run one chat completion.
    async fn chat(&self, request: &ChatRequest) -> LlmResult<ChatReply>;
}

/// Serialise a `Duration` as fractional seconds (`0.25`), the unit transcripts use.
pub mod duration_secs {
    use std::time::Duration;

    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes `d` as seconds (`f64`).
    pub fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(d.as_secs_f64())
    }

    /// Reads seconds (`f64`); negative or non-finite values are an error.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        let secs = f64::deserialize(d)?;
        Duration::try_from_secs_f64(secs).map_err(serde::de::Error::custom)
    }
}
