//! Wire types of the OpenAI chat-completions protocol, the subset both the HTTP backend
//! (client) and the local server speak.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// `response_format` of a chat-completions request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ResponseFormat {
    /// Free text (no constraint).
    Text,
    /// Any JSON object. llama.cpp's server also accepts a `schema` here.
    JsonObject {
        /// The schema the object must match, where the server takes one.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        schema: Option<Value>,
    },
    /// A reply valid against a named JSON schema (OpenAI structured outputs).
    JsonSchema {
        /// The schema and its name.
        json_schema: JsonSchemaFormat,
    },
}

/// `response_format.json_schema`: a named schema.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JsonSchemaFormat {
    /// Schema name (OpenAI requires one; it names the reply kind).
    pub name: String,
    /// The schema; absent means any JSON object.
    #[serde(default)]
    pub schema: Option<Value>,
    /// OpenAI's strict mode: the server enforces the schema exactly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strict: Option<bool>,
}

/// Message content: a string, or (OpenAI's newer form) a list of text parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum WireContent {
    /// Plain text.
    Text(String),
    /// Typed parts; only `text` parts are accepted.
    Parts(Vec<ContentPart>),
}

/// One part of [`WireContent::Parts`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContentPart {
    /// The part's `type`; only `text` is supported.
    #[serde(rename = "type")]
    pub kind: String,
    /// The text of a `text` part.
    #[serde(default)]
    pub text: Option<String>,
}

impl WireContent {
    /// The text of the content; parts other than `text` are an error.
    pub fn into_text(self) -> Result<String, String> {
        match self {
            WireContent::Text(t) => Ok(t),
            WireContent::Parts(parts) => parts
                .into_iter()
                .map(|p| match (p.kind.as_str(), p.text) {
                    ("text", Some(t)) => Ok(t),
                    (kind, _) => Err(format!("content part of type {kind:?} is not supported")),
                })
                .collect::<Result<Vec<_>, _>>()
                .map(|v| v.concat()),
        }
    }
}

/// One message of a request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireMessage {
    /// `system` (or `developer`), `user` or `assistant`.
    pub role: String,
    /// The text; absent reads as empty.
    #[serde(default)]
    pub content: Option<WireContent>,
}

/// A chat-completions request body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireRequest {
    /// Requested model.
    #[serde(default)]
    pub model: String,
    /// The conversation, system prompt first.
    pub messages: Vec<WireMessage>,
    /// Token limit (older name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_tokens: Option<u32>,
    /// Token limit (OpenAI's newer name; the server takes either).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_completion_tokens: Option<u32>,
    /// Sampling temperature; 0 = greedy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<f32>,
    /// Sampling seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Structured-output constraint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub response_format: Option<ResponseFormat>,
    /// Streaming; the local server rejects `true`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stream: Option<bool>,
    /// Number of choices; the local server rejects anything but 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n: Option<u32>,
}

/// Token counts of a response (0 where a server leaves them out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireUsage {
    /// Prompt tokens.
    #[serde(default)]
    pub prompt_tokens: u32,
    /// Generated tokens.
    #[serde(default)]
    pub completion_tokens: u32,
    /// Their sum.
    #[serde(default)]
    pub total_tokens: u32,
}

/// The assistant message of a choice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireReplyMessage {
    /// `assistant` (some servers omit it).
    #[serde(default)]
    pub role: Option<String>,
    /// The reply text; absent on a refusal.
    #[serde(default)]
    pub content: Option<String>,
    /// OpenAI's structured-output refusal text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refusal: Option<String>,
}

/// One choice of a response (only the first is used).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireChoice {
    /// Position among the choices.
    #[serde(default)]
    pub index: u32,
    /// The reply.
    pub message: WireReplyMessage,
    /// `stop`, `length`, ... as the server names it.
    #[serde(default)]
    pub finish_reason: Option<String>,
}

/// A chat-completions response body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireResponse {
    /// Response id (logs only).
    #[serde(default)]
    pub id: String,
    /// `chat.completion`.
    #[serde(default)]
    pub object: String,
    /// Unix time of creation (s).
    #[serde(default)]
    pub created: u64,
    /// The model that answered.
    #[serde(default)]
    pub model: String,
    /// The replies; at least one is needed.
    pub choices: Vec<WireChoice>,
    /// Token counts, when the server reports them.
    #[serde(default)]
    pub usage: Option<WireUsage>,
}
