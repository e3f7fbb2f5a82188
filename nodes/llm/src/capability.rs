//! Which structured-output form an OpenAI-compatible server takes, learnt from its first
//! answers and remembered for the run (per base URL and model).
//!
//! The forms, in the order they are tried ([`SchemaForm::LADDER`]):
//!
//! | form | request | servers that take it |
//! |---|---|---|
//! | `schema` | `response_format: {"type":"json_schema","json_schema":{name,schema,strict:true}}` | OpenAI, vLLM, llama.cpp's `llama-server`, Ollama >= 0.5, `v2x llm-serve` |
//! | `object-schema` | `response_format: {"type":"json_object","schema":{...}}` | llama-cpp-python, llama.cpp's `llama-server`, `v2x llm-serve` |
//! | `object` | `response_format: {"type":"json_object"}`, the schema in the system prompt | servers with a plain JSON mode |
//! | `prompt` | no `response_format`, the schema in the system prompt | servers without JSON mode |
//!
//! A form is *rejected* when the server answers HTTP 400, 422 or 5xx with an error body
//! that names it (`response_format`, `json_schema`, `json_object` or `schema`): llama-cpp-
//! python, for one, answers `json_schema` with HTTP 500 "Input should be 'text' or
//! 'json_object'". A rejected form is not retried; the next one is tried at once with the
//! same request. The first form a server answers is used for every later request of the
//! process, and the choice is logged once. Requests that arrive while the first answer
//! is awaited wait for it, so the negotiation costs one extra request per rejected form
//! and never more than one per form (for every server above: at most one).
//!
//! `prompt` is the last resort and is never marked rejected: its errors are plain errors.
//!
//! Processes of one run (the nodes of an experiment, each with its own reasoner) share
//! what they learn through a file, `V2X_LLM_CAPABILITIES` ([`CapabilityFile`]): the first
//! process to negotiate locks it, negotiates and writes the outcome; the others wait for
//! the lock and read it. So the whole run pays for each refused form once.

use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use serde::{Deserialize, Serialize};

use crate::error::{LlmError, LlmResult};

/// How a request's JSON schema is passed to the server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SchemaForm {
    /// `response_format` `json_schema`, strict.
    Schema,
    /// `response_format` `json_object` with the schema beside it (llama.cpp's extension).
    ObjectSchema,
    /// `response_format` `json_object`; the schema spelled out in the system prompt.
    Object,
    /// No `response_format`; the schema only in the system prompt.
    Prompt,
}

impl SchemaForm {
    /// Every form, most constraining first: the order of the negotiation.
    pub const LADDER: [SchemaForm; 4] = [
        SchemaForm::Schema,
        SchemaForm::ObjectSchema,
        SchemaForm::Object,
        SchemaForm::Prompt,
    ];

    /// The name used by `V2X_LLM_JSON_MODE`, logs and reports.
    pub fn name(self) -> &'static str {
        match self {
            SchemaForm::Schema => "schema",
            SchemaForm::ObjectSchema => "object-schema",
            SchemaForm::Object => "object",
            SchemaForm::Prompt => "prompt",
        }
    }

    /// What the form sends, for log lines.
    pub fn wire(self) -> &'static str {
        match self {
            SchemaForm::Schema => "response_format json_schema (strict)",
            SchemaForm::ObjectSchema => "response_format json_object + schema",
            SchemaForm::Object => "response_format json_object, schema in the prompt",
            SchemaForm::Prompt => "no response_format, schema in the prompt",
        }
    }

    /// Whether the server itself is asked to enforce the schema.
    pub fn server_enforced(self) -> bool {
        matches!(self, SchemaForm::Schema | SchemaForm::ObjectSchema)
    }
}

impl std::fmt::Display for SchemaForm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `V2X_LLM_JSON_MODE`: negotiate, or always use one form.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JsonMode {
    /// Learn the form from the server's first answers (the default).
    Auto,
    /// Always this form (an override; rejections are errors).
    Fixed(SchemaForm),
}

impl std::str::FromStr for JsonMode {
    type Err = LlmError;
    fn from_str(s: &str) -> LlmResult<Self> {
        if s == "auto" {
            return Ok(JsonMode::Auto);
        }
        SchemaForm::LADDER
            .into_iter()
            .find(|f| f.name() == s)
            .map(JsonMode::Fixed)
            .ok_or_else(|| {
                LlmError::Config(format!(
                    "json mode {s:?} (expected auto, schema, object-schema, object or prompt)"
                ))
            })
    }
}

/// Whether an HTTP error answer to a request carrying `response_format` refuses its form.
pub(crate) fn rejects_form(status: u16, body: &str) -> bool {
    let status_fits = matches!(status, 400 | 422 | 500..=599);
    let body = body.to_ascii_lowercase();
    status_fits
        && ["response_format", "json_schema", "json_object", "schema"]
            .iter()
            .any(|w| body.contains(w))
}

/// What has been learnt of one server so far.
#[derive(Debug, Default, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Learnt {
    /// The form the server answered, once known.
    #[serde(default)]
    pub accepted: Option<SchemaForm>,
    /// The forms it refused, in the order they were tried.
    #[serde(default)]
    pub rejected: Vec<SchemaForm>,
}

impl Learnt {
    /// The next form to try: the first of the ladder not rejected yet.
    pub fn next(&self) -> SchemaForm {
        SchemaForm::LADDER
            .into_iter()
            .find(|f| !self.rejected.contains(f))
            .unwrap_or(SchemaForm::Prompt)
    }
}

/// The shared knowledge of one server (base URL and model).
#[derive(Debug, Default)]
pub(crate) struct Capability {
    /// The form the server answered, once known.
    decided: OnceLock<SchemaForm>,
    /// Held while a request negotiates, so concurrent ones wait for its answer.
    pub learning: tokio::sync::Mutex<Learnt>,
}

impl Capability {
    pub fn decided(&self) -> Option<SchemaForm> {
        self.decided.get().copied()
    }

    /// Record the accepted form (first one wins).
    pub fn decide(&self, form: SchemaForm) {
        let _ = self.decided.set(form);
    }
}

/// The file through which the processes of a run share what they learnt: a JSON object
/// `{"<base URL> <model>": Learnt}`, read and written under an exclusive lock
/// ([`std::fs::File::lock`], released when the handle is dropped).
#[derive(Debug)]
pub struct CapabilityFile {
    path: PathBuf,
    file: std::fs::File,
}

impl CapabilityFile {
    /// Open (creating it if needed) and lock `path`; waits while another process holds it.
    pub async fn lock(path: &Path) -> std::io::Result<Self> {
        let path = path.to_owned();
        tokio::task::spawn_blocking(move || {
            let file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)?;
            file.lock()?;
            Ok(Self { path, file })
        })
        .await
        .map_err(std::io::Error::other)?
    }

    fn entries(&mut self) -> std::io::Result<BTreeMap<String, Learnt>> {
        let mut text = String::new();
        self.file.rewind()?;
        self.file.read_to_string(&mut text)?;
        if text.trim().is_empty() {
            return Ok(BTreeMap::new());
        }
        serde_json::from_str(&text).map_err(|e| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("{}: {e}", self.path.display()),
            )
        })
    }

    /// What the file says of `key`.
    pub fn read(&mut self, key: &str) -> std::io::Result<Learnt> {
        Ok(self.entries()?.remove(key).unwrap_or_default())
    }

    /// Store `learnt` for `key`, keeping the other entries.
    pub fn write(&mut self, key: &str, learnt: &Learnt) -> std::io::Result<()> {
        let mut entries = self.entries()?;
        entries.insert(key.to_owned(), learnt.clone());
        let text = serde_json::to_string_pretty(&entries).map_err(std::io::Error::other)?;
        self.file.set_len(0)?;
        self.file.rewind()?;
        self.file.write_all(text.as_bytes())?;
        self.file.write_all(b"\n")?;
        self.file.flush()
    }

    /// The file this handle locks.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The key of a server in the registry and the capability file.
pub(crate) fn server_key(base_url: &str, model: &str) -> String {
    format!("{} {model}", base_url.trim_end_matches('/'))
}

/// The process-wide capability of the server at `base_url` serving `model`.
pub(crate) fn capability_of(base_url: &str, model: &str) -> Arc<Capability> {
    static REGISTRY: OnceLock<Mutex<HashMap<String, Arc<Capability>>>> = OnceLock::new();
    let key = server_key(base_url, model);
    let mut map = REGISTRY
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    Arc::clone(map.entry(key).or_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse_by_name() {
        assert_eq!("auto".parse::<JsonMode>().unwrap(), JsonMode::Auto);
        for f in SchemaForm::LADDER {
            assert_eq!(f.name().parse::<JsonMode>().unwrap(), JsonMode::Fixed(f));
        }
        assert!("xml".parse::<JsonMode>().is_err());
    }

    #[test]
    fn rejections_need_a_fitting_status_and_a_body_naming_the_form() {
        // llama-cpp-python 0.3.36 (pydantic validation error, returned as HTTP 500).
        assert!(rejects_form(500, "[{'type': 'literal_error', 'loc': ('body', 'response_format', 'type'), 'msg': \"Input should be 'text' or 'json_object'\"}]"));
        assert!(rejects_form(400, "Invalid parameter: 'response_format' of type 'json_schema' is not supported with this model."));
        assert!(rejects_form(422, "unknown field `schema`"));
        assert!(
            !rejects_form(500, "CUDA out of memory"),
            "a plain 5xx is retried"
        );
        assert!(!rejects_form(
            400,
            "This model's maximum context length is 2048 tokens"
        ));
        assert!(!rejects_form(401, "bad key: response_format"));
        assert!(!rejects_form(429, "slow down (json_schema)"));
    }

    #[test]
    fn the_ladder_skips_rejected_forms_and_ends_at_prompt() {
        let mut l = Learnt::default();
        assert_eq!(l.next(), SchemaForm::Schema);
        l.rejected.push(SchemaForm::Schema);
        assert_eq!(l.next(), SchemaForm::ObjectSchema);
        l.rejected
            .extend([SchemaForm::ObjectSchema, SchemaForm::Object]);
        assert_eq!(l.next(), SchemaForm::Prompt);
    }

    #[tokio::test]
    async fn the_file_keeps_every_server_and_survives_reopening() {
        let dir = std::env::temp_dir().join(format!("v2x-cap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("caps.json");
        let _ = std::fs::remove_file(&path);
        let mut f = CapabilityFile::lock(&path).await.unwrap();
        assert_eq!(
            f.read("a m").unwrap(),
            Learnt::default(),
            "a new file is empty"
        );
        let a = Learnt {
            accepted: Some(SchemaForm::ObjectSchema),
            rejected: vec![SchemaForm::Schema],
        };
        f.write("a m", &a).unwrap();
        f.write("b m", &Learnt::default()).unwrap();
        drop(f);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\"accepted\": \"object-schema\""), "{text}");
        let mut g = CapabilityFile::lock(&path).await.unwrap();
        assert_eq!(g.read("a m").unwrap(), a);
        std::fs::write(&path, "not json").unwrap();
        let e = g.read("a m").unwrap_err().to_string();
        assert!(e.contains("caps.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn one_capability_per_server_and_model() {
        let a = capability_of("http://cap.test/v1", "m");
        let b = capability_of("http://cap.test/v1/", "m");
        let c = capability_of("http://cap.test/v1", "other");
        assert!(Arc::ptr_eq(&a, &b));
        assert!(!Arc::ptr_eq(&a, &c));
        a.decide(SchemaForm::Object);
        a.decide(SchemaForm::Schema);
        assert_eq!(
            b.decided(),
            Some(SchemaForm::Object),
            "the first decision stays"
        );
    }
}
