//! LLM machinery of v2x-coop.
//!
//! - [`chat`]: the [`ChatBackend`] trait with [`ChatRequest`] / [`ChatReply`].
//! - [`http`]: [`HttpBackend`], an OpenAI-compatible client (OpenAI, Ollama, vLLM,
//!   llama.cpp's and llama-cpp-python's servers, `v2x llm-serve`) with timeouts, retries
//!   and JSON-schema output in the form each server takes ([`capability`]).
//! - [`embedded`]: [`EmbeddedBackend`], SmolLM2-135M-Instruct (GGUF) run in-process with
//!   candle, decoding constrained by the reply schema.
//! - [`grammar`] / [`constrain`]: JSON schemas compiled to byte-level matchers and the
//!   token masks derived from them.
//! - [`compat`]: the compatibility suite (four request kinds on random scenes) run by
//!   `v2x-llm-compat`.
//! - [`server`]: an OpenAI-compatible server over any backend ([`server::serve`]).
//! - [`reasoner`]: [`LlmReasoner`], the negotiation `Reasoner` of `v2x-core` answered by a
//!   model, with prompts from versioned templates ([`prompts`], `nodes/llm/prompts/`),
//!   reply schemas per decision, validation and [`transcript`]s; [`replay`] reproduces a
//!   transcript with no model.

#![deny(missing_docs)]

pub mod capability;
pub mod chat;
pub mod compat;
pub mod constrain;
pub mod embedded;
pub mod error;
pub mod grammar;
pub mod http;
pub mod openai;
pub mod prompts;
pub mod reasoner;
pub mod replay;
pub mod server;
pub mod transcript;

pub use capability::SchemaForm;
pub use chat::{ChatBackend, ChatMessage, ChatReply, ChatRequest, FinishReason, Role, Usage};
pub use embedded::{EmbeddedBackend, EmbeddedModel};
pub use error::{LlmError, LlmResult};
pub use grammar::{Grammar, Matcher};
pub use http::{HttpBackend, HttpConfig, JsonMode};
pub use reasoner::{LlmReasoner, ReasonerOptions};
pub use replay::{replay_reasoner, ReplayBackend};
pub use server::serve;
pub use transcript::{Decision, Exchange, Transcript, Validation};
