//! The transcript of a negotiation: every reasoner call with its structured request and
//! its reply ([`Transcribing`]), which the negotiation records carry.

use std::fmt;
use std::sync::{Mutex, PoisonError};

use async_trait::async_trait;
use v2x_core::negotiation::{
    ConsistencyReply, ConsistencyRequest, GlobalOrderReply, GlobalOrderRequest, Reasoner,
    ReasonerError, ResolveReply, ResolveRequest, ViewpointReply, ViewpointRequest,
};

/// Which of the four decisions a call asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CallKind {
    /// A viewpoint.
    Viewpoint,
    /// Consistency classes.
    Classify,
    /// Divergence resolution.
    Resolve,
    /// The global order.
    GlobalOrder,
}

impl CallKind {
    /// Whether the call is the one answer a negotiation round is judged on.
    pub fn closes_round(self) -> bool {
        matches!(self, Self::Resolve | Self::GlobalOrder)
    }
}

impl fmt::Display for CallKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Viewpoint => "viewpoint",
            Self::Classify => "classify",
            Self::Resolve => "resolve",
            Self::GlobalOrder => "global_order",
        })
    }
}

/// One reasoner call: the structured request and the reply as JSON (or the error).
/// What an LLM saw is its exchange ([`NodeReasoner::take_exchanges`]), rendered by
/// `v2x_llm::prompts` only.
#[derive(Debug, Clone, PartialEq)]
pub struct Call {
    /// The decision asked for.
    pub kind: CallKind,
    /// The request serialized as JSON.
    pub request: String,
    /// The reply serialized as JSON, or `error: ...`.
    pub reply: String,
}

/// A reasoner that passes every call to `inner` and keeps its transcript.
pub struct Transcribing<'r> {
    inner: &'r dyn Reasoner,
    calls: Mutex<Vec<Call>>,
}

impl<'r> Transcribing<'r> {
    /// Wraps `inner`.
    pub fn new(inner: &'r dyn Reasoner) -> Self {
        Self {
            inner,
            calls: Mutex::new(Vec::new()),
        }
    }

    /// The calls so far, in order.
    pub fn into_calls(self) -> Vec<Call> {
        self.calls
            .into_inner()
            .unwrap_or_else(PoisonError::into_inner)
    }

    fn keep<T: serde::Serialize>(
        &self,
        kind: CallKind,
        request: &impl serde::Serialize,
        reply: &Result<T, ReasonerError>,
    ) {
        let reply = match reply {
            Ok(r) => json(r),
            Err(e) => format!("error: {e}"),
        };
        self.calls
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(Call {
                kind,
                request: json(request),
                reply,
            });
    }
}

/// `value` as JSON (requests and replies are plain structs: serializing them does not
/// fail; if it ever did, the record says why instead of the value).
fn json(value: &impl serde::Serialize) -> String {
    serde_json::to_string(value).unwrap_or_else(|e| format!("error: {e}"))
}

#[async_trait]
impl Reasoner for Transcribing<'_> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    async fn viewpoint(&self, req: &ViewpointRequest) -> Result<ViewpointReply, ReasonerError> {
        let r = self.inner.viewpoint(req).await;
        self.keep(CallKind::Viewpoint, req, &r);
        r
    }

    async fn classify(&self, req: &ConsistencyRequest) -> Result<ConsistencyReply, ReasonerError> {
        let r = self.inner.classify(req).await;
        self.keep(CallKind::Classify, req, &r);
        r
    }

    async fn resolve(&self, req: &ResolveRequest) -> Result<ResolveReply, ReasonerError> {
        let r = self.inner.resolve(req).await;
        self.keep(CallKind::Resolve, req, &r);
        r
    }

    async fn global_order(
        &self,
        req: &GlobalOrderRequest,
    ) -> Result<GlobalOrderReply, ReasonerError> {
        let r = self.inner.global_order(req).await;
        self.keep(CallKind::GlobalOrder, req, &r);
        r
    }
}
