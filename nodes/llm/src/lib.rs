//! LLM machinery of v2x-coop.
//!
//! - [`chat`]: the [`ChatBackend`] trait with [`ChatRequest`] / [`ChatReply`].
//! - [`http`]: [`HttpBackend`], an OpenAI-compatible client (OpenAI, Ollama, vLLM,
//!   llama.cpp's server, `v2x llm-serve`) with timeouts, retries and JSON-schema output.
//! - [`embedded`]: [`EmbeddedBackend`], SmolLM2-135M-Instruct (GGUF) run in-process with
//!   candle, decoding constrained by the reply schema.
//! - [`grammar`] / [`constrain`]: JSON schemas compiled to byte-level matchers and the
//!   token masks derived from them.
//! - [`server`]: an OpenAI-compatible server over any backend ([`server::serve`]).

pub mod chat;
pub mod constrain;
pub mod embedded;
pub mod error;
pub mod grammar;
pub mod http;
pub mod openai;
pub mod server;

pub use chat::{ChatBackend, ChatMessage, ChatReply, ChatRequest, FinishReason, Role, Usage};
pub use embedded::{EmbeddedBackend, EmbeddedModel};
pub use error::{LlmError, LlmResult};
pub use grammar::{Grammar, Matcher};
pub use http::{HttpBackend, HttpConfig, JsonMode};
pub use server::serve;
