//! OpenAI-compatible chat backend over HTTP (OpenAI, Ollama, vLLM, llama.cpp's server,
//! llama-cpp-python's server, `v2x llm-serve`). Settings and the per-server notes are in
//! `docs/LLM.md`.
//!
//! - Each attempt has a timeout; timeouts, connection failures, HTTP 5xx and 429 are
//!   retried with exponential backoff (`Retry-After` honoured, capped); other HTTP errors
//!   and malformed bodies fail at once with the server's message.
//! - A request with a schema is sent in the structured-output form the server takes,
//!   learnt from its first answers and shared by every backend of the process that talks
//!   to the same base URL and model ([`crate::capability`]); `V2X_LLM_JSON_MODE` pins one.
//!   Extension keywords (`x-...`, see [`crate::grammar`]) are removed from the schema
//!   before it is sent, unless [`HttpConfig::schema_extensions`] says the server is
//!   `v2x llm-serve`; in the `object-schema` form (llama.cpp's family, whose grammar
//!   converters enforce `enum`) an `x-after` order is first lowered to the `enum` of its
//!   admissible orders ([`lower_extensions`]).

use std::sync::Arc;
use std::time::{Duration, Instant};

use async_trait::async_trait;
use serde_json::Value;

pub use crate::capability::JsonMode;
use crate::capability::{
    capability_of, rejects_form, server_key, Capability, CapabilityFile, Learnt, SchemaForm,
};
use crate::chat::{ChatBackend, ChatMessage, ChatReply, ChatRequest, FinishReason, Role, Usage};
use crate::embedded::DEFAULT_MODEL_NAME;
use crate::error::{LlmError, LlmResult};
use crate::grammar::{lower_extensions, strip_extensions, MAX_LOWERED_ORDERS};
use crate::openai::{
    JsonSchemaFormat, ResponseFormat, WireContent, WireMessage, WireRequest, WireResponse,
};

/// Base URL when none is configured: `v2x llm-serve` on its default port.
pub const DEFAULT_BASE_URL: &str = "http://127.0.0.1:8088/v1";
/// Longest wait between two attempts.
const MAX_BACKOFF: Duration = Duration::from_secs(10);
/// Characters of an error body kept in error messages.
const ERROR_BODY_CHARS: usize = 300;

/// Settings of [`HttpBackend`].
#[derive(Debug, Clone, PartialEq)]
pub struct HttpConfig {
    /// Up to and including the API version, e.g. `https://api.openai.com/v1`.
    pub base_url: String,
    /// Model name sent in every request (servers with one model may ignore it).
    pub model: String,
    /// Sent as `Authorization: Bearer ...` when set.
    pub api_key: Option<String>,
    /// Limit of one attempt, connection to last byte.
    pub timeout: Duration,
    /// Limit of the TCP/TLS connect, so a dead server fails fast.
    pub connect_timeout: Duration,
    /// Extra attempts after the first one for retryable failures.
    pub max_retries: u32,
    /// Wait before the first retry; doubles on each further one.
    pub backoff: Duration,
    /// Learn the structured-output form per server, or pin one.
    pub json_mode: JsonMode,
    /// File shared by the processes of a run to learn each server's form once
    /// (`V2X_LLM_CAPABILITIES`; see [`crate::capability`]).
    pub capabilities_file: Option<std::path::PathBuf>,
    /// Send the `x-` schema extensions (only `v2x llm-serve` understands them; other
    /// servers may reject unknown keywords, so they are stripped unless this is set).
    pub schema_extensions: bool,
}

impl HttpConfig {
    /// Defaults for a server at `base_url` serving `model`.
    pub fn new(base_url: impl Into<String>, model: impl Into<String>) -> Self {
        Self {
            base_url: base_url.into(),
            model: model.into(),
            api_key: None,
            timeout: Duration::from_secs(60),
            connect_timeout: Duration::from_secs(5),
            max_retries: 2,
            backoff: Duration::from_millis(250),
            json_mode: JsonMode::Auto,
            capabilities_file: None,
            schema_extensions: false,
        }
    }

    /// Settings from the environment (see [`HttpConfig::from_lookup`]).
    pub fn from_env() -> LlmResult<Self> {
        Self::from_lookup(|k| std::env::var(k).ok().filter(|v| !v.is_empty()))
    }

    /// Settings from a variable lookup: `V2X_LLM_BASE_URL` (default [`DEFAULT_BASE_URL`]),
    /// `V2X_LLM_MODEL` (default the embedded model's name), `V2X_LLM_API_KEY` or else
    /// `OPENAI_API_KEY`, `V2X_LLM_TIMEOUT_S` (per attempt, default 60),
    /// `V2X_LLM_RETRIES` (default 2), `V2X_LLM_JSON_MODE` (`auto`, the default, or one
    /// [`SchemaForm`] by name: `schema`|`object-schema`|`object`|`prompt`),
    /// `V2X_LLM_CAPABILITIES` (a file shared by the processes of a run),
    /// `V2X_LLM_SCHEMA_EXTENSIONS` (`1`/`0`; default 1 only when the base URL is the
    /// default, i.e. `v2x llm-serve`).
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> LlmResult<Self> {
        let base = get("V2X_LLM_BASE_URL");
        let mut c = Self::new(
            base.clone().unwrap_or_else(|| DEFAULT_BASE_URL.to_owned()),
            get("V2X_LLM_MODEL").unwrap_or_else(|| DEFAULT_MODEL_NAME.to_owned()),
        );
        c.schema_extensions = match get("V2X_LLM_SCHEMA_EXTENSIONS").as_deref() {
            None => base.is_none(),
            Some("1" | "true") => true,
            Some("0" | "false") => false,
            Some(v) => {
                return Err(LlmError::Config(format!(
                    "V2X_LLM_SCHEMA_EXTENSIONS={v:?}: expected 1 or 0"
                )))
            }
        };
        c.api_key = get("V2X_LLM_API_KEY").or_else(|| get("OPENAI_API_KEY"));
        if let Some(t) = get("V2X_LLM_TIMEOUT_S") {
            let secs: f64 = t.parse().map_err(|_| {
                LlmError::Config(format!("V2X_LLM_TIMEOUT_S={t:?} is not a number"))
            })?;
            c.timeout = Duration::try_from_secs_f64(secs)
                .ok()
                .filter(|d| !d.is_zero())
                .ok_or_else(|| {
                    LlmError::Config(format!("V2X_LLM_TIMEOUT_S={t:?} must be positive"))
                })?;
        }
        if let Some(r) = get("V2X_LLM_RETRIES") {
            c.max_retries = r
                .parse()
                .map_err(|_| LlmError::Config(format!("V2X_LLM_RETRIES={r:?} is not a count")))?;
        }
        if let Some(m) = get("V2X_LLM_JSON_MODE") {
            c.json_mode = m.parse().map_err(|_| {
                LlmError::Config(format!(
                    "V2X_LLM_JSON_MODE={m:?}: expected auto, schema, object-schema, object or prompt"
                ))
            })?;
        }
        c.capabilities_file = get("V2X_LLM_CAPABILITIES").map(Into::into);
        Ok(c)
    }

    /// What one reasoner call may take with these settings (`--reasoner openai`'s call
    /// timeout): every attempt at its timeout, plus 10 s for the backoffs between them.
    pub fn call_limit(&self) -> Duration {
        self.timeout * (self.max_retries + 1) + Duration::from_secs(10)
    }

    /// Authenticate with `key`.
    #[must_use]
    pub fn api_key(mut self, key: impl Into<String>) -> Self {
        self.api_key = Some(key.into());
        self
    }

    /// Limit each attempt to `t`.
    #[must_use]
    pub fn timeout(mut self, t: Duration) -> Self {
        self.timeout = t;
        self
    }

    /// Retry retryable failures up to `n` more times.
    #[must_use]
    pub fn max_retries(mut self, n: u32) -> Self {
        self.max_retries = n;
        self
    }

    /// Wait `d` before the first retry (doubling after).
    #[must_use]
    pub fn backoff(mut self, d: Duration) -> Self {
        self.backoff = d;
        self
    }

    /// Send (`true`) or strip the `x-` schema extensions.
    #[must_use]
    pub fn schema_extensions(mut self, keep: bool) -> Self {
        self.schema_extensions = keep;
        self
    }

    /// Learn the structured-output form, or pin one.
    #[must_use]
    pub fn json_mode(mut self, m: JsonMode) -> Self {
        self.json_mode = m;
        self
    }

    /// Share learnt server forms with the run's other processes through `path`.
    #[must_use]
    pub fn capabilities_file(mut self, path: impl Into<std::path::PathBuf>) -> Self {
        self.capabilities_file = Some(path.into());
        self
    }
}

/// A [`ChatBackend`] talking to an OpenAI-compatible server.
#[derive(Debug)]
pub struct HttpBackend {
    config: HttpConfig,
    url: String,
    client: reqwest::Client,
    /// What the process knows of this server's structured output (shared per URL and model).
    capability: Arc<Capability>,
}

/// One failed attempt, and whether another may help.
struct Failure {
    error: LlmError,
    retry: bool,
    retry_after: Option<Duration>,
    /// The server refused the request's `response_format` ([`rejects_form`]).
    form_rejected: bool,
}

impl Failure {
    fn new(error: LlmError, retry: bool) -> Self {
        Self {
            error,
            retry,
            retry_after: None,
            form_rejected: false,
        }
    }
}

impl HttpBackend {
    /// A backend for `config`; rejects a base URL that is not http(s).
    pub fn new(config: HttpConfig) -> LlmResult<Self> {
        let base = config.base_url.trim_end_matches('/');
        if !(base.starts_with("http://") || base.starts_with("https://")) {
            return Err(LlmError::Config(format!(
                "base URL {base:?} must start with http:// or https://"
            )));
        }
        let url = format!("{base}/chat/completions");
        reqwest::Url::parse(&url)
            .map_err(|e| LlmError::Config(format!("base URL {base:?}: {e}")))?;
        let client = reqwest::Client::builder()
            .connect_timeout(config.connect_timeout)
            .build()
            .map_err(|e| LlmError::Config(format!("HTTP client: {e}")))?;
        let capability = capability_of(base, &config.model);
        Ok(Self {
            config,
            url,
            client,
            capability,
        })
    }

    /// A backend configured from the environment ([`HttpConfig::from_env`]).
    pub fn from_env() -> LlmResult<Self> {
        Self::new(HttpConfig::from_env()?)
    }

    /// The settings it was built with.
    pub fn config(&self) -> &HttpConfig {
        &self.config
    }

    /// The structured-output form requests use: the pinned one, else the one the server
    /// was found to take (`None` until its first answer).
    pub fn schema_form(&self) -> Option<SchemaForm> {
        match self.config.json_mode {
            JsonMode::Fixed(form) => Some(form),
            JsonMode::Auto => self.capability.decided(),
        }
    }

    /// The request body for `req` with its schema (if any) passed in `form`.
    fn body(&self, req: &ChatRequest, form: SchemaForm) -> WireRequest {
        let mut messages = req.messages.clone();
        let schema = req.json_schema.as_ref().map(|s| {
            if self.config.schema_extensions {
                s.clone()
            } else if form == SchemaForm::ObjectSchema {
                lower_extensions(s, MAX_LOWERED_ORDERS)
            } else {
                // The schema-form servers' converters are not known to take an `enum` of
                // arrays, and the prompt forms would spell out every order.
                strip_extensions(s)
            }
        });
        let response_format = match (schema, form) {
            (None, _) => None,
            (Some(schema), SchemaForm::Schema) => Some(ResponseFormat::JsonSchema {
                json_schema: JsonSchemaFormat {
                    name: req.schema_name.clone(),
                    schema: Some(schema),
                    strict: Some(true),
                },
            }),
            (Some(schema), SchemaForm::ObjectSchema) => Some(ResponseFormat::JsonObject {
                schema: Some(schema),
            }),
            (Some(schema), SchemaForm::Object) => {
                spell_out_schema(&mut messages, &schema);
                Some(ResponseFormat::JsonObject { schema: None })
            }
            (Some(schema), SchemaForm::Prompt) => {
                spell_out_schema(&mut messages, &schema);
                None
            }
        };
        WireRequest {
            model: self.config.model.clone(),
            messages: messages
                .into_iter()
                .map(|m| WireMessage {
                    role: m.role.as_str().to_owned(),
                    content: Some(WireContent::Text(m.content)),
                })
                .collect(),
            max_tokens: Some(req.max_tokens),
            max_completion_tokens: None,
            temperature: Some(req.temperature),
            seed: req.seed,
            response_format,
            stream: None,
            n: None,
        }
    }

    /// Send `body`, retrying retryable failures; returns the parsed reply.
    async fn send(&self, body: &WireRequest, started: Instant) -> Result<ChatReply, Failure> {
        let attempts = self.config.max_retries + 1;
        let mut attempt = 0;
        loop {
            attempt += 1;
            let failure = match self.attempt(body, attempt).await {
                Ok(reply) => {
                    return Ok(ChatReply {
                        latency: started.elapsed(),
                        ..reply
                    })
                }
                Err(f) => f,
            };
            if !failure.retry || attempt >= attempts {
                return Err(failure);
            }
            let exp = self
                .config
                .backoff
                .saturating_mul(1 << (attempt - 1).min(16));
            let wait = failure.retry_after.unwrap_or(exp).min(MAX_BACKOFF);
            log::warn!(
                "LLM attempt {attempt}/{attempts} failed ({}); retrying in {wait:?}",
                failure.error
            );
            tokio::time::sleep(wait).await;
        }
    }

    async fn attempt(&self, body: &WireRequest, attempt: u32) -> Result<ChatReply, Failure> {
        let url = &self.url;
        let mut rb = self
            .client
            .post(url)
            .timeout(self.config.timeout)
            .json(body);
        if let Some(key) = &self.config.api_key {
            rb = rb.bearer_auth(key);
        }
        let transport = |e: reqwest::Error| {
            if e.is_timeout() {
                let error = LlmError::Timeout {
                    url: url.clone(),
                    attempts: attempt,
                    per_attempt: self.config.timeout,
                };
                Failure::new(error, true)
            } else {
                let error = LlmError::Transport {
                    url: url.clone(),
                    attempts: attempt,
                    reason: error_chain(&e),
                };
                Failure::new(error, e.is_connect() || e.is_request() || e.is_body())
            }
        };
        let resp = rb.send().await.map_err(transport)?;
        let status = resp.status();
        let retry_after = resp
            .headers()
            .get(reqwest::header::RETRY_AFTER)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<u64>().ok())
            .map(Duration::from_secs);
        let text = resp.text().await.map_err(transport)?;
        if !status.is_success() {
            // A refused response_format fails the same way every time: never retried.
            let form_rejected =
                body.response_format.is_some() && rejects_form(status.as_u16(), &text);
            return Err(Failure {
                error: LlmError::Http {
                    url: url.clone(),
                    status: status.as_u16(),
                    attempts: attempt,
                    body: server_message(&text),
                },
                retry: !form_rejected && (status.is_server_error() || status.as_u16() == 429),
                retry_after,
                form_rejected,
            });
        }
        parse_reply(&text).map_err(|reason| {
            let error = LlmError::BadResponse {
                url: url.clone(),
                reason,
            };
            Failure::new(error, false)
        })
    }
}

#[async_trait]
impl ChatBackend for HttpBackend {
    fn model(&self) -> &str {
        &self.config.model
    }

    async fn chat(&self, request: &ChatRequest) -> LlmResult<ChatReply> {
        if request.messages.is_empty() {
            return Err(LlmError::InvalidRequest("no messages".to_owned()));
        }
        let started = Instant::now();
        let form = match self.config.json_mode {
            _ if request.json_schema.is_none() => SchemaForm::Prompt,
            JsonMode::Fixed(form) => form,
            JsonMode::Auto => match self.capability.decided() {
                Some(form) => form,
                None => return self.negotiate(request, started).await,
            },
        };
        self.send_as(request, form, started).await
    }
}

impl HttpBackend {
    /// Send `request` with its schema in `form`.
    async fn send_as(
        &self,
        request: &ChatRequest,
        form: SchemaForm,
        started: Instant,
    ) -> LlmResult<ChatReply> {
        let body = self.body(request, form);
        self.send(&body, started).await.map_err(|f| f.error)
    }

    /// Answer `request` while learning the server's structured-output form: try the forms
    /// of [`SchemaForm::LADDER`] not yet rejected, each once, and record the first one
    /// answered. Concurrent requests (of this process, and through the capability file of
    /// other processes) wait for that answer. Errors other than a refused form leave the
    /// form undecided (the next request tries the same one).
    async fn negotiate(&self, request: &ChatRequest, started: Instant) -> LlmResult<ChatReply> {
        let learnt = self.capability.learning.lock().await;
        if let Some(form) = self.capability.decided() {
            // Decided while this request waited.
            drop(learnt);
            return self.send_as(request, form, started).await;
        }
        let mut learnt = learnt;
        let key = server_key(&self.config.base_url, &self.config.model);
        let mut shared = self.shared_file(&key, &mut learnt).await;
        loop {
            let form = match self.capability.decided() {
                Some(form) => {
                    // Learnt from the capability file.
                    drop((shared, learnt));
                    return self.send_as(request, form, started).await;
                }
                None => learnt.next(),
            };
            let outcome = self.send(&self.body(request, form), started).await;
            match &outcome {
                Ok(_) => {
                    learnt.accepted = Some(form);
                    self.capability.decide(form);
                    let refused: Vec<_> = learnt.rejected.iter().map(|f| f.name()).collect();
                    log::info!(
                        "LLM server {} (model {}): structured output `{form}` ({}){}",
                        self.url,
                        self.config.model,
                        form.wire(),
                        if refused.is_empty() {
                            String::new()
                        } else {
                            format!("; refused: {}", refused.join(", "))
                        }
                    );
                }
                Err(f) if f.form_rejected && form != SchemaForm::Prompt => {
                    log::warn!(
                        "LLM server {} refused `{form}` ({}): {}",
                        self.url,
                        form.wire(),
                        f.error
                    );
                    learnt.rejected.push(form);
                }
                Err(_) => {}
            }
            if let Some(file) = &mut shared {
                if outcome.is_ok() || !learnt.rejected.is_empty() {
                    if let Err(e) = file.write(&key, &learnt) {
                        log::warn!(
                            "cannot record the LLM server's form in {}: {e}",
                            file.path().display()
                        );
                    }
                }
            }
            match outcome {
                Ok(reply) => return Ok(reply),
                Err(f) if f.form_rejected && form != SchemaForm::Prompt => {}
                Err(f) => return Err(f.error),
            }
        }
    }

    /// Lock the run's capability file (if configured) and merge what it says of `key`
    /// into `learnt`; `None` without a file, or (after a warning) if it is unusable.
    async fn shared_file(&self, key: &str, learnt: &mut Learnt) -> Option<CapabilityFile> {
        let path = self.config.capabilities_file.as_deref()?;
        let result = match CapabilityFile::lock(path).await {
            Ok(mut file) => file.read(key).map(|known| (file, known)),
            Err(e) => Err(e),
        };
        match result {
            Ok((file, known)) => {
                for form in known.rejected {
                    if !learnt.rejected.contains(&form) {
                        learnt.rejected.push(form);
                    }
                }
                if let Some(form) = known.accepted {
                    learnt.accepted = Some(form);
                    self.capability.decide(form);
                    log::info!(
                        "LLM server {} (model {}): structured output `{form}` ({}), as learnt in {}",
                        self.url,
                        self.config.model,
                        form.wire(),
                        path.display()
                    );
                }
                Some(file)
            }
            Err(e) => {
                log::warn!(
                    "LLM capability file {} is unusable ({e}); negotiating without it",
                    path.display()
                );
                None
            }
        }
    }
}

/// Add "answer with JSON matching this schema" to the system prompt.
fn spell_out_schema(messages: &mut Vec<ChatMessage>, schema: &Value) {
    let note =
        format!("Answer with one JSON object only, valid against this JSON schema:\n{schema}");
    match messages.iter_mut().find(|m| m.role == Role::System) {
        Some(sys) => {
            sys.content.push_str("\n\n");
            sys.content.push_str(&note);
        }
        None => messages.insert(0, ChatMessage::system(note)),
    }
}

/// The reply of a chat-completions body, or why it is not one.
fn parse_reply(text: &str) -> Result<ChatReply, String> {
    let wire: WireResponse = serde_json::from_str(text).map_err(|e| {
        format!(
            "body is not a chat completion ({e}): {:?}",
            truncate(text, ERROR_BODY_CHARS)
        )
    })?;
    let choice = wire
        .choices
        .into_iter()
        .next()
        .ok_or("reply has no choices")?;
    let content = match (choice.message.content, choice.message.refusal) {
        (Some(c), _) => c,
        (None, Some(r)) => return Err(format!("the model refused: {r}")),
        (None, None) => return Err("reply message has no content".to_owned()),
    };
    let usage = wire.usage.map_or(Usage::default(), |u| Usage {
        prompt_tokens: u.prompt_tokens,
        completion_tokens: u.completion_tokens,
    });
    let finish_reason = match choice.finish_reason.as_deref() {
        Some("stop") | None => FinishReason::Stop,
        Some("length") => FinishReason::Length,
        Some(_) => FinishReason::Other,
    };
    Ok(ChatReply {
        content,
        usage,
        latency: Duration::ZERO,
        model: wire.model,
        finish_reason,
    })
}

/// The `error.message` of an OpenAI-style error body, else the body itself (shortened).
fn server_message(text: &str) -> String {
    let msg = serde_json::from_str::<Value>(text)
        .ok()
        .and_then(|v| match &v["error"] {
            Value::String(s) => Some(s.clone()),
            e => e["message"].as_str().map(str::to_owned),
        });
    truncate(msg.as_deref().unwrap_or(text), ERROR_BODY_CHARS)
}

fn truncate(s: &str, n: usize) -> String {
    match s.char_indices().nth(n) {
        Some((i, _)) => format!("{}...", &s[..i]),
        None => s.to_owned(),
    }
}

fn error_chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut src = e.source();
    while let Some(s) = src {
        out.push_str(": ");
        out.push_str(&s.to_string());
        src = s.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_from_lookup_reads_every_setting() {
        let env = [
            ("V2X_LLM_BASE_URL", "http://localhost:11434/v1"),
            ("V2X_LLM_MODEL", "qwen2.5:0.5b"),
            ("OPENAI_API_KEY", "sk-test"),
            ("V2X_LLM_TIMEOUT_S", "2.5"),
            ("V2X_LLM_RETRIES", "4"),
            ("V2X_LLM_JSON_MODE", "object"),
        ];
        let get = |k: &str| {
            env.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        };
        let c = HttpConfig::from_lookup(get).unwrap();
        assert_eq!(c.base_url, "http://localhost:11434/v1");
        assert_eq!(c.model, "qwen2.5:0.5b");
        assert_eq!(c.api_key.as_deref(), Some("sk-test"));
        assert_eq!(c.timeout, Duration::from_millis(2500));
        assert_eq!(c.max_retries, 4);
        assert_eq!(c.json_mode, JsonMode::Fixed(SchemaForm::Object));
        assert!(!c.schema_extensions, "another server: extensions stripped");
        let d = HttpConfig::from_lookup(|_| None).unwrap();
        assert_eq!(
            (d.base_url.as_str(), d.model.as_str()),
            (DEFAULT_BASE_URL, DEFAULT_MODEL_NAME)
        );
        assert!(d.api_key.is_none());
        assert_eq!(d.json_mode, JsonMode::Auto, "negotiated unless pinned");
        assert!(d.schema_extensions, "the default server is v2x llm-serve");
        assert_eq!(c.call_limit(), Duration::from_millis(5 * 2500 + 10_000));
        assert_eq!(d.call_limit(), Duration::from_secs(3 * 60 + 10));
    }

    #[test]
    fn config_errors_name_the_variable() {
        for (k, v) in [
            ("V2X_LLM_TIMEOUT_S", "soon"),
            ("V2X_LLM_TIMEOUT_S", "0"),
            ("V2X_LLM_RETRIES", "-1"),
            ("V2X_LLM_JSON_MODE", "xml"),
        ] {
            let e = HttpConfig::from_lookup(|n| (n == k).then(|| v.to_owned()))
                .unwrap_err()
                .to_string();
            assert!(e.contains(k), "{e}");
        }
        assert!(HttpBackend::new(HttpConfig::new("localhost:8080", "m")).is_err());
    }

    #[test]
    fn parse_reply_reads_content_usage_and_reasons() {
        let ok = r#"{"model":"m","choices":[{"message":{"content":"{}"},"finish_reason":"length"}],"usage":{"prompt_tokens":7,"completion_tokens":3}}"#;
        let r = parse_reply(ok).unwrap();
        assert_eq!(
            (
                r.content.as_str(),
                r.usage.prompt_tokens,
                r.usage.completion_tokens
            ),
            ("{}", 7, 3)
        );
        assert_eq!(r.finish_reason, FinishReason::Length);
        assert!(parse_reply("<html>")
            .unwrap_err()
            .contains("not a chat completion"));
        assert!(parse_reply(r#"{"choices":[]}"#)
            .unwrap_err()
            .contains("no choices"));
        assert!(parse_reply(r#"{"choices":[{"message":{"refusal":"no"}}]}"#)
            .unwrap_err()
            .contains("refused"));
        assert_eq!(
            server_message(r#"{"error":{"message":"bad schema"}}"#),
            "bad schema"
        );
    }

    #[test]
    fn each_form_puts_the_schema_where_it_says() {
        let b = HttpBackend::new(HttpConfig::new("http://127.0.0.1:1/v1", "m")).unwrap();
        let schema = serde_json::json!({"type": "object", "properties": {"a": {"type": "boolean", "x-note": 1}}, "required": ["a"]});
        let req = ChatRequest::new(vec![ChatMessage::system("sys"), ChatMessage::user("q")])
            .with_schema("answer", schema);
        let wire = |form| serde_json::to_value(b.body(&req, form)).unwrap();
        let in_prompt = |v: &Value| {
            v["messages"][0]["content"]
                .as_str()
                .unwrap()
                .contains("JSON schema")
        };
        let s = wire(SchemaForm::Schema);
        assert!(
            s["response_format"]["json_schema"]["schema"]["properties"]["a"]
                .get("x-note")
                .is_none(),
            "extensions stripped"
        );
        assert_eq!(s["response_format"]["type"], "json_schema");
        assert_eq!(s["response_format"]["json_schema"]["name"], "answer");
        assert_eq!(s["response_format"]["json_schema"]["strict"], true);
        assert_eq!(s["messages"][0]["content"], "sys");
        let os = wire(SchemaForm::ObjectSchema);
        assert_eq!(os["response_format"]["type"], "json_object");
        assert_eq!(os["response_format"]["schema"]["required"][0], "a");
        assert!(
            !in_prompt(&os),
            "the server enforces it; no prompt tokens spent"
        );
        let o = wire(SchemaForm::Object);
        assert_eq!(
            o["response_format"],
            serde_json::json!({"type": "json_object"})
        );
        assert!(in_prompt(&o));
        let p = wire(SchemaForm::Prompt);
        assert!(p.get("response_format").is_none());
        assert!(in_prompt(&p));
    }

    /// llama-cpp-python takes `json_object` + `schema` and enforces `enum`: a global
    /// order's precedences reach it as the enum of the admissible orders; the other forms
    /// only lose the extension.
    #[test]
    fn object_schema_form_gets_the_precedences_as_an_enum() {
        let b = HttpBackend::new(HttpConfig::new("http://127.0.0.1:1/v1", "m")).unwrap();
        let order = serde_json::json!({"type": "array", "items": {"enum": ["a", "b", "c"]},
            "minItems": 3, "maxItems": 3, "uniqueItems": true, "x-after": {"a": ["c"]}});
        let schema = serde_json::json!({"type": "object", "properties": {"order": order}, "required": ["order"]});
        let req = ChatRequest::new(vec![ChatMessage::user("q")]).with_schema("order", schema);
        let wire = |form| serde_json::to_value(b.body(&req, form)).unwrap();
        assert_eq!(
            wire(SchemaForm::ObjectSchema)["response_format"]["schema"]["properties"]["order"],
            serde_json::json!({"enum": [["b", "c", "a"], ["c", "a", "b"], ["c", "b", "a"]]})
        );
        let s = wire(SchemaForm::Schema);
        let sent = &s["response_format"]["json_schema"]["schema"]["properties"]["order"];
        assert!(sent.get("x-after").is_none() && sent.get("enum").is_none());
        assert_eq!(sent["uniqueItems"], true);
    }
}
