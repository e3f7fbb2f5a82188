//! Transcripts: every exchange of an LLM reasoner with its model, in order, with what the
//! reasoner made of the reply. Kept in memory, offered to a listener as it happens (e.g.
//! to publish on a ROS topic), written to / read from JSON Lines, and replayed by
//! [`crate::replay`].

use std::io::{BufRead, Write};
use std::path::Path;
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use crate::error::{LlmError, LlmResult};

/// The four decisions of the negotiation protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    /// A vehicle's viewpoint on its group's pairs.
    Viewpoint,
    /// Consistency classes of the viewpoints.
    Classify,
    /// Resolution of the pairs without exact consensus.
    Resolve,
    /// The global order from the groups' orders.
    GlobalOrder,
}

impl Decision {
    /// The snake-case name, as in JSON and in template names.
    pub fn as_str(self) -> &'static str {
        match self {
            Decision::Viewpoint => "viewpoint",
            Decision::Classify => "classify",
            Decision::Resolve => "resolve",
            Decision::GlobalOrder => "global_order",
        }
    }
}

/// What the reasoner made of a reply.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Validation {
    /// Parsed, valid against the schema and the ids in play.
    Valid,
    /// A reply came but could not be used.
    Invalid {
        /// What was wrong: not JSON, or not valid against the schema.
        reason: String,
    },
    /// No reply (timeout, HTTP or transport error, deadline).
    Failed {
        /// The backend's error message.
        error: String,
    },
}

/// One prompt/reply exchange.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Exchange {
    /// Position in the transcript, from 0.
    pub seq: u64,
    /// Which of the four decisions was asked.
    pub decision: Decision,
    /// The vehicle (viewpoint), the group members (classify, resolve) or `rsu`.
    pub subject: String,
    /// Negotiation round (resolve, global order); 0 for viewpoints and classification.
    pub round: u32,
    /// Template id, `name@version`.
    pub template: String,
    /// Model that answered (as the backend names it).
    pub model: String,
    /// The system message sent.
    pub system: String,
    /// The user message sent: the rendered request.
    pub prompt: String,
    /// The reply JSON schema sent with the prompt.
    pub schema: serde_json::Value,
    /// Raw reply text, if one came.
    pub reply: Option<String>,
    /// Seconds from sending to the reply (or the failure).
    pub latency_s: f64,
    /// Prompt tokens as the backend reported them (0 on failure).
    pub prompt_tokens: u32,
    /// Generated tokens as the backend reported them (0 on failure).
    pub completion_tokens: u32,
    /// What the reasoner made of the reply.
    pub validation: Validation,
}

type Listener = Arc<dyn Fn(&Exchange) + Send + Sync>;

/// A shared, append-only list of exchanges (clones share the same list).
#[derive(Clone, Default)]
pub struct Transcript {
    exchanges: Arc<Mutex<Vec<Exchange>>>,
    listener: Option<Listener>,
}

impl std::fmt::Debug for Transcript {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Transcript")
            .field("exchanges", &self.len())
            .finish()
    }
}

impl Transcript {
    /// An empty transcript without a listener.
    pub fn new() -> Self {
        Self::default()
    }

    /// Call `listener` with every exchange as it is recorded.
    #[must_use]
    pub fn with_listener(mut self, listener: impl Fn(&Exchange) + Send + Sync + 'static) -> Self {
        self.listener = Some(Arc::new(listener));
        self
    }

    /// Append `exchange`, numbering it; returns its number.
    pub fn record(&self, mut exchange: Exchange) -> u64 {
        let seq = {
            let mut list = self.exchanges.lock().unwrap_or_else(|p| p.into_inner());
            exchange.seq = list.len() as u64;
            list.push(exchange.clone());
            exchange.seq
        };
        if let Some(l) = &self.listener {
            l(&exchange);
        }
        seq
    }

    /// A copy of the exchanges so far.
    pub fn exchanges(&self) -> Vec<Exchange> {
        self.exchanges
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Remove and return the exchanges so far (e.g. one negotiation's worth).
    pub fn take(&self) -> Vec<Exchange> {
        std::mem::take(&mut *self.exchanges.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// Exchanges recorded (and not taken) so far.
    pub fn len(&self) -> usize {
        self.exchanges
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .len()
    }

    /// Whether nothing is recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Write exchanges as JSON Lines.
pub fn write_jsonl(path: &Path, exchanges: &[Exchange]) -> LlmResult<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    for e in exchanges {
        serde_json::to_writer(&mut out, e)
            .map_err(|err| LlmError::Config(format!("{}: {err}", path.display())))?;
        out.write_all(b"\n")?;
    }
    out.flush()?;
    Ok(())
}

/// Read exchanges from JSON Lines (blank lines skipped); errors name the line.
pub fn read_jsonl(path: &Path) -> LlmResult<Vec<Exchange>> {
    let file = std::fs::File::open(path)
        .map_err(|e| LlmError::Config(format!("transcript {}: {e}", path.display())))?;
    let mut out = Vec::new();
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let e = serde_json::from_str(&line).map_err(|err| {
            LlmError::Config(format!(
                "transcript {} line {}: {err}",
                path.display(),
                i + 1
            ))
        })?;
        out.push(e);
    }
    Ok(out)
}
