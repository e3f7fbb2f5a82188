//! Replay: a [`ChatBackend`] that answers from a recorded transcript, so an
//! [`LlmReasoner`] over it reproduces a recorded negotiation exactly, with no model.
//!
//! A request is matched to a recorded exchange by its exact system prompt, user prompt
//! and schema (identical requests are answered in recorded order). The recorded reply is
//! returned as it was, and a recorded failure as an error with the original message, so
//! the reasoner validates, fails and renegotiates exactly as in the recorded run. A
//! request with no recorded match (the run diverged, or the templates changed) is an
//! error that says so.

use std::collections::{HashMap, VecDeque};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_trait::async_trait;

use crate::chat::{ChatBackend, ChatReply, ChatRequest, FinishReason, Role, Usage};
use crate::error::{LlmError, LlmResult};
use crate::prompts::Prompts;
use crate::reasoner::{LlmReasoner, ReasonerOptions};
use crate::transcript::{read_jsonl, Exchange, Validation};

type Key = (String, String, String);

/// Answers chat requests from recorded exchanges.
pub struct ReplayBackend {
    model: String,
    recorded: Mutex<HashMap<Key, VecDeque<Exchange>>>,
}

fn key(system: &str, prompt: &str, schema: Option<&serde_json::Value>) -> Key {
    (
        system.to_owned(),
        prompt.to_owned(),
        schema.map_or(String::new(), |s| s.to_string()),
    )
}

fn first(req: &ChatRequest, role: Role) -> &str {
    req.messages
        .iter()
        .find(|m| m.role == role)
        .map_or("", |m| m.content.as_str())
}

impl ReplayBackend {
    /// A backend answering from `exchanges`; it names itself after the first one's model.
    pub fn new(exchanges: Vec<Exchange>) -> Self {
        let model = exchanges
            .first()
            .map_or_else(|| "replay".to_owned(), |e| e.model.clone());
        let mut recorded: HashMap<Key, VecDeque<Exchange>> = HashMap::new();
        for e in exchanges {
            recorded
                .entry(key(&e.system, &e.prompt, Some(&e.schema)))
                .or_default()
                .push_back(e);
        }
        Self {
            model,
            recorded: Mutex::new(recorded),
        }
    }

    /// Load a JSON Lines transcript ([`crate::transcript::write_jsonl`]).
    pub fn from_file(path: &Path) -> LlmResult<Self> {
        Ok(Self::new(read_jsonl(path)?))
    }

    /// Recorded exchanges not yet replayed.
    pub fn remaining(&self) -> usize {
        self.recorded
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .values()
            .map(VecDeque::len)
            .sum()
    }
}

#[async_trait]
impl ChatBackend for ReplayBackend {
    fn model(&self) -> &str {
        &self.model
    }

    async fn chat(&self, request: &ChatRequest) -> LlmResult<ChatReply> {
        let (system, prompt) = (first(request, Role::System), first(request, Role::User));
        let found = self
            .recorded
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get_mut(&key(system, prompt, request.json_schema.as_ref()))
            .and_then(VecDeque::pop_front);
        let Some(e) = found else {
            let head: String = prompt
                .lines()
                .next()
                .unwrap_or_default()
                .chars()
                .take(80)
                .collect();
            return Err(LlmError::Recorded(format!(
                "replay: no recorded exchange for the {} prompt starting {head:?} (the run diverged or the prompts changed)",
                request.schema_name
            )));
        };
        match (e.reply, e.validation) {
            (Some(content), _) => Ok(ChatReply {
                content,
                usage: Usage {
                    prompt_tokens: e.prompt_tokens,
                    completion_tokens: e.completion_tokens,
                },
                latency: Duration::try_from_secs_f64(e.latency_s).unwrap_or_default(),
                model: e.model,
                finish_reason: FinishReason::Stop,
            }),
            (None, Validation::Failed { error }) => Err(LlmError::Recorded(error)),
            (None, other) => Err(LlmError::Recorded(format!(
                "replay: exchange {} has no reply ({other:?})",
                e.seq
            ))),
        }
    }
}

/// A reasoner named `replay` that reproduces `exchanges` with the given templates (use
/// the ones of the recorded run): `--reasoner replay` is
/// `replay_reasoner(read_jsonl(path)?, Prompts::from_env()?)`.
pub fn replay_reasoner(exchanges: Vec<Exchange>, prompts: Prompts) -> LlmReasoner {
    LlmReasoner::new(
        Arc::new(ReplayBackend::new(exchanges)),
        prompts,
        ReasonerOptions::default(),
    )
    .with_name("replay")
}
