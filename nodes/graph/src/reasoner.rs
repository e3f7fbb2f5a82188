//! The reasoner behind the negotiation: chosen on the command line
//! ([`ReasonerArgs`], one factory [`make_reasoner`]), and a wrapper that keeps the
//! transcript of every call ([`Transcribing`]) for the negotiation records.

use std::fmt;
use std::sync::{Arc, Mutex, PoisonError};

use async_trait::async_trait;
use clap::{Args, ValueEnum};
use v2x_core::negotiation::{
    ConsistencyReply, ConsistencyRequest, GlobalOrderReply, GlobalOrderRequest, Prompt, Reasoner,
    ReasonerError, ResolveReply, ResolveRequest, RuleReasoner, ViewpointReply, ViewpointRequest,
};
use v2x_core::planner::PlannerOptions;

use crate::error::ConfigError;

/// The reasoners a node can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
#[non_exhaustive]
pub enum ReasonerKind {
    /// The deterministic rule reasoner of v2x-core.
    Rule,
}

/// Command-line options of the reasoner.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct ReasonerArgs {
    /// Who answers the negotiation's questions.
    #[arg(long, value_enum, default_value_t = ReasonerKind::Rule)]
    pub reasoner: ReasonerKind,
    /// Rule reasoner: how much earlier [s] another vehicle must arrive before a vehicle
    /// concedes the pass in its own viewpoint.
    #[arg(long, default_value_t = RuleReasoner::default().margin)]
    pub rule_margin: f64,
}

impl Default for ReasonerArgs {
    fn default() -> Self {
        Self {
            reasoner: ReasonerKind::Rule,
            rule_margin: RuleReasoner::default().margin,
        }
    }
}

/// The reasoner `args` name, judging orders with `planner` where it plans.
///
/// # Errors
/// [`ConfigError`] for unusable options.
pub fn make_reasoner(
    args: &ReasonerArgs,
    planner: &PlannerOptions,
) -> Result<Arc<dyn Reasoner>, ConfigError> {
    match args.reasoner {
        ReasonerKind::Rule => {
            if !(args.rule_margin.is_finite() && args.rule_margin >= 0.0) {
                return Err(ConfigError::BadOption {
                    option: "rule-margin",
                    reason: format!("must be a finite number >= 0, got {}", args.rule_margin),
                });
            }
            Ok(Arc::new(RuleReasoner {
                margin: args.rule_margin,
                ..RuleReasoner::with_planner(*planner)
            }))
        }
    }
}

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

/// One reasoner call: the request as prompt text, the reply as JSON (or the error).
#[derive(Debug, Clone, PartialEq)]
pub struct Call {
    /// The decision asked for.
    pub kind: CallKind,
    /// [`Prompt::prompt`] of the request.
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
        request: &impl Prompt,
        reply: &Result<T, ReasonerError>,
    ) {
        let reply = match reply {
            Ok(r) => serde_json::to_string(r).unwrap_or_else(|e| format!("error: {e}")),
            Err(e) => format!("error: {e}"),
        };
        self.calls
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(Call {
                kind,
                request: request.prompt(),
                reply,
            });
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factory_checks_its_options() {
        let planner = PlannerOptions::default();
        let r = make_reasoner(&ReasonerArgs::default(), &planner).unwrap();
        assert_eq!(r.name(), "rule");
        let bad = ReasonerArgs {
            rule_margin: -1.0,
            ..ReasonerArgs::default()
        };
        assert!(make_reasoner(&bad, &planner).is_err());
    }
}
