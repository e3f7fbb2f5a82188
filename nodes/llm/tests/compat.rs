//! The compatibility suite: the reasoner's four request kinds as they go over the wire,
//! checked against the published API documentation of servers that cannot run here
//! (OpenAI, Ollama, vLLM), and run against `v2x llm-serve` (the embedded model).
//! llama-cpp-python's server is run by `launch_scripts/llm_compat.sh` (its build does not
//! fit CI); the results are in docs/LLM.md.

mod common;

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::extract::State;
use axum::routing::post;
use axum::{Json, Router};
use serde_json::{json, Value};
use v2x_llm::compat::{kinds_report, run_suite};
use v2x_llm::http::JsonMode;
use v2x_llm::prompts::Prompts;
use v2x_llm::{
    ChatBackend, HttpBackend, HttpConfig, LlmReasoner, ReasonerOptions, SchemaForm, Validation,
};

/// Every request body the suite sends in `mode`, each answered with `{}` (invalid for
/// every kind, so the protocol goes on to ask every kind, resolution included).
async fn captured_bodies(mode: JsonMode) -> Vec<Value> {
    let seen: Arc<Mutex<Vec<Value>>> = Arc::default();
    let app = Router::new()
        .route(
            "/v1/chat/completions",
            post(
                |State(seen): State<Arc<Mutex<Vec<Value>>>>, Json(body): Json<Value>| async move {
                    seen.lock().unwrap().push(body);
                    Json(json!({
                        "id": "c", "object": "chat.completion", "created": 0, "model": "m",
                        "choices": [{"index": 0, "message": {"role": "assistant", "content": "{}"}, "finish_reason": "stop"}],
                        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2}
                    }))
                },
            ),
        )
        .with_state(Arc::clone(&seen));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, app).await.unwrap() });
    let http = HttpBackend::new(
        HttpConfig::new(format!("http://{addr}/v1"), "gpt-4o-mini").json_mode(mode),
    )
    .unwrap();
    let reasoner = LlmReasoner::new(
        Arc::new(http),
        Prompts::builtin().unwrap(),
        ReasonerOptions::default(),
    );
    run_suite(&reasoner, 2, 5).await.unwrap();
    let bodies = seen.lock().unwrap().clone();
    bodies
}

/// Every object schema in `schema` (recursively), with its JSON path.
fn objects<'a>(schema: &'a Value, path: String, out: &mut Vec<(String, &'a Value)>) {
    if schema.get("type") == Some(&json!("object")) {
        out.push((path.clone(), schema));
    }
    for key in ["properties"] {
        if let Some(props) = schema.get(key).and_then(Value::as_object) {
            for (k, v) in props {
                objects(v, format!("{path}.{k}"), out);
            }
        }
    }
    if let Some(items) = schema.get("items") {
        objects(items, format!("{path}[]"), out);
    }
}

/// Every keyword used anywhere in `schema`.
fn keywords(schema: &Value, out: &mut BTreeSet<String>) {
    if let Some(o) = schema.as_object() {
        for (k, v) in o {
            out.insert(k.clone());
            match k.as_str() {
                "properties" => v
                    .as_object()
                    .unwrap()
                    .values()
                    .for_each(|p| keywords(p, out)),
                "items" => keywords(v, out),
                _ => {}
            }
        }
    }
}

#[tokio::test]
async fn request_shapes_match_the_published_apis() {
    let bodies = captured_bodies(JsonMode::Auto).await;
    let kinds: BTreeSet<&str> = bodies
        .iter()
        .map(|b| {
            b["response_format"]["json_schema"]["name"]
                .as_str()
                .unwrap()
        })
        .collect();
    assert_eq!(
        kinds,
        ["classify", "global_order", "resolve", "viewpoint"].into(),
        "all four request kinds were sent"
    );
    for body in &bodies {
        // Top-level fields: only ones that OpenAI's chat-completions reference defines
        // (https://platform.openai.com/docs/api-reference/chat/create) and that Ollama's
        // OpenAI compatibility lists as supported
        // (https://github.com/ollama/ollama/blob/main/docs/openai.md, "Supported request
        // fields": model, messages, response_format, seed, temperature, max_tokens, ...)
        // and vLLM's OpenAI-compatible server accepts
        // (https://docs.vllm.ai/en/latest/serving/openai_compatible_server.html: "We support
        // all parameters except" tools-related ones in old versions).
        let fields: BTreeSet<&str> = body
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let allowed: BTreeSet<&str> = [
            "model",
            "messages",
            "max_tokens",
            "temperature",
            "seed",
            "response_format",
        ]
        .into();
        assert!(fields.is_subset(&allowed), "{fields:?}");
        assert_eq!(body["model"], "gpt-4o-mini");
        // Messages: system then user, content a plain string (Ollama's compatibility layer
        // takes text content; string content is valid everywhere).
        let roles: Vec<&str> = body["messages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["role"].as_str().unwrap())
            .collect();
        assert_eq!(roles, ["system", "user"]);
        assert!(body["messages"]
            .as_array()
            .unwrap()
            .iter()
            .all(|m| m["content"].is_string()));
        assert!(body["max_tokens"].as_u64().unwrap() > 0);
        // response_format json_schema (OpenAI structured outputs,
        // https://platform.openai.com/docs/guides/structured-outputs; vLLM
        // https://docs.vllm.ai/en/latest/features/structured_outputs/ "response_format";
        // Ollama >= 0.5 maps it to its `format`): {type, json_schema: {name, schema, strict}}.
        let rf = &body["response_format"];
        assert_eq!(rf["type"], "json_schema");
        let js = &rf["json_schema"];
        let name = js["name"].as_str().unwrap();
        // OpenAI: "Must be a-z, A-Z, 0-9, or contain underscores and dashes, with a maximum
        // length of 64."
        assert!(
            !name.is_empty()
                && name.len() <= 64
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-'),
            "{name}"
        );
        assert_eq!(js["strict"], true);
        let schema = &js["schema"];
        // Strict mode (OpenAI structured outputs, "Supported schemas"): the root is an
        // object, every object has additionalProperties: false and all its properties
        // required.
        assert_eq!(schema["type"], "object", "{name}");
        let mut objs = Vec::new();
        objects(schema, name.to_owned(), &mut objs);
        for (path, o) in objs {
            assert_eq!(o["additionalProperties"], false, "{path}");
            let props: BTreeSet<&str> = o["properties"]
                .as_object()
                .unwrap()
                .keys()
                .map(String::as_str)
                .collect();
            let required: BTreeSet<&str> = o["required"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r.as_str().unwrap())
                .collect();
            assert_eq!(props, required, "{path}: every property required");
        }
        // Keywords: the strict subset, plus array bounds; no `x-` extensions (they are
        // ours: a remote server may refuse unknown keywords).
        let mut used = BTreeSet::new();
        keywords(schema, &mut used);
        let known: BTreeSet<&str> = [
            "type",
            "properties",
            "required",
            "additionalProperties",
            "enum",
            "items",
            "minItems",
            "maxItems",
            "uniqueItems",
        ]
        .into();
        let used: BTreeSet<&str> = used.iter().map(String::as_str).collect();
        assert!(
            used.is_subset(&known),
            "{name}: {:?}",
            used.difference(&known)
        );
    }
}

#[tokio::test]
async fn the_fallback_forms_keep_to_the_documented_shapes() {
    // `object-schema`: llama.cpp's extension, `{"type": "json_object", "schema": {...}}`
    // (llama-cpp-python 0.3.36, llama_cpp/llama_types.py `ChatCompletionRequestResponseFormat`:
    // `type` "text" | "json_object", `schema` optional; the 0.3.36 server answers it, see
    // docs/LLM.md). The schema is not repeated in the prompt.
    for body in captured_bodies(JsonMode::Fixed(SchemaForm::ObjectSchema)).await {
        let rf = body["response_format"].as_object().unwrap();
        assert_eq!(rf.keys().collect::<Vec<_>>(), ["schema", "type"], "{rf:?}");
        assert_eq!(rf["type"], "json_object");
        assert_eq!(rf["schema"]["type"], "object");
        assert!(!body["messages"][0]["content"]
            .as_str()
            .unwrap()
            .contains("JSON schema"));
    }
    // `object`: OpenAI's JSON mode, exactly `{"type": "json_object"}` (API reference, Create
    // chat completion, `response_format`: "Important: when using JSON mode, you must also
    // instruct the model to produce JSON yourself via a system or user message"; the API
    // answers 400 when no message contains "json"). Ollama maps the same `type` to its
    // `format: "json"` (ollama openai/openai.go, FromChatRequest) and ignores any `schema`
    // beside it, which is why this form spells the schema out in the system prompt.
    // `prompt`: no `response_format` at all, the schema in the system prompt.
    for (form, want) in [
        (SchemaForm::Object, Some(json!({"type": "json_object"}))),
        (SchemaForm::Prompt, None),
    ] {
        let bodies = captured_bodies(JsonMode::Fixed(form)).await;
        assert!(bodies.len() >= 4, "{form}: {} requests", bodies.len());
        for body in bodies {
            assert_eq!(body.get("response_format").cloned(), want, "{form}");
            let system = body["messages"][0]["content"].as_str().unwrap();
            assert_eq!(body["messages"][0]["role"], "system");
            assert!(
                system.to_ascii_lowercase().contains("json") && system.contains("JSON schema"),
                "{form}: the system prompt asks for JSON and carries the schema"
            );
            let schema_text = system.rsplit("JSON schema:\n").next().unwrap();
            let schema: Value = serde_json::from_str(schema_text.trim()).unwrap();
            assert_eq!(
                schema["type"], "object",
                "{form}: the whole schema, parseable"
            );
        }
    }
}

#[tokio::test]
async fn the_four_kinds_through_llm_serve() {
    let Some((_server, base)) = common::start_llm_serve().await else {
        return;
    };
    // What is checked is the validity of constrained replies, not their speed: one call
    // of the embedded model took up to 57 s on a loaded 2-core machine (10 s idle), so
    // neither the HTTP timeout nor the reasoner's call limit may decide this test.
    let config = HttpConfig::new(base, "smollm2-135m-instruct")
        .schema_extensions(true)
        .timeout(Duration::from_secs(900));
    let options = ReasonerOptions {
        call_timeout: config.call_limit(),
        ..ReasonerOptions::default()
    };
    let http = Arc::new(HttpBackend::new(config).unwrap());
    let backend: Arc<dyn ChatBackend> = Arc::clone(&http) as _;
    let reasoner = LlmReasoner::new(backend, Prompts::builtin().unwrap(), options);
    let suite = run_suite(&reasoner, 1, 17).await.unwrap();
    let exchanges = reasoner.transcript().exchanges();
    let report = kinds_report(&exchanges, &suite);
    eprintln!(
        "llm-serve, 1 scene: {}",
        serde_json::to_string(&report).unwrap()
    );
    assert_eq!(
        http.schema_form(),
        Some(SchemaForm::Schema),
        "json_schema, no refusal"
    );
    for (kind, r) in &report {
        assert!(r["calls"].as_u64().unwrap() >= 1, "{kind}: {r}");
    }
    // Constrained decoding: every reply valid; the global order keeps every rule (x-after).
    for e in &exchanges {
        assert_eq!(e.validation, Validation::Valid, "{e:?}");
    }
    assert_eq!(suite.rule_breaking[3], 0, "{:?}", suite.rule_breaking);
}
