//! [`LlmReasoner`]: the negotiation [`Reasoner`] answered by a language model.
//!
//! Each decision is rendered from its structured request with its template
//! ([`crate::prompts`]) and sent with a reply JSON schema built from the request: per-pair
//! decisions are objects with one key per pair (`"a vs b"`) whose value is an enum of the
//! two ids; classes are enums of `exact`/`basic`/`none`; the global order is an array of
//! exactly the vehicles in play, each once, after its fixed predecessors (leaders, zone
//! holders, the kept intra-group priorities: `x-after`, enforced by the embedded decoder). The reply is parsed and validated against that
//! schema (so unknown or missing vehicles are refused) and converted to the reply type.
//!
//! A call that times out, fails over HTTP, passes the deadline, or returns an empty,
//! non-JSON or invalid reply is an error ([`ReasonerError`]): the protocol counts it as a
//! failed attempt (a failed resolution round is renegotiated, and the fallback order ends
//! it). Every exchange goes to the [`Transcript`].

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use async_trait::async_trait;
use serde_json::{json, Map, Value};
use v2x_core::negotiation::{
    Consistency, ConsistencyReply, ConsistencyRequest, GlobalEntry, GlobalOrderReply,
    GlobalOrderRequest, PairClass, PairDecision, Reasoner, ReasonerError, ResolveReply,
    ResolveRequest, ViewpointReply, ViewpointRequest,
};

use crate::chat::{ChatBackend, ChatMessage, ChatRequest};
use crate::error::LlmResult;
use crate::grammar::Grammar;
use crate::prompts::{self, pair_key, Prompts, Template};
use crate::transcript::{Decision, Exchange, Transcript, Validation};

/// Settings of an [`LlmReasoner`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReasonerOptions {
    /// Limit of one call (backend retries included).
    pub call_timeout: Duration,
    /// Sampling temperature (0 = greedy).
    pub temperature: f32,
    /// Seed sent with every request.
    pub seed: Option<u64>,
}

impl Default for ReasonerOptions {
    fn default() -> Self {
        Self {
            call_timeout: Duration::from_secs(60),
            temperature: 0.0,
            seed: Some(0),
        }
    }
}

/// A [`Reasoner`] over a [`ChatBackend`].
pub struct LlmReasoner {
    name: String,
    backend: Arc<dyn ChatBackend>,
    prompts: Prompts,
    options: ReasonerOptions,
    transcript: Transcript,
    deadline: Mutex<Option<Instant>>,
}

/// The data a decision sends, before the call.
struct Ask<'a> {
    decision: Decision,
    subject: String,
    round: u32,
    template: &'a Template,
    vars: Vec<(&'static str, String)>,
    schema: Value,
    /// Rough upper bound of the reply's tokens.
    max_tokens: u32,
}

fn enum_of(ids: &[&str]) -> Value {
    json!({"enum": ids})
}

/// An object schema with exactly these keys, all required.
fn object_schema(props: Vec<(String, Value)>) -> Value {
    let required: Vec<Value> = props.iter().map(|(k, _)| Value::from(k.clone())).collect();
    let properties: Map<String, Value> = props.into_iter().collect();
    json!({"type": "object", "properties": properties, "required": required, "additionalProperties": false})
}

/// Tokens for an object with `keys` entries of about `per_key` tokens each.
fn budget(keys: usize, per_key: usize) -> u32 {
    (16 + keys * per_key) as u32
}

/// Parse the reply text as JSON (the outermost `{...}` if there is text around it).
fn parse_json(text: &str) -> Result<Value, String> {
    let text = text.trim();
    if text.is_empty() {
        return Err("empty reply".to_owned());
    }
    if let Ok(v) = serde_json::from_str(text) {
        return Ok(v);
    }
    match (text.find('{'), text.rfind('}')) {
        (Some(a), Some(b)) if a < b => {
            serde_json::from_str(&text[a..=b]).map_err(|e| format!("reply is not JSON: {e}"))
        }
        _ => Err(format!(
            "reply is not JSON: {:?}",
            text.chars().take(80).collect::<String>()
        )),
    }
}

fn str_at<'v>(v: &'v Value, key: &str) -> Result<&'v str, ReasonerError> {
    v[key]
        .as_str()
        .ok_or_else(|| ReasonerError::Parse(format!("{key:?} is not a string")))
}

impl LlmReasoner {
    /// A reasoner over `backend` with the given templates and options.
    pub fn new(backend: Arc<dyn ChatBackend>, prompts: Prompts, options: ReasonerOptions) -> Self {
        let name = format!("llm:{}", backend.model());
        Self {
            name,
            backend,
            prompts,
            options,
            transcript: Transcript::new(),
            deadline: Mutex::new(None),
        }
    }

    /// The embedded model ([`crate::embedded::default_model_path`]) with the templates
    /// of [`Prompts::from_env`] and default options: `--reasoner embedded`.
    pub fn embedded() -> LlmResult<Self> {
        let backend = crate::embedded::EmbeddedBackend::from_env()?;
        Ok(Self::new(
            Arc::new(backend),
            Prompts::from_env()?,
            ReasonerOptions::default(),
        ))
    }

    /// An OpenAI-compatible server configured from the environment
    /// ([`crate::http::HttpConfig::from_env`]): `--reasoner openai`.
    pub fn openai() -> LlmResult<Self> {
        Self::openai_with(crate::http::HttpConfig::from_env()?)
    }

    /// An OpenAI-compatible server with `config`, the templates of
    /// [`Prompts::from_env`] and a call timeout that covers the backend's own retries.
    pub fn openai_with(config: crate::http::HttpConfig) -> LlmResult<Self> {
        let options = ReasonerOptions {
            call_timeout: config.call_limit(),
            ..ReasonerOptions::default()
        };
        let backend = crate::http::HttpBackend::new(config)?;
        Ok(Self::new(Arc::new(backend), Prompts::from_env()?, options))
    }

    /// Record into `transcript` (e.g. one with a listener) instead of a private one.
    #[must_use]
    pub fn with_transcript(mut self, transcript: Transcript) -> Self {
        self.transcript = transcript;
        self
    }

    /// Rename (the name appears in results and logs).
    #[must_use]
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The transcript the reasoner records into.
    pub fn transcript(&self) -> &Transcript {
        &self.transcript
    }

    /// Calls after `deadline` fail at once (so a negotiation reaches its fallback in
    /// time); `None` lifts it.
    pub fn set_deadline(&self, deadline: Option<Instant>) {
        *self.deadline.lock().unwrap_or_else(|p| p.into_inner()) = deadline;
    }

    fn deadline(&self) -> Option<Instant> {
        *self.deadline.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Send one decision, record the exchange, and return the validated reply JSON.
    async fn ask(&self, ask: Ask<'_>) -> Result<Value, ReasonerError> {
        let mut vars = ask.vars;
        vars.push(("rules", self.prompts.rules.clone()));
        let (system, user) = ask
            .template
            .render(&vars)
            .map_err(|e| ReasonerError::Failed(e.to_string()))?;
        let grammar =
            Grammar::from_schema(&ask.schema).map_err(|e| ReasonerError::Failed(e.to_string()))?;
        let chat = ChatRequest {
            messages: vec![
                ChatMessage::system(system.clone()),
                ChatMessage::user(user.clone()),
            ],
            json_schema: Some(ask.schema.clone()),
            schema_name: ask.decision.as_str().to_owned(),
            max_tokens: ask.max_tokens,
            temperature: self.options.temperature,
            seed: self.options.seed,
        };
        let started = Instant::now();
        let limit = match self.deadline() {
            Some(d) => d
                .saturating_duration_since(started)
                .min(self.options.call_timeout),
            None => self.options.call_timeout,
        };
        let result = if limit.is_zero() {
            Err("the negotiation deadline has passed".to_owned())
        } else {
            match tokio::time::timeout(limit, self.backend.chat(&chat)).await {
                Ok(Ok(reply)) => Ok(reply),
                Ok(Err(e)) => Err(e.to_string()),
                Err(_) => Err(format!("no reply within {limit:?}")),
            }
        };
        let latency = started.elapsed();
        let (reply, usage, outcome) = match result {
            Ok(r) => {
                let outcome = parse_json(&r.content).and_then(|v| grammar.validate(&v).map(|()| v));
                (
                    Some(r.content),
                    r.usage,
                    outcome.map_err(ReasonerError::Parse),
                )
            }
            Err(e) => (None, Default::default(), Err(ReasonerError::Unavailable(e))),
        };
        let validation = match &outcome {
            Ok(_) => Validation::Valid,
            Err(ReasonerError::Unavailable(e)) => Validation::Failed { error: e.clone() },
            Err(e) => Validation::Invalid {
                reason: e.to_string(),
            },
        };
        self.transcript.record(Exchange {
            seq: 0,
            decision: ask.decision,
            subject: ask.subject,
            round: ask.round,
            template: ask.template.id(),
            model: self.backend.model().to_owned(),
            system,
            prompt: user,
            schema: ask.schema,
            reply,
            latency_s: latency.as_secs_f64(),
            prompt_tokens: usage.prompt_tokens,
            completion_tokens: usage.completion_tokens,
            validation,
        });
        outcome
    }
}

/// Per-pair decisions `{"a vs b": first}` back as [`PairDecision`]s.
fn pair_decisions<'a>(
    v: &Value,
    pairs: impl IntoIterator<Item = (&'a str, &'a str)>,
) -> Result<Vec<PairDecision>, ReasonerError> {
    pairs
        .into_iter()
        .map(|(a, b)| {
            let first = str_at(v, &pair_key(a, b))?;
            let second = if first == a { b } else { a };
            Ok(PairDecision::new(first, second))
        })
        .collect()
}

fn pair_enum_schema<'a>(pairs: impl IntoIterator<Item = (&'a str, &'a str)>) -> Value {
    object_schema(
        pairs
            .into_iter()
            .map(|(a, b)| (pair_key(a, b), enum_of(&[a, b])))
            .collect(),
    )
}

#[async_trait]
impl Reasoner for LlmReasoner {
    fn name(&self) -> &str {
        &self.name
    }

    async fn viewpoint(&self, req: &ViewpointRequest) -> Result<ViewpointReply, ReasonerError> {
        let pairs: Vec<(&str, &str)> = req
            .pairs
            .iter()
            .map(|p| (p.a.as_str(), p.b.as_str()))
            .collect();
        if pairs.is_empty() {
            return Ok(ViewpointReply {
                decisions: Vec::new(),
                reason: String::new(),
            });
        }
        let ask = Ask {
            decision: Decision::Viewpoint,
            subject: req.vehicle.clone(),
            round: 0,
            template: &self.prompts.viewpoint,
            vars: vec![
                ("vehicle", req.vehicle.clone()),
                ("group", req.group.join(", ")),
                ("situation", prompts::situation(&req.situation)),
                ("required", prompts::required(&req.required)),
                ("pairs", prompts::pair_lines(pairs.iter().copied())),
                (
                    "shape",
                    prompts::pair_shape(pairs.iter().copied(), |a, b| format!("{a} or {b}")),
                ),
            ],
            schema: pair_enum_schema(pairs.iter().copied()),
            max_tokens: budget(pairs.len(), 24),
        };
        let v = self.ask(ask).await?;
        Ok(ViewpointReply {
            decisions: pair_decisions(&v, pairs)?,
            reason: String::new(),
        })
    }

    async fn classify(&self, req: &ConsistencyRequest) -> Result<ConsistencyReply, ReasonerError> {
        if req.pairs.is_empty() {
            return Ok(ConsistencyReply {
                classes: Vec::new(),
            });
        }
        let pairs: Vec<(&str, &str)> = req
            .pairs
            .iter()
            .map(|p| (p.a.as_str(), p.b.as_str()))
            .collect();
        let classes = ["exact", "basic", "none"];
        let ask = Ask {
            decision: Decision::Classify,
            subject: req.group.join(","),
            round: 0,
            template: &self.prompts.classify,
            vars: vec![
                ("group", req.group.join(", ")),
                ("votes", prompts::votes(&req.pairs)),
                (
                    "shape",
                    prompts::pair_shape(pairs.iter().copied(), |_, _| {
                        "exact, basic or none".to_owned()
                    }),
                ),
            ],
            schema: object_schema(
                pairs
                    .iter()
                    .map(|&(a, b)| (pair_key(a, b), enum_of(&classes)))
                    .collect(),
            ),
            max_tokens: budget(pairs.len(), 20),
        };
        let v = self.ask(ask).await?;
        let classes = pairs
            .iter()
            .map(|&(a, b)| {
                let class = match str_at(&v, &pair_key(a, b))? {
                    "exact" => Consistency::Exact,
                    "basic" => Consistency::Basic,
                    _ => Consistency::None,
                };
                Ok(PairClass {
                    a: a.to_owned(),
                    b: b.to_owned(),
                    class,
                })
            })
            .collect::<Result<_, ReasonerError>>()?;
        Ok(ConsistencyReply { classes })
    }

    async fn resolve(&self, req: &ResolveRequest) -> Result<ResolveReply, ReasonerError> {
        let pairs: Vec<(&str, &str)> = req
            .disputed
            .iter()
            .map(|p| (p.a.as_str(), p.b.as_str()))
            .collect();
        if pairs.is_empty() {
            return Ok(ResolveReply {
                decisions: Vec::new(),
                reason: String::new(),
            });
        }
        let ask = Ask {
            decision: Decision::Resolve,
            subject: req.group.join(","),
            round: req.round,
            template: &self.prompts.resolve,
            vars: vec![
                ("group", req.group.join(", ")),
                ("situation", prompts::situation(&req.situation)),
                ("required", prompts::required(&req.required)),
                ("agreed", prompts::agreed(&req.agreed)),
                ("disputed", prompts::disputed(&req.disputed)),
                (
                    "violations",
                    prompts::violations(req.round, &req.violations),
                ),
                (
                    "shape",
                    prompts::pair_shape(pairs.iter().copied(), |a, b| format!("{a} or {b}")),
                ),
            ],
            schema: pair_enum_schema(pairs.iter().copied()),
            max_tokens: budget(pairs.len(), 24),
        };
        let v = self.ask(ask).await?;
        Ok(ResolveReply {
            decisions: pair_decisions(&v, pairs)?,
            reason: String::new(),
        })
    }

    async fn global_order(
        &self,
        req: &GlobalOrderRequest,
    ) -> Result<GlobalOrderReply, ReasonerError> {
        let members: Vec<(&str, usize)> = req
            .groups
            .iter()
            .flat_map(|g| g.order.iter().map(move |id| (id.as_str(), g.group)))
            .collect();
        if members.is_empty() {
            return Ok(GlobalOrderReply {
                order: Vec::new(),
                reason: String::new(),
            });
        }
        let ids: Vec<&str> = members.iter().map(|(id, _)| *id).collect();
        let n = ids.len();
        // Predecessors the order must respect: the physical precedences and every kept
        // intra-group priority. The embedded backend enforces them while decoding (the
        // `x-after` extension); remote servers get them in the prompt and validation.
        let mut after: Map<String, Value> = Map::new();
        let kept = req
            .groups
            .iter()
            .flat_map(|g| g.order.windows(2))
            .filter(|w| {
                !req.waived
                    .iter()
                    .any(|d| d.first == w[0] && d.second == w[1])
            });
        let edges = req
            .required
            .iter()
            .map(|p| (p.first.as_str(), p.second.as_str()))
            .chain(kept.map(|w| (w[0].as_str(), w[1].as_str())));
        for (first, second) in edges {
            let list = after
                .entry(second.to_owned())
                .or_insert_with(|| Value::Array(Vec::new()));
            if let Value::Array(l) = list {
                if !l.iter().any(|x| x == first) {
                    l.push(Value::from(first));
                }
            }
        }
        let schema = object_schema(vec![(
            "order".to_owned(),
            json!({"type": "array", "items": {"enum": ids}, "minItems": n, "maxItems": n, "uniqueItems": true, "x-after": after}),
        )]);
        let ask = Ask {
            decision: Decision::GlobalOrder,
            subject: "rsu".to_owned(),
            round: req.round,
            template: &self.prompts.global_order,
            vars: vec![
                ("groups", prompts::groups(&req.groups)),
                ("situation", prompts::situation(&req.situation)),
                ("required", prompts::required(&req.required)),
                ("waived", prompts::waived(&req.waived)),
                (
                    "violations",
                    prompts::violations(req.round, &req.violations),
                ),
                ("count", n.to_string()),
                (
                    "shape",
                    format!(
                        "{{\"order\": [\"{}\", ...]}}",
                        ids.first().copied().unwrap_or_default()
                    ),
                ),
            ],
            schema,
            max_tokens: budget(n, 8),
        };
        let v = self.ask(ask).await?;
        let order = v["order"]
            .as_array()
            .ok_or_else(|| ReasonerError::Parse("\"order\" is not an array".to_owned()))?
            .iter()
            .map(|x| {
                let id = x
                    .as_str()
                    .ok_or_else(|| ReasonerError::Parse(format!("order entry {x} is not an id")))?;
                let group = members
                    .iter()
                    .find(|(m, _)| *m == id)
                    .map(|(_, g)| *g)
                    .ok_or_else(|| ReasonerError::Parse(format!("unknown vehicle {id:?}")))?;
                Ok(GlobalEntry {
                    id: id.to_owned(),
                    group,
                })
            })
            .collect::<Result<_, ReasonerError>>()?;
        Ok(GlobalOrderReply {
            order,
            reason: String::new(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_is_found_and_empty_replies_refused() {
        assert_eq!(parse_json(" {\"a\":1} ").unwrap(), json!({"a": 1}));
        assert_eq!(
            parse_json("Sure! ```json\n{\"a\":1}\n```").unwrap(),
            json!({"a": 1})
        );
        assert_eq!(parse_json("  ").unwrap_err(), "empty reply");
        assert!(parse_json("I think veh1").unwrap_err().contains("not JSON"));
        assert!(parse_json("{broken").unwrap_err().contains("not JSON"));
    }

    #[test]
    fn pair_schemas_restrict_each_key_to_its_two_ids() {
        let s = pair_enum_schema([("a", "b"), ("b", "c")]);
        let g = Grammar::from_schema(&s).unwrap();
        assert!(g.validate(&json!({"a vs b": "b", "b vs c": "b"})).is_ok());
        assert!(g
            .validate(&json!({"a vs b": "c", "b vs c": "b"}))
            .unwrap_err()
            .contains("\"c\""));
        assert!(g
            .validate(&json!({"a vs b": "a"}))
            .unwrap_err()
            .contains("missing key"));
        let d = pair_decisions(
            &json!({"a vs b": "b", "b vs c": "b"}),
            [("a", "b"), ("b", "c")],
        )
        .unwrap();
        assert_eq!(
            d,
            vec![PairDecision::new("b", "a"), PairDecision::new("b", "c")]
        );
    }
}
